"""The condition-trims study (docs/results/condition_trims): its files regenerate from its JSON; the point at 27 C, TT
is the wire-and-neuron study's chosen 1 fF try, powered up (the "1" solved and the gains again with it); the search
runs exactly where the point misses, over every candidate of each bias tail code it reaches, co-simulated cheapest
first up to the first that meets, which is the pick (trained at three seeds); each node is its terms; one pick's
calibration, bench, co-simulation and training's first epochs come out of ngspice and the loop again at its
condition."""

import dataclasses
import json

import pytest

from _committed import wire_tries
from _mnist import mnist_dir
from cosim.circuit_training import condition_trims as ct
from cosim.paths import condition_trims_path, wire_neuron_path

WRITES = ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400")


@pytest.fixture(scope="module")
def table():
    path = condition_trims_path()
    assert path is not None, "the condition-trims study is committed (docs/results/condition_trims)"
    return json.loads(path.read_text())


def _searched(table):
    return [r for r in table["conditions"] if "candidates" in r]


def test_the_committed_files_are_what_the_json_gives(table):
    from cosim.circuit_training.conditions_learning import CONDITIONS

    directory = condition_trims_path().parent
    for name, text in ct.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert table["leaves_out"] == list(ct.LEAVES_OUT) and table["epochs"] == 200
    assert [(r["temp_C"], r["corner"]) for r in table["conditions"]] == [tuple(c) for c in CONDITIONS]
    assert table["search_factors"] == list(ct.SEARCH_FACTORS)
    assert table["swing_codes"] == [list(c) for c in ct.SWING_CODES]
    assert table["bias_tail_codes"] == list(ct.BIAS_TAIL_CODES) and ct.BIAS_TAIL_CODES[0] == 1.0
    assert table["seeds"] == list(ct.CONDITION_SEEDS) and table["pick_seeds"] == list(ct.PICK_SEEDS)
    for r in table["conditions"]:
        if "as_chosen" in r:
            assert [s["seed"] for s in r["as_chosen"]["trainings"]] == list(ct.CONDITION_SEEDS)


def test_the_swing_code_scales_the_dw_loads_and_the_preamplifiers_tail():
    from circuits.registry import get_block

    schema = get_block("opfree_feedback").schema
    v = ct.swung({"input_stage": 1, "r_load_dw": 12e3}, (1.4, 1.5))
    assert v["r_load_dw"] == pytest.approx(16.8e3, rel=1e-12)
    assert v["i_pre"] == pytest.approx(1.5 * schema["i_pre"].default, rel=1e-12)
    same = {"input_stage": 1, "r_load_dw": 12e3, "i_pre": 40e-6}
    assert ct.swung(same, (1.0, 1.0)) == same
    tail = ct.swung(same, (1.0, 1.0), 2.5)
    assert tail == {**same, "i_gm_bias": pytest.approx(2.5 * schema["i_gm_bias"].default, rel=1e-12)}


def test_the_pick_is_the_first_measured_candidate_that_meets():
    def cand(measured, nrmse=True, checks=True):
        return {"measured": measured, "meets": {"nrmse": nrmse, "checks": checks}}

    assert ct.band_pick([cand(False), cand(True, nrmse=False), cand(True, checks=False), cand(True), cand(True)]) == 3
    assert ct.band_pick([cand(True, nrmse=False), cand(False)]) is None
    ideal, points = 0.8889, 3.0
    assert ct.learns({"inference": {"40 mV": {"accuracy": 0.8590}}}, ideal, points)
    assert not ct.learns({"inference": {"40 mV": {"accuracy": 0.8588}}}, ideal, points)


def test_at_27_c_tt_the_point_is_the_wire_studys_chosen_try_powered_up(table, shared_engine):
    from cosim.circuit_training.conditions_learning import calibrated_spec
    from cosim.circuit_training.learning_read import CONDITION_TRIMS
    from cosim.circuit_training.wire_neuron import chosen, wire_row

    wire = json.loads(wire_neuron_path().read_text())
    row = wire_row(wire, ct.WIRE_F_PER_CELL)
    pick = chosen(row)
    assert table["chosen_factor"] == pick["factor"] == ct.SEARCH_FACTORS[0]
    assert table["c_dw_line_F"] == row["c_dw_line_F"]
    nominal = table["conditions"][0]["as_chosen"]
    assert (table["conditions"][0]["temp_C"], table["conditions"][0]["corner"]) == (27.0, "TT")
    # before the "1": the gains and offsets solved at 27 C, TT are those it was tuned with, so the same circuit
    spec, record = calibrated_spec(shared_engine, pick["values"], table["w_max"], 27.0, "TT", CONDITION_TRIMS)
    before = dict(spec.feedback_overrides)
    assert float(before["k_steer"]) == pytest.approx(pick["values"]["k_steer"], rel=1e-6)
    # powered up: the "1" is solved and the gains again with it, which is what the committed point is
    values, clamped, _ = ct.calibrated_at(shared_engine, pick["values"], table["w_max"], 27.0, "TT")
    assert clamped == nominal["gains_clamped"] and "k_one" in values
    assert values == pytest.approx(nominal["values"], rel=1e-9)
    # the rest of the circuit is the chosen try's: all but what the calibrations solve (the gains, the offsets, the "1")
    solved = {*(record["gains"] or {}), *(record["offsets"] or {}), "k_one"}
    assert {"k_steer", "i_trim_steer"} <= solved
    for key, value in pick["values"].items():
        if key not in solved:
            assert nominal["values"][key] == pytest.approx(value, rel=1e-12), key


def test_each_node_and_what_it_meets_follow_from_its_numbers(table):
    from cosim.circuit_training.node_levers import meets

    for r in table["conditions"]:
        if "refused" in r:
            continue
        runs = [r["as_chosen"]] + [c for c in r.get("candidates", []) if c.get("measured")]
        for run in runs:
            terms = run["node"]["terms"]
            assert terms["read_side_J"] == r["read_side"]["read_side_J"]
            assert terms["feedback_J"] == run["node_feedback_J"]
            assert terms["vg_output_branch_J"] == pytest.approx(
                table["largest_neuron_current_A"] * run["cosim"]["neuron_supply_span_V"] * table["t_sample_s"],
                rel=1e-12)
            assert run["node"]["total_J"] == pytest.approx(sum(terms.values()), rel=1e-12)
            m = run["meets"]
            assert m["nrmse"] == meets(run) and m["checks"] == run["bench_node_line"]["checks_pass"]
            assert m["energy"] == (run["node"]["total_J"] <= table["target_J"])
            assert m["all"] == (m["nrmse"] and m["checks"] and m["energy"])


def test_the_search_runs_where_the_point_misses_and_picks_the_first_that_meets(table):
    assert _searched(table), "some condition misses: the search ran"
    for r in table["conditions"]:
        if "refused" in r:
            continue
        a = r["as_chosen"]
        assert ("candidates" in r) == (not a["meets"]["all"] or bool(a["gains_clamped"]))
        if "candidates" not in r:
            continue
        cands = r["candidates"]
        # the bias tail codes in order, each with every candidate, cheapest first; the next only where none before
        # meets
        tails = sorted({c["bias_tail"] for c in cands})
        assert tails == list(ct.BIAS_TAIL_CODES[:len(tails)])
        for tail in tails:
            tier = [c for c in cands if c["bias_tail"] == tail]
            assert sorted((c["factor"], tuple(c["code"])) for c in tier) == sorted(
                (f, c) for f in ct.SEARCH_FACTORS for c in ct.SWING_CODES)
            estimates = [c["node_estimate_J"] for c in tier]
            assert estimates == sorted(estimates)
        assert [c["bias_tail"] for c in cands] == sorted(c["bias_tail"] for c in cands)
        if r["pick"] is not None:
            assert cands[r["pick"]]["bias_tail"] == tails[-1]
        else:
            assert tails == list(ct.BIAS_TAIL_CODES)
        neuron = a["node"]["terms"]["neuron_J"] + a["node"]["terms"]["vg_output_branch_J"]
        for c in cands:
            assert c["node_estimate_J"] == pytest.approx(c["feedback_J"] + r["read_side"]["read_side_J"] + neuron,
                                                         rel=1e-12)
            assert c["k_steer"] == c["values"]["k_steer"]
            if c["gains_clamped"]:
                assert not c.get("measured")
        assert r["pick"] == ct.band_pick(cands)
        measured = [i for i, c in enumerate(cands) if c.get("measured")]
        eligible = [i for i, c in enumerate(cands) if not c["gains_clamped"]]
        # co-simulated in order, each eligible one until the pick (all of them when none serves)
        assert measured == (eligible if r["pick"] is None else [i for i in eligible if i <= r["pick"]])
        # only the pick is trained, at the pick seeds
        assert [i for i, c in enumerate(cands) if "trainings" in c] == ([] if r["pick"] is None else [r["pick"]])
        if r["pick"] is not None:
            assert [s["seed"] for s in cands[r["pick"]]["trainings"]] == list(ct.PICK_SEEDS)


def test_the_candidates_are_the_wire_studys_tries_with_the_swing_codes(table):
    from circuits.registry import get_block

    tries = wire_tries()
    block = get_block("opfree_feedback")
    for r in _searched(table):
        for c in r["candidates"]:
            base = block.resolve(tries[c["factor"]])
            assert c["values"]["r_load_dw"] == pytest.approx(base["r_load_dw"] * c["code"][0], rel=1e-12)
            assert c["values"]["i_pre"] == pytest.approx(base["i_pre"] * c["code"][1], rel=1e-12)
            assert block.resolve(c["values"])["i_gm_bias"] == pytest.approx(base["i_gm_bias"] * c["bias_tail"],
                                                                            rel=1e-12)
            for name in ("i_dw_buf", "w_buf", "w_buf_sink"):
                assert c["values"][name] == pytest.approx(tries[c["factor"]][name], rel=1e-12)


def _a_pick(table):
    rows = [r for r in _searched(table) if r["pick"] is not None]
    assert rows, "some condition has a pick"
    return rows[0], ct.picked(rows[0])


def test_a_pick_comes_again_at_its_condition(table, shared_engine):
    from circuits.conditions import Conditions
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.input_nrmse import cosimulated
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.circuit_training.wire_neuron import neuron_point
    from cosim.cosimulation import harness
    from cosim.engines.conditions import AtConditions

    row, pick = _a_pick(table)
    tries = wire_tries()
    values, clamped, _ = ct.calibrated_at(shared_engine, ct.swung(tries[pick["factor"]], tuple(pick["code"]),
                                                                  pick["bias_tail"]),
                                          table["w_max"], row["temp_C"], row["corner"])
    assert clamped == pick["gains_clamped"] == [] and values == pytest.approx(pick["values"], rel=1e-9)
    at = AtConditions(shared_engine, Conditions(temp_C=row["temp_C"], corner=row["corner"]), mosfet_free_as_is=True)
    loaded = {**pick["values"], "c_dw_line": table["c_dw_line_F"]}
    assert sg._bench(at, loaded) == pytest.approx(pick["bench_node_line"], rel=1e-6)
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=table["t_sample_s"], inputs=COSIM_INPUTS,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist_dir())
    c = cosimulated(at, neuron_point(), loaded, stream, table["t_sample_s"])
    for key in WRITES:
        assert c[key] == pytest.approx(pick["cosim"][key], rel=1e-6)


def test_a_picks_training_reproduces_its_first_epochs(table, shared_engine, tmp_path, monkeypatch):
    from cosim.circuit_training import learning_read as lr
    from cosim.circuit_training.learning_read import CONDITION_TRIMS
    from cosim.circuit_training.node_levers import calibrated_model
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs, TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    row, pick = _a_pick(table)
    tries = wire_tries()
    # node_levers' power-up path, not the study's own (calibrated_at, then labelled_model): the two agree
    values = ct.swung(tries[pick["factor"]], tuple(pick["code"]), pick["bias_tail"])
    model = calibrated_model(shared_engine, values, table["w_max"], row["temp_C"], row["corner"], CONDITION_TRIMS)[0]
    assert table["learning_v_source_V"] == ct.LEARNING_V_SOURCE_V
    (read, _), _ = ct.reads_at(row["temp_C"], table["w_max"])  # the study's reads at the pick's temperature
    data = load_dataset(mnist_dir())
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    res = lr.trained(model, data, inputs, dataclasses.replace(TrainConfig(), epochs=2), read, table["w_max"], {})
    assert res["test_accuracy_per_epoch"] == pick["trainings"][0]["test_accuracy_per_epoch"][:2]


def test_the_summary_sentence_is_in_the_files_and_the_report(table):
    line = ct.summary_line(table)
    assert line in (condition_trims_path().parent / "condition_trims.md").read_text()
    assert "27 C, TT" in line and "pJ" in line
    assert ct.summary_line(None).startswith("no committed condition-trims study")
    from cosim.commands.demo import _committed_condition_trims

    assert _committed_condition_trims() == "Committed, not rerun: " + line
