"""Every energy term of one output node and sample (cosim.circuit_training.node_budget, docs/results/node_budget/):
the committed table against the committed studies it is composed from, and the conclusion the docs draw."""

from __future__ import annotations

import json

import pytest

from cosim.circuit_training import node_budget as nb
from cosim.paths import energy_levers_path, node_budget_path
from _committed import assert_files_are


def _committed():
    return json.loads(node_budget_path().read_text())


def test_the_committed_table_is_the_committed_studies_composed():
    table = _committed()
    assert table == json.loads(json.dumps(nb.node_budget()))
    where = node_budget_path().parent
    assert_files_are(where, nb.files(table))
    for p in table["points"]:
        assert p["total_J"] == pytest.approx(sum(t["energy_J"] for t in p["terms"].values()), rel=1e-12)
        assert all(t["source"] for t in p["terms"].values())
    assert "Leaves out:" in (where / "node_budget.md").read_text()


def test_the_feedback_term_is_the_design_the_results_were_measured_with():
    levers = json.loads(energy_levers_path().read_text())
    one, half = nb.feedback_term(levers, 1e-9), nb.feedback_term(levers, 0.5e-9)
    assert one["as_designed_J"] == levers["rows"][0]["energy_per_node_sample_J"]
    assert half["as_designed_J"] == pytest.approx(one["as_designed_J"] / 2, rel=1e-12)  # static power
    assert one["levers_J"] < one["as_designed_J"] and "fan-out 6" in one["levers_point"]
    assert half["levers_J"] is None  # no lever point's bias write meets 0.10 at 0.5 ns
    with pytest.raises(Exception, match="t_sample_s"):
        nb.feedback_term(levers, 2e-9)


def test_the_input_writes_floor_is_eqs_13_14_at_full_scale_across_the_supplies():
    from circuits.hardware import HardwareModel
    from circuits.device import W_MAX_GOLDEN

    i_fs = abs(float(HardwareModel(W_MAX_GOLDEN).i_write_A(0.1, "0.5ns")))  # dw_max = 0.05 x 2 x 1
    assert 1.5e-6 < i_fs < 1.8e-6
    assert nb.write_stage_floor_J(1e-9, 1.2) == pytest.approx(784 * i_fs * 1.2 * 1e-9, rel=1e-12)
    table = _committed()
    floor = table["meta"]["write_stage_floor_J"]["5e-10"]
    assert floor < 1e-12 < 5e-12  # the writes alone leave room under the target
    as_designed = min(p["terms"]["feedback"]["energy_J"] for p in table["points"])
    assert as_designed > 100 * floor


def test_the_conclusion_the_feedback_keeps_every_point_over_5_pj():
    """Every operating point is over the 5 pJ target. Where the read only has to let the loop learn, everything but
    the feedback fits in 5 pJ (a one-transistor front end, no gating); where the write must meet NRMSE 0.10 on the
    realistic read, the read side alone is over 10x the target."""
    table = _committed()
    for p in table["points"]:
        assert p["total_J"] > 5e-12 and p["over_target"] > 10
        assert p["terms"]["feedback"]["energy_J"] > p["without_feedback_J"] or p["point"].startswith("i_write")
    learn = [p for p in table["points"] if p["point"].startswith("learning noise")]
    assert min(p["without_feedback_J"] for p in learn) < 5e-12
    for p in (p for p in table["points"] if p["point"].startswith("i_write")):
        assert p["without_feedback_J"] > 10 * 5e-12


def test_the_report_quotes_it_and_a_bad_out_is_refused(tmp_path, capsys):
    from cosim.commands.demo import _committed_node_budget

    line = _committed_node_budget()
    assert line.startswith("Committed, not rerun: All terms per output node and sample")
    assert "of which the feedback as designed is" in line and "Leaves out:" in line
    assert nb.summary_line(None).startswith("no committed node budget")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert nb.main(["--out", str(blocker / "sub")]) == 2
    assert capsys.readouterr().err.startswith("node_budget: error: out:") and blocker.read_text() == "x"


def test_the_cheapest_point_was_trained_at_its_read_and_learns_within_three_points():
    """The committed 200-epoch training (learning_point_train.json, the command in the table's meta) reads at the
    budget's cheapest point: V_source and e_n of the front-end floor's ungated "to learn" row at 0.5 ns."""
    from cosim.paths import front_end_floor_path

    train = nb.learning_point_training()
    rn = train["hardware"]["read_noise"]
    floor = json.loads(front_end_floor_path().read_text())
    row = next(r for r in floor["rows"] if r["data"] == "golden" and r["architecture"] == "current_sum"
               and r["resistance_factor"] == 1.0 and r["target"] == "to learn" and r["t_sample_s"] == 0.5e-9)
    assert rn["v_source_V"] == pytest.approx(row["v_source_V"], rel=1e-3)
    assert rn["front_end_e_n_V_per_rtHz"] == pytest.approx(row["e_n_V_per_rtHz"], rel=1e-3)
    assert rn["front_end"] == "ideal_virtual_ground" and not rn["row_gating"] and rn["t_sample_s"] == 0.5e-9
    assert rn["sigma_z_at_zero_weights"] == pytest.approx(row["sigma_z"], rel=0.01)
    ideal = train["hardware"]["ideal_test_accuracy"][-1]
    assert len(train["test_accuracy"]) == 200
    assert ideal - train["test_accuracy"][-1] < 0.03 and ideal - rn["test_accuracy_noisy_read"] < 0.03
    point = next(p for p in _committed()["points"] if p["point"].startswith("learning noise")
                 and p["t_sample_s"] == 0.5e-9)
    assert point["evidence"].startswith("trained at this read") and point["without_feedback_J"] < 5e-12
    assert nb.training_words(None, 0.06, 7e-10, 0.5e-9).endswith("not trained at this point")


def test_the_steering_cells_column_is_the_steering_study_composed():
    """The last column: the feedback with steering input cells (docs/results/steering_feedback) in place of the
    design the results were measured with; several times below each total, and still above the 5 pJ target."""
    from cosim.paths import steering_feedback_path

    steering = json.loads(steering_feedback_path().read_text())
    for p in _committed()["points"]:
        term = nb.steering_term(steering, p["t_sample_s"])
        assert p["with_steering_J"] == pytest.approx(p["without_feedback_J"] + term["energy_J"], rel=1e-12)
        assert 5e-12 < p["with_steering_J"] < p["total_J"] / 3
    assert "with steering input cells (input_stage 1), at least 13.1 pJ" in nb.summary_line(_committed())


def test_the_gated_steering_column_is_the_gating_study_composed():
    """The last column: the gated steering cells with the followers' bias diode scaled (docs/results/standby_gating),
    below the ungated column at every point, and still above the 5 pJ target."""
    from cosim.paths import standby_gating_path

    gating = json.loads(standby_gating_path().read_text())
    for p in _committed()["points"]:
        point = next(g for g in gating["points"] if g["t_sample_s"] == p["t_sample_s"])
        energy = point["with_bias_ratio"]["node_energy_J"]["golden"]["mean"]
        assert p["with_gated_steering_J"] == pytest.approx(p["without_feedback_J"] + energy, rel=1e-12)
        assert 5e-12 < p["with_gated_steering_J"] < p["with_steering_J"]
        assert "bias diode at 1/8" in p["gated_steering_point"]
    assert "gated by look-ahead, at least 7.89 pJ" in nb.summary_line(_committed())
