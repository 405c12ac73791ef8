"""The paper's Example 1 made measurable: identification in the chance-constrained intersection.

    python scripts/reproduce_example1.py            # full run
    python scripts/reproduce_example1.py --quick    # smoke run (fewer Monte Carlo rollouts)

Pipeline (``docs/scenarios.md``, "The chance-constrained intersection"):

1. the chance-constrained intersection game (``intersection_scenario(constrained=True, delta,
   radius)``: 3 pairs x T = 50 shared rows, soft proximity cost off) and its generalized Nash
   equilibrium (``solve_gne``): the true active rows and the true shared dual lambda;
2. Monte Carlo of the equilibrium: the violation frequency of every row's linearised collision
   constraint n'(p^i - p^j) >= r in the linear game (guaranteed <= delta) and, for comparison, in the
   nonlinear (RK4) world (not guaranteed);
3. Algorithm 1 (``identify``) on the observed equilibrium policy: the identified augmented linear
   terms lbar^i = c_i (l^i + C'lambda), each player's costs up to its own scale c_i;
4. identification with the cost structure known (:func:`structured_identify`): the modeller
   knows each car's cost *features* (goal tracking on (p_x, p_y, theta, v) after step 20, speed,
   wall; ``cost_expansion``) and its input weight, not the feature weights nor lambda.  Every
   player's feedback Nash conditions at the observed policy are linear in (weights, lambda)
   (:func:`policy_residual`), so non-negative least squares over all 150 rows recovers the weights
   and lambda, hence *which* rows are active (the support of lambda) from the policy alone.
   ``identify`` (general costs) explains the same policy with other costs: its lambda is not
   identifiable (lbar = l + C'lambda with l free, each player up to its own scale), which the
   result shows;
5. "turned because of its goal" vs "because a constraint was active": each car's mean path under
   the goal-only game (the identified weights, no constraints) against its equilibrium path; the
   displacement between them is what the active constraints caused.  Compared with the same split
   of the true game, and with the split ``identify``'s general costs and dual imply.

Outputs in ``--out`` (default ``results/example1/``): ``example1.png`` (each car's path, the
goal-only paths, the active constraint times; the recovered lambda against the true),
``example1.json`` (every number, the configuration, version and commit) and ``lambda.csv``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
from scipy.optimize import nnls

from baselines.config import ExperimentConfig, param
from baselines.plotting import pyplot, save_figure
from baselines.results import run_metadata, write_csv, write_json
from ilqg_envs import identify, solve_gne
from ilqg_envs.core.evaluate import propagate
from ilqg_envs.core.game import LQGame, QuadraticCosts
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.errors import ConfigError
from ilqg_envs.scenarios.intersection import intersection_scenario

#: A car "turned because a constraint was active" when the constraints move its mean path by more
#: than this (m) at some time.
DISPLACEMENT_THRESHOLD = 0.05


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the run depends on (recorded in the result file)."""

    QUICK: ClassVar[dict] = dict(mc_rollouts=2000, world_rollouts=200)
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("results/example1", "output folder")
    seed: int = param(0, "Monte Carlo seed", min=0)
    delta: float = param(0.05, "violation probability per constraint row", gt=0.0)
    radius: float = param(1.0, "distance the chance constraint keeps [m]", gt=0.0)
    constraint_set: str = param("psd", "identify's constraint set", choices=("auto", "box", "psd"))
    mc_rollouts: int = param(20000, "Monte Carlo rollouts of the linear game", min=100)
    world_rollouts: int = param(2000, "rollouts of the nonlinear RK4 world", min=100)

    def check(self) -> None:
        if not self.delta < 0.5:
            raise ConfigError(f"delta: expected a number in (0, 0.5), found {self.delta!r}")
        if not np.isfinite(self.radius):
            raise ConfigError(f"radius: expected a finite number > 0, found {self.radius!r}")


@dataclass(frozen=True, eq=False)
class Result:
    """What the run measured.  Arrays: O = 150 rows (pair-major, ``scenario.chance.pairs``), N = 3 cars.

    Attributes:
        true_active: (O,) bool, the GNE's active rows.  true_lam: (O,) its dual.
        identify_active: (O,) ``identify``'s active rows (from the observed mean).  identify_lam: (O,)
            its dual step, in its own (player 1) scale.  identify_success, identify_method.
        structured_lam: (O,) lambda of :func:`structured_identify` (true cost units).
        structured_active: (O,) its support (lambda > 1e-6 max lambda).  active_match: equal to
            the true active rows.  lam_rel_error: max over true active rows of the relative error.
        weights, true_weights: (N, F) feature weights (identified, true).  structured_residual.
        displacement_true / _structured / _identify: (N,) max_t ||GNE mean path - goal-only mean
            path|| per car (m) for the true costs, the structured identification and ``identify``.
        turned_true / _structured / _identify: (N,) bool, displacement > DISPLACEMENT_THRESHOLD.
        violation_linear: (O,) Monte Carlo violation frequency of the linearised collision constraint
            in the linear game; violation_world: in the nonlinear RK4 world; violation_se:
            sqrt(delta (1 - delta) / R) of the linear-game estimate.
        seconds: wall times of solve_gne, identify and structured_identify (single calls on a
            loaded machine: not a benchmark).
        paths: absolute mean positions (T+1, N, 2): "gne", "goal_true", "goal_structured",
            "goal_identify".  active_times: [(pair (i, j), k)] of the true active rows (x_k).
    """

    config: Config
    true_active: np.ndarray
    true_lam: np.ndarray
    identify_active: np.ndarray
    identify_lam: np.ndarray
    identify_success: bool
    identify_method: str
    structured_lam: np.ndarray
    structured_active: np.ndarray
    active_match: bool
    lam_rel_error: float
    weights: np.ndarray
    true_weights: np.ndarray
    structured_residual: float
    displacement_true: np.ndarray
    displacement_structured: np.ndarray
    displacement_identify: np.ndarray
    violation_linear: np.ndarray
    violation_world: np.ndarray
    violation_se: float
    seconds: dict
    paths: dict = field(repr=False)
    active_times: list = field(default_factory=list)

    def turned(self, which: str) -> np.ndarray:
        return getattr(self, f"displacement_{which}") > DISPLACEMENT_THRESHOLD

    def summary(self) -> dict:
        act = self.true_active
        return dict(
            active_rows=np.flatnonzero(act).tolist(),
            structured_active_rows=np.flatnonzero(self.structured_active).tolist(),
            identify_active_rows=np.flatnonzero(self.identify_active).tolist(),
            active_match=self.active_match,
            true_lambda=self.true_lam[act].tolist(),
            structured_lambda=self.structured_lam[act].tolist(),
            identify_lambda=self.identify_lam[act].tolist(),
            lambda_rel_error=self.lam_rel_error,
            weights=self.weights.tolist(),
            true_weights=self.true_weights.tolist(),
            features=list(FEATURES),
            structured_residual=self.structured_residual,
            identify_success=self.identify_success,
            identify_method=self.identify_method,
            displacement_true=self.displacement_true.tolist(),
            displacement_structured=self.displacement_structured.tolist(),
            displacement_identify=self.displacement_identify.tolist(),
            turned_by_constraint_true=self.turned("true").tolist(),
            turned_by_constraint_structured=self.turned("structured").tolist(),
            turned_by_constraint_identify=self.turned("identify").tolist(),
            violation_linear_max=float(self.violation_linear.max()),
            violation_linear_active=self.violation_linear[act].tolist(),
            violation_world_max=float(self.violation_world.max()),
            violation_world_active=self.violation_world[act].tolist(),
            violation_se=self.violation_se,
            delta=self.config.delta,
            seconds=self.seconds,
            active_times=[dict(pair=list(p), k=k) for p, k in self.active_times],
        )


# ----------------------------------------------------------------------------------------------


def _linear_rollouts(game: LQGame, strategy, R: int, rng: np.random.Generator) -> np.ndarray:
    d = game.dynamics
    L0 = np.linalg.cholesky(d.Sigma0)
    z = d.mu0 + rng.standard_normal((R, game.n_states)) @ L0.T
    out = [z]
    for k in range(game.T):
        u = -z @ strategy.K_all[k].T - strategy.alpha_all[k]
        Lw = np.linalg.cholesky(d.W[k])
        z = z @ d.A[k].T + u @ d.B_all[k].T + rng.standard_normal(z.shape) @ Lw.T
        out.append(z)
    return np.stack(out, axis=1)


#: The cost features of a car in the intersection's cost model (``cost_expansion``): the
#: modeller knows them (and each car's input weight); the weights and lambda are identified.
FEATURES = ("goal p_x", "goal p_y", "goal theta", "goal v", "speed", "wall")


def feature_costs(sc) -> list:
    """Per feature f: (Q_f (N, T, n, n), l_f (N, T, n)) in the game's (re-centred) coordinates, for
    unit weight (the scenario's cost model with only that term on; l_f includes 2 Q_f s)."""
    from dataclasses import replace

    from ilqg_envs.scenarios.intersection import cost_expansion

    base = replace(
        sc.config,
        goal_weights=(0.0, 0.0, 0.0, 0.0),
        speed_weight=0.0,
        wall_weight=0.0,
        proximity_weight=0.0,
        constrained=False,
    )
    cfgs = [replace(base, goal_weights=tuple(float(c == j) for j in range(4))) for c in range(4)]
    cfgs += [replace(base, speed_weight=1.0), replace(base, wall_weight=1.0)]
    S1 = sc.shift[1:]
    out = []
    for cfg in cfgs:
        Q, l, _ = cost_expansion(cfg, sc.linearisation_car_states, sc.linearisation_car_inputs)
        out.append((Q, l + 2.0 * np.einsum("itab,tb->ita", Q, S1)))
    return out


def policy_residual(dynamics, strategy, i: int, Q, lbar, R) -> np.ndarray:
    """The feedback Nash conditions of player i at the observed strategy, stacked over t: R K^i_t -
    B^i'S_t F_t and 2 R alpha^i_t - 2 B^i'S_t e_t - B^i'q_t with S_t = Q_t + P_{t+1},
    q_t = lbar_t + p_{t+1}, F_t = A_t - B_t K_t, e_t = -B_t alpha_t, and P, p the value of player i
    along the strategy (eq. (2) convention).  Linear in (Q, lbar, R); zero at an equilibrium."""
    A, B = dynamics.A, dynamics.B_all
    K, al = strategy.K_all, strategy.alpha_all
    si = dynamics.input_slices[i]
    n = A.shape[1]
    P, p = np.zeros((n, n)), np.zeros(n)
    res = []
    for t in range(dynamics.T - 1, -1, -1):
        F, e = A[t] - B[t] @ K[t], -B[t] @ al[t]
        S, q = Q[t] + P, lbar[t] + p
        Bi, Ki, ai = B[t][:, si], K[t][si], al[t][si]
        res.append((R[t] @ Ki - Bi.T @ S @ F).ravel())
        res.append(2.0 * R[t] @ ai - 2.0 * Bi.T @ S @ e - Bi.T @ q)
        P = F.T @ S @ F + Ki.T @ R[t] @ Ki
        p = 2.0 * F.T @ S @ e + F.T @ q + 2.0 * Ki.T @ R[t] @ ai
    return np.concatenate(res)


def structured_identify(sc, strategy, input_weights) -> tuple[np.ndarray, np.ndarray, float]:
    """Weights w (N, F) >= 0 of :data:`FEATURES` and the shared dual lambda (O,) >= 0 making
    ``strategy`` satisfy every player's feedback Nash conditions (:func:`policy_residual`), with each
    player's input weight known (it fixes the scale).  The conditions are linear in (w, lambda):
    non-negative least squares.  Returns (w, lambda, relative residual)."""
    g = sc.game
    N, T = g.n_players, g.T
    feats = feature_costs(sc)
    F = len(feats)
    C = g.constraints.C
    O = C.shape[0]
    zQ, zl = np.zeros((T, g.n_states, g.n_states)), np.zeros((T, g.n_states))
    cols, b = [], []
    for i in range(N):
        R = [np.full((T, m, m), 0.0) + input_weights[i] * np.eye(m) for m in g.input_dims][i]
        zR = np.zeros_like(R)
        b.append(-policy_residual(g.dynamics, strategy, i, zQ, zl, R))
        block = []
        for f, (Qf, lf) in enumerate(feats):
            block.append((i * F + f, policy_residual(g.dynamics, strategy, i, Qf[i], lf[i], zR)))
        for o in range(O):
            block.append((N * F + o, policy_residual(g.dynamics, strategy, i, zQ, C[o], zR)))
        cols.append(block)
    rows = [r.size for r in b]
    A = np.zeros((sum(rows), N * F + O))
    off = 0
    for i in range(N):
        for j, col in cols[i]:
            A[off : off + rows[i], j] = col
        off += rows[i]
    bb = np.concatenate(b)
    scale = np.maximum(np.linalg.norm(A, axis=0), 1e-300)
    x, _ = nnls(A / scale, bb, maxiter=50 * A.shape[1])
    x = x / scale
    resid = float(np.linalg.norm(A @ x - bb) / max(np.linalg.norm(bb), 1e-300))
    return x[: N * F].reshape(N, F), x[N * F :], resid


def _mean_positions(sc, game: LQGame, strategy) -> np.ndarray:
    mean_z = propagate(game, strategy).mean_states
    return sc.to_absolute(slice(None), mean_z).reshape(sc.T + 1, sc.n_cars, 4)[..., :2]


def _goal_only_positions(sc, Q, l, R) -> np.ndarray:
    game = LQGame(sc.game.dynamics, QuadraticCosts(list(Q), list(l), list(R)))
    return _mean_positions(sc, game, solve_nash(game).strategy)


def run(cfg: Config) -> Result:
    """Steps 1-5 of the module docstring."""
    sc = intersection_scenario(constrained=True, delta=float(cfg.delta), radius=float(cfg.radius))
    g = sc.game
    N, T = g.n_players, g.T
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed))
    t0 = time.perf_counter()
    sol = solve_gne(g)
    t_gne = time.perf_counter() - t0
    # Monte Carlo: linear game (guaranteed) and the nonlinear world (for comparison)
    z = _linear_rollouts(g, sol.strategy, cfg.mc_rollouts, rng)
    viol_lin = (sc.chance.halfplane_margins(sc.to_absolute(slice(None), z)) < 0).mean(axis=0)
    X = sc.rollout_strategy(
        sol.strategy, n_rollouts=cfg.world_rollouts, seed=int(rng.integers(2**31))
    )
    viol_world = (sc.chance.halfplane_margins(X.reshape(cfg.world_rollouts, T + 1, -1)) < 0).mean(
        axis=0
    )
    # identification with general costs (Algorithm 1)
    t0 = time.perf_counter()
    ident = identify(g.dynamics, sol.strategy, g.constraints, constraint_set=cfg.constraint_set)
    t_id = time.perf_counter() - t0
    # identification with the cost features known
    input_weights = [float(g.costs.R[i][0][0, 0]) for i in range(N)]
    t0 = time.perf_counter()
    w, lam_s, resid = structured_identify(sc, sol.strategy, input_weights)
    t_si = time.perf_counter() - t0
    cfg_s = sc.config
    true_w = np.tile(
        np.r_[np.asarray(cfg_s.goal_weights), cfg_s.speed_weight, cfg_s.wall_weight], (N, 1)
    )
    act = sol.active
    support = lam_s > 1e-6 * max(lam_s.max(), 1e-300)
    rel = float(np.max(np.abs(lam_s[act] - sol.lam[act]) / sol.lam[act])) if act.any() else 0.0
    # goal-only paths: true costs, structured weights, identify's costs with its own dual
    p_gne = _mean_positions(sc, g, sol.strategy)
    p_true = _goal_only_positions(sc, g.costs.Q, g.costs.l, g.costs.R)
    feats = feature_costs(sc)
    Qs = [sum(w[i, f] * feats[f][0][i] for f in range(len(feats))) for i in range(N)]
    ls = [sum(w[i, f] * feats[f][1][i] for f in range(len(feats))) for i in range(N)]
    p_struct = _goal_only_positions(sc, Qs, ls, g.costs.R)
    p_ident = _goal_only_positions(sc, ident.costs.Q, ident.costs.l, ident.costs.R)

    def disp(p):
        return np.linalg.norm(p_gne - p, axis=-1).max(axis=0)

    times = [
        (tuple(int(v) for v in sc.chance.pairs[o // T]), int(o % T) + 1)
        for o in np.flatnonzero(act)
    ]
    return Result(
        config=cfg,
        true_active=act,
        true_lam=sol.lam,
        identify_active=np.asarray(ident.active),
        identify_lam=np.asarray(ident.lam),
        identify_success=bool(ident.success),
        identify_method=f"{ident.constraint_set}/{ident.stage_method}/{ident.dual_status}",
        structured_lam=lam_s,
        structured_active=support,
        active_match=bool(np.array_equal(support, act)),
        lam_rel_error=rel,
        weights=w,
        true_weights=true_w,
        structured_residual=resid,
        displacement_true=disp(p_true),
        displacement_structured=disp(p_struct),
        displacement_identify=disp(p_ident),
        violation_linear=viol_lin,
        violation_world=viol_world,
        violation_se=float(np.sqrt(cfg.delta * (1 - cfg.delta) / cfg.mc_rollouts)),
        seconds=dict(solve_gne=t_gne, identify=t_id, structured_identify=t_si),
        paths=dict(gne=p_gne, goal_true=p_true, goal_structured=p_struct, goal_identify=p_ident),
        active_times=times,
    )


def figure(res: Result, path) -> Path:
    """Left: each car's equilibrium path, its goal-only paths (true costs, identified weights) and
    the active constraint times; right: the recovered lambda against the true on the active rows."""
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw=dict(width_ratios=(1.25, 1)))
    colors = ("tab:blue", "tab:orange", "tab:green")
    P = res.paths
    for i in range(P["gne"].shape[1]):
        c = colors[i % 3]
        ax.plot(*P["gne"][:, i].T, color=c, lw=2, label=f"car {i + 1}: equilibrium (constrained)")
        ax.plot(
            *P["goal_true"][:, i].T,
            color=c,
            lw=1.2,
            ls="--",
            label=f"car {i + 1}: goal only, true costs",
        )
        ax.plot(
            *P["goal_structured"][:, i].T,
            color="k",
            lw=0.6,
            ls=":",
            label="goal only, identified weights" if i == 0 else None,
        )
    for n, ((i, j), k) in enumerate(res.active_times):
        ax.plot(
            *np.stack([P["gne"][k, i], P["gne"][k, j]]).T,
            color="red",
            lw=1,
            marker="o",
            ms=6,
            mfc="none",
            label="active constraint: the pair at x_k" if n == 0 else None,
        )
    ax.set_xlabel("p_x [m]")
    ax.set_ylabel("p_y [m]")
    ax.set_aspect("equal")
    ax.set_title("Each car's path: what its goal explains, what the constraints add")
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    act = np.flatnonzero(res.true_active)
    x = np.arange(act.size)
    labels = [f"cars {i + 1}-{j + 1}\nat x_{k}" for (i, j), k in res.active_times]
    bx.bar(x - 0.2, res.true_lam[act], 0.4, label="true lambda (GNE)")
    bx.bar(x + 0.2, res.structured_lam[act], 0.4, label="recovered, cost features known")
    bx.plot(x, res.identify_lam[act], "kx", ms=8, label="identify (general costs), its own scale")
    bx.set_xticks(x, labels, fontsize=7)
    bx.set_ylabel("shared dual lambda (true cost units)")
    bx.set_title(
        f"Active rows: {act.size} of {res.true_active.size}; recovered support "
        f"{'matches' if res.active_match else 'differs'}"
    )
    bx.set_ylim(
        0,
        1.35
        * max(res.true_lam[act].max(initial=0.0), res.structured_lam[act].max(initial=0.0), 1e-9),
    )
    bx.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return save_figure(fig, path)


def write_outputs(res: Result, out) -> dict:
    out = Path(out)
    meta = run_metadata(res.config, seeds=dict(seed=res.config.seed))
    figure(res, out / "example1.png")
    rows = [
        dict(
            row=int(o),
            pair=f"{res.active_times[n][0]}",
            k=res.active_times[n][1],
            true_lambda=float(res.true_lam[o]),
            structured_lambda=float(res.structured_lam[o]),
            identify_lambda=float(res.identify_lam[o]),
            violation_linear=float(res.violation_linear[o]),
            violation_world=float(res.violation_world[o]),
        )
        for n, o in enumerate(np.flatnonzero(res.true_active))
    ]
    write_csv(out / "lambda.csv", rows, meta)
    summary = res.summary()
    write_json(out / "example1.json", dict(summary=summary, config=asdict(res.config)), meta)
    return summary


def parse_args(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


def main(argv=None) -> dict:
    cfg = parse_args(argv)
    res = run(cfg)
    s = write_outputs(res, cfg.out)
    print(
        f"Example 1: {len(s['active_rows'])} active rows of {res.true_active.size}; lambda true "
        f"{np.round(s['true_lambda'], 2).tolist()}, recovered with the cost features known "
        f"{np.round(s['structured_lambda'], 2).tolist()} (max rel. error {s['lambda_rel_error']:.1e}, support "
        f"{'matches' if s['active_match'] else 'DIFFERS'}); identify (general costs): "
        f"{np.round(s['identify_lambda'], 3).tolist()}"
    )
    print(
        f"turned because a constraint was active (> {DISPLACEMENT_THRESHOLD} m): true {s['turned_by_constraint_true']}, "
        f"features known {s['turned_by_constraint_structured']}, identify {s['turned_by_constraint_identify']}"
    )
    print(
        f"violation of the linearised collision constraint (delta = {cfg.delta}): linear game max "
        f"{s['violation_linear_max']:.4f} (se {s['violation_se']:.4f}), nonlinear world max {s['violation_world_max']:.4f}"
    )
    print(f"results in {cfg.out}/")
    return s


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
