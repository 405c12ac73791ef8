"""Three cars at an unsignalised cross intersection (the paper's Section IV.B), as an LQ game.

The model (documented in docs/scenarios.md; after the authors' public chance-constrained LQG game code):

* **Cars.**  Car i has state s^i = (p_x, p_y, theta, v) and input u^i = (theta_dot, v_dot), with
  unicycle kinematics p_x' = v cos(theta), p_y' = v sin(theta), theta' = u_1, v' = u_2.  The joint
  state stacks the cars car-major, x = (s^1, s^2, s^3) (n = 12); player i owns car i's input
  (m_i = 2).  The input is held constant over a step of ``dt`` = 0.2 s and the model is stepped with
  one classical RK4 step (:func:`rk4_step`); T = 50 steps (10 s).
* **Starts and goals** (the authors' numbers): car 1 (3, -1, pi, 1) -> (-2, -1, pi, 0) driving west,
  car 2 (-3, 1, 0, 1) -> (3, 1, 0, 0) driving east, car 3 (-1, 4, -pi/2, 2) -> (-1, -3, -pi/2, 0)
  driving south and crossing both other lanes.
* **Cost of car i** at x_k (k = 1..T) and u_{k-1}, written as the true (non-quadratic) stage cost
  of :func:`stage_costs`, in our eq. (2) convention (no 1/2; the authors write the same functions
  and use 1/2 x'Hx + g'x for their expansions, so their Hessian H is twice our Q):

  - goal tracking  sum_c w_c (s^i_c - goal^i_c)^2, w = ``goal_weights`` = (100, 100, 80, 1), only for
    k > ``goal_cost_start`` = 20 (the authors' ``ref_cost_threshold``: the first 4 s are free);
  - input          ``input_weight`` |u^i|^2 = 200 (theta_dot^2 + v_dot^2);
  - speed          ``speed_weight`` v^2 = 50 v^2;
  - wall           ``wall_weight`` (max(0, |p_x| - h)^2 + max(0, |p_y| - h)^2), h = ``wall_half_size``
    = 3.5 (outside the 7 x 7 box), weight 0.04;
  - proximity      ``proximity_weight`` sum_{j != i} max(0, d - |p^i - p^j|)^2 with weight 500 and
    activation distance d = ``proximity_distance`` = 2.0 m (our choice: with the authors' d = 1.0 the
    equilibrium passes at 0.56 m, inside the collision distance; 2.0 m is one lane spacing and
    keeps every car pair at >= 1.2 m).  ``collision_distance`` = 0.8 m defines a collision.

* **Reference trajectory.**  The LQ game is the local approximation of this nonlinear game along a
  reference (x_bar_t, u_bar_t).  By default the reference is computed by iterating the local LQ
  game to a fixed point (iterative LQ games, Fridovich-Keil et al., ICRA 2020): start from the
  zero-input rollout, build the LQ game around the current reference, solve its feedback Nash
  equilibrium with :func:`~ilqg_envs.core.nash.solve_nash`, roll the equilibrium policy out on the
  nonlinear model (step size halved until no state moves by more than ``ilq_trust_region``), repeat
  until the inputs change by less than ``ilq_tolerance``.  At the fixed point the LQ game's Nash
  feed-forward in (dx, du) vanishes (``reference_info.residual`` reports its max), so the reference is a
  local feedback Nash trajectory of the nonlinear game and the LQ game is its linearisation.  Pass
  ``reference=(states, inputs)`` to linearise around a trajectory of your own instead.
* **Linearisation.**  A_t, B_t are the Jacobians of the RK4 step at (x_bar_t, u_bar_t)
  (``discretisation="rk4"``, the default: the exact linearisation of the model the nonlinear env
  steps) or the zero-order-hold discretisation exp([[J, B_c], [0, 0]] dt) of the continuous
  Jacobians frozen at (x_bar_t, u_bar_t) (``discretisation="expm"``, the authors' choice).
  Sigma0 = ``initial_std``^2 I (0.1 on every state, the authors' number), W_t = ``noise_std``^2 I
  (0.01, our choice).
* **Cost model** (:func:`cost_expansion`): in dx = x - x_bar, the state part of car i's stage
  cost is expanded to second order, c_x(x_bar_{k+1}) + l_k'dx_{k+1} + dx_{k+1}'Q_k dx_{k+1}, with
  the proximity term's Hessian replaced by its positive semidefinite Gauss-Newton part 2 w n n'
  (n the unit vector between the two cars; the dropped part is negative semidefinite); all other
  terms are quadratic or piecewise quadratic and are expanded exactly.  Every term's gradient lies
  in the range of its own curvature, so l_k lies in the range of Q_k.  The input cost 200 |u|^2 is
  kept exactly, in the absolute input u = u_bar + du.
* **Re-centring: the game's coordinates** (``docs/scenarios.md``, "Costs bounded below").  In
  du the input cost has a linear term 2 u_bar'R du that eq. (2) cannot hold.  Completing the square,
  (u_bar + du)'R(u_bar + du) = v'R v with v = u the absolute input, and the linear model
  dx_{k+1} = A_k dx_k + B_k du_k becomes z_{k+1} = A_k z_k + B_k v_k for z = dx - s with the shift
  s_{k+1} = A_k s_k - B_k u_bar_k, s_0 chosen to keep s closest to zero (:func:`recentring_shift`).
  z_t = x_t - (x_bar_t + s_t) and its inputs are the absolute inputs (``reference_states`` =
  x_bar + s, ``reference_inputs`` = 0); its costs are Q, l + 2 Q s, R (array index k of Q, l weighs
  z_{k+1}), bounded below (:func:`~ilqg_envs.scenarios.checks.check_bounded_below`, run at
  construction), and differ from the cost model by the constants ``stage_cost_offsets``.  This is
  an exact change of variables: the game's feedback Nash equilibrium, written in (dx, du)
  (:func:`deviation_strategy`), is the equilibrium of the cost model with its linear input term,
  and at the converged reference its feed-forward vanishes.  mu0 = start - x_bar_0 - s_0.

Public API: :class:`IntersectionConfig` (every number above, validated), :func:`intersection_scenario`
(the game plus the metadata the envs need, cached per configuration) and :func:`intersection_game`
(just the :class:`~ilqg_envs.core.game.LQGame`); the model functions :func:`unicycle_rhs`,
:func:`rk4_step`, :func:`rk4_jacobians`, :func:`expm_jacobians`, :func:`rollout`, :func:`stage_costs`,
:func:`pair_distances`; and the builders :func:`linearise`, :func:`cost_expansion`,
:func:`recentring_shift`, :func:`lq_game_along`, :func:`deviation_strategy`, :func:`compute_reference`.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..core.game import (
    AffineStrategy,
    LinearGaussianDynamics,
    LQGame,
    QuadraticCosts,
    SharedConstraints,
)
from ..core.nash import solve_nash
from ..errors import ConfigError, GameDimensionError
from .base import ReferenceScenario
from .checks import check_bounded_below

__all__ = [
    "IntersectionConfig",
    "IntersectionScenario",
    "intersection_scenario",
    "intersection_game",
    "unicycle_rhs",
    "rk4_step",
    "rk4_jacobians",
    "expm_jacobians",
    "rollout",
    "stage_costs",
    "pair_distances",
    "linearise",
    "cost_expansion",
    "ChanceConstraints",
    "chance_constraints",
    "closed_loop_covariances",
    "recentring_shift",
    "lq_game_along",
    "deviation_strategy",
    "compute_reference",
    "STATE_NAMES",
    "INPUT_NAMES",
]

STATE_NAMES = ("p_x", "p_y", "theta", "v")
INPUT_NAMES = ("theta_dot", "v_dot")
NX, NU = 4, 2  # per car

#: The authors' start states (p_x, p_y, theta, v), one row per car.
STARTS = ((3.0, -1.0, np.pi, 1.0), (-3.0, 1.0, 0.0, 1.0), (-1.0, 4.0, -np.pi / 2, 2.0))
#: Weight of the soft proximity cost of the unconstrained game (``proximity_weight`` default).
PROXIMITY_WEIGHT = 500.0
#: The authors' goal states, one row per car.
GOALS = ((-2.0, -1.0, np.pi, 0.0), (3.0, 1.0, 0.0, 0.0), (-1.0, -3.0, -np.pi / 2, 0.0))


@dataclass(frozen=True)
class IntersectionConfig:
    """Every number of the intersection scenario, with the defaults documented in the module.

    Attributes:
        dt: step length in s (0.2).  horizon: T, number of steps (50, i.e. 10 s).
        starts, goals: (N, 4) per-car (p_x, p_y, theta, v); the authors' three cars by default.
        goal_weights: (4,) weights of the goal-tracking term on (p_x, p_y, theta, v).
        goal_cost_start: goal tracking weighs x_k only for k > goal_cost_start (20).
        input_weight: weight of theta_dot^2 and v_dot^2 (200; R = 200 I in eq. (2)).
        speed_weight: weight of v^2 (50).
        wall_weight, wall_half_size: weight (0.04) of the squared distance outside the box
            |p_x|, |p_y| <= wall_half_size (3.5).
        proximity_weight, proximity_distance: w max(0, d - r)^2 per other car, w = 500 (0 by default
            when ``constrained``), d = 2.0 m.
        collision_distance: two cars closer than this (0.8 m) have collided.
        initial_std: standard deviation of every initial state coordinate (0.1): Sigma0.
        noise_std: standard deviation of the per-step process noise on every state (0.01): W.
        discretisation: "rk4" (Jacobians of the RK4 step) or "expm" (zero-order hold of the
            frozen continuous Jacobians).
        ilq_max_iterations, ilq_tolerance, ilq_trust_region: the reference iteration (200, 1e-6 on
            the largest input change, 0.5 m/rad/(m/s) on the largest state change per iteration).
        constrained: add the chance constraints Pr(||p^i_k - p^j_k|| >= radius) >= 1 - delta for
            every pair of cars and k = 1..T, as shared affine constraints (:func:`chance_constraints`).
        delta: violation probability per constraint row (0.05), or of all rows together with
            ``union_bound`` (then each row gets delta / (number of rows)).
        radius: the distance r the chance constraint keeps (1.0 m).
    """

    dt: float = 0.2
    horizon: int = 50
    starts: tuple = STARTS
    goals: tuple = GOALS
    goal_weights: tuple = (100.0, 100.0, 80.0, 1.0)
    goal_cost_start: int = 20
    input_weight: float = 200.0
    speed_weight: float = 50.0
    wall_weight: float = 0.04
    wall_half_size: float = 3.5
    proximity_weight: float | None = None
    proximity_distance: float = 2.0
    collision_distance: float = 0.8
    initial_std: float = 0.1
    noise_std: float = 0.01
    discretisation: str = "rk4"
    ilq_max_iterations: int = 200
    ilq_tolerance: float = 1e-6
    ilq_trust_region: float = 0.5
    constrained: bool = False
    delta: float = 0.05
    radius: float = 1.0
    union_bound: bool = False

    def __post_init__(self):
        if not isinstance(self.constrained, (bool, np.bool_)):
            raise ConfigError(f"constrained: expected True or False, found {self.constrained!r}")
        if not isinstance(self.union_bound, (bool, np.bool_)):
            raise ConfigError(f"union_bound: expected True or False, found {self.union_bound!r}")
        object.__setattr__(self, "constrained", bool(self.constrained))
        object.__setattr__(self, "union_bound", bool(self.union_bound))
        if (
            self.proximity_weight is None
        ):  # the soft collision cost is off by default in the constrained game
            object.__setattr__(
                self, "proximity_weight", 0.0 if self.constrained else PROXIMITY_WEIGHT
            )
        d = self.delta
        if (
            not isinstance(d, (int, float, np.integer, np.floating))
            or isinstance(d, bool)
            or not 0.0 < d < 0.5
        ):
            raise ConfigError(f"delta: expected a number in (0, 0.5), found {d!r}")
        object.__setattr__(self, "delta", float(d))

        def positive(name, strict=True):
            v = getattr(self, name)
            if (
                not isinstance(v, (int, float, np.integer, np.floating))
                or isinstance(v, bool)
                or not np.isfinite(v)
                or (v <= 0 if strict else v < 0)
            ):
                raise ConfigError(
                    f"{name}: expected a finite number {'>' if strict else '>='} 0, found {v!r}"
                )
            object.__setattr__(self, name, float(v))

        def integer(name, lo):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < lo:
                raise ConfigError(f"{name}: expected an integer >= {lo}, found {v!r}")
            object.__setattr__(self, name, int(v))

        for name in (
            "dt",
            "input_weight",
            "proximity_distance",
            "collision_distance",
            "ilq_tolerance",
            "ilq_trust_region",
            "radius",
        ):
            positive(name)
        for name in (
            "speed_weight",
            "wall_weight",
            "wall_half_size",
            "proximity_weight",
            "initial_std",
            "noise_std",
        ):
            positive(name, strict=False)
        integer("horizon", 1)
        integer("goal_cost_start", 0)
        integer("ilq_max_iterations", 0)
        states = {}
        for name in ("starts", "goals"):
            try:
                a = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"{name}: expected an (N, 4) array of numbers, found {getattr(self, name)!r}"
                ) from None
            if a.ndim != 2 or a.shape[1] != NX or a.shape[0] < 1 or not np.all(np.isfinite(a)):
                raise ConfigError(
                    f"{name}: expected a finite (N, 4) array of (p_x, p_y, theta, v), found shape {a.shape}"
                )
            states[name] = a
        if states["goals"].shape != states["starts"].shape:
            raise ConfigError(
                f"goals: expected shape {states['starts'].shape} (as starts), found {states['goals'].shape}"
            )
        gw = np.asarray(self.goal_weights, dtype=float)
        if gw.shape != (NX,) or not np.all(np.isfinite(gw)) or np.any(gw < 0):
            raise ConfigError(
                f"goal_weights: expected 4 finite weights >= 0, found {self.goal_weights!r}"
            )
        if self.discretisation not in ("rk4", "expm"):
            raise ConfigError(
                f"discretisation: expected 'rk4' or 'expm', found {self.discretisation!r}"
            )
        # canonical hashable tuples (the scenario cache is keyed on the config)
        object.__setattr__(self, "starts", tuple(map(tuple, states["starts"].tolist())))
        object.__setattr__(self, "goals", tuple(map(tuple, states["goals"].tolist())))
        object.__setattr__(self, "goal_weights", tuple(gw.tolist()))

    @property
    def n_cars(self) -> int:
        return len(self.starts)

    @property
    def n_states(self) -> int:
        return NX * self.n_cars

    @classmethod
    def from_kwargs(cls, **kwargs) -> IntersectionConfig:
        """Build from keyword overrides, rejecting unknown keys with a ConfigError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ConfigError(
                f"intersection config: unknown key(s) {unknown}; expected some of {sorted(known)}"
            )
        return cls(**kwargs)


# ----------------------------------------------------------------------------------------------
# the nonlinear model (vectorised over any leading axes; the last axes are (..., 4) and (..., 2))


def unicycle_rhs(s: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Continuous-time unicycle: s (..., 4) = (p_x, p_y, theta, v), u (..., 2) -> ds/dt (..., 4)."""
    v, th = s[..., 3], s[..., 2]
    w, a, v = np.broadcast_arrays(u[..., 0], u[..., 1], v)
    return np.stack([v * np.cos(th), v * np.sin(th), w, a], axis=-1)


def rk4_step(s: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One classical RK4 step of :func:`unicycle_rhs` with u held constant: (..., 4) -> (..., 4)."""
    k1 = unicycle_rhs(s, u)
    k2 = unicycle_rhs(s + 0.5 * dt * k1, u)
    k3 = unicycle_rhs(s + 0.5 * dt * k2, u)
    k4 = unicycle_rhs(s + dt * k3, u)
    return s + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _state_jacobian(s: np.ndarray) -> np.ndarray:
    """d(unicycle_rhs)/ds, (..., 4, 4)."""
    J = np.zeros(s.shape[:-1] + (NX, NX))
    v, c, sn = s[..., 3], np.cos(s[..., 2]), np.sin(s[..., 2])
    J[..., 0, 2], J[..., 0, 3] = -v * sn, c
    J[..., 1, 2], J[..., 1, 3] = v * c, sn
    return J


_BU = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # d(unicycle_rhs)/du


def rk4_jacobians(s: np.ndarray, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians (A (..., 4, 4), B (..., 4, 2)) of :func:`rk4_step` at (s, u), by the chain rule."""
    eye = np.eye(NX)
    k1 = unicycle_rhs(s, u)
    J = _state_jacobian(s)
    dkx, dku = J, np.broadcast_to(_BU, J.shape[:-2] + (NX, NU))
    sum_x, sum_u = dkx.copy(), dku.copy()
    k = k1
    for h, wgt in ((0.5 * dt, 2.0), (0.5 * dt, 2.0), (dt, 1.0)):
        si = s + h * k
        J = _state_jacobian(si)
        dkx, dku = J @ (eye + h * dkx), J @ (h * dku) + _BU
        sum_x, sum_u = sum_x + wgt * dkx, sum_u + wgt * dku
        k = unicycle_rhs(si, u)
    return eye + (dt / 6.0) * sum_x, (dt / 6.0) * sum_u


def expm_jacobians(s: np.ndarray, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of the continuous Jacobians frozen at (s, u).

    exp([[J, B_c], [0, 0]] dt) = [[A, B], [0, I]] with J = d f/ds (s), B_c = d f/du; exact for the
    linear time-invariant system ds/dt = J s + B_c u over one step.  For the unicycle the augmented
    matrix M is nilpotent (J maps (theta, v) into (p_x, p_y), B_c maps u into (theta, v): M^3 = 0),
    so the exponential is exactly I + M + M^2 / 2: A = I + dt J, B = dt B_c + dt^2 / 2 J B_c.
    Returns (A (..., 4, 4), B (..., 4, 2)).
    """
    J = _state_jacobian(s)
    A = np.eye(NX) + dt * J
    B = dt * _BU + (0.5 * dt * dt) * (J @ _BU)
    return A, B


def rollout(s0: np.ndarray, inputs: np.ndarray, dt: float) -> np.ndarray:
    """Open-loop RK4 rollout: s0 (..., N, 4), inputs (T, ..., N, 2) -> states (T+1, ..., N, 4)."""
    out = np.empty((inputs.shape[0] + 1,) + np.shape(s0))
    out[0] = s0
    for t in range(inputs.shape[0]):
        out[t + 1] = rk4_step(out[t], inputs[t], dt)
    return out


def pair_distances(s: np.ndarray) -> np.ndarray:
    """Distances between car positions: s (..., N, 4) -> (..., N(N-1)/2), pairs (0,1), (0,2), ..., (1,2), ..."""
    i, j = np.triu_indices(s.shape[-2], k=1)
    d = s[..., i, :2] - s[..., j, :2]
    return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)


def stage_costs(config: IntersectionConfig, k: int, s_next: np.ndarray, u: np.ndarray) -> dict:
    """The true (nonlinear) stage cost of every car at x_k = s_next and u_{k-1} = u, eq. (2) convention.

    Args:
        config: the scenario's :class:`IntersectionConfig`.
        k: index of the state s_next (1..T): goal tracking applies when k > ``goal_cost_start``.
        s_next: (..., N, 4) absolute car states.  u: (..., N, 2) absolute inputs.

    Returns:
        dict of (..., N) arrays: ``goal``, ``input``, ``speed``, ``wall``, ``proximity``, ``total``,
        and ``min_distance`` (from each car to the nearest other car; inf for a single car).
    """
    goals = np.asarray(config.goals)
    gw = np.asarray(config.goal_weights)
    err = s_next - goals
    goal = (err**2 @ gw) * (1.0 if k > config.goal_cost_start else 0.0)
    inp = config.input_weight * np.sum(u**2, axis=-1)
    speed = config.speed_weight * s_next[..., 3] ** 2
    out = np.maximum(np.abs(s_next[..., :2]) - config.wall_half_size, 0.0)
    wall = config.wall_weight * np.sum(out**2, axis=-1)
    dp = s_next[..., :, None, :2] - s_next[..., None, :, :2]
    r = np.sqrt(np.sum(dp**2, axis=-1))  # (..., N, N), zero diagonal
    N = s_next.shape[-2]
    pen = np.maximum(config.proximity_distance - r, 0.0) ** 2 * (1.0 - np.eye(N))
    prox = config.proximity_weight * np.sum(pen, axis=-1)
    total = goal + inp + speed + wall + prox
    dmin = np.min(r + np.diag(np.full(N, np.inf)), axis=-1)
    return dict(
        goal=goal, input=inp, speed=speed, wall=wall, proximity=prox, total=total, min_distance=dmin
    )


# ----------------------------------------------------------------------------------------------
# the LQ game along a reference


def _check_reference(config: IntersectionConfig, states, inputs) -> tuple[np.ndarray, np.ndarray]:
    """Reference (states, inputs) as car-shaped float arrays (T+1, N, 4), (T, N, 2).

    Accepts the car-shaped arrays or the flat ones of the scenario protocol, (T+1, n) and (T, M).
    """
    T, N = config.horizon, config.n_cars
    try:
        xs = np.asarray(states, dtype=float)
        us = np.asarray(inputs, dtype=float)
    except (TypeError, ValueError):
        raise GameDimensionError("reference: expected arrays of numbers (states, inputs)") from None
    if xs.shape == (T + 1, NX * N):
        xs = xs.reshape(T + 1, N, NX)
    if us.shape == (T, NU * N):
        us = us.reshape(T, N, NU)
    if xs.shape != (T + 1, N, NX):
        raise GameDimensionError(
            f"reference states: expected shape {(T + 1, N, NX)} or {(T + 1, NX * N)}, "
            f"found {xs.shape}"
        )
    if us.shape != (T, N, NU):
        raise GameDimensionError(
            f"reference inputs: expected shape {(T, N, NU)} or {(T, NU * N)}, found {us.shape}"
        )
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(us))):
        raise GameDimensionError("reference: expected finite states and inputs, found NaN or inf")
    return xs, us


def linearise(config: IntersectionConfig, ref_states: np.ndarray, ref_inputs: np.ndarray):
    """Joint deviation dynamics along a reference: (A (T, n, n), [B^i (T, n, 2)]), block-diagonal per car.

    ``ref_states`` (T+1, N, 4), ``ref_inputs`` (T, N, 2); uses ``config.discretisation``.
    """
    xs, us = _check_reference(config, ref_states, ref_inputs)
    T, N = config.horizon, config.n_cars
    jac = rk4_jacobians if config.discretisation == "rk4" else expm_jacobians
    Ac, Bc = jac(xs[:-1], us, config.dt)  # (T, N, 4, 4), (T, N, 4, 2)
    n = NX * N
    A = np.zeros((T, n, n))
    Bs = []
    for i in range(N):
        sl = slice(NX * i, NX * (i + 1))
        A[:, sl, sl] = Ac[:, i]
        B = np.zeros((T, n, NU))
        B[:, sl] = Bc[:, i]
        Bs.append(B)
    return A, Bs


def cost_expansion(config: IntersectionConfig, ref_states: np.ndarray, ref_inputs: np.ndarray):
    """Quadratic model of the state costs in dx = x - x_bar, and the (exact) input cost.

    Returns (Q (N, T, n, n) PSD, l (N, T, n), R (N, T, 2, 2)) in the eq. (2) convention: index k of
    Q, l weights dx_{k+1}; l lies in the range of Q (every term's gradient lies in the range of its
    own curvature).  The stage cost of car i is modelled as
    c_x^i(x_bar_{k+1}) + l^i_k' dx_{k+1} + dx_{k+1}' Q^i_k dx_{k+1} + u^i_k' R u^i_k with the *absolute*
    input u^i_k (the input cost is quadratic, so this is exact in u); :func:`lq_game_along` turns it
    into a game of eq. (2) by re-centring (module docstring).
    """
    xs, us = _check_reference(config, ref_states, ref_inputs)
    T, N, n = config.horizon, config.n_cars, config.n_states
    X = xs[1:]  # (T, N, 4): x_{k+1}
    goals = np.asarray(config.goals)
    gw = np.asarray(config.goal_weights)
    Q = np.zeros((N, T, n, n))
    l = np.zeros((N, T, n))
    on = (np.arange(1, T + 1) > config.goal_cost_start).astype(float)  # (T,)
    h = config.wall_half_size
    for i in range(N):
        o = NX * i
        idx = np.arange(o, o + NX)
        # goal tracking: w (s - g)^2 -> Q = w, l = 2 w (s_bar - g)
        Q[i][:, idx, idx] += on[:, None] * gw
        l[i][:, o : o + NX] += on[:, None] * 2.0 * gw * (X[:, i] - goals[i])
        # speed: w v^2
        Q[i][:, o + 3, o + 3] += config.speed_weight
        l[i][:, o + 3] += 2.0 * config.speed_weight * X[:, i, 3]
        # wall: w max(0, |p| - h)^2, piecewise quadratic, expanded on the active side
        p = X[:, i, :2]
        e = np.abs(p) - h
        act = e > 0
        for c in range(2):
            Q[i][:, o + c, o + c] += config.wall_weight * act[:, c]
            l[i][:, o + c] += (
                2.0 * config.wall_weight * np.where(act[:, c], e[:, c] * np.sign(p[:, c]), 0.0)
            )
        # proximity: w max(0, d - r)^2; gradient -2 w (d - r) a, Gauss-Newton Hessian 2 w a a'
        for j in range(N):
            if j == i:
                continue
            dp = X[:, i, :2] - X[:, j, :2]
            r = np.linalg.norm(dp, axis=-1)
            act = (r < config.proximity_distance) & (r > 0)
            nvec = np.where(act[:, None], dp / np.where(r > 0, r, 1.0)[:, None], 0.0)
            a = np.zeros((T, n))
            a[:, o : o + 2] = nvec
            a[:, NX * j : NX * j + 2] = -nvec
            gap = np.where(act, config.proximity_distance - r, 0.0)
            l[i] += -2.0 * config.proximity_weight * gap[:, None] * a
            Q[i] += config.proximity_weight * a[:, :, None] * a[:, None, :]
    R = np.broadcast_to(config.input_weight * np.eye(NU), (N, T, NU, NU)).copy()
    return Q, l, R


def recentring_shift(A: np.ndarray, Bs, ref_inputs_flat: np.ndarray) -> np.ndarray:
    """s (T+1, n): s_{k+1} = A_k s_k - sum_i B^i_k u_bar^i_k (module docstring, "Re-centring").

    Every solution of this recursion removes the input cost's linear term exactly; they differ by
    s_0.  We take the one closest to zero, s_0 = argmin sum_k ||s_k||^2 (least squares over the
    horizon), so that the game's origin x_bar + s stays near the reference.  The game's coordinates
    are then z = dx - s with the absolute inputs as game inputs.
    """
    T, n = A.shape[0], A.shape[1]
    Ball = np.concatenate(list(Bs), axis=-1)
    s = np.zeros((T + 1, n))
    Phi = np.empty((T + 1, n, n))  # Phi_k = A_{k-1} ... A_0
    Phi[0] = np.eye(n)
    for k in range(T):
        s[k + 1] = A[k] @ s[k] - Ball[k] @ ref_inputs_flat[k]
        Phi[k + 1] = A[k] @ Phi[k]
    s0 = -np.linalg.lstsq(Phi.reshape(-1, n), s.reshape(-1), rcond=None)[0]
    return s + Phi @ s0


@dataclass(frozen=True, eq=False)
class _Expansion:
    game: LQGame
    shift: np.ndarray  # (T+1, n)
    offsets: np.ndarray  # (T, N)


def _expand(config: IntersectionConfig, xs: np.ndarray, us: np.ndarray) -> _Expansion:
    """The re-centred LQ game along (xs (T+1, N, 4), us (T, N, 2)), its shift and stage-cost offsets."""
    T, N, n = config.horizon, config.n_cars, config.n_states
    A, Bs = linearise(config, xs, us)
    Q, l_dx, R = cost_expansion(config, xs, us)
    s = recentring_shift(A, Bs, us.reshape(T, -1))
    S1 = s[1:]  # index k weighs z_{k+1}
    l = l_dx + 2.0 * np.einsum("itab,tb->ita", Q, S1)
    cx = np.stack(
        [stage_costs(config, k + 1, xs[k + 1], np.zeros((N, NU)))["total"] for k in range(T)]
    )  # (T, N)
    offsets = cx + np.einsum("ita,ta->ti", l_dx, S1) + np.einsum("ta,itab,tb->ti", S1, Q, S1)
    mu0 = (np.asarray(config.starts) - xs[0]).reshape(n) - s[0]  # the start in z = dx - s
    dyn = LinearGaussianDynamics(
        A, Bs, W=config.noise_std**2 * np.eye(n), mu0=mu0, Sigma0=config.initial_std**2 * np.eye(n)
    )
    game = LQGame(dyn, QuadraticCosts(list(Q), list(l), list(R)))
    check_bounded_below(game)
    return _Expansion(game, s, offsets)


def lq_game_along(
    config: IntersectionConfig, ref_states: np.ndarray, ref_inputs: np.ndarray
) -> LQGame:
    """The (re-centred) LQ game along (ref_states (T+1, N, 4), ref_inputs (T, N, 2)).

    Its state is z = x - (x_bar + s) and its inputs are the absolute inputs (module docstring);
    checked bounded below (:func:`~ilqg_envs.scenarios.checks.check_bounded_below`).
    """
    xs, us = _check_reference(config, ref_states, ref_inputs)
    return _expand(config, xs, us).game


def deviation_strategy(
    strategy: AffineStrategy, shift: np.ndarray, ref_inputs_flat: np.ndarray
) -> AffineStrategy:
    """A strategy of the re-centred game, v = -K z - a, written in (dx, du) = (x - x_bar, u - u_bar):
    du = -K dx - (a + u_bar - K s).  Returns that :class:`AffineStrategy` (same K)."""
    K = strategy.K_all  # (T, M, n)
    alpha = strategy.alpha_all + ref_inputs_flat - np.einsum("tmn,tn->tm", K, shift[:-1])
    sl = strategy.input_slices
    return AffineStrategy([K[:, s_] for s_ in sl], [alpha[:, s_] for s_ in sl])


@dataclass(frozen=True, eq=False)
class ChanceConstraints:
    """The collision chance constraints of the constrained intersection as shared affine constraints.

    Row o = p T + (k - 1) is pair ``pairs[p]`` = (i, j), i < j, at x_k (k = 1..T):
    n' E[p^i_k - p^j_k] >= radius + quantile sigma[p, k-1], written C[o, k-1] E[z_k] + d[o] <= 0 on the
    game's state z (``docs/scenarios.md``, "The chance-constrained intersection").

    Attributes:
        constraints: the :class:`~ilqg_envs.core.game.SharedConstraints` (O = P T rows).
        pairs: (P, 2) car indices.  directions: (P, T, 2) unit vectors n between the two cars'
            linearisation positions at x_1..x_T.
        sigma: (P, T) standard deviation of n'(p^i_k - p^j_k) under the equilibrium gains.
        quantile: z_{1 - delta_row}.  delta_row: violation probability allowed per row.
        radius: r.
    """

    constraints: SharedConstraints
    pairs: np.ndarray
    directions: np.ndarray
    sigma: np.ndarray
    quantile: float
    delta_row: float
    radius: float

    def halfplane_margins(self, states) -> np.ndarray:
        """n'(p^i_k - p^j_k) - radius for absolute joint states (..., T+1, n): (..., P T), row order.

        Negative: the linearised collision constraint n'(p^i - p^j) >= r fails on that realisation.
        """
        x = np.asarray(states, dtype=float)
        P, T = self.directions.shape[:2]
        cars = x[..., 1:, :].reshape(x.shape[:-2] + (T, -1, NX))
        out = []
        for p, (i, j) in enumerate(self.pairs):
            dp = cars[..., :, i, :2] - cars[..., :, j, :2]  # (..., T, 2)
            out.append(np.sum(dp * self.directions[p], axis=-1) - self.radius)
        return np.concatenate(out, axis=-1)


def closed_loop_covariances(game: LQGame, K_all: np.ndarray) -> np.ndarray:
    """Sigma (T+1, n, n) of the state under u = -K x - alpha: Sigma_{k+1} = F_k Sigma_k F_k' + W_k,
    F_k = A_k - B_k K_k, Sigma_0 = Sigma0 (independent of alpha, hence of the shared dual)."""
    d = game.dynamics
    S = np.empty((game.T + 1, game.n_states, game.n_states))
    S[0] = d.Sigma0
    for k in range(game.T):
        F = d.A[k] - d.B_all[k] @ K_all[k]
        S[k + 1] = F @ S[k] @ F.T + d.W[k]
    return S


def chance_constraints(
    config: IntersectionConfig,
    game: LQGame,
    origin_states: np.ndarray,
    linearisation_car_states: np.ndarray,
) -> ChanceConstraints:
    """Linearised, covariance-tightened collision chance constraints for every pair of cars and k = 1..T.

    Args:
        config: gives ``delta``, ``radius``, ``union_bound``.
        game: the (unconstrained) intersection game; its feedback Nash gains are the gains of every
            generalized equilibrium of the constrained game (the dual enters alpha only), so they
            fix the covariance.
        origin_states: (T+1, n) the origin of the game's coordinates (``reference_states``).
        linearisation_car_states: (T+1, N, 4) the trajectory whose positions give the directions n.
    """
    from scipy.stats import norm

    T, N, n = config.horizon, config.n_cars, config.n_states
    pairs = np.array([(i, j) for i in range(N) for j in range(i + 1, N)], dtype=int).reshape(-1, 2)
    P = len(pairs)
    O = P * T
    delta_row = config.delta / O if config.union_bound else config.delta
    zq = float(norm.ppf(1.0 - delta_row))
    K = solve_nash(game.replace(constraints=None)).strategy.K_all
    Sig = closed_loop_covariances(game, K)
    C = np.zeros((O, T, n))
    d = np.zeros(O)
    dirs = np.zeros((P, T, 2))
    sig = np.zeros((P, T))
    pos = linearisation_car_states[1:, :, :2]  # (T, N, 2)
    for p, (i, j) in enumerate(pairs):
        diff = pos[:, i] - pos[:, j]
        dist = np.linalg.norm(diff, axis=-1)
        if np.any(dist <= 1e-9):
            k = int(np.argmin(dist))
            raise ConfigError(
                f"constrained: cars {i} and {j} coincide at x_{k + 1} of the linearisation "
                "trajectory; the chance constraint's direction is undefined"
            )
        nv = diff / dist[:, None]
        dirs[p] = nv
        for k in range(T):
            a = np.zeros(n)
            a[NX * i : NX * i + 2] = nv[k]
            a[NX * j : NX * j + 2] = -nv[k]
            sig[p, k] = np.sqrt(max(float(a @ Sig[k + 1] @ a), 0.0))
            o = p * T + k
            C[o, k] = -a
            d[o] = config.radius + zq * sig[p, k] - a @ origin_states[k + 1]
    return ChanceConstraints(
        SharedConstraints(C, d), pairs, dirs, sig, zq, float(delta_row), config.radius
    )


def _closed_loop_rollout(config, xs, us, K, alpha, eta):
    """Nonlinear rollout of u_t = u_bar_t - K_t (x_t - x_bar_t) - eta alpha_t from the starts."""
    T, N = config.horizon, config.n_cars
    new_x = np.empty_like(xs)
    new_u = np.empty_like(us)
    new_x[0] = np.asarray(config.starts)
    for t in range(T):
        du = -(K[t] @ (new_x[t] - xs[t]).reshape(-1)) - eta * alpha[t]
        new_u[t] = us[t] + du.reshape(N, NU)
        new_x[t + 1] = rk4_step(new_x[t], new_u[t], config.dt)
    return new_x, new_u


@dataclass(frozen=True)
class ReferenceInfo:
    """Status of the reference iteration: iterations run, converged, last input change, max |alpha|."""

    iterations: int
    converged: bool
    input_change: float
    residual: float


def compute_reference(config: IntersectionConfig) -> tuple[np.ndarray, np.ndarray, ReferenceInfo]:
    """Iterate the local LQ game to a fixed point (module docstring): (states, inputs, info).

    states (T+1, N, 4), inputs (T, N, 2).  Warns (RuntimeWarning) when it does not converge within
    ``config.ilq_max_iterations``; ``info.residual`` is max |alpha| of the final game's equilibrium.
    """
    T, N = config.horizon, config.n_cars
    us = np.zeros((T, N, NU))
    xs = rollout(np.asarray(config.starts), us, config.dt)

    def local_nash(xs, us):  # the equilibrium of the local game in (dx, du) coordinates
        ex = _expand(config, xs, us)
        return deviation_strategy(solve_nash(ex.game).strategy, ex.shift, us.reshape(T, -1))

    change, it, converged = np.inf, 0, False
    for it in range(1, config.ilq_max_iterations + 1):  # noqa: B007 (read after the loop)
        strat = local_nash(xs, us)
        eta = 1.0
        while True:
            nx, nu = _closed_loop_rollout(config, xs, us, strat.K_all, strat.alpha_all, eta)
            if np.max(np.abs(nx - xs)) <= config.ilq_trust_region or eta < 1e-4:
                break
            eta *= 0.5
        change = float(np.max(np.abs(nu - us)))
        xs, us = nx, nu
        if change < config.ilq_tolerance:
            converged = True
            break
    residual = float(np.max(np.abs(local_nash(xs, us).alpha_all)))
    if not converged:
        warnings.warn(
            f"intersection reference: the LQ-game iteration did not converge in {config.ilq_max_iterations} "
            f"iterations (last input change {change:.3g}, max |alpha| {residual:.3g}); the game is the "
            "linearisation along the last iterate",
            RuntimeWarning,
            stacklevel=3,
        )
    return (
        xs,
        us,
        ReferenceInfo(iterations=it, converged=converged, input_change=change, residual=residual),
    )


# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class IntersectionScenario(ReferenceScenario):
    """The intersection LQ game with what the envs need beside it (a :class:`~ilqg_envs.scenarios.base.Scenario`).

    Attributes:
        config: the :class:`IntersectionConfig`.
        game: the :class:`~ilqg_envs.core.game.LQGame` in deviation coordinates (n = 4N, m_i = 2).
        reference_states: (T+1, n) the origin of the game's state coordinates, x_bar + s (the
            re-centred reference; ``reference_car_states`` is the same as (T+1, N, 4)).
        reference_inputs: (T, M) the origin of the game's inputs: zero (the game's inputs are the
            absolute inputs), M = 2N.
        linearisation_states: (T+1, n) x_bar, the trajectory the game linearises (a local Nash
            trajectory of the nonlinear game by default; ``linearisation_car_states`` (T+1, N, 4)).
        linearisation_inputs: (T, M) u_bar.
        shift: (T+1, n) s = reference_states - linearisation_states (:func:`recentring_shift`).
        stage_cost_offsets: (T, N) the constants the game's stage costs drop: the quadratic model of
            car i's true stage cost at step k (:func:`cost_expansion`) is the game's stage cost plus
            ``[k, i]``.
        reference_info: :class:`ReferenceInfo` of the iteration (None for a user-given reference).
        chance: the :class:`ChanceConstraints` of a constrained scenario (the game's shared
            constraints), else None.
    """

    config: IntersectionConfig
    game: LQGame
    reference_states: np.ndarray
    reference_inputs: np.ndarray
    linearisation_states: np.ndarray
    linearisation_inputs: np.ndarray
    shift: np.ndarray
    stage_cost_offsets: np.ndarray
    reference_info: ReferenceInfo | None = None
    chance: ChanceConstraints | None = None
    _nash: list = field(default_factory=list, repr=False)

    is_linear = False

    @property
    def T(self) -> int:
        return self.config.horizon

    @property
    def dt(self) -> float:
        return self.config.dt

    @property
    def n_cars(self) -> int:
        return self.config.n_cars

    @property
    def reference_car_states(self) -> np.ndarray:
        """(T+1, N, 4) view of :attr:`reference_states`."""
        return self.reference_states.reshape(self.T + 1, self.n_cars, NX)

    @property
    def linearisation_car_states(self) -> np.ndarray:
        """(T+1, N, 4) view of :attr:`linearisation_states` (x_bar)."""
        return self.linearisation_states.reshape(self.T + 1, self.n_cars, NX)

    @property
    def linearisation_car_inputs(self) -> np.ndarray:
        """(T, N, 2) view of :attr:`linearisation_inputs` (u_bar)."""
        return self.linearisation_inputs.reshape(self.T, self.n_cars, NU)

    def linearisation_point(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """(x_bar_t (n,), u_bar_t (M,)): where the game's A_t, B_t are the world's Jacobians."""
        return self.linearisation_states[t], self.linearisation_inputs[min(t, self.T - 1)]

    def deviation_strategy(self, strategy: AffineStrategy | None = None) -> AffineStrategy:
        """A strategy of :attr:`game` written in (dx, du) = (x - x_bar, u - u_bar) (:func:`deviation_strategy`);
        default the equilibrium's (whose alpha vanishes at a converged reference)."""
        strategy = self.nash_strategy() if strategy is None else strategy
        return deviation_strategy(strategy, self.shift, self.linearisation_inputs)

    def nash_strategy(self) -> AffineStrategy:
        """The equilibrium strategy of :attr:`game` (deviation coordinates), computed once: the
        feedback Nash strategy, or the generalized Nash strategy when the game is constrained."""
        if not self._nash:
            if self.game.is_constrained:
                from ..core.gne import solve_gne

                self._nash.append(solve_gne(self.game).strategy)
            else:
                self._nash.append(solve_nash(self.game).strategy)
        return self._nash[0]

    def to_deviation(self, t: int, x) -> np.ndarray:
        """Absolute car states x (..., N, 4) or (..., n) at time t -> deviation dx (..., n)."""
        x = np.asarray(x, dtype=float)
        flat = x.reshape(x.shape[:-2] + (-1,)) if x.shape[-2:] == (self.n_cars, NX) else x
        return flat - self.reference_states[t]

    def nonlinear_step(self, t: int, x, u, rng: np.random.Generator | None = None) -> np.ndarray:
        """One RK4 step of the cars (:func:`rk4_step`): x (..., n), u (..., 2N) absolute -> (..., n);
        with ``rng`` the process noise N(0, noise_std^2 I) is added."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        N = self.n_cars
        x1 = rk4_step(x.reshape(x.shape[:-1] + (N, NX)), u.reshape(u.shape[:-1] + (N, NU)), self.dt)
        return self._add_noise(t, x1.reshape(x.shape), rng)

    def controller(
        self, strategy: AffineStrategy | None = None
    ) -> Callable[[int, np.ndarray], np.ndarray]:
        """A function (t, absolute state (..., N, 4) or (..., n)) -> absolute inputs (..., N, 2).

        ``strategy`` defaults to :meth:`nash_strategy`; it must be a strategy of :attr:`game`.
        """
        strategy = self.nash_strategy() if strategy is None else strategy
        if not isinstance(strategy, AffineStrategy):
            raise GameDimensionError(
                f"strategy: expected an AffineStrategy, found {type(strategy).__name__}"
            )
        strategy.check_compatible(self.game)

        def ctrl(t, x):
            u = self.absolute_inputs(strategy, t, x)
            return u.reshape(u.shape[:-1] + (self.n_cars, NU))

        return ctrl

    def rollout_strategy(
        self, strategy: AffineStrategy | None = None, n_rollouts: int = 0, seed=0
    ) -> np.ndarray:
        """Roll a strategy out on the nonlinear model (RK4).

        With ``n_rollouts = 0``: one noise-free rollout from the starts, (T+1, N, 4).  Otherwise
        ``n_rollouts`` rollouts (R, T+1, N, 4) with x_0 ~ N(starts, initial_std^2 I) and additive
        N(0, noise_std^2 I) noise after every step, drawn from ``numpy.random.default_rng(seed)``.
        """
        ctrl = self.controller(strategy)
        cfg = self.config
        x = np.asarray(cfg.starts, dtype=float)
        rng = None
        if n_rollouts:
            rng = np.random.default_rng(seed)
            x = x + cfg.initial_std * rng.standard_normal((n_rollouts,) + x.shape)
        out = np.empty((cfg.horizon + 1,) + x.shape)
        out[0] = x
        for t in range(cfg.horizon):
            x = rk4_step(x, ctrl(t, x), cfg.dt)
            if rng is not None:
                x = x + cfg.noise_std * rng.standard_normal(x.shape)
            out[t + 1] = x
        return out if rng is None else np.moveaxis(out, 0, 1)


def _reference_config(config: IntersectionConfig) -> IntersectionConfig:
    """The configuration whose local Nash trajectory the scenario linearises: its own, or for the
    constrained game the soft-cost game's (proximity on: a collision-free trajectory whose pair
    directions are well defined; ``docs/scenarios.md``)."""
    if not config.constrained:
        return config
    w = config.proximity_weight if config.proximity_weight > 0 else PROXIMITY_WEIGHT
    return replace(
        config, constrained=False, proximity_weight=w, delta=0.05, radius=1.0, union_bound=False
    )


@functools.lru_cache(maxsize=16)
def _cached_reference(config: IntersectionConfig):
    return compute_reference(config)


@functools.lru_cache(maxsize=16)
def _cached_scenario(config: IntersectionConfig) -> IntersectionScenario:
    xs, us, info = _cached_reference(_reference_config(config))
    return _make_scenario(config, xs, us, info)


def _make_scenario(config, xs, us, info):
    ex = _expand(config, xs, us)
    T, n = config.horizon, config.n_states
    xbar, ubar = np.array(xs).reshape(T + 1, n), np.array(us).reshape(T, -1)
    ref_x = xbar + ex.shift
    ref_u = np.zeros_like(ubar)
    game, chance = ex.game, None
    if config.constrained:
        chance = chance_constraints(config, game, ref_x, xbar.reshape(T + 1, config.n_cars, NX))
        game = game.replace(constraints=chance.constraints)
    arrays = (xbar, ubar, ref_x, ref_u, ex.shift, ex.offsets)
    for a in arrays:
        a.flags.writeable = False
    return IntersectionScenario(
        config=config,
        game=game,
        reference_states=ref_x,
        reference_inputs=ref_u,
        linearisation_states=xbar,
        linearisation_inputs=ubar,
        shift=ex.shift,
        stage_cost_offsets=ex.offsets,
        reference_info=info,
        chance=chance,
    )


def intersection_scenario(
    reference: tuple | None = None, config: IntersectionConfig | None = None, **overrides
) -> IntersectionScenario:
    """Three cars at an unsignalised intersection (Sec. IV.B), linearised along their reference.

    Args:
        reference: optional (states (T+1, N, 4), inputs (T, N, 2)) to linearise around instead of
            the computed local Nash trajectory (which is cached per configuration, ~1 s to compute).
        config: an :class:`IntersectionConfig`; or pass its fields as keyword ``overrides``
            (e.g. ``proximity_weight=300``, ``discretisation="expm"``).

    Raises:
        ConfigError: unknown or invalid configuration values.
        GameDimensionError: a reference of the wrong shape.
    """
    if config is not None and overrides:
        raise ConfigError(
            f"intersection_scenario: pass either config= or keyword overrides, found both ({sorted(overrides)})"
        )
    if config is None:
        config = IntersectionConfig.from_kwargs(**overrides)
    elif not isinstance(config, IntersectionConfig):
        raise ConfigError(f"config: expected an IntersectionConfig, found {type(config).__name__}")
    if reference is None:
        return _cached_scenario(config)
    try:
        states, inputs = reference
    except (TypeError, ValueError):
        raise GameDimensionError("reference: expected a pair (states, inputs)") from None
    xs, us = _check_reference(config, states, inputs)
    return _make_scenario(config, xs.copy(), us.copy(), None)


def intersection_game(**kwargs) -> LQGame:
    """The intersection LQ game (deviation coordinates); keyword arguments as :func:`intersection_scenario`."""
    return intersection_scenario(**kwargs).game
