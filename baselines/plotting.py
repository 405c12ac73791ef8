"""Figures shared by the CLI and the scripts (matplotlib, Agg backend, written to files)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """matplotlib.pyplot with the Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> Path:
    """Save ``fig`` to ``path`` (parent folders created) atomically and close it."""
    import io

    from ilqg_envs.core.io import atomic_write_bytes

    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=130, bbox_inches="tight")
    pyplot().close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def plot_mean_trajectories(propagation, path, title="Mean state trajectories", labels=None) -> Path:
    """Each state coordinate's mean over t = 0..T with a one-sigma band from the covariances."""
    plt = pyplot()
    mu, _, S = propagation
    T1, n = mu.shape
    t = np.arange(T1)
    sd = np.sqrt(np.clip(np.diagonal(S, axis1=1, axis2=2), 0, None))
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for k in range(n):
        lab = labels[k] if labels else f"$x^{{{k + 1}}}$"
        ax.plot(t, mu[:, k], label=lab)
        ax.fill_between(t, mu[:, k] - sd[:, k], mu[:, k] + sd[:, k], alpha=0.2)
    ax.set_xlabel("time step t")
    ax.set_ylabel("state")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, path)
