"""Errors that the CLI reports as one clear line, without a traceback."""

__all__ = ["IsorideError", "ConfigError", "KernelError", "InputError", "MissingDependency"]


class IsorideError(Exception):
    """Base class of every error a user can cause."""


class ConfigError(IsorideError):
    """A model config is invalid: names the file, the key and what is wrong."""

    def __init__(self, source, key, problem):
        self.source, self.key, self.problem = str(source), key, problem
        where = f"{self.source}: {key}: " if key else f"{self.source}: "
        super().__init__(where + problem)


class KernelError(IsorideError):
    """No generated kernel exists (or can be made) for a topology."""


class InputError(IsorideError, ValueError):
    """An argument of an analysis is out of range (speed, frequency grid, time vector …)."""


class MissingDependency(IsorideError, ImportError):
    """An optional dependency is not installed: the message names the extra to install."""
