"""dw_synapse SPICE block vs the Python synapse model (cosim.devices.synapse), both pulse widths.

Tolerance 1 % on the conductance after every pulse (the brief); the behavioural
integrator is exact for the rectangular-with-ramps pulses used, so the measured error is
~1e-7 %, and the test fails on any wrong sign, scale, clamp or di/dC.
"""

from __future__ import annotations

import pytest

from circuits.blocks.dw_synapse import gain_per_A_s
from circuits.errors import ParameterError
from circuits.render import render
from cosim.characterize import characterize
from circuits.device import PAPER


@pytest.mark.parametrize("overrides", [
    {"t_pulse": "0.5n"},                                   # default sequence, hits s = 1
    {"t_pulse": "0.5n", "step_frac": 0.05},                # small steps, no clamp
    {"t_pulse": "0.5n", "step_frac": 0.3, "s_init": 0.1},  # hits s = 0, then s = 1
    {"t_pulse": "5n"},
    {"t_pulse": "5n", "step_frac": 0.02},
    {"t_pulse": "5n", "step_frac": 0.3, "s_init": 0.1},
])
def test_spice_matches_python_model(shared_engine, overrides):
    result = characterize("dw_synapse", shared_engine, overrides)
    m = result.metrics
    assert m["max_conductance_error_pct"] < 1.0
    assert m["max_read_error_pct"] < 1.0
    assert result.ok, [c for c in result.checks if not c.ok]
    if overrides.get("s_init") == 0.1:
        assert m["s_min"] == pytest.approx(0.0, abs=1e-3) and m["s_max"] == pytest.approx(1.0, abs=1e-3)


def test_gain_is_eq1():
    for t_pulse, key in ((0.5e-9, "0.5ns"), (5e-9, "5ns")):
        values = {"t_pulse": t_pulse, "c_max": PAPER.C_max_S, "c_min": PAPER.C_min_S}
        # a pulse of i for t_pulse moves s by i t_pulse k, i.e. C by i / (di/dC)
        i = 1e-5
        dC = i * t_pulse * gain_per_A_s(values) * (PAPER.C_max_S - PAPER.C_min_S)
        assert dC == pytest.approx(i / PAPER.di_dC_A_per_S(key), rel=1e-12)


def test_parameters_refused():
    with pytest.raises(ParameterError, match="t_pulse"):
        render("dw_synapse", {"t_pulse": "1n"})
    with pytest.raises(ParameterError, match="c_min"):
        render("dw_synapse", {"c_min": "7m"})


def test_defaults_come_from_the_device():
    text = render("dw_synapse", kind="block").circuit
    from circuits.params import spice_number

    assert spice_number(PAPER.C_min_S) in text
    assert spice_number(PAPER.C_max_S - PAPER.C_min_S) in text
