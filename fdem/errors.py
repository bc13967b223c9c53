"""Exceptions that the CLI turns into one clear message and a non-zero exit code."""


class FdemError(Exception):
    """Base class of the errors that name a user-facing problem."""


class ConfigError(FdemError, ValueError):
    """Bad input: unknown key, wrong type, out-of-range value, unusable mesh."""


class InstabilityError(FdemError, RuntimeError):
    """The run became unstable (NaN, energy blow-up, inverted element) and was stopped."""


class InternalError(Exception):
    """An invariant of the code broke (a bug, not bad input, not an unstable run): not a
    RuntimeError, so that the run does not report it as an instability."""
