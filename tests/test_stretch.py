"""The stretch study (docs/results/stretch): its files regenerate from its JSON; its first step is the node-levers
study's yield point at 0.5 ns (its values, bench and power exactly, its feedback energy halved); each step is the last
with its levers, its shared trims the block's calibration; each node is its terms; the equivalent read keeps sigma_z
at every weight; the best step's bench, co-simulation and stage budget, and the training's first epochs, come out of
ngspice and the loop again."""

import dataclasses
import json
import math

import numpy as np
import pytest

from _mnist import mnist_dir
from cosim.circuit_training import stretch as st
from cosim.paths import learning_read_path, node_levers_path, stretch_path

WRITES = ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400")


@pytest.fixture(scope="module")
def table():
    path = stretch_path()
    assert path is not None, "the stretch study is committed (docs/results/stretch)"
    return json.loads(path.read_text())


def test_the_committed_files_are_what_the_json_gives(table):
    directory = stretch_path().parent
    for name, text in st.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert [s["name"] for s in table["steps"]] == [name for name, _ in st.STEPS]
    assert table["leaves_out"] == list(st.LEAVES_OUT) and table["epochs"] == 200
    assert table["t_sample_s"] == st.T_SAMPLE_S == 0.5e-9


def test_the_first_step_is_the_yield_point_at_half_the_sample_time(table):
    point = json.loads(node_levers_path().read_text())["yield_point"]
    first = table["steps"][0]
    assert first["values"] == point["values"] and first["calibration"] is None
    assert table["c_dw_line_F"] == point["c_dw_line_F"]
    # the same circuit: its bench and power as committed; its static power for half the time
    assert first["bench_node_line"] == pytest.approx(point["bench_node_line"], rel=1e-9)
    assert first["power"] == pytest.approx(point["power"], rel=1e-9)
    assert first["node_feedback_J"] == pytest.approx(point["node_feedback_J"] / 2, rel=1e-9)
    assert first["neuron_gain"] == 16.0


def test_each_step_is_the_last_with_its_levers(table):
    points = {name: step for name, step in st.STEPS}
    yield_values = table["steps"][0]["values"]
    for before, step in zip(table["steps"], table["steps"][1:]):
        levers = points[step["name"]]
        for name, value in levers.get("feedback", {}).items():
            assert step["values"][name] == value
        if "followers" in levers:
            current, width = levers["followers"]
            assert step["values"]["i_dw_buf"] == pytest.approx(yield_values["i_dw_buf"] * current, rel=1e-12)
            assert step["values"]["w_buf"] == pytest.approx(yield_values["w_buf"] * width, rel=1e-12)
        assert step["neuron_gain"] == levers.get("neuron_gain", before["neuron_gain"])
        assert step["neuron"] == {**before["neuron"], **levers.get("neuron", {})}
        for name, value in before["feedback"].items():  # the levers so far are kept
            assert step["values"][name] == value
        if "feedback" in levers or "followers" in levers:
            # re-tuned, its shared trims the block's calibration at nominal devices
            trims = step["calibration"]["shared_trims"]
            assert {k: step["values"][k] for k in trims} == trims
            assert step["calibration"]["residual_max_pct_fs"] < 5.0
        else:
            assert step["values"] == before["values"] and step["calibration"] is None


def test_each_node_is_its_terms_at_half_the_sample_time(table):
    side = table["read_side"]
    for step in table["steps"]:
        terms = step["node"]["terms"]
        assert terms["feedback_J"] == step["node_feedback_J"] and terms["read_side_J"] == side["read_side_J"]
        assert terms["neuron_J"] == step["cosim"]["cosim_neuron_energy_per_sample_J"]
        assert terms["vg_output_branch_J"] == pytest.approx(
            step["largest_neuron_current_A"] * step["cosim"]["neuron_supply_span_V"] * st.T_SAMPLE_S, rel=1e-12)
        assert step["node"]["total_J"] == pytest.approx(sum(terms.values()), rel=1e-12)
    assert table["best_step"] == st.best_step(table)


def test_the_equivalent_read_keeps_sigma_z_at_every_weight_and_costs_less(table):
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.training.reference import SparseInputs

    learning = json.loads(learning_read_path().read_text())
    row = next(r for r in learning["learning"] if r["key"] == st.LEARNING_KEY)
    base = dataclasses.replace(noisy_read(27.0), v_source_V=row["v_source_V"])
    half = st.equivalent_read(noisy_read(27.0), row["v_source_V"])
    assert half.t_sample_s == 0.5e-9 and half.v_source_V == pytest.approx(row["v_source_V"] * math.sqrt(2), rel=1e-12)
    rng = np.random.default_rng(3)
    weights = rng.uniform(-table["w_max"], table["w_max"], (785, 10))
    x = SparseInputs.from_dense((rng.random((8, 784)) > 0.7).astype(float))
    np.testing.assert_allclose(half.sigma_z_per_sample(weights, x, table["w_max"])[0],
                               base.sigma_z_per_sample(weights, x, table["w_max"])[0], rtol=1e-12)
    assert table["read_side"]["sigma_z_at_zero_weights"] == pytest.approx(
        row["read_side"]["sigma_z_at_zero_weights"], rel=1e-12)
    assert table["read_side"]["read_side_J"] < row["read_side"]["read_side_J"]


def test_the_best_steps_bench_cosimulation_and_stage_budget_come_again(table, shared_engine):
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS, cosim_config
    from cosim.circuit_training.front_end_floor import realistic_read
    from cosim.circuit_training.input_nrmse import cosimulated
    from cosim.circuit_training.path_budget import budget_of
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    best = table["steps"][table["best_step"]]
    loaded = {**best["values"], "c_dw_line": table["c_dw_line_F"]}
    assert sg._bench(shared_engine, loaded) == pytest.approx(best["bench_node_line"], rel=1e-6)
    assert sg.power_split(shared_engine, best["values"]) == pytest.approx(best["power"], rel=1e-6)
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=COSIM_INPUTS,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist_dir())
    point = {"neuron_gain": best["neuron_gain"], "neuron": best["neuron"]}
    c = cosimulated(shared_engine, point, loaded, stream, st.T_SAMPLE_S)
    for key in WRITES:
        assert c[key] == pytest.approx(best["cosim"][key], rel=1e-6)
    config = dataclasses.replace(cosim_config(loaded, COSIM_INPUTS, st.T_SAMPLE_S, realistic_read(best["neuron_gain"]),
                                              best["neuron"]), probe_stages=True)
    budget = budget_of(shared_engine, config, mnist_dir())
    for got, committed in zip(budget["stages"], best["stage_budget"]["stages"]):
        assert got["name"] == committed["name"]
        assert got["lateness"] == pytest.approx(committed["lateness"], rel=1e-6, abs=1e-9)


def test_the_training_reproduces_its_first_epochs(table, shared_engine, tmp_path, monkeypatch):
    from cosim.circuit_training import learning_read as lr
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.node_levers import calibrated_model
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs, TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    training = table["training"]
    assert training["step"] == table["steps"][table["best_step"]]["name"]
    model = calibrated_model(shared_engine, table["steps"][table["best_step"]]["values"], table["w_max"])[0]
    read = dataclasses.replace(noisy_read(27.0), v_source_V=training["learning_v_source_V"], t_sample_s=0.5e-9)
    data = load_dataset(mnist_dir())
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    res = lr.trained(model, data, inputs, dataclasses.replace(TrainConfig(), epochs=2), read, table["w_max"], {})
    assert res["test_accuracy_per_epoch"] == training["seeds"][0]["test_accuracy_per_epoch"][:2]


def test_the_summary_sentence_and_the_report_row(table):
    line = st.summary_line(table)
    assert line in (stretch_path().parent / "stretch.md").read_text()
    assert "0.5 ns per sample" in line and "pJ" in line and "seeds" in line
    assert st.summary_line(None).startswith("no committed stretch study")
    from cosim.commands.demo import _committed_stretch, _stretch_row

    assert _committed_stretch() == "Committed, not rerun: " + line
    best = table["steps"][table["best_step"]]
    row = _stretch_row()
    assert "docs/results/stretch" in row[0] and "0.5 ns per sample" in row[1]
    assert f"{best['cosim']['cosim_i_write_nrmse_input_300']:.3f}" in row[2]
    assert f"{best['node_feedback_J']:.3g} J" in row[4]
    met = st.worst_nrmse(best) <= table["nrmse_target"]
    assert row[7] == ("not run" if met else f"not run: it misses NRMSE {table['nrmse_target']:g}, so it is not a "
                                            "design point")
