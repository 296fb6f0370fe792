"""opfree_feedback's replica "1" (one_replica) and train's calibration at the run's conditions (--gain-cal,
--offset-cal).

Tolerances: the 1 - y^2 sum at the dw cell's y pins at y = 1 is within 5 % of its value at y = 0 with the replica at
0, 27 and 60 C (exact would be 0; measured 2.5 % at 27 C), while vone's falls below -20 % at 0 C (measured -33 %: the
write's sign turns near saturation); the replica design meets the block's DC checks at 27 C, TT within 2 % FS
(measured 1.30 / 0.92 % FS with the output offsets trimmed, vone's 0.96 / 1.17 %).
"""

import json

import pytest

from circuits.conditions import Conditions
from circuits.errors import ParameterError
from circuits.netlist import Op
from circuits.registry import get_block
from cosim.characterize.feedback_writes import offset_circuit
from cosim.characterize.opfree_feedback import (SHARED_GAINS, SHARED_OFFSET_TRIMS, solve_shared_gains,
                                                solve_shared_offset_trims)
from cosim.engines.conditions import AtConditions
from _mnist import mnist_dir

BLOCK = "opfree_feedback"


def one_minus_y2_at_y1(engine, overrides: dict, temp_C: float) -> float:
    """The 1 - y^2 sum at the dw cell's y pins at y = 1 over its value at y = 0 (ngspice operating points)."""
    v = get_block(BLOCK).resolve({**overrides, "n_inputs": 1})
    at = AtConditions(engine, Conditions(temp_C))
    sums = []
    for y in (0.0, 1.0):
        op = at.run(offset_circuit(BLOCK, v, (0.0,), y=y) + ".save all v(xfb.op) v(xfb.on)\n", [Op()])
        sums.append(float(op["v(xfb.op)"][0]) - float(op["v(xfb.on)"][0]))
    return sums[1] / sums[0]


@pytest.mark.parametrize("temp_C", [0.0, 27.0, 60.0])
def test_the_replica_one_tracks_the_squarer_where_vone_does_not(shared_engine, temp_C):
    assert abs(one_minus_y2_at_y1(shared_engine, {"one_replica": 1}, temp_C)) < 0.05
    if temp_C == 0.0:  # the fixed vone: the squarer's gain rises ~1.1 %/K below 27 C and 1 - y^2 turns negative
        assert one_minus_y2_at_y1(shared_engine, {}, temp_C) < -0.2


def test_the_replica_design_meets_the_block_checks_at_27C(shared_engine):
    from cosim.characterize import characterize
    from cosim.circuit_training.energy_levers import tuned

    values = tuned(shared_engine, {"one_replica": 1, "n_inputs": 3})
    res = characterize(BLOCK, shared_engine, values)
    assert res.ok
    assert res.metrics["bias_max_error_pct_fs"] < 2.0 and res.metrics["inputs_max_error_pct_fs"] < 2.0
    assert res.metrics["k_write_bias_measured_A"] == pytest.approx(1.287e-6, rel=0.01)  # vone's 1.268 uA within 1.5 %


def test_the_replica_is_in_the_netlist_only_when_asked():
    from circuits.render import render_subckt

    block = get_block(BLOCK)
    with_replica = render_subckt(block, block.resolve({"one_replica": 1}), "fb")
    plain = render_subckt(block, block.resolve({}), "fb")
    assert "x_m_sqr rfp rfn rfp rfn rqp rqn" in with_replica and "r_o_one rqp op" in with_replica
    assert "vone op" not in with_replica and "x_m_sqr" not in plain and "r_o_one vone op" in plain


@pytest.mark.parametrize("overrides, named", [
    ({"one_replica": 1, "v_one": 0.25}, "v_one"),
    ({"one_replica": 1, "a_one": 0.3}, "a_one"),
    ({"r_sum_one": 30e3}, "r_sum_one"),
    ({"k_one": 0.95}, "k_one"),
    ({"one_replica": 2}, "one_replica"),
])
def test_each_one_refuses_the_others_parameters(overrides, named):
    with pytest.raises(ParameterError) as err:
        get_block(BLOCK).resolve(overrides)
    assert named in str(err.value)


def test_shared_offset_trims_are_solved_at_the_engines_conditions(shared_engine):
    steering = {"input_stage": 1, "complementary_tails": 1, "standby_gate": 1}
    cool = solve_shared_offset_trims(shared_engine, steering)
    hot = solve_shared_offset_trims(AtConditions(shared_engine, Conditions(60.0)), steering)
    assert set(hot) == set(SHARED_OFFSET_TRIMS[1])
    # the mirrors' systematic offset falls with temperature: 0.79 uA at 27 C, 0.64 uA at 60 C (committed study)
    assert hot["i_trim_bias"] < 0.9 * cool["i_trim_bias"]
    gilbert = solve_shared_offset_trims(shared_engine, {})
    assert set(gilbert) == set(SHARED_OFFSET_TRIMS[0])


def _train(tmp_path, *extra):
    from cosim.cli import main

    out = tmp_path / "out"
    code = main(["train", "--epochs", "1", "--n-train", "100", "--n-test", "100", "--w-max", "21.5415", "--no-table",
                 "--mnist", str(mnist_dir()), "--out", str(out), *extra])
    return code, out


OPFREE = ["--hardware", "circuits", "--neuron", "current_opfree"]


@pytest.mark.parametrize("flag", ["--offset-cal", "--gain-cal"])
@pytest.mark.parametrize("extra, words", [
    ([], "software training simulates no circuit"),
    (["--hardware", "circuits"], "give --hardware circuits --neuron current_opfree"),
    (["--hardware", "devices", "--neuron", "current_opfree"], "give --hardware circuits"),
    ([*OPFREE, "--chips", "2"], "without --chips"),
])
def test_train_refuses_a_calibration_it_would_not_model(tmp_path, capsys, flag, extra, words):
    code, out = _train(tmp_path, *extra, flag)
    err = capsys.readouterr().err
    assert code == 2 and words in err and flag in err and not out.exists()


@pytest.mark.parametrize("flag, given", [("--offset-cal", "i_trim_bias=1u"), ("--gain-cal", "k_write_bias=1u"),
                                         ("--gain-cal", "k_steer=0.1")])
def test_train_refuses_a_calibration_of_what_set_feedback_gives(tmp_path, capsys, flag, given):
    code, out = _train(tmp_path, *OPFREE, "--set-feedback", "input_stage=1", "--set-feedback", given, flag)
    err = capsys.readouterr().err
    assert code == 2 and "give one or the other" in err and given.split("=")[0] in err and not out.exists()


def test_a_gain_beyond_the_dividers_reach_is_clamped_and_named(shared_engine):
    """At 85 C the replica design's bias write stage gives 0.12x its 27 C gain (docs/results/conditions_learning):
    more than the divider makes up, so k_write_bias is set where r_ser is just above 0, and named."""
    from circuits.blocks.opfree_feedback import divider

    steering = {"input_stage": 1, "complementary_tails": 1, "one_replica": 1}
    gains, clamped = solve_shared_gains(AtConditions(shared_engine, Conditions(85.0)), steering)
    assert set(gains) == set(SHARED_GAINS[1]) and clamped == ["k_write_bias"]
    v = get_block(BLOCK).resolve({**steering, **gains})  # accepted: the divider reaches it
    assert 0 <= divider(v, gains["k_write_bias"])["r_ser"] < 100.0
    cool, none = solve_shared_gains(shared_engine, steering)
    assert none == [] and gains["k_steer"] < 0.5 * cool["k_steer"]


@pytest.mark.parametrize("flags", [("--offset-cal",), ("--gain-cal", "--offset-cal")])
def test_train_calibrates_at_its_temperature_and_extracts_with_it(tmp_path, capsys, shared_engine, monkeypatch,
                                                                  flags):
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    code, out = _train(tmp_path, *OPFREE, "--set-feedback", "input_stage=1", "--set-feedback", "one_replica=1",
                       "--temp", "60", *flags)
    assert code == 0
    assert "calibration at 60 C, TT" in capsys.readouterr().err
    hw = json.loads((out / "train.json").read_text())["hardware"]
    record = hw["calibration_at_conditions"]
    at = AtConditions(shared_engine, Conditions(60.0))
    design = {"input_stage": 1, "one_replica": 1}
    gains = solve_shared_gains(at, design)[0] if "--gain-cal" in flags else None
    offsets = solve_shared_offset_trims(at, {**design, **(gains or {})})
    assert record["offsets"] == pytest.approx(offsets, rel=1e-9)
    assert record["gains"] == (None if gains is None else pytest.approx(gains, rel=1e-9))
    assert record["conditions"]["temp_C"] == 60.0 and hw["conditions"]["temp_C"] == 60.0
    for name, value in {**offsets, **(gains or {})}.items():  # what the extraction was given
        assert float(hw["feedback_overrides"][name]) == pytest.approx(value, rel=1e-12)


def test_a_calibration_the_blocks_ranges_cannot_give_is_refused_naming_it(tmp_path, capsys, monkeypatch):
    """At 85 C the 1 ns point's write gains fall so far that its steering DACs' tails, scaled up by --gain-cal, need
    an output offset trim beyond i_trim_steer's +-50 uA (docs/results/conditions_learning): refused, not clamped."""
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    fast = ["input_stage=1", "complementary_tails=1", "i_standby=1u", "standby_gate=1", "w_st=1u", "i_dw_buf=500u",
            "one_replica=1"]
    code, out = _train(tmp_path, *OPFREE, *(a for v in fast for a in ("--set-feedback", v)), "--temp", "85",
                       "--gain-cal", "--offset-cal")
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert "--gain-cal: at 85 C, TT the calibration needs what the block cannot give" in err and "i_trim_steer" in err
