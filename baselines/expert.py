"""The inverse-LQG expert: identify costs from observed equilibrium behaviour, solve the identified
game's equilibrium, and act with it in the env.

Pipeline (demonstrations -> estimated strategy -> identifier -> identified costs ->
game -> solver):

1. observed behaviour: an exact equilibrium strategy of the env's game
   (:meth:`InverseLQGExpert.from_strategy`), or demonstrations collected in the env
   (:meth:`InverseLQGExpert.from_demonstrations`: episodes of a demonstrator, mapped to the
   game's coordinates, an affine policy estimated from them);
2. :func:`ilqg_envs.core.inverse.identify` (the paper's Algorithm 1) on the env's known
   dynamics (and shared constraints) gives cost parameters theta_hat;
3. the equilibrium of (dynamics, theta_hat) (``solve_nash``; ``solve_gne`` with constraints);
4. acting: observation -> (t, game state dx) -> du = -K_t dx - alpha_t -> env action
   (:class:`~ilqg_envs.wrappers.policies.StrategyPolicy`; for the nonlinear envs the policy acts
   in the game's deviation coordinates and the reference input is added back).

:meth:`InverseLQGExpert.transfer` re-solves the equilibrium of the identified costs on other
dynamics (e.g. a perturbed env or another surface), the transfer of the paper's Section III.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ilqg_envs.core.game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts
from ilqg_envs.errors import ConfigError, GameDimensionError, SolverError
from ilqg_envs.wrappers.policies import GameView, StrategyPolicy, equilibrium_strategy, game_view

from .metrics import AffineFit, affine_residuals, run_episodes

__all__ = ["InverseLQGExpert"]


class _AgentExpert:
    """One agent's view of an :class:`InverseLQGExpert` with an SB3-like ``predict``."""

    def __init__(self, expert: InverseLQGExpert, agent: str):
        self.expert, self.agent = expert, agent

    def predict(
        self, observation, state=None, episode_start=None, deterministic: bool = True, t=None
    ):
        return self.expert.predict(
            observation, state, episode_start, deterministic, agent=self.agent, t=t
        )

    def __call__(self, agent, obs, t=None):
        return self.expert(agent, obs, t)


class InverseLQGExpert:
    """An expert policy from identified cost parameters.

    Args:
        costs: identified :class:`QuadraticCosts` (game coordinates, the game's sizes).
        view: the :class:`~ilqg_envs.wrappers.policies.GameView` of the env it acts in (or an env).
        dynamics: the dynamics whose equilibrium it plays (default the env's game's).
        identification: the :class:`~ilqg_envs.core.inverse.Identification` (kept for reports).
        source: a note on where the behaviour came from.

    Attributes:
        game: the identified game (dynamics, identified costs, the env's shared constraints).
        strategy: its equilibrium :class:`AffineStrategy` (game coordinates).
        policy: the :class:`StrategyPolicy` acting with it.
    """

    def __init__(
        self,
        costs: QuadraticCosts,
        view,
        dynamics: LinearGaussianDynamics | None = None,
        identification=None,
        source: str = "",
    ):
        if not isinstance(view, GameView):
            view = game_view(view)
        if not isinstance(costs, QuadraticCosts):
            raise GameDimensionError(
                f"costs: expected QuadraticCosts, found {type(costs).__name__}"
            )
        dyn = view.game.dynamics if dynamics is None else dynamics
        self.view = view
        self.game = LQGame(dyn, costs, view.game.constraints)
        self.strategy: AffineStrategy = equilibrium_strategy(self.game)
        self.policy = StrategyPolicy(dataclasses.replace(view, game=self.game), self.strategy)
        self.identification = identification
        self.source = source
        self._slices = dict(zip(view.agents, self.game.dynamics.input_slices))

    # --- construction -----------------------------------------------------------------------------
    @staticmethod
    def _checked(ident, what: str, require_success: bool):
        if require_success and not ident.success:
            raise SolverError(
                f"{what}: the observed behaviour was not explained ({ident.message}; "
                f"max QP residual {ident.max_qp_residual:.3g}); pass require_success=False to keep it"
            )
        return ident

    @classmethod
    def from_strategy(
        cls,
        env,
        strategy: AffineStrategy | None = None,
        require_success: bool = True,
        **identify_options,
    ) -> InverseLQGExpert:
        """Identify costs from an exact observed equilibrium strategy of ``env``'s game.

        Args:
            env: an env of the suite (or a :class:`GameView`).
            strategy: the observed strategy (game coordinates); default the equilibrium of the
                env's game (the expert's true behaviour).
            require_success: raise :class:`SolverError` when identification fails.
            **identify_options: options of :func:`~ilqg_envs.core.inverse.identify`.
        """
        view = env if isinstance(env, GameView) else game_view(env)
        game = view.game
        strategy = equilibrium_strategy(game) if strategy is None else strategy
        from ilqg_envs.core.inverse import identify

        ident = cls._checked(
            identify(game.dynamics, strategy, game.constraints, **identify_options),
            "identify",
            require_success,
        )
        return cls(ident.costs, view, identification=ident, source="strategy")

    @classmethod
    def from_demonstrations(
        cls,
        env,
        n_episodes: int = 200,
        demonstrator=None,
        seed: int = 0,
        require_success: bool = True,
        **identify_options,
    ) -> InverseLQGExpert:
        """Identify costs from demonstrations collected in ``env``.

        Runs ``n_episodes`` episodes of ``demonstrator`` (default: the equilibrium strategy of the
        env's game; any policy ``(agent, obs, t) -> action`` or a dict of them) reset with
        ``seed + e``, maps the states and applied inputs to the game's coordinates, and calls
        :func:`~ilqg_envs.core.estimate.identify_from_demonstrations` with the env's dynamics
        (least-squares affine policy at every t, then Algorithm 1; needs n_episodes >= n + 1).
        The estimated policy and how affine the demonstrations were (relative residual per t)
        are kept in ``expert.estimate`` (:class:`baselines.metrics.AffineFit`).  With shared
        constraints, pass an ``active_tol`` matching the estimation error (see
        ``identify_from_demonstrations``).
        """
        from ilqg_envs.core.estimate import identify_from_demonstrations

        view = game_view(env)
        demonstrator = StrategyPolicy(view) if demonstrator is None else demonstrator
        ep = run_episodes(env, demonstrator, n_episodes, seed)
        xs, us = ep.game_data(view)
        game = view.game
        offs = np.concatenate([[0], np.cumsum(game.input_dims)])
        per_player = [us[..., offs[i] : offs[i + 1]] for i in range(len(offs) - 1)]
        ident = cls._checked(
            identify_from_demonstrations(
                game.dynamics, xs, per_player, game.constraints, **identify_options
            ),
            "identify_from_demonstrations",
            require_success,
        )
        expert = cls(
            ident.costs,
            view,
            identification=ident,
            source=f"demonstrations ({n_episodes} episodes)",
        )
        expert.estimate = AffineFit(ident.strategy, affine_residuals(xs, us, ident.strategy))
        return expert

    def transfer(
        self, env_or_dynamics, dynamics: LinearGaussianDynamics | None = None
    ) -> InverseLQGExpert:
        """The same identified costs, re-solved on other dynamics (the paper's transfer, Section III).

        Args:
            env_or_dynamics: an env (or GameView) the new expert acts in, or just dynamics (then it
                acts in this expert's env).
            dynamics: the dynamics to re-solve on; default the env's game's, or for an env wrapped
                in :class:`~ilqg_envs.wrappers.DynamicsPerturbation` its ``perturbed_dynamics``
                (which a nonlinear world does not put into its ``game``).
        """
        if isinstance(env_or_dynamics, LinearGaussianDynamics):
            return InverseLQGExpert(
                self.game.costs, self.view, env_or_dynamics, self.identification, self.source
            )
        view = (
            env_or_dynamics if isinstance(env_or_dynamics, GameView) else game_view(env_or_dynamics)
        )
        if dynamics is None and not isinstance(env_or_dynamics, GameView):
            dynamics = getattr(env_or_dynamics, "perturbed_dynamics", None)
        return InverseLQGExpert(self.game.costs, view, dynamics, self.identification, self.source)

    # --- acting -----------------------------------------------------------------------------------
    def __call__(self, agent, obs, t=None) -> np.ndarray:
        """The policy protocol of the bridges: agent's env action (float32)."""
        return self.policy(agent, obs, t)

    def act(self, observations: dict, t=None) -> dict:
        """{agent: action} for a ParallelEnv's observations."""
        return self.policy.act(observations, t)

    def predict(
        self,
        observation,
        state=None,
        episode_start=None,
        deterministic: bool = True,
        agent=None,
        t=None,
    ):
        """SB3-like: ``(action, None)`` for observation(s) (d,) or (B, d).

        The action is every agent's env action stacked (M,) / (B, M), or ``agent``'s (m_i,) /
        (B, m_i), float32.  The policy is deterministic (``deterministic`` is accepted for the
        SB3 signature); ``t`` is needed only for observations without time.
        """
        u = self.policy.joint(observation, t)
        if agent is not None:
            if agent not in self._slices:
                raise ConfigError(f"agent: expected one of {list(self._slices)}, found {agent!r}")
            u = u[..., self._slices[agent]]
        return u.astype(np.float32), None

    def agent_policy(self, agent) -> _AgentExpert:
        """An object with ``predict(obs)`` for one agent (as an SB3 model of that agent)."""
        if agent not in self._slices:
            raise ConfigError(f"agent: expected one of {list(self._slices)}, found {agent!r}")
        return _AgentExpert(self, agent)
