"""Parameter schemas and the one place where values become SPICE text.

Every number that reaches a netlist goes through :func:`spice_number`, every
name through :func:`spice_identifier`. Templates only ever see the strings these
two return, so no user text can reach ngspice unchecked.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from functools import cached_property
from typing import Iterable, Mapping

from circuits.errors import ParameterError


# SPICE scale suffixes (ngspice) as powers of ten: "meg" is mega; "m" would be milli.
# Parsing uses the exponents (exact); formatting the nearest floats.
_SUFFIX_EXPONENT = {"t": 12, "g": 9, "meg": 6, "k": 3, "": 0, "m": -3, "u": -6, "n": -9, "p": -12,
                    "f": -15}
_SUFFIXES = tuple((float(f"1e{e}"), s) for s, e in _SUFFIX_EXPONENT.items())
_IDENTIFIER = re.compile(r"[a-z][a-z0-9_]*\Z")
# A number as a user may type it: 1.5, -2e-3, 80n, 1.2meg, 10k (case-insensitive suffix).
_NUMBER_TEXT = re.compile(
    r"\s*([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)(t|g|meg|k|m|u|n|p|f)?\s*\Z", re.I
)
_SIGNIFICANT_DIGITS = 10


def spice_number(value: float, name: str = "value") -> str:
    """Format a finite real number in engineering notation with a SPICE suffix.

    ``spice_number(80e-9) == '80n'``, ``spice_number(1.2e6) == '1.2meg'``. Ten
    significant digits are kept (more than ngspice's own precision needs).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    try:
        x = float(value)
    except OverflowError:
        raise ParameterError(f"{name}: must be a finite number, got an integer of "
                             f"{len(str(abs(value)))} digits") from None
    if not math.isfinite(x):
        raise ParameterError(f"{name}: must be a finite number, got {value!r}")
    if x == 0.0:
        return "0"
    magnitude = abs(x)
    for scale, suffix in _SUFFIXES:
        if magnitude >= scale * (1 - 1e-12):
            break
    else:  # below femto: plain exponent form
        scale, suffix = 1.0, ""
    mantissa = x / scale
    text = f"{mantissa:.{_SIGNIFICANT_DIGITS}g}"
    if "e" in text or "E" in text:  # only for magnitudes beyond the suffix table
        mantissa_text, exponent = text.lower().split("e")
        text = f"{mantissa_text}e{int(exponent)}"
    return text + suffix


def parse_exact(text: str, name: str = "value") -> Decimal:
    """The exact value of a user-typed number with an optional SPICE suffix: its decimal
    mantissa times a power of ten (``'10u'`` is exactly 10e-6, where ``10 * 1e-6`` in floats
    is not). Magnitudes beyond any float are returned as they are, for the caller to refuse."""
    if not isinstance(text, str):
        raise ParameterError(f"{name}: expected a number as text, got {type(text).__name__}")
    match = _NUMBER_TEXT.match(text)
    if not match:
        raise ParameterError(
            f"{name}: {text!r} is not a number (examples: 0.5, 2e-3, 80n, 1.2meg)"
        )
    mantissa, suffix = match.groups()
    try:  # both steps are exact; only exponents past decimal's own limits (~1e18) fail
        value = Decimal(mantissa)
        if suffix:
            sign, digits, exponent = value.as_tuple()
            value = Decimal((sign, digits, exponent + _SUFFIX_EXPONENT[suffix.lower()]))
    except InvalidOperation:
        raise ParameterError(f"{name}: {text!r}: exponent out of range") from None
    return value


def decimal_value(value: float | int | str, name: str = "value") -> Decimal:
    """The decimal a number stands for, on one footing for user texts and numbers in code:
    a text is its exact value (:func:`parse_exact`); an int or float is the decimal
    :func:`spice_number` writes for it, which is what a netlist gets and, for a limit, what
    :meth:`Param.range_text` documents (a limit computed as ``60 * 1e-9``, i.e.
    6.000000000000001e-08, stands for 60n)."""
    if isinstance(value, str):
        return parse_exact(value, name)
    return parse_exact(spice_number(value, name), name)


def parse_number(text: str, name: str = "value") -> float:
    """Parse a user-typed number with an optional SPICE suffix ('80n', '1.2meg', '0.5'):
    the float nearest to its exact value."""
    value = float(parse_exact(text, name))
    if not math.isfinite(value):
        raise ParameterError(f"{name}: {text!r} is not a finite number")
    return value


def spice_identifier(text: str, name: str = "identifier") -> str:
    """Return ``text`` if it is a safe SPICE name (``[a-z][a-z0-9_]*``), else refuse it."""
    if not isinstance(text, str) or not _IDENTIFIER.match(text):
        raise ParameterError(
            f"{name}: {text!r} is not an allowed identifier (lower-case letter, then "
            "lower-case letters, digits or '_')"
        )
    return text


def spice_instance_path(text: str, name: str = "identifier") -> str:
    """Return ``text`` if it is a safe hierarchical SPICE name (identifiers joined by '.', e.g.
    ``v.xfb_0_0.v_trim_ys``: ngspice's name of a source inside a subcircuit instance), else refuse it."""
    if not isinstance(text, str):
        raise ParameterError(f"{name}: {text!r} is not an allowed name")
    for part in text.split("."):
        spice_identifier(part, name)
    return text


@dataclass(frozen=True)
class Param:
    """One block parameter: a real number with a unit, a default and an allowed range."""

    name: str
    unit: str
    default: float
    min: float
    max: float
    description: str

    def __post_init__(self) -> None:
        spice_identifier(self.name, "parameter name")
        if not (self.min <= self.default <= self.max):
            raise ValueError(f"{self.name}: default {self.default} outside [{self.min}, {self.max}]")

    def range_text(self) -> str:
        unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
        return f"[{spice_number(self.min)}, {spice_number(self.max)}]{unit}"

    @cached_property
    def _decimal_range(self) -> tuple[Decimal, Decimal]:
        return decimal_value(self.min), decimal_value(self.max)

    def check(self, value: object) -> float:
        """Validate ``value`` (a number, or text such as '80n') and return it as float.

        The range test compares decimals (:func:`decimal_value`), not floats: '10u' is
        accepted for a minimum written as 1e-5 (in floats 10 * 1e-6 < 1e-5), and a text
        just outside a documented limit is refused even where its float would round onto it."""
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(
                f"{self.name}: must be finite; allowed range {self.range_text()}"
            )
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ParameterError(f"{self.name}: expected a number, got {value!r}")
        decimal = decimal_value(value, self.name)
        low, high = self._decimal_range
        if not (low <= decimal <= high):
            shown = value.strip() if isinstance(value, str) else spice_number(value)
            raise ParameterError(
                f"{self.name} = {shown}: outside the allowed range {self.range_text()}"
                + self._mega_hint(value, decimal)
            )
        return float(decimal) if isinstance(value, str) else float(value)

    def _mega_hint(self, value: object, decimal) -> str:
        """SPICE reads 'M' as milli: when the mega reading would be in range, say so."""
        if not (isinstance(value, str) and value.strip()[-1:] in "mM" and not value.strip().lower().endswith("meg")):
            return ""
        low, high = self._decimal_range
        try:
            mega = decimal.scaleb(9)  # the same digits read as mega: exact, no float
        except ArithmeticError:  # an exponent beyond decimal's range: no reading is in range
            return ""
        if low <= mega <= high:
            return f" ({value.strip()} is milli in SPICE; for mega write {value.strip()[:-1]}meg)"
        return ""

    def as_dict(self) -> dict:
        return {"name": self.name, "unit": self.unit, "default": self.default,
                "min": self.min, "max": self.max, "description": self.description}


class ParamSchema:
    """An ordered set of :class:`Param` with validation of user overrides."""

    def __init__(self, params: Iterable[Param]):
        self._params: dict[str, Param] = {}
        for p in params:
            if p.name in self._params:
                raise ValueError(f"duplicate parameter {p.name}")
            self._params[p.name] = p

    def __iter__(self):
        return iter(self._params.values())

    def __contains__(self, name: str) -> bool:
        return name in self._params

    def __getitem__(self, name: str) -> Param:
        return self._params[name]

    def names(self) -> list[str]:
        return list(self._params)

    def defaults(self) -> dict[str, float]:
        return {p.name: p.default for p in self}

    def resolve(self, overrides: Mapping[str, object] | None = None,
                block: str = "block") -> dict[str, float]:
        """Defaults updated with validated ``overrides``; unknown names are refused."""
        values = self.defaults()
        for key, raw in (overrides or {}).items():
            if key not in self._params:
                raise ParameterError(
                    f"{key!r} is not a parameter of {block}; known: {', '.join(self.names())}"
                )
            values[key] = self._params[key].check(raw)
        return values


def parse_assignments(items: Iterable[str]) -> dict[str, str]:
    """Parse ``NAME=VALUE`` strings (from ``--set``) into a dict of raw text values."""
    result: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name or not value.strip():
            raise ParameterError(f"{item!r}: expected NAME=VALUE, e.g. w_in=120n", "set")
        spice_identifier(name, "parameter name")
        result[name] = value.strip()
    return result


_SAFE_PATH = re.compile(r"[A-Za-z0-9_./+\-]+\Z")


def spice_path(path: str, name: str = "path") -> str:
    """Return ``path`` if it can be written in a SPICE card as-is (no spaces, quotes, newlines)."""
    text = str(path)
    if not _SAFE_PATH.match(text):
        raise ParameterError(
            f"{name}: {text!r} contains characters not allowed in a netlist path "
            "(allowed: letters, digits, '_', '.', '/', '+', '-')"
        )
    return text


def spice_comment(text: str) -> str:
    """``text`` made safe for one ``*`` comment line: line breaks and every other non-printable or
    non-ASCII character written as a Python escape (``\\n``, ``\\u2028``), so it can never start a
    card of its own."""
    if not isinstance(text, str):
        raise ParameterError(f"comment text must be a string, got {type(text).__name__}")
    return "".join(c if (c.isascii() and c.isprintable()) else c.encode("unicode_escape").decode("ascii")
                   for c in text)


def spice_node(text: str, name: str = "node") -> str:
    """A node name: ``0`` (ground) or an identifier."""
    return "0" if text == "0" else spice_identifier(text, name)
