"""Algorithm 1 (identify): success is what the identified costs REPRODUCE after re-solving.

Oracles: the expert's own costs satisfy M_t^i theta = 0 (an independent check of the derived
M); re-solving the identified game (solve_nash / solve_gne) must give back the observed policy,
mean states and inputs; the identified game's equilibrium must satisfy the constraints.
"""

import numpy as np
import pytest

from ilqg_envs.core.evaluate import closed_loop
from ilqg_envs.core.game import AffineStrategy, SharedConstraints
from ilqg_envs.core.gne import solve_gne
from ilqg_envs.core.inverse import identify, reproduction_errors, stage_matrix
from ilqg_envs.core.inverse.stage_problems import stage_problem
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.errors import ConfigError, GameDimensionError
from ilqg_envs.scenarios.linear_gaussian import paper_linear_game, random_game

TOL = 1e-9  # the re-solved equilibrium against the observation (relative)
# The joint fallback is one interior-point problem per player (cvxpy/Clarabel), exact to that
# solver's tolerance only: on the ill-conditioned game of its test (gains ~150) the re-solved mean
# states deviate by ~1.5e-8.
JOINT_TOL = 1e-7


def cases(n_cases, seed):
    """(N, n, m_i, T, seed) with several N, n, m_i, T."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_cases):
        N = int(rng.integers(1, 4))
        n = int(rng.integers(2, 6))
        m = [int(rng.integers(1, min(3, n) + 1)) for _ in range(N)]
        T = int(rng.integers(2, 11))
        out.append((N, n, m, T, 1000 * seed + k))
    return out


UNCONSTRAINED = cases(30, 1)
CONSTRAINED = cases(30, 2)


def assert_reproduces(ident, tol=TOL):
    rep = reproduction_errors(ident)
    assert rep["policy"] <= tol and rep["mean_states"] <= tol and rep["inputs"] <= tol, rep
    return rep


def test_expert_costs_lie_in_the_null_space_of_the_derived_M():
    for N, n, m, T, seed in UNCONSTRAINED[:10]:
        game = random_game(N, n, m, T, seed=seed)
        sol = solve_nash(game)
        st, dyn, c = sol.strategy, game.dynamics, game.costs
        F, beta = closed_loop(dyn, st)
        for i in range(N):
            P, z = sol.P[i], sol.zeta[i]
            for t in range(T, 0, -1):
                if t == T:
                    Delta, Omega = np.zeros((n, n)), np.zeros(n)
                else:
                    K, a, R = st.K[i][t], st.alpha[i][t], c.R[i][t]
                    Delta = F[t].T @ P[t + 1] @ F[t] + K.T @ R @ K
                    Omega = F[t].T @ z[t + 1] - 2 * F[t].T @ P[t + 1] @ beta[t] + 2 * K.T @ R @ a
                M = stage_matrix(
                    F[t - 1],
                    beta[t - 1],
                    st.K[i][t - 1],
                    st.alpha[i][t - 1],
                    dyn.B[i][t - 1],
                    Delta,
                    Omega,
                )
                theta = np.concatenate(
                    [c.Q[i][t - 1].ravel("F"), c.l[i][t - 1], c.R[i][t - 1].ravel("F"), [1.0]]
                )
                assert np.linalg.norm(M @ theta) <= 1e-12 * np.linalg.norm(M) * np.linalg.norm(
                    theta
                )
                # and a wrong cost (doubled R only) is not in it
                bad = theta.copy()
                bad[n * n + n : -1] *= 2
                assert np.linalg.norm(M @ bad) > 1e-6 * np.linalg.norm(M) * np.linalg.norm(bad)


@pytest.mark.parametrize("N,n,m,T,seed", UNCONSTRAINED)
def test_unconstrained_identification_reproduces_the_equilibrium(N, n, m, T, seed):
    game = random_game(N, n, m, T, seed=seed)
    ident = identify(game.dynamics, solve_nash(game).strategy)
    assert ident.success, ident.message
    assert ident.qp_residuals.max() <= 1e-8 and np.all(ident.qp_status == "optimal")
    assert ident.lam.shape == (0,) and ident.dual_method == "none"
    assert_reproduces(ident)


@pytest.mark.parametrize("N,n,m,T,seed", CONSTRAINED)
def test_constrained_identification_reproduces_the_gne(N, n, m, T, seed):
    game = random_game(
        N, n, m, T, seed=seed, constrained=True, n_constraints=int(1 + seed % min(T, 4))
    )
    gne = solve_gne(game)
    ident = identify(game.dynamics, gne.strategy, game.constraints)
    assert ident.success, ident.message
    assert ident.qp_residuals.max() <= 1e-8
    assert ident.lcp_residual <= 1e-8
    assert np.all(ident.lam >= 0) and np.all(ident.lam[~ident.active] == 0)
    np.testing.assert_array_equal(ident.active, gne.active)
    rep = assert_reproduces(ident)
    resolved = rep["solution"]
    assert resolved.feasibility_residual <= 1e-8 and resolved.complementarity_residual <= 1e-8
    # the identified l and lambda recombine to the identified lbar
    shift = np.einsum("o,otn->tn", ident.lam, game.constraints.C)
    for i in range(N):
        np.testing.assert_allclose(ident.costs.l[i] + shift, ident.lbar[i], atol=1e-12)


def test_paper_example_box_set_and_both_dual_steps_reproduce():
    game = paper_linear_game(seed=3)
    gne = solve_gne(game)
    ident = identify(game.dynamics, gne.strategy, game.constraints)
    assert (
        ident.success and ident.constraint_set == "box"
    )  # the paper's set suffices for diagonal costs
    assert_reproduces(ident)
    paper = ident.with_dual("paper")
    assert (
        paper.dual_method == "paper"
        and paper.dual_status == "lcp_solved"
        and paper.lcp_residual <= 1e-10
    )
    assert_reproduces(paper)  # l = 0 and every constraint active: the paper's assumption holds
    np.testing.assert_allclose(
        identify(game.dynamics, gne.strategy, game.constraints, dual="paper").lam,
        paper.lam,
        atol=1e-12,
    )


def singular_q_game(seed):
    """A coupled game in which player 0 weighs only the first two states (Q PSD, singular)."""
    game = random_game(3, 4, [1, 2, 1], 8, seed=seed)
    Q = [np.array(q) for q in game.costs.Q]
    rng = np.random.default_rng(seed)
    V = rng.standard_normal((2, 2))
    Q[0] = np.zeros_like(Q[0])
    Q[0][:, :2, :2] = V @ V.T + 0.1 * np.eye(2)
    return game.replace(costs=game.costs.replace(Q=Q))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_psd_singular_q_is_reproduced_by_the_default_and_fails_with_the_box(seed):
    game = singular_q_game(seed)
    strategy = solve_nash(game).strategy
    ident = identify(game.dynamics, strategy)
    assert ident.success and ident.constraint_set == "psd"
    assert_reproduces(ident)
    box = identify(game.dynamics, strategy, constraint_set="box")
    assert not box.success and box.constraint_set == "box"
    assert box.qp_relative_residuals.max() > 1e-4
    assert "not explained" in box.message


def unexplainable_policy():
    """(game, a random policy of it): no quadratic cost explains it."""
    game = random_game(2, 3, 1, 6, seed=7)
    rng = np.random.default_rng(0)
    fake = AffineStrategy(
        [rng.standard_normal((6, 1, 3)) for _ in range(2)],
        [rng.standard_normal((6, 1)) for _ in range(2)],
    )
    return game, fake


def test_a_random_policy_is_reported_as_unexplained():
    game, fake = unexplainable_policy()
    ident = identify(game.dynamics, fake)
    assert not ident.success
    assert ident.qp_relative_residuals.max() > 1e-3 and np.all(np.isfinite(ident.qp_residuals))
    assert "stage QP(s) not explained" in ident.message and "at t = " in ident.message
    assert "\n" not in ident.message  # one line
    # the costs are still valid (Q >= 0, R > 0) and say honestly that they do not reproduce the policy
    assert reproduction_errors(ident)["policy"] > 1e-2


def test_a_failed_stage_solve_names_the_stage_players_and_status(monkeypatch):
    """A policy Newton cannot explain goes to the conic solver; when the paper's QP fails too,
    the error says where (t, players) and what the solver said."""
    import ilqg_envs.core.inverse.stage_problems as sp
    from ilqg_envs.errors import SolverError

    monkeypatch.setattr(sp.StageProblem, "solve", lambda self, *a, **k: (None, "injected_status"))
    game, fake = unexplainable_policy()
    with pytest.raises(SolverError, match=r"t = 6 \(psd constraints, players \[.*\]\).*injected"):
        identify(game.dynamics, fake, constraint_set="psd", joint_fallback=False)


def test_infeasible_observation_is_reported():
    game = paper_linear_game(0)
    free = solve_nash(game.replace(constraints=None)).strategy  # violates the ordering constraints
    ident = identify(game.dynamics, free, game.constraints)
    assert not ident.success and "violates constraint rows" in ident.message


def test_dual_step_ours_always_reproduces_the_papers_not_always():
    """Random constrained games with nonzero true l and some inactive constraints."""
    total, ours, paper = 0, 0, 0
    for k in range(12):
        game = random_game(2 + k % 2, 3, 1, 6, seed=500 + k, constrained=True, n_constraints=4)
        gne = solve_gne(game)
        if gne.active.all():
            continue  # want some inactive rows
        total += 1
        ident = identify(game.dynamics, gne.strategy, game.constraints)
        ours += max(v for key, v in reproduction_errors(ident).items() if key != "solution") <= TOL
        try:
            rep = reproduction_errors(ident.with_dual("paper"))
            paper += max(v for key, v in rep.items() if key != "solution") <= TOL
        except Exception:
            pass
    assert total >= 8
    assert ours == total
    assert paper < total  # the paper's LCP (implicit l = 0) misses some


def test_stage_problems_are_dpp_and_built_once():
    a = stage_problem(3, (1, 1, 1), "box")
    assert a is stage_problem(3, (1, 1, 1), "box")
    assert a.problem.is_dcp(dpp=True) and stage_problem(3, (1, 2), "psd").problem.is_dcp(dpp=True)


def test_options_tau_and_solver_selection():
    game = paper_linear_game(1, constrained=False)
    strategy = solve_nash(game).strategy
    ident = identify(game.dynamics, strategy, tau=2.0, constraint_set="psd")
    assert ident.options.tau == 2.0 and ident.constraint_set == "psd" and ident.success
    assert ident.game().constraints is None
    assert min(np.linalg.eigvalsh(r).min() for r in ident.costs.R) >= 2.0 - 1e-6  # R >= tau I
    assert_reproduces(ident)
    # a first-order solver is selectable; whatever it reaches, the result says so honestly
    scs = identify(
        game.dynamics,
        strategy,
        constraint_set="psd",
        solver="SCS",
        solver_options=dict(max_iters=2000),
    )
    assert set(scs.qp_status.ravel()) <= {"optimal", "optimal_inaccurate"}
    assert scs.success == (scs.qp_relative_residuals.max() <= scs.options.residual_tol)
    assert scs.success or reproduction_errors(scs)["policy"] > TOL


def test_input_validation():
    game = paper_linear_game(0)
    st = solve_gne(game).strategy
    short = AffineStrategy([k[:5] for k in st.K], [a[:5] for a in st.alpha])
    with pytest.raises(GameDimensionError, match="strategy: expected horizon T = 20, found 5"):
        identify(game.dynamics, short)
    with pytest.raises(
        GameDimensionError, match="dynamics: expected LinearGaussianDynamics, found LQGame"
    ):
        identify(game, st)
    with pytest.raises(GameDimensionError, match="constraints.C: expected n = 3 states, found 2"):
        identify(game.dynamics, st, SharedConstraints(np.zeros((1, 20, 2)), np.zeros(1)))
    with pytest.raises(ConfigError, match=r"identify: unknown option\(s\) \['taus'\]"):
        identify(game.dynamics, st, taus=1.0)
    with pytest.raises(ConfigError, match="tau: expected a finite number > 0, found -1"):
        identify(game.dynamics, st, tau=-1)
    with pytest.raises(ConfigError, match="constraint_set: expected one of"):
        identify(game.dynamics, st, constraint_set="sdp")
    with pytest.raises(ConfigError, match="dual: expected one of"):
        identify(game.dynamics, st, dual="lcp")
    with pytest.raises(ConfigError, match="solver: expected one of the installed cvxpy solvers"):
        identify(game.dynamics, st, solver="NOPE")


def test_joint_fallback_when_the_backward_pass_gets_stuck():
    """An ill-conditioned coupled game (gains up to ~150) where the backward pass's choice at t = 7
    can leave no admissible cost at t = 6; identifying all stages at once does."""
    from ilqg_envs.core.inverse import IdentifyOptions
    from ilqg_envs.core.inverse.identification import finish_identification
    from ilqg_envs.core.inverse.joint import solve_joint

    game = random_game(2, 3, [1, 1], 8, seed=10077, constrained=True, n_constraints=4)
    gne = solve_gne(game)
    ident = identify(game.dynamics, gne.strategy, game.constraints)
    assert ident.success and ident.qp_relative_residuals.max() <= 1e-8
    assert_reproduces(ident, JOINT_TOL if ident.stage_method == "joint" else TOL)
    # Whether the backward pass gets stuck depends on the interior-point path (before every solve
    # started cold it differed between test orders); when it is stuck the default must have used the
    # joint problem,
    stuck = identify(game.dynamics, gne.strategy, game.constraints, joint_fallback=False)
    if not stuck.success:
        assert stuck.stage_method == "backward"
        assert ident.stage_method == "joint" and ident.constraint_set == "psd"
    # and the joint problem on its own always explains the policy.
    opts = IdentifyOptions.from_kwargs({})
    joint = finish_identification(
        game.dynamics,
        gne.strategy,
        game.constraints,
        opts,
        solve_joint(game.dynamics, gne.strategy, opts, "psd"),
    )
    assert joint.success and joint.stage_method == "joint"
    assert_reproduces(joint, JOINT_TOL)


# ----------------------------------------------------------------------------------------------
# the same answer every time: identify's result does not depend on what was identified before

_ORDER_GAME = dict(N=2, n=3, m=[1, 1], T=8, seed=10077, constrained=True, n_constraints=4)


def _order_target():
    """The identification of an ill-conditioned coupled game whose interior-point path is sensitive
    (the game of test_joint_fallback_when_the_backward_pass_gets_stuck), as one flat vector."""
    g = _ORDER_GAME
    game = random_game(
        g["N"],
        g["n"],
        g["m"],
        g["T"],
        seed=g["seed"],
        constrained=True,
        n_constraints=g["n_constraints"],
    )
    r = identify(game.dynamics, solve_gne(game).strategy, game.constraints, joint_fallback=False)
    parts = list(r.costs.Q) + list(r.lbar) + list(r.costs.R) + [r.lam, r.qp_relative_residuals]
    return np.concatenate([np.ravel(p) for p in parts]), (
        r.success,
        r.stage_method,
        r.constraint_set,
    )


def _unrelated_identifications():
    """Identifications of other games: same shape (box and psd), other shapes, a constrained one."""
    for seed in range(3):
        g = random_game(2, 3, [1, 1], 8, seed=seed, constrained=True, n_constraints=4)
        identify(g.dynamics, solve_gne(g).strategy, g.constraints)
    for seed, kind in ((0, "psd"), (1, "box")):
        g = random_game(3, 2, [1, 2, 1], 5, seed=seed)
        identify(g.dynamics, solve_nash(g).strategy, constraint_set=kind)
    g = paper_linear_game(0)
    identify(g.dynamics, solve_gne(g).strategy, g.constraints)


def _close(a, b, rtol=1e-9):
    return np.abs(a - b).max() <= rtol * max(np.abs(b).max(), 1e-300)


def test_identify_does_not_depend_on_call_order(tmp_path):
    """Run first in a fresh process, run here (after whatever ran before), and run after a batch of
    unrelated identifications: the same costs, dual and residuals to round-off (1e-9 relative).
    Before every stage solve started cold (cvxpy reused Clarabel's solver object, keeping the first
    data's equilibration), the batch moved this result by ~2% and could flip ``success``."""
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "fresh.npy"
    code = (
        "import sys, numpy as np; import test_inverse as t; "
        "v, meta = t._order_target(); np.save(sys.argv[1], v); print(meta)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parent,
    )  # `python -c` imports from its working folder
    assert proc.returncode == 0, proc.stderr
    fresh = np.load(out)
    here, meta_here = _order_target()
    _unrelated_identifications()
    after, meta_after = _order_target()
    assert proc.stdout.strip() == str(meta_here) == str(meta_after)
    assert fresh.shape == here.shape == after.shape
    assert _close(here, fresh) and _close(after, fresh), (
        np.abs(here - fresh).max(),
        np.abs(after - fresh).max(),
    )


def test_cached_stage_problems_solve_cold():
    """The cached problems are solved without a warm start, whatever the caller's solver options."""
    from ilqg_envs.core.inverse.stage_problems import solve_options

    assert solve_options(None) == {"warm_start": False}
    assert solve_options({"max_iter": 50, "warm_start": True}) == {
        "max_iter": 50,
        "warm_start": False,
    }


def test_identify_and_solve_gne_run_blas_on_one_thread_and_restore_the_setting(monkeypatch):
    """The speed measure of ilqg_envs.core.threads: inside identify (its stage pass) and solve_gne (its
    LCP), every BLAS library threadpoolctl sees runs one thread, and the caller's setting (2 here)
    is back afterwards."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import ilqg_envs.core.gne as gne_module
    import ilqg_envs.core.inverse.identification as ident

    def blas_threads():  # {library path: threads}
        return {
            i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"
        }

    seen = []

    def spy(fn):
        def wrapped(*a, **k):
            seen.append((fn.__name__, max(blas_threads().values())))
            return fn(*a, **k)

        return wrapped

    monkeypatch.setattr(ident, "solve_stages", spy(ident.solve_stages))
    monkeypatch.setattr(gne_module, "solve_lcp", spy(gne_module.solve_lcp))
    game = random_game(2, 3, 1, 4, seed=3, constrained=True, n_constraints=3)
    with threadpool_limits(2, user_api="blas"):
        before = blas_threads()
        sol = solve_gne(game)
        ident_result = identify(game.dynamics, sol.strategy, game.constraints, constraint_set="psd")
        after = blas_threads()
    assert max(before.values()) == 2  # (a single-threaded build stays at 1)
    assert {
        lib: after[lib] for lib in before
    } == before  # libraries loaded during the call are new, not restored
    assert {name for name, _ in seen} == {"solve_stages", "solve_lcp"}
    assert all(threads == 1 for _, threads in seen), seen
    assert ident_result.success


# ---- the direct PSD stage problems (ilqg_envs.core.inverse.direct_psd) ----------------------------


def _stage_one_matrices(game, strategy):
    """The N stage matrices M_T^i of the last stage (no later stage involved)."""
    from ilqg_envs.core.inverse import stage_matrix as sm

    dyn = game.dynamics
    F, beta = closed_loop(dyn, strategy)
    n, T = dyn.n_states, dyn.T
    return [
        sm(
            F[T - 1],
            beta[T - 1],
            strategy.K[i][T - 1],
            strategy.alpha[i][T - 1],
            dyn.B[i][T - 1],
            np.zeros((n, n)),
            np.zeros(n),
        )
        for i in range(dyn.n_players)
    ]


@pytest.mark.parametrize("N,n,m,T,seed", UNCONSTRAINED[:8])
def test_direct_psd_stage_problem_matches_an_independent_cvxpy_formulation(N, n, m, T, seed):
    """The direct Clarabel problem and a cvxpy one written here from the definition (min ||theta||
    s.t. M [theta; 1] = 0, Q >= 0, R >= tau I) reach the same optimal value; the direct solution
    is feasible (exactly symmetric, in the cones, M theta ~ 0)."""
    import cvxpy as cp

    from ilqg_envs.core.inverse.direct_psd import solve_exact_psd

    game = random_game(N, n, m, T, seed=seed)
    Ms = _stage_one_matrices(game, solve_nash(game).strategy)
    sols, status = solve_exact_psd(Ms, n, m, 1.0, threads=1)
    assert status == "optimal"
    for M, mi, (Q, lb, R) in zip(Ms, m, sols):
        M = M / np.linalg.norm(M)
        Qv, lv, Rv = (
            cp.Variable((n, n), symmetric=True),
            cp.Variable(n),
            cp.Variable((mi, mi), symmetric=True),
        )
        th = cp.hstack([cp.vec(Qv, order="F"), lv, cp.vec(Rv, order="F")])
        ref = cp.Problem(
            cp.Minimize(cp.norm(th)),
            [M[:, :-1] @ th + M[:, -1] == 0, Qv >> 0, Rv - np.eye(mi) >> 0],
        )
        ref.solve(solver="SCS", eps=1e-9, max_iters=200_000)  # another solver, too
        assert ref.status == "optimal"
        theta = np.concatenate([Q.ravel("F"), lb, R.ravel("F")])
        assert abs(np.linalg.norm(theta) - ref.value) <= 1e-5 * ref.value
        assert np.array_equal(Q, Q.T) and np.array_equal(R, R.T)
        assert np.linalg.eigvalsh(Q).min() >= -1e-7 and np.linalg.eigvalsh(R).min() >= 1.0 - 1e-7
        assert np.linalg.norm(M @ np.append(theta, 1.0)) <= 1e-7


def test_identify_gives_the_same_costs_on_one_thread_and_on_several():
    """Players solved in parallel threads or one after the other: bitwise the same identification."""
    game = random_game(3, 4, [2, 1, 2], 6, seed=5, constrained=True, n_constraints=2)
    st = solve_gne(game).strategy
    a = identify(game.dynamics, st, game.constraints, constraint_set="psd", threads=1)
    b = identify(game.dynamics, st, game.constraints, constraint_set="psd", threads=3)
    assert a.success and b.success
    for x, y in zip(a.costs.Q + a.costs.l + a.costs.R, b.costs.Q + b.costs.l + b.costs.R):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.lam, b.lam)


def test_solver_options_send_the_psd_stage_problems_through_cvxpy(monkeypatch):
    """With the conic stage solver, caller-given solver options must reach the solver, so the
    direct path (which takes none) is not used; without options it is."""
    import ilqg_envs.core.inverse.stage_problems as sp_module

    calls = []
    real = sp_module.solve_exact_psd
    monkeypatch.setattr(
        sp_module, "solve_exact_psd", lambda *a, **k: calls.append(1) or real(*a, **k)
    )
    game = random_game(2, 3, [1, 1], 3, seed=2)
    st = solve_nash(game).strategy
    conic = dict(constraint_set="psd", stage_solver="conic")
    with_opts = identify(game.dynamics, st, **conic, solver_options={"max_iter": 300})
    assert with_opts.success and not calls
    plain = identify(game.dynamics, st, **conic)
    assert plain.success and len(calls) == 3  # one call per stage
    assert_reproduces(with_opts) and assert_reproduces(plain)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_identify_rejects_a_bad_thread_count(bad):
    game = random_game(1, 2, [1], 2, seed=0)
    with pytest.raises(ConfigError, match="threads"):
        identify(game.dynamics, solve_nash(game).strategy, threads=bad)
