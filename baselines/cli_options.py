"""``KEY=VALUE`` options of the ``ilqg`` command (``--env-kwarg``, ``make-game --option``).

A value is read as the type its constructor declares.  An option whose parameter is annotated
``bool`` (or has a bool default) takes one of :data:`BOOL_SPELLINGS` (any case) and nothing
else: ``constrained=maybe`` is a :class:`~ilqg_envs.errors.ConfigError` naming the option, not a
truthy string.  Any other value is read as JSON (``3``, ``0.5``, ``"s"``, ``[1, 2]``, ``true``,
``null``), else as a float (``nan``, ``inf``), else kept as the string; the constructor then
validates it and names the option when it is wrong.

Which options a constructor declares is read from its signature: the entry point of an env (and,
when it forwards ``**kwargs``, the base env's options and the scenarios' options, where such
keywords end up), or a scenario builder (with the fields of the dataclass its ``config``
parameter takes, when it forwards ``**kwargs`` as overrides of that config).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import typing

__all__ = [
    "BOOL_SPELLINGS",
    "BOOL_WORDS",
    "split_option",
    "read_options",
    "env_bool_options",
    "scenario_options",
]

#: The spellings a bool option takes on the command line (compared in lower case).
BOOL_SPELLINGS = {
    "true": True,
    "yes": True,
    "on": True,
    "1": True,
    "false": False,
    "no": False,
    "off": False,
    "0": False,
}
BOOL_WORDS = "true/false, yes/no, on/off or 1/0 (any case)"


def split_option(text: str) -> tuple[str, str]:
    """``KEY=VALUE`` as (key, raw value): the argparse ``type`` of the options (syntax only)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip().isidentifier():
        raise argparse.ArgumentTypeError(
            f"expected KEY=VALUE (e.g. constrained=false), found {text!r}"
        )
    return key.strip(), raw


def read_value(option: str, raw: str, is_bool: bool):
    """The value of one option: a bool spelling for a bool option, else JSON, a float or the text."""
    from ilqg_envs.errors import ConfigError  # here: importing the library is slow for `--help`

    low = raw.strip().lower()
    if is_bool:
        if low not in BOOL_SPELLINGS:
            raise ConfigError(f"{option}: expected {BOOL_WORDS}, found {raw!r}")
        return BOOL_SPELLINGS[low]
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return json.loads(raw)
    except ValueError:
        pass
    try:
        return float(raw)  # nan, inf, 1_000: not JSON, but meant as numbers
    except ValueError:
        return raw


def read_options(pairs, bools, flag: str) -> dict:
    """{key: value} of the (key, raw) ``pairs`` given with ``flag``; keys in ``bools`` are bools."""
    return {key: read_value(f"{flag} {key}", raw, key in bools) for key, raw in (pairs or [])}


# ------------------------------------------------------------------------------------------------
# the options a constructor declares


def _is_bool(annotation, default) -> bool:
    return annotation in (bool, "bool") or isinstance(default, bool)


def _config_class(fn):
    """The dataclass the ``config`` parameter of ``fn`` takes (None without one)."""
    try:
        hint = typing.get_type_hints(fn).get("config")
    except (NameError, TypeError):
        return None
    for t in typing.get_args(hint) or (hint,):
        if isinstance(t, type) and dataclasses.is_dataclass(t):
            return t
    return None


def declared_options(fn) -> tuple[dict, bool]:
    """({option: (default, is bool)} of the keyword parameters ``fn`` declares, whether it also
    takes other keywords), following wrappers, a class's ``__init__`` and the ``config``
    dataclass that its other keywords override."""
    fn = inspect.unwrap(fn)
    target = fn.__init__ if isinstance(fn, type) else fn
    params = inspect.signature(target).parameters.values()
    named = [p for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    options = {p.name: (p.default, _is_bool(p.annotation, p.default)) for p in named}
    options.pop("self", None)
    more = any(p.kind is p.VAR_KEYWORD for p in params)
    config = _config_class(target) if more else None
    if config is not None:
        for f in dataclasses.fields(config):
            options[f.name] = (f.default, _is_bool(f.type, f.default))
        more = False
    return options, more


def scenario_options(name: str) -> dict:
    """{option: (default, is bool)} a scenario of :data:`ilqg_envs.scenarios.SCENARIOS` takes
    (without ``reference`` and ``config``, which are objects rather than values)."""
    from ilqg_envs.scenarios import SCENARIOS

    options, _ = declared_options(SCENARIOS[name])
    return {k: v for k, v in options.items() if k not in ("reference", "config")}


def env_bool_options(env_id: str) -> set[str]:
    """The options of the env ``env_id`` that are bools (an unknown id: none)."""
    from ilqg_envs.envs.lq_env import LQGameParallelEnv
    from ilqg_envs.envs.registry import ENV_SPECS
    from ilqg_envs.scenarios import SCENARIOS

    if env_id not in ENV_SPECS:
        return set()
    options, more = declared_options(ENV_SPECS[env_id].load())
    if more:  # forwarded to the base env and to the scenario the env builds
        options.update(declared_options(LQGameParallelEnv)[0])
        for name in SCENARIOS:
            options.update(scenario_options(name))
    return {k for k, (_, is_bool) in options.items() if is_bool}
