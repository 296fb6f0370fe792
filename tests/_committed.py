"""Test helper: a committed study's JSON and where it lies."""

from __future__ import annotations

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
