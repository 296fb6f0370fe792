"""The committed study of the calibrations at saturation (docs/results/label_calibration): its files regenerate from its
JSON, its label levels and "1" from ngspice (to 1e-6 relative: the same sweeps and roots), a row's first two epochs
from the loop (exactly: the training is deterministic), and the ablation's hybrids replace only the part they name."""

import json
from dataclasses import replace

import numpy as np
import pytest

from _mnist import mnist_dir
from cosim.circuit_training import label_calibration as lc
from cosim.circuit_training.conditions_learning import CONDITIONS, TRIMS, noisy_read
from cosim.paths import label_calibration_path


@pytest.fixture(scope="module")
def table():
    path = label_calibration_path()
    assert path is not None, "the label-calibration study is committed (docs/results/label_calibration)"
    return json.loads(path.read_text())


def test_the_committed_files_are_what_the_json_gives(table):
    directory = label_calibration_path().parent
    for name, text in lc.files(table).items():
        assert (directory / name).read_text() == text, f"{name} is stale: regenerate ({table['regenerate']})"
    assert table["leaves_out"] == list(lc.LEAVES_OUT)
    assert [tuple(c) for c in table["conditions"]] == list(CONDITIONS) and table["trims"] == list(TRIMS)
    assert table["calibrations"] == list(lc.CALIBRATIONS) and table["epochs"] == 200


def test_every_condition_trims_and_calibration_has_a_row_noiseless_and_through_the_noise(table):
    for temp_C, corner in CONDITIONS:
        for trims in TRIMS[1:]:
            for calibration in lc.CALIBRATIONS:
                for noisy in (False, True):
                    row = lc.row_at(table, temp_C, corner, trims, calibration, noisy)
                    if row.get("refused"):  # the conditions study refuses the same calibration
                        assert "outside the allowed range" in row["refused"] and row["points_below_ideal"] is None
                        continue
                    seen = row["test_accuracy_noisy_read"] if noisy else row["test_accuracy"]
                    assert row["points_below_ideal"] == pytest.approx(100 * (table["ideal_test_accuracy"] - seen),
                                                                      abs=1e-9)
                    low, high = row["levels"]
                    assert -1.0 < low < -0.9 and 0.9 < high < 1.01
                    assert (row["k_one"] is None) == (not lc.CALIBRATIONS[calibration][0])


def test_the_summary_counts_the_conditions_within_the_target(table):
    without = lc.committed_without()
    line = lc.summary_line(table, without)
    assert line in (label_calibration_path().parent / "label_calibration.md").read_text()
    c = lc.counts(table, without)[(TRIMS[2], True)]
    assert f"at {c['one and labels']} of {len(CONDITIONS)} conditions with gains and offsets" in line
    assert c["one and labels"] > c["labels"] > c["without"]  # what the study shows
    assert lc.summary_line(None).startswith("no committed label-calibration study")


def test_the_ablation_names_the_saturated_y_minus_1_writes(table):
    """At SS and SF, the condition's Y = -1 tables at z < -4 replaced by 27 C's give back most of the loss, the rest
    of its tables replaced do not."""
    for corner in ("SS", "SF"):
        rows = {a["hybrid"]: a for a in table["ablation"] if a["corner"] == corner}
        as_is = rows["the condition's tables as extracted"]
        assert rows["Y = -1, z < -4 from 27 C"]["test_accuracy"] > as_is["test_accuracy"] + 0.015
        assert rows["Y = -1, z > 4 from 27 C"]["test_accuracy"] < as_is["test_accuracy"] + 0.005
        assert rows["Y = -1, z < -4 from 27 C"]["clipped_last_epoch"] < 0.5 * as_is["clipped_last_epoch"]


def test_the_wrong_side_write_has_the_wrong_sign_at_FS_until_the_one_is_set(table):
    fs = next(d for d in table["drift"] if (d["corner"], d["trims"]) == ("FS", TRIMS[2]))
    assert fs["as_calibrated"]["wrong_side_bias_pct_fs"] > 1.0 and fs["labels"]["wrong_side_bias_pct_fs"] > 1.0
    assert fs["one and labels"]["wrong_side_bias_pct_fs"] < 0.0


def test_a_hybrid_replaces_only_the_part_it_names():
    from cosim.cosimulation.behavioural import CircuitModel

    z = np.linspace(-30, 30, 61)
    base = CircuitModel(z=z, y=np.tanh(z / 2), i_bias_A=np.zeros((2, z.size)), x_levels=np.linspace(0, 1, 12),
                        i_input_A=np.zeros((2, z.size, 12)), coef_A=np.zeros((2, z.size, 3)), i_write_per_dw_A=1e-6,
                        eta_lambda_half=0.5)
    donor = replace(base, i_bias_A=np.ones((2, z.size)), coef_A=np.ones((2, z.size, 3)))
    h = lc.hybrid(base, donor, (0,), ("input",), "below")
    assert np.all(h.coef_A[0, z < -lc.SATURATED_Z] == 1) and np.all(h.coef_A[0, z >= -lc.SATURATED_Z] == 0)
    assert np.all(h.coef_A[1] == 0) and np.all(h.i_bias_A == 0) and np.all(base.coef_A == 0)


@pytest.fixture(scope="module")
def fs_spec(table, shared_engine):
    """FS, gains and offsets calibrated there, then the "1" and the label levels, as the study sets them."""
    from cosim.circuit_training.calibration import calibrate_at_saturation
    from cosim.circuit_training.conditions_learning import calibrated_spec

    spec, record = calibrated_spec(shared_engine, table["design"], table["w_max"], 27.0, "FS", TRIMS[2])
    return calibrate_at_saturation(spec, shared_engine, *lc.CALIBRATIONS["one and labels"], record)


def test_the_one_and_the_label_levels_at_FS_are_what_ngspice_gives(table, fs_spec):
    spec, record = fs_spec
    row = lc.row_at(table, 27.0, "FS", TRIMS[2], "one and labels", False)
    assert record["one"]["value"] == pytest.approx(row["k_one"], rel=1e-6)
    assert list(record["label_levels"]["levels"]) == pytest.approx(row["levels"], rel=1e-6)
    assert {k: float(v) for k, v in spec.feedback_overrides if k in row["write_gains"]} == pytest.approx(
        row["write_gains"], rel=1e-6)


@pytest.mark.parametrize("noisy", [False, True])
def test_a_rows_first_epochs_train_again_to_the_same_accuracies(table, tmp_path, monkeypatch, fs_spec, noisy):
    """FS with gains, offsets, the "1" and the labels calibrated there: extracted and trained again for two epochs
    (noiselessly and through the 1 ns learning read noise)."""
    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.cosimulation.behavioural import load_or_extract
    from cosim.devices.synapse import get_preset
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import TrainConfig

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    row = lc.row_at(table, 27.0, "FS", TRIMS[2], "one and labels", noisy)
    model, _ = load_or_extract(fs_spec[0])
    data = load_dataset(mnist_dir())
    res = train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, replace(TrainConfig(), epochs=2),
                         HardwareSpec("again", model, get_preset("paper"), "0.5ns",
                                      noisy_read(27.0) if noisy else None), table["w_max"])
    assert [float(a) for a in res.test_accuracy] == row["test_accuracy_per_epoch"][:2]


def test_the_noisier_reads_at_27C_have_one_run_per_calibration_and_the_read_sides_bound(table):
    assert [r["v_source_V"] for r in table["reads"]] == [table["read_noise"]["v_source_V"], *lc.V_SWEEP_V]
    for v in lc.V_SWEEP_V:
        for c in ("none", *lc.CALIBRATIONS):
            run = next(x for x in table["v_sweep"] if (x["v_source_V"], x["calibration"]) == (v, c))
            assert run["points_below_ideal"] == pytest.approx(
                100 * (table["ideal_test_accuracy"] - run["test_accuracy_noisy_read"]), abs=1e-9)
    for r in table["reads"]:
        fresh = lc.read_side(replace(noisy_read(27.0), v_source_V=r["v_source_V"]), table["w_max"])
        assert fresh == pytest.approx(r, rel=1e-12)
    sigmas = [r["sigma_z_at_zero_weights"] for r in table["reads"]]
    energies = [r["read_side_J"] for r in table["reads"]]
    assert sigmas == sorted(sigmas) and energies == sorted(energies, reverse=True)  # noisier reads cost less
    both = lc.noisiest_learned(table, lc.committed_without(), "one and labels")
    assert both is not None and f"up to sigma_z {both['sigma_z_at_zero_weights']:.3g}" in lc.summary_line(
        table, lc.committed_without())


def test_the_report_quotes_the_studys_sentence(table):
    from cosim.commands.demo import _committed_label_calibration

    assert _committed_label_calibration() == "Committed, not rerun: " + lc.summary_line(table, lc.committed_without())
