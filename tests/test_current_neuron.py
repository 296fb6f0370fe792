"""Characterization of the current-input neuron (paper Fig. 4(a)) against tanh.

Tolerances (each with its reason next to the assert): deviation from the fitted
A tanh(lambda_I I/2) at most 3 % of the swing (issue 4, like the voltage
neuron); lambda_I within 10 % of the eq. 7 scaling for w_max = 4, which the
default r_in is sized for; 1 % settling within half of a 5 ns co-simulation sample.
"""

import json

import numpy as np
import pytest

from circuits.errors import ParameterError
from cosim.characterize import characterize
from cosim.characterize.current_neuron import paper_lambda_per_A, settling_time
from circuits.device import PAPER
from _cli import characterize_cli


def test_paper_scaling_and_settling_helper():
    # eq. 7: I per unit z = V_source (C_max - C_min)/(2 w_max); 0.422 uA at w_max = 4
    assert 1 / paper_lambda_per_A(4.0) == pytest.approx(1e-3 * PAPER.conductance_scale_S(4.0), rel=1e-12)
    assert 1 / paper_lambda_per_A(4.0) == pytest.approx(0.422e-6, rel=2e-3)
    t = np.linspace(0, 10e-9, 10001)
    v = np.where(t < 1e-9, 0.0, 1 - np.exp(-(t - 1e-9) / 0.5e-9))
    # first-order step: 1 % band reached at tau ln(100) = 2.303 ns (within one 1 ps sample)
    assert settling_time(t, v, 1e-9, 10e-9) == pytest.approx(0.5e-9 * np.log(100), abs=2e-12)
    # ringing (10 % at 1 GHz, envelope tau 1 ns): the envelope enters the 1 % band at
    # tau ln(10) = 2.30 ns; the last peak outside it lies within one half-period (0.5 ns) before
    ring = np.where(t < 1e-9, 0.0, 1 + 0.1 * np.exp(-(t - 1e-9) / 1e-9) * np.cos(2 * np.pi * 1e9 * (t - 1e-9)))
    assert 1.8e-9 < settling_time(t, ring, 1e-9, 10e-9) <= 1e-9 * np.log(10) + 1e-12


def test_default_sizing_meets_issue_targets(default_characterization):
    result = default_characterization("current_neuron")
    m = result.metrics
    assert m["max_deviation_pct"] <= 3.0  # issue 4 target (measured 0.75 %)
    # lambda_I vs eq. 7 at w_max = 4 (2.37e6 /A): r_in = 120 kohm was sized for it;
    # 10 % covers model/temperature-free drift of gm/I_D (measured 0.25 %)
    assert abs(m["lambda_per_A"] - paper_lambda_per_A(4.0)) / paper_lambda_per_A(4.0) <= 0.10
    assert 3.6 < m["w_max_matched"] < 4.4  # the same 10 %, stated as the w_max it matches
    assert 0.225 < m["A_V"] < 0.275  # I_tail R_load = 5 uA * 50 kohm = 0.25 V, within 10 %
    assert m["input_resistance_ohm"] == pytest.approx(120e3, rel=0.01)  # r_in itself (gate leak < 1 %)
    assert 5e-6 < m["supply_current_A"] < 15e-6  # tail 5 uA plus bias reference 5 uA
    # co-simulation at 5 ns per sample (paper Fig. 7(c)): settle to 1 % in half a sample
    assert m["settling_time_s"] <= 2.5e-9
    assert m["input_voltage_max_V"] <= 0.6 + 1e-6  # gate within 1.2 V of either rail
    assert result.ok and all(c.ok for c in result.checks)


def test_lambda_follows_r_in(shared_engine, default_characterization):
    """lambda_I = r_in gm/I_D: halving r_in halves lambda_I (gm/I_D unchanged at I = 0)."""
    base = default_characterization("current_neuron").metrics
    result = characterize("current_neuron", shared_engine, {"r_in": "60k", "i_sweep": "9u", "w_max": "2"})
    half = result.metrics
    # the pair's operating point is the same, so the ratio is 1/2 up to the fit (2 %)
    assert half["lambda_per_A"] / base["lambda_per_A"] == pytest.approx(0.5, rel=0.02)
    assert half["max_deviation_pct"] <= 3.0
    # 60 kohm is the eq. 7 scaling for w_max = 2: the lambda check at w_max = 2 passes
    assert half["w_max_matched"] == pytest.approx(2.0, rel=0.10) and result.ok


def test_input_range_is_refused_beyond_the_rails():
    from circuits.registry import get_block

    with pytest.raises(ParameterError, match="i_sweep \\* r_in"):
        get_block("current_neuron").resolve({"r_in": "240k"})  # 4.5 uA * 240k = 1.08 V > 0.6 V


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "current_neuron", keys=(
        "A_V", "lambda_per_A", "max_deviation_pct", "supply_current_A", "settling_time_s",
        "bandwidth_hz", "i_per_z_A", "w_max_matched", "checks", "units"))
    assert data["units"]["lambda_per_A"] == "1/A" and data["units"]["A_V"] == "V"
    for check in data["checks"]:
        assert set(check) >= {"name", "value", "limit", "unit", "ok"}
    assert json.loads((tmp_path / "current_neuron_characterization.json").read_text())["ok"] is True
