"""Exceptions raised by tensionctl.

Every error a user can cause by bad input subclasses a built-in (``ValueError``), carries
the place it refers to, and has a message that reads as one line: ``FILE: PATH: problem``.
"""

from __future__ import annotations

import reprlib
from typing import Any

__all__ = ["LineError", "LineFileError", "OperatingPointError", "ScalingError", "shorten", "clip", "QUOTE_LIMIT",
           "PROBLEM_LIMIT"]

QUOTE_LIMIT = 80
"""Characters of a user's value quoted in an error message (:func:`shorten`)."""

PROBLEM_LIMIT = 1000
"""Characters of an error's problem text kept at most: a backstop for messages that quote a
value without :func:`shorten` (a huge value must not make a huge message)."""

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxdict, _REPR.maxlist, _REPR.maxtuple, _REPR.maxset = 3, 4, 6, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = QUOTE_LIMIT, QUOTE_LIMIT, QUOTE_LIMIT


def _int_text(value: int) -> str:
    if value.bit_length() <= 256:
        return repr(value)
    # repr() of an int of more than 4300 digits raises (CPython's int_max_str_digits)
    digits = int(value.bit_length() * 0.30102999566398120) + 1
    return f"{'-' if value < 0 else ''}<an integer of about {digits} digits>"


def shorten(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` for an error message, at most ``limit`` characters.

    Built with :mod:`reprlib` (a few items of a list or mapping, a few levels deep), so it
    costs little however large or deeply nested ``value`` is; anything longer is cut and ends
    with ``...``.  Integers too long for ``repr`` are described by their number of digits.
    """
    if isinstance(value, bool):
        text = repr(value)
    elif isinstance(value, int):
        text = _int_text(value)
    else:
        try:
            text = _REPR.repr(value)
        except Exception:  # noqa: BLE001 - an odd object's repr must not hide the error being reported
            text = f"<{type(value).__name__}>"
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text


def clip(text: Any, limit: int = QUOTE_LIMIT) -> str:
    """``str(text)`` cut to at most ``limit`` characters (ending ``...`` when cut), unquoted:
    for a key or an anchor name inside a message."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _bounded(problem: str) -> str:
    if len(problem) <= PROBLEM_LIMIT:
        return problem
    return problem[: PROBLEM_LIMIT - 40] + f"... ({len(problem) - PROBLEM_LIMIT + 40} characters cut)"


class LineError(ValueError):
    """A line description is invalid.

    Parameters
    ----------
    path : str
        Field path of the offending value, for example ``"line.rollers[2].radius"``.
    problem : str
        What is wrong, in words a user can act on.
    """

    def __init__(self, path: str, problem: str) -> None:
        path, problem = _bounded(path), _bounded(problem)
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}" if path else problem)

    def within(self, prefix: str) -> "LineError":
        """The same error with its path below ``prefix`` (``prefix.path``)."""
        path = f"{prefix}.{self.path}" if self.path else prefix
        if self.path.startswith("["):
            path = f"{prefix}{self.path}"
        return type(self)(path, self.problem)


class LineFileError(LineError):
    """A line or design file is invalid; the message names the file.

    Parameters
    ----------
    file : str
        The file as the user named it.
    path : str
        Field path inside the file (empty for a file-level problem).
    problem : str
        What is wrong.
    """

    def __init__(self, file: str, path: str, problem: str) -> None:
        path, problem = _bounded(path), _bounded(problem)
        self.file = file
        self.path = path
        self.problem = problem
        where = f"{file}: {path}" if path else file
        ValueError.__init__(self, f"{where}: {problem}")


class OperatingPointError(ValueError):
    """The line has no physical steady operating point (for example a slack span)."""


class ScalingError(ValueError):
    """The paper's scaled form does not exist for this line (for example zero friction)."""
