"""Wrappers that change an env's world or its rewards, and record what they changed.

* :class:`DynamicsPerturbation` -- the env's (A, B) perturbed by ``perturb_dynamics`` (the paper's
  Section III: a neighbouring system of size epsilon, eq. (15)).
* :class:`SurfaceSwitch` -- the robots on another floor surface (Section IV.C, Table I).
* :class:`IdentifiedReward` -- every agent's reward from identified cost parameters (eq. (2)),
  the true reward kept in ``info["true_reward"]``.

Tracing.  A perturbing wrapper keeps what it did in ``wrapper.perturbation`` (a dict: the kind,
epsilon, seed, parts, the measured eq. (15) size ``dynamics_epsilon`` and the
env's name), in ``wrapper.metadata["perturbation"]`` and in every agent's ``info`` at reset and
step (``info["perturbation"]``; ``info["surface"]`` for :class:`SurfaceSwitch`), so a result can
be traced to the env that produced it.

Ownership.  The wrappers change the wrapped env in place (its ``game``, and for the robots its
``scenario``): wrap a fresh env and use it through the wrapper.  The nominal game is kept in
``wrapper.nominal_game``.

Protocol for envs whose transition is not the linear one of their game (the nonlinear envs):
:class:`DynamicsPerturbation` calls ``env.unwrapped.set_dynamics_perturbation(delta_A, delta_B)``
with ``delta_A`` (T, n, n) and ``delta_B`` a list of N arrays (T, n, m_i) (None: that part is not
perturbed), which the env must add to its transition in its linearisation coordinates:
x_{t+1} = f(x_t, u_t) + w_t + delta_A_t dx_t + sum_i delta_B^i_t du^i_t, with dx, du the game's
deviation coordinates of x_t, u_t.  Every env of the suite has it
(:meth:`~ilqg_envs.envs.lq_env.LQGameParallelEnv.set_dynamics_perturbation`); envs without it
raise :class:`~ilqg_envs.errors.ConfigError`.  Likewise :class:`SurfaceSwitch` uses
``env.unwrapped.set_surface(surface)`` (the robots env,
:class:`~ilqg_envs.envs.unicycle_env.UnicycleRobotsEnv`, has it).
"""

from __future__ import annotations

import numpy as np
from pettingzoo.utils.wrappers.base_parallel import BaseParallelWrapper

from ..core.game import LQGame, QuadraticCosts
from ..core.transfer import dynamics_epsilon, perturb_dynamics
from ..errors import ConfigError, GameDimensionError
from .policies import game_view

__all__ = ["DynamicsPerturbation", "SurfaceSwitch", "IdentifiedReward"]


def _lq_base(env, who: str):
    """The unwrapped env, which must be over an LQ game and declare ``is_linear_game``."""
    base = getattr(env, "unwrapped", env)
    if not isinstance(getattr(base, "game", None), LQGame) or not isinstance(
        getattr(base, "is_linear_game", None), bool
    ):
        raise ConfigError(
            f"env: {who} expects an env of the suite over an LQ game (declaring is_linear_game), "
            f"found {type(base).__name__}"
        )
    return base


def _is_linear(base) -> bool:
    """The env's declaration: does it step its game's linear dynamics (``is_linear_game``)?"""
    return bool(getattr(base, "is_linear_game", False))


def _set_game(base, game: LQGame) -> None:
    """Replace the env's game (its precomputed matrices follow)."""
    base.set_game(game)


def _env_name(env) -> str:
    return str(getattr(env, "metadata", {}).get("name", type(env.unwrapped).__name__))


class _RecordingWrapper(BaseParallelWrapper):
    """Adds ``{info_key: copy of record}`` to every agent's info at reset and step."""

    info_key = "perturbation"

    def _record(self, record: dict) -> None:
        self.perturbation = record
        self.metadata = dict(getattr(self.env, "metadata", {}), **{self.info_key: dict(record)})

    def _tag(self, infos: dict) -> dict:
        for a in infos:
            infos[a][self.info_key] = dict(self.perturbation)
        return infos

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, self._tag(infos)

    def step(self, actions):
        obs, rew, term, trunc, infos = self.env.step(actions)
        return obs, rew, term, trunc, self._tag(infos)


class DynamicsPerturbation(_RecordingWrapper):
    """An env whose dynamics (A_t, B_t^i) are perturbed once, at construction, by ``perturb_dynamics``.

    Args:
        env: an env of the suite over an LQ game (possibly wrapped).
        epsilon: size >= 0; ``kind="uniform"`` (the paper's choice) adds U[-epsilon, epsilon] to every
            entry, ``"gaussian"`` N(0, epsilon^2), ``"direction"`` a given direction scaled to
            eq. (15) size epsilon (see :func:`~ilqg_envs.core.transfer.perturb_dynamics`).
        kind, seed, parts, per_step, direction: as :func:`~ilqg_envs.core.transfer.perturb_dynamics`
            (``parts``: ``"A"``, ``"B"`` or ``"AB"``; ``seed`` an int: the only randomness).

    Envs whose transition is the linear one of their game get the perturbed game
    (``env.game`` is then ``perturbed_game``); the others (the nonlinear worlds) get the deltas
    through their ``set_dynamics_perturbation`` hook (module docstring) and keep their nominal
    ``env.game``, whose perturbed linearisation is ``perturbed_game``.  With ``epsilon = 0`` the
    env steps exactly like the unwrapped one.

    Attributes:
        perturbation: {"type": "dynamics", "epsilon", "kind", "seed", "parts", "per_step",
            "dynamics_epsilon" (eq. (15) of the drawn perturbation), "env"}.
        nominal_game, perturbed_dynamics, perturbed_game: the game before, the dynamics after, and
            the game with those dynamics (the true costs).
    """

    def __init__(
        self,
        env,
        epsilon: float,
        kind: str = "uniform",
        seed: int = 0,
        parts: str = "AB",
        per_step: bool = True,
        direction=None,
    ):
        super().__init__(env)
        base = _lq_base(env, "DynamicsPerturbation")
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise ConfigError(f"seed: expected an int, found {seed!r}")
        nominal = base.game
        dyn = perturb_dynamics(
            nominal.dynamics,
            epsilon,
            kind=kind,
            seed=int(seed),
            parts=parts,
            direction=direction,
            per_step=per_step,
        )
        self.perturbed_game = nominal.replace(dynamics=dyn)
        if _is_linear(base):
            _set_game(base, self.perturbed_game)
        else:
            hook = getattr(base, "set_dynamics_perturbation", None)
            if not callable(hook):
                raise ConfigError(
                    f"env: {type(base).__name__} steps a nonlinear model and has no "
                    "set_dynamics_perturbation(delta_A, delta_B) method, so DynamicsPerturbation cannot perturb it"
                )
            dA = None if "A" not in parts else dyn.A - nominal.dynamics.A
            dB = None if "B" not in parts else [b - b0 for b, b0 in zip(dyn.B, nominal.dynamics.B)]
            hook(dA, dB)
        self.nominal_game = nominal
        self.perturbed_dynamics = dyn
        self._record(
            {
                "type": "dynamics",
                "epsilon": float(epsilon),
                "kind": kind,
                "seed": int(seed),
                "parts": parts,
                "per_step": bool(per_step),
                "dynamics_epsilon": dynamics_epsilon(dyn, nominal.dynamics),
                "env": _env_name(env),
            }
        )


class SurfaceSwitch(_RecordingWrapper):
    """The robots env (``ilqg/UnicycleRobots-v0``) on another floor surface.

    Only the wheel gains change (so only the game's B, as in the paper): the nominal trajectory,
    A and the costs stay the lab floor's.  ``env.game`` becomes the game on the new surface.

    Args:
        env: a :class:`~ilqg_envs.envs.unicycle_env.UnicycleRobotsEnv` (possibly wrapped), or an
            env with a ``set_surface(surface)`` method.
        surface: a name of ``ilqg_envs.scenarios.unicycle.SURFACES`` or an (N, 2) / (2,) array of
            wheel gains (k^l, k^r).

    Attributes:
        perturbation: {"type": "surface", "surface", "gains" (N x 2 nested tuple),
            "dynamics_epsilon" (eq. (15) against the lab floor), "env"}; also in
            ``info["surface"]``.
    """

    info_key = "surface"

    def __init__(self, env, surface):
        super().__init__(env)
        base = getattr(env, "unwrapped", env)
        hook = getattr(base, "set_surface", None)
        if not callable(hook):
            raise ConfigError(
                f"env: SurfaceSwitch expects the robots env (UnicycleRobotsEnv) or an env with "
                f"set_surface(surface), found {type(base).__name__}"
            )
        hook(surface)
        sc = base.scenario
        self.nominal_game = sc.on_surface("lab_floor").game
        self._record(
            {
                "type": "surface",
                "surface": sc.surface,
                "gains": tuple(tuple(float(v) for v in row) for row in np.asarray(sc.gains)),
                "dynamics_epsilon": dynamics_epsilon(sc.game.dynamics, self.nominal_game.dynamics),
                "env": _env_name(env),
            }
        )


class IdentifiedReward(BaseParallelWrapper):
    """Every agent's reward replaced by minus its stage cost under identified cost parameters.

    Agent i's reward for t -> t+1 is ``-(dx' Qhat^i dx + lhat^i' dx + du^i' Rhat^i du^i)`` at
    dx = dx_{t+1}, du = du_t (the applied, clipped inputs), in the game's coordinates
    (:func:`~ilqg_envs.wrappers.policies.game_view`: the env's own for the linear envs, deviations
    from the reference for the nonlinear ones), array index t of ``costs`` (eq. (2), no 1/2).
    With the env's own game costs it reproduces the LQ rewards of the env.

    ``info`` gains ``true_reward`` (the env's reward) and ``identified_cost`` (= -reward).

    Args:
        env: an env of the suite over an LQ game (it must offer ``trajectory()``).
        costs: :class:`~ilqg_envs.core.game.QuadraticCosts` with the game's sizes (T, n, m_i),
            e.g. ``identify(...).costs``.
    """

    def __init__(self, env, costs: QuadraticCosts):
        super().__init__(env)
        base = _lq_base(env, "IdentifiedReward")
        if not isinstance(costs, QuadraticCosts):
            raise GameDimensionError(
                f"costs: expected QuadraticCosts, found {type(costs).__name__}"
            )
        game = base.game
        try:
            self._game = LQGame(game.dynamics, costs)
        except GameDimensionError as e:
            raise GameDimensionError(f"costs: do not fit the env's game ({e})") from None
        self.costs = self._game.costs
        self._view = game_view(env)
        self._base = base
        self._Q = np.stack(self.costs.Q, axis=1)  # (T, N, n, n)
        self._l = np.stack(self.costs.l, axis=1)  # (T, N, n)
        self._R = self.costs.R
        self._slices = game.dynamics.input_slices
        self.metadata = dict(getattr(env, "metadata", {}), reward="identified")

    def identified_costs(self, t: int, dx1: np.ndarray, du: np.ndarray) -> np.ndarray:
        """(N,) identified stage costs at game state dx_{t+1} (n,) and game inputs du_t (M,)."""
        sc = (self._Q[t] @ dx1) @ dx1 + self._l[t] @ dx1
        ic = np.array([du[s] @ r[t] @ du[s] for s, r in zip(self._slices, self._R)])
        return sc + ic

    def step(self, actions):
        obs, rew, term, trunc, infos = self.env.step(actions)
        states, inputs = self._base.trajectory()
        t1 = inputs.shape[0]
        v = self._view
        dx1 = np.asarray(v.state_to_game(t1, states[t1]), dtype=np.float64)
        du = np.asarray(v.inputs_to_game(t1 - 1, inputs[t1 - 1]), dtype=np.float64)
        cost = self.identified_costs(t1 - 1, dx1, du).tolist()
        new_rew = {}
        for i, a in enumerate(self._base.possible_agents):
            if a in rew:
                infos[a]["true_reward"] = rew[a]
                infos[a]["identified_cost"] = cost[i]
                new_rew[a] = -cost[i]
        return obs, new_rew, term, trunc, infos
