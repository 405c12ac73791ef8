"""The one-way architecture (README, "Architecture"), checked on the source and in fresh interpreters.

    ilqg_envs.core <- ilqg_envs.scenarios <- ilqg_envs.envs <- ilqg_envs.wrappers     (the library)
                                          <- ilqg_envs.irl  (math only)
    baselines (the experiment layer and the ``ilqg`` command) <- scripts/*.py (shims)

Every ``import`` statement of every library module is read with :mod:`ast` (relative imports
resolved), so a lazy import inside a function counts as much as one at the top of a file.
"""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / "ilqg_envs"

#: What each layer of the library may import from the project (``ilqg_envs.errors`` is allowed
#: everywhere: typed errors live in one module).  ``None`` means: any part of the library.
ALLOWED = {
    "ilqg_envs.core": {"ilqg_envs.core"},
    "ilqg_envs.scenarios": {"ilqg_envs.core", "ilqg_envs.scenarios"},
    "ilqg_envs.irl": {"ilqg_envs.core", "ilqg_envs.scenarios", "ilqg_envs.irl"},
    "ilqg_envs.envs": {"ilqg_envs.core", "ilqg_envs.scenarios", "ilqg_envs.envs"},
    "ilqg_envs.wrappers": {
        "ilqg_envs.core",
        "ilqg_envs.scenarios",
        "ilqg_envs.envs",
        "ilqg_envs.wrappers",
    },
}
PROJECT_ROOTS = ("ilqg_envs", "baselines", "scripts")
RL_LIBRARIES = (
    "torch",
    "stable_baselines3",
    "gymnasium",
    "pettingzoo",
    "highway_env",
    "ray",
    "supersuit",
    "torchrl",
    "tianshou",
    "agilerl",
)


def _module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, root: Path = ROOT):
    """(line, imported module) for every import in ``path``, relative imports made absolute."""
    name = _module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            yield node.lineno, mod
            if node.module is None or node.level:  # `from . import x` may import submodule x
                for alias in node.names:
                    yield node.lineno, f"{mod}.{alias.name}"


def _layer(module: str) -> str | None:
    for layer in ALLOWED:
        if module == layer or module.startswith(layer + "."):
            return layer
    return None


def _library_files():
    return sorted(LIBRARY.rglob("*.py"))


#: Modules of the package root that every layer may import: typed errors and the extras' lookup.
EVERYWHERE = ("ilqg_envs.errors", "ilqg_envs.extras")


def layering_violations(files, root: Path = ROOT) -> list[str]:
    """Every import of ``files`` (library modules under ``root``) against the picture above."""
    bad = []
    for path in files:
        layer = _layer(_module_name(path, root))
        for line, mod in _imports(path, root):
            top = mod.split(".")[0]
            where = f"{path.relative_to(root)}:{line} imports {mod}"
            if top in ("baselines", "scripts"):
                bad.append(where + " (the library never imports the experiment layer)")
            elif top == "ilqg_envs" and layer is not None:
                target = _layer(mod)
                if mod == "ilqg_envs":
                    bad.append(where + " (a layer imports the package root)")
                    continue
                if any(mod == m or mod.startswith(m + ".") for m in EVERYWHERE):
                    continue
                if target is None or target not in ALLOWED[layer]:
                    bad.append(where + f" (layer {layer} may import only {sorted(ALLOWED[layer])})")
            if (
                layer in ("ilqg_envs.core", "ilqg_envs.scenarios", "ilqg_envs.irl")
                and top in RL_LIBRARIES
            ):
                bad.append(where + " (the math layers import no RL library)")
    return bad


def test_every_library_import_goes_down_the_layers():
    bad = layering_violations(_library_files())
    assert not bad, "\n".join(bad)


def test_the_library_never_edits_sys_path_or_loads_files_by_path():
    bad = []
    for path in _library_files():
        text = path.read_text()
        for needle in ("sys.path", "spec_from_file_location", "run_path", "SourceFileLoader"):
            if needle in text:
                bad.append(f"{path.relative_to(ROOT)} uses {needle}")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_violation(tmp_path):
    """The checker itself can fail: a fake module that reaches up is reported (written under
    ``tmp_path``, never into the source tree)."""
    fake = tmp_path / "ilqg_envs" / "core" / "_layering_probe.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from ..envs import lq_env\nfrom baselines import cli\nimport gymnasium\n")
    msg = "\n".join(layering_violations([fake], root=tmp_path))
    assert "ilqg_envs.envs.lq_env" in msg and "baselines" in msg and "gymnasium" in msg
    fine = tmp_path / "ilqg_envs" / "core" / "_fine_probe.py"
    fine.write_text(
        "from ..errors import ConfigError\nfrom ..extras import require\nimport numpy\n"
    )
    assert layering_violations([fine], root=tmp_path) == []


def test_scripts_are_shims():
    for path in sorted((ROOT / "scripts").glob("*.py")):
        code = [
            ln
            for ln in path.read_text().splitlines()
            if ln.strip() and not ln.lstrip().startswith(("#", '"""', "import", "from"))
        ]
        assert len(code) <= 2, (
            f"{path.name}: a script is a shim that calls baselines.experiments, found {code}"
        )
        assert "baselines.experiments" in path.read_text(), path.name


def test_core_imports_no_rl_library():
    code = (
        "import sys, ilqg_envs, ilqg_envs.core, ilqg_envs.scenarios; "
        "import pkgutil, importlib; "
        "[importlib.import_module(m.name) for m in pkgutil.walk_packages(ilqg_envs.core.__path__, 'ilqg_envs.core.')]; "
        f"bad = [m for m in {RL_LIBRARIES!r} if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_envs_register_on_first_use():
    code = (
        "import ilqg_envs, pettingzoo; env = ilqg_envs.make('ilqg/LinearGaussian-v0'); "
        "from ilqg_envs.envs.registry import ENV_SPECS; assert 'ilqg/UnicycleRobots-v0' in ENV_SPECS"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
