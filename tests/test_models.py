"""The project's PTM 65 nm transcription equals the published card; Ion matches CHECK.md."""

import re

import numpy as np
import pytest

from circuits.netlist import DC
from circuits.model_cards import models_dir

ASSIGNMENT = re.compile(r"(\w+)\s*=\s*([^\s]+)")


def parse_card(text: str) -> dict[str, dict[str, str]]:
    """{model type ('nmos'/'pmos'): {parameter: value text}} of a SPICE model card."""
    models: dict[str, dict[str, str]] = {}
    current = None
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.lower().startswith(".model"):
            fields = stripped.split()
            current = models.setdefault(fields[2].lower(), {})
            current.update({k.lower(): v for k, v in ASSIGNMENT.findall(" ".join(fields[3:]))})
        elif stripped.startswith("+") and current is not None:
            current.update({k.lower(): v for k, v in ASSIGNMENT.findall(stripped[1:])})
        elif stripped and not stripped.startswith("*"):
            current = None
    return models


def test_transcription_equals_published_card(shared_dir):
    published = parse_card((shared_dir / "reference/ptm65/65nm_bulk.pm").read_text())
    ours = parse_card((models_dir() / "ptm65nm_bulk.lib").read_text())
    assert set(published) == set(ours) == {"nmos", "pmos"}
    for kind in ("nmos", "pmos"):
        assert len(published[kind]) == 214  # 213 parameters plus level
        assert set(ours[kind]) == set(published[kind]), kind
        for name, value in published[kind].items():
            assert float(ours[kind][name]) == float(value), f"{kind} {name}: {ours[kind][name]} != {value}"


def test_transcription_cites_its_source():
    head = (models_dir() / "ptm65nm_bulk.lib").read_text()[:2000]
    assert "Zhao" in head and "Cao" in head and "2006" in head and "Arizona State" in head


# CHECK.md (shared/reference/ptm65): W = 60 nm, L = 80 nm at |Vgs| = |Vds| = 1.1 V.
ION_CHECK_A = {"ptm65n": 48.6e-6, "ptm65p": 15.7e-6}


@pytest.mark.parametrize("model, sign", [("ptm65n", 1.0), ("ptm65p", -1.0)])
def test_ion_matches_check_md(shared_engine, model, sign):
    from circuits.render import model_include

    circuit = (f"* Ion of {model} W=60n L=80n\n.include {model_include()}\n"
               f"vd d 0 {sign * 1.1}\nvg g 0 0\nm1 d g 0 0 {model} w=60n l=80n\n")
    result = shared_engine.run(circuit, [DC("vg", 0.0, sign * 1.1, sign * 0.01)])
    ion = abs(result["i(vd)"][-1])
    assert np.isclose(result["sweep"][-1], sign * 1.1)
    assert ion == pytest.approx(ION_CHECK_A[model], rel=0.005)
