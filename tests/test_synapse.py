"""Behavioural DW synapse model (cosim.devices.synapse): eq. 1, bounds, notches, nonlinearity, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from circuits.device import PAPER, PULSE_WIDTHS_S
from circuits.errors import InputError
from circuits.hardware import HardwareModel
from cosim.devices.synapse import (SynapseArray, SynapseDeviceConfig, get_preset, load_presets,
                           parse_presets)

SHAPE = (10, 785)
HALF = 0.5 * (PAPER.C_max_S - PAPER.C_min_S)


def test_presets_load_and_paper_is_ideal():
    presets = load_presets()
    assert {"paper", "notched5", "edge_nonlinear", "noisy", "all_effects"} <= set(presets)
    assert presets["paper"].is_ideal
    for name, cfg in presets.items():
        assert cfg.name == name
        assert cfg.source, f"preset {name} must say where its numbers come from"
        if name != "paper":
            assert not cfg.is_ideal
    assert get_preset("notched5").n_states == 5
    with pytest.raises(InputError, match="allowed.*paper"):
        get_preset("nope")


def test_preset_validation():
    with pytest.raises(InputError, match="n_states"):
        SynapseDeviceConfig("x", n_states=1)
    with pytest.raises(InputError, match="cycle_noise_rel"):
        SynapseDeviceConfig("x", cycle_noise_rel=-0.1)
    with pytest.raises(InputError, match="asymmetry"):
        SynapseDeviceConfig("x", asymmetry=2.5)
    with pytest.raises(InputError, match="unknown field"):
        parse_presets({"paper": {}, "y": {"notches": 3}})
    with pytest.raises(InputError, match="every effect off"):
        parse_presets({"paper": {"read_noise_rel": 0.1}})


@pytest.mark.parametrize("pulse", list(PULSE_WIDTHS_S))
def test_paper_write_is_eq1_with_hard_bounds(pulse):
    arr = SynapseArray(SHAPE, get_preset("paper"), pulse)
    np.testing.assert_array_equal(arr.conductance_S, PAPER.C_parallel_S)  # weight 0 (eq. 3)
    didc = PAPER.di_dC_A_per_S(pulse)
    rng = np.random.default_rng(1)
    dC_want = rng.uniform(-0.3, 0.3, SHAPE) * HALF
    i = didc * dC_want
    c0 = np.array(arr.conductance_S)
    dC = arr.write(i)
    # 1e-12: multiplying by 1/(di/dC) differs from dividing by ~2 ulp of dC
    np.testing.assert_allclose(dC, i / didc, rtol=1e-12, atol=0)
    np.testing.assert_allclose(arr.conductance_S - c0, dC, rtol=1e-9, atol=1e-20)
    # drive every device far past an edge: clamped exactly at C_max / C_min
    big = didc * np.where(rng.random(SHAPE) < 0.5, 5.0, -5.0) * HALF
    c1 = np.array(arr.conductance_S)
    dC = arr.write(big)
    c = arr.conductance_S
    assert np.all(np.isclose(c, PAPER.C_max_S, rtol=1e-14, atol=0) |
                  np.isclose(c, PAPER.C_min_S, rtol=1e-14, atol=0))
    np.testing.assert_allclose(dC, c - c1, rtol=1e-12, atol=1e-20)
    # the returned dC is what was applied, not what was asked for
    assert np.all(np.abs(dC) < np.abs(big / didc))
    # a further push in the same direction moves nothing
    assert np.all(arr.write(big) == 0)


@pytest.mark.parametrize("pulse", list(PULSE_WIDTHS_S))
def test_round_trip_with_hardware_model(pulse):
    """Writing the reference's i_write_A(dw) moves weights() by exactly dw."""
    w_max = 21.5415
    hw = HardwareModel(w_max)
    arr = SynapseArray(SHAPE, get_preset("paper"), pulse)
    rng = np.random.default_rng(2)
    total = np.zeros(SHAPE)
    for _ in range(20):
        dw = rng.normal(0.0, 0.05, SHAPE)
        before = arr.weights(w_max)
        arr.write_into(hw.i_write_A(dw, pulse))
        # 1e-12 relative, as the brief asks: the state is kept as C - C_parallel
        np.testing.assert_allclose(arr.weights(w_max) - before, dw, rtol=1e-12, atol=1e-15)
        total += dw
    np.testing.assert_allclose(arr.weights(w_max), total, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(arr.conductance_S, hw.conductance_S(total), rtol=1e-13)


def test_write_into_out_and_broadcast():
    arr = SynapseArray(SHAPE, get_preset("paper"), "0.5ns")
    out = np.empty(SHAPE)
    arr.write_into(-1e-5, out)  # scalar current, broadcast to every device
    np.testing.assert_allclose(out, -1e-5 / PAPER.di_dC_A_per_S("0.5ns"), rtol=1e-12)
    with pytest.raises(ValueError):
        arr.conductance_S[0, 0] = 1.0  # read-only view: state changes only through write
    arr.conductance_S = 1.0  # whole-array assignment is clipped to the range
    np.testing.assert_allclose(arr.conductance_S, PAPER.C_max_S, rtol=1e-14)


def test_notches():
    cfg = SynapseDeviceConfig("n5", n_states=5)  # no noise, to test the levels alone
    arr = SynapseArray((1000,), cfg, "0.5ns")
    levels = PAPER.C_min_S + np.arange(5) * (PAPER.C_max_S - PAPER.C_min_S) / 4
    didc = PAPER.di_dC_A_per_S("0.5ns")
    step = (PAPER.C_max_S - PAPER.C_min_S) / 4
    np.testing.assert_allclose(arr.conductance_S, levels[2], rtol=1e-14)
    # less than half a level: lost (pinned); more than half: one level
    assert np.all(arr.write(didc * 0.49 * step) == 0)
    dC = arr.write(didc * 0.51 * step)
    np.testing.assert_allclose(dC, step, rtol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(50):
        arr.write(didc * rng.normal(0, 1.5 * step, 1000))
        c = arr.conductance_S
        dist = np.min(np.abs(c[:, None] - levels[None, :]), axis=1)
        assert np.all(dist < 1e-15)
    assert len(np.unique(np.round(arr.conductance_S / step))) == 5  # all levels visited


def test_edge_nonlinearity_law():
    nu = 1.0
    arr = SynapseArray((3,), SynapseDeviceConfig("nl", edge_nonlinearity=nu), "0.5ns",
                       conductance_S=[PAPER.C_min_S, PAPER.C_parallel_S, PAPER.C_max_S])
    didc = PAPER.di_dC_A_per_S("0.5ns")
    small = 1e-4 * HALF
    up = arr.write(np.array([1, 1, -1]) * didc * small)
    # potentiation from C_min: e^(nu/2); at the middle: 1; depression from C_max: e^(nu/2)
    np.testing.assert_allclose(up / small, [math.exp(nu / 2), 1.0, -math.exp(nu / 2)], rtol=1e-3)
    # arriving at an edge: e^(-nu/2) (rtol 1e-3: the state moved by 1e-4 of the range)
    arr.conductance_S = [PAPER.C_max_S - 1e-6 * HALF, PAPER.C_parallel_S,
                         PAPER.C_min_S + 1e-6 * HALF]
    d = arr.write(np.array([1, -1, -1]) * didc * 1e-7 * HALF)
    np.testing.assert_allclose(d / (1e-7 * HALF), [math.exp(-nu / 2), -1, -math.exp(-nu / 2)],
                               rtol=1e-3)


def test_asymmetry():
    a = 0.3
    arr = SynapseArray((2,), SynapseDeviceConfig("a", asymmetry=a), "5ns")
    didc = PAPER.di_dC_A_per_S("5ns")
    d = arr.write(np.array([1.0, -1.0]) * didc * 1e-3 * HALF)
    assert d[0] / -d[1] == pytest.approx((1 + a / 2) / (1 - a / 2), rel=1e-12)
    assert (abs(d[0]) - abs(d[1])) / (0.5 * (abs(d[0]) + abs(d[1]))) == pytest.approx(a, rel=1e-12)


def test_cycle_noise_statistics_fixed_seed():
    sigma = 0.1
    cfg = SynapseDeviceConfig("c", cycle_noise_rel=sigma)
    arr = SynapseArray(SHAPE, cfg, "0.5ns", seed=7)
    didc = PAPER.di_dC_A_per_S("0.5ns")
    nominal = 1e-3 * HALF
    rel = np.concatenate([arr.write(didc * nominal).ravel() / nominal - 1 for _ in range(4)])
    n = rel.size  # 31400
    # sampling error of a std estimate is 1/sqrt(2n) = 0.4 %: 5 % is > 10 sigma of it
    assert np.std(rel) == pytest.approx(sigma, rel=0.05)
    assert abs(np.mean(rel)) < 5 * sigma / math.sqrt(n)
    # fixed seed -> identical draws; another seed -> different
    again = SynapseArray(SHAPE, cfg, "0.5ns", seed=7)
    np.testing.assert_array_equal(again.write(didc * nominal) / nominal - 1, rel[:7850].reshape(SHAPE))
    other = SynapseArray(SHAPE, cfg, "0.5ns", seed=8)
    assert not np.array_equal(other.write(didc * nominal), again.write(didc * nominal))


def test_device_to_device_spread():
    cfg = SynapseDeviceConfig("d", d2d_didc_rel=0.05, d2d_range_rel=0.08)
    arr = SynapseArray(SHAPE, cfg, "0.5ns", seed=11)
    f_didc = arr.di_dC_A_per_S / PAPER.di_dC_A_per_S("0.5ns")
    f_range = (arr.C_max_S - arr.C_min_S) / (PAPER.C_max_S - PAPER.C_min_S)
    # clipping xi at 3 sigma shrinks the std by 1.3 %; 5 % tolerance covers that and sampling
    assert np.std(f_didc) == pytest.approx(0.05, rel=0.05)
    assert np.std(f_range) == pytest.approx(0.08, rel=0.05)
    assert np.max(np.abs(f_didc - 1)) <= 3 * 0.05 + 1e-12
    np.testing.assert_allclose(0.5 * (arr.C_max_S + arr.C_min_S), PAPER.C_parallel_S, rtol=1e-14)
    # per-device eq. 1 and per-device bounds
    dC = arr.write(1e-5)
    np.testing.assert_allclose(dC, 1e-5 / arr.di_dC_A_per_S, rtol=1e-12)
    arr.write(np.sign(arr.di_dC_A_per_S) * 1.0)  # push all far up
    np.testing.assert_allclose(arr.conductance_S, arr.C_max_S, rtol=1e-14)


def test_read_noise_statistics_and_state_untouched():
    arr = SynapseArray(SHAPE, SynapseDeviceConfig("r", read_noise_rel=0.01), "0.5ns", seed=5)
    c = np.array(arr.conductance_S)
    reads = np.stack([arr.read_S() for _ in range(4)])
    rel = reads / c - 1
    assert np.std(rel) == pytest.approx(0.01, rel=0.05)  # 31400 samples, see above
    np.testing.assert_array_equal(arr.conductance_S, c)
    ideal = SynapseArray(SHAPE, get_preset("paper"), "0.5ns")
    np.testing.assert_array_equal(ideal.read_S(), ideal.conductance_S)


@pytest.mark.parametrize("name", sorted(load_presets()))
def test_every_preset_stays_in_bounds(name):
    arr = SynapseArray((10, 50), get_preset(name), "0.5ns", seed=3)
    rng = np.random.default_rng(4)
    for _ in range(100):
        arr.write(rng.normal(0, 2e-4, (10, 50)))
        c = arr.conductance_S
        assert np.all(c >= arr.C_min_S * (1 - 1e-14)) and np.all(c <= arr.C_max_S * (1 + 1e-14))
    assert np.all(arr.read_S() > 0)

