"""``rload_front_end``: behaviour beyond the stored metrics (tests/reference/rload_front_end.json).

With g_col = 0, the paper's 1 mV and the voltage neuron's own trims the block is the voltage neuron
(the same subcircuit, the same transfer); the calibrated trims are what its search finds and they
matter (the voltage neuron's trim, 37 nV away, puts the chain output 0.3 V off); the gain follows
1 + G_col R_load and 1 / (V_source / 1 mV), and the search finds the trims there; cosim_overrides
gives the window's parameters; bad parameters are refused. The speed and noise limits are asserted
as what the design gives (docs/blocks/rload_front_end.md).
"""

import pytest

from circuits.blocks import rload_front_end as rf
from circuits.blocks import voltage_neuron as vn
from circuits.blocks.gain_chain import design as chain_design, offset_factor
from circuits.device import PAPER, PULSE_WIDTHS_S, W_MAX_GOLDEN
from circuits.errors import ParameterError
from circuits.hardware import CROSSBAR_ROWS, HardwareModel
from circuits.registry import get_block
from circuits.render import render, render_subckt
from cosim.characterize import characterize
from _cli import characterize_cli

HW = HardwareModel(W_MAX_GOLDEN)
#: The voltage neuron's own (unloaded) calibration, stated in its block module.
VN_TRIMS = {"v_trim": vn.V_TRIM_VN, "a0_eff": vn.A0_EFF_VN}


def solve(engine, overrides):
    return rf.solve_trims(lambda text, analyses: engine.run(text, analyses, timeout_s=60), overrides)


def test_defaults_meet_the_checks_and_are_the_solved_trims(default_characterization):
    result = default_characterization("rload_front_end")
    m = result.metrics
    assert result.ok, [c.as_dict() for c in result.checks if not c.ok]
    # the defaults are what the search finds: one more step moves the trim by < 1e-4 nV (0.85 uV at the
    # chain output, the search's target), a0 by < 1e-4
    assert m["v_trim_solved_V"] == pytest.approx(m["v_trim_used_V"], abs=1e-13)
    assert m["a0_eff_solved"] == pytest.approx(m["a0_eff_used"], rel=1e-4)
    # the loaded gain: R_load receives 1/(1 + G_col R_load) = 0.124 of I_sc, the chain has 8.07x the gain
    assert m["share_into_r_load"] == pytest.approx(1 / (1 + rf.G_COL_DEFAULT_S * PAPER.R_load_ohm), rel=1e-12)
    unloaded = chain_design(get_block("gain_chain").resolve(vn.chain_values(get_block("voltage_neuron").resolve())))
    assert m["chain_gain"] == pytest.approx(unloaded["g_total"] * m["load_factor"], rel=1e-9)
    # the whole golden range of z, and the chain output follows v_read_scale z / lambda there
    assert m["z_min"] <= -6.0 and m["z_max"] >= 6.0 and m["chain_max_error_V"] < 0.1
    # trim sensitivity: F x the chain's voltage gain (8.6e6), the study's 37 nV -> 0.3 V
    sens_model = offset_factor(rf.chain_values(result.parameters)) * m["chain_gain"] * 1e-9
    assert m["trim_sensitivity_V_per_nV"] == pytest.approx(sens_model, rel=0.02)
    assert 37 * m["trim_sensitivity_V_per_nV"] == pytest.approx(0.3, rel=0.1)
    # untrimmed the chain rails and the input offset is ten thousands of z at 1 mV
    assert abs(m["chain_output_offset_untrimmed_V"]) > 0.4 and abs(m["offset_untrimmed_z"]) > 1e4
    # what it does not do: settle in 0.5 ns or 5 ns (nor quite to 1 % by the 200 ns sample's read instant)
    for key in PULSE_WIDTHS_S:
        assert m[f"step_error_at_read_{key.replace('.', 'p')}_pct"] > 99
    assert 150e-9 < m["settling_1pct_s"] < 250e-9
    # noise: the chain's input e_n across G_col + 1/R_load, thousands of z per 200 ns sample at 1 mV
    assert 14e-9 < m["noise_equivalent_voltage_10MHz_V_per_rtHz"] < 17e-9
    assert m["noise_10MHz_A_per_rtHz"] > 100 * m["column_thermal_noise_A_per_rtHz"]
    assert m["noise_rms_200ns_z_1mV"] > 1e3 and m["noise_rms_200ns_z_300mV"] > 1
    assert m["noise_rms_0p5ns_A"] > m["noise_rms_5ns_A"] > m["noise_rms_200ns_A"]


def test_with_no_column_it_is_the_voltage_neuron(shared_engine, default_characterization):
    """g_col = 0 at 1 mV with the voltage neuron's trims: the same subcircuit, the same transfer."""
    loaded = {"g_col": 0.0, **VN_TRIMS}
    values = get_block("rload_front_end").resolve(loaded)
    assert rf.neuron_w_max(values) == W_MAX_GOLDEN
    text = render_subckt(get_block("rload_front_end"), values, "fe")
    alone = render_subckt(get_block("voltage_neuron"), get_block("voltage_neuron").resolve(), "fe__neuron")
    assert alone in text
    # the voltage neuron's bench sweeps I_read over +-0.5 uA: the same points
    m = characterize("rload_front_end", shared_engine, {**loaded, "z_sweep": 0.5e-6 / rf.current_per_z_A(values)}).metrics
    ref = default_characterization("voltage_neuron").metrics
    for key in ("max_deviation_eq9_pct", "rms_deviation_eq9_pct", "A_V", "output_swing_V"):
        assert m[key] == pytest.approx(ref[key], rel=1e-6), key
    assert m["output_offset_V"] == pytest.approx(ref["output_offset_V"], abs=1e-7)
    # and unloaded the chain settles about twice as fast (the stage gain is half)
    assert m["settling_1pct_s"] < 0.6 * default_characterization("rload_front_end").metrics["settling_1pct_s"]


def test_the_unloaded_trim_is_37_nV_off_and_saturates_the_loaded_chain(shared_engine):
    m = characterize("rload_front_end", shared_engine, VN_TRIMS).metrics
    assert m["v_trim_solved_V"] - m["v_trim_used_V"] == pytest.approx(-37e-9, abs=3e-9)
    assert abs(m["chain_output_offset_V"]) > 0.2  # the study: 0.3 V
    assert abs(m["output_offset_z"]) > 1


def test_the_search_finds_the_default_trims_from_the_voltage_neurons(shared_engine):
    result = characterize("rload_front_end", shared_engine, {**VN_TRIMS, "auto_cal": 1})
    m = result.metrics
    assert m["auto_calibrated"] == 1.0 and result.ok
    assert m["v_trim_used_V"] == pytest.approx(rf.V_TRIM_LOADED, abs=1e-13)
    assert m["a0_eff_used"] == pytest.approx(rf.A0_EFF_LOADED, rel=1e-4)


@pytest.mark.parametrize("sum_w", [-W_MAX_GOLDEN * CROSSBAR_ROWS, W_MAX_GOLDEN * CROSSBAR_ROWS])
def test_the_gain_tracks_the_column(shared_engine, default_characterization, sum_w):
    """At the weight bounds (G_col 5.74 / 8.39 S) the block's gain is set for 1 + G_col R_load: with the
    default's trims the gain is within 0.25 % but the offset is 0.2 z (the op-amps' offset moves with
    their feedback); solved there, both vanish."""
    ov = rf.cosim_overrides(PAPER.V_source_V, W_MAX_GOLDEN, sum_w)
    assert ov["g_col"] in [pytest.approx(g, rel=1e-12) for g in rf.G_COL_BOUNDS_S]
    values = get_block("rload_front_end").resolve(ov)
    assert rf.neuron_w_max(values) == pytest.approx(W_MAX_GOLDEN * (1 + ov["g_col"] * PAPER.R_load_ohm), rel=1e-12)
    tag = "min" if sum_w < 0 else "max"
    ref = default_characterization("rload_front_end").metrics
    assert 0.05 < abs(ref[f"gain_error_at_g_col_{tag}_pct"]) < 0.25
    assert abs(ref[f"offset_at_g_col_{tag}_z"]) > 0.1
    solved = solve(shared_engine, ov)
    assert abs(solved["gain_error_pct"]) <= rf.GAIN_TARGET_PCT and abs(solved["residual_offset_z"]) < 1e-4
    assert abs(solved["v_trim"] - rf.V_TRIM_LOADED) > 1e-9  # nanovolts away from the default's


def test_the_gain_scales_with_the_read_voltage(shared_engine):
    """At V_source = 0.3 V the column gives 300x the current per unit z: the gain is 1/300 (stage gain
    30 instead of 204) and the search finds its trim and a0."""
    values = get_block("rload_front_end").resolve({"v_source": 0.3})
    assert rf.neuron_w_max(values) == pytest.approx(W_MAX_GOLDEN * (1 + rf.G_COL_DEFAULT_S) / 300, rel=1e-12)
    assert rf.transimpedance_V_per_A(values) == pytest.approx(
        rf.transimpedance_V_per_A(get_block("rload_front_end").resolve()) / 300, rel=1e-12)
    solved = solve(shared_engine, {"v_source": 0.3})
    assert abs(solved["gain_error_pct"]) <= rf.GAIN_TARGET_PCT and abs(solved["residual_offset_z"]) < 1e-4


def test_cosim_overrides_at_zero_weights_are_the_defaults():
    ov = rf.cosim_overrides(PAPER.V_source_V)
    assert render("rload_front_end", ov).circuit == render("rload_front_end").circuit
    assert rf.cosim_overrides(0.1, 10.0, 5.0)["g_col"] == pytest.approx(float(HardwareModel(10.0).column_conductance_S(5.0)))


def test_harness_contract():
    block = get_block("rload_front_end")
    values = block.resolve()
    assert [p.name for p in block.port_list(values)] == ["iin", "outp", "outn", "vdd", "vss"]
    assert block.scales(values)["y_V"] == pytest.approx(0.25)
    # volts of chain output per ampere of Norton current: z / lambda_circuit x v_read_scale per I_sc of one z
    assert block.scales(values)["v_read_V_per_A"] * HW.read_current_A(1.0) == pytest.approx(0.5 / 6)


def test_macro_op_amps_stand_in(shared_engine, default_characterization):
    """opamp_macro = 1 with its own calibrated trims: the same transfer; its offset does not move with
    the feedback, so the trim holds at the G_col bounds; it is noiseless (the resistors' 12.9 nV remain)."""
    ref = default_characterization("rload_front_end").metrics
    result = characterize("rload_front_end", shared_engine, {"opamp_macro": 1})
    m = result.metrics
    assert result.ok
    assert m["v_trim_solved_V"] == pytest.approx(m["v_trim_used_V"], abs=1e-13)
    assert m["max_deviation_eq9_pct"] == pytest.approx(ref["max_deviation_eq9_pct"], abs=0.2)
    assert abs(m["offset_at_g_col_min_z"]) < 0.01 and abs(m["offset_at_g_col_max_z"]) < 0.01
    assert m["noise_equivalent_voltage_10MHz_V_per_rtHz"] < ref["noise_equivalent_voltage_10MHz_V_per_rtHz"]


@pytest.mark.parametrize("bad", [
    {"g_col": -0.1}, {"g_col": 10.5}, {"v_source": 5e-5}, {"v_source": 0.6}, {"auto_cal": 0.5},
    {"opamp_macro": 0.5}, {"vss": -0.7}, {"v_read_scale": 0.3},
    {"v_source": 1e-4},  # 10x the gain: the voltage neuron's w_max 1737 is beyond its range
    {"n_stages": 2},     # stage gain 2930 above a0_eff / 3
])
def test_refused_parameters(bad):
    with pytest.raises(ParameterError):
        render("rload_front_end", bad)


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "rload_front_end", keys=(
        "gain_error_pct", "noise_equivalent_voltage_10MHz_V_per_rtHz", "units", "checks"))
    assert data["ok"]
