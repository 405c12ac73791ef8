"""Game coordinates of an env, and LQ strategies as env policies.

Every env of the suite steps an LQ game, possibly in other coordinates than the game's: the
linear envs step the game itself, the nonlinear envs step absolute states whose deviations
from a reference are the game's states.  :class:`GameView` is the map between the two; it is
what the bridges (default opponents), the wrappers (identified rewards) and the expert use.

Protocol for env authors: an env (its ``unwrapped`` object) declares what it is with two
attributes (:class:`~ilqg_envs.envs.lq_env.LQGameParallelEnv` has both):

* ``is_linear_game``: True when the env steps its ``game``'s linear dynamics in the game's own
  coordinates (then the view is the identity);
* ``scenario``: for the other envs, a :class:`~ilqg_envs.scenarios.base.Scenario` whose
  ``to_deviation`` / ``to_absolute_inputs`` / ``to_input_deviation`` map the env's absolute states
  and actions to the game's (deviation) coordinates.  An env whose observations are already the
  deviations sets ``coordinates = "deviation"``.

An env may instead define ``game_view()`` returning a :class:`GameView` of its own.

A policy here is a callable ``policy(agent, obs, t=None) -> action`` (the form the bridges
accept for fixed opponents); :class:`StrategyPolicy` makes one from an
:class:`~ilqg_envs.core.game.AffineStrategy` of the env's game, acting on the observation alone
(so the same object serves every copy of an env).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..core.game import AffineStrategy, LQGame
from ..errors import ConfigError, GameDimensionError
from ..scenarios.base import is_scenario

__all__ = ["GameView", "game_view", "StrategyPolicy", "equilibrium_strategy"]

_Map = Callable[[int, np.ndarray], np.ndarray]


def _identity(t, v):
    return np.asarray(v, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class GameView:
    """The map between an env's coordinates and its LQ game's (deviation) coordinates.

    Attributes:
        game: the :class:`~ilqg_envs.core.game.LQGame` (its states dx (n,), inputs du (M,)).
        agents: the env's ``possible_agents``; agent i is player i.
        observation_layout: one of ``ilqg_envs.envs.OBSERVATION_LAYOUTS`` (how x and t sit in an
            observation).
        n_obs_states: length of the state part of an observation.
        state_to_game: (t, x (..., n_env)) -> dx (..., n): env *state* (as ``env.trajectory()``
            and ``env.state()`` return it) to game state.
        obs_state_to_game: (t, y (..., n_obs_states)) -> dx: the state part of an observation to
            game state (``state_to_game`` unless the env observes other coordinates).
        inputs_to_env: (t, du (..., M)) -> u (..., M): game inputs to env actions (stacked).
        inputs_to_game: (t, u (..., M)) -> du: the inverse.
        coordinates: ``"identity"`` or ``"deviation"`` (documentation only).
    """

    game: LQGame
    agents: tuple
    observation_layout: str
    n_obs_states: int
    state_to_game: _Map = _identity
    obs_state_to_game: _Map = _identity
    inputs_to_env: _Map = _identity
    inputs_to_game: _Map = _identity
    coordinates: str = "identity"

    @property
    def T(self) -> int:
        return self.game.T

    def decode(self, obs, t=None) -> tuple[np.ndarray, np.ndarray]:
        """(t (...,) int, dx (..., n) float64) from observation(s) ``obs`` (..., d).

        ``t`` is read from the observation when its layout carries time; with the layout
        ``"full_state"`` it must be given (an int or an int array broadcast to the batch).
        """
        o = np.asarray(obs, dtype=np.float64)
        n, lay = self.n_obs_states, self.observation_layout
        want = {
            "full_state": n,
            "full_state_time": n + 1,
            "full_state_onehot_time": n + self.T + 1,
        }[lay]
        if o.ndim < 1 or o.shape[-1] != want:
            raise GameDimensionError(
                f"obs: expected shape (..., {want}) for the layout {lay!r}, found {o.shape}"
            )
        y = o[..., :n]
        if lay == "full_state_time":
            tt = np.rint(o[..., n]).astype(int)
        elif lay == "full_state_onehot_time":
            tt = np.argmax(o[..., n:], axis=-1)
        else:
            if t is None:
                raise ConfigError("t: the observation layout 'full_state' carries no time; pass t=")
            tt = np.broadcast_to(np.asarray(t, dtype=int), o.shape[:-1])
        tt = np.asarray(tt)
        if np.any(tt < 0) or np.any(tt >= self.T):
            raise GameDimensionError(
                f"t: expected a decision time in 0..{self.T - 1}, found {tt.min()}..{tt.max()}"
            )
        if tt.ndim == 0:
            return tt, self.obs_state_to_game(int(tt), y)
        dx = np.stack(
            [self.obs_state_to_game(int(k), yk) for k, yk in zip(tt.reshape(-1), y.reshape(-1, n))]
        )
        return tt, dx.reshape(y.shape[:-1] + (dx.shape[-1],))

    def strategy_inputs(self, strategy: AffineStrategy, t, dx) -> np.ndarray:
        """Env actions u (..., M) of ``strategy`` at time(s) t and game state(s) dx (..., n)."""
        t = np.asarray(t)
        dx = np.asarray(dx, dtype=np.float64)
        K, a = strategy.K_all, strategy.alpha_all
        if t.ndim == 0:
            return self.inputs_to_env(int(t), -(dx @ K[int(t)].T) - a[int(t)])
        du = (
            -np.einsum("bmn,bn->bm", K[t.reshape(-1)], dx.reshape(-1, dx.shape[-1]))
            - a[t.reshape(-1)]
        )
        u = np.stack([self.inputs_to_env(int(k), d) for k, d in zip(t.reshape(-1), du)])
        return u.reshape(dx.shape[:-1] + (u.shape[-1],))


def game_view(env) -> GameView:
    """The :class:`GameView` of an env of the suite (or of any env offering ``game_view()``).

    Reads the env's declaration (module docstring): ``is_linear_game`` and ``scenario``.

    Raises:
        ConfigError: the env declares no map to an LQ game.
    """
    base = getattr(env, "unwrapped", env)
    hook = getattr(base, "game_view", None)
    if callable(hook):
        view = hook()
        if not isinstance(view, GameView):
            raise ConfigError(f"env.game_view(): expected a GameView, found {type(view).__name__}")
        return view
    game = getattr(base, "game", None)
    linear = getattr(base, "is_linear_game", None)
    if not isinstance(game, LQGame) or not isinstance(linear, bool):
        raise ConfigError(
            f"env: expected an env over an LQ game declaring is_linear_game (or one with a "
            f"game_view() method), found {type(base).__name__}"
        )
    agents = tuple(base.possible_agents)
    lay = base.observation_layout
    n = game.n_states
    if linear:
        return GameView(game, agents, lay, n)
    sc = getattr(base, "scenario", None)
    if not is_scenario(sc):
        raise ConfigError(
            f"env: {type(base).__name__} declares is_linear_game = False but its scenario "
            f"({type(sc).__name__}) does not offer the Scenario protocol; it cannot be mapped to its LQ game"
        )
    obs_map = (
        _identity if getattr(base, "coordinates", "absolute") == "deviation" else sc.to_deviation
    )
    return GameView(
        game,
        agents,
        lay,
        n,
        state_to_game=sc.to_deviation,
        obs_state_to_game=obs_map,
        inputs_to_env=sc.to_absolute_inputs,
        inputs_to_game=sc.to_input_deviation,
        coordinates="deviation",
    )


def equilibrium_strategy(game: LQGame) -> AffineStrategy:
    """The feedback Nash strategy (``solve_nash``), or for games with shared constraints the
    generalized Nash strategy (``ilqg_envs.core.gne.solve_gne``)."""
    if not isinstance(game, LQGame):
        raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
    if game.is_constrained:
        try:
            from ..core.gne import solve_gne
        except ImportError:
            raise ConfigError(
                "game: has shared constraints but ilqg_envs.core.gne.solve_gne is not available; "
                "pass the opponents' policies explicitly"
            ) from None
        return solve_gne(game).strategy
    from ..core.nash import solve_nash

    return solve_nash(game).strategy


class StrategyPolicy:
    """An :class:`AffineStrategy` of an env's game as a policy ``policy(agent, obs, t=None) -> action``.

    Acts in the game's coordinates: decodes (t, dx) from the observation (:meth:`GameView.decode`),
    computes du^i = -K_t^i dx - alpha_t^i and returns the env action of agent i (float32, the
    action space's dtype).  It reads nothing but the observation, so one object serves every copy
    of an env; the float32 observations of the default envs round dx to about 1e-7 relative.

    Args:
        view: a :class:`GameView` (or an env, whose :func:`game_view` is taken).
        strategy: an :class:`AffineStrategy` of ``view.game``; default :func:`equilibrium_strategy`.
    """

    def __init__(self, view, strategy: AffineStrategy | None = None):
        if not isinstance(view, GameView):
            view = game_view(view)
        strategy = equilibrium_strategy(view.game) if strategy is None else strategy
        if not isinstance(strategy, AffineStrategy):
            raise GameDimensionError(
                f"strategy: expected an AffineStrategy, found {type(strategy).__name__}"
            )
        strategy.check_compatible(view.game)
        self.view = view
        self.strategy = strategy
        self._index = {a: i for i, a in enumerate(view.agents)}
        self._slices = view.game.dynamics.input_slices

    def joint(self, obs, t=None) -> np.ndarray:
        """Every player's env action stacked, (..., M) float64."""
        tt, dx = self.view.decode(obs, t)
        return self.view.strategy_inputs(self.strategy, tt, dx)

    def __call__(self, agent, obs, t=None) -> np.ndarray:
        if agent not in self._index:
            raise ConfigError(f"agent: expected one of {list(self._index)}, found {agent!r}")
        return self.joint(obs, t)[..., self._slices[self._index[agent]]].astype(np.float32)

    def act(self, observations: dict, t=None) -> dict:
        """{agent: action} for a dict of observations (as a ParallelEnv returns them)."""
        return {a: self(a, o, t) for a, o in observations.items()}
