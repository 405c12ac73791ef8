"""Bool and value options: the Python API takes a bool only as True/False (numpy bools too) and
names the option otherwise; the ``ilqg`` command reads a documented set of spellings for options
whose type is bool and refuses anything else; a bad value is told apart from an unknown option."""

import math

import numpy as np
import pytest

import ilqg_envs as il
from baselines.cli_options import BOOL_SPELLINGS, env_bool_options, read_value, scenario_options
from ilqg_envs.core.validation import check_bool, check_int, check_number
from ilqg_envs.envs import BatchedLQGameEnv
from ilqg_envs.errors import ConfigError
from ilqg_envs.scenarios import SCENARIOS, paper_linear_game, random_game

NOT_BOOLS = ["maybe", "no", "off", "False", "", 0, 1, 0.0, None, [], np.array([True])]


@pytest.mark.parametrize("value", NOT_BOOLS, ids=repr)
def test_check_bool_takes_only_bools(value):
    with pytest.raises(ConfigError, match=r"^flag: expected True or False, found "):
        check_bool(value, "flag")


def test_check_bool_takes_python_and_numpy_bools():
    assert check_bool(True, "f") is True and check_bool(np.bool_(False), "f") is False


def test_number_and_int_checks_name_the_option():
    assert check_number(2, "noise", min=0) == 2.0 and check_int(np.int64(3), "n", min=1) == 3
    for bad in (math.nan, math.inf, -1.0, "0.1", True, None):
        with pytest.raises(ConfigError, match=r"^noise: expected a finite number >= 0, found "):
            check_number(bad, "noise", min=0)
    for bad in (0, 1.0, "2", False):
        with pytest.raises(ConfigError, match=r"^n: expected an integer >= 1, found "):
            check_int(bad, "n", min=1)


@pytest.mark.parametrize("value", ["maybe", "no", "off", 0, None], ids=repr)
@pytest.mark.parametrize(
    "env_id",
    [
        "ilqg/LinearGaussian-v0",
        "ilqg/RandomLQGame-v0",
        "ilqg/IntersectionLinear-v0",
        "ilqg/IntersectionNonlinear-v0",
    ],
)
def test_make_refuses_a_non_bool_constrained(env_id, value):
    with pytest.raises(ConfigError, match=r"constrained: expected True or False"):
        il.make(env_id, constrained=value)


def test_make_takes_bools_and_numpy_bools():
    assert not il.make("ilqg/LinearGaussian-v0", constrained=np.bool_(False)).game.is_constrained
    assert il.make("ilqg/RandomLQGame-v0", constrained=True).game.is_constrained


@pytest.mark.parametrize(
    "make",
    [
        lambda v: il.make("ilqg/LinearGaussian-v0", clip_actions=v),
        lambda v: il.make("ilqg/UnicycleRobots-v0", clip_actions=v),
        lambda v: il.make("ilqg/LaneChange-v0", clip_actions=v),
        lambda v: BatchedLQGameEnv(paper_linear_game(constrained=False), 2, clip_actions=v),
    ],
    ids=["lq-env", "robots", "lane-change", "batched"],
)
def test_every_env_bool_option_refuses_a_string(make):
    with pytest.raises(ConfigError, match=r"clip_actions: expected True or False, found 'no'"):
        make("no")


def test_highway_process_noise_refuses_a_string():
    pytest.importorskip("highway_env")
    with pytest.raises(ConfigError, match=r"process_noise: expected True or False, found 'no'"):
        il.make("ilqg/IntersectionHighway-v0", process_noise="no")


def test_scenario_functions_validate_their_options():
    with pytest.raises(ConfigError, match="constrained: expected True or False, found 'maybe'"):
        paper_linear_game(constrained="maybe")
    with pytest.raises(ConfigError, match="constrained: expected True or False, found 'no'"):
        random_game(2, 2, 1, 3, constrained="no")
    with pytest.raises(ConfigError, match="noise: expected a finite number >= 0, found nan"):
        paper_linear_game(noise=math.nan)
    with pytest.raises(ConfigError, match="game_seed: expected an integer >= 0, found 'x'"):
        il.make("ilqg/LinearGaussian-v0", game_seed="x")


@pytest.mark.parametrize("text", sorted(BOOL_SPELLINGS) + ["TRUE", "No", " Off ", "YES"])
def test_cli_bool_spellings(text):
    assert read_value("--env-kwarg constrained", text, True) is BOOL_SPELLINGS[text.strip().lower()]


@pytest.mark.parametrize("text", ["maybe", "", "2", "none", "t", "nein"])
def test_cli_refuses_other_bool_spellings_naming_the_option(text):
    with pytest.raises(ConfigError, match=r"^--env-kwarg constrained: expected true/false, yes/no"):
        read_value("--env-kwarg constrained", text, True)


def test_cli_reads_other_values_as_json_then_float_then_text():
    assert read_value("k", "3", False) == 3 and read_value("k", "[1, 2]", False) == [1, 2]
    assert math.isnan(read_value("k", "nan", False)) and read_value("k", "-inf", False) < 0
    assert read_value("k", "null", False) is None and read_value("k", "False", False) is False
    assert read_value("k", "rgb_array", False) == "rgb_array"


def test_the_cli_knows_which_env_and_scenario_options_are_bools():
    assert {"constrained", "clip_actions"} <= env_bool_options("ilqg/LinearGaussian-v0")
    assert {"constrained", "clip_actions"} <= env_bool_options("ilqg/IntersectionLinear-v0")
    assert "process_noise" in env_bool_options("ilqg/IntersectionHighway-v0")
    assert "noise" not in env_bool_options("ilqg/LinearGaussian-v0")
    bools = {k for k, (_, b) in scenario_options("intersection").items() if b}
    assert bools == {"constrained", "union_bound"}
    assert set(scenario_options("paper_linear")) == {"seed", "constrained", "horizon", "noise"}
    for name in SCENARIOS:  # every scenario spells out its options
        assert scenario_options(name), name


@pytest.mark.parametrize("text, constrained", [("no", False), ("OFF", False), ("on", True)])
def test_cli_env_kwarg_bool_reaches_the_env(text, constrained, capsys):
    from baselines.cli import main

    argv = ["evaluate", "--env", "ilqg/LinearGaussian-v0", "--episodes", "2"]
    assert main(argv + ["--env-kwarg", f"constrained={text}"]) == 0
    out = capsys.readouterr().out
    assert f"constrained={constrained} (--env-kwarg)" in out
    kind = "generalized Nash equilibrium" if constrained else "feedback Nash equilibrium"
    assert kind in out
