"""Checks of user input shared by the command lines and the environment: numbers that must be
finite, and bounded echoes of input in error messages.

* :func:`finite_number` / :func:`number_option`: a real number (not a bool, not a string, not
  NaN or an infinity) within optional bounds, else ``ValueError`` (or ``TypeError``) with one
  line naming the option;
* :func:`short` / :func:`short_text`: at most about :data:`ECHO_CHARS` characters of a value or
  an exception message (:mod:`reprlib`), so that an error line stays one short line whatever
  the input was (a YAML file whose aliases expand to megabytes, a long string).
"""

from __future__ import annotations

import math
import numbers
import reprlib

ECHO_CHARS = 200  #: characters of user input an error message shows at most

_repr = reprlib.Repr()
_repr.maxstring = ECHO_CHARS
_repr.maxother = ECHO_CHARS
_repr.maxlist = _repr.maxtuple = _repr.maxdict = _repr.maxset = 8
_repr.maxlevel = 3


def short(value) -> str:
    """``repr(value)`` bounded to about :data:`ECHO_CHARS` characters (nested containers elided)."""
    text = _repr.repr(value)
    return text if len(text) <= ECHO_CHARS + 20 else text[:ECHO_CHARS] + "..."


def short_text(text) -> str:
    """The first line of ``str(text)`` (an exception, a message) cut to :data:`ECHO_CHARS` characters."""
    line = (str(text).splitlines() or [""])[0]
    return line if len(line) <= ECHO_CHARS else line[:ECHO_CHARS] + "..."


def finite_number(value, name: str, low: float | None = None, high: float | None = None, *,
                  low_open: bool = False, integer: bool = False) -> float:
    """``value`` as a float if it is a finite real number in [low, high] (``low_open``: > low);
    ``integer``: a whole number, returned as an int.  ``TypeError`` for a bool, a string, a
    complex number; ``ValueError`` for NaN, an infinity or a value out of bounds."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {short(value)} ({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if integer and v != int(v):
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low:g}, got {value!r}")
    if high is not None and v > high:
        raise ValueError(f"{name} must be <= {high:g}, got {value!r}")
    return int(v) if integer else v


def number_option(value, name: str, low: float | None = None, high: float | None = None, *,
                  low_open: bool = False, integer: bool = False) -> str | None:
    """The one-line error of a command-line number (None: no value given, or a good one), by
    :func:`finite_number`."""
    if value is None:
        return None
    try:
        finite_number(value, name, low, high, low_open=low_open, integer=integer)
    except (TypeError, ValueError) as e:
        return str(e)
    return None


MAX_LINE = 2000  #: characters of one error line at most (the messages bound their echoes of input)


def one_line(message) -> str:
    """The first line of a message, at most :data:`MAX_LINE` characters (what a command line prints)."""
    line = (str(message).splitlines() or [""])[0]
    return line if len(line) <= MAX_LINE else line[:MAX_LINE] + "..."
