"""``vg_front_end``: behaviour beyond the stored metrics (tests/reference/vg_front_end.json).

The calibrated model in circuits/blocks/vg_front_end.py (G_in, mirror gain, R_out, the trims) must
still be what the characterization measures; the trims must matter; the delivered fraction must
follow G_in/(G_in + G_col) when the column changes; cosim_overrides must give the neuron the
paper's current per unit z at other read voltages without re-solving anything; bad parameters
are refused. The 5 ns limits are asserted as what the design gives (docs/blocks/vg_front_end.md).
"""

import numpy as np
import pytest

from circuits.blocks import vg_front_end as fe
from circuits.device import PAPER, PULSE_WIDTHS_S, W_MAX_GOLDEN
from circuits.errors import InputError, ParameterError
from circuits.hardware import CROSSBAR_ROWS, HardwareModel
from circuits.registry import get_block
from circuits.render import render
from cosim.characterize import characterize
from cosim.characterize.measures import integrated_rms
from cosim.characterize.vg_front_end import READ_FRACTION
from _cli import characterize_cli

HW = HardwareModel(W_MAX_GOLDEN)
#: The current per unit z the neuron is sized for: eq. 7 at the paper's 1 mV (78.34 nA).
NEURON_I_PER_Z = PAPER.V_source_V * HW.scale_S


def into_neuron_per_z(m) -> float:
    """Current the neuron's r_in receives per unit z of the column."""
    return m["output_per_z_A"] * m["load_fraction"]


def test_defaults_meet_the_checks_and_the_calibrated_model(default_characterization):
    result = default_characterization("vg_front_end")
    m = result.metrics
    assert result.ok, [c.as_dict() for c in result.checks if not c.ok]
    # the calibrated constants are still what is measured (else: re-calibrate, see the doc)
    assert m["g_in_S"] == pytest.approx(fe.G_IN_S, rel=1e-3)
    assert m["mirror_gain"] == pytest.approx(fe.MIRROR_GAIN, rel=1e-3)
    assert m["output_resistance_ohm"] == pytest.approx(fe.R_OUT_OHM, rel=2e-3)
    assert m["power_W"] == pytest.approx(fe.SUPPLY_POWER_W, rel=1e-3)
    assert m["v_trim_solved_V"] == pytest.approx(m["v_trim_used_V"], abs=2e-10)  # 1.4 nA x G_col ...
    assert m["i_out_trim_solved_A"] == pytest.approx(m["i_out_trim_used_A"], abs=1e-11)  # ... 1e-4 z
    # the design goal: the neuron's r_in receives the paper's current per unit z from a 0.3 V read
    assert into_neuron_per_z(m) == pytest.approx(NEURON_I_PER_Z, rel=1e-3)
    assert m["g_col_S"] == pytest.approx(float(HW.column_conductance_S(0.0)), rel=1e-12)
    # virtual ground: G_in well above G_col, the node 2.3x lower in resistance than the column alone
    assert m["g_in_S"] > 2 * m["g_col_S"]
    # every device within 1.2 V: the common gate keeps its drain above its source (saturation)
    assert 0.15 < m["v_cg_drain_V"] < 0.6 and 0 < m["v_gate_V"] < 0.5
    # the 5 ns sample, stated: 1 % settling misses the harness's read instant, ~5 % is still missing
    assert m["settling_1pct_s"] > READ_FRACTION * PULSE_WIDTHS_S["5ns"]
    assert 0.9 < m["output_settled_at_5ns"] < 0.99
    # noise: the booster's e_n times G_col, hundreds of times the column's own; at 1 mV it swamps z
    assert m["noise_10MHz_A_per_rtHz"] > 30 * m["column_thermal_noise_A_per_rtHz"]
    assert m["noise_rms_200ns_z_1mV"] > 100 and m["noise_rms_5ns_z_300mV"] > 1
    assert m["noise_rms_5ns_A"] > m["noise_rms_200ns_A"]


def test_without_the_trims_the_offsets_are_orders_above_z(shared_engine):
    """The trims are not cosmetic: V_os G_col is about 1 mA (tens of z at 0.3 V), and the output's
    quiescent imbalance is several units of z."""
    m = characterize("vg_front_end", shared_engine, {"v_trim": 0.0}).metrics
    assert abs(m["offset_current_trimmed_A"]) > 0.5e-3
    assert abs(m["offset_trimmed_z"]) > 20
    assert m["offset_current_trimmed_A"] == pytest.approx(m["offset_current_untrimmed_A"], rel=1e-3)
    m = characterize("vg_front_end", shared_engine, {"i_out_trim": 0.0}).metrics
    assert abs(m["output_offset_z"]) > 1
    assert m["output_offset_A"] == pytest.approx(m["output_offset_without_out_trim_A"], rel=1e-6)


def test_the_operating_point_search_finds_the_default_trims_from_zero(shared_engine):
    result = characterize("vg_front_end", shared_engine, {"v_trim": 0.0, "i_out_trim": 0.0, "auto_cal": 1})
    m = result.metrics
    assert m["auto_calibrated"] == 1.0
    assert m["v_trim_used_V"] == pytest.approx(fe.V_TRIM_DEFAULT_V, abs=1e-11)
    assert m["i_out_trim_used_A"] == pytest.approx(fe.I_OUT_TRIM_DEFAULT_A, abs=1e-12)
    assert result.ok


@pytest.mark.parametrize("sum_w", [-W_MAX_GOLDEN * CROSSBAR_ROWS, W_MAX_GOLDEN * CROSSBAR_ROWS])
def test_fraction_follows_g_in_over_g_in_plus_g_col(shared_engine, default_characterization, sum_w):
    """At G_col's hard bounds (5.74 / 8.39 S) the delivered fraction is G_in/(G_in + G_col) with the
    G_in of the default column, and the trim solved at 7.07 S still nulls the node (V_os G_col is
    nulled at V(col) = 0 whatever G_col)."""
    g_col = float(HW.column_conductance_S(sum_w))
    m = characterize("vg_front_end", shared_engine, {"g_col": g_col}).metrics
    g_in = default_characterization("vg_front_end").metrics["g_in_S"]
    assert m["fraction_dc"] == pytest.approx(g_in / (g_in + g_col), abs=2e-3)
    assert m["fraction_dc"] == pytest.approx(fe.nominal_fraction(g_col), abs=2e-3)
    assert m["fraction_dc"] != pytest.approx(default_characterization("vg_front_end").metrics["fraction_dc"], abs=0.02)
    assert abs(m["offset_trimmed_z"]) < 1e-3


@pytest.mark.parametrize("v_source, sum_w", [(0.1, 0.0), (0.6, 0.0), (0.3, 10.0 * CROSSBAR_ROWS)])
def test_cosim_overrides_give_the_neuron_the_papers_current_per_z(shared_engine, v_source, sum_w):
    """No re-solve: the column side stays the defaults' and the output side scales as devices in parallel."""
    ov = fe.cosim_overrides(v_source, sum_w=sum_w)
    m = characterize("vg_front_end", shared_engine, ov).metrics
    assert into_neuron_per_z(m) == pytest.approx(NEURON_I_PER_Z, rel=2e-3)
    assert abs(m["offset_trimmed_z"]) < 1e-3
    assert abs(m["output_offset_z"]) < 1e-3
    assert m["v_trim_solved_V"] == pytest.approx(fe.V_TRIM_DEFAULT_V, abs=1e-11)
    assert m["load_fraction"] >= fe.LOAD_FRACTION_MIN
    assert m["output_resistance_ohm"] == pytest.approx(fe.R_OUT_OHM * fe.RATIO_DEFAULT / ov["mirror_ratio"], rel=0.1)


def test_cosim_overrides_at_the_design_point_are_the_defaults():
    ov = fe.cosim_overrides(fe.V_SOURCE_DESIGN_V)
    defaults = get_block("vg_front_end").resolve()
    for key, value in ov.items():
        assert value == pytest.approx(defaults[key], rel=1e-12), key
    assert render("vg_front_end", ov).circuit == render("vg_front_end").circuit


@pytest.mark.parametrize("v_source", [1e-3, 0.05, 0.7, 0.0])
def test_cosim_overrides_refuse_read_voltages_the_design_cannot_serve(v_source):
    with pytest.raises(InputError, match="v_source"):
        fe.cosim_overrides(v_source)


def test_macro_booster_stands_in_for_the_transistor_one(shared_engine, default_characterization):
    ref = default_characterization("vg_front_end").metrics
    result = characterize("vg_front_end", shared_engine, {"opamp_macro": 1})
    m = result.metrics
    assert result.ok
    assert m["fraction_dc"] == pytest.approx(ref["fraction_dc"], rel=0.01)
    assert m["settling_1pct_s"] == pytest.approx(ref["settling_1pct_s"], rel=0.3)
    # the macro is noiseless: only the mirrors' own noise is left
    assert m["noise_10MHz_A_per_rtHz"] < 0.05 * ref["noise_10MHz_A_per_rtHz"]


@pytest.mark.parametrize("bad", [
    {"opamp_macro": 0.5}, {"auto_cal": 2}, {"opamp_macro": 1, "booster_scale": 4},
    {"i_mirror": 0.99e-3}, {"i_fs": 400e-6}, {"mirror_ratio": 2e-4}, {"r_load": 10e6},
    {"vdd": 0.7}, {"booster_scale": 31}, {"g_col": 0}, {"opamp_macro": 1, "booster_fingers": 8},
    {"booster_fingers": 2.5}, {"booster_fingers": 65},
])
def test_refused_parameters(bad):
    with pytest.raises(ParameterError):
        render("vg_front_end", bad)


def test_fingers_take_the_gate_resistance_noise_out_of_a_wide_booster(shared_engine, default_characterization):
    """A wide single-finger gate's resistance (the card's rgatemod 1) dominates a widened booster's noise, so
    widening alone does not lower e_n (3.31 nV/rtHz at 8x, 3.34 at 30x, docs/blocks/vg_front_end.md); in 30
    fingers the 30x booster gives 1.28 nV/rtHz, the checks still met, trims solved again."""
    assert " nf=30\n" in render("vg_front_end", {"booster_scale": 30, "booster_fingers": 30}).circuit
    assert " nf=" not in render("vg_front_end", {}).circuit  # the defaults render as before
    ref = default_characterization("vg_front_end").metrics
    result = characterize("vg_front_end", shared_engine, {"booster_scale": 30, "booster_fingers": 30, "auto_cal": 1})
    m = result.metrics
    assert result.ok, [c.as_dict() for c in result.checks if not c.ok]
    e_n, e_ref = m["noise_equivalent_voltage_10MHz_V_per_rtHz"], ref["noise_equivalent_voltage_10MHz_V_per_rtHz"]
    assert e_n == pytest.approx(1.284e-9, rel=0.02) and e_n < 0.45 * e_ref
    assert m["power_W"] < 2 * ref["power_W"]


def test_integrated_rms_on_synthetic_densities():
    f = np.logspace(3, 10, 71)
    assert integrated_rms(f, np.full_like(f, 2e-8), 1e3, 1e8) == pytest.approx(2e-8 * np.sqrt(1e8 - 1e3), rel=1e-12)
    # a band edge between sweep points, white noise: exact
    assert integrated_rms(f, np.full_like(f, 1.0), 2.5e6, 3.3e7) == pytest.approx(np.sqrt(3.3e7 - 2.5e6), rel=1e-12)
    # 1/f: S^2 = K/f integrates to K ln(f2/f1); trapezoids on 10 points per decade are 1 % high
    k = 1e-12
    assert integrated_rms(f, np.sqrt(k / f), 1e3, 1e7) == pytest.approx(np.sqrt(k * np.log(1e4)), rel=0.01)
    with pytest.raises(ValueError, match="outside the sweep"):
        integrated_rms(f, f, 1e2, 1e4)


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "vg_front_end", keys=(
        "fraction_dc", "g_in_S", "v_trim_solved_V", "offset_current_untrimmed_A", "noise_rms_5ns_z_1mV",
        "settling_1pct_s", "power_W", "units", "checks"))
    assert data["units"]["g_in_S"] == "S" and data["units"]["noise_10MHz_A_per_rtHz"] == "A/rtHz"
    assert data["ok"]
