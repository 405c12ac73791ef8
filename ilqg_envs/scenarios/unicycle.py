"""Three differential-drive robots (Nvidia JetBots) on several floor surfaces (paper, Section IV.C).

Model (per robot i; state (p_x, p_y, phi), inputs the wheel commands (u^l, u^r)):

    v     = R_w / 2   (k^r u^r + k^l u^l)        R_w = WHEEL_RADIUS = 0.032 m
    omega = R_w / L_a (k^r u^r - k^l u^l)        L_a = AXLE_LENGTH = 0.12 m
    p_x' = v cos(phi),  p_y' = v sin(phi),  phi' = omega

Wheel commands are normalised motor commands (|u| <= ``WHEEL_COMMAND_LIMIT`` = 1); the wheel
gains k (rad/s of wheel speed per unit command) depend on the surface.  The discrete-time model
is forward Euler with step dt = ``DT`` = 0.2 s, x_{t+1} = x_t + dt f(x_t, u_t) (``integrator=
"euler"``, the model the paper linearises; ``"rk4"`` integrates the same ODE more accurately).

Linearisation (paper, Section IV.C, with the identity term I that the printed A_t omits; docs/scenarios.md): along a
nominal trajectory (xbar_t, ubar_t) of the lab-floor model, in deviation coordinates
dx_t = x_t - xbar_t, du_t = u_t - ubar_t,

    dx_{t+1} = A_t dx_t + sum_i B_t^i du_t^i,
    A_t^i = I + dt [[0, 0, -vbar sin phibar], [0, 0, vbar cos phibar], [0, 0, 0]],
    B_t^i = dt R_w / 2 [[k^l cos phibar, k^r cos phibar], [k^l sin phibar, k^r sin phibar],
                        [-2 k^l / L_a, 2 k^r / L_a]].

As in the paper, a surface changes only B (through its gains); A, the nominal and the costs are
those of the lab floor, so the games of different surfaces differ by B alone.  On a surface
other than the lab floor the nominal is no longer a trajectory of the true model: that residual
drift is the model mismatch the transfer experiments measure.

Surfaces and their gains (``SURFACE_GAINS``).  For one robot, B_s - B_lab = dt R_w/2 M(phi)
diag(dk^l, dk^r) with M(phi) = [[c, c], [s, s], [-2/L_a, 2/L_a]]; its Gram matrix does not depend
on phi, so the dynamics error of eq. (15), epsilon = max_{t,i} ||B_s - B_lab||_2,
is a function of (dk^l, dk^r) alone; for dk^l = dk^r = delta it is dt R_w sqrt(2) / L_a * delta
= 0.0754 delta.  We model a surface as a slip that lowers the lab gains by delta * profile
(``SURFACE_SLIP_PROFILE``: paper and wet floor slip evenly, fabric drags the right wheel less)
and calibrate delta by root finding (:func:`calibrate_surface_gains`, Brent's method on the
closed-form epsilon) so that epsilon reproduces the paper's Table I: 0, 0.195, 0.618, 2.81.
With the lab gain ``LAB_FLOOR_GAIN`` = 37.5 rad/s per unit command (1.2 m/s at full command;
the authors' speed limit 0.6 m/s is half command), the wet floor keeps a gain of 0.244: its
robots barely move, as the paper reports ("the robots slipped and did not move").

    surface     k^l       k^r       epsilon
    lab_floor   37.5      37.5      0
    paper       34.9146   34.9146   0.195
    fabric      28.6714   29.9957   0.618
    wet_floor   0.2443    0.2443    2.81

The game (named defaults, all overridable in :func:`unicycle_scenario`): the robots start at the
vertices of an equilateral triangle of circumradius ``TRIANGLE_RADIUS`` = 0.6 m and each drives
to the next vertex counter-clockwise (``default_starts_goals``), over ``HORIZON`` = 25 steps
(5 s); the nominal drives the straight edge at constant speed (no collision: each vertex is
left at t = 0 and reached at t = T).  Robot i's stage cost of eq. (2), written on absolute
quantities (constants dropped in the deviation form):

    GOAL_WEIGHT ||p^i_{t+1} - g^i||^2 (TERMINAL_GOAL_WEIGHT at t+1 = T)
    + HEADING_WEIGHT (phi^i_{t+1} - phibar^i_{t+1})^2
    + COUPLING_WEIGHT sum_{j != i} ||dp^i_{t+1} - dp^j_{t+1}||^2     (keep the planned formation)
    + INPUT_WEIGHT ||u^i_t - ubar^i_t||^2.

The coupling term makes it a genuine game (each robot's equilibrium gain feeds back the others'
positions).  x_0 ~ N(xbar_0, diag(INITIAL_STD^2)) and w_t ~ N(0, diag(PROCESS_STD^2)) per robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ..core.game import LinearGaussianDynamics, LQGame, QuadraticCosts
from ..core.transfer import dynamics_epsilon as _dynamics_epsilon
from ..errors import ConfigError, GameDimensionError
from .base import ReferenceScenario
from .checks import check_bounded_below

__all__ = [
    "WHEEL_RADIUS",
    "AXLE_LENGTH",
    "DT",
    "HORIZON",
    "N_ROBOTS",
    "LAB_FLOOR_GAIN",
    "WHEEL_COMMAND_LIMIT",
    "SURFACES",
    "TABLE_I_EPSILON",
    "SURFACE_SLIP_PROFILE",
    "SURFACE_GAINS",
    "UnicycleScenario",
    "unicycle_scenario",
    "unicycle_game",
    "surface_gains",
    "calibrate_surface_gains",
    "epsilon_from_gains",
    "dynamics_epsilon",
    "unicycle_step",
    "linearize",
    "default_starts_goals",
]

WHEEL_RADIUS = 0.032
AXLE_LENGTH = 0.12
DT = 0.2
HORIZON = 25
N_ROBOTS = 3
#: Lab-floor wheel gain (rad/s of wheel speed per unit of normalised motor command).
LAB_FLOOR_GAIN = 37.5
#: Wheel commands are normalised to [-1, 1] (the env clips to this box).
WHEEL_COMMAND_LIMIT = 1.0
TRIANGLE_RADIUS = 0.6
GOAL_WEIGHT = 1.0
TERMINAL_GOAL_WEIGHT = 20.0
HEADING_WEIGHT = 0.1
COUPLING_WEIGHT = 0.5
INPUT_WEIGHT = 1.0
INITIAL_STD = (0.02, 0.02, 0.05)
PROCESS_STD = (0.005, 0.005, 0.01)

SURFACES = ("lab_floor", "paper", "fabric", "wet_floor")
#: The paper's Table I, column epsilon (eq. (15), against the lab floor).
TABLE_I_EPSILON = {"lab_floor": 0.0, "paper": 0.195, "fabric": 0.618, "wet_floor": 2.81}
#: How a surface lowers the lab gains: (dk^l, dk^r) = -delta * profile, delta calibrated.
SURFACE_SLIP_PROFILE = {
    "lab_floor": (1.0, 1.0),
    "paper": (1.0, 1.0),
    "fabric": (1.0, 0.85),
    "wet_floor": (1.0, 1.0),
}
#: (k^l, k^r) per surface, the same for every robot; from :func:`calibrate_surface_gains`
#: (rounded to 4 decimals; epsilon then matches Table I to < 1e-5).
SURFACE_GAINS = {
    "lab_floor": (37.5, 37.5),
    "paper": (34.9146, 34.9146),
    "fabric": (28.6714, 29.9957),
    "wet_floor": (0.2443, 0.2443),
}


# ----------------------------------------------------------------------------------------------
# model


def _velocities(u: np.ndarray, gains: np.ndarray):
    """v, omega (..., N) from wheel commands u (..., N, 2) = (u^l, u^r) and gains (N, 2) = (k^l, k^r)."""
    wl = gains[:, 0] * u[..., 0]
    wr = gains[:, 1] * u[..., 1]
    return 0.5 * WHEEL_RADIUS * (wr + wl), WHEEL_RADIUS / AXLE_LENGTH * (wr - wl)


def _rhs(s: np.ndarray, v: np.ndarray, om: np.ndarray) -> np.ndarray:
    out = np.empty_like(s)
    out[..., 0] = v * np.cos(s[..., 2])
    out[..., 1] = v * np.sin(s[..., 2])
    out[..., 2] = om
    return out


def unicycle_step(
    x, u, gains, dt: float = DT, integrator: str = "euler", substeps: int = 4
) -> np.ndarray:
    """One step of the nonlinear robots.

    Args:
        x: (..., 3N) stacked states (p_x, p_y, phi) per robot.
        u: (..., 2N) stacked wheel commands (u^l, u^r) per robot (held constant over the step).
        gains: (N, 2) wheel gains (k^l, k^r) per robot.
        integrator: ``"euler"`` (x + dt f, the model of the linearisation) or ``"rk4"``
            (``substeps`` classical Runge-Kutta steps).

    Returns:
        x_{t+1}, same shape as ``x`` (headings are not wrapped).
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    gains = np.asarray(gains, dtype=np.float64)
    N = gains.shape[0]
    s = x.reshape(x.shape[:-1] + (N, 3))
    v, om = _velocities(u.reshape(u.shape[:-1] + (N, 2)), gains)
    if integrator == "euler":
        return (s + dt * _rhs(s, v, om)).reshape(x.shape)
    if integrator != "rk4":
        raise ConfigError(f"integrator: expected 'euler' or 'rk4', found {integrator!r}")
    h = dt / substeps
    for _ in range(substeps):
        k1 = _rhs(s, v, om)
        k2 = _rhs(s + 0.5 * h * k1, v, om)
        k3 = _rhs(s + 0.5 * h * k2, v, om)
        k4 = _rhs(s + h * k3, v, om)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s.reshape(x.shape)


def linearize(nominal_states, nominal_inputs, lab_gains, gains, dt: float = DT):
    """The paper's linearisation (with the identity term) along a nominal, per robot.

    Args:
        nominal_states: (T+1, 3N) xbar.  nominal_inputs: (T, 2N) ubar.
        lab_gains: (N, 2) gains that define vbar (the expert's; A does not change with surface).
        gains: (N, 2) gains of the surface, used in B.

    Returns:
        A (T, 3N, 3N) block diagonal, and a list of N arrays B^i (T, 3N, 2).
    """
    xs = np.asarray(nominal_states, dtype=np.float64)
    us = np.asarray(nominal_inputs, dtype=np.float64)
    lab_gains, gains = np.asarray(lab_gains, dtype=np.float64), np.asarray(gains, dtype=np.float64)
    T, N = us.shape[0], gains.shape[0]
    phi = xs[:T].reshape(T, N, 3)[..., 2]
    vbar, _ = _velocities(us.reshape(T, N, 2), lab_gains)
    c, s = np.cos(phi), np.sin(phi)
    A = np.tile(np.eye(3 * N), (T, 1, 1))
    B = []
    half = 0.5 * dt * WHEEL_RADIUS
    for i in range(N):
        r = 3 * i
        A[:, r, r + 2] = -dt * vbar[:, i] * s[:, i]
        A[:, r + 1, r + 2] = dt * vbar[:, i] * c[:, i]
        kl, kr = gains[i]
        Bi = np.zeros((T, 3 * N, 2))
        Bi[:, r, 0], Bi[:, r, 1] = half * kl * c[:, i], half * kr * c[:, i]
        Bi[:, r + 1, 0], Bi[:, r + 1, 1] = half * kl * s[:, i], half * kr * s[:, i]
        Bi[:, r + 2, 0], Bi[:, r + 2, 1] = (
            -half * 2.0 * kl / AXLE_LENGTH,
            half * 2.0 * kr / AXLE_LENGTH,
        )
        B.append(Bi)
    return A, B


# ----------------------------------------------------------------------------------------------
# surfaces


def epsilon_from_gains(gains, lab_gains, dt: float = DT) -> float:
    """Closed-form eq. (15) of a surface: max_i ||dt R_w/2 M diag(dk^l, dk^r)||_2 (heading-free)."""
    gains = np.atleast_2d(np.asarray(gains, dtype=np.float64))
    lab = np.broadcast_to(np.atleast_2d(np.asarray(lab_gains, dtype=np.float64)), gains.shape)
    M = np.array([[1.0, 1.0], [0.0, 0.0], [-2.0 / AXLE_LENGTH, 2.0 / AXLE_LENGTH]])  # M(phi = 0)
    out = 0.0
    for g, g0 in zip(gains, lab):
        out = max(out, float(np.linalg.norm(0.5 * dt * WHEEL_RADIUS * M * (g - g0)[None, :], 2)))
    return out


def calibrate_surface_gains(
    epsilon: float, profile=(1.0, 1.0), lab_gain: float = LAB_FLOOR_GAIN, dt: float = DT
) -> tuple[float, float]:
    """Gains (k^l, k^r) = lab_gain - delta * profile whose epsilon (vs the lab floor) equals ``epsilon``.

    delta is found by Brent's method on :func:`epsilon_from_gains` (monotone in delta); raises
    ConfigError when the target needs a gain below zero.
    """
    p = np.asarray(profile, dtype=np.float64)
    if p.shape != (2,) or np.any(p < 0) or not np.any(p > 0):
        raise ConfigError(
            f"profile: expected two non-negative numbers, not both zero, found {profile!r}"
        )
    if epsilon < 0:
        raise ConfigError(f"epsilon: expected >= 0, found {epsilon!r}")
    if epsilon == 0:
        return (float(lab_gain), float(lab_gain))
    lab = np.array([lab_gain, lab_gain])

    def gap(delta):
        return epsilon_from_gains(lab - delta * p, lab, dt) - epsilon

    d_max = lab_gain / p.max()
    if gap(d_max) < 0:
        raise ConfigError(
            f"epsilon: {epsilon} needs a wheel gain below zero (largest reachable "
            f"{gap(d_max) + epsilon:.4g} with lab gain {lab_gain})"
        )
    delta = brentq(gap, 0.0, d_max, xtol=1e-12, rtol=1e-14)
    k = lab - delta * p
    return float(k[0]), float(k[1])


def surface_gains(surface, n_robots: int = N_ROBOTS) -> np.ndarray:
    """(N, 2) gains (k^l, k^r) of a preset surface name, or of a given (2,) / (N, 2) array."""
    if isinstance(surface, str):
        if surface not in SURFACE_GAINS:
            raise ConfigError(
                f"surface: expected one of {list(SURFACES)} or an (N, 2) gain array, found {surface!r}"
            )
        return np.tile(np.array(SURFACE_GAINS[surface], dtype=np.float64), (n_robots, 1))
    try:
        g = np.asarray(surface, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(
            f"surface: expected a surface name or an (N, 2) gain array, found {surface!r}"
        ) from None
    if g.shape == (2,):
        g = np.tile(g, (n_robots, 1))
    if g.shape != (n_robots, 2) or not np.all(np.isfinite(g)):
        raise ConfigError(
            f"surface: expected gains of shape ({n_robots}, 2) or (2,), found {g.shape}"
        )
    return g


def dynamics_epsilon(a, b) -> float:
    """Eq. (15) between two games or dynamics (:func:`ilqg_envs.core.transfer.dynamics_epsilon`).

    max over t and i of ||A^a_t - A^b_t||_2 and ||B^{a,i}_t - B^{b,i}_t||_2; ``a`` and ``b`` are
    :class:`~ilqg_envs.LQGame` or :class:`~ilqg_envs.LinearGaussianDynamics` of equal sizes.
    """
    return _dynamics_epsilon(
        a.dynamics if isinstance(a, LQGame) else a, b.dynamics if isinstance(b, LQGame) else b
    )


# ----------------------------------------------------------------------------------------------
# scenario


def default_starts_goals(radius: float = TRIANGLE_RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """Starts (3, 3) = (p_x, p_y, phi) at the vertices of a triangle, and goals (3, 2): the next vertex."""
    ang = np.pi / 2 + 2 * np.pi * np.arange(3) / 3
    verts = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    goals = np.roll(verts, -1, axis=0)
    heading = np.arctan2(goals[:, 1] - verts[:, 1], goals[:, 0] - verts[:, 0])
    return np.column_stack([verts, heading]), goals


@dataclass(frozen=True, eq=False)
class UnicycleScenario(ReferenceScenario):
    """A robots game on one surface, with everything the nonlinear env needs (a
    :class:`~ilqg_envs.scenarios.base.Scenario`).

    Attributes:
        game: the LQ game in deviation coordinates (dx, du) on this surface's B.
        surface: preset name or ``"custom"``.  gains: (N, 2) this surface's (k^l, k^r).
        lab_gains: (N, 2) the expert's (lab floor) gains, which define the nominal and A.
        reference_states: (T+1, 3N) the nominal xbar (absolute).  reference_inputs: (T, 2N) the
            nominal ubar (wheel commands).
        starts: (N, 3).  goals: (N, 2).  dt: step.
        stage_cost_offsets: (T, N) the constants the deviation form drops: robot i's stage cost
            on absolute quantities at step t is the game's stage cost plus ``[t, i]``
            (GOAL_WEIGHT ||pbar^i_{t+1} - g^i||^2).
    """

    game: LQGame
    surface: str
    gains: np.ndarray
    lab_gains: np.ndarray
    reference_states: np.ndarray
    reference_inputs: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    dt: float = DT
    stage_cost_offsets: np.ndarray | None = None
    params: dict = field(default_factory=dict, repr=False)

    is_linear = False

    @property
    def n_robots(self) -> int:
        return self.gains.shape[0]

    def nonlinear_step(
        self, t: int, x, u, rng: np.random.Generator | None = None, integrator: str = "euler"
    ) -> np.ndarray:
        """The nonlinear robots on this surface (:func:`unicycle_step`): x (..., 3N), absolute wheel
        commands u (..., 2N) -> x_{t+1}; with ``rng`` the game's process noise N(0, W) is added."""
        return self._add_noise(t, unicycle_step(x, u, self.gains, self.dt, integrator), rng)

    def to_deviation(self, t: int, x) -> np.ndarray:
        """dx = x - xbar_t (..., 3N) with heading differences wrapped to [-pi, pi)."""
        d = np.asarray(x, dtype=np.float64) - self.reference_states[t]
        d[..., 2::3] = (d[..., 2::3] + np.pi) % (2 * np.pi) - np.pi
        return d

    def on_surface(self, surface) -> UnicycleScenario:
        """The same scenario (nominal, A, costs) on another surface (only B changes)."""
        return unicycle_scenario(surface, **self.params)


def unicycle_scenario(
    surface="lab_floor",
    *,
    starts=None,
    goals=None,
    horizon: int = HORIZON,
    goal_weight: float = GOAL_WEIGHT,
    terminal_goal_weight: float = TERMINAL_GOAL_WEIGHT,
    heading_weight: float = HEADING_WEIGHT,
    coupling_weight: float = COUPLING_WEIGHT,
    input_weight: float = INPUT_WEIGHT,
    initial_std=INITIAL_STD,
    process_std=PROCESS_STD,
    lab_gain: float = LAB_FLOOR_GAIN,
) -> UnicycleScenario:
    """The three-robot game on ``surface`` (a name in ``SURFACES`` or an (N, 2) / (2,) gain array).

    ``starts`` (N, 3) and ``goals`` (N, 2) default to :func:`default_starts_goals`; the other
    arguments are the module's named defaults (see the module docstring).  The nominal drives
    each robot straight from its start to its goal at constant speed in ``horizon`` steps, so
    its heading must point at the goal (it is set to that direction).
    """
    s0, g0 = default_starts_goals()
    starts = s0 if starts is None else np.array(starts, dtype=np.float64)
    goals = g0 if goals is None else np.array(goals, dtype=np.float64)
    if starts.ndim != 2 or starts.shape[1] != 3:
        raise GameDimensionError(f"starts: expected shape (N, 3), found {starts.shape}")
    N = starts.shape[0]
    if goals.shape != (N, 2):
        raise GameDimensionError(f"goals: expected shape ({N}, 2), found {goals.shape}")
    if not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon: expected an integer >= 1, found {horizon!r}")
    for name, w in (
        ("goal_weight", goal_weight),
        ("terminal_goal_weight", terminal_goal_weight),
        ("heading_weight", heading_weight),
        ("coupling_weight", coupling_weight),
    ):
        if not np.isfinite(w) or w < 0:
            raise ConfigError(f"{name}: expected a finite number >= 0, found {w!r}")
    if not np.isfinite(input_weight) or input_weight <= 0:
        raise ConfigError(f"input_weight: expected a finite number > 0, found {input_weight!r}")
    T, dt = int(horizon), DT
    lab = np.full((N, 2), float(lab_gain))
    gains = surface_gains(surface, N)
    params = dict(
        starts=starts,
        goals=goals,
        horizon=T,
        goal_weight=goal_weight,
        terminal_goal_weight=terminal_goal_weight,
        heading_weight=heading_weight,
        coupling_weight=coupling_weight,
        input_weight=input_weight,
        initial_std=initial_std,
        process_std=process_std,
        lab_gain=lab_gain,
    )

    # nominal: straight line at constant speed, heading towards the goal, equal wheel commands
    delta = goals - starts[:, :2]
    heading = np.arctan2(delta[:, 1], delta[:, 0])
    speed = np.linalg.norm(delta, axis=1) / (T * dt)
    ubar_wheel = speed / (
        WHEEL_RADIUS * lab[:, 0]
    )  # v = R_w k u when u^l = u^r = u and k^l = k^r = k
    frac = np.arange(T + 1)[:, None, None] / T
    pos = starts[None, :, :2] + frac * delta[None]
    xbar = np.concatenate([pos, np.broadcast_to(heading, (T + 1, N))[..., None]], axis=2).reshape(
        T + 1, 3 * N
    )
    ubar = np.repeat(ubar_wheel, 2)[None].repeat(T, axis=0)

    A, B = linearize(xbar, ubar, lab, gains, dt)
    n = 3 * N
    Q, l, R = [], [], []
    pbar = xbar[1:].reshape(T, N, 3)[..., :2]  # positions at x_1..x_T, index k weights x_{k+1}
    offsets = np.zeros((T, N))
    for i in range(N):
        Qi = np.zeros((T, n, n))
        li = np.zeros((T, n))
        w = np.full(T, float(goal_weight))
        w[-1] = terminal_goal_weight
        r = 3 * i
        for a in (0, 1):
            Qi[:, r + a, r + a] += w
        li[:, r : r + 2] = 2.0 * w[:, None] * (pbar[:, i] - goals[i])
        offsets[:, i] = w * ((pbar[:, i] - goals[i]) ** 2).sum(axis=1)
        Qi[:, r + 2, r + 2] += heading_weight
        for j in range(N):
            if j == i:
                continue
            q = 3 * j
            for a in (0, 1):  # coupling_weight * (dp^i_a - dp^j_a)^2
                Qi[:, r + a, r + a] += coupling_weight
                Qi[:, q + a, q + a] += coupling_weight
                Qi[:, r + a, q + a] -= coupling_weight
                Qi[:, q + a, r + a] -= coupling_weight
        Q.append(Qi)
        l.append(li)
        R.append(input_weight * np.eye(2))
    init_std = np.tile(np.broadcast_to(np.asarray(initial_std, dtype=np.float64), (3,)), N)
    proc_std = np.tile(np.broadcast_to(np.asarray(process_std, dtype=np.float64), (3,)), N)
    dyn = LinearGaussianDynamics(
        A, B, W=np.diag(proc_std**2), mu0=np.zeros(n), Sigma0=np.diag(init_std**2)
    )
    game = LQGame(dyn, QuadraticCosts(Q, l, R))
    check_bounded_below(game)
    name = surface if isinstance(surface, str) else "custom"
    return UnicycleScenario(game, name, gains, lab, xbar, ubar, starts, goals, dt, offsets, params)


def unicycle_game(surface="lab_floor", **kwargs) -> LQGame:
    """The robots' LQ game (deviation coordinates) on ``surface``: ``unicycle_scenario(surface, **kwargs).game``."""
    return unicycle_scenario(surface, **kwargs).game
