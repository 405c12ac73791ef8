"""PettingZoo's conventions on every registered env, checked with PettingZoo's own test utilities.

* the env id is the one canonical name: ``metadata["name"]`` and the module of PettingZoo's
  layout are derived from it by the EnvSpec, and the names are unique;
* a module per env, ``ilqg_envs.envs.<name>`` with ``env()``, ``parallel_env()``, ``raw_env``, each
  file the three lines ``module_source`` renders from its spec;
* ``parallel_api_test``, ``parallel_seed_test``, ``api_test`` and ``seed_test`` on the AEC form,
  and ``max_cycles_test`` on the module, for every env (oracle: PettingZoo's test suite).
"""

import importlib
import re
import warnings
from pathlib import Path

import pettingzoo
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    seed_test,
)

import ilqg_envs
from ilqg_envs.envs.pettingzoo_layout import module_api, module_source
from ilqg_envs.envs.registry import ENV_SPECS, EnvSpec, env_spec, metadata_name
from ilqg_envs.errors import ConfigError

ALL_IDS = list(ENV_SPECS)
ENVS_DIR = Path(ilqg_envs.__file__).parent / "envs"
#: highway-env steps a few hundred env-steps/s: fewer cycles there
CYCLES = {"ilqg/IntersectionHighway-v0": 12}


def _module(env_id):
    return importlib.import_module(ENV_SPECS[env_id].module)


# --- names -------------------------------------------------------------------------------------------------------


def test_names_are_derived_from_the_id():
    assert metadata_name("ilqg/LinearGaussian-v0") == "linear_gaussian_v0"
    assert metadata_name("ilqg/RandomLQGame-v0") == "random_lq_game_v0"
    assert metadata_name("ilqg/IntersectionConstrained-v3") == "intersection_constrained_v3"
    spec = ENV_SPECS["ilqg/LinearGaussian-v0"]
    assert (spec.name, spec.version, spec.module) == (
        "linear_gaussian_v0",
        0,
        "ilqg_envs.envs.linear_gaussian_v0",
    )
    for bad in ("LinearGaussian-v0", "ilqg/linearGaussian-v0", "ilqg/LinearGaussian", None):
        with pytest.raises(ConfigError, match="env_id"):
            metadata_name(bad)
    with pytest.raises(ConfigError, match="entry_point"):
        EnvSpec("ilqg/Foo-v0", "no_colon")
    with pytest.raises(ConfigError, match="batched"):
        EnvSpec("ilqg/Foo-v0", "m:f", batched="quantum")
    with pytest.raises(ConfigError, match="env_id: expected one of"):
        env_spec("ilqg/Nope-v0")


def test_spec_kwargs_are_read_only():
    with pytest.raises(TypeError):
        ENV_SPECS["ilqg/IntersectionConstrained-v0"].kwargs["constrained"] = False


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_metadata_name_is_the_specs_whichever_way_the_env_is_made(env_id):
    spec = ENV_SPECS[env_id]
    made = [
        ilqg_envs.make(env_id),
        spec.make(),
        spec.load()(**spec.kwargs),  # the entry point called directly
        _module(env_id).parallel_env(),
        pettingzoo.make("parallel", env_id),
    ]
    for env in made:
        assert env.metadata["name"] == spec.name
        env.close()
    aec = pettingzoo.make("aec", env_id)
    assert aec.metadata["name"] == spec.name
    aec.close()


def test_metadata_names_are_unique():
    names = [ilqg_envs.make(i).metadata["name"] for i in ALL_IDS]
    assert len(set(names)) == len(names), names


# --- the module layout -------------------------------------------------------------------------------------------


def test_each_env_module_is_the_file_its_spec_renders():
    for spec in ENV_SPECS.values():
        path = ENVS_DIR / f"{spec.name}.py"
        assert path.exists(), f"{path} missing: write module_source(ENV_SPECS[{spec.id!r}]) there"
        assert path.read_text() == module_source(spec), path
    versioned = {p.stem for p in ENVS_DIR.glob("*.py") if re.search(r"_v[0-9]+$", p.stem)}
    assert versioned == {s.name for s in ENV_SPECS.values()}, "a module without a spec"


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_module_has_env_parallel_env_and_raw_env(env_id):
    mod = _module(env_id)
    par = mod.parallel_env(max_cycles=3)
    assert isinstance(par, pettingzoo.ParallelEnv) and par.max_cycles == 3
    raw, wrapped = mod.raw_env(), mod.env()
    assert isinstance(raw, pettingzoo.AECEnv) and isinstance(wrapped, pettingzoo.AECEnv)
    assert type(wrapped).__name__ == "OrderEnforcingWrapper"
    assert wrapped.unwrapped.metadata["name"] == ENV_SPECS[env_id].name
    for fn in (mod.env, mod.parallel_env, mod.raw_env):
        assert fn.__module__ == mod.__name__ and getattr(mod, fn.__qualname__) is fn
    for e in (par, raw, wrapped):
        e.close()


def test_module_api_refuses_an_unknown_module():
    with pytest.raises(ConfigError, match="module_name"):
        module_api("ilqg_envs.envs.nope_v0")


# --- PettingZoo's test utilities on every env --------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_pettingzoo_parallel_api_and_seed_tests(env_id):
    mod, n = _module(env_id), CYCLES.get(env_id, 60)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(mod.parallel_env(), num_cycles=n)
        parallel_seed_test(mod.parallel_env, num_cycles=n)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_pettingzoo_aec_api_and_seed_tests(env_id):
    mod, n = _module(env_id), CYCLES.get(env_id, 60)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the states of a Gaussian world are unbounded by design (the envs' docstrings): the
        # infinite state bounds of the observation space are the only warnings allowed
        warnings.filterwarnings("ignore", r".*observation space value is -?infinity", UserWarning)
        api_test(mod.env(), num_cycles=n)
        seed_test(mod.env, num_cycles=n)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_pettingzoo_max_cycles_test(env_id):
    max_cycles_test(_module(env_id))
