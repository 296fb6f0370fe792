"""``opfree_feedback``'s per-instance calibration (``tb_calibrate``; cosim.characterize.opfree_calibration).

Tolerance: the block's own checks, write errors within 5 % of full scale on the DC (y, Y, x) grid. Measured:
nominal 1.14 / 1.13 % (bias / inputs) calibrated, against 1.46 / 1.45 % with the tuned nominal trims, every
port trim within 1.3 mV; Monte-Carlo draw 1 (1 x Pelgrom) 1.28 / 1.86 % calibrated with 14-bit trims (1.51 /
1.56 % ideal), where its writes at the calibration states are off by 7 x full scale before it. The 100-draw
yield (100 %) is the committed sweep's (tests/test_opfree_feedback.py).
"""

import numpy as np
import pytest

from circuits.errors import ParameterError
from circuits.feedback_contract import write_full_scale_A
from circuits.registry import get_block
from cosim.characterize import characterize
from cosim.characterize.opfree_calibration import (STATES, calibration_circuit, measure_writes, quantize,
                                                   sensed_mask, targets, trim_metric, trim_names)

PELGROM = {"avt_n": 3.5, "avt_p": 3.5, "abeta_n": 1.0, "abeta_p": 1.0}


@pytest.mark.parametrize("overrides, message", [
    ({"tb_calibrate": 0.5}, "tb_calibrate must be an integer"),
    ({"tb_trim_bits": 8}, "tb_trim_bits rounds the calibration's trims: it needs tb_calibrate = 1"),
    ({"tb_calibrate": 1, "n_inputs": 0}, "tb_calibrate = 1 needs n_inputs >= 1"),
    ({"tb_calibrate": 2}, "tb_calibrate"),
    ({"g_trim_x1": 0.6, "n_inputs": 1}, "g_trim_x1"),
    # a gain trim that asks the divider for more than it passes (r_ser < 0) names itself
    ({"i_write_per_dw_a": -2e-5, "g_trim_bias": 0.5}, r"\(1 \+ g_trim_bias\).*lower \|i_write_per_dw_a\| or g_trim_bias"),
    ({"i_write_per_dw_a": -4e-5, "n_inputs": 2, "g_trim_bias": -0.5, "g_trim_x2": 0.5}, "write stage 2.s"),
    ({"i_write_per_dw_a": -1e-4}, "more than the divider passes"),
])
def test_bad_calibration_parameters_are_refused(overrides, message):
    with pytest.raises(ParameterError, match=message):
        get_block("opfree_feedback").resolve(overrides)


def test_quantize_rounds_to_the_dacs_codes_and_clips():
    assert quantize(0.0123, -0.3, 0.3, 14) == pytest.approx(-0.3 + round(0.3123 / (0.6 / 16383)) * 0.6 / 16383)
    assert quantize(5.0, -0.3, 0.3, 4) == 0.3 and quantize(-5.0, -0.3, 0.3, 4) == -0.3
    assert abs(quantize(0.01, -0.3, 0.3, 14) - 0.01) <= 0.6 / 16383 / 2


def test_sampled_root_near_picks_the_crossing_nearest_the_present_value():
    """The second start's nulls take the crossing nearest the trim's value, not the one where |f| is smallest
    (a pair saturating far out can touch 0 again)."""
    from cosim.characterize.measures import sampled_root

    v = np.linspace(-0.3, 0.3, 7)  # crossings between -0.2 and -0.1 (f = 0 at -0.15) and at 0.3 (f touches 0)
    f = np.array([1.0, 0.5, -0.5, -1.0, -0.9, -0.1, 0.0])
    assert sampled_root(v, f) == (pytest.approx(0.3), True)  # the exact zero at the end has the smallest |f|
    assert sampled_root(v, f, near=-0.1) == (pytest.approx(-0.15), True)
    assert sampled_root(v, np.ones(7), near=0.0) == (pytest.approx(0.3), False)  # no crossing: an end


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_the_calibration_senses_at_least_as_many_writes_as_it_has_trims(n):
    """6 + 4 n trims; the zero-write states sense 4 bias and 3 n input writes, each reference-write state all
    n + 1 writes: a least-squares fit."""
    assert len(trim_names(n)) == 6 + 4 * n
    references = sum(1 for s in STATES if s.sensed == ("bias", "inputs") and s.name != "zero")
    assert references == 8
    assert sensed_mask(n).sum() == 4 + 3 * n + references * (n + 1) > len(trim_names(n))
    v = get_block("opfree_feedback").resolve({"n_inputs": n})
    t = targets(v)
    gain = [s.name for s in STATES].index("gain")
    assert t[gain] == pytest.approx([v["i_write_per_dw_a"] * v["eta_lambda_half"]] * (n + 1))
    assert np.all(t[[s.name for s in STATES].index("zero")] == 0)
    deck = calibration_circuit(v)
    assert "xd0 " in deck and "pwl(v(st), 0, " in deck  # the testbench copy's name: the same draws


def test_nominal_instance_calibrates_within_the_blocks_checks(shared_engine):
    result = characterize("opfree_feedback", shared_engine, {"tb_calibrate": 1})
    m = result.metrics
    assert result.ok, [c for c in result.checks if not c.ok]
    assert m["bias_max_error_pct_fs"] <= 5.0 and m["inputs_max_error_pct_fs"] <= 5.0
    assert m["calibration_residual_max_pct_fs"] <= 2.5  # measured 1.74: a least-squares fit over 14 states
    assert m["calibration_trims_at_limit"] == 0
    # the nominal circuit needs small trims only (its own tuning is near the calibration's fit)
    assert all(abs(m[trim_metric(name)]) < 5e-3 for name in trim_names(3) if name.startswith("v_trim"))


def test_a_mismatched_instance_is_calibrated_back_within_five_percent(shared_engine):
    """Draw 1 at 1 x Pelgrom: 7 x full scale off at the calibration states before; within the block's 5 % after,
    with 14-bit trim DACs (the trims are then on their codes)."""
    from cosim.sweep.worker import PointEngine

    engine = PointEngine(shared_engine, {"model": PELGROM, "seed": 1}, 120.0)
    block = get_block("opfree_feedback")
    v = block.resolve({"n_inputs": 3})
    fs = write_full_scale_A(v)
    before = np.max(np.abs(measure_writes(engine, v) - targets(v))) / fs
    assert before > 3.0
    result = characterize("opfree_feedback", engine, {"tb_calibrate": 1, "tb_trim_bits": 14})
    m = result.metrics
    assert m["bias_max_error_pct_fs"] <= 5.0 and m["inputs_max_error_pct_fs"] <= 5.0, m
    for name in trim_names(3):
        p = block.schema[name]
        value = m[trim_metric(name)]
        assert value == pytest.approx(quantize(value, p.min, p.max, 14), abs=1e-15)
    assert "offset_trim_bias_solved_A" not in m  # the nominal output-trim solve is not reported: not run
