"""``sgd_feedback`` (paper Fig. 5(a)) on the transistor-level op-amps, and on the macro.

Tolerance (issue 4): the write currents (bias synapse and three input synapses at
x = 0, 0.5, 1) within 5 % of full scale at DC over the (y, Y, x) grid, full scale
being the largest |analytic bias i_write|. Measured at the defaults with the offset
trims: 1.2 % (bias) and 2.4 % (inputs) at the 0.5 ns write scale, 1.4 % and 2.9 % at
the 5 ns scale; without the trims 4.0 / 3.6 % and 4.4 / 5.67 % (op-amp offsets, see the
design note).
"""

import pytest

from circuits.blocks.sgd_feedback import I_WRITE_PER_DW_0P5NS_A
from circuits.errors import ParameterError
from circuits.params import spice_number
from circuits.registry import get_block
from circuits.render import render
from cosim.characterize import characterize
from _cli import characterize_cli


def test_default_feedback_within_five_percent_of_full_scale(default_characterization):
    """0.5 ns pulses (i_write_per_dw_a = -16.45 uA): transistor-level op-amps."""
    result = default_characterization("sgd_feedback")
    m = result.metrics
    assert m["full_scale_A"] == pytest.approx(abs(I_WRITE_PER_DW_0P5NS_A) * 0.05 * 32 / 27)
    assert m["bias_max_error_pct_fs"] <= 5.0
    assert m["inputs_max_error_pct_fs"] <= 5.0
    # x = 0 must give (almost) no write current: offsets only, well inside the budget
    assert m["error_pct_fs[w1 x=0 Y=+1]"] <= 2.0
    # the 1 % FS settling of the y and Y steps fits the paper's 5 ns sample (measured 4.9 ns)
    assert m["settling_1pct_fs_s"] <= 5e-9
    assert result.ok


def test_five_ns_pulse_writes(shared_engine):
    """5 ns pulses (i_write_per_dw_a = +0.470 uA): no inverter, so the offset trims carry it."""
    m = characterize("sgd_feedback", shared_engine, {"i_write_per_dw_a": 4.70e-7}).metrics
    assert m["full_scale_A"] == pytest.approx(4.70e-7 * 0.05 * 32 / 27)
    assert m["bias_max_error_pct_fs"] <= 5.0
    assert m["inputs_max_error_pct_fs"] <= 5.0


@pytest.mark.slow
def test_offset_trims_are_the_solved_ones_and_they_matter(shared_engine):
    from circuits.blocks.sgd_feedback import V_TRIM_DW_V, V_TRIM_X_V, V_TRIM_YS_V
    from cosim.characterize.sgd_feedback import solve_offset_trims

    trims = solve_offset_trims(shared_engine)
    # the defaults are this solve's result (to 20 uV, 0.5 % of the dw trim)
    assert trims == pytest.approx((V_TRIM_YS_V, V_TRIM_DW_V, V_TRIM_X_V), abs=20e-6)
    untrimmed = characterize("sgd_feedback", shared_engine,
                             {"i_write_per_dw_a": 4.70e-7, "v_trim_ys": 0, "v_trim_dw": 0, "v_trim_x": 0}).metrics
    assert untrimmed["inputs_max_error_pct_fs"] > 5.0  # measured 5.67 %: the trims are needed
    # a zero input gets no write once trimmed (0.81 % of FS untrimmed: it ruins training)
    assert untrimmed["error_pct_fs[w1 x=0 Y=+1]"] > 0.5
    trimmed = characterize("sgd_feedback", shared_engine, {"i_write_per_dw_a": 4.70e-7}).metrics
    assert trimmed["error_pct_fs[w1 x=0 Y=+1]"] < 0.05


def test_macro_opamps_swap_in(shared_engine):
    text = render("sgd_feedback", {"opamp_macro": 1}).circuit
    assert ".subckt sgd_feedback__s_dw__amp inp inn out vdd vss" in text
    assert "ptm65n" not in text.split(".subckt sgd_feedback__s_dw__amp")[1].split(".ends")[0]
    m = characterize("sgd_feedback", shared_engine, {"opamp_macro": 1}).metrics
    assert m["max_error_pct_fs"] <= 5.0


def test_ports_follow_n_inputs_and_sign():
    block = get_block("sgd_feedback")
    names = [p.name for p in block.port_list(block.resolve({"n_inputs": 2}))]
    assert names == ["yp", "yn", "ytgt", "dw", "wbias", "vdd", "vss", "vone", "x1", "x2", "w1", "w2"]
    neg = render("sgd_feedback", {"n_inputs": 1}, kind="block").circuit
    pos = render("sgd_feedback", {"n_inputs": 1, "i_write_per_dw_a": 4.7e-7}, kind="block").circuit
    assert "x_s_inv 0 dw 0 wdrv_b" in neg and "x_s_inv" not in pos
    # R_out = dw_scale_v / |i_write_per_dw_a| - r_write = 4 V / 470 nA - 100 ohm
    assert f"r_out_b dw wbias {spice_number(4 / 4.7e-7 - 100)}" in pos
    assert "x_s_x1 mxn1 mxp1" in neg and "x_s_x1 mxp1 mxn1" in pos


@pytest.mark.parametrize("bad", [{"n_inputs": 1.5}, {"n_inputs": 5}, {"i_write_per_dw_a": 0},
                                 {"dw_scale_v": 4.2, "eta_lambda_half": 0.06}, {"opamp_macro": 0.5},
                                 {"vdd": 0.7}])
def test_refused_parameters(bad):
    with pytest.raises(ParameterError):
        render("sgd_feedback", bad)


def test_a_larger_range_fails_the_check(shared_engine):
    """The check can fail: a 10 % error in the K calibration (k_mult) breaks the 5 % budget."""
    m = characterize("sgd_feedback", shared_engine, {"k_mult": 1.598 * 1.1, "n_inputs": 0}).metrics
    assert m["bias_max_error_pct_fs"] > 5.0


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "sgd_feedback", "--set", "n_inputs=1", keys=(
        "bias_max_error_pct_fs", "settling_1pct_fs_s", "full_scale_A", "units", "checks"))
    assert data["units"]["bias_max_error_pct_fs"] == "%"
    assert data["units"]["settling_1pct_fs_s"] == "s"  # the suffix wins over the "pct" in its name


class _CapturingEngine:
    """Answers the offset-trim operating points with 0 V and stops at the testbench run, keeping
    the deck characterize would simulate."""

    class Stop(Exception):
        pass

    def __init__(self):
        self.decks = []

    def run(self, circuit, analyses, timeout_s=None):
        from collections import defaultdict

        self.decks.append(circuit)
        if any(type(a).__name__ == "Op" for a in analyses):
            return defaultdict(lambda: [0.0])
        raise self.Stop


def test_the_testbench_renders_what_characterize_simulates():
    # issue 17: `netlist sgd_feedback --testbench` rendered no input synapses while characterize
    # silently used three; the testbench's default is now the characterized configuration
    from circuits.blocks.sgd_feedback import TB_INPUTS

    engine = _CapturingEngine()
    with pytest.raises(_CapturingEngine.Stop):
        characterize("sgd_feedback", engine)
    tb = render("sgd_feedback", None, kind="testbench")
    assert engine.decks[-1] == tb.circuit
    assert tb.values["n_inputs"] == TB_INPUTS == 3
    assert all(f"vm_w{k}_0" in tb.circuit for k in (1, 2, 3))
    # the block harness keeps the parameter's default (no input synapses)
    assert render("sgd_feedback", None, kind="block").values["n_inputs"] == 0
    # an explicit n_inputs still wins, in both
    engine = _CapturingEngine()
    with pytest.raises(_CapturingEngine.Stop):
        characterize("sgd_feedback", engine, {"n_inputs": 1})
    assert engine.decks[-1] == render("sgd_feedback", {"n_inputs": 1}, kind="testbench").circuit


def test_pulse_sets_the_write_scale_from_the_device_constants(tmp_path, capsys):
    from circuits.device import W_MAX_GOLDEN
    from circuits.hardware import HardwareModel, block_write_scale_A
    from cosim.cli import main

    five = block_write_scale_A("5ns")
    assert five == pytest.approx(470.0692e-9, rel=1e-6)  # the value the issue had to compute by hand
    assert block_write_scale_A("0.5ns") == I_WRITE_PER_DW_0P5NS_A
    assert five == HardwareModel(W_MAX_GOLDEN).i_write_A(1.0, "5ns")
    assert main(["netlist", "sgd_feedback", "--testbench", "--pulse", "5ns", "--out", str(tmp_path / "p")]) == 0
    assert main(["netlist", "sgd_feedback", "--testbench", "--set", f"i_write_per_dw_a={five!r}",
                 "--out", str(tmp_path / "s")]) == 0
    assert main(["netlist", "sgd_feedback", "--testbench", "--out", str(tmp_path / "d")]) == 0
    body = {d: [ln for ln in (tmp_path / d / "sgd_feedback_tb.cir").read_text().splitlines()
                if not ln.startswith("*")] for d in "psd"}
    assert body["p"] == body["s"] != body["d"]
    capsys.readouterr()
    for argv in (["netlist", "sgd_feedback", "--pulse", "5ns", "--set", "i_write_per_dw_a=1u"],
                 ["netlist", "opamp", "--pulse", "5ns"],
                 ["characterize", "opamp", "--pulse", "5ns"],
                 ["characterize", "sgd_feedback", "--pulse", "5ns", "--set", "i_write_per_dw_a=1u"],
                 ["netlist", "--all", "--pulse", "0.5ns"]):
        assert main([*argv, "--out", str(tmp_path / "x")]) == 2, argv
        assert "--pulse" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["netlist", "sgd_feedback", "--pulse", "1ns"])
    assert exc.value.code == 2
    assert "0.5ns" in capsys.readouterr().err
