"""One configuration mechanism for every experiment: a frozen dataclass per experiment.

Each experiment declares ``Config(ExperimentConfig)`` with one :func:`param` per field (default,
help text, bounds, command-line flag).  Construction validates every field in ``__post_init__``
(a :class:`~ilqg_envs.errors.ConfigError` naming the field, what was expected and what was found),
``Config.from_kwargs(**kw)`` rejects unknown keys, and :func:`build_parser` turns the fields into
an ``argparse`` parser whose help shows each default, with ``--quick`` (the class's ``QUICK``
sizes) and ``--full`` (the defaults) mutually exclusive.  A value the user gives is used as
given: 0 stays 0 (it is then accepted or refused by the checks, never silently replaced).
``Config.from_argv`` (what an experiment's ``main`` runs) also checks that the outputs can be
written (``check_outputs``: ``--out`` for an experiment, ``--json`` for a benchmark) before any
work starts; :func:`check_out_folder` and :func:`check_out_file` are those checks, shared with
the ``ilqg`` command.

    cfg = Config.from_argv(["--quick", "--out", "tmp"])    # what main(argv) does
    cfg = Config.from_kwargs(n_games=5, out="tmp")        # from Python
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import typing
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

from ilqg_envs.errors import ConfigError

__all__ = [
    "ConfigBase",
    "ExperimentConfig",
    "BenchConfig",
    "param",
    "build_parser",
    "check_out_folder",
    "check_out_file",
]


def param(
    default,
    help: str,
    *,
    min=None,
    gt=None,
    choices=None,
    flag: str | None = None,
    cli: bool = True,
):
    """A config field: ``default``, ``help`` text, inclusive lower bound ``min`` or exclusive ``gt``
    (for a tuple: of every element), allowed ``choices`` (of the value or every element), the
    command-line ``flag`` (default ``--field-name``; ``cli=False`` keeps it off the command line)."""
    meta = dict(
        help=help,
        min=min,
        gt=gt,
        choices=None if choices is None else tuple(choices),
        flag=flag,
        cli=cli,
    )
    if isinstance(default, (list, tuple)):
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def _kind(tp) -> tuple[type, bool, bool]:
    """(scalar type, is a tuple of it, None allowed) of a field annotation."""
    optional = False
    args = typing.get_args(tp)
    if args and type(None) in args:
        optional = True
        tp = next(a for a in args if a is not type(None))
        args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple:
        return args[0], True, optional
    return tp, False, optional


def _type_name(t: type, many: bool, optional: bool) -> str:
    name = {int: "an int", float: "a number", bool: "a bool", str: "a string"}[t]
    if many:
        name = f"a sequence of {name.split(' ', 1)[1]}s"
    return name + (" or None" if optional else "")


def _coerce(name: str, value, t: type, many: bool, optional: bool):
    """The value converted to the field's type (ints accepted for floats, sequences to tuples) or a ConfigError."""
    if value is None:
        if optional:
            return None
        raise ConfigError(f"{name}: expected {_type_name(t, many, optional)}, found None")
    if many:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: expected {_type_name(t, many, optional)}, found {value!r}")
        return tuple(_scalar(name, v, t, many, optional) for v in value)
    return _scalar(name, value, t, many, optional)


def _scalar(name, v, t, many, optional):
    ok = {
        bool: isinstance(v, bool),
        int: isinstance(v, int) and not isinstance(v, bool),
        float: isinstance(v, (int, float)) and not isinstance(v, bool),
        str: isinstance(v, str),
    }[t]
    if not ok:
        raise ConfigError(f"{name}: expected {_type_name(t, many, optional)}, found {v!r}")
    if t is float:
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"{name}: expected a finite number, found {v!r}")
    return v


@dataclass(frozen=True)
class ConfigBase:
    """The mechanism: subclasses declare fields with :func:`param`, ``QUICK`` (the ``--quick``
    sizes) and ``check()`` (relations between fields)."""

    QUICK: ClassVar[dict] = {}
    DESCRIPTION: ClassVar[str] = ""

    quick: bool = param(False, "the smoke-run sizes", cli=False)

    def __post_init__(self):
        hints = typing.get_type_hints(type(self))
        for f in fields(self):
            t, many, optional = _kind(hints[f.name])
            value = _coerce(f.name, getattr(self, f.name), t, many, optional)
            object.__setattr__(self, f.name, value)
            if value is None:
                continue
            m = f.metadata
            for v in value if many else (value,):
                if m.get("min") is not None and v < m["min"]:
                    raise ConfigError(
                        f"{f.name}: expected {_type_name(t, False, False)} >= {m['min']}, found {value!r}"
                    )
                if m.get("gt") is not None and not v > m["gt"]:
                    raise ConfigError(
                        f"{f.name}: expected {_type_name(t, False, False)} > {m['gt']}, found {value!r}"
                    )
                if m.get("choices") is not None and v not in m["choices"]:
                    raise ConfigError(
                        f"{f.name}: expected one of {list(m['choices'])}, found {v!r}"
                    )
        self.check()

    def check(self) -> None:
        """Relations between fields (subclasses); raise ConfigError naming the field."""

    def check_outputs(self) -> None:
        """Raise a ConfigError unless every output of the run can be written (subclasses)."""

    @classmethod
    def from_kwargs(cls, **kwargs):
        """Build from keyword values, rejecting unknown keys with a ConfigError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ConfigError(
                f"{cls.__module__.rsplit('.', 1)[-1]} config: unknown key(s) {unknown}; "
                f"expected some of {sorted(known)}"
            )
        return cls(**kwargs)

    @classmethod
    def from_argv(cls, argv=None, description: str | None = None):
        """Parse ``argv`` with :func:`build_parser`: ``QUICK`` under ``--quick``, then the options given."""
        args = build_parser(cls, description).parse_args(argv)
        given = {k: v for k, v in vars(args).items() if k not in ("quick", "full")}
        kw = dict(cls.QUICK) if args.quick else {}
        kw.update(given)
        kw["quick"] = bool(args.quick)
        cfg = cls.from_kwargs(**kw)
        cfg.check_outputs()
        return cfg


@dataclass(frozen=True)
class ExperimentConfig(ConfigBase):
    """Fields every experiment has: its output folder, base seed and progress bars."""

    out: str = param("results", "output folder")
    seed: int = param(0, "base seed of every random draw", min=0)
    progress: bool = param(True, "progress bars", flag="--no-progress")

    def check_outputs(self) -> None:
        check_out_folder(self.out)


@dataclass(frozen=True)
class BenchConfig(ConfigBase):
    """Fields every timing benchmark has (see :mod:`baselines.bench`)."""

    repeats: int = param(30, "timed repetitions per measurement (the median is reported)", min=1)
    json: str | None = param(
        None,
        "also write the results (with version, commit, command, configuration) to this JSON file",
    )
    blas_threads: int = param(
        1, "BLAS threads during the measurements (0: the library default)", min=0
    )

    def check_outputs(self) -> None:
        if self.json is not None:
            check_out_file(self.json, "--json", suffixes=(".json",))


# ------------------------------------------------------------------------------------------------
# outputs: checked before any work, by writing (and removing) a probe file.  Permission bits are
# not enough: root may write anywhere they allow, and still not into /proc or a read-only mount.


def _probe(folder: Path, option: str, target: Path) -> None:
    """Raise a ConfigError unless a file can be created in the existing folder ``folder``."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".ilqg-write-check-", dir=folder)
    except OSError as exc:
        where = "" if folder == target else f" (in {str(folder)!r})"
        raise ConfigError(
            f"{option}: cannot write {str(target)!r}{where}: {exc.strerror or exc}"
        ) from None
    os.close(fd)
    os.unlink(probe)


def _check_creatable(path: Path, option: str) -> None:
    """Raise unless the missing ``path`` can be made: its nearest existing ancestor must be a
    folder that accepts new entries."""
    anc = path
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise ConfigError(
            f"{option}: cannot create {str(path)!r}: {str(anc)!r} is a file, not a folder"
        )
    _probe(anc, option, path)


def check_out_folder(path, option: str = "--out") -> Path:
    """``path`` as an output folder: an existing writable folder, or one that can be created."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise ConfigError(f"{option}: expected a folder, found an existing file {str(p)!r}")
        _probe(p, option, p)
        return p
    _check_creatable(p, option)
    return p


def check_out_file(path, option: str = "--out", suffixes=(".npz", ".json")) -> Path:
    """``path`` as an output file with one of ``suffixes`` whose folder exists or can be created."""
    p = Path(path)
    expected = f"expected a file name ending in {' or '.join(suffixes)}"
    if p.is_dir():
        raise ConfigError(f"{option}: {expected}, found a folder {str(p)!r}")
    if p.suffix not in suffixes:
        raise ConfigError(f"{option}: {expected}, found {p.name!r}")
    if p.parent.is_dir():
        _probe(p.parent, option, p)
    else:
        _check_creatable(p.parent, option)
    return p


def _split(t: type):
    """argparse type of one token of a sequence option: comma-separated values (empty ones dropped)."""

    def parse(token: str):
        try:
            return [t(v.strip()) for v in token.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated {t.__name__} values, found {token!r}"
            ) from None

    return parse


class _Flatten(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, [v for group in values for v in group])


def _show(v) -> str:
    if isinstance(v, tuple):
        return ",".join(str(x) for x in v) or "(none)"
    return repr(v) if isinstance(v, str) else str(v)


def build_parser(cls: type[ConfigBase], description: str | None = None) -> argparse.ArgumentParser:
    """An argparse parser with one option per command-line field of ``cls`` (help shows the default
    and, where it differs, the ``--quick`` value); only options the user gives reach the config."""
    p = argparse.ArgumentParser(
        description=description or cls.DESCRIPTION or cls.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        argument_default=argparse.SUPPRESS,
    )
    size = p.add_mutually_exclusive_group()
    quick = ", ".join(f"{k}={_show(v)}" for k, v in cls.QUICK.items())
    size.add_argument(
        "--quick",
        action="store_true",
        default=False,
        help=f"smoke-run sizes ({quick or 'the defaults'})",
    )
    size.add_argument(
        "--full", action="store_true", default=False, help="the full sizes (the defaults below)"
    )
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        m = f.metadata
        if not m.get("cli", True):
            continue
        t, many, optional = _kind(hints[f.name])
        flag = m.get("flag") or "--" + f.name.replace("_", "-")
        default = f.default if f.default is not MISSING else f.default_factory()
        text = m.get("help", "")
        if t is bool:
            negate = flag.startswith("--no-")
            p.add_argument(
                flag,
                dest=f.name,
                action="store_false" if negate else "store_true",
                help=f"no {text}" if negate else text,
            )
            continue
        extra = f"; --quick: {_show(cls.QUICK[f.name])}" if f.name in cls.QUICK else ""
        help_text = f"{text} (default {_show(default)}{extra})"
        kw: dict[str, Any] = dict(dest=f.name, help=help_text)
        if m.get("choices") is not None and not many:
            kw["choices"] = list(m["choices"])
        if many:
            p.add_argument(
                flag, nargs="*", type=_split(t), action=_Flatten, metavar=t.__name__.upper(), **kw
            )
        else:
            p.add_argument(flag, type=t, **kw)
    return p
