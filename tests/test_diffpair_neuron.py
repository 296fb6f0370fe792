"""Characterization of the differential-pair tanh stage against paper eq. 9.

Tolerances: deviation from the fitted A tanh(lambda V/2) at most 3 % of the
swing; the default sizing's lambda_circuit within 10 % of the paper's 6.
"""

import json

import pytest

from cosim.characterize import characterize
from _cli import characterize_cli


def test_default_sizing_meets_paper(default_characterization):
    result = default_characterization("diffpair_neuron")
    m = result.metrics
    assert m["max_deviation_pct"] <= 3.0
    assert abs(m["lambda_circuit"] - 6.0) / 6.0 <= 0.10
    assert 0.2 < m["A_V"] < 0.3  # I_tail R_load = 5 uA * 50 kohm = 0.25 V
    assert 5e-6 < m["supply_current_A"] < 15e-6  # tail 5 uA plus bias reference 5 uA
    assert result.ok and all(c.ok for c in result.checks)


def test_lambda_follows_the_attenuator(shared_engine, default_characterization):
    """lambda_circuit = k * gm/Id of the pair: without the attenuator (k ~ 1) lambda is 1/0.455 larger."""
    base = default_characterization("diffpair_neuron").metrics["lambda_circuit"]
    bare = characterize("diffpair_neuron", shared_engine,
                        {"r_att_series": "1", "r_att_shunt": "100meg", "v_sweep": "0.6"}).metrics
    assert base / bare["lambda_circuit"] == pytest.approx(45.5 / 100, rel=0.03)
    assert bare["max_deviation_pct"] <= 3.0


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "diffpair_neuron", keys=(
        "A_V", "lambda_circuit", "max_deviation_pct", "supply_current_A", "checks"))
    for check in data["checks"]:
        assert set(check) >= {"name", "value", "limit", "unit", "ok"}
    assert json.loads((tmp_path / "diffpair_neuron_characterization.json").read_text())["ok"] is True
