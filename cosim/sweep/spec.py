"""Sweep specifications: TOML files and command-line options, validated before anything runs.

See docs/sweeps.md for the format. Everything here is pure (no simulation):
:func:`load_spec` / :func:`spec_from_mapping` build a :class:`SweepSpec`,
:meth:`SweepSpec.points` expands it into validated points.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from circuits.errors import ParameterError

from circuits.conditions import CONDITION_NAMES, CORNERS, Conditions
from circuits.params import parse_number, spice_number
from circuits.errors import InputError
from circuits.validate import check_choice
from circuits.mismatch import MISMATCH_SCHEMA, MismatchModel
from cosim.sweep.targets import make_target

TOP_KEYS = {"block", "target", "name", "target_options", "method", "samples", "seed", "metrics",
            "timeout_s", "fixed", "params", "montecarlo", "engine"}
MC_KEYS = {"samples", "seed", "yield", *MISMATCH_SCHEMA}
METHODS = ("grid", "lhs")
MAX_POINTS = 1_000_000


def spec_number(raw: object, name: str) -> float:
    """A number of the spec: text with SPICE suffixes, or a TOML number; finite (TOML has
    nan and inf, which no bound, value or limit can mean)."""
    if isinstance(raw, str):
        return parse_number(raw, name)
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise InputError(f"{name}: expected a number, got {raw!r}")
    try:
        value = float(raw)
    except OverflowError:  # an integer beyond any float
        value = math.inf
    if not math.isfinite(value):
        raise InputError(f"{name}: {str(raw)[:40]} is not a finite number")
    return value


def _int(raw: object, name: str, minimum: int = 0) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or raw < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {raw!r}")
    return raw


@dataclass(frozen=True)
class Axis:
    """One swept parameter: explicit ``values``, or a ``lin``/``log`` range (``num`` points)."""

    name: str
    kind: str  # "list", "lin", "log"
    values: tuple[float, ...] = ()
    lo: float = 0.0
    hi: float = 0.0
    num: int | None = None

    def size(self) -> int:
        """How many values :meth:`grid_values` gives, without making them."""
        if self.kind == "list":
            return len(self.values)
        if self.num is None:
            raise InputError(f"params.{self.name}: a grid sweep needs num (points in the range)")
        return self.num

    def grid_values(self) -> tuple[float, ...]:
        self.size()  # refuses a range without num
        if self.kind == "list":
            return self.values
        if self.kind == "lin":
            return tuple(float(v) for v in np.linspace(self.lo, self.hi, self.num))
        return tuple(float(v) for v in np.geomspace(self.lo, self.hi, self.num))

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map stratified uniform samples in [0, 1) onto this axis (Latin hypercube)."""
        if self.kind == "list":
            idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
            return np.asarray(self.values)[idx]
        if self.kind == "lin":
            values = self.lo + u * (self.hi - self.lo)
        else:
            values = np.exp(np.log(self.lo) + u * (np.log(self.hi) - np.log(self.lo)))
        # rounding (exp of log above all) must not step past the ends the user gave
        return np.clip(values, min(self.lo, self.hi), max(self.lo, self.hi))

    def describe(self) -> dict:
        if self.kind == "list":
            return {"values": list(self.values)}
        d = {self.kind: [self.lo, self.hi]}
        if self.num is not None:
            d["num"] = self.num
        return d


def parse_axis(name: str, raw: object) -> Axis:
    """``[v1, v2, ...]`` | ``{lin = [lo, hi], num = n}`` | ``{log = [lo, hi], num = n}``."""
    where = f"params.{name}"
    if isinstance(raw, Axis):
        return raw
    if name == "corner":  # the one axis of names (circuits.conditions.CORNERS)
        names = [raw] if isinstance(raw, str) else raw
        if not isinstance(names, (list, tuple)) or not names:
            raise InputError(f"expected a list of corners out of {', '.join(CORNERS)}, got {raw!r}", where)
        return Axis(name, "list", tuple(check_choice(where, str(v).strip(), CORNERS) for v in names))
    if isinstance(raw, (list, tuple)):
        if not raw:
            raise InputError(f"{where}: empty list of values")
        return Axis(name, "list", tuple(spec_number(v, where) for v in raw))
    if isinstance(raw, (int, float, str)) and not isinstance(raw, bool):
        return Axis(name, "list", (spec_number(raw, where),))
    if isinstance(raw, Mapping):
        kinds = [k for k in ("lin", "log") if k in raw]
        extra = set(raw) - {"lin", "log", "num"}
        if len(kinds) != 1 or extra:
            raise InputError(f"{where}: expected {{lin = [lo, hi], num = N}} or {{log = [lo, hi], num = N}}"
                             + (f"; unknown keys {sorted(extra)}" if extra else ""))
        kind = kinds[0]
        span = raw[kind]
        if not isinstance(span, (list, tuple)) or len(span) != 2:
            raise InputError(f"{where}: {kind} must be [lo, hi]")
        lo, hi = (spec_number(v, where) for v in span)
        num = _int(raw["num"], f"{where}.num", 1) if "num" in raw else None
        if kind == "log" and (lo <= 0 or hi <= 0):
            raise InputError(f"{where}: a log range needs positive ends, got [{spice_number(lo)}, "
                             f"{spice_number(hi)}]")
        if num == 1 and lo != hi:
            raise InputError(f"{where}: num = 1 needs lo == hi")
        return Axis(name, kind, lo=lo, hi=hi, num=num)
    raise InputError(f"{where}: expected a list of values or a lin/log range, got {raw!r}")


def parse_axis_text(text: str) -> Axis:
    """Command-line form: ``NAME=v1,v2,...`` | ``NAME=lin:LO:HI[:N]`` | ``NAME=log:LO:HI[:N]``."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise InputError(f"{text!r}: expected NAME=v1,v2,... or NAME=lin:LO:HI:N or NAME=log:LO:HI:N", "vary")
    head, _, rest = value.partition(":")
    if head.lower() in ("lin", "log") and rest:
        parts = rest.split(":")
        if len(parts) not in (2, 3):
            raise InputError(f"{text!r}: expected {head}:LO:HI[:N]", "vary")
        raw: dict[str, Any] = {head.lower(): parts[:2]}
        if len(parts) == 3:
            try:
                raw["num"] = int(parts[2])
            except ValueError:
                raise InputError(f"{text!r}: N must be an integer", "vary") from None
        return parse_axis(name, raw)
    return parse_axis(name, [v for v in value.split(",") if v.strip()])


@dataclass(frozen=True)
class YieldSpec:
    metric: str
    min: float | None = None
    max: float | None = None

    def ok(self, value: float | None) -> bool:
        if value is None or not math.isfinite(value):
            return False
        return (self.min is None or value >= self.min) and (self.max is None or value <= self.max)

    def text(self) -> str:
        parts = []
        if self.min is not None:
            parts.append(f"{self.metric} >= {self.min:g}")
        if self.max is not None:
            parts.append(f"{self.metric} <= {self.max:g}")
        return " and ".join(parts)


@dataclass(frozen=True)
class MonteCarlo:
    samples: int
    seed: int
    model: MismatchModel
    yields: tuple[YieldSpec, ...] = ()

    def describe(self) -> dict:
        return {"samples": self.samples, "seed": self.seed, **self.model.as_dict(),
                "yield": {y.metric: {k: v for k, v in (("min", y.min), ("max", y.max)) if v is not None}
                          for y in self.yields}}


def parse_yields(raw: object) -> tuple[YieldSpec, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, Mapping):
        raise InputError("montecarlo.yield: expected a table METRIC = {min = X, max = Y}")
    out = []
    for metric, bounds in raw.items():
        if not isinstance(bounds, Mapping) or not bounds or set(bounds) - {"min", "max"}:
            raise InputError(f"montecarlo.yield.{metric}: expected {{min = X}} and/or {{max = Y}}")
        lo = spec_number(bounds["min"], f"yield {metric}.min") if "min" in bounds else None
        hi = spec_number(bounds["max"], f"yield {metric}.max") if "max" in bounds else None
        if lo is not None and hi is not None and lo > hi:
            raise InputError(f"montecarlo.yield.{metric}: min {lo:g} > max {hi:g}")
        out.append(YieldSpec(metric, lo, hi))
    return tuple(out)


@dataclass
class Point:
    """One simulation: its index, swept/fixed overrides, resolved values, Monte-Carlo sample."""

    index: int
    swept: dict[str, float]
    values: dict[str, float]
    sample: int | None = None
    seed: int | None = None
    #: temperature and corner (``temp_C``, ``corner``; swept or fixed like parameters, not block values)
    conditions: dict = field(default_factory=lambda: Conditions().as_dict())


@dataclass
class SweepSpec:
    kind: str
    name: str | None
    options: dict = field(default_factory=dict)
    axes: tuple[Axis, ...] = ()
    fixed: dict[str, float] = field(default_factory=dict)
    method: str = "grid"
    samples: int | None = None
    seed: int = 0
    metrics: tuple[str, ...] = ()
    timeout_s: float = 120.0
    montecarlo: MonteCarlo | None = None
    source: str = "command line"

    def target(self):
        return make_target(self.kind, self.name, self.options)

    @property
    def label(self) -> str:
        return self.name if self.kind == "block" else f"{self.kind}:{self.name or ''}"

    def describe(self) -> dict:
        return {"target": self.kind, "name": self.name, "target_options": self.options,
                "method": self.method, "samples": self.samples, "seed": self.seed,
                "params": {a.name: a.describe() for a in self.axes}, "fixed": self.fixed,
                "metrics": list(self.metrics), "timeout_s": self.timeout_s,
                "montecarlo": self.montecarlo.describe() if self.montecarlo else None,
                "source": self.source}

    def count(self) -> int:
        """How many points :meth:`points` gives, from the sizes alone (nothing is built)."""
        if not self.axes:
            rows = 1
        elif self.method == "grid":
            rows = math.prod(a.size() for a in self.axes)
        else:
            rows = self.samples
        return rows * (self.montecarlo.samples if self.montecarlo else 1)

    def _sweep_rows(self) -> list[dict[str, float]]:
        if not self.axes:
            return [{}]
        if self.method == "grid":
            grids = [a.grid_values() for a in self.axes]
            return [dict(zip((a.name for a in self.axes), combo)) for combo in itertools.product(*grids)]
        n = self.samples
        rng = np.random.default_rng(self.seed)
        columns = {}
        for axis in self.axes:  # one stratified permutation per axis: a Latin hypercube
            u = (rng.permutation(n) + rng.random(n)) / n
            columns[axis.name] = axis.from_unit(u)
        return [{name: col[i].item() for name, col in columns.items()} for i in range(n)]

    def points(self) -> list[Point]:
        """Every point, validated: unknown names, out-of-range values and broken constraints
        are refused (ParameterError naming the parameter) before anything runs. The count is
        checked first, so that a sweep over the limit is refused before any memory is used."""
        count = self.count()
        if count > MAX_POINTS:
            mc = self.montecarlo
            each = f" ({count // mc.samples} x {mc.samples} Monte-Carlo samples)" if mc else ""
            raise InputError(f"the sweep has {count} points{each}; at most {MAX_POINTS} are allowed")
        target = self.target()
        for axis in self.axes:
            values = axis.values if axis.kind == "list" else (axis.lo, axis.hi)
            for v in values:
                if axis.name in CONDITION_NAMES:
                    _conditions({axis.name: v}, f"params.{axis.name}")
                else:
                    target.param(axis.name).check(v)
        for name, value in self.fixed.items():
            if name in CONDITION_NAMES:
                _conditions({name: value}, f"fixed.{name}")
            else:
                target.param(name).check(value)
        rows = self._sweep_rows()
        mc = self.montecarlo
        samples = [(k, mc.seed + k) for k in range(mc.samples)] if mc else [(None, None)]
        points = []
        for row in rows:
            overrides = {**self.fixed, **row}
            conditions = _conditions({k: overrides.pop(k) for k in CONDITION_NAMES if k in overrides}, "conditions")
            try:
                values = target.resolve(overrides)
            except ParameterError as exc:
                where = ", ".join(f"{k}={spice_number(v)}" for k, v in row.items())
                raise ParameterError(f"{exc} (at the sweep point {where})") from None
            for sample, seed in samples:
                points.append(Point(len(points), dict(row), values, sample, seed, conditions))
        return points


def _conditions(data: dict, where: str) -> dict:
    """Validated temperature / corner of a sweep point (InputError naming where it was given)."""
    try:
        return Conditions.from_mapping(data).as_dict()
    except InputError as exc:
        raise InputError(exc.detail, f"{where}" if exc.field is None else
                         (where if where.endswith(exc.field) else f"{where}.{exc.field}")) from None


def keys_text(keys) -> str:
    """Keys for an error message, sorted, on one line: a key that is not a plain printable word (blank, with
    whitespace or control characters, not a string) is shown quoted (repr), so the message names it visibly."""
    def shown(key) -> str:
        plain = isinstance(key, str) and key.isprintable() and key.strip() == key and key != ""
        return key if plain else repr(key)

    return ", ".join(sorted((shown(k) for k in keys)))


def spec_from_mapping(data: Mapping[str, Any], source: str = "spec") -> SweepSpec:
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise InputError(f"{source}: unknown key(s) {keys_text(unknown)}; allowed: "
                         f"{', '.join(sorted(TOP_KEYS))}")
    if "block" in data:
        if "target" in data and data["target"] != "block":
            raise InputError(f"{source}: give either block = NAME or target = KIND (with name = ...), not both")
        kind, name = "block", data["block"]
    elif "target" in data:
        kind, name = data["target"], data.get("name")
    else:
        raise InputError(f"{source}: say what to sweep: block = \"diffpair_neuron\" (or target = KIND)")
    if not isinstance(kind, str) or (name is not None and not isinstance(name, str)):
        raise InputError(f"{source}: block/target/name must be strings")
    method = data.get("method", "grid")
    if method not in METHODS:
        raise InputError(f"{source}: method {method!r}; allowed: {', '.join(METHODS)}")
    params = data.get("params", {})
    fixed_raw = data.get("fixed", {})
    if not isinstance(params, Mapping) or not isinstance(fixed_raw, Mapping):
        raise InputError(f"{source}: params and fixed must be tables")
    axes = tuple(parse_axis(k, v) for k, v in params.items())
    fixed = {k: (v if k == "corner" else spec_number(v, f"fixed.{k}")) for k, v in fixed_raw.items()}
    both = set(fixed) & {a.name for a in axes}
    if both:
        raise InputError(f"{source}: {', '.join(sorted(both))} both swept and fixed")
    samples = data.get("samples")
    if method == "lhs":
        if samples is None:
            raise InputError(f"{source}: method = \"lhs\" needs samples = N")
        samples = _int(samples, "samples", 1)
        for a in axes:
            if a.kind != "list" and a.num is not None:
                raise InputError(f"params.{a.name}: num has no meaning in a Latin-hypercube sweep "
                                 "(samples sets the count); give {lin = [lo, hi]}")
    elif samples is not None:
        raise InputError(f"{source}: samples only applies to method = \"lhs\" "
                         "(Monte-Carlo samples go in [montecarlo])")
    seed = _int(data.get("seed", 0), "seed")
    metrics = data.get("metrics", [])
    if isinstance(metrics, str):
        metrics = [metrics]
    if not isinstance(metrics, (list, tuple)) or not all(isinstance(m, str) for m in metrics):
        raise InputError(f"{source}: metrics must be a list of metric names")
    timeout = spec_number(data.get("timeout_s", 120.0), "timeout_s")
    if not (0 < timeout <= 86400):
        raise InputError(f"{timeout:g}: allowed range (0, 86400] s", "timeout_s")
    options = data.get("target_options", {})
    if not isinstance(options, Mapping):
        raise InputError(f"{source}: target_options must be a table")
    mc = None
    if "montecarlo" in data:
        raw = data["montecarlo"]
        if not isinstance(raw, Mapping):
            raise InputError(f"{source}: [montecarlo] must be a table")
        bad = set(raw) - MC_KEYS
        if bad:
            raise InputError(f"montecarlo: unknown key(s) {keys_text(bad)}; allowed: "
                             f"{', '.join(sorted(MC_KEYS))}")
        model = MismatchModel.from_mapping({k: v for k, v in raw.items() if k in MISMATCH_SCHEMA})
        mc = MonteCarlo(samples=_int(raw.get("samples", 100), "montecarlo.samples", 1),
                        seed=_int(raw.get("seed", 1), "montecarlo.seed"), model=model,
                        yields=parse_yields(raw.get("yield")))
    if "engine" in data:
        raise InputError(f"{source}: the engine is not part of a spec; choose it when running the sweep (engine)")
    return SweepSpec(kind=kind, name=name, options=dict(options), axes=axes, fixed=fixed,
                     method=method, samples=samples, seed=seed, metrics=tuple(metrics),
                     timeout_s=timeout, montecarlo=mc, source=source)


def load_toml(path: Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"sweep spec {path} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"sweep spec {path}: not valid TOML: {exc}") from None


def load_spec(path: Path) -> SweepSpec:
    return spec_from_mapping(load_toml(path), source=str(path))
