"""PettingZoo's module layout for every registered env: ``env()``, ``parallel_env()``, ``raw_env``.

PettingZoo's families (``pettingzoo.butterfly.pistonball_v6`` ...) give each env a module with
three callables, and tools such as ``pettingzoo.test.max_cycles_test`` and TorchRL's
``PettingZooEnv`` expect them.  Each env of the suite has one, ``ilqg_envs.envs.<spec.name>``
(``ilqg_envs.envs.linear_gaussian_v0``): a file of three lines, :func:`module_source` of its spec,
whose callables :func:`module_api` builds from the spec.  All take the env's keyword arguments:

* ``parallel_env(**kwargs)``: the ``ParallelEnv`` (``spec.make(**kwargs)``, as ``ilqg_envs.make``);
* ``raw_env(**kwargs)``: its AEC form, ``parallel_to_aec_wrapper`` over it (no order checks);
* ``env(**kwargs)``: the AEC form with PettingZoo's ``OrderEnforcingWrapper``
  (``pettingzoo.utils.parallel_to_aec``).
"""

from __future__ import annotations

from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from ..errors import ConfigError
from .registry import ENV_SPECS, EnvSpec

__all__ = ["module_api", "module_source"]


def module_source(spec: EnvSpec) -> str:
    """The text of the env's module file (``ilqg_envs/envs/<spec.name>.py``)."""
    return (
        f'"""PettingZoo\'s module layout of ``{spec.id}``: env, parallel_env, raw_env."""\n\n'
        "from .pettingzoo_layout import module_api\n\n"
        "env, parallel_env, raw_env = module_api(__name__)\n"
    )


def module_api(module_name: str):
    """(env, parallel_env, raw_env) of the env whose module is ``module_name`` (its ``__name__``).

    The callables carry that module and their names, so pickle finds them (a ``multiprocessing``
    pool with the spawn start method can take them as env factories).
    """
    spec = next((s for s in ENV_SPECS.values() if s.module == module_name), None)
    if spec is None:
        raise ConfigError(
            f"module_name: expected one of {sorted(s.module for s in ENV_SPECS.values())}, "
            f"found {module_name!r}"
        )

    def parallel_env(**kwargs):
        return spec.make(**kwargs)

    def raw_env(**kwargs):
        return parallel_to_aec_wrapper(parallel_env(**kwargs))

    def env(**kwargs):
        return OrderEnforcingWrapper(raw_env(**kwargs))

    for fn, what in (
        (parallel_env, "the ParallelEnv"),
        (raw_env, "its AEC form (parallel_to_aec_wrapper)"),
        (env, "its AEC form with PettingZoo's OrderEnforcingWrapper"),
    ):
        fn.__module__, fn.__qualname__ = module_name, fn.__name__
        fn.__doc__ = f"``{spec.id}``: {what}; keyword arguments as ``ilqg_envs.make``."
    return env, parallel_env, raw_env
