"""``gain_chain`` (paper Fig. 3(a), R_load + three op-amp stages) on the transistor-level op-amp.

Tolerances (issue 4): DC gain within 1 % of eq. 8 at the golden w_max; the trimmed
output offset within 10 mV (1 % of the ~1 V output range). The settling time is
asserted as what the design gives (about 120 ns), i.e. that it is NOT within the
paper's 0.5 ns / 5 ns samples: docs/blocks/gain_chain.md.
"""

import pytest

from circuits.blocks.gain_chain import closed_loop, design, ratio_for
from circuits.errors import ParameterError
from circuits.registry import get_block
from circuits.render import render
from cosim.characterize import characterize
from circuits.device import PAPER
from cosim.training.streams import load_golden
from _cli import characterize_cli


def test_ratio_correction_inverts_the_closed_loop_gain():
    for kind in ("ni", "inv"):
        r = ratio_for(kind, 128.6, 941.0)
        assert closed_loop(kind, r, 941.0) == pytest.approx(128.6, rel=1e-12)


def test_gain_comes_from_eq8_and_the_golden_w_max():
    w_max = load_golden()["w_max"]
    values = get_block("gain_chain").resolve({"w_max": w_max})
    d = design(values)
    assert d["g_total"] == pytest.approx(PAPER.gain_eq8(w_max), rel=1e-12)
    assert d["g_total"] == pytest.approx(2.127e6, rel=1e-3)
    assert get_block("gain_chain").scales(values)["v_read_V_per_A"] == pytest.approx(d["g_total"] * 1.0)
    # default w_max is the golden one (to the 6 digits written in the parameter)
    assert get_block("gain_chain").resolve()["w_max"] == pytest.approx(w_max, rel=1e-5)


def test_default_chain_meets_gain_and_offset(default_characterization):
    result = default_characterization("gain_chain")
    m = result.metrics
    assert abs(m["gain_error_pct"]) <= 1.0            # issue 4
    assert abs(m["output_offset_V"]) <= 0.01           # trim found by the op solve, 1 % of range
    # the calibrated defaults are still what the solve finds (else: re-calibrate, see docs)
    assert m["offset_trim_solved_V"] == pytest.approx(m["offset_trim_used_V"], abs=5e-9)
    assert m["a0_eff_solved"] == pytest.approx(m["a0_eff_used"], rel=0.02)
    assert 4e-4 < m["offset_opamp_input_V"] < 5e-4     # the op-amp's +0.46 mV systematic offset
    assert m["linear_z_min"] < -2.0 and m["linear_z_max"] > 2.0  # |z| >= 2 linear (swing-limited)
    assert 3e6 < m["f_3db_Hz"] < 1e7                   # three ~11 MHz poles: ~5.6 MHz
    # speed, stated honestly: nowhere near a 5 ns sample
    assert 50e-9 < m["settling_1pct_s"] < 300e-9
    assert m["step_error_at_5ns_pct"] > 90
    assert result.ok


def test_without_trim_the_chain_saturates(shared_engine):
    """The trim is not cosmetic: 0.47 mV of op-amp offset times 2.1e6 rails the output."""
    m = characterize("gain_chain", shared_engine, {"v_trim": 0, "t_stop": "20n"}).metrics
    assert abs(m["output_offset_V"]) > 0.4
    assert m["offset_trim_solved_V"] == pytest.approx(-4.7e-4, rel=0.05)


@pytest.mark.parametrize("bad", [{"opamp_macro": 0.5}, {"n_stages": 3.5}, {"w_max": 2000},
                                 {"w_max": 400}, {"vdd": 0.7}])
def test_refused_parameters(bad):
    with pytest.raises(ParameterError):
        render("gain_chain", bad)


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "gain_chain", "--set", "opamp_macro=1", keys=(
        "offset_trim_solved_V", "offset_trim_used_V", "settling_1pct_s", "f_3db_Hz", "stage1_r_fb_ohm",
        "units", "checks"))
    assert abs(data["gain_error_pct"]) <= 1.0  # the macro, with its own calibrated a0 and trim
    assert data["units"]["offset_trim_used_V"] == "V"
