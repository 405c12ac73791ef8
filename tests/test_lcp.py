"""LCP solvers: Lemke with lexicographic anti-cycling and the MILP cross-check.

Oracles: planted solutions (z*, w* complementary, q = w* - M z*), uniqueness for P-matrices,
and residuals recomputed here from M, q, z.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilqg_envs.core.lcp import lcp_milp, lemke, solve_lcp
from ilqg_envs.errors import ConfigError, GameDimensionError, InvalidGameError


def planted(rng, n, M):
    z = np.where(rng.random(n) < 0.5, rng.random(n) + 0.1, 0.0)
    w = np.where(z > 0, 0.0, rng.random(n) + 0.1)
    return z, w, w - M @ z


def check_solution(M, q, z, tol=1e-10):
    w = M @ z + q
    scale = max(1.0, np.abs(M).max() * max(1.0, np.abs(z).max()), np.abs(q).max())
    assert z.min() >= -tol * scale
    assert w.min() >= -tol * scale
    assert np.max(np.abs(z * w)) <= tol * scale * max(1.0, np.abs(z).max())


@pytest.mark.parametrize("kind", ["spd", "pd_nonsym"])
def test_lemke_recovers_planted_solution_of_p_matrices(kind):
    rng = np.random.default_rng(1)
    for _ in range(40):
        n = int(rng.integers(1, 25))
        A = rng.standard_normal((n, n))
        M = (
            A @ A.T + 0.1 * np.eye(n)
            if kind == "spd"
            else A @ A.T / n + 0.1 * np.eye(n) + (A - A.T)
        )
        z_true, _, q = planted(rng, n, M)
        r = lemke(M, q)
        assert r.status == "solved"
        check_solution(M, q, r.z)
        # a positive-definite M is a P-matrix: the solution is unique
        np.testing.assert_allclose(r.z, z_true, atol=1e-9 * (1 + np.abs(z_true).max()))
        assert r.complementarity <= 1e-10 and r.feasibility <= 1e-10


def test_lemke_on_general_matrices_solves_or_reports_a_ray():
    rng = np.random.default_rng(2)
    statuses = set()
    for _ in range(60):
        n = int(rng.integers(1, 12))
        M = rng.standard_normal((n, n))
        _, _, q = planted(rng, n, M)
        r = lemke(M, q)
        statuses.add(r.status)
        assert r.status in ("solved", "ray_termination")
        if r.status == "solved":
            check_solution(M, q, r.z)
    assert statuses == {"solved", "ray_termination"}  # both outcomes occur on indefinite matrices


def test_milp_solves_general_matrices_with_planted_solutions():
    rng = np.random.default_rng(3)
    for _ in range(15):
        n = int(rng.integers(1, 8))
        M = rng.standard_normal((n, n))
        _, _, q = planted(rng, n, M)
        r = lcp_milp(M, q)
        assert r.status == "solved", r
        check_solution(M, q, r.z, tol=1e-9)


def test_lemke_and_milp_agree_on_a_p_matrix():
    rng = np.random.default_rng(4)
    A = rng.standard_normal((8, 8))
    M = A @ A.T + np.eye(8)
    q = rng.standard_normal(8)
    a, b = lemke(M, q), lcp_milp(M, q)
    assert a.status == b.status == "solved"
    np.testing.assert_allclose(a.z, b.z, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 7), st.integers(0, 10_000))
def test_degenerate_integer_p_matrices(n, seed):
    """Integer data, q in {-1, 0}: ratio ties at almost every pivot, which the lexicographic rule
    must break without losing feasibility.  M = I + a strictly triangular integer part (permuted)
    is a P-matrix (every principal minor is 1), so Lemke must end with the solution."""
    rng = np.random.default_rng(seed)
    M = np.eye(n) + np.triu(rng.integers(-2, 3, (n, n)), 1).astype(float)
    perm = rng.permutation(n)
    M = M[np.ix_(perm, perm)]  # still a P-matrix (principal minors are permuted)
    q = -rng.integers(0, 2, n).astype(float)
    r = lemke(M, q)
    assert r.status == "solved"
    check_solution(M, q, r.z)
    assert r.iterations <= 50 * (n + 1)


def test_degenerate_cyclic_example():
    M = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 2.0], [2.0, 0.0, 1.0]])
    q = -np.ones(3)
    r = lemke(M, q)
    assert r.status == "solved"
    np.testing.assert_allclose(r.z, np.full(3, 1 / 3), atol=1e-14)


def test_trivial_and_infeasible():
    M = np.array([[2.0, -1.0], [0.5, 1.0]])
    r = lemke(M, np.array([1.0, 0.0]))
    assert r.status == "solved" and r.method == "trivial" and np.all(r.z == 0)
    # w = -z - 1 < 0 for every z >= 0: no solution
    bad = lemke(-np.eye(2), -np.ones(2))
    assert bad.status == "ray_termination" and not bad.success
    assert lcp_milp(-np.eye(2), -np.ones(2)).status == "infeasible"
    assert solve_lcp(-np.eye(2), -np.ones(2), method="auto").status == "infeasible"


def test_iteration_limit_is_reported():
    rng = np.random.default_rng(5)
    A = rng.standard_normal((10, 10))
    M = A @ A.T + np.eye(10)
    r = lemke(M, -np.ones(10), max_iter=2)
    assert r.status == "max_iterations" and not r.success


def _paper_lcp():
    """The paper example's LCP (O = 40): HiGHS needs 2698 branch-and-bound nodes for it."""
    from ilqg_envs.core.gne import gne_linearization
    from ilqg_envs.scenarios.linear_gaussian import paper_linear_game

    lin = gne_linearization(paper_linear_game(seed=0))
    return -lin.C_tilde, -lin.d_tilde


def test_milp_stops_at_its_node_limit_the_same_way_every_time():
    """A node limit (not a clock) bounds the MILP: below what the problem needs it reports
    "node_limit", twice alike, and never a wrong solution."""
    M, q = _paper_lcp()
    a, b = lcp_milp(M, q, node_limit=20), lcp_milp(M, q, node_limit=20)
    assert a.status == b.status == "node_limit" and not a.success
    assert a.iterations == b.iterations and np.array_equal(a.z, b.z)


def test_milp_time_limit_raises_saying_what_it_reached():
    from ilqg_envs.errors import SolverError, SolverTimeoutError

    M, q = _paper_lcp()
    with pytest.raises(SolverTimeoutError, match="gave up at the time limit of 0.001 s") as info:
        lcp_milp(M, q, time_limit=1e-3)  # thousands of nodes cannot fit in a millisecond
    assert isinstance(info.value, SolverError) and info.value.limit == 1e-3
    assert set(info.value.reached) == {"nodes", "feasible_point"}
    with pytest.raises(ConfigError, match="node_limit: expected an int >= 1, found 0"):
        lcp_milp(M, q, node_limit=0)
    with pytest.raises(ConfigError, match="time_limit: expected None or a number > 0"):
        lcp_milp(M, q, time_limit=-1.0)


def test_input_validation():
    with pytest.raises(
        GameDimensionError, match=r"M: expected a square matrix \(n, n\), found shape \(2, 3\)"
    ):
        lemke(np.ones((2, 3)), np.ones(2))
    with pytest.raises(GameDimensionError, match=r"q: expected shape \(2,\), found \(3,\)"):
        lemke(np.eye(2), np.ones(3))
    with pytest.raises(InvalidGameError, match="q: expected finite values"):
        lemke(np.eye(2), np.array([1.0, np.nan]))
    with pytest.raises(InvalidGameError, match="M: expected finite values"):
        lcp_milp(np.array([[np.inf, 0], [0, 1]]), np.ones(2))
    with pytest.raises(
        ConfigError, match="method: expected 'lemke', 'milp' or 'auto', found 'pivot'"
    ):
        solve_lcp(np.eye(2), np.ones(2), method="pivot")


# ---- the fast path against the implementation it replaced ------------------------------------------
# The Lemke of ilqg_envs before the speed work (tableau pivots on every row, the lexicographic keys
# as a list of tableau columns, the final basis re-solved as one n x n system), kept verbatim here
# as the oracle: the fast path must pivot the same way and return the same z.


def _reference_lexmin_rows(cand, col, keys, tie, prefer=None):
    for k, key in enumerate(keys):
        ratios = key[cand] / col[cand]
        mn = ratios.min()
        cand = cand[ratios <= mn + tie * max(1.0, abs(mn))]
        if k == 0 and prefer is not None and prefer in cand:
            return int(prefer)
        if cand.size == 1:
            return int(cand[0])
    return int(cand[0])


def _reference_pivot(tab, r, c):
    tab[r] /= tab[r, c]
    col = tab[:, c].copy()
    col[r] = 0.0
    tab -= np.outer(col, tab[r])


def _reference_lemke(M, q, pivot_tol=1e-11, tie_tol=1e-10):
    """(status, z, basis, pivots) of the previous implementation."""
    n = q.size
    if n == 0 or np.all(q >= 0):
        return "solved", np.zeros(n), None, 0
    max_iter = 50 * (n + 1)
    scale = max(1.0, float(np.abs(M).max()), float(np.abs(q).max()))
    tab = np.zeros((n, 2 * n + 2))
    tab[:, :n] = np.eye(n)
    tab[:, n : 2 * n] = -M / scale
    tab[:, 2 * n] = -1.0
    tab[:, 2 * n + 1] = q / scale
    basis = np.arange(n)
    z0 = 2 * n
    r = _reference_lexmin_rows(
        np.arange(n), np.ones(n), [tab[:, 2 * n + 1]] + [tab[:, k] for k in range(n)], tie_tol
    )
    leaving = basis[r]
    _reference_pivot(tab, r, z0)
    basis[r] = z0
    status, it = "max_iterations", 1
    while it < max_iter:
        entering = leaving + n if leaving < n else leaving - n
        col = tab[:, entering]
        cand = np.flatnonzero(col > pivot_tol * max(np.abs(col).max(), 1e-300))
        if cand.size == 0:
            status = "ray_termination"
            break
        z0_row = np.flatnonzero(basis == z0)
        prefer = int(z0_row[0]) if z0_row.size else None
        keys = [tab[:, 2 * n + 1]] + [tab[:, k] for k in range(n)]
        r = _reference_lexmin_rows(cand, col, keys, tie_tol, prefer)
        leaving = basis[r]
        _reference_pivot(tab, r, entering)
        basis[r] = entering
        it += 1
        if leaving == z0:
            status = "solved"
            break
    z = np.zeros(n)
    zmask = (basis >= n) & (basis < 2 * n)
    if status == "solved":
        full = np.hstack([np.eye(n), -M])
        xB = np.linalg.solve(full[:, basis], q)
        z[basis[zmask] - n] = xB[zmask]
        z = np.maximum(z, 0.0)
    else:
        z[basis[zmask] - n] = np.maximum(tab[zmask, 2 * n + 1] * scale, 0.0)
    return status, z, tuple(int(b) for b in basis), it


def _degenerate_lcps(rng, count):
    """Random LCPs built to tie: small integer M (general, P-matrix or copositive), integer q with zeros
    and repeats, and planted solutions with degenerate pairs (z_i = w_i = 0)."""
    for k in range(count):
        n = int(rng.integers(1, 16))
        kind = k % 4
        if kind == 0:  # general integer matrix, ties everywhere
            M = rng.integers(-2, 3, (n, n)).astype(float)
            q = rng.integers(-2, 2, n).astype(float)
        elif kind == 1:  # P-matrix, q in {-1, 0}
            M = np.eye(n) + np.triu(rng.integers(-2, 3, (n, n)), 1).astype(float)
            p = rng.permutation(n)
            M = M[np.ix_(p, p)]
            q = -rng.integers(0, 2, n).astype(float)
        elif kind == 2:  # nonnegative (copositive) integer matrix, repeated q
            M = rng.integers(0, 3, (n, n)).astype(float)
            q = -np.repeat(rng.integers(0, 3, 1), n).astype(float)
        else:  # planted degenerate solution of a PSD matrix
            A = rng.integers(-1, 2, (n, n)).astype(float)
            M = A @ A.T + np.eye(n)
            z = np.where(rng.random(n) < 0.4, rng.integers(1, 3, n), 0).astype(float)
            w = np.where((z == 0) & (rng.random(n) < 0.5), rng.integers(1, 3, n), 0).astype(float)
            q = w - M @ z
        yield M, q


def test_lemke_fast_path_matches_the_previous_implementation_on_degenerate_lcps():
    rng = np.random.default_rng(20)
    seen = set()
    for M, q in _degenerate_lcps(rng, 240):
        status, z_ref, basis_ref, it_ref = _reference_lemke(M, q)
        r = lemke(M, q)
        seen.add(status)
        assert r.status == status
        if status == "solved" and basis_ref is None:
            assert r.method == "trivial" and np.all(r.z == 0)
            continue
        assert r.basis == basis_ref and r.iterations == it_ref  # the same pivots
        np.testing.assert_allclose(r.z, z_ref, rtol=1e-12, atol=1e-12 * (1 + np.abs(z_ref).max()))
        if status == "solved":
            check_solution(M, q, r.z)
    assert {"solved", "ray_termination"} <= seen


def test_lemke_fast_path_matches_milp_on_degenerate_p_matrices():
    """Independent oracle: a P-matrix LCP has one solution, which the MILP finds by branch and bound."""
    rng = np.random.default_rng(21)
    for _ in range(12):
        n = int(rng.integers(2, 9))
        M = np.eye(n) + np.triu(rng.integers(-2, 3, (n, n)), 1).astype(float)
        p = rng.permutation(n)
        M = M[np.ix_(p, p)]
        q = -rng.integers(0, 2, n).astype(float)
        a, b = lemke(M, q), lcp_milp(M, q)
        assert a.status == b.status == "solved"
        np.testing.assert_allclose(a.z, b.z, atol=1e-8 * (1 + np.abs(b.z).max()))
