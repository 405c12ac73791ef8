"""Typed errors of ilqg-envs, all in one place.

Every error raised on bad input is a subclass of ``ValueError`` (so generic
``except ValueError`` still works) and of :class:`IlqgError` (so users can catch
everything the library raises on purpose).  Numerical failures of a solver are
:class:`SolverError` (a ``RuntimeError``).
"""

from __future__ import annotations


class IlqgError(Exception):
    """Base class of every error raised deliberately by ilqg-envs."""


class GameDimensionError(IlqgError, ValueError):
    """An array has the wrong shape, or sizes (T, n, N, m_i) disagree between objects."""


class InvalidGameError(IlqgError, ValueError):
    """Values are not admissible: non-finite, non-symmetric, indefinite, ..."""


class ConstrainedGameError(IlqgError, ValueError):
    """A solver for unconstrained games was given a game with shared constraints."""


class InfeasibleConstraintsError(IlqgError, ValueError):
    """The shared constraints cannot be met by any dual lambda >= 0."""

    def __init__(self, message: str, rows=None):
        super().__init__(message)
        self.rows = rows


class InsufficientDataError(IlqgError, ValueError):
    """Too few demonstrations for a well-posed estimate."""


class InvalidActionError(IlqgError, ValueError):
    """An environment was stepped with a missing, unknown, mis-shaped or non-finite action."""


class ConfigError(IlqgError, ValueError):
    """A configuration has an unknown key or a value of the wrong kind."""


class FileFormatError(IlqgError, ValueError):
    """A saved game or strategy file is truncated, malformed or of the wrong kind."""


class MissingExtraError(IlqgError, ModuleNotFoundError):
    """A feature needs an optional dependency that is not installed.

    The message names the extra that provides it (``pip install 'ilqg-envs[EXTRA]'``);
    attributes ``extra`` and ``name`` (the missing module, as ``ModuleNotFoundError.name``).
    """

    def __init__(self, message: str, *, extra: str, name: str):
        super().__init__(message, name=name)
        self.extra = extra


class SolverError(IlqgError, RuntimeError):
    """A numerical solver failed (singular system, solver status not optimal, ...)."""


class SolverTimeoutError(SolverError):
    """A solver given a wall-clock limit (only ever on the caller's request) gave up at it.

    Attributes ``limit`` (the limit in seconds) and ``reached`` (what the solver had got to, e.g.
    ``{"nodes": ..., "feasible_point": False}``) say when it stopped and how far it came.
    """

    def __init__(self, message: str, limit: float, reached: dict):
        super().__init__(message)
        self.limit = limit
        self.reached = reached


class SingularSystemError(SolverError):
    """The stacked linear system of the coupled Riccati recursion is singular or badly conditioned.

    Attributes ``t`` (time step) and ``condition_number`` say where and how badly.
    """

    def __init__(self, message: str, t: int, condition_number: float):
        super().__init__(message)
        self.t = t
        self.condition_number = condition_number


class CellFailedError(IlqgError, RuntimeError):
    """A sweep cell raised, or the worker (process or Ray task) running it died.

    Attributes ``key`` (the cell's key in the sweep file) and ``cell`` (its parameters) name it;
    the rows finished before the failure are on disk, so rerunning the sweep resumes.
    """

    def __init__(self, message: str, key: str, cell: dict):
        super().__init__(message)
        self.key = key
        self.cell = cell


class TornLineWarning(UserWarning):
    """A sweep file ended in a half-written line (its writer was killed mid-write); it was dropped."""


class DatasetError(IlqgError, ValueError):
    """A demonstration dataset does not fit what it is used with (another scenario, regime or horizon)."""
