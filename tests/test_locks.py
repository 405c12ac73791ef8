"""The committed locks (requirements/*.txt) agree with pyproject.toml, and everything installs from them.

``make lock`` compiles the locks with pip-compile; these tests fail when a dependency is added to
(or dropped from) pyproject.toml without regenerating them, when a pin falls outside the range
pyproject admits, or when an install path bypasses the locks.
"""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version
from side_venvs import lock_blocks

ROOT = Path(__file__).resolve().parents[1]
LOCKS = ROOT / "requirements"
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
SELF = canonicalize_name(PROJECT["name"])
VIA_PYPROJECT = f"{PROJECT['name']} (pyproject.toml)"

#: lock -> (extras of pyproject it holds, extra input files)
LOCK_INPUTS = {
    "core": ((), ()),
    "dev": (tuple(PROJECT["optional-dependencies"]), ("torch-cpu.in",)),
    "floor": ((), ("floor.in",)),
    "agilerl": ((), ("agilerl.in",)),
}


def parse_lock(path: Path) -> dict[str, tuple[Version, set[str], int]]:
    """{package: (pinned version, what it is required via, number of hashes)} of a pip-compile lock."""
    pins: dict[str, tuple[Version, set[str], int]] = {}
    via_of = _via_annotations(path)
    for name, (version, text) in lock_blocks(path).items():
        pins[canonicalize_name(name)] = (
            Version(version),
            via_of.get(name, set()),
            text.count("--hash=sha256:"),
        )
    return pins


def _via_annotations(path: Path) -> dict[str, set[str]]:
    """{package: the ``# via`` entries pip-compile wrote under its pin}."""
    via: dict[str, set[str]] = {}
    current, block = None, False
    for line in path.read_text().splitlines():
        if m := re.match(r"^([A-Za-z0-9_.\-]+)==", line):
            current, block = canonicalize_name(m.group(1)), False
            via[current] = set()
        elif current is None:
            continue
        elif re.match(r"^\s+# via\s*$", line):
            block = True
        elif m := re.match(r"^\s+# via (.+)$", line):
            via[current].add(m.group(1).strip())
        elif block and (m := re.match(r"^\s+#\s+(.+)$", line)):
            via[current].add(m.group(1).strip())
        elif not line.startswith(" "):
            current, block = None, False
    return via


def pyproject_requirements(extras=()) -> list[Requirement]:
    """The core requirements and those of ``extras`` (self-references to other extras dropped)."""
    reqs = [Requirement(r) for r in PROJECT["dependencies"]]
    for extra in extras:
        reqs += [Requirement(r) for r in PROJECT["optional-dependencies"][extra]]
    return [r for r in reqs if canonicalize_name(r.name) != SELF]


def input_requirements(files) -> list[Requirement]:
    out = []
    for name in files:
        for line in (LOCKS / name).read_text().splitlines():
            line = line.split("#")[0].strip()
            if line:
                out.append(Requirement(line))
    return out


@pytest.mark.parametrize("lock", sorted(LOCK_INPUTS))
def test_every_pyproject_requirement_is_pinned_inside_its_range(lock):
    extras, inputs = LOCK_INPUTS[lock]
    pins = parse_lock(LOCKS / f"{lock}.txt")
    bad = []
    for req in pyproject_requirements(extras) + input_requirements(inputs):
        name = canonicalize_name(req.name)
        if name not in pins:
            bad.append(f"{req} is not pinned in requirements/{lock}.txt (run `make lock`)")
        elif not req.specifier.contains(pins[name][0], prereleases=True):
            bad.append(f"{req}: requirements/{lock}.txt pins {pins[name][0]} (run `make lock`)")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("lock", sorted(LOCK_INPUTS))
def test_the_lock_requires_nothing_directly_that_pyproject_does_not(lock):
    """A dependency dropped from pyproject.toml (or an extra's requirement moved) shows here."""
    extras, inputs = LOCK_INPUTS[lock]
    wanted = {canonicalize_name(r.name) for r in pyproject_requirements(extras)}
    pins = parse_lock(LOCKS / f"{lock}.txt")
    direct = {name for name, (_, via, _) in pins.items() if VIA_PYPROJECT in via}
    assert direct == wanted, (
        f"requirements/{lock}.txt was compiled from another pyproject.toml: "
        f"only in the lock {sorted(direct - wanted)}, only in pyproject {sorted(wanted - direct)}"
    )


@pytest.mark.parametrize("lock", sorted(LOCK_INPUTS) + ["bootstrap"])
def test_every_pin_carries_its_hashes(lock):
    pins = parse_lock(LOCKS / f"{lock}.txt")
    assert pins, lock
    assert not [name for name, (_, _, hashes) in pins.items() if hashes == 0]


def test_the_core_lock_holds_no_optional_package():
    core = set(parse_lock(LOCKS / "core.txt"))
    optional = {
        canonicalize_name(r.name)
        for extra in PROJECT["optional-dependencies"]
        for r in pyproject_requirements([extra])
    } - {canonicalize_name(r.name) for r in pyproject_requirements()}
    assert not core & optional, sorted(core & optional)
    assert {"torch", "stable-baselines3", "highway-env", "matplotlib"}.isdisjoint(core)


def test_torch_is_the_cpu_build_in_the_locks_and_a_range_in_the_metadata():
    for lock in ("dev", "agilerl"):
        assert parse_lock(LOCKS / f"{lock}.txt")["torch"][0] == Version("2.13.0+cpu"), lock
    specs = [
        r for r in pyproject_requirements(PROJECT["optional-dependencies"]) if r.name == "torch"
    ]
    assert specs and all("==" not in str(r.specifier) for r in specs)


def test_the_makefile_installs_only_from_the_locks():
    make = (ROOT / "Makefile").read_text()
    assert "--require-hashes -r $(LOCKS)/bootstrap.txt" in make
    assert "--require-hashes -r $(LOCKS)/dev.txt" in make
    assert "--no-deps --no-build-isolation -e ." in make
    installs = [ln for ln in make.splitlines() if re.search(r"pip install\b", ln)]
    assert installs and all("--require-hashes" in ln or "--no-deps" in ln for ln in installs)
    for lock in LOCK_INPUTS:
        assert f"$(LOCKS)/{lock}.txt" in make, f"`make lock` does not regenerate {lock}.txt"


def _pip_install_lists(path: Path):
    """The list literals of ``path`` that spell a ``pip install`` command."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.List):
            words = [e.value for e in node.elts if isinstance(e, ast.Constant)]
            if "pip" in words and "install" in words:
                yield node.lineno, words


def test_no_test_installs_an_unpinned_package():
    bad = []
    for path in sorted((ROOT / "tests").glob("*.py")):
        for line, words in _pip_install_lists(path):
            if "--require-hashes" not in words and "--no-deps" not in words:
                bad.append(f"{path.name}:{line}: {words}")
    assert not bad, "pip installs that bypass the locks:\n" + "\n".join(bad)
