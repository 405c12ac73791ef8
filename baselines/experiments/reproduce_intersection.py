"""Reproduce the paper's Fig. 4 and Fig. 5 (Section IV.B) on the three-car intersection, and transfer
the identified costs to the nonlinear (RK4) and highway-env worlds.

    python -m baselines.experiments.reproduce_intersection            # full run (~1.5 min on 2 cores)
    python -m baselines.experiments.reproduce_intersection --quick    # smoke run (under a minute)

Pipeline (the paper's, in our conventions):

1. The intersection LQ game (``ilqg_envs.scenarios.intersection``: the linearisation along a local
   Nash reference, deviation coordinates, n = 12, T = 50) and its feedback Nash policy (the expert).
2. ``identify`` (Algorithm 1, unconstrained) recovers theta_id from the expert policy.
3. One *draw* at nominal size e and realisation r: the size actually used is
   e' = e + U[-jitter, jitter] (the paper: "epsilon was sampled uniformly within +-1e-4 of the
   nominal value"; e' = 0 when e = 0), then elementwise uniform noise U[-e', e'] on every entry of
   A_t and B_t^i (``perturb_dynamics``) gives (A', B'), and on every entry of theta_id
   (``perturb_costs``: Q, l, R, with Q projected back onto the PSD cone and R onto R >= 1e-6 I;
   the projection size is recorded) gives theta_hat.  The three generators of a draw are seeded by
   ``numpy.random.default_rng([seed, round(1e9 e), r, part])``: draws are independent across e
   and r, and a draw is the same in every world.
4. Linear world (Fig. 5): eq. (16) exactly,
   sum_i J^i(theta_E, NE(A', B', theta_E)) - J^i(theta_E, NE(A', B', theta_hat)), from the expected
   cost formulas (``cost_value_perturbation``).  Its sign is not fixed in a game (each player's
   difference is first order in the policy error, of either sign; see ``CostValuePerturbation``),
   so the box plots show its magnitude |sum| and the CSV keeps the signed value.
5. Nonlinear and highway-env worlds: the same two policies NE(A', B', theta_E) and
   NE(A', B', theta_hat) (computed on the perturbed linear model, the planner's model of the
   world) drive the cars in ``IntersectionNonlinearEnv`` (RK4 unicycles) and
   ``HighwayIntersectionEnv`` (highway-env's kinematic bicycles).  By default the world itself is
   *not* perturbed: its mismatch with the linearisation is the transfer target; with
   ``--perturb-world`` each draw's (A' - A, B' - B) is also added to the world's transition in the
   game's deviation coordinates (the envs' ``set_dynamics_perturbation`` hook).  Each policy runs the
   same seeded rollouts (common random numbers: rollout k resets the env with seed
   ``10**6 (seed + 1) + k`` for both policies), theta_E is the env's reward ``"lq"`` (minus the
   expert's LQ stage cost of the realised deviations from the reference; its constant offset fixed
   by x_0 cancels in the paired difference), and ``cost_value_perturbation_mc(paired=True)`` gives
   the Monte-Carlo eq. (16) with its standard error.  The nonlinear "true" stage
   cost (``info["true_cost"]``) is reported beside it.
6. Slope and linear regime (documented rule): c is the least-squares slope through the origin of
   the medians m(e) of |sum| over the grid points with e <= ``fit_max_epsilon`` (0.01); the
   log-log slope p of m(e) ~ e^p over the same points is reported too.  Growth stops being linear
   at the first grid point beyond the fitting range where the median exceeds the small-epsilon
   line by more than ``linear_tolerance`` (1.5), m(e) > 1.5 c e ("grows faster", the paper's
   finding); it is called linear up to the grid point before.  The local log-log slopes between
   neighbouring grid points are recorded beside it.
7. Theorem 1's bound (constants one, ``transfer_bound``) at the measured perturbation size of each
   grid point (median over realisations of max(eq. (15), eq. (13)); an
   elementwise perturbation of size e has spectral norm up to sqrt(n m) e), plotted in log10 next
   to the measured medians.

Outputs in ``--out`` (default ``results/intersection/``): ``fig4_trajectories.png``,
``fig5_cost_perturbation.png``, ``fig5_bound.png``, ``transfer_worlds.png``, ``fig5_linear.csv``
(one row per draw), ``transfer_worlds.csv`` (one row per world, epsilon, realisation) and
``intersection.json`` (every number, with version, git commit, seeds and configuration).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from tqdm import tqdm

from baselines.config import ExperimentConfig, param
from baselines.plotting import pyplot, save_figure
from baselines.results import run_metadata, write_csv, write_json
from ilqg_envs.core.evaluate import propagate
from ilqg_envs.core.inverse import identify, reproduction_errors
from ilqg_envs.core.transfer import (
    cost_value_perturbation,
    cost_value_perturbation_mc,
    dynamics_epsilon,
    perturb_costs,
    perturb_dynamics,
    transfer_bound,
)
from ilqg_envs.errors import ConfigError
from ilqg_envs.scenarios.intersection import intersection_scenario

PARTS = {"jitter": 0, "dynamics": 1, "costs": 2}
WORLDS = ("nonlinear", "highway")


@dataclass(frozen=True)
class Config(ExperimentConfig):
    """Everything the run depends on (recorded in every result file)."""

    QUICK: ClassVar[dict] = dict(
        epsilons=(0.001, 0.01, 0.1),
        realisations=4,
        fig4_realisations=2,
        nonlinear_epsilons=(0.0, 0.01),
        nonlinear_realisations=2,
        nonlinear_rollouts=3,
        highway_epsilons=(0.01,),
        highway_realisations=1,
        highway_rollouts=2,
    )
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("results/intersection", "output folder")
    seed: int = param(0, "base seed of every draw", min=0)
    epsilons: tuple[float, ...] = param(
        (0.001, 0.005, 0.01, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2),
        "Fig. 5 grid of nominal noise sizes epsilon (comma-separated, > 0)",
    )
    realisations: int = param(30, "noise realisations per epsilon (Fig. 5)", min=1)
    jitter: float = param(
        1e-4, "epsilon used = nominal + U[-jitter, jitter] (the paper's)", min=0.0
    )
    fig4_epsilons: tuple[float, ...] = param(
        (1e-3, 1e-2, 1e-1), "epsilons drawn in Fig. 4", min=0.0
    )
    fig4_realisations: int = param(
        5, "draws per epsilon in Fig. 4 (draw 0 bold, the others faint)", min=1
    )
    fit_max_epsilon: float = param(0.01, "largest epsilon of the small-epsilon slope fit", gt=0.0)
    linear_tolerance: float = param(
        1.5, "growth stops being linear where median > tolerance x the line", gt=1.0
    )
    identify_tau: float = param(
        1.0, "identify(tau=...): scale of the identified costs", gt=0.0, flag="--tau"
    )
    nonlinear_epsilons: tuple[float, ...] = param(
        (0.0, 0.001, 0.01, 0.05, 0.1), "epsilons of the RK4 world", min=0.0
    )
    nonlinear_realisations: int = param(10, "draws per epsilon, RK4 world", min=1)
    nonlinear_rollouts: int = param(20, "paired rollouts per draw, RK4 world", min=2)
    highway_epsilons: tuple[float, ...] = param(
        (0.0, 0.01, 0.1), "epsilons of the highway-env world", min=0.0
    )
    highway_realisations: int = param(5, "draws per epsilon, highway-env world", min=1)
    highway_rollouts: int = param(4, "paired rollouts per draw, highway-env world", min=2)
    worlds: tuple[str, ...] = param(
        WORLDS, "nonlinear worlds to run (comma-separated subset; '' for none)", choices=WORLDS
    )
    perturb_world: bool = param(
        False,
        "also perturb the nonlinear/highway worlds by each draw's (A' - A, B' - B), "
        "added to their transition in the game's deviation coordinates",
    )

    def check(self) -> None:
        if not self.epsilons or min(self.epsilons) <= 0:
            raise ConfigError(
                f"epsilons: expected a non-empty grid of epsilons > 0, found {self.epsilons}"
            )
        object.__setattr__(self, "epsilons", tuple(sorted(self.epsilons)))


def parse_args(argv=None) -> Config:
    """The configuration of ``argv`` (``--help`` lists every option with its default)."""
    return Config.from_argv(argv)


# ----------------------------------------------------------------------------------------------
# draws


def _rng(cfg: Config, eps: float, r: int, part: str) -> np.random.Generator:
    return np.random.default_rng([cfg.seed, int(round(1e9 * eps)), r, PARTS[part]])


@dataclass(frozen=True, eq=False)
class Draw:
    """One perturbation draw: the size used, (A', B'), theta_hat and the exact eq. (16)."""

    eps_nominal: float
    realisation: int
    eps_used: float
    dynamics: object
    cost_perturbation: object
    cvp: object

    def row(self, game, identified_costs) -> dict:
        """The CSV row; also the two one-sided perturbations (costs only on (A, B); (A', B') with theta_id)."""
        cp, v = self.cost_perturbation, self.cvp
        costs_only = cost_value_perturbation(game, cp.costs, None)
        dyn_only = cost_value_perturbation(game, identified_costs, self.dynamics)
        return {
            "epsilon_nominal": self.eps_nominal,
            "realisation": self.realisation,
            "epsilon_used": self.eps_used,
            "dynamics_epsilon": dynamics_epsilon(self.dynamics, game.dynamics),
            "costs_epsilon": cp.theta_epsilon,
            "projection_max": cp.max_correction,
            "n_projected": cp.n_projected,
            "total": v.total,
            "abs_total": v.abs_total,
            "sum_abs": v.sum_abs,
            **{f"player_{i + 1}": float(x) for i, x in enumerate(v.per_player)},
            "expert_total_cost": float(v.expert_costs.sum()),
            "identified_total_cost": float(v.identified_costs.sum()),
            "policy_gap_K": v.policy_gap_K,
            "policy_gap_alpha": v.policy_gap_alpha,
            "abs_total_costs_only": costs_only.abs_total,
            "abs_total_dynamics_only": dyn_only.abs_total,
        }


class Draws:
    """Cache of draws keyed by (nominal epsilon, realisation), shared by every world."""

    def __init__(self, cfg: Config, game, identified_costs):
        self.cfg, self.game, self.costs = cfg, game, identified_costs
        self._cache: dict = {}

    def get(self, eps: float, r: int) -> Draw:
        key = (float(eps), int(r))
        if key not in self._cache:
            cfg = self.cfg
            used = (
                0.0
                if eps == 0
                else max(0.0, eps + _rng(cfg, eps, r, "jitter").uniform(-cfg.jitter, cfg.jitter))
            )
            dyn = perturb_dynamics(
                self.game.dynamics, used, kind="uniform", seed=_rng(cfg, eps, r, "dynamics")
            )
            cp = perturb_costs(self.costs, used, kind="uniform", seed=_rng(cfg, eps, r, "costs"))
            cvp = cost_value_perturbation(self.game, cp.costs, dyn)
            self._cache[key] = Draw(float(eps), int(r), used, dyn, cp, cvp)
        return self._cache[key]


# ----------------------------------------------------------------------------------------------
# analysis


def linear_regime(epsilons, medians, fit_max: float, tolerance: float) -> dict:
    """The slope of the small-epsilon regime and where growth stops being linear (module docstring, 6)."""
    e = np.asarray(epsilons, dtype=float)
    m = np.asarray(medians, dtype=float)
    small = e <= fit_max
    if not small.any():
        small = e <= e.min()
    c = float(np.sum(m[small] * e[small]) / np.sum(e[small] ** 2))
    p = (
        float(np.polyfit(np.log(e[small]), np.log(m[small]), 1)[0])
        if small.sum() >= 2
        else float("nan")
    )
    ratio = m / (c * e)
    faster = (~small) & (ratio > tolerance)
    k = int(np.argmax(faster)) if faster.any() else len(e)
    local = np.diff(np.log(m)) / np.diff(np.log(e)) if len(e) > 1 else np.zeros(0)
    return {
        "slope": c,
        "loglog_slope": p,
        "fit_points": e[small].tolist(),
        "fit_max_epsilon": fit_max,
        "tolerance": tolerance,
        "ratio_to_line": ratio.tolist(),
        "linear_until": float(e[k - 1]),
        "nonlinear_from": float(e[k]) if k < len(e) else None,
        "local_loglog_slopes": local.tolist(),
    }


def cost_norms(costs) -> dict:
    """max over players and t of ||Q||_2, ||R||_2, ||l||: the scale of a set of cost parameters."""
    return {
        "Q": max(float(np.linalg.norm(q, 2, axis=(1, 2)).max()) for q in costs.Q),
        "R": max(float(np.linalg.norm(r, 2, axis=(1, 2)).max()) for r in costs.R),
        "l": max(float(np.linalg.norm(v, axis=1).max()) for v in costs.l),
    }


def mean_trajectory(sc, game, strategy) -> np.ndarray:
    """Absolute mean car states (T+1, N, 4) of a strategy on a game in the scenario's deviation coordinates."""
    mu = propagate(game, strategy).mean_states
    return mu.reshape(mu.shape[0], sc.n_cars, 4) + sc.reference_car_states


def world_env(world: str, sc):
    if world == "nonlinear":
        from ilqg_envs.envs.intersection_env import IntersectionNonlinearEnv

        return IntersectionNonlinearEnv(scenario=sc)
    from ilqg_envs.envs.highway_intersection import HighwayIntersectionEnv

    return HighwayIntersectionEnv(scenario=sc)


def world_costs(env, strategy, seeds) -> dict:
    """Roll ``strategy`` out once per seed: theta_E costs (R, N) (= -rewards), true costs, collisions.

    ``env`` is any intersection env (``lq_action_fn`` drives it); true costs are NaN for envs that
    report none (the linear env).
    """
    from ilqg_envs.envs.intersection_env import lq_action_fn

    act = lq_action_fn(env, strategy)
    N = len(env.possible_agents)
    lq = np.zeros((len(seeds), N))
    true = np.zeros((len(seeds), N))
    collided = np.zeros(len(seeds), dtype=bool)
    for k, s in enumerate(seeds):
        env.reset(seed=int(s))
        while env.agents:
            _, rew, _, _, info = env.step(act())
            for i, a in enumerate(env.possible_agents):
                lq[k, i] -= rew[a]
                true[k, i] += info[a].get(
                    "true_cost", np.nan
                )  # the linear env has no nonlinear cost
                collided[k] |= bool(info[a].get("collision", False))
    return {"lq": lq, "true": true, "collided": collided}


def run_world(world: str, cfg: Config, sc, draws: Draws, bar) -> list[dict]:
    eps_grid = cfg.nonlinear_epsilons if world == "nonlinear" else cfg.highway_epsilons
    n_real = cfg.nonlinear_realisations if world == "nonlinear" else cfg.highway_realisations
    n_roll = cfg.nonlinear_rollouts if world == "nonlinear" else cfg.highway_rollouts
    seeds = [10**6 * (cfg.seed + 1) + k for k in range(n_roll)]
    env = world_env(world, sc)
    rows = []
    try:
        for eps in eps_grid:
            for r in range(1 if eps == 0 else n_real):  # epsilon 0 has no randomness
                d = draws.get(eps, r)
                if cfg.perturb_world:
                    nominal = draws.game.dynamics
                    env.set_dynamics_perturbation(
                        d.dynamics.A - nominal.A, [b - b0 for b, b0 in zip(d.dynamics.B, nominal.B)]
                    )
                E = world_costs(env, d.cvp.expert_strategy, seeds)
                I = world_costs(env, d.cvp.identified_strategy, seeds)
                row = {
                    "world": world,
                    "world_perturbed": bool(cfg.perturb_world),
                    "epsilon_nominal": float(eps),
                    "realisation": r,
                    "epsilon_used": d.eps_used,
                    "rollouts": n_roll,
                    "linear_exact_total": d.cvp.total,
                }
                for kind in ("lq", "true"):
                    finite = np.isfinite(E[kind]).all() and np.isfinite(I[kind]).all()
                    if finite:
                        mc = cost_value_perturbation_mc(E[kind], I[kind], paired=True)
                        tot, se = mc.total, mc.total_se
                    else:
                        tot = se = float("nan")
                    key = "mc" if kind == "lq" else "mc_true"
                    row[f"{key}_total"], row[f"{key}_se"] = tot, se
                row["expert_mean_cost"] = float(E["lq"].sum(axis=1).mean())
                row["identified_mean_cost"] = float(I["lq"].sum(axis=1).mean())
                row["expert_collisions"] = int(E["collided"].sum())
                row["identified_collisions"] = int(I["collided"].sum())
                rows.append(row)
                bar.update(1)
    finally:
        env.close()
    return rows


def summarise_world(rows: list[dict]) -> list[dict]:
    out = []
    for eps in sorted({r["epsilon_nominal"] for r in rows}):
        rs = [r for r in rows if r["epsilon_nominal"] == eps]
        mc = np.array([r["mc_total"] for r in rs])
        lin = np.array([r["linear_exact_total"] for r in rs])
        se = np.array([r["mc_se"] for r in rs])
        out.append(
            {
                "epsilon": eps,
                "realisations": len(rs),
                "median_abs_mc": float(np.nanmedian(np.abs(mc))),
                "median_mc": float(np.nanmedian(mc)),
                "median_linear": float(np.median(lin)),
                "fraction_mc_positive": float(np.mean(mc > 0)),
                "median_abs_linear": float(np.median(np.abs(lin))),
                "median_mc_se": float(np.nanmedian(se)),
                "max_mc_se": float(np.nanmax(se)) if np.isfinite(se).any() else float("nan"),
                "mc_minus_linear_median_abs": float(np.nanmedian(np.abs(mc - lin))),
                "median_abs_mc_true": float(np.nanmedian(np.abs([r["mc_true_total"] for r in rs]))),
                "expert_collisions": int(sum(r["expert_collisions"] for r in rs)),
                "identified_collisions": int(sum(r["identified_collisions"] for r in rs)),
                "rollouts_per_policy": int(rs[0]["rollouts"]) * len(rs),
            }
        )
    return out


# ----------------------------------------------------------------------------------------------
# figures


def _road(ax, sc):
    w, e = 2.0, 6.0
    ax.fill_between([-e, e], -w, w, color="0.85", zorder=0)
    ax.fill_betweenx([-e, e], -w, w, color="0.85", zorder=0)
    ax.axhline(0, color="w", lw=1, ls="--", zorder=0)
    ax.axvline(0, color="w", lw=1, ls="--", zorder=0)
    for g in sc.config.goals:
        ax.plot(g[0], g[1], "kx", ms=6)
    ax.set_xlim(-e, e)
    ax.set_ylim(-e, e)
    ax.set_aspect("equal")


def _style(ax, xlabel, ylabel=None, title=None, logx=False, logy=False, legend=8):
    """The axis dressing every figure here shares."""
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=legend)
    ax.grid(alpha=0.3, which="both")


COLORS = ("tab:blue", "tab:green", "tab:red")


def figure4(sc, expert_traj, fig4: dict, path: Path):
    """Row 1: mean trajectories in the linear game on (A', B'); row 2: noise-free RK4 rollouts of the
    same policies.  Solid: the expert's costs' Nash policy on (A', B'); dashed: the identified costs'
    (with noise); black dotted: the expert on the nominal dynamics (the observed behaviour).  Draw 0
    bold, the other draws faint."""
    plt = pyplot()
    eps_list = sorted(fig4)
    fig, axes = plt.subplots(
        2, len(eps_list), figsize=(4.2 * len(eps_list), 9.0), squeeze=False, layout="constrained"
    )
    for row, world in enumerate(("linear", "rk4")):
        for ax, eps in zip(axes[row], eps_list):
            _road(ax, sc)
            for k, pair in enumerate(fig4[eps][world]):
                lw, alpha = (1.6, 0.95) if k == 0 else (0.7, 0.3)
                for j, (tr, ls) in enumerate(zip(pair, ("-", "--"))):
                    for i in range(sc.n_cars):
                        lab = None
                        if k == 0 and i == 0:
                            lab = (
                                "Nash of the expert's costs on (A', B')"
                                if j == 0
                                else "Nash of the identified costs + noise on (A', B')"
                            )
                        ax.plot(
                            tr[:, i, 0],
                            tr[:, i, 1],
                            color=COLORS[i % 3],
                            ls=ls,
                            lw=lw,
                            alpha=alpha,
                            label=lab,
                        )
            for i in range(sc.n_cars):
                ax.plot(
                    expert_traj[:, i, 0],
                    expert_traj[:, i, 1],
                    color="k",
                    lw=0.9,
                    ls=":",
                    label="expert on the nominal (A, B) (the observed behaviour)"
                    if i == 0
                    else None,
                )
            ax.set_title(
                f"{'linear game (mean)' if world == 'linear' else 'RK4 world (noise-free)'}, "
                f"$\\epsilon$ = {eps:g}",
                fontsize=10,
            )
            ax.set_xlabel("$p_x$ [m]")
        axes[row][0].set_ylabel("$p_y$ [m]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(
        "Fig. 4: the cars' trajectories with uniform noise of size $\\epsilon$ on the identified costs and on "
        "(A, B)\n(one colour per car; x: goals; draw 0 bold, other draws faint)"
    )
    return save_figure(fig, path)


def figure5(epsilons, samples, parts: dict, regime, path: Path):
    """(a) the paper's box plots of |sum| per epsilon; (b) medians (log-log) with the noise on both,
    on the costs only and on the dynamics only, and the small-epsilon line."""
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(
        1, 2, figsize=(12.5, 4.6), gridspec_kw=dict(width_ratios=[1.35, 1]), layout="constrained"
    )
    pos = np.arange(len(epsilons))
    ax.boxplot(
        [samples[e] for e in epsilons],
        positions=pos,
        widths=0.55,
        showfliers=True,
        flierprops=dict(markersize=3),
    )
    med = np.array([np.median(samples[e]) for e in epsilons])
    ax.plot(pos, med, "o-", color="tab:orange", ms=3, lw=1, label="median")
    ax.plot(
        pos,
        regime["slope"] * np.asarray(epsilons),
        "--",
        color="tab:blue",
        label=f"c $\\epsilon$, c = {regime['slope']:.3g} (fit on $\\epsilon \\leq$ {regime['fit_max_epsilon']:g})",
    )
    if regime["nonlinear_from"] is not None:
        k = list(epsilons).index(regime["nonlinear_from"])
        ax.axvline(
            k - 0.5, color="tab:red", lw=1, ls=":", label=f"linear until {regime['linear_until']:g}"
        )
    ax.set_xticks(pos, [f"{e:g}" for e in epsilons], rotation=45)
    _style(
        ax,
        "noise size $\\epsilon$ (on the identified costs and on A, B)",
        "|cost value perturbation|, summed over cars",
        f"(a) {len(samples[epsilons[0]])} noise realisations per $\\epsilon$",
        logy=True,
    )
    e = np.asarray(epsilons)
    for (name, vals), c in zip(parts.items(), ("tab:orange", "tab:purple", "tab:green")):
        q = np.array([np.quantile(vals[x], [0.25, 0.5, 0.75]) for x in epsilons])
        bx.plot(e, q[:, 1], "o-", color=c, ms=3, label=f"noise on {name}, median")
        bx.fill_between(e, q[:, 0], q[:, 2], color=c, alpha=0.15)
    bx.plot(
        e,
        regime["slope"] * e,
        "--",
        color="tab:blue",
        lw=1,
        label="c $\\epsilon$ (the line of (a))",
    )
    _style(
        bx,
        "noise size $\\epsilon$",
        "|cost value perturbation|, summed over cars",
        title="(b) medians and quartiles, by what is perturbed",
        logx=True,
        logy=True,
    )
    fig.suptitle(
        "Fig. 5: cost value perturbation (eq. (16): expert's costs under the expert's vs the identified "
        "costs' equilibrium), linear intersection game"
    )
    return save_figure(fig, path)


def figure_bound(summary, xi: float, path: Path):
    """Theorem 1's bound against the measured medians; legend below the axes, the note above them."""
    plt = pyplot()
    e = np.array([s["epsilon"] for s in summary])
    fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
    ax.plot(
        e,
        [s["log10_bound_total"] for s in summary],
        "s-",
        label="Theorem 1 bound (appendix chain, constants 1)",
    )
    ax.plot(
        e,
        [s["log10_bound_printed_total"] for s in summary],
        "^-",
        label="appendix's last displayed bound, times N players",
    )
    ax.plot(
        e,
        np.log10([s["median_abs"] for s in summary]),
        "o-",
        label="measured median |cost value perturbation|",
    )
    gap = [s["log10_bound_over_measured"] for s in summary]
    ax.set_xscale("log")
    ax.set_xlabel("noise size $\\epsilon$ (nominal; the bound is evaluated at the measured size)")
    ax.set_ylabel("log10 of the summed cost value perturbation")
    ax.set_title(
        f"Theorem 1 vs measurement (linear intersection game)\nbound / measured = 10^{min(gap):.0f} ... "
        f"10^{max(gap):.0f};  $\\xi$ = {xi:.4g} (eq. (14))",
        fontsize=10,
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, frameon=False)
    return save_figure(fig, path)


def figure_worlds(linear_summary, worlds: dict, path: Path):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    e = np.array([s["epsilon"] for s in linear_summary])
    ax.plot(
        e,
        [s["median_abs"] for s in linear_summary],
        "o-",
        color="k",
        label="linear game, exact (Fig. 5)",
    )
    marks = {"nonlinear": ("s", "tab:blue"), "highway": ("^", "tab:red")}
    for world, summ in worlds.items():
        pts = [s for s in summ if s["epsilon"] > 0]
        if not pts:
            continue
        m, c = marks[world]
        x = np.array([s["epsilon"] for s in pts])
        ax.errorbar(
            x,
            [s["median_abs_mc"] for s in pts],
            yerr=[s["median_mc_se"] for s in pts],
            fmt=m + "--",
            color=c,
            capsize=3,
            label=f"{'RK4' if world == 'nonlinear' else 'highway-env'} world, Monte Carlo (median over draws, median s.e.)",
        )
        ax.plot(
            x,
            [s["median_abs_linear"] for s in pts],
            m + ":",
            color=c,
            mfc="none",
            label=f"linear game, exact, on the {'RK4' if world == 'nonlinear' else 'highway-env'} draws",
        )
    _style(
        ax,
        "noise size $\\epsilon$",
        "|cost value perturbation| (expert's LQ costs)",
        "Transfer of the identified costs to the nonlinear worlds",
        logx=True,
        logy=True,
        legend=7,
    )
    return save_figure(fig, path)


# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Result:
    """What :func:`run` computed (every number of ``intersection.json``, and what the figures draw)."""

    config: Config
    scenario: object
    expert_traj: np.ndarray
    fig4: dict
    samples: dict
    parts: dict
    regime: dict
    lin_summary: list
    lin_rows: list
    world_rows: list
    world_summary: dict
    xi: float
    headline: dict
    data: dict
    seeds: dict


def run(cfg: Config) -> Result:
    """The identification, Fig. 5's linear sweep, Fig. 4's draws and the nonlinear worlds (no files)."""
    t_start = time.perf_counter()
    timing = {}

    t0 = time.perf_counter()
    sc = intersection_scenario()
    game = sc.game
    expert = sc.nash_strategy()
    ident = identify(game.dynamics, expert, tau=cfg.identify_tau)
    if not ident.success:
        raise RuntimeError(f"identify failed on the intersection game: {ident.message}")
    rep = {k: float(v) for k, v in reproduction_errors(ident).items() if k != "solution"}
    zero = cost_value_perturbation(game, ident.costs, None)
    timing["scenario_and_identify_s"] = time.perf_counter() - t0
    draws = Draws(cfg, game, ident.costs)

    # Fig. 5 (linear world, exact)
    t0 = time.perf_counter()
    n_lin = len(cfg.epsilons) * cfg.realisations
    with tqdm(
        total=n_lin, desc="Fig. 5 linear sweep", disable=not cfg.progress, file=sys.stderr
    ) as bar:
        lin_rows = []
        for eps in cfg.epsilons:
            for r in range(cfg.realisations):
                lin_rows.append(draws.get(eps, r).row(game, ident.costs))
                bar.update(1)

    def by_eps(key):
        return {
            e: np.array([r[key] for r in lin_rows if r["epsilon_nominal"] == e])
            for e in cfg.epsilons
        }

    samples = by_eps("abs_total")
    parts = {
        "both (paper)": samples,
        "costs only": by_eps("abs_total_costs_only"),
        "dynamics only": by_eps("abs_total_dynamics_only"),
    }
    medians = [float(np.median(samples[e])) for e in cfg.epsilons]
    regime = linear_regime(cfg.epsilons, medians, cfg.fit_max_epsilon, cfg.linear_tolerance)
    regime_parts = {
        name: linear_regime(
            cfg.epsilons,
            [float(np.median(v[e])) for e in cfg.epsilons],
            cfg.fit_max_epsilon,
            cfg.linear_tolerance,
        )
        for name, v in parts.items()
        if name != "both (paper)"
    }
    size = {
        e: float(
            np.median(
                [
                    max(r["dynamics_epsilon"], r["costs_epsilon"])
                    for r in lin_rows
                    if r["epsilon_nominal"] == e
                ]
            )
        )
        for e in cfg.epsilons
    }
    bound = transfer_bound(game, expert, np.array([size[e] for e in cfg.epsilons]))
    bound_nominal = transfer_bound(game, expert, np.array(cfg.epsilons))
    lin_summary = []
    for k, e in enumerate(cfg.epsilons):
        rs = [r for r in lin_rows if r["epsilon_nominal"] == e]
        s = samples[e]
        lin_summary.append(
            {
                "epsilon": e,
                "median_abs": medians[k],
                "q25_abs": float(np.quantile(s, 0.25)),
                "q75_abs": float(np.quantile(s, 0.75)),
                "mean_abs": float(s.mean()),
                "max_abs": float(s.max()),
                "median_signed": float(np.median([r["total"] for r in rs])),
                "median_abs_costs_only": float(np.median(parts["costs only"][e])),
                "median_abs_dynamics_only": float(np.median(parts["dynamics only"][e])),
                "fraction_negative": float(np.mean([r["total"] < 0 for r in rs])),
                "median_dynamics_epsilon": float(np.median([r["dynamics_epsilon"] for r in rs])),
                "median_costs_epsilon": float(np.median([r["costs_epsilon"] for r in rs])),
                "median_projection": float(np.median([r["projection_max"] for r in rs])),
                "median_policy_gap_K": float(np.median([r["policy_gap_K"] for r in rs])),
                "measured_size": size[e],
                "log10_bound_total": float(bound.log10_total[k]),
                "log10_bound_printed_total": float(
                    bound.log10_nu_printed[k] + np.log10(game.n_players)
                ),
                "log10_bound_total_at_nominal": float(bound_nominal.log10_total[k]),
                "log10_bound_over_measured": float(bound.log10_total[k] - np.log10(medians[k])),
            }
        )
    timing["fig5_linear_s"] = time.perf_counter() - t0

    # Fig. 4
    t0 = time.perf_counter()
    expert_traj = mean_trajectory(sc, game, expert)
    goals = np.asarray(sc.config.goals)[:, :2]
    iu = np.triu_indices(sc.n_cars, 1)
    fig4, fig4_summary = {}, []
    for eps in cfg.fig4_epsilons:
        fig4[eps] = {"linear": [], "rk4": []}
        for r in range(cfg.fig4_realisations):
            d = draws.get(eps, r)
            g1 = game.replace(dynamics=d.dynamics)
            lin = [
                mean_trajectory(sc, g1, st)
                for st in (d.cvp.expert_strategy, d.cvp.identified_strategy)
            ]
            rk4 = [
                sc.rollout_strategy(st) for st in (d.cvp.expert_strategy, d.cvp.identified_strategy)
            ]
            fig4[eps]["linear"].append(lin)
            fig4[eps]["rk4"].append(rk4)
            rec = {"epsilon": eps, "realisation": r, "epsilon_used": d.eps_used}
            for world, (te, ti) in (("linear", lin), ("rk4", rk4)):
                pair = np.linalg.norm(ti[:, :, None, :2] - ti[:, None, :, :2], axis=-1)
                rec.update(
                    {
                        f"{world}_identified_vs_nominal_expert_max_m": float(
                            np.abs(ti - expert_traj)[..., :2].max()
                        ),
                        f"{world}_expert_vs_nominal_expert_max_m": float(
                            np.abs(te - expert_traj)[..., :2].max()
                        ),
                        f"{world}_identified_vs_expert_max_m": float(
                            np.abs(ti - te)[..., :2].max()
                        ),
                        f"{world}_identified_final_goal_distance_max_m": float(
                            np.linalg.norm(ti[-1, :, :2] - goals, axis=-1).max()
                        ),
                        f"{world}_identified_min_pair_distance_m": float(
                            pair[:, iu[0], iu[1]].min()
                        ),
                    }
                )
            fig4_summary.append(rec)
    timing["fig4_s"] = time.perf_counter() - t0

    # transfer to the nonlinear worlds
    world_rows, world_summary = [], {}
    for world in cfg.worlds:
        t0 = time.perf_counter()
        eps_grid = cfg.nonlinear_epsilons if world == "nonlinear" else cfg.highway_epsilons
        n_real = cfg.nonlinear_realisations if world == "nonlinear" else cfg.highway_realisations
        total = sum(1 if e == 0 else n_real for e in eps_grid)
        with tqdm(
            total=total, desc=f"{world} world", disable=not cfg.progress, file=sys.stderr
        ) as bar:
            rows = run_world(world, cfg, sc, draws, bar)
        world_rows += rows
        world_summary[world] = summarise_world(rows)
        timing[f"{world}_s"] = time.perf_counter() - t0

    timing["total_s"] = time.perf_counter() - t_start
    seeds = {
        "base": cfg.seed,
        "draw": "numpy.random.default_rng([seed, round(1e9 * eps), realisation, part]), "
        "part 0 jitter, 1 dynamics, 2 costs",
        "rollouts": [
            10**6 * (cfg.seed + 1) + k
            for k in range(max(cfg.nonlinear_rollouts, cfg.highway_rollouts))
        ],
    }
    nb = bound.xi_report
    headline = {
        "slope": regime["slope"],
        "loglog_slope": regime["loglog_slope"],
        "linear_until": regime["linear_until"],
        "nonlinear_from": regime["nonlinear_from"],
        "by_part": {
            name: {
                "slope": rg["slope"],
                "loglog_slope": rg["loglog_slope"],
                "linear_until": rg["linear_until"],
            }
            for name, rg in regime_parts.items()
        },
        "medians": {f"{e:g}": m for e, m in zip(cfg.epsilons, medians)},
        "epsilon_zero_total": zero.total,
        "expert_total_cost": float(zero.expert_costs.sum()),
        "worlds": {
            w: {
                f"{s['epsilon']:g}": {
                    "median_abs_mc": s["median_abs_mc"],
                    "median_mc_se": s["median_mc_se"],
                    "median_abs_linear": s["median_abs_linear"],
                }
                for s in summ
            }
            for w, summ in world_summary.items()
        },
        "xi": nb.xi,
        "wall_time_s": timing["total_s"],
    }
    data = {
        "headline": headline,
        "identification": {
            "success": ident.success,
            "constraint_set": ident.constraint_set,
            "max_qp_residual": ident.max_qp_residual,
            "reproduction_errors": rep,
            "tau": cfg.identify_tau,
            "identified_norms": cost_norms(ident.costs),
            "expert_norms": cost_norms(game.costs),
        },
        "epsilon_zero": {
            "total": zero.total,
            "per_player": zero.per_player,
            "expert_costs": zero.expert_costs,
        },
        "fig5_linear": {"summary": lin_summary, "regime": regime, "regime_by_part": regime_parts},
        "bound": {"xi": nb.xi, "xi_terms": nb.terms, "T": game.T, "N": game.n_players},
        "fig4": fig4_summary,
        "worlds": world_summary,
        "timing_s": timing,
    }
    return Result(
        cfg,
        sc,
        expert_traj,
        fig4,
        samples,
        parts,
        regime,
        lin_summary,
        lin_rows,
        world_rows,
        world_summary,
        float(bound.xi),
        headline,
        data,
        seeds,
    )


def make_figures(result: Result, out) -> dict:
    """Fig. 4, Fig. 5, the bound panel and the worlds' figure, written to ``out``; {name: path}."""
    out = Path(out)
    files = {
        "fig4": figure4(
            result.scenario, result.expert_traj, result.fig4, out / "fig4_trajectories.png"
        ),
        "fig5": figure5(
            list(result.config.epsilons),
            result.samples,
            result.parts,
            result.regime,
            out / "fig5_cost_perturbation.png",
        ),
        "fig5_bound": figure_bound(result.lin_summary, result.xi, out / "fig5_bound.png"),
    }
    if result.world_summary:
        files["worlds_figure"] = figure_worlds(
            result.lin_summary, result.world_summary, out / "transfer_worlds.png"
        )
    return files


def write_files(result: Result, out) -> dict:
    """``fig5_linear.csv``, ``transfer_worlds.csv`` and ``intersection.json`` with the run's metadata."""
    out = Path(out)
    meta = run_metadata(result.config, result.seeds)
    files = {"csv_linear": write_csv(out / "fig5_linear.csv", result.lin_rows, meta)}
    if result.world_rows:
        files["csv_worlds"] = write_csv(out / "transfer_worlds.csv", result.world_rows, meta)
    files["json"] = write_json(out / "intersection.json", result.data, meta)
    return files


def headline(h: dict) -> str:
    """The headline numbers as printed lines."""
    lines = [
        f"Fig. 5 (linear game): slope c = {h['slope']:.4g} (log-log slope {h['loglog_slope']:.3f}); "
        f"linear until eps = {h['linear_until']}, faster from {h['nonlinear_from']}",
        "  median |sum| per eps: " + ", ".join(f"{e}: {m:.4g}" for e, m in h["medians"].items()),
        f"  eps = 0: {h['epsilon_zero_total']:.3g} (expert total cost {h['expert_total_cost']:.4g}); "
        f"xi = {h['xi']:.4g}",
    ]
    for w, d in h["worlds"].items():
        lines.append(
            f"  {w}: "
            + ", ".join(
                f"{e}: {v['median_abs_mc']:.4g} +- {v['median_mc_se']:.2g} "
                f"(linear {v['median_abs_linear']:.4g})"
                for e, v in d.items()
            )
        )
    lines.append(f"wall time {h['wall_time_s']:.1f} s")
    return "\n".join(lines)


def main(argv=None) -> dict:
    """Parse ``argv``, run, write the figures and files, print the headline; returns the headline
    numbers (also in ``intersection.json``) with ``files``: {name: path}."""
    from baselines.experiments import run_main

    return run_main(sys.modules[__name__], argv)


if __name__ == "__main__":
    main()
