"""Errors that saps reports to a user without a traceback.

Every error about the user's input names *where* (file, key or column),
*what* (the value) and *what is allowed*.  The CLI turns
:class:`SapsInputError` into one message on stderr and exit status 2.
"""

from __future__ import annotations


class SapsError(Exception):
    """Base class of errors that saps reports as a clear message."""


class SapsInputError(SapsError, ValueError):
    """Bad input: a file, key, value or option that is not allowed.

    Parameters
    ----------
    message : str
        What is wrong and what is allowed.
    source : str, optional
        The file (or ``"--option"``) the value came from.
    key : str, optional
        The key, column or option name.
    value : object, optional
        The offending value.
    allowed : str, optional
        What would have been accepted, e.g. ``"> 0"`` or ``"1..400 km/h"``.
    """

    def __init__(self, message: str, *, source: str | None = None,
                 key: str | None = None, value: object = None,
                 allowed: str | None = None):
        self.source, self.key, self.value, self.allowed = source, key, value, allowed
        parts = []
        if source:
            parts.append(str(source))
        if key:
            parts.append(f"key '{key}'")
        where = ": ".join(parts)
        text = f"{where}: {message}" if where else message
        if value is not None:
            text += f" (got {value!r})"
        if allowed:
            text += f"; allowed: {allowed}"
        super().__init__(text)


class SimulationError(SapsError, RuntimeError):
    """A run that cannot give a trustworthy result (NaN, divergence)."""

    def __init__(self, message: str, *, time: float | None = None):
        self.time = time
        if time is not None:
            message = f"{message} at t = {time:.4f} s"
        super().__init__(message)
