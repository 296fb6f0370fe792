"""Row gating's switches, measured (cosim.circuit_training.row_switches, docs/results/row_switches/): the
committed table against ngspice and the data, and the conclusion the docs draw from it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from circuits.device import PAPER
from cosim.circuit_training import row_switches as rs
from cosim.paths import golden_path, row_switches_path
from _committed import assert_files_are


def _committed():
    return json.loads(row_switches_path().read_text())


def test_the_measured_switch_is_what_ngspice_gives_now(shared_engine):
    table = _committed()
    fresh = rs.measure(shared_engine)
    for key, value in table["measured"].items():
        assert fresh[key] == pytest.approx(value, rel=1e-6), key
    # PTM 65 nm at 0.6 V of gate drive: a few hundred ohm um at the 0 V column; cut off on a row at 0.3 V
    assert 200 < fresh["r_on_w_column_side_ohm_um"] < 600
    assert fresh["r_on_w_row_side_ohm_um"] > 50 * fresh["r_on_w_column_side_ohm_um"]
    assert 0.5e-15 < fresh["gate_charge_C_per_um"] < 3e-15  # about 1 fF per um over the 1.2 V swing
    assert fresh["energy_per_cycle_J_per_um"] == pytest.approx(fresh["gate_charge_C_per_um"] * 1.2, rel=1e-12)
    # a floating row: each of its 10 columns still sees (K - 1)/K of its cell through the others' virtual grounds
    assert fresh["floating_row_share_seen"] == pytest.approx(0.9, rel=1e-6)


def test_toggles_and_the_switch_energy_formula():
    x = np.zeros((3, 784))
    x[0, :5] = 0.5
    x[1, 2:9] = 1.0  # rows 0,1 off; 5,6,7,8 on: 6 toggles
    x[2, 2:9] = 0.2  # no change
    assert rs.toggles_per_sample(x) == pytest.approx(3.0)
    with pytest.raises(ValueError, match="two samples"):
        rs.toggles_per_sample(x[:1])
    measured = {"r_on_w_column_side_ohm_um": 400.0, "energy_per_cycle_J_per_um": 1.5e-15}
    rows = rs.switch_rows(measured, 150.0)
    for row, frac in zip(rows, rs.R_ON_FRACTIONS):
        assert row["r_on_ohm"] == pytest.approx(frac / PAPER.C_max_S, rel=1e-12)
        assert row["width_um"] == pytest.approx(400.0 / row["r_on_ohm"], rel=1e-12)
        assert row["energy_per_node_sample_J"] == pytest.approx(150.0 * 1.5e-15 * row["width_um"], rel=1e-12)


def test_the_committed_table_and_the_conclusion_the_docs_draw():
    """Even a switch that takes 10 % of the largest cell costs more per node and sample than the cheapest gated
    read that learned (4.0 pJ): row gating's read side costs at least their sum (docs/read_path.md)."""
    table = _committed()
    where = row_switches_path().parent
    assert_files_are(where, rs.files(table))
    stream = json.loads(golden_path().read_text())
    assert table["data"]["golden"]["toggles_per_sample"] == pytest.approx(
        rs.toggles_per_sample(np.asarray(stream["x_pixels"], float)), rel=1e-12)
    read = table["meta"]["cheapest_gated_read"]["read_energy_J"]
    assert read == pytest.approx(4.0e-12, rel=0.01)
    for name in ("golden", "train"):
        cheapest = min(r["energy_per_node_sample_J"] for r in table["data"][name]["rows"])
        assert cheapest > read
    assert "Leaves out:" in (where / "row_switches.md").read_text()


def test_a_bad_out_is_refused(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert rs.main(["--out", str(blocker / "sub")]) == 2
    assert capsys.readouterr().err.startswith("row_switches: error: out:") and blocker.read_text() == "x"
