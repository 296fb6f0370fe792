"""Behavioural ``opamp_macro``: its defaults reproduce the transistor-level ``opamp``.

Tolerances (why): the macro is a stand-in, so on the same bench its DC gain must
be within 0.5 dB, UGBW within 10 %, phase margin within 5 deg, offset within
0.1 mV, output limits within 25 mV, slew rate within 20 % of the transistor
op-amp's slower edge, and supply current within 5 %. Its 1 % settling is faster
(no slewing delay of the internal nodes); that difference is asserted to stay
below 0.35 ns and documented in docs/blocks/opamp_macro.md.
"""

import pytest

from circuits.render import render
from cosim.characterize import characterize


@pytest.fixture(scope="module")
def both(default_characterization):
    return (default_characterization("opamp").metrics, default_characterization("opamp_macro").metrics)


def test_macro_defaults_match_transistor_opamp(both):
    t, m = both
    assert m["dc_gain_db"] == pytest.approx(t["dc_gain_db"], abs=0.5)
    assert m["ugbw_Hz"] == pytest.approx(t["ugbw_Hz"], rel=0.10)
    assert m["phase_margin_deg"] == pytest.approx(t["phase_margin_deg"], abs=5.0)
    assert m["offset_V"] == pytest.approx(t["offset_V"], abs=0.1e-3)
    assert m["v_out_min_V"] == pytest.approx(t["v_out_min_V"], abs=0.025)
    assert m["v_out_max_V"] == pytest.approx(t["v_out_max_V"], abs=0.025)
    assert m["slew_rate_V_per_s"] == pytest.approx(t["slew_rate_V_per_s"], rel=0.20)
    assert m["supply_current_A"] == pytest.approx(t["supply_current_A"], rel=0.05)
    assert abs(m["settling_1pct_s"] - t["settling_1pct_s"]) <= 0.35e-9


def test_macro_parameters_act_as_stated(shared_engine):
    low_gain = characterize("opamp_macro", shared_engine, {"a0": 100, "r_out": 0}).metrics
    assert low_gain["dc_gain_db"] == pytest.approx(40.0, abs=0.05)  # 20 log10(100)
    late = characterize("opamp_macro", shared_engine, {"f_p2": "1.5g"}).metrics
    assert late["phase_margin_deg"] < 55  # 90 - atan(~1.2 GHz / 1.5 GHz) ~ 51 deg
    slow = characterize("opamp_macro", shared_engine, {"slew_rate": "0.2g"}).metrics
    assert slow["slew_rate_V_per_s"] == pytest.approx(0.2e9, rel=0.15)


def test_same_ports_as_opamp():
    from circuits.registry import get_block

    assert [p.name for p in get_block("opamp").ports] == [p.name for p in get_block("opamp_macro").ports]
    text = render("opamp_macro", None, "block").text()
    assert ".subckt opamp_macro inp inn out vdd vss" in text
