"""The wire-and-neuron study (docs/results/wire_neuron): its files regenerate from its JSON; each wire's followers go
down the descent from those scaled with the line and stop at the first miss, the cheapest that meets chosen; each
node is its terms; the chosen 1 fF try's bench and co-simulation and its training's first epochs come out of ngspice
and the loop again; its calibrated Monte-Carlo is of its values."""

import dataclasses
import json

import pytest

from _mnist import mnist_dir
from cosim.circuit_training import wire_neuron as wn
from cosim.paths import learning_read_path, node_levers_path, preamp_gain_path, wire_neuron_path

WRITES = ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400")


@pytest.fixture(scope="module")
def table():
    path = wire_neuron_path()
    assert path is not None, "the wire-and-neuron study is committed (docs/results/wire_neuron)"
    return json.loads(path.read_text())


def test_the_committed_files_are_what_the_json_gives(table):
    directory = wire_neuron_path().parent
    for name, text in wn.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert table["leaves_out"] == list(wn.LEAVES_OUT) and table["epochs"] == 200
    assert table["follower_descent"] == list(wn.FOLLOWER_DESCENT)
    assert [w["wire_F_per_cell"] for w in table["wires"]] == list(wn.WIRES_F_PER_CELL)
    assert table["neuron_gain"] == wn.NEURON_GAIN and table["neuron"] == wn.NEURON


def test_the_fast_neuron_keeps_the_yield_points_current_density():
    from cosim.circuit_training.input_nrmse import FAST_NEURON

    for name in ("i_bias", "w_in"):
        assert wn.NEURON[name] / FAST_NEURON[name] == pytest.approx(2.0, rel=1e-12)
    assert wn.NEURON["r_load"] * wn.NEURON["i_bias"] == pytest.approx(FAST_NEURON["r_load"] * FAST_NEURON["i_bias"])


def test_each_wire_descends_to_the_first_miss_and_chooses_the_cheapest_that_meets(table):
    from cosim.circuit_training.node_levers import meets
    from cosim.circuit_training.steering_feedback import NODE_CELLS

    point = json.loads(node_levers_path().read_text())["yield_point"]
    before = json.loads(preamp_gain_path().read_text())
    assert table["yield_point_wires"] == wn.yield_point_wires(before)
    assert [r["wire_F_per_cell"] for r in table["yield_point_wires"]] == list(wn.WIRES_F_PER_CELL)
    for w in table["wires"]:
        assert w["c_dw_line_F"] == pytest.approx(point["c_dw_line_F"] + NODE_CELLS * w["wire_F_per_cell"], rel=1e-12)
        tries = w["tries"]
        assert [t["factor"] for t in tries] == table["follower_descent"][:len(tries)]
        assert all(t["meets"] for t in tries[:-1])
        assert tries[-1]["meets"] == (len(tries) == len(table["follower_descent"]))
        for t in tries:
            assert t["meets"] == (meets(t) and t["bench_node_line"]["checks_pass"])
        # the first try is the followers scaled with the line: the pre-amplifier-gain study's first try there
        scaled = next(r for r in before["wires"] if r["step"] == before["steps"][0]["name"]
                      and r["wire_F_per_cell"] == w["wire_F_per_cell"])["tries"][0]["followers"]
        for t in tries:
            for name, value in t["followers"].items():
                assert value == pytest.approx(scaled[name] * t["factor"], rel=1e-9)
        pick = wn.chosen(w)
        assert w["chosen"] == (None if pick is None else tries.index(pick))
        if pick is not None:  # less current, less energy
            assert pick["node"]["total_J"] == min(t["node"]["total_J"] for t in tries if t["meets"])


def test_each_node_is_its_terms_at_the_learning_read(table):
    learning = json.loads(learning_read_path().read_text())
    side = next(r for r in learning["learning"] if r["key"] == wn.LEARNING_KEY)["read_side"]
    assert table["read_side"] == side
    for w in table["wires"]:
        for t in w["tries"]:
            terms = t["node"]["terms"]
            assert terms["feedback_J"] == t["node_feedback_J"] and terms["read_side_J"] == side["read_side_J"]
            assert terms["vg_output_branch_J"] == pytest.approx(
                table["largest_neuron_current_A"] * t["cosim"]["neuron_supply_span_V"] * table["t_sample_s"],
                rel=1e-12)
            assert t["node"]["total_J"] == pytest.approx(sum(terms.values()), rel=1e-12)


def test_the_chosen_1_ff_try_comes_again(table, shared_engine):
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.input_nrmse import cosimulated
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    row = wn.wire_row(table, wn.MC_WIRE_F_PER_CELL)
    pick = wn.chosen(row)
    assert pick is not None
    loaded = {**pick["values"], "c_dw_line": row["c_dw_line_F"]}
    assert sg._bench(shared_engine, loaded) == pytest.approx(pick["bench_node_line"], rel=1e-6)
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=table["t_sample_s"], inputs=COSIM_INPUTS,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist_dir())
    c = cosimulated(shared_engine, wn.neuron_point(), loaded, stream, table["t_sample_s"])
    for key in WRITES:
        assert c[key] == pytest.approx(pick["cosim"][key], rel=1e-6)


def test_the_training_reproduces_its_first_epochs(table, shared_engine, tmp_path, monkeypatch):
    from cosim.circuit_training import learning_read as lr
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.label_calibration import read_at
    from cosim.circuit_training.node_levers import calibrated_model
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs, TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    training = next(t for t in table["trainings"] if t["wire_F_per_cell"] == wn.MC_WIRE_F_PER_CELL)
    pick = wn.chosen(wn.wire_row(table, wn.MC_WIRE_F_PER_CELL))
    model = calibrated_model(shared_engine, pick["values"], table["w_max"])[0]
    read, _ = read_at(noisy_read(27.0), 1e-3 * float(wn.LEARNING_KEY.split()[0]), table["w_max"])
    data = load_dataset(mnist_dir())
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    res = lr.trained(model, data, inputs, dataclasses.replace(TrainConfig(), epochs=2), read, table["w_max"], {})
    assert res["test_accuracy_per_epoch"] == training["seeds"][0]["test_accuracy_per_epoch"][:2]


def test_the_monte_carlo_is_of_the_chosen_1_ff_try(table):
    from cosim.paths import feedback_mc_path

    path = feedback_mc_path("opfree_feedback", wn.MC_VARIANT)
    assert path is not None, f"the calibrated Monte-Carlo {wn.MC_VARIANT} is committed"
    summary = json.loads(path.read_text())
    fixed, values = summary["spec"]["fixed"], wn.chosen(wn.wire_row(table, wn.MC_WIRE_F_PER_CELL))["values"]
    assert {k: fixed[k] for k in values} == pytest.approx(values, rel=1e-12)
    assert fixed["tb_calibrate"] == 1 and fixed["n_inputs"] == 3
    assert summary["spec"]["montecarlo"]["samples"] == 100 and summary["montecarlo"][0]["failed"] == 0
    assert len((path.parent / "results.csv").read_text().splitlines()) == 101
    assert f"yield **{100 * wn.mc_run()['yield']['overall']:.0f} %**" in wn.summary_line(table)


def test_the_summary_sentence_is_in_the_files_and_the_report(table):
    line = wn.summary_line(table)
    assert line in (wire_neuron_path().parent / "wire_neuron.md").read_text()
    assert "fF" in line and "pJ" in line and "Monte-Carlo" in line
    assert wn.summary_line(None).startswith("no committed wire-and-neuron study")
    from cosim.commands.demo import _committed_wire_neuron

    assert _committed_wire_neuron() == "Committed, not rerun: " + line


def test_the_reports_row_is_the_chosen_1_ff_try(table):
    from cosim.commands.demo import _wire_neuron_row

    pick = wn.chosen(wn.wire_row(table, wn.MC_WIRE_F_PER_CELL))
    row = _wire_neuron_row()
    assert "docs/results/wire_neuron" in row[0] and "1 fF of wire per cell" in row[1]
    assert f"{pick['cosim']['cosim_i_write_nrmse_input_300']:.3f}" in row[2]
    assert f"{pick['node_feedback_J']:.3g} J" in row[4]
    assert "yield" in row[7] and "through 40 mV" in row[6]
