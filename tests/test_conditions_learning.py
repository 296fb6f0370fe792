"""The committed conditions study (docs/results/conditions_learning): its files regenerate from its JSON, its DC facts
from ngspice (to 1e-6 relative: the same operating points), and a row's first two epochs from the loop (exactly: the
training is deterministic)."""

import json

import pytest

from _mnist import mnist_dir
from cosim.circuit_training import conditions_learning as cl
from cosim.paths import conditions_learning_path


@pytest.fixture(scope="module")
def table():
    path = conditions_learning_path()
    assert path is not None, "the conditions study is committed (docs/results/conditions_learning)"
    return json.loads(path.read_text())


def test_the_committed_files_are_what_the_json_gives(table):
    directory = conditions_learning_path().parent
    for name, text in cl.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert table["leaves_out"] == list(cl.LEAVES_OUT)
    assert [tuple(c) for c in table["conditions"]] == list(cl.CONDITIONS) and table["trims"] == list(cl.TRIMS)


def test_every_design_condition_and_trims_has_one_row(table):
    keys = [(d, t, c, trims, False) for d in cl.DESIGNS for t, c in cl.CONDITIONS for trims in cl.TRIMS]
    keys += [("replica", t, c, trims, True) for t, c in cl.CONDITIONS for trims in cl.TRIMS[1:]]
    for design, temp_C, corner, trims, noisy in keys:
        row = cl.row_of(table, design, temp_C, corner, trims, noisy)
        if row.get("refused"):  # a calibration the block's trim ranges cannot give: named, not trained
            assert row["test_accuracy"] is None and "outside the allowed range" in row["refused"]
            continue
        seen = row["test_accuracy_noisy_read"] if noisy else row["test_accuracy"]
        assert row["points_below_ideal"] == pytest.approx(100 * (table["ideal_test_accuracy"] - seen), abs=1e-9)
        assert row["test_accuracy_per_epoch"][-1] == row["test_accuracy"]
        assert (row["gains"] is None) == (row["trims"] != cl.TRIMS[2])
        assert (row["offsets"] is None) == (row["trims"] == cl.TRIMS[0])
    n = len(cl.CONDITIONS) - 1
    assert len(table["rows"]) == len(cl.DESIGNS) * (1 + n * len(cl.TRIMS)) + 1 + n * (len(cl.TRIMS) - 1)


def test_the_summary_names_the_conditions_each_design_fails(table):
    line = cl.summary_line(table)
    assert line in (conditions_learning_path().parent / "conditions_learning.md").read_text()
    both = cl.TRIMS[2]
    n_noisy = len(cl.within_target(table, "replica", both, True))
    assert f"and {n_noisy} of {len(cl.CONDITIONS)} with gains and offsets" in line
    assert cl.summary_line(None).startswith("no committed conditions study")


@pytest.mark.parametrize("design", cl.DESIGNS)
def test_the_dc_facts_at_0C_are_what_ngspice_gives(table, shared_engine, design):
    committed = next(f for f in table["dc_facts"] if (f["design"], f["temp_C"], f["corner"]) == (design, 0.0, "TT"))
    nominal = next(f for f in table["dc_facts"] if (f["design"], f["temp_C"], f["corner"]) == (design, 27.0, "TT"))
    fresh = cl.dc_facts(shared_engine, table["designs"][design]["values"], 0.0, "TT", nominal)
    assert set(fresh) == set(committed) - {"design", "temp_C", "corner"}
    for key, value in fresh.items():
        assert value == pytest.approx(committed[key], rel=1e-6), key


@pytest.mark.parametrize("trims, noisy", [(cl.TRIMS[1], False), (cl.TRIMS[2], True)])
def test_a_rows_first_epochs_train_again_to_the_same_accuracies(table, tmp_path, monkeypatch, trims, noisy):
    """The replica design at 0 C calibrated there (offsets; gains and offsets through the read noise): extracted with
    the row's trims and gains and trained again for two epochs."""
    from dataclasses import replace

    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.cosimulation.behavioural import ExtractionSpec, load_or_extract
    from cosim.devices.synapse import get_preset
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    row = cl.row_of(table, "replica", 0.0, "TT", trims, noisy)
    values = {**table["designs"]["replica"]["values"], **row["write_gains"], **row["offset_trims"]}
    model, _ = load_or_extract(ExtractionSpec(w_max=table["w_max"], neuron="current_opfree", pulse="0.5ns", temp_C=0.0,
                                              feedback_overrides=tuple(sorted(values.items()))))
    data = load_dataset(mnist_dir())
    noise = cl.noisy_read(0.0) if noisy else None
    res = train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, replace(TrainConfig(), epochs=2),
                         HardwareSpec("again", model, get_preset("paper"), "0.5ns", noise), table["w_max"])
    assert [float(a) for a in res.test_accuracy] == row["test_accuracy_per_epoch"][:2]


def test_the_replica_designs_calibrated_monte_carlo_is_the_studys_design_and_yields(table):
    """docs/results/feedback_mc/opfree_feedback_steering_complementary_fast_replica_gated_calibrated: the study's
    replica design, 100 draws at 1 x Pelgrom, each instance calibrated: every draw meets the block's checks."""
    from cosim.paths import feedback_mc_path
    from cosim.sweep.analysis import mc_yield_line

    doc = json.loads(feedback_mc_path("opfree_feedback", "steering_complementary_fast_replica_gated_calibrated")
                     .read_text())
    assert doc["spec"]["fixed"] == {"n_inputs": 3.0, "tb_calibrate": 1.0,
                                    **{k: float(v) for k, v in table["designs"]["replica"]["values"].items()}}
    entry = doc["montecarlo"][0]
    assert doc["spec"]["montecarlo"]["samples"] == 100 and entry["failed"] == 0 and entry["yield"]["overall"] == 1.0
    assert 'the "1" of 1 - y^2 from a replica, gated steering input cells' in mc_yield_line(doc)
