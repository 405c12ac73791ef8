"""LCP solvers: Lemke with lexicographic anti-cycling and the MILP cross-check.

Oracles: planted solutions (z*, w* complementary, q = w* - M z*), uniqueness for P-matrices,
and residuals recomputed here from M, q, z.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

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
        M = A @ A.T + 0.1 * np.eye(n) if kind == "spd" else A @ A.T / n + 0.1 * np.eye(n) + (A - A.T)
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


def test_input_validation():
    with pytest.raises(GameDimensionError, match=r"M: expected a square matrix \(n, n\), found shape \(2, 3\)"):
        lemke(np.ones((2, 3)), np.ones(2))
    with pytest.raises(GameDimensionError, match=r"q: expected shape \(2,\), found \(3,\)"):
        lemke(np.eye(2), np.ones(3))
    with pytest.raises(InvalidGameError, match="q: expected finite values"):
        lemke(np.eye(2), np.array([1.0, np.nan]))
    with pytest.raises(InvalidGameError, match="M: expected finite values"):
        lcp_milp(np.array([[np.inf, 0], [0, 1]]), np.ones(2))
    with pytest.raises(ConfigError, match="method: expected 'lemke', 'milp' or 'auto', found 'pivot'"):
        solve_lcp(np.eye(2), np.ones(2), method="pivot")
