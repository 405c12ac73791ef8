"""Optional dependencies and the extras that install them.

``pip install ilqg-envs`` installs only what the math and the envs need (numpy, scipy, cvxpy with
its solvers, threadpoolctl, gymnasium, pettingzoo).  Every other package comes with an extra of
``pyproject.toml``; a feature that needs one calls :func:`require` first, so a missing package
ends in one :class:`~ilqg_envs.errors.MissingExtraError` that names the extra to install.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingExtraError

#: top-level module -> the extra of ``pyproject.toml`` that installs it
EXTRA_OF: dict[str, str] = {
    "matplotlib": "render",
    "highway_env": "highway",
    "pygame": "highway",
    "stable_baselines3": "sb3",
    "torch": "sb3",
    "tqdm": "experiments",
    "rliable": "experiments",
    "ray": "ray",
    "tensorboard": "tensorboard",
    "torchrl": "clients",
    "tensordict": "clients",
    "supersuit": "clients",
    "tianshou": "clients",
    "mkdocs": "docs",
}


def missing_extra_message(module: str, feature: str | None = None) -> str:
    """The one line that says which extra provides ``module`` (for ``feature``, when given)."""
    top = module.split(".")[0]
    extra = EXTRA_OF.get(top)
    what = f"{feature} needs" if feature else "this needs"
    if extra is None:
        return f"{what} the package {top!r}, which is not installed"
    return f"{what} the {extra!r} extra: pip install 'ilqg-envs[{extra}]' (no module named {top!r})"


def require(module: str, *, feature: str | None = None) -> ModuleType:
    """Import ``module``; if it is missing, raise :class:`MissingExtraError` naming its extra.

    Args:
        module: dotted module name, e.g. ``"stable_baselines3"``.
        feature: what needs it, for the message (e.g. ``"ilqg train"``).
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        top = module.split(".")[0]
        if exc.name is None or exc.name.split(".")[0] != top:
            raise  # the module exists but one of its own imports failed: not ours to rename
        raise MissingExtraError(
            missing_extra_message(module, feature), extra=EXTRA_OF.get(top, ""), name=top
        ) from None
