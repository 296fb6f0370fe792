"""Validation of configuration fields: one style for every config dataclass.

Each config (``TrainConfig``, ``CosimConfig``, ``ClosedLoopConfig``, ...) checks its fields in
``__post_init__`` with these functions; each returns the value in its canonical type or
raises :class:`circuits.errors.InputError` whose ``field`` is the dataclass field. The command
line parses text into numbers and leaves the ranges to the config (one place per range) and
shows the field as its own flag (``t_sample`` -> ``--t-sample``).

Block parameters (SPICE values with units) are validated by :class:`circuits.params.Param`.
"""

from __future__ import annotations

import math
import numbers
from typing import Iterable

from circuits.errors import InputError


def check_int(field: str, value: object, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (not a bool, not a float) in ``lo..hi`` (either bound may be None)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"must be an integer{_int_range(lo, hi)}, got {value!r}", field)
    number = int(value)
    if (lo is not None and number < lo) or (hi is not None and number > hi):
        raise InputError(f"must be an integer{_int_range(lo, hi)}, got {number}", field)
    return number


def _int_range(lo: int | None, hi: int | None) -> str:
    if lo is not None and hi is not None:
        return f" in {lo}..{hi}"
    if lo is not None:
        return f" >= {lo}"
    if hi is not None:
        return f" <= {hi}"
    return ""


def check_real(field: str, value: object, lo: float | None = None, hi: float | None = None, *,
               lo_open: bool = False, hi_open: bool = False, unit: str = "") -> float:
    """A finite real number within ``[lo, hi]`` (``(lo`` / ``hi)`` when open); returns a float."""
    allowed = _real_range(lo, hi, lo_open, hi_open, unit)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"must be a finite number{allowed}, got {value!r}", field)
    number = float(value)
    too_low = lo is not None and (number <= lo if lo_open else number < lo)
    too_high = hi is not None and (number >= hi if hi_open else number > hi)
    if not math.isfinite(number) or too_low or too_high:
        shown = f"{number:g}{' ' + unit if unit else ''}"
        raise InputError(f"must be a finite number{allowed}, got {shown}", field)
    return number


def _real_range(lo, hi, lo_open, hi_open, unit) -> str:
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{u}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {lo:g}{u}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {hi:g}{u}"
    return ""


#: Longest time limit a run accepts (s): a week.
MAX_TIMEOUT_S = 7 * 86400.0


def check_timeout(value: object, field: str = "timeout_s") -> float:
    """A finite time limit in (0, a week] seconds (inf and nan are refused: they would never end)."""
    return check_real(field, value, 0.0, MAX_TIMEOUT_S, lo_open=True, unit="s")


def check_choice(field: str, value: object, choices: Iterable[str]) -> str:
    """One of ``choices`` (compared as given: no case folding)."""
    allowed = tuple(choices)
    if not isinstance(value, str) or value not in allowed:
        raise InputError(f"must be one of {', '.join(allowed)}; got {value!r}", field)
    return value
