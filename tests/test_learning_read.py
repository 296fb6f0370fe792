"""The learning-read study (docs/results/learning_read): its files regenerate from its JSON; its 40 mV seed-0 run is
the node-levers study's yield-point training exactly; its energies are the node-levers terms with the read side
re-bounded, and at the conditions the feedback as calibrated and simulated there; the design point follows its rule;
the design point's network and a condition's run and feedback come out of ngspice and the loop again, inference reads
included; and the hot steering loss is where the docs say (the Gilbert stages, not the line)."""

import json
from dataclasses import replace

import pytest

from _mnist import mnist_dir
from cosim.circuit_training import learning_read as lr
from cosim.paths import learning_read_path, node_levers_path


@pytest.fixture(scope="module")
def table():
    path = learning_read_path()
    assert path is not None, "the learning-read study is committed (docs/results/learning_read)"
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def levers():
    return json.loads(node_levers_path().read_text())


def test_the_committed_files_are_what_the_json_gives(table):
    directory = learning_read_path().parent
    for name, text in lr.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert [r["v_source_V"] for r in table["learning"]] == list(lr.LEARNING_V_SOURCES_V)
    assert [r["v_source_V"] for r in table["inference_reads"]] == list(lr.INFERENCE_V_SOURCES_V)
    assert all([s["seed"] for s in r["seeds"]] == list(range(lr.TRAIN_SEEDS)) for r in table["learning"])
    assert table["leaves_out"] == list(lr.LEAVES_OUT) and table["epochs"] == 200
    from cosim.circuit_training.conditions_learning import CONDITIONS

    assert [(r["temp_C"], r["corner"]) for r in table["conditions"]] == [tuple(c) for c in CONDITIONS]
    assert table["condition_inference"] == lr.condition_inference(table)
    for row in table["conditions"]:
        for run in row.get("runs", {}).values():
            assert list(run["inference"]) == table["condition_inference"]


def test_the_40mV_seed_0_run_is_the_node_levers_yield_point_training(table, levers):
    from cosim.circuit_training.node_levers import LEARNING_V_SOURCE_V, training_of

    committed = training_of(levers, levers["yield_point"])
    row = next(r for r in table["learning"] if r["v_source_V"] == LEARNING_V_SOURCE_V)
    run = row["seeds"][0]
    for key in ("test_accuracy", "test_accuracy_noisy_read", "sigma_z_last_epoch"):
        assert run[key] == committed[key], key
    assert row["read_side"] == levers["read_side"]
    assert row["node"]["total_J"] == pytest.approx(levers["yield_point"]["node"]["total_J"], rel=1e-12)
    assert run["test_accuracy_per_epoch"] == committed["test_accuracy_per_epoch"]
    assert table["wire"] == lr.wire_J(levers) and len(table["wire"]) == 2


def test_the_energies_are_the_yield_points_terms_with_the_read_side_rebounded(table, levers):
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.label_calibration import read_side

    terms = levers["yield_point"]["node"]["terms"]
    for row in table["learning"] + table["inference_reads"]:
        read = replace(noisy_read(27.0), v_source_V=row["v_source_V"])
        assert row["read_side"] == pytest.approx(read_side(read, table["w_max"]), rel=1e-12)
        node = row["node"]
        assert node["terms"]["read_side_J"] == row["read_side"]["read_side_J"]
        assert node["total_J"] == pytest.approx(sum(node["terms"].values()), rel=1e-12)
        assert node["terms"]["neuron_J"] == terms["neuron_J"]
    for row in table["learning"]:
        assert row["node"]["terms"]["feedback_J"] == terms["feedback_J"]
    for row in table["inference_reads"]:
        assert "feedback_J" not in row["node"]["terms"]  # classifying writes nothing (LEAVES_OUT says what if left on)
    # a quieter read costs more: sigma_z goes as 1 / V_source, the bound falls with sigma_z
    rows = sorted(table["learning"], key=lambda r: r["v_source_V"])
    assert all(a["node"]["total_J"] < b["node"]["total_J"] for a, b in zip(rows, rows[1:]))
    assert all(a["read_side"]["sigma_z_at_zero_weights"] * a["v_source_V"] == pytest.approx(
        b["read_side"]["sigma_z_at_zero_weights"] * b["v_source_V"], rel=1e-9) for a, b in zip(rows, rows[1:]))


def test_the_conditions_node_is_their_feedback_with_the_design_points_read(table, levers):
    """At each condition the node per learning sample is the feedback as calibrated and simulated there with the
    design point's learning read there; at 27 C, TT it is the node-levers yield point's (the gain calibration there
    re-solves what the tuning solved)."""
    design = table["design_point"]
    for row in (r for r in table["conditions"] if "runs" in r):
        terms = row["node"]["terms"]
        assert terms["feedback_J"] == row["feedback_J"]
        assert row["node"]["total_J"] == pytest.approx(sum(terms.values()), rel=1e-12)
        assert terms["neuron_J"] == levers["yield_point"]["node"]["terms"]["neuron_J"]
        base, learn = row["runs"][lr.v_key(table["nodes_learning_v_source_V"])], row["runs"][design["learning"]]
        # the same read at the condition, at the design point's V_source
        assert learn["sigma_z_at_zero_weights"] * learn["v_source_V"] == pytest.approx(
            base["sigma_z_at_zero_weights"] * base["v_source_V"], rel=1e-9)
    nominal = next(r for r in table["conditions"] if (r["temp_C"], r["corner"]) == (27.0, "TT"))
    assert nominal["feedback_J"] == pytest.approx(levers["yield_point"]["node_feedback_J"], rel=1e-3)
    assert nominal["k_steer"] == pytest.approx(levers["yield_point"]["values"]["k_steer"], rel=1e-3)
    design_row = next(r for r in table["learning"] if r["key"] == design["learning"])
    assert nominal["node"]["total_J"] == pytest.approx(design_row["node"]["total_J"], rel=1e-3)


def _synthetic(accuracies: dict) -> dict:
    """A table with learning reads {v: [per seed {inference key: accuracy}]} and inference reads 40 / 100 mV."""
    return {"ideal_test_accuracy": 0.9, "target_points": 3.0,
            "inference_reads": [{"key": lr.v_key(v), "v_source_V": v} for v in (0.1, 0.04)],
            "learning": [{"key": lr.v_key(v), "v_source_V": v,
                          "seeds": [{"inference": {k: {"accuracy": a} for k, a in s.items()}} for s in seeds]}
                         for v, seeds in accuracies.items()]}


def test_the_design_point_is_the_cheapest_learning_read_every_seed_serves():
    ok, near, off = 0.88, 0.871, 0.86  # 2, 2.9 and 4 points below 0.9
    t = _synthetic({0.04: [{"40 mV": ok, "100 mV": ok}] * 2,
                    0.02: [{"40 mV": off, "100 mV": near}, {"40 mV": ok, "100 mV": ok}],
                    0.01: [{"40 mV": off, "100 mV": ok}, {"40 mV": ok, "100 mV": off}]})
    # 10 mV: no one inference read serves both seeds; 20 mV: 100 mV serves both, 40 mV does not
    assert lr.design_point(t) == {"learning": "20 mV", "inference": "100 mV"}
    t = _synthetic({0.04: [{"40 mV": off, "100 mV": off}]})
    assert lr.design_point(t) is None
    t["design_point"], t["nodes_learning_v_source_V"] = None, 0.04
    assert lr.summary_line(t).startswith("No learning read")
    assert lr.summary_line(None).startswith("no committed learning-read study")


def test_the_design_point_meets_what_the_summary_says(table):
    design = lr.design_point(table)
    assert table["design_point"] == design and design is not None
    row = next(r for r in table["learning"] if r["key"] == design["learning"])
    for s in row["seeds"]:
        assert lr.within(s["inference"][design["inference"]]["accuracy"], table["ideal_test_accuracy"], 3.0)
    line = lr.summary_line(table)
    assert line in (learning_read_path().parent / "learning_read.md").read_text()
    assert f"{row['node']['total_J'] * 1e12:.2f} pJ per node and learning sample" in line
    assert "wire" in line and "one-transistor bound" in line
    from cosim.commands.demo import _committed_learning_read

    assert _committed_learning_read() == "Committed, not rerun: " + line


def test_the_conditions_are_classified_through_the_design_read_and_the_next_quieter():
    t = {"design_point": {"inference": "40 mV"},
         "inference_reads": [{"key": lr.v_key(v), "v_source_V": v} for v in (0.2, 0.04, 0.1, 0.06)]}
    assert lr.condition_inference(t) == ["40 mV", "60 mV"]
    t["design_point"]["inference"] = "200 mV"
    assert lr.condition_inference(t) == ["200 mV"]


def test_the_conditions_count_refusals_as_missed():
    t = {"ideal_test_accuracy": 0.9, "target_points": 3.0,
         "conditions": [{"runs": {"20 mV": {"test_accuracy_noisy_read": 0.88, "inference": {"40 mV": {"accuracy": 0.85}}}}},
                        {"refused": "i_trim_steer out of range"},
                        {"runs": {"20 mV": {"test_accuracy_noisy_read": 0.80, "inference": {"40 mV": {"accuracy": 0.88}}}}}]}
    assert lr.conditions_within(t, "20 mV", None) == (1, 3)
    assert lr.conditions_within(t, "20 mV", "40 mV") == (1, 3)


def test_the_design_points_network_and_a_condition_come_again(table, levers, shared_engine, tmp_path, monkeypatch):
    """The design point's seed-0 network trained again from a fresh calibration and extraction (200 epochs, about
    12 s), its inference reads included, exactly; and the worst condition's first epochs."""
    from cosim.circuit_training.conditions_learning import TRIMS, noisy_read
    from cosim.circuit_training.label_calibration import read_at
    from cosim.circuit_training.node_levers import calibrated_model
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs, TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    point, w_max = levers["yield_point"], table["w_max"]
    data = load_dataset(mnist_dir())
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))

    def model_at(temp_C, corner, trims):
        model, spec, _ = calibrated_model(shared_engine, point["values"], w_max, temp_C, corner, trims)
        return model, dict(spec.feedback_overrides)

    design = table["design_point"]
    row = next(r for r in table["learning"] if r["key"] == design["learning"])
    read, _ = read_at(noisy_read(27.0), row["v_source_V"], w_max)
    inference = {r["key"]: read_at(noisy_read(27.0), r["v_source_V"], w_max)[0] for r in table["inference_reads"]}
    again = lr.trained(model_at(27.0, "TT", TRIMS[0])[0], data, inputs, TrainConfig(), read, w_max, inference)
    assert again == row["seeds"][0]

    runs = [(c, k, r) for c in table["conditions"] for k, r in c.get("runs", {}).items()]
    cond, key, run = min(runs, key=lambda t: t[2]["test_accuracy"])
    cond_read, _ = read_at(noisy_read(cond["temp_C"]), run["v_source_V"], w_max)
    model, values = model_at(cond["temp_C"], cond["corner"], lr.CONDITION_TRIMS)
    short = lr.trained(model, data, inputs, replace(TrainConfig(), epochs=2), cond_read, w_max, {})
    assert short["test_accuracy_per_epoch"] == run["test_accuracy_per_epoch"][:2]
    # its feedback as calibrated there, simulated there
    from cosim.circuit_training.node_budget import committed_study
    from cosim.paths import standby_gating_path

    counts = committed_study(standby_gating_path, "standby-gating study")["counts"]["golden"]
    assert float(values["k_steer"]) == pytest.approx(cond["k_steer"], rel=1e-9)  # overrides are SPICE strings
    assert lr.feedback_at(shared_engine, values, cond["temp_C"], cond["corner"], counts) == pytest.approx(
        cond["feedback_J"], rel=1e-6)


def test_the_hot_steering_loss_is_in_the_gilbert_stages_not_the_line(levers, shared_engine):
    """What the docs say of k_steer off 27 C: with the yield point's values (27 C trims), from 0 to 85 C the dw cell's
    output per unit dw falls about 6x, because its "1 - y^2" port (from the squarer) and its own gain each fall about
    2.4x, while the pre-amplifier's gain (12 % less), the line's followers and a cell's current per line volt (19 % less)
    change far less."""
    from circuits.conditions import Conditions
    from circuits.netlist import Op
    from circuits.registry import get_block
    from cosim.characterize.feedback_writes import offset_circuit
    from cosim.engines.conditions import AtConditions

    v = get_block("opfree_feedback").resolve({**levers["yield_point"]["values"], "n_inputs": 1})
    nodes = ("xfb.ept", "xfb.en", "xfb.opt", "xfb.on", "dw", "dwn", "xfb.prep", "xfb.pren", "xfb.dwb", "xfb.dwbn")

    def at(temp_C):
        engine = AtConditions(shared_engine, Conditions(temp_C, "TT"))
        ops = {}
        for y in (-0.4, 0.4):  # Y = 0: dw = -y (1 - y^2), the same o port, opposite e
            op = engine.run(offset_circuit("opfree_feedback", v, (1.0,), y=y) + ".save all\n", [Op()])
            ops[y] = {n: float(op[f"v({n})"][0]) for n in nodes} | {"iw": float(op["i(vm1)"][0])}

        def diff(p, n):
            return (ops[0.4][p] - ops[0.4][n]) - (ops[-0.4][p] - ops[-0.4][n])

        e, dw = diff("xfb.ept", "xfb.en"), diff("dw", "dwn")
        o = ops[0.4]["xfb.opt"] - ops[0.4]["xfb.on"]
        pre, line = diff("xfb.prep", "xfb.pren"), diff("xfb.dwb", "xfb.dwbn")
        iw = ops[0.4]["iw"] - ops[-0.4]["iw"]
        return {"dw": dw, "o": o, "cell_gain": dw / (e * o), "pre": pre / dw, "line": line / pre, "g_cell": iw / line}

    cold, hot = at(0.0), at(85.0)
    assert 4.5 < cold["dw"] / hot["dw"] < 8.0
    assert 1.8 < cold["o"] / hot["o"] < 3.0 and 1.8 < cold["cell_gain"] / hot["cell_gain"] < 3.0
    for key in ("pre", "line", "g_cell"):
        assert 0.9 < cold[key] / hot[key] < 1.35, key
