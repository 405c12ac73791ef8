"""Small linear-algebra helpers shared by the core and the environments (public names, internal use).

* :func:`psd_sqrt`: a factor L with L L' = S for a stack (..., n, n) of PSD matrices (noise draws).
"""

from __future__ import annotations

import numpy as np

__all__ = ["psd_sqrt"]


def psd_sqrt(S: np.ndarray) -> np.ndarray:
    """A factor L with L L' = S for a stack of PSD matrices (eigh, so singular S is fine)."""
    w, V = np.linalg.eigh(S)
    return V * np.sqrt(np.clip(w, 0.0, None))[..., None, :]
