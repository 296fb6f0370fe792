"""``voltage_neuron`` (paper Fig. 3(a) whole) against eq. 9, on the transistor-level op-amp.

Tolerance (issue 4): V(outp)-V(outn) within 3 % of the swing of A tanh(z/2),
z = lambda_circuit G R_load I_read with G = eq. 8 at the golden w_max, over
I_read = +-0.5 uA (|z| <= 6.4, the golden stream reaches -0.48 uA). Offset at
I_read = 0 within 1 % of the swing (the chain's trim at work).
"""

import pytest

from circuits.blocks.gain_chain import A0_EFF_DEFAULT, V_TRIM_DEFAULT
from circuits.errors import ParameterError
from circuits.registry import get_block
from circuits.render import render
from cosim.characterize import characterize
from circuits.device import PAPER
from cosim.training.streams import load_golden
from _cli import characterize_cli


def test_default_neuron_follows_eq9(default_characterization):
    result = default_characterization("voltage_neuron")
    m = result.metrics
    assert m["max_deviation_eq9_pct"] <= 3.0              # issue 4
    assert abs(m["output_offset_V"]) <= 0.01 * m["output_swing_V"]
    assert m["z_min"] <= -6.0 and m["z_max"] >= 6.0        # the whole golden range of z
    assert m["chain_max_error_V"] < 0.1                     # V_read/2 fits the op-amp swing
    assert abs(m["lambda_fit"] - 6.0) / 6.0 <= 0.05         # effective lambda_circuit per V of V_read
    assert abs(m["A_error_pct"]) <= 3.0                     # A vs the stated y_V = 0.25 V
    assert m["gain_eq8"] == pytest.approx(PAPER.gain_eq8(load_golden()["w_max"]), rel=1e-5)
    assert result.ok


def test_paper_literal_v_read_clips_beyond_the_op_amp_swing(shared_engine):
    """v_read_scale = 1 (V_read itself at the chain output) follows eq. 9 only while
    |V_read| < ~0.45 V (|z| < ~2.5); over the golden range the chain output clips at
    the op-amp swing (V_read error ~0.5 V; the fitted A hides part of it in the
    deviation metric). The chain then uses gain_chain's own calibration (stage gain
    129 instead of 102)."""
    literal = {"v_read_scale": 1, "a0_eff": A0_EFF_DEFAULT, "v_trim": V_TRIM_DEFAULT}
    inside = characterize("voltage_neuron", shared_engine, {**literal, "i_sweep": "0.2u"}).metrics
    assert inside["max_deviation_eq9_pct"] <= 3.0
    full = characterize("voltage_neuron", shared_engine, literal).metrics
    assert full["chain_max_error_V"] > 0.3      # clipped: |V_read| = 1.07 V asked, ~0.5 V possible
    assert inside["chain_max_error_V"] < 0.05


def test_harness_contract():
    block = get_block("voltage_neuron")
    values = block.resolve({"w_max": load_golden()["w_max"]})
    assert [p.name for p in block.port_list(values)] == ["iin", "outp", "outn", "vdd", "vss"]
    assert block.scales(values)["y_V"] == pytest.approx(0.25)
    assert block.scales(values)["v_read_V_per_A"] == pytest.approx(0.5 * PAPER.gain_eq8(values["w_max"]))


@pytest.mark.parametrize("bad", [{"v_read_scale": 0.3}, {"opamp_macro": 0.5}, {"vss": -0.7}])
def test_refused_parameters(bad):
    with pytest.raises(ParameterError):
        render("voltage_neuron", bad)


def test_characterize_cli_json_and_png_macro(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "voltage_neuron", "--set", "opamp_macro=1", keys=(
        "A_V", "lambda_fit", "max_deviation_eq9_pct", "units", "checks"))
    assert data["max_deviation_eq9_pct"] <= 3.0
