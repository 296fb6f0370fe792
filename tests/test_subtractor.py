"""``subtractor`` (paper Fig. 5(c)) on the transistor-level op-amp, and on the macro.

Tolerance (issue 4): |V_out - G (V_1 - V_2)| <= 1 % of full scale (2 G v_fs = 0.4 V
at defaults) on four lines covering the input square; 1 % settling of a
full-scale step within the paper's 5 ns sample (the measured value is reported,
about 0.9 ns: it does not fit the 0.5 ns sample, see docs/blocks/subtractor.md).
"""

import pytest

from circuits.errors import ParameterError
from circuits.render import render
from cosim.characterize import characterize
from _cli import characterize_cli


def test_default_subtractor_within_one_percent_of_full_scale(default_characterization):
    result = default_characterization("subtractor")
    m = result.metrics
    assert m["max_error_pct_fs"] <= 1.0
    assert m["settling_1pct_s"] <= 5e-9
    assert m["settling_1pct_s"] <= 1.2e-9  # what the design achieves (0.88 ns); guards regressions
    assert abs(m["gain_error_pct"]) <= 0.5  # noise gain 2 / A0 ~ 0.3 %
    assert result.ok


def test_gain_two_subtractor(shared_engine):
    m = characterize("subtractor", shared_engine, {"r_fb": "20k", "v_fs": "0.1"}).metrics
    assert m["gain_measured"] == pytest.approx(2.0, rel=0.01)
    assert m["max_error_pct_fs"] <= 1.0


def test_macro_opamp_swaps_in_via_one_parameter(shared_engine):
    text = render("subtractor", {"opamp_macro": 1}).circuit
    assert ".subckt subtractor__amp inp inn out vdd vss" in text and "b_1 0 n1" in text
    assert "ptm65n" not in text.split(".subckt subtractor__amp")[1].split(".ends")[0]
    transistor = render("subtractor", {"opamp_macro": 0}).circuit
    assert "m_cs out n2 vdd vdd ptm65p" in transistor
    m = characterize("subtractor", shared_engine, {"opamp_macro": 1}).metrics
    assert m["max_error_pct_fs"] <= 1.0


@pytest.mark.parametrize("bad", [{"opamp_macro": 0.5}, {"v_fs": 0.4}])
def test_refused_parameters(bad):
    with pytest.raises(ParameterError):
        render("subtractor", bad)


def test_characterize_cli_json_and_png(tmp_path, capsys):
    characterize_cli(capsys, tmp_path, "subtractor", keys=(
        "max_error_pct_fs", "settling_1pct_s", "gain_measured", "units", "checks"))
