"""The project's exceptions: one base class, one small subclass per kind of failure.

Third-party errors are wrapped with ``raise ... from err`` so the original stays visible,
and every "not found" message lists the valid names.
"""

from __future__ import annotations

__all__ = [
    "WbmpcError",
    "ConfigError",
    "RobotModelError",
    "SolverNotFoundError",
    "SolverUnavailableError",
    "NoSolutionError",
    "OutputError",
    "OutputBusyError",
]


class WbmpcError(Exception):
    """Base class of every error raised on purpose by wbmpc."""


class ConfigError(WbmpcError):
    """A task configuration is malformed or inconsistent.

    Attributes:
        issues: One ``(location, message)`` pair per problem found; ``location`` is
            ``FILE:LINE:COL: dotted.path`` where known.
    """

    def __init__(self, issues: list[tuple[str, str]] | str):
        if isinstance(issues, str):
            issues = [("", issues)]
        self.issues = list(issues)
        super().__init__("\n".join(f"{loc}: {msg}" if loc else msg for loc, msg in self.issues))


class RobotModelError(WbmpcError):
    """A robot description cannot be loaded or fails validation."""


class SolverNotFoundError(WbmpcError):
    """No solver is registered under the requested name."""


class SolverUnavailableError(WbmpcError):
    """A solver is registered but cannot run here (backend not installed)."""


class NoSolutionError(WbmpcError):
    """A solver could not produce a usable solution.

    Attributes:
        status: The solver's status string.
    """

    def __init__(self, message: str, status: str = "failed"):
        super().__init__(message)
        self.status = status


class OutputError(WbmpcError):
    """Writing a run's output failed (a full disk, a folder that became unwritable).

    Attributes:
        path: The file that could not be written.
        reason: The operating system's error.
    """

    def __init__(self, path, reason: OSError):
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: cannot write: {reason.strerror or reason} (the records written "
                         "before it are kept; run again with --resume once the folder is writable)")


class OutputBusyError(WbmpcError):
    """Another wbmpc run is writing to the same output folder."""
