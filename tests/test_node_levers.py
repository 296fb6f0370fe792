"""The node-levers study (docs/results/node_levers): its files regenerate from its JSON; its first step is the
committed 1 ns point (the conditions study's co-simulation, the label-calibration study's training, exactly); the last
step's branches and power, and the yield point's bench, co-simulation and first epochs come out of ngspice and the
loop again; the branches sum to the supplies; and the two Monte-Carlo runs say what the study claims of them."""

import json
from dataclasses import replace

import pytest

from _mnist import mnist_dir
from cosim.circuit_training import node_levers as nl
from cosim.paths import conditions_learning_path, label_calibration_path, node_levers_path


@pytest.fixture(scope="module")
def table():
    path = node_levers_path()
    assert path is not None, "the node-levers study is committed (docs/results/node_levers)"
    return json.loads(path.read_text())


def test_the_committed_files_are_what_the_json_gives(table):
    directory = node_levers_path().parent
    for name, text in nl.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert [s["name"] for s in table["steps"]] == [name for name, _ in nl.STEPS]
    assert [s["overrides"] for s in table["steps"]] == [o for _, o in nl.STEPS]
    assert table["leaves_out"] == list(nl.LEAVES_OUT) and table["epochs"] == 200


def test_each_step_is_the_last_with_its_levers_and_its_followers_scaled_with_the_line(table):
    first = table["steps"][0]
    for before, step in zip(table["steps"], table["steps"][1:]):
        for name, value in step["overrides"].items():
            assert step["values"][name] == value
        for name in nl.FOLLOWER_PARAMS:  # the same current density: current and widths in proportion to the line
            ratio = step["c_dw_line_F"] / first["c_dw_line_F"]
            assert step["values"][name] == pytest.approx(first["values"].get(name, nl._follower_defaults()[name])
                                                         * ratio, rel=1e-12)
        if not any(k in nl.CELL_DEVICE_PARAMS for k in step["overrides"]):
            assert step["c_line_per_cell_F"] == before["c_line_per_cell_F"]
    half = table["steps"][1]
    assert 0.4 < half["c_line_per_cell_F"] / first["c_line_per_cell_F"] < 0.6  # a pair half as wide, half the load


def test_the_first_step_is_the_committed_1ns_point(table):
    conditions = json.loads(conditions_learning_path().read_text())
    replica = conditions["designs"]["replica"]
    first = table["steps"][0]
    assert first["values"] == replica["values"]
    for key in ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400"):
        assert first["cosim"][key] == replica["nominal_cosim"][key]
    assert first["power"]["shared_W"] == pytest.approx(replica["nominal_cosim"]["shared_W"], rel=1e-9)
    # its training through the 40 mV read is the label-calibration study's row of the same read and calibrations
    sweep = json.loads(label_calibration_path().read_text())["v_sweep"]
    row = next(r for r in sweep if (r["v_source_V"], r["calibration"]) == (nl.LEARNING_V_SOURCE_V, "one and labels"))
    trained = next(t for t in table["trainings"] if t["step"] == first["name"])
    assert trained["test_accuracy_per_epoch"] == row["test_accuracy_per_epoch"]
    assert trained["test_accuracy_noisy_read"] == row["test_accuracy_noisy_read"]


def test_the_node_totals_add_their_terms_and_the_levers_meet_the_nrmse(table):
    for row in table["steps"] + table["wires"]:
        assert row["node"]["total_J"] == pytest.approx(sum(row["node"]["terms"].values()), rel=1e-12)
        assert row["node"]["terms"]["read_side_J"] == table["read_side"]["read_side_J"]
        assert row["node"]["terms"]["feedback_J"] == row["node_feedback_J"]
    for row in table["steps"] + [table["yield_point"]]:
        assert row["bench"]["checks_pass"] and row["bench_node_line"]["checks_pass"]
    last, point = table["steps"][-1], table["yield_point"]
    assert nl.meets(last) and last["node"]["total_J"] < 0.8 * table["steps"][0]["node"]["total_J"]
    assert nl.meets(point) and point["node"]["total_J"] < table["steps"][0]["node"]["total_J"]
    assert table["read_side"]["v_source_V"] == nl.LEARNING_V_SOURCE_V


def test_the_yield_point_is_the_last_step_with_its_lever_taken_back_and_meets_the_yield(table):
    """What the study claims of the two Monte-Carlo runs: the last step below issue 19's 90 %, the yield point at or
    above it, and the yield point within 3 points of the ideal through the learning read."""
    point = table["yield_point"]
    assert (point["name"], point["overrides"]) == (nl.YIELD_POINT[0], nl.YIELD_POINT[1])
    for name, value in point["overrides"].items():
        assert point["values"][name] == value
    assert nl.mc_run("last step")["yield"]["overall"] < nl.YIELD_TARGET
    assert nl.mc_run("yield point")["yield"]["overall"] >= nl.YIELD_TARGET
    assert nl.training_of(table, point)["points_below_ideal"] < 3.0
    from cosim.paths import feedback_mc_path

    for variant, row in (("last step", table["steps"][-1]), ("yield point", point)):
        summary = json.loads(feedback_mc_path("opfree_feedback", nl.MC_VARIANTS[variant]).read_text())
        fixed = summary["spec"]["fixed"]  # the run is of the study's own values
        assert {k: fixed[k] for k in row["values"]} == pytest.approx(row["values"], rel=1e-12)
        assert fixed["tb_calibrate"] == 1 and summary["spec"]["montecarlo"]["samples"] == 100


def test_the_summary_sentence_is_in_the_files_and_names_what_it_leaves_out(table):
    line = nl.summary_line(table)
    assert line in (node_levers_path().parent / "node_levers.md").read_text()
    assert "wire" in line and "pJ" in line
    assert nl.summary_line(None).startswith("no committed node-levers study")
    from cosim.commands.demo import _committed_node_levers

    assert _committed_node_levers() == "Committed, not rerun: " + line


def test_the_metered_circuit_puts_an_ammeter_on_every_supply_terminal():
    text = ("* t\n.subckt fb a b vdd vss\nm1 a b vss vss nch w=1u l=1u\nr1 vdd a 1k\nx_m_sq a b vdd vss sq\n"
            "i1 vdd vss dc 1u\n.ends fb\nv1 vdd 0 dc 1\n")
    out, elements = nl.metered_circuit(text, "fb")
    assert elements == ["m1", "r1", "x_m_sq", "i1"]
    assert "m1 a b vss_m1 vss_m1 nch w=1u l=1u" in out and "v_am_vss_m1 vss_m1 vss 0" in out
    assert "r1 vdd_r1 a 1k" in out and "v_am_vdd_r1 vdd vdd_r1 0" in out
    assert "x_m_sq a b vdd_x_m_sq vss_x_m_sq sq" in out
    assert "v1 vdd 0 dc 1" in out  # outside the subcircuit: untouched


def test_the_branches_sum_to_the_supplies_and_the_last_steps_are_what_ngspice_gives(table, shared_engine):
    from cosim.circuit_training import standby_gating as sg

    last = table["steps"][-1]
    fresh = nl.branch_power(shared_engine, last["values"])
    assert fresh["sum_W"] == pytest.approx(fresh["supplies_W"], rel=1e-9)
    committed = table["branches"]["last"]
    assert fresh["branches_W"] == pytest.approx(committed["branches_W"], rel=1e-6, abs=1e-15)
    assert fresh["supplies_W"] == pytest.approx(committed["supplies_W"], rel=1e-6)
    assert fresh["branches_W"][nl.OTHER_GROUP] == pytest.approx(0.0, abs=1e-12)
    assert sg.power_split(shared_engine, last["values"]) == pytest.approx(last["power"], rel=1e-6)


def test_the_yield_points_bench_and_cosimulation_come_again(table, shared_engine):
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.input_nrmse import cosimulated, cumulative_steps
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    point = table["yield_point"]
    loaded = {**point["values"], "c_dw_line": point["c_dw_line_F"]}
    assert sg._bench(shared_engine, loaded) == pytest.approx(point["bench_node_line"], rel=1e-6)
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=nl.T_SAMPLE_S, inputs=COSIM_INPUTS,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist_dir())
    c = cosimulated(shared_engine, cumulative_steps()[-1], loaded, stream, nl.T_SAMPLE_S)
    for key in ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400"):
        assert c[key] == pytest.approx(point["cosim"][key], rel=1e-6)


def test_the_yield_points_training_reproduces_its_first_epochs(table, shared_engine, tmp_path, monkeypatch):
    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.devices.synapse import get_preset
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    point = table["yield_point"]
    trained = nl.training_of(table, point)
    model, _, record = nl.calibrated_model(shared_engine, point["values"], table["w_max"])
    assert record["one"]["value"] == pytest.approx(trained["k_one"], rel=1e-6)
    noise, _ = nl.learning_read(table["w_max"])
    data = load_dataset(mnist_dir())
    res = train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, replace(TrainConfig(), epochs=2),
                         HardwareSpec("again", model, get_preset("paper"), "0.5ns", noise),
                         table["w_max"])
    assert [float(a) for a in res.test_accuracy] == trained["test_accuracy_per_epoch"][:2]


def test_the_reports_row_of_the_levered_point_is_the_committed_study(table):
    """The fast-path table's row of the yield point: its co-simulation, its node's feedback, its training and its
    calibrated Monte-Carlo's yield as committed, its cells counted from the rendered netlist."""
    from cosim.commands.demo import _node_levers_row
    from cosim.paths import feedback_mc_path

    assert feedback_mc_path("opfree_feedback", nl.MC_VARIANTS["yield point"]) is not None
    point = table["yield_point"]
    trained = nl.training_of(table, point)
    row = _node_levers_row()
    assert "node-levers study" in row[0] and "no wire on the dw line" in row[1]
    assert f"{point['cosim']['cosim_i_write_nrmse_input_300']:.3f}" in row[2]
    assert f"{point['node_feedback_J']:.3g} J" in row[4]
    assert row[5].endswith("+ 12 per input")
    assert f"{100 * trained['test_accuracy_noisy_read']:.2f} %" in row[6] and "yield" in row[7]
