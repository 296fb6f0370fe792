"""Transistor-level ``opamp``: metric helpers on known curves, then the default sizing's spec.

Tolerances (why): phase margin >= 60 deg in unity gain with 75 fF || 10 kohm (and
with 100 fF), so later gain stages and subtractors do not ring; UGBW >= 1 GHz
(the gain chain's 0.5 ns budget needs GHz bandwidth); DC gain >= 55 dB (1/A0 <
0.2 % in unity gain); systematic offset <= 2 mV (0.5 % of a 0.4 V full scale);
1 % settling of a 0.1 V follower step <= 1 ns; output swing >= 0.8 V into 10 kohm.
"""

import numpy as np
import pytest

from cosim.characterize import characterize
from cosim.characterize.measures import bode_metrics, output_swing, settling_time, slew_rate
from _cli import characterize_cli


def test_bode_metrics_of_a_two_pole_response():
    f = np.logspace(3, 11, 1601)
    a0, p1, p2 = 1000.0, 1e6, 3e9
    h = a0 / ((1 + 1j * f / p1) * (1 + 1j * f / p2))
    m = bode_metrics(f, h)
    # analytic: |H(f_u)| = 1; PM = 180 - atan(f_u/p1) - atan(f_u/p2)
    fu = m["ugbw_Hz"]
    assert abs(h[0]) == pytest.approx(m["dc_gain"])
    assert abs(a0 / ((1 + 1j * fu / p1) * (1 + 1j * fu / p2))) == pytest.approx(1.0, rel=2e-3)
    pm = 180 - np.degrees(np.arctan(fu / p1) + np.arctan(fu / p2))
    assert m["phase_margin_deg"] == pytest.approx(pm, abs=0.1)
    assert m["f_3db_Hz"] == pytest.approx(p1, rel=0.01)


def test_settling_slew_and_swing_helpers():
    t = np.linspace(0, 5e-9, 5001)
    tau = 100e-12
    v = np.where(t < 1e-9, 0.0, 0.1 * (1 - np.exp(-(t - 1e-9) / tau)))
    assert settling_time(t, v, 1e-9, 5e-9, 0.0, 0.1) == pytest.approx(tau * np.log(100), rel=0.01)
    ramp = np.clip((t - 1e-9) * 1e9, 0, 0.5)  # 1 V/ns from 1 ns to 1.5 ns
    assert slew_rate(t, ramp, 0.5e-9, 3e-9) == pytest.approx(1e9, rel=0.01)
    vin = np.linspace(-0.2, 0.2, 401)
    vout = np.clip(-4 * vin, -0.5, 0.45)
    lo, hi = output_swing(vin, vout, -4.0)
    # one to two sweep samples (4 mV of output each) are lost at each kink by the central difference
    assert lo == pytest.approx(-0.5, abs=0.01) and hi == pytest.approx(0.45, abs=0.01)


def test_default_opamp_meets_its_spec(default_characterization):
    result = default_characterization("opamp")
    m = result.metrics
    assert m["phase_margin_deg"] >= 60.0
    assert m["ugbw_Hz"] >= 1.0e9
    assert m["dc_gain_db"] >= 55.0
    assert abs(m["offset_V"]) <= 2e-3
    assert m["settling_1pct_s"] <= 1.0e-9
    assert m["output_swing_V"] >= 0.8
    assert m["v_out_min_V"] <= -0.4 and m["v_out_max_V"] >= 0.4
    assert m["slew_rate_V_per_s"] >= 0.5e9  # I_tail / c_c = 1.25 V/ns ideal; tail starves on the way down
    # i_bias + I_tail + I_sink = 50 + 100 + 300 uA (mirror ratios 1:2:6)
    assert 380e-6 <= m["supply_current_A"] <= 520e-6
    assert result.ok


def test_phase_margin_with_100ff_load(shared_engine):
    m = characterize("opamp", shared_engine, {"c_load": "100f"}).metrics
    assert m["phase_margin_deg"] >= 60.0 and m["ugbw_Hz"] >= 1.0e9


def test_compensation_capacitor_trades_bandwidth_for_phase_margin(shared_engine, default_characterization):
    """Halving c_c must raise UGBW and cost phase margin (the sizing is not arbitrary)."""
    base = default_characterization("opamp").metrics
    small = characterize("opamp", shared_engine, {"c_c": "40f"}).metrics
    assert small["ugbw_Hz"] > 1.2 * base["ugbw_Hz"]
    assert small["phase_margin_deg"] < base["phase_margin_deg"] - 10
    assert small["dc_gain_db"] == pytest.approx(base["dc_gain_db"], abs=0.1)


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "opamp", keys=(
        "dc_gain_db", "ugbw_Hz", "phase_margin_deg", "offset_V", "output_swing_V", "slew_rate_V_per_s",
        "settling_1pct_s", "supply_current_A", "units", "checks"))
    assert data["units"]["ugbw_Hz"] == "Hz" and data["ok"] is True
