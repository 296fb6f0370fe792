"""Every block's checks across operating conditions: the corner x temperature table.

:func:`conditions_table` characterizes each block (at its defaults) at every corner and temperature
asked for (default: the five corners at -40 / 27 / 125 C, :data:`circuits.conditions.REPORT_TEMPS_C`)
and records each check's value and whether it passes. The checks' limits are the ones stated for
27 C, TT (each characterizer's own). Trims and calibrations stored in a block's parameter defaults
were found at 27 C, TT and stay as they are: the table shows the circuit as designed, so a
high-gain chain whose offset trim nulls the op-amp offset at 27 C saturates elsewhere (gain_chain,
voltage_neuron, rload_front_end). ``recalibrate`` runs the blocks that have an ``auto_cal``
parameter with it on (their characterizers solve the trims again at each condition, as trimming
each part at its operating point would). Blocks without a MOSFET
(behavioural models, resistive arrays) have no temperature or corner dependence here: their cells
off 27 C / TT say so ("n/a") instead of repeating the nominal result.
"""

from __future__ import annotations

from typing import Callable, Sequence

from circuits.conditions import CORNERS, REPORT_TEMPS_C, Conditions
from circuits.errors import InputError, RunError
from circuits.registry import get_block
from cosim.characterize import characterizable, characterize
from cosim.engines.conditions import AtConditions


def cell_key(conditions: Conditions) -> str:
    return f"{conditions.corner}@{conditions.temp_C:g}C"


def conditions_table(engine, blocks: Sequence[str] | None = None, corners: Sequence[str] = tuple(CORNERS),
                     temps_C: Sequence[float] = REPORT_TEMPS_C,
                     progress: Callable[[str], None] | None = None, recalibrate: bool = False) -> dict:
    """``{"corners", "temps_C", "blocks": {block: {"checks": {name: {"limit", "unit", "kind"}},
    "cells": {"TT@27C": {"status", "checks": {name: {"value", "ok"}}, "passed", "total"}}}}}``;
    ``status`` is "ok" (every check passes), "fail", "n/a" (no MOSFET) or "error" (the run failed)."""
    blocks = list(blocks) if blocks else characterizable()
    known = characterizable()
    for b in blocks:
        if b not in known:
            raise InputError(f"{b!r} has no characterization; blocks: {', '.join(known)}", "block")
    conditions = [Conditions(float(t), c) for c in corners for t in temps_C]  # validated before any run
    table = {"corners": list(corners), "temps_C": [float(t) for t in temps_C], "blocks": {},
             "limits_at": "27 C, TT (each characterizer's own limits)", "recalibrated": []}
    for block in blocks:
        entry = {"checks": {}, "cells": {}}
        overrides = {}
        if recalibrate and "auto_cal" in get_block(block).schema.names():
            overrides = {"auto_cal": 1.0}
            table["recalibrated"].append(block)
        for cond in conditions:
            key = cell_key(cond)
            if progress:
                progress(f"{block} at {cond.label()}")
            try:
                result = characterize(block, AtConditions(engine, cond), overrides)
            except InputError as exc:
                if "no MOSFET" in str(exc):
                    entry["cells"][key] = {"status": "n/a", "note": "no MOSFET: no temperature or corner dependence"}
                else:  # e.g. a trim the characterizer solves has no solution at this condition
                    entry["cells"][key] = {"status": "error", "error": _first_line(exc)}
                continue
            except (RunError, ArithmeticError, RuntimeError, ValueError) as exc:  # the run or its fit failed
                entry["cells"][key] = {"status": "error", "error": f"{type(exc).__name__}: {_first_line(exc)}"}
                continue
            checks = {}
            for c in result.checks:
                entry["checks"].setdefault(c.name, {"limit": float(c.limit), "unit": c.unit,
                                                    "kind": "min" if c.at_least else "max"})
                checks[c.name] = {"value": float(c.value), "ok": bool(c.ok)}
            passed = sum(c["ok"] for c in checks.values())
            entry["cells"][key] = {"status": "ok" if passed == len(checks) else "fail", "checks": checks,
                                   "passed": passed, "total": len(checks)}
        table["blocks"][block] = entry
    return table


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return (text.splitlines()[0] if text else type(exc).__name__)[:300]


def _cell_text(cell: dict) -> str:
    if cell["status"] == "n/a":
        return "n/a"
    if cell["status"] == "error":
        return "error"
    if cell["status"] == "ok":
        return f"ok {cell['passed']}/{cell['total']}"
    failed = [name for name, c in cell["checks"].items() if not c["ok"]]
    return f"{cell['passed']}/{cell['total']}: fails {', '.join(failed)}"


def summary_rows(table: dict) -> tuple[list[str], list[list[str]]]:
    """The corner x temperature table: one row per block and corner, one column per temperature."""
    header = ["block", "corner"] + [f"{t:g} C" for t in table["temps_C"]]
    rows = [[block, corner] + [_cell_text(entry["cells"][cell_key(Conditions(t, corner))]) for t in table["temps_C"]]
            for block, entry in table["blocks"].items() for corner in table["corners"]]
    return header, rows


def check_rows(table: dict, corner: str = "TT") -> tuple[list[str], list[list[str]]]:
    """Each block's checks at the table's temperatures at ``corner``: value and pass/fail."""
    header = ["block", "check", "limit"] + [f"{t:g} C" for t in table["temps_C"]]
    rows = []
    for block, entry in table["blocks"].items():
        for name, spec in entry["checks"].items():
            op = ">=" if spec["kind"] == "min" else "<="
            row = [block, name, f"{op} {spec['limit']:g} {spec['unit']}".rstrip()]
            for t in table["temps_C"]:
                cell = entry["cells"].get(cell_key(Conditions(t, corner)), {})
                c = cell.get("checks", {}).get(name)
                row.append(cell.get("status", "-") if c is None else f"{c['value']:.4g} {'ok' if c['ok'] else 'FAIL'}")
            rows.append(row)
    return header, rows


def markdown(table: dict) -> str:
    def md(header, rows):
        return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                         + ["| " + " | ".join(r) + " |" for r in rows])

    parts = ["# Checks across operating conditions", "",
             f"Limits as stated for {table['limits_at']}; corners are assumed shifts (circuits/conditions.py). "
             "Cell: checks passed / checks, and which fail; n/a: the block has no MOSFET."
             + (f" Trims solved again at each condition (auto_cal = 1): {', '.join(table['recalibrated'])}."
                if table.get("recalibrated") else " Trims as stored (found at 27 C, TT)."), "",
             "## Corner x temperature", "", md(*summary_rows(table)), ""]
    if "TT" in table["corners"]:
        parts += ["## Each check at TT", "", md(*check_rows(table, "TT")), ""]
    return "\n".join(parts)
