"""Test helper: a committed study's JSON and where it lies."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path


def committed_study(path_fn, where: str) -> tuple[Path, dict]:
    """(its path, its table) of the committed study ``path_fn()`` (a cosim.paths function) finds; ``where`` names it in
    the failure when it is not committed."""
    path = path_fn()
    assert path is not None, f"{where} is committed"
    return path, json.loads(path.read_text())


def assert_files_are(where: Path, files: dict[str, str]) -> None:
    """Each committed file in ``where`` is exactly the text a study's ``files(table)`` writes for its table."""
    for name, text in files.items():
        assert (where / name).read_text() == text, name


def wire_tries() -> dict[float, dict]:
    """The committed wire-and-neuron study's 1 fF tries' values by follower factor: what the condition trims'
    candidates and the swing-hold points are built from."""
    from cosim.circuit_training.condition_trims import WIRE_F_PER_CELL
    from cosim.circuit_training.wire_neuron import wire_row
    from cosim.paths import wire_neuron_path

    _, wire = committed_study(wire_neuron_path, "the wire-and-neuron study")
    return {t["factor"]: t["values"] for t in wire_row(wire, WIRE_F_PER_CELL)["tries"]}


def csv_rows(text: str) -> list[dict]:
    """A sweep results.csv's rows, keyed by column name without its unit ("bias_max_error_pct_fs [%]")."""
    reader = csv.reader(io.StringIO(text))
    names = [h.split(" [")[0] for h in next(reader)]
    return [dict(zip(names, row)) for row in reader]


def assert_yield_follows_from_draws(mc: dict, misses: list[dict], text: str, samples: int) -> None:
    """A calibrated Monte-Carlo's yield (its mc_summary "montecarlo" entry ``mc``) and its failing draws (``misses``:
    trim_yield.draw_misses') are what its draws (``text``: its results.csv) give against the block's checks."""
    import pytest

    from cosim.circuit_training.studies import block_checks

    limits = block_checks()
    draws = csv_rows(text)
    assert len(draws) == samples
    failing = []
    for d in draws:
        missed = [m for m, lim in limits.items() if not d[m] or float(d[m]) > lim["max"]]
        if missed or d["status"] != "ok":
            failing.append((int(d["sample"]), missed if d["status"] == "ok" else [d["status"]]))
    assert [(m["sample"], m["misses"]) for m in misses] == failing
    assert mc["yield"]["overall"] == pytest.approx(1 - len(failing) / samples, abs=1e-12)
    for metric, spec in mc["yield"]["per_metric"].items():
        ok = sum(1 for d in draws if d[metric] and float(d[metric]) <= limits[metric]["max"])
        assert spec["yield"] == pytest.approx(ok / samples, abs=1e-12), metric
