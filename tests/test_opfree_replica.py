"""opfree_feedback's replica "1" (one_replica) and train's power-up offset calibration (--offset-cal).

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
from cosim.characterize.opfree_feedback import SHARED_OFFSET_TRIMS, solve_shared_offset_trims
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


@pytest.mark.parametrize("extra, words", [
    (["--offset-cal"], "software training simulates no circuit; --offset-cal"),
    (["--hardware", "circuits", "--offset-cal"], "give --hardware circuits --neuron current_opfree"),
    (["--hardware", "devices", "--neuron", "current_opfree", "--offset-cal"], "give --hardware circuits"),
    (["--hardware", "circuits", "--neuron", "current_opfree", "--chips", "2", "--offset-cal"], "without --chips"),
    (["--hardware", "circuits", "--neuron", "current_opfree", "--set-feedback", "i_trim_bias=1u", "--offset-cal"],
     "give one or the other"),
])
def test_train_refuses_an_offset_calibration_it_would_not_model(tmp_path, capsys, extra, words):
    code, out = _train(tmp_path, *extra)
    err = capsys.readouterr().err
    assert code == 2 and words in err and "--offset-cal" in err and not out.exists()


def test_train_offset_cal_solves_the_trims_at_its_temperature_and_extracts_with_them(tmp_path, capsys, shared_engine,
                                                                                    monkeypatch):
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    code, out = _train(tmp_path, "--hardware", "circuits", "--neuron", "current_opfree", "--set-feedback",
                       "input_stage=1", "--set-feedback", "one_replica=1", "--temp", "60", "--offset-cal")
    assert code == 0
    assert "offset calibration at 60 C, TT" in capsys.readouterr().err
    hw = json.loads((out / "train.json").read_text())["hardware"]
    expected = solve_shared_offset_trims(AtConditions(shared_engine, Conditions(60.0)),
                                         {"input_stage": 1, "one_replica": 1})
    assert hw["offset_calibration"]["trims"] == pytest.approx(expected, rel=1e-9)
    assert hw["offset_calibration"]["conditions"]["temp_C"] == 60.0 and hw["conditions"]["temp_C"] == 60.0
    for name, value in expected.items():  # what the extraction was given
        assert float(hw["feedback_overrides"][name]) == pytest.approx(value, rel=1e-12)
