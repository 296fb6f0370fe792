"""Characterization of registered blocks against their analytic models.

Each registered block names its characterizer module (``Block.characterizer``, by convention
``cosim.characterize.<block>``); its ``characterize(engine, overrides)`` takes an engine and
parameter overrides and returns a :class:`Characterization` (metrics, pass/fail checks with
their limits, and the curves to plot). :mod:`cosim.characterize.regression` compares every
block's metrics with the stored references in ``tests/reference``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from circuits.errors import InputError

def _modules() -> dict[str, str]:
    """Block name -> characterizer module, as each registered block names it."""
    from circuits.registry import all_blocks

    return {b.name: b.characterizer for b in all_blocks() if b.characterizer}


@dataclass(frozen=True)
class Check:
    """A metric compared with its limit: ``ok`` when ``value <= limit`` (or ``>=`` if ``at_least``)."""

    name: str
    value: float
    limit: float
    unit: str
    at_least: bool = False

    @property
    def ok(self) -> bool:
        return self.value >= self.limit if self.at_least else self.value <= self.limit

    def as_dict(self) -> dict:
        return {"name": self.name, "value": self.value, "limit": self.limit, "unit": self.unit,
                "ok": self.ok, "kind": "min" if self.at_least else "max"}


@dataclass
class Characterization:
    block: str
    parameters: dict[str, float]
    metrics: dict[str, float]
    units: dict[str, str]
    checks: list[Check]
    engine: str
    plot: Callable[[Path], Path] | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def as_dict(self) -> dict[str, Any]:
        return {"block": self.block, **self.metrics, "units": self.units,
                "checks": [c.as_dict() for c in self.checks], "parameters": self.parameters,
                "engine": self.engine, "ok": self.ok}


def mark_calibrated(result: Characterization, calibrated: Mapping) -> Characterization:
    """Record in ``result`` whether its trims were solved in this run (metric ``auto_calibrated``,
    1 or 0): the blocks with an ``auto_cal`` parameter report it."""
    result.metrics["auto_calibrated"] = float(bool(calibrated))
    result.units["auto_calibrated"] = "1"
    return result


def characterizable() -> list[str]:
    return sorted(_modules())


def characterize(block: str, engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    """Run the characterization of ``block`` on ``engine`` with validated ``overrides``."""
    modules = _modules()
    if block not in modules:
        raise InputError(f"block {block!r} has no characterization; available: {', '.join(sorted(modules))}")
    module = importlib.import_module(modules[block])
    return module.characterize(engine, overrides)
