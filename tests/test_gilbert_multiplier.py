"""Gilbert-cell multiplier against the analytic product V_out = K V_x V_y (issue 4).

Tolerances (each with its reason):
- error at most 3 % of the full-scale output K v_fs^2 over the full four-quadrant grid
  |V_x|, |V_y| <= v_fs = 0.25 V (the issue's limit);
- offset at zero inputs at most 1 % of full scale (a third of that budget; the cell
  is symmetric, so anything larger is a topology bug);
- 1 % settling of a full-scale step within 5 ns (one sample of the 5 ns feedback
  scheme, paper Fig. 7(c)) and bandwidth of both ports above 300 MHz (design note:
  0.65 GHz x port, 1.0 GHz y port with 10 fF loads);
- K within 10 % of the design value 1.60 /V stated in docs/blocks/gilbert_multiplier.md
  (guards the documented scaling).
"""

import json

import numpy as np
import pytest

from circuits.errors import ParameterError
from circuits.registry import get_block
from cosim.characterize import characterize
from cosim.characterize.gilbert_multiplier import f_3db, fit_product, settling_time, y_levels
from _cli import characterize_cli

K_DESIGN = 1.60  # 1/V, docs/blocks/gilbert_multiplier.md


def test_fit_product_recovers_known_surface():
    vx = np.linspace(-0.25, 0.25, 41)
    vy = y_levels(0.25)
    x, y = np.meshgrid(vx, vy)
    fit = fit_product(vx, vy, 1.7 * x * y + 2e-3, 0.25)
    assert fit["K"] == pytest.approx(1.7, rel=1e-9)
    assert fit["fit_offset"] == pytest.approx(2e-3, rel=1e-9)
    assert fit["max_error_pct_fs"] < 1e-9
    # a cubic compression of 5 % of full scale at the corners must show up as an error
    bent = 1.7 * x * y * (1 - 0.05 * (x / 0.25) ** 2)
    assert fit_product(vx, vy, bent, 0.25)["max_error_pct_fs"] > 1.0


def test_bandwidth_and_settling_helpers():
    f = np.logspace(6, 11, 201)
    h = np.abs(1 / (1 + 1j * f / 1e9))
    assert f_3db(f, h) == pytest.approx(1e9, rel=0.02)
    t = np.linspace(0, 10e-9, 10001)
    v = np.where(t < 1e-9, 0.0, 1 - np.exp(-(t - 1e-9) / 0.2e-9))
    assert settling_time(t, v, 1e-9) == pytest.approx(0.2e-9 * np.log(100), rel=0.02)


def test_default_design_meets_issue_tolerance(default_characterization):
    result = default_characterization("gilbert_multiplier")
    m = result.metrics
    assert m["max_error_pct_fs"] <= 3.0
    assert abs(m["offset_V"]) <= 0.01 * m["full_scale_output_V"]
    assert abs(m["K_per_V"] - K_DESIGN) / K_DESIGN <= 0.10
    assert m["settling_time_1pct_s"] <= 5e-9
    assert m["f3db_x_Hz"] > 300e6 and m["f3db_y_Hz"] > 300e6
    # small-signal gain of the x port with V_y = v_fs must agree with the DC fit (K v_fs)
    assert m["ac_gain_x_V_per_V"] == pytest.approx(m["K_per_V"] * 0.25, rel=0.05)
    assert result.ok and all(c.ok for c in result.checks)


def test_overdriven_inputs_fail_the_tolerance(shared_engine):
    """The limit is real: at twice the stated full scale the square-law compression exceeds 3 %."""
    m = characterize("gilbert_multiplier", shared_engine, {"tb_v_fs": "0.5"}).metrics
    assert m["max_error_pct_fs"] > 3.0


def test_bias_ratio_saves_the_diodes_current_and_keeps_the_product(default_characterization, shared_engine):
    """The tail's bias diode at 1/8 of its width and current: the supply draws 7/8 of i_bias less, the product's gain
    within 0.5 % and its error within 0.05 % FS of the paper's 1:1 mirror (the same current density)."""
    from circuits.registry import get_block

    nominal = default_characterization("gilbert_multiplier").metrics
    lean = characterize("gilbert_multiplier", shared_engine, {"bias_ratio": 8}).metrics
    i_bias = get_block("gilbert_multiplier").schema["i_bias"].default
    assert nominal["supply_current_A"] - lean["supply_current_A"] == pytest.approx(i_bias * 7 / 8, rel=0.02)
    assert lean["K_per_V"] == pytest.approx(nominal["K_per_V"], rel=0.005)
    assert lean["max_error_pct_fs"] == pytest.approx(nominal["max_error_pct_fs"], abs=0.05)


def test_supply_span_is_enforced():
    with pytest.raises(ParameterError, match="exceeds"):
        get_block("gilbert_multiplier").resolve({"vdd": "0.7", "vss": "-0.6"})


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "gilbert_multiplier", keys=(
        "K_per_V", "offset_V", "max_error_pct_fs", "f3db_x_Hz", "f3db_y_Hz", "settling_time_1pct_s",
        "checks", "units"))
    assert data["units"]["K_per_V"] == "1/V" and data["units"]["f3db_x_Hz"] == "Hz"
    for check in data["checks"]:
        assert set(check) >= {"name", "value", "limit", "unit", "ok"}
    assert json.loads((tmp_path / "gilbert_multiplier_characterization.json").read_text())["ok"] is True


def test_the_stated_signal_scaling_is_the_measured_one():
    """The header text of every gilbert_multiplier netlist states K and the output per unit x y:
    to the digits it gives, they are the characterization's (tests/reference)."""
    import json
    import re
    from pathlib import Path

    text = get_block("gilbert_multiplier").signal_scaling
    k_text, v_text = re.search(r"K about ([0-9.]+) /V at defaults: ([0-9.]+) V per unit", text).groups()
    ref = json.loads((Path(__file__).resolve().parent / "reference" / "gilbert_multiplier.json").read_text())
    k, fs = ref["metrics"]["K_per_V"]["value"], ref["metrics"]["full_scale_output_V"]["value"]
    assert abs(k - float(k_text)) <= 0.5 * 10 ** -(len(k_text.split(".")[1]))  # half a unit of the last digit
    assert abs(fs - float(v_text)) <= 0.5 * 10 ** -(len(v_text.split(".")[1]))
