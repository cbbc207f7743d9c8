"""kpbench's exceptions: each message names the problem and the fix in one line."""

from __future__ import annotations


class KpbenchError(Exception):
    """Base class of every error kpbench raises on purpose."""


class UnknownTaskError(KpbenchError, ValueError):
    """A task id that kpbench does not know."""


class RenderBackendError(KpbenchError, RuntimeError):
    """No headless OpenGL back-end could be started."""


class InvalidActionError(KpbenchError, ValueError):
    """An action of the wrong shape, or with NaN or infinite entries."""


class UnknownArgumentError(KpbenchError, TypeError):
    """A keyword argument that ``kpbench.make`` (or ``gymnasium.make``) does not take."""


class InvalidArgumentError(KpbenchError, ValueError):
    """An option or argument outside what it may be: out of range, or not one of its choices."""


class MissingFileError(KpbenchError, FileNotFoundError):
    """A file or folder the caller named that is not there."""


class WriteError(KpbenchError, OSError):
    """An output that could not be written."""


class WorkerError(KpbenchError, RuntimeError):
    """A vector env's worker process that died or stopped answering; the vector env is unusable."""
