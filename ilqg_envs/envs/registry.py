"""Env ids of the suite, one :class:`EnvSpec` each, and their registration with PettingZoo's registry.

The env id (``ilqg/LinearGaussian-v0``) is the one canonical name of a world; everything else is
derived from it here, in :class:`EnvSpec`: the PettingZoo name (``metadata["name"]``,
``linear_gaussian_v0``) and the module of PettingZoo's layout
(``ilqg_envs.envs.linear_gaussian_v0`` with ``env()``, ``parallel_env()``, ``raw_env``).

Entry points are ``module:attr`` strings, so registering imports nothing heavy (highway-env is
imported only when its env is made).  ``ilqg_envs.make(env_id, **kwargs)`` is a thin wrapper
around ``pettingzoo.make("parallel", env_id, **kwargs)`` when the installed PettingZoo has a
registry (``pettingzoo.register``/``parallel_registry``, from 1.27 on); on older versions (the
package supports ``pettingzoo>=1.24``) it calls the spec's entry point itself with the same kwargs,
and :func:`register_all` does nothing.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import pettingzoo

from ..errors import ConfigError

__all__ = [
    "EnvSpec",
    "ENV_SPECS",
    "HAS_PETTINGZOO_REGISTRY",
    "env_spec",
    "list_envs",
    "make",
    "metadata_name",
    "register_all",
]

#: True when the installed PettingZoo has a registry (pettingzoo >= 1.27).
HAS_PETTINGZOO_REGISTRY = hasattr(pettingzoo, "parallel_registry") and hasattr(
    pettingzoo, "register"
)

_ID = re.compile(r"ilqg/(?P<base>[A-Z][A-Za-z0-9]*)-v(?P<version>[0-9]+)")
#: Word boundaries of a CamelCase name: lower/digit -> upper, and the end of an acronym (LQGame).
_WORD_BOUNDARY = re.compile(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])")
#: How :func:`~ilqg_envs.envs.batched_worlds.make_batched` batches an env.
BATCHED_KINDS = ("linear", "cars", "robots")


def metadata_name(env_id: str) -> str:
    """The PettingZoo name of an env id: ``"ilqg/RandomLQGame-v0"`` -> ``"random_lq_game_v0"``.

    It is the env's ``metadata["name"]`` and the name of its module in PettingZoo's layout.
    """
    m = _ID.fullmatch(env_id) if isinstance(env_id, str) else None
    if m is None:
        raise ConfigError(f"env_id: expected 'ilqg/<CamelCaseName>-v<version>', found {env_id!r}")
    return f"{_WORD_BOUNDARY.sub('_', m['base']).lower()}_v{m['version']}"


@dataclass(frozen=True)
class EnvSpec:
    """One registered env.

    Attributes:
        id: the canonical name, ``ilqg/<CamelCaseName>-v<version>``; a change to what the env
            does by default bumps the version.
        entry_point: ``"module:attr"`` of the callable that builds the env.
        kwargs: default keyword arguments of the entry point (read-only).
        description: one line, for tables and docs.
        batched: how :func:`~ilqg_envs.envs.batched_worlds.make_batched` batches it (``"linear"``:
            the env's game; ``"cars"``, ``"robots"``: the nonlinear world), or None (no batched
            version).
    """

    id: str
    entry_point: str
    kwargs: Mapping = field(default_factory=dict)
    description: str = ""
    batched: str | None = None

    def __post_init__(self):
        metadata_name(self.id)  # validates the id
        if not isinstance(self.entry_point, str) or self.entry_point.count(":") != 1:
            raise ConfigError(
                f"entry_point: expected a 'module:attr' string, found {self.entry_point!r}"
            )
        if self.batched is not None and self.batched not in BATCHED_KINDS:
            raise ConfigError(
                f"batched: expected None or one of {list(BATCHED_KINDS)}, found {self.batched!r}"
            )
        object.__setattr__(self, "kwargs", MappingProxyType(dict(self.kwargs)))

    @property
    def name(self) -> str:
        """The PettingZoo name: ``metadata["name"]`` and the module name (``linear_gaussian_v0``)."""
        return metadata_name(self.id)

    @property
    def version(self) -> int:
        return int(_ID.fullmatch(self.id)["version"])

    @property
    def module(self) -> str:
        """The module of PettingZoo's layout: ``ilqg_envs.envs.<name>``."""
        return f"{__package__}.{self.name}"

    def load(self):
        """The entry point's callable (imports its module)."""
        module, _, attr = self.entry_point.partition(":")
        return getattr(importlib.import_module(module), attr)

    def make(self, **kwargs):
        """Build the env from the entry point, ``kwargs`` over the spec's defaults."""
        return self.load()(**{**self.kwargs, **kwargs})


def _specs(*specs: EnvSpec) -> dict[str, EnvSpec]:
    return {s.id: s for s in specs}


ENV_SPECS: dict[str, EnvSpec] = _specs(
    EnvSpec(
        "ilqg/LinearGaussian-v0",
        "ilqg_envs.envs.lq_env:make_paper_linear_env",
        description="The paper's 3-player linear-Gaussian game (Section IV.A), shared constraints "
        "reported in info",
        batched="linear",
    ),
    EnvSpec(
        "ilqg/RandomLQGame-v0",
        "ilqg_envs.envs.lq_env:make_random_game_env",
        description="A random time-varying LQG game (ilqg_envs.scenarios.random_game)",
        batched="linear",
    ),
    EnvSpec(
        "ilqg/IntersectionLinear-v0",
        "ilqg_envs.envs.intersection_env:make_intersection_linear_env",
        description="Three cars at an unsignalised intersection, stepping the linearised LQ game",
        batched="linear",
    ),
    EnvSpec(
        "ilqg/IntersectionConstrained-v0",
        "ilqg_envs.envs.intersection_env:make_intersection_linear_env",
        {"constrained": True},
        description="The paper's Example 1: the linear intersection game with collision chance "
        "constraints, values in info",
        batched="linear",
    ),
    EnvSpec(
        "ilqg/IntersectionNonlinear-v0",
        "ilqg_envs.envs.intersection_env:IntersectionNonlinearEnv",
        description="Three cars at an unsignalised intersection, nonlinear unicycle model (RK4)",
        batched="cars",
    ),
    EnvSpec(
        "ilqg/IntersectionHighway-v0",
        "ilqg_envs.envs.highway_intersection:HighwayIntersectionEnv",
        description="Three cars in highway-env's intersection (kinematic bicycle), headless frames",
    ),
    EnvSpec(
        "ilqg/UnicycleRobots-v0",
        "ilqg_envs.envs.unicycle_env:UnicycleRobotsEnv",
        description="Three differential-drive robots (JetBots) on a chosen surface, nonlinear model",
        batched="robots",
    ),
    EnvSpec(
        "ilqg/LaneChange-v0",
        "ilqg_envs.envs.lane_change_env:LaneChangeEnv",
        description="Three cars changing lanes along the authors' reference, nonlinear unicycles "
        "(RK4)",
        batched="cars",
    ),
)


def env_spec(env_id: str) -> EnvSpec:
    """The :class:`EnvSpec` of a registered id; :class:`~ilqg_envs.errors.ConfigError` otherwise."""
    try:
        return ENV_SPECS[env_id]
    except (KeyError, TypeError):
        raise ConfigError(
            f"env_id: expected one of {sorted(ENV_SPECS)}, found {env_id!r}"
        ) from None


def register_all() -> None:
    """Register every env with PettingZoo's registry, parallel and AEC, each through its module of
    PettingZoo's layout (idempotent; a no-op without a registry)."""
    if not HAS_PETTINGZOO_REGISTRY:
        return
    for spec in ENV_SPECS.values():
        if spec.id not in pettingzoo.parallel_registry:
            pettingzoo.register(
                "parallel",
                spec.id,
                entry_point=f"{spec.module}:parallel_env",
                kwargs=dict(spec.kwargs),
            )
        if spec.id not in pettingzoo.aec_registry:
            pettingzoo.register(
                "aec", spec.id, entry_point=f"{spec.module}:env", kwargs=dict(spec.kwargs)
            )


def list_envs() -> dict[str, str]:
    """{env id: description} of the registered envs."""
    return {k: v.description for k, v in ENV_SPECS.items()}


def make(env_id: str, **kwargs):
    """Make a registered env: ``ilqg_envs.make("ilqg/LinearGaussian-v0", render_mode="rgb_array")``."""
    spec = env_spec(env_id)
    if not HAS_PETTINGZOO_REGISTRY:
        return spec.make(**kwargs)
    register_all()
    return pettingzoo.make("parallel", env_id, **kwargs)
