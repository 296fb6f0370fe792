"""The calibrations with the neuron in saturation (cosim.circuit_training.calibration): the label driver's levels set
where the write of a correctly saturated neuron vanishes (``train --label-cal``, ``ExtractionSpec.label_levels``,
solve_label_levels), and the replica "1" (k_one) where that of a wrongly saturated one does (``train --one-cal``,
solve_one), in their order (calibrate_at_saturation).

The current neuron saturates at about y = -0.98 / +1.00 (docs/results/label_calibration), so with the labels at -+1
the feedback keeps writing a correctly saturated output further out; at FS the replica's 1 - y^2 turns negative
before y saturates, and a wrong output is pushed further out. Tolerances: with the levels solved, the bias write at
the saturation it was nulled at is below 0.01 % of full scale (the null of a linear sweep, interpolated; measured
1e-5 %), against more than 0.2 % without (measured 0.37 % at SS); the y the solver reports is the extracted y at that
z within 1e-3; with k_one solved the wrong side's write is below 0.01 % FS (a refined root), against more than 1 %
of the wrong sign at k_one 0.9 (measured +2.4 % at FS).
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


def _offsets_at(engine, corner: str) -> tuple[dict, dict]:
    """The conditions study's replica design with its shared offsets solved at ``corner`` (train --offset-cal): the
    values and the record."""
    from cosim.circuit_training.conditions_learning import TRIMS, calibrated
    from cosim.paths import conditions_learning_path

    design = json.loads(conditions_learning_path().read_text())["designs"]["replica"]["values"]
    return calibrated(engine, design, 27.0, corner, TRIMS[1])


@pytest.fixture(scope="module")
def ss_design(shared_engine) -> dict:
    return _offsets_at(shared_engine, "SS")[0]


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
    assert exc.value.field == "label_levels"
    assert "does not cross 0" in str(exc.value) and "--offset-cal" in str(exc.value)


def _train(tmp_path, *extra):
    from cosim.cli import main

    out = tmp_path / "out"
    code = main(["train", "--epochs", "1", "--n-train", "100", "--n-test", "100", "--w-max", str(W_MAX),
                 "--no-table", "--mnist", str(mnist_dir()), "--out", str(out), *extra])
    return code, out


OPFREE = ["--hardware", "circuits", "--neuron", "current_opfree"]


def _set_feedback_but_offsets(values: dict) -> list[str]:
    """--set-feedback of a design's values but the shared offset trims (which --offset-cal solves)."""
    from cosim.characterize.opfree_feedback import SHARED_OFFSET_TRIMS

    given = {k: v for k, v in values.items() if k not in SHARED_OFFSET_TRIMS[1]}
    return [a for k, v in sorted(given.items()) for a in ("--set-feedback", f"{k}={v!r}")]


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
    from cosim.circuit_training.calibration import solve_label_levels

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    code, out = _train(tmp_path, *OPFREE, *_set_feedback_but_offsets(ss_design), "--corner", "SS", "--offset-cal",
                       "--label-cal")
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


@pytest.fixture(scope="module")
def fs_design(shared_engine) -> tuple[dict, dict]:
    return _offsets_at(shared_engine, "FS")


def _wrong_side_dw_pct_fs(engine, spec, k_one: float) -> float:
    """The Y = -1 copy's bias write (% FS, the sign of dw) with the neuron driven +SATURATE_Z units of z."""
    from dataclasses import replace

    from circuits.feedback_contract import write_full_scale_A
    from circuits.hardware import HardwareModel
    from circuits.netlist import Op
    from cosim.circuit_training.calibration import SATURATE_Z
    from cosim.engines.conditions import AtConditions

    fb = {**dict(spec.feedback_overrides), "k_one": k_one}
    at = replace(spec, feedback_overrides=tuple(sorted(fb.items())),
                 neuron_trim_A=SATURATE_Z * float(HardwareModel(W_MAX).read_current_A(1.0)))
    fv = at.block_values()[1]
    i = float(AtConditions(engine, spec.conditions).run(build_netlist(at)[0], [Op()])["i(vm_wb_0_0)"][0])
    return 100 * float(np.sign(fv["i_write_per_dw_a"])) * i / write_full_scale_A(fv)


def test_the_one_nulls_the_write_of_a_wrongly_saturated_neuron(shared_engine, fs_design):
    from cosim.circuit_training.calibration import solve_one

    spec = ExtractionSpec(w_max=W_MAX, neuron="current_opfree", corner="FS",
                          feedback_overrides=tuple(sorted(fs_design[0].items())))
    one = solve_one(spec, shared_engine)
    assert one["name"] == "k_one" and one["default"] == 0.9 and 0.91 < one["value"] < 0.93
    assert abs(_wrong_side_dw_pct_fs(shared_engine, spec, one["value"])) < 0.01
    at_default = _wrong_side_dw_pct_fs(shared_engine, spec, 0.9)
    assert at_default > 1.0 and one["dw_at_default_pct_fs"] == pytest.approx(at_default, rel=1e-9)


def test_the_one_is_refused_without_the_replica(shared_engine):
    from cosim.circuit_training.calibration import solve_one

    with pytest.raises(InputError) as exc:
        solve_one(ExtractionSpec(w_max=W_MAX, neuron="current_opfree"), shared_engine)
    assert exc.value.field == "one_cal" and "one_replica=1" in str(exc.value)


def test_the_gains_and_offsets_are_solved_again_with_the_one(shared_engine, fs_design):
    """calibrate_at_saturation: the "1", then the conditions' calibration again with it, then the labels."""
    from cosim.characterize.opfree_feedback import calibrate_at_conditions
    from cosim.circuit_training.calibration import calibrate_at_saturation, solve_label_levels, solve_one
    from cosim.engines.conditions import AtConditions

    values, record = fs_design
    spec = ExtractionSpec(w_max=W_MAX, neuron="current_opfree", corner="FS",
                          feedback_overrides=tuple(sorted(values.items())))
    out, sat = calibrate_at_saturation(spec, shared_engine, True, True, record)
    k_one = solve_one(spec, shared_engine)["value"]
    given = {k: v for k, v in values.items() if k not in record["offsets"]}
    again = calibrate_at_conditions(AtConditions(shared_engine, spec.conditions), {**given, "k_one": k_one}, False,
                                    True)[1]["offsets"]
    assert sat["one"]["value"] == pytest.approx(k_one, rel=1e-12)
    assert sat["at_conditions"]["offsets"] == pytest.approx(again, rel=1e-9)
    assert sat["at_conditions"]["offsets"]["i_trim_steer"] != record["offsets"]["i_trim_steer"]
    fb = dict(out.feedback_overrides)
    assert float(fb["k_one"]) == pytest.approx(k_one, rel=1e-12)
    assert all(float(fb[k]) == pytest.approx(v, rel=1e-12) for k, v in again.items())
    levels = solve_label_levels(ExtractionSpec(w_max=W_MAX, neuron="current_opfree", corner="FS",
                                               feedback_overrides=out.feedback_overrides), shared_engine)["levels"]
    assert out.label_levels == pytest.approx(levels, rel=1e-9)
    none, bare = calibrate_at_saturation(spec, shared_engine, False, False)
    assert none == spec and bare == {"one": None, "at_conditions": None, "label_levels": None}


REPLICA_FLAGS = ["--set-feedback", "input_stage=1", "--set-feedback", "one_replica=1"]


@pytest.mark.parametrize("extra, words", [
    ([], "software training simulates no circuit"),
    (["--hardware", "circuits", *REPLICA_FLAGS[:2]], "give --hardware circuits --neuron current_opfree"),
    ([*OPFREE], "give --set-feedback one_replica=1"),
    ([*OPFREE, *REPLICA_FLAGS, "--set-feedback", "k_one=0.92"], "give one or the other"),
    ([*OPFREE, *REPLICA_FLAGS, "--chips", "2"], "without --chips"),
])
def test_train_refuses_one_cal_where_it_would_not_model_it(tmp_path, capsys, extra, words):
    code, out = _train(tmp_path, *extra, "--one-cal")
    err = capsys.readouterr().err
    assert code == 2 and words in err and "--one-cal" in err and not out.exists()


def test_train_sets_the_one_then_the_labels_and_records_both(tmp_path, capsys, shared_engine, monkeypatch, fs_design):
    from cosim.circuit_training.calibration import calibrate_at_saturation

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    values, record = fs_design
    code, out = _train(tmp_path, *OPFREE, *_set_feedback_but_offsets(values), "--corner", "FS", "--offset-cal",
                       "--one-cal", "--label-cal")
    assert code == 0
    err = capsys.readouterr().err
    assert "the \"1\" at 27 C, FS: k_one" in err and "gains and offsets again with it" in err
    hw = json.loads((out / "train.json").read_text())["hardware"]
    spec = ExtractionSpec(w_max=W_MAX, neuron="current_opfree", corner="FS",
                          feedback_overrides=tuple(sorted(values.items())))
    expected, sat = calibrate_at_saturation(spec, shared_engine, True, True, record)
    assert hw["one_calibration"]["value"] == pytest.approx(sat["one"]["value"], rel=1e-6)
    assert hw["calibration_at_conditions"]["offsets"] == pytest.approx(sat["at_conditions"]["offsets"], rel=1e-6)
    assert hw["label_levels"]["levels"] == pytest.approx(list(sat["label_levels"]["levels"]), rel=1e-6)
    assert float(hw["feedback_overrides"]["k_one"]) == pytest.approx(sat["one"]["value"], rel=1e-6)
    extracted = ExtractionSpec(w_max=W_MAX, neuron="current_opfree", corner="FS",
                               feedback_overrides=tuple(sorted(hw["feedback_overrides"].items())),
                               label_levels=tuple(hw["label_levels"]["levels"]))
    assert hw["circuit_model"]["key"] == cache_key(extracted)
