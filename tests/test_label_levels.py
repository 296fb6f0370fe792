"""The label driver's levels set at power-up where the write of a saturated neuron vanishes (``train --label-cal``,
``ExtractionSpec.label_levels``, cosim.circuit_training.calibration.solve_label_levels).

The current neuron saturates at about y = -0.98 / +1.00 (docs/results/label_calibration), so with the labels at -+1
the feedback keeps writing a correctly saturated output further out. Tolerances: with the levels solved, the bias
write at the saturation it was nulled at is below 0.01 % of full scale (the null of a linear sweep, interpolated;
measured 1e-5 %), against more than 0.2 % without (measured 0.37 % at SS); the y the solver reports is the extracted
y at that z within 1e-3.
"""

import json

import numpy as np
import pytest

from circuits.errors import InputError
from cosim.cosimulation.behavioural import ExtractionSpec, build_netlist, cache_key, extract
from _mnist import mnist_dir

W_MAX = 21.5415
REPLICA = (("complementary_tails", 1), ("i_dw_buf", 5e-4), ("i_standby", 1e-6), ("input_stage", 1),
           ("one_replica", 1), ("standby_gate", 1), ("w_st", 1e-6))


def _spec(**kw) -> ExtractionSpec:
    return ExtractionSpec(w_max=W_MAX, neuron="current_opfree", feedback_overrides=REPLICA, **kw)


@pytest.mark.parametrize("levels", [(-1.6, 1.0), (-1.0, 0.4), (-1.0,), (-1.0, 1.0, 0.0), [-1.0, 1.0], ("a", 1.0)])
def test_label_levels_outside_their_range_are_refused_naming_them(levels):
    with pytest.raises(InputError) as exc:
        _spec(label_levels=levels)
    assert exc.value.field == "label_levels"


def test_label_levels_reach_the_netlist_and_the_cache_key():
    nominal, moved = _spec(), _spec(label_levels=(-0.95, 0.97))
    assert _spec(label_levels=None) == nominal and cache_key(_spec(label_levels=None)) == cache_key(nominal)
    assert cache_key(moved) != cache_key(nominal)
    text = build_netlist(moved)[0]
    assert "vytgt_0 ytgt_0 0 dc -237.5m" in text and "vytgt_1 ytgt_1 0 dc 242.5m" in text  # 0.25 V per unit Y
    assert "vytgt_0 ytgt_0 0 dc -250m" in build_netlist(nominal)[0]


def _saturated_bias_write_pct_fs(model, z: float, t: int) -> float:
    k = model.i_write_per_dw_A
    T = model.kernel_tables()[2]
    return 100 * float(np.interp(z, model.z, model.i_bias_A[t])) / (k * float(np.max(np.abs(T[:, :, 0]))))


@pytest.fixture(scope="module")
def ss_design(shared_engine) -> dict:
    """The conditions study's replica design with its shared offsets solved at SS (train --offset-cal)."""
    from cosim.circuit_training.conditions_learning import TRIMS, calibrated
    from cosim.paths import committed_path

    table = json.loads(committed_path("docs", "results", "conditions_learning", "conditions_learning.json").read_text())
    return calibrated(shared_engine, table["designs"]["replica"]["values"], 27.0, "SS", TRIMS[1])[0]


def _ss_spec(design: dict, **kw) -> ExtractionSpec:
    return ExtractionSpec(w_max=W_MAX, neuron="current_opfree", corner="SS",
                          feedback_overrides=tuple(sorted(design.items())), **kw)


def test_the_levels_null_the_write_of_a_saturated_neuron(shared_engine, ss_design):
    from dataclasses import replace

    from cosim.circuit_training.calibration import SATURATE_Z, solve_label_levels

    spec = _ss_spec(ss_design)
    solved = solve_label_levels(spec, shared_engine)
    low, high = solved["levels"]
    assert -0.99 < low < -0.9 and 0.9 < high < 1.0  # inside the nominal labels: the neuron saturates short of them
    before, after = extract(spec, shared_engine), extract(replace(spec, label_levels=solved["levels"]), shared_engine)
    for t, z in ((0, -SATURATE_Z), (1, SATURATE_Z)):
        assert abs(_saturated_bias_write_pct_fs(after, z, t)) < 0.01
        assert float(np.interp(z, after.z, after.y)) == pytest.approx(solved["y_saturated"][t], abs=1e-3)
    assert _saturated_bias_write_pct_fs(before, -SATURATE_Z, 0) < -0.2  # the drift the levels take away


def test_a_level_with_no_null_in_its_range_is_refused(shared_engine):
    """Untrimmed at SS the bias write's offset is about 20 % FS, more than the labels cancel where 1 - y^2 is 0.04."""
    from cosim.circuit_training.calibration import solve_label_levels

    with pytest.raises(InputError) as exc:
        solve_label_levels(_spec(corner="SS"), shared_engine)
    assert exc.value.field == "label_levels" and "does not cross 0" in str(exc.value) and "--offset-cal" in str(exc.value)


def _train(tmp_path, *extra):
    from cosim.cli import main

    out = tmp_path / "out"
    code = main(["train", "--epochs", "1", "--n-train", "100", "--n-test", "100", "--w-max", str(W_MAX),
                 "--no-table", "--mnist", str(mnist_dir()), "--out", str(out), *extra])
    return code, out


OPFREE = ["--hardware", "circuits", "--neuron", "current_opfree"]


@pytest.mark.parametrize("extra, words", [
    ([], "software training simulates no circuit"),
    (["--hardware", "devices", "--neuron", "current_opfree"], "give --hardware circuits"),
    ([*OPFREE, "--chips", "2"], "without --chips"),
])
def test_train_refuses_label_cal_where_it_would_not_model_it(tmp_path, capsys, extra, words):
    code, out = _train(tmp_path, *extra, "--label-cal")
    err = capsys.readouterr().err
    assert code == 2 and words in err and "--label-cal" in err and not out.exists()


def test_train_sets_the_label_levels_at_its_corner_and_extracts_with_them(tmp_path, capsys, shared_engine,
                                                                        monkeypatch, ss_design):
    """After --offset-cal: the CLI solves the same offsets and levels as the fixture and the study."""
    from cosim.characterize.opfree_feedback import SHARED_OFFSET_TRIMS
    from cosim.circuit_training.calibration import solve_label_levels

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    given = {k: v for k, v in ss_design.items() if k not in SHARED_OFFSET_TRIMS[1]}
    code, out = _train(tmp_path, *OPFREE, *(a for k, v in sorted(given.items()) for a in ("--set-feedback", f"{k}={v!r}")),
                       "--corner", "SS", "--offset-cal", "--label-cal")
    assert code == 0
    assert "label levels at 27 C, SS" in capsys.readouterr().err
    hw = json.loads((out / "train.json").read_text())["hardware"]
    record = hw["label_levels"]
    expected = solve_label_levels(_ss_spec(ss_design), shared_engine)
    assert record["levels"] == pytest.approx(list(expected["levels"]), rel=1e-6)
    assert record["conditions"]["corner"] == "SS"
    spec = ExtractionSpec(w_max=W_MAX, neuron="current_opfree", corner="SS",  # the overrides as the CLI gave them
                          feedback_overrides=tuple(sorted(hw["feedback_overrides"].items())),
                          label_levels=tuple(record["levels"]))
    assert hw["circuit_model"]["key"] == cache_key(spec)  # what was extracted had them
