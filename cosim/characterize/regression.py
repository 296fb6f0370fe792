"""Stored reference metrics of every registered block, and the comparison a regression test makes.

For each block with a characterizer, ``tests/reference/<block>.json`` holds the metrics of its
characterization at the defaults, each with the tolerance it is checked to, and the
provenance of the numbers: the ngspice version, the SHA-256 of the model card, the dwcosim
version and the command that wrote the file. ``make references`` (``python -m
cosim.characterize.regression``) rewrites them; tests/test_block_regression.py checks every
registered block against its file (a block without one fails).

Tolerance of a metric: relative ``RTOL`` (0.1 %: a block metric that moves by more is a real
change), widened to ten times the shared-vs-batch engine difference where the two engines
disagree by more than a tenth of that, plus an absolute floor per unit (:data:`ATOL_BY_UNIT`) for
metrics that sit near zero (offsets, errors).
"""

from __future__ import annotations

import argparse
import hashlib
import math
import sys
from pathlib import Path
from typing import Mapping

from circuits.errors import InputError
from circuits.model_cards import model_card_path

FORMAT = 1
RTOL = 1e-3
#: Absolute floor of the tolerance by unit: far below any meaningful value of that unit here.
ATOL_BY_UNIT = {"V": 1e-9, "A": 1e-15, "s": 1e-15, "%": 1e-6, "Hz": 1e-3, "1": 1e-9, "dB": 1e-6, "deg": 1e-6,
                "W": 1e-15, "V/V": 1e-9, "1/V": 1e-9, "1/A": 1e-3, "V/A": 1e-6, "ohm": 1e-6, "V/s": 1e-3,
                "S": 1e-9, "A/A": 1e-12, "A/rtHz": 1e-18, "V/rtHz": 1e-15, "J": 1e-24}
COMMAND = "make references  (python -m cosim.characterize.regression)"


def model_card_sha256() -> str:
    return hashlib.sha256(model_card_path().read_bytes()).hexdigest()


def reference_dir() -> Path:
    from cosim.paths import repo_root

    root = repo_root()
    if root is None:
        raise InputError("the block references live in a source checkout (tests/reference); "
                         "give --out DIR", "out")
    return root / "tests" / "reference"


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def build_reference(block: str, metrics: Mapping[str, float], units: Mapping[str, str],
                    other_engine: Mapping[str, float], ngspice_version: str, ok: bool) -> dict:
    """The reference file of ``block``: each numeric metric with its tolerance (see module docs)."""
    from circuits import __version__

    entries = {}
    for name, value in metrics.items():
        x = _number(value)
        if x is None:
            continue
        unit = units.get(name, "1")
        if unit not in ATOL_BY_UNIT:
            raise ValueError(f"{block}.{name}: no absolute tolerance for unit {unit!r}; add it to ATOL_BY_UNIT")
        atol = ATOL_BY_UNIT[unit]
        rtol = RTOL
        y = _number(other_engine.get(name))
        if math.isfinite(x) and y is not None and math.isfinite(y):
            spread = abs(x - y) / max(abs(x), atol)
            if spread > RTOL / 10:
                rtol = 10 * spread
        entries[name] = {"value": x if math.isfinite(x) else str(x), "unit": unit, "rtol": rtol, "atol": atol}
    return {"format": FORMAT, "block": block, "ok": ok, "metrics": entries,
            "ngspice_version": ngspice_version, "model_card_sha256": model_card_sha256(),
            "dwcosim_version": __version__, "command": COMMAND}


def compare(reference: Mapping, metrics: Mapping[str, float], ok: bool) -> list[str]:
    """Every way ``metrics`` (and the pass/fail ``ok``) differ from ``reference``, one line each."""
    problems = []
    stored = reference["metrics"]
    for name in sorted(set(stored) - set(metrics)):
        problems.append(f"{name}: in the reference, not measured any more")
    for name, value in metrics.items():
        x = _number(value)
        if x is None:
            continue
        if name not in stored:
            problems.append(f"{name}: measured ({x:.6g}) but not in the reference")
            continue
        entry = stored[name]
        ref = float(entry["value"])
        if not (math.isfinite(ref) and math.isfinite(x)):
            if not (ref == x or (math.isnan(ref) and math.isnan(x))):
                problems.append(f"{name}: {x!r}, reference {ref!r}")
            continue
        limit = entry["atol"] + entry["rtol"] * abs(ref)
        if abs(x - ref) > limit:
            problems.append(f"{name}: {x:.9g} {entry['unit']}, reference {ref:.9g} "
                            f"(|difference| {abs(x - ref):.3g} > {limit:.3g})")
    if ok != reference["ok"]:
        problems.append(f"checks: ok = {ok}, reference ok = {reference['ok']}")
    return problems


def write_references(out: Path, blocks: list[str] | None = None, progress=print) -> list[Path]:
    """Characterize each block on both engines and write ``out/<block>.json`` (atomically)."""
    from cosim.characterize import characterizable, characterize
    from cosim.engines import BatchEngine, SharedEngine
    from cosim.output.files import write_json
    from cosim.engines.version import ngspice_version

    names = blocks or characterizable()
    unknown = sorted(set(names) - set(characterizable()))
    if unknown:
        raise InputError(f"no characterization for {unknown}; available: {', '.join(characterizable())}", "blocks")
    version = ngspice_version()
    written = []
    with SharedEngine() as shared, BatchEngine() as batch:
        for name in names:
            a = characterize(name, shared)
            b = characterize(name, batch)
            path = Path(out) / f"{name}.json"
            write_json(path, build_reference(name, a.metrics, a.units, b.metrics, version, a.ok))
            progress(f"{path}: {len(a.metrics)} metrics")
            written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.characterize.regression",
                                     description="Rewrite the stored reference metrics of the registered blocks.")
    parser.add_argument("blocks", nargs="*", help="blocks to rewrite (default: all characterizable)")
    parser.add_argument("--out", default=None, help="directory (default tests/reference in the checkout)")
    args = parser.parse_args(argv)
    try:
        write_references(Path(args.out) if args.out else reference_dir(), args.blocks or None)
    except InputError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
