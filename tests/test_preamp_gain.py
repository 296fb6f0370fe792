"""The pre-amplifier-gain study (docs/results/preamp_gain): its files regenerate from its JSON; its first step is the
node-levers study's yield point exactly; each step is the last with its levers; each wire row climbs the follower
ladder to the first try that meets, and its node per learning sample is its terms at the learning read; the last
step's bench and co-simulation, a wired try's co-simulation and the training's first epochs come out of ngspice and
the loop again; and the committed Monte-Carlo is of the last step's values."""

import json
from dataclasses import replace

import pytest

from _mnist import mnist_dir
from cosim.circuit_training import preamp_gain as pg
from cosim.paths import learning_read_path, node_levers_path, preamp_gain_path


@pytest.fixture(scope="module")
def table():
    path = preamp_gain_path()
    assert path is not None, "the pre-amplifier-gain study is committed (docs/results/preamp_gain)"
    return json.loads(path.read_text())


def test_the_committed_files_are_what_the_json_gives(table):
    directory = preamp_gain_path().parent
    for name, text in pg.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert [s["name"] for s in table["steps"]] == [name for name, _ in pg.STEPS]
    assert [s["overrides"] for s in table["steps"]] == [o for _, o in pg.STEPS]
    assert table["leaves_out"] == list(pg.LEAVES_OUT) and table["epochs"] == 200
    assert table["follower_ladder"] == [list(f) for f in pg.FOLLOWER_LADDER]


def test_the_first_step_is_the_node_levers_yield_point(table):
    point = json.loads(node_levers_path().read_text())["yield_point"]
    first = table["steps"][0]
    assert first["values"] == point["values"] and first["c_line_per_cell_F"] == point["c_line_per_cell_F"]
    for key in ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400"):
        assert first["cosim"][key] == pytest.approx(point["cosim"][key], rel=1e-9)
    assert first["node_feedback_J"] == pytest.approx(point["node_feedback_J"], rel=1e-9)
    assert first["node"]["total_J"] == pytest.approx(point["node"]["total_J"], rel=1e-9)


def test_each_step_is_the_last_with_its_levers_and_the_gain_shrinks_the_cells(table):
    for before, step in zip(table["steps"], table["steps"][1:]):
        for name, value in step["overrides"].items():
            assert step["values"][name] == value
        for name in ("w_st", "r_load_dw", "i_standby", "gilbert_bias_ratio"):  # the yield point's other levers kept
            assert step["values"][name] == before["values"][name]
    assert table["design_step"] == pg.DESIGN_STEP
    first, last = table["steps"][0], table["steps"][pg.DESIGN_STEP]
    # a larger k_steer: the cells' tails (full scale / k_steer) and their power shrink with it
    assert last["values"]["k_steer"] > 1.4 * first["values"]["k_steer"]
    assert last["power"]["cell_biased_W"] < 0.75 * first["power"]["cell_biased_W"]
    assert last["node_feedback_J"] < first["node_feedback_J"] - 0.4e-12
    for s in (first, last):
        assert s["bench_node_line"]["checks_pass"] and all(
            s["cosim"][f"cosim_i_write_nrmse_input_{k}"] <= table["nrmse_target"] for k in (300, 400))


def test_each_wire_row_climbs_the_ladder_to_the_first_that_meets(table):
    from cosim.circuit_training.steering_feedback import NODE_CELLS

    side = json.loads(learning_read_path().read_text())
    read_side_J = next(r for r in side["learning"] if r["key"] == pg.LEARNING_KEY)["read_side"]["read_side_J"]
    assert table["learning_read_side"]["read_side_J"] == read_side_J
    steps = {s["name"]: s for s in table["steps"]}
    for w in table["wires"]:
        step = steps[w["step"]]
        assert w["c_dw_line_F"] == pytest.approx(step["c_dw_line_F"] + NODE_CELLS * w["wire_F_per_cell"], rel=1e-12)
        tries = w["tries"]
        assert [[t["current"], t["width"]] for t in tries] == table["follower_ladder"][:len(tries)]
        assert not any(t["meets"] for t in tries[:-1])
        assert w["chosen"] == (len(tries) - 1 if tries[-1]["meets"] else None)
        base = tries[0]["followers"] if w["wire_F_per_cell"] else step["values"]
        for t in tries:
            scale = t["current"] / tries[0]["current"]
            assert t["followers"]["i_dw_buf"] == pytest.approx(base["i_dw_buf"] * scale, rel=1e-9)
            assert t["followers"]["w_buf"] == pytest.approx(base["w_buf"] * t["width"] / tries[0]["width"], rel=1e-9)
            terms = t["node_learning"]["terms"]
            assert terms["read_side_J"] == read_side_J and terms["feedback_J"] == t["node_feedback_J"]
            assert t["node_learning"]["total_J"] == pytest.approx(sum(terms.values()), rel=1e-12)
        if not w["wire_F_per_cell"]:  # no wire: the first try is the step itself
            assert tries[0]["cosim"] == step["cosim"] and tries[0]["values"] == step["values"]
    # the heavier the line, the more the followers draw
    for name in {w["step"] for w in table["wires"]}:
        rows = sorted((w for w in table["wires"] if w["step"] == name and w["chosen"] is not None),
                      key=lambda w: w["wire_F_per_cell"])
        currents = [pg.chosen(w)["followers"]["i_dw_buf"] for w in rows]
        assert currents == sorted(currents)


def test_the_designs_bench_and_cosimulation_come_again(table, shared_engine):
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.input_nrmse import cosimulated, cumulative_steps
    from cosim.circuit_training.node_levers import T_SAMPLE_S
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    last = table["steps"][table["design_step"]]
    loaded = {**last["values"], "c_dw_line": last["c_dw_line_F"]}
    assert sg._bench(shared_engine, loaded) == pytest.approx(last["bench_node_line"], rel=1e-6)
    assert sg.power_split(shared_engine, last["values"]) == pytest.approx(last["power"], rel=1e-6)
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=T_SAMPLE_S, inputs=COSIM_INPUTS,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist_dir())
    row = pg.wire_row(table, last["name"], min(w["wire_F_per_cell"] for w in table["wires"] if w["wire_F_per_cell"]))
    wired = pg.chosen(row)
    for values, line, committed in ((last["values"], last["c_dw_line_F"], last["cosim"]),
                                    (wired["values"], row["c_dw_line_F"], wired["cosim"])):
        c = cosimulated(shared_engine, cumulative_steps()[-1], {**values, "c_dw_line": line}, stream, T_SAMPLE_S)
        for key in ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400"):
            assert c[key] == pytest.approx(committed[key], rel=1e-6)


def test_the_training_reproduces_its_first_epochs(table, shared_engine, tmp_path, monkeypatch):
    from cosim.circuit_training import learning_read as lr
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.label_calibration import read_at
    from cosim.circuit_training.node_levers import calibrated_model
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs, TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    training = table["training"]
    assert training["step"] == table["steps"][table["design_step"]]["name"] and training["learning"] == pg.LEARNING_KEY
    model = calibrated_model(shared_engine, table["steps"][table["design_step"]]["values"], table["w_max"])[0]
    read, side = read_at(noisy_read(27.0), 1e-3 * float(pg.LEARNING_KEY.split()[0]), table["w_max"])
    assert side == pytest.approx(training["read_side"], rel=1e-12)
    data = load_dataset(mnist_dir())
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    res = lr.trained(model, data, inputs, replace(TrainConfig(), epochs=2), read, table["w_max"], {})
    assert res["test_accuracy_per_epoch"] == training["seeds"][0]["test_accuracy_per_epoch"][:2]


def test_the_monte_carlo_runs_are_of_the_design_and_the_last_step(table):
    from cosim.paths import feedback_mc_path

    for variant, step in ((pg.MC_VARIANT, pg.DESIGN_STEP), (pg.MIRRORS_MC_VARIANT, -1)):
        path = feedback_mc_path("opfree_feedback", variant)
        assert path is not None, f"the calibrated Monte-Carlo {variant} is committed"
        summary = json.loads(path.read_text())
        fixed, values = summary["spec"]["fixed"], table["steps"][step]["values"]
        assert {k: fixed[k] for k in values} == pytest.approx(values, rel=1e-12)
        assert fixed["tb_calibrate"] == 1 and fixed["n_inputs"] == 3
        assert summary["spec"]["montecarlo"]["samples"] == 100 and summary["montecarlo"][0]["failed"] == 0
        assert len((path.parent / "results.csv").read_text().splitlines()) == 101
    assert f"calibrated yield {100 * pg.mc_run()['yield']['overall']:.0f} %" in pg.summary_line(table)
    # what the study's table claims: the yield falls as k_steer rises, however it is raised
    rows = pg.yield_against_k_steer(table)
    assert [r[2] for r in rows] == sorted(r[2] for r in rows) and len(rows) == 4
    assert [r[3] for r in rows] == sorted((r[3] for r in rows), reverse=True)
    assert rows[0][3] >= 0.9 > rows[-1][3]


def test_the_summary_sentence_is_in_the_files_and_the_report(table):
    line = pg.summary_line(table)
    assert line in (preamp_gain_path().parent / "preamp_gain.md").read_text()
    assert "fF" in line and "pJ" in line and "seeds" in line
    assert pg.summary_line(None).startswith("no committed pre-amplifier-gain study")
    from cosim.commands.demo import _committed_preamp_gain

    assert _committed_preamp_gain() == "Committed, not rerun: " + line


def test_the_reports_row_of_the_last_step_is_the_committed_study(table):
    """The fast-path table's row of the last step: its co-simulation, its node's feedback, its training and its
    calibrated Monte-Carlo's yield as committed, its cells counted from the rendered netlist."""
    from cosim.commands.demo import _preamp_gain_row

    last, tr = table["steps"][table["design_step"]], table["training"]
    row = _preamp_gain_row()
    assert "docs/results/preamp_gain" in row[0] and "no wire on the dw line" in row[1]
    assert f"{last['cosim']['cosim_i_write_nrmse_input_300']:.3f}" in row[2]
    assert f"{last['node_feedback_J']:.3g} J" in row[4]
    assert row[5].endswith("+ 12 per input")
    worst = min(s["inference"]["40 mV"]["accuracy"] for s in tr["seeds"])
    assert f"{100 * worst:.2f}" in row[6] and "yield" in row[7]


def test_the_conditions_energy_is_the_design_calibrated_there_and_the_hottest_comes_again(table, shared_engine):
    """Each condition's node is its calibrated feedback, the learning read there and the yield point's other terms;
    at 27 C, TT the calibration re-solves what the tuning solved; the hottest condition, calibrated and simulated
    again, gives the same k_steer and feedback energy."""
    from cosim.circuit_training.node_budget import committed_study
    from cosim.paths import standby_gating_path

    design, point = table["steps"][pg.DESIGN_STEP], table["steps"][0]
    for row in table["conditions"]:
        assert "refused" not in row
        terms = row["node"]["terms"]
        assert terms["feedback_J"] == row["feedback_J"] and terms["read_side_J"] == row["read_side_J"]
        assert terms["neuron_J"] == point["node"]["terms"]["neuron_J"]
        assert row["node"]["total_J"] == pytest.approx(sum(terms.values()), rel=1e-12)
    nominal = next(r for r in table["conditions"] if (r["temp_C"], r["corner"]) == (27.0, "TT"))
    assert nominal["k_steer"] == pytest.approx(design["values"]["k_steer"], rel=1e-2)
    assert nominal["feedback_J"] == pytest.approx(design["node_feedback_J"], rel=1e-2)
    hot = max(table["conditions"], key=lambda r: r["temp_C"])
    counts = committed_study(standby_gating_path, "standby-gating study")["counts"]["golden"]
    again = pg.condition_energy(shared_engine, design["values"], table["w_max"], counts,
                                table["training"]["read_side"]["v_source_V"], lambda msg: None,
                                conditions=((hot["temp_C"], hot["corner"]),))[0]
    assert again["k_steer"] == pytest.approx(hot["k_steer"], rel=1e-6)
    assert again["feedback_J"] == pytest.approx(hot["feedback_J"], rel=1e-6)
    assert again["read_side_J"] == pytest.approx(hot["read_side_J"], rel=1e-9)
