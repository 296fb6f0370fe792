"""Every number a block's signal-scaling text (its netlist header's "Signals:" line) states at its
defaults agrees with what its characterization measures, within the precision it is written with
(half a unit of its last digit): a text that goes stale fails here (issue 15)."""

from __future__ import annotations

import re

import pytest

from circuits.registry import all_blocks, get_block

_NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.(\d+))?(?:e([-+]?\d+))?")  # not inside a name (dw_n0)

#: block -> claims (text as it appears in the signal-scaling line, where its value comes from, unit
#: factor: the metric in SI units divided by the factor is the number in the text). Where:
#: "metric" of the block's own characterization, "other:BLOCK:metric" of another block's, "param"
#: a parameter default (design values the text restates). Blocks with formulas only list none.
CLAIMS = {
    "crossbar": [],  # a formula in the parameters, no number
    "current_neuron": [("0.42 uA per unit z", "i_per_z_A", 1e-6), ("w_max = 4", "w_max_matched", 1),
                       ("0.25 V per unit y", "A_V", 1)],
    "diffpair_neuron": [("0.25 V per unit y", "A_V", 1)],
    "dw_synapse": [],  # the behavioural law, no number
    "gain_chain": [("2.127e6", "gain_measured", 1), ("2.127 V per uA", "transimpedance_V_per_A", 1e6),
                   ("78.3 nA", "other:voltage_neuron:i_read_per_z_A", 1e-9),
                   ("0.167 V per unit z", "z_volts", 1), ("+0.6 V", "param:vdd", 1)],
    "gilbert_multiplier": [("0.25 V per unit by default", "input_full_scale_V", 1),
                           ("K about 1.60 /V", "K_per_V", 1),
                           ("0.100 V per unit x times unit y", "full_scale_output_V", 1)],
    "opfree_feedback": [("y: V(yp)-V(yn) = 0.25 V/unit", "param:y_scale_v", 1),
                        ("Y: V(ytgt) = 0.25 V/unit", "param:ytgt_scale_v", 1),
                        ("x: V(x_k) = 0.25 V/unit", "param:x_scale_v", 1), ("vone +0.232 V", "param:v_one", 1)],
    "opamp": [],  # supplies are the harness's, checked by the opamp tests
    "opamp_macro": [],
    "rload_front_end": [("78.3 nA per unit z", "current_per_z_A", 1e-9), ("v_source 1 mV", "v_source_V", 1e-3),
                        ("0.1240 of it", "share_into_r_load", 1), ("G_col 7.0657 S", "g_col_S", 1),
                        ("0.25 V per unit y", "A_V", 1)],
    "sgd_feedback": [("y_scale_v y (0.25 V/unit)", "param:y_scale_v", 1),
                     ("dw_scale_v dw_n0 (4 V/unit", "param:dw_scale_v", 1)],
    "subtractor": [("G = 1 at defaults", "gain_measured", 1), ("+-v_fs = +-0.2 V", "param:v_fs", 1),
                   ("= 0.4 V", "full_scale_V", 1)],
    "vg_front_end": [("G_in 16.124 S", "g_in_S", 1), ("mirror_gain 1.0617", "mirror_gain", 1),
                     ("0.003577 A/A", "transfer_dc", 1), ("G_col 7.0657 S", "g_col_S", 1)],
    "voltage_neuron": [("78.3 nA per unit z", "i_read_per_z_A", 1e-9), ("w_max = 21.5415", "param:w_max", 1),
                       ("(1.064 V/uA at defaults)", "chain_gain", 1e6), ("0.25 V per unit y", "A_V", 1)],
}


def stated(text: str) -> tuple[float, float]:
    """The first number in ``text`` and half a unit of its last digit."""
    m = _NUMBER.search(text)
    assert m, f"no number in {text!r}"
    decimals = len(m.group(1) or "")
    exponent = int(m.group(2) or 0)
    return float(m.group(0)), 0.5 * 10.0 ** (exponent - decimals)


def test_every_block_with_a_signal_scaling_text_is_covered():
    have = {b.name for b in all_blocks() if b.signal_scaling}
    assert have == set(CLAIMS), "add the new block's signal-scaling claims to CLAIMS"
    for block, claims in CLAIMS.items():
        for snippet, _, _ in claims:
            assert snippet in get_block(block).signal_scaling, f"{block}: {snippet!r} is no longer in its text"


@pytest.mark.parametrize("block", sorted(b for b, c in CLAIMS.items() if c))
def test_signal_scaling_agrees_with_the_characterization(block, default_characterization):
    res = default_characterization(block)
    metrics = dict(res.metrics)
    if block == "gain_chain":  # V per unit z: the chain's gain times the read current per unit z
        metrics["z_volts"] = res.metrics["gain_measured"] * default_characterization(
            "voltage_neuron").metrics["i_read_per_z_A"]
    for snippet, where, factor in CLAIMS[block]:
        number, half_unit = stated(snippet)
        if where.startswith("param:"):
            actual = get_block(block).schema[where[6:]].default
        elif where.startswith("other:"):
            _, other, metric = where.split(":")
            actual = default_characterization(other).metrics[metric]
        else:
            actual = metrics[where]
        value = abs(actual) / factor
        assert abs(value - abs(number)) <= half_unit * (1 + 1e-9), (
            f"{block}: the text says {snippet!r} ({number:g} +- {half_unit:g}); measured {value:.6g}")
