"""opfree_feedback's steering input cells (``input_stage`` 1; issue 19's energy target) and their study.

Tolerance: the block's own checks (writes within 5 % of full scale over the (y, Y, x) grid: measured 1.45 %;
1 % settling within 2.5 ns: 1.27 ns); a zero input writes under 0.1 % FS (0.04 % measured, with the standby); the
constants the block states are what its characterization measures (k_steer to 0.5 %, the port trim to 2 uV, the
output trim to 0.5 nA).
"""


import pytest

from circuits.blocks.opfree_feedback import I_STANDBY_A, I_TRIM_STEER_A, K_STEER, V_TRIM_STEER_V
from circuits.errors import ParameterError
from circuits.mosfet_lines import count_mosfets
from circuits.registry import get_block
from circuits.render import render_subckt
from cosim.characterize import characterize
from _committed import assert_files_are, committed_study


def test_steering_cells_meet_the_blocks_checks_and_its_stated_constants(shared_engine):
    m = characterize("opfree_feedback", shared_engine, {"input_stage": 1}).metrics
    assert m["bias_max_error_pct_fs"] <= 5.0 and m["inputs_max_error_pct_fs"] <= 5.0
    assert m["write_at_x0_pct_fs"] <= 0.1
    assert m["settling_1pct_fs_s"] <= 2.5e-9
    assert m["k_steer_measured"] == pytest.approx(K_STEER, rel=5e-3)
    assert m["offset_v_trim_steer_solved_V"] == pytest.approx(V_TRIM_STEER_V, abs=2e-6)
    assert m["offset_i_trim_steer_solved_A"] == pytest.approx(I_TRIM_STEER_A, abs=0.5e-9)


def test_each_cell_is_ten_transistors_and_the_tail_follows_x():
    block = get_block("opfree_feedback")
    base = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 1}), "fb")
    two = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 2}), "fb")
    loaded = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 2, "n_dw_loads": 3}), "fb")
    count = lambda text: count_mosfets(text + "\nx1 fb\n")  # noqa: E731
    assert count(two) - count(base) == 10 and count(loaded) - count(two) == 30
    assert "x_m_x" not in two and "m_gm1_x" not in two  # no Gilbert cell, no transconductor per input
    assert f"b_tailx2 ssx2 vss i = {I_STANDBY_A * 1e6:g}u + " in two and "max(v(x2), 0)" in two
    assert "i_otsx2 0 w2 dc" in two and "i_srx2 srx2 vss dc 3u" in two
    assert "c_dwl" not in two and "c_dwl dwb 0 250f" in render_subckt(
        block, block.resolve({"input_stage": 1, "n_inputs": 1, "c_dw_line": 250e-15}), "fb")


@pytest.mark.parametrize("override, name", [
    ({"input_stage": 1, "i_gm_x": 20e-6}, "i_gm_x"),
    ({"input_stage": 1, "v_trim_q1": 1e-3}, "v_trim_q1"),
    ({"i_standby": 1e-6}, "i_standby"),
    ({"c_dw_line": 1e-13}, "c_dw_line"),
    ({"input_stage": 0.5}, "input_stage"),
])
def test_a_part_the_chosen_input_stage_has_not_is_refused(override, name):
    with pytest.raises(ParameterError, match=name):
        get_block("opfree_feedback").resolve(override)


def test_the_calibration_solves_a_steering_cells_own_trims(shared_engine):
    from cosim.characterize.opfree_calibration import trim_names

    assert trim_names(2, 1)[-4:] == ("di_trim_steer2", "v_trim_p2", "g_trim_x2", "g_trim_sb2")
    assert len(trim_names(2, 1)) == 6 + 4 * 2
    r = characterize("opfree_feedback", shared_engine, {"input_stage": 1, "n_inputs": 3, "tb_calibrate": 1})
    assert r.ok and r.metrics["calibration_residual_max_pct_fs"] < 3.0
    assert r.metrics["inputs_max_error_pct_fs"] <= 5.0


def test_the_cosim_says_what_the_steering_cells_energy_leaves_out():
    from cosim.cosimulation.energy import leaves_out
    from cosim.cosimulation.harness import CosimConfig

    words = leaves_out(CosimConfig(neuron="current_opfree", feedback_overrides={"input_stage": 1}))
    assert any("steering cells (input_stage 1)" in w for w in words)
    assert any("x-coded current DAC" in w for w in words)
    assert not any("steering" in w for w in leaves_out(CosimConfig(neuron="current_opfree")))


def _committed():
    from cosim.paths import steering_feedback_path

    return committed_study(steering_feedback_path, "docs/results/steering_feedback/steering_feedback.json")


def test_the_committed_study_regenerates_its_files_and_its_node_energy():
    from cosim.circuit_training import steering_feedback as sf

    path, table = _committed()
    assert_files_are(path.parent, sf.files(table))
    default = table["points"][0]
    assert (default["i_standby_A"], default["t_sample_s"]) == sf.STANDBY_POINTS[0] and default["i_standby_A"] == I_STANDBY_A
    assert default["tuned"]["k_steer"] == pytest.approx(K_STEER, rel=5e-3)
    for p in table["points"]:
        assert p["bench"]["checks_pass"]
        assert p["power"]["cell_at_half_x_over_line"] == pytest.approx(1.0, abs=0.02)
        for name, e in p["node_energy_J"].items():
            assert e["mean"] == pytest.approx(sf.node_energy_J(p["power"], table["sum_x"][name]["mean"],
                                                               p["t_sample_s"]), rel=1e-12)
        # the settling-equivalent capacitance, matched at 32 real cells, stands for 96 (within 10 %), and it is far
        # above the gates' own cgg (overlaps, and the pairs' sources and drains moving with the line)
        line = p["line"]
        for key in ("matched_at", "check"):
            assert line[key]["lumped"]["settling_1pct_fs_s"] == pytest.approx(line[key]["real"]["settling_1pct_fs_s"],
                                                                               rel=0.10)
        assert line["c_per_cell_F"] > 3 * p["gates_cgg_per_cell_F"]
        # the block's followers drive the node's 784 cells within its checks
        follower = get_block("opfree_feedback").schema["i_dw_buf"].default
        assert next(r for r in line["node_line"] if r["i_dw_buf_A"] == follower)["checks_pass"]
    # thirty times and more below the input stages as designed (363 pJ at 1 ns), and still above issue 19's 5 pJ
    designed = table["as_designed"]["energy_per_node_sample_J_at_1ns"]
    assert default["node_energy_J"]["golden"]["mean"] < designed / 30
    assert default["node_energy_J"]["golden"]["mean"] > table["target_J"]


def test_the_committed_studys_power_split_is_the_circuits(shared_engine):
    """The default point's power split, measured again (rel 1e-6): the committed table is this checkout's."""
    from cosim.circuit_training import steering_feedback as sf

    _, table = _committed()
    p = table["points"][0]
    values = {"input_stage": 1, "i_standby": p["i_standby_A"], **p["tuned"]}
    fresh = sf.power_split(shared_engine, values)
    for key, value in p["power"].items():
        assert fresh[key] == pytest.approx(value, rel=1e-6)
    assert sf.line_capacitance_per_cell_F(shared_engine, values) == pytest.approx(p["gates_cgg_per_cell_F"], rel=1e-6)
