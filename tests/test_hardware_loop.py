"""Circuit-in-the-loop training (cosim.circuit_training.loop): ideal limit, device law, lazy kernel, table, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cosim.cosimulation.behavioural import CircuitModel
from cosim.circuit_training.loop import (DeviceArrays, HardwareSpec, NONIDEALITIES, single_effect_configs, table_specs,
                                 train_hardware)
from cosim.training.reference import TrainConfig, train
from cosim.devices.synapse import SynapseArray, SynapseDeviceConfig, get_preset
from tests._mnist import mnist_dir, synthetic_images

PAPER_DEV = get_preset("paper")


def _data(n_train=120, n_test=60, seed=0):
    rng = np.random.default_rng(seed)
    ytr = rng.integers(0, 10, n_train)
    yte = rng.integers(0, 10, n_test)
    x = synthetic_images(ytr, seed + 1).reshape(n_train, -1) / 255.0
    xt = synthetic_images(yte, seed + 2).reshape(n_test, -1) / 255.0
    return x, ytr, xt, yte


def _toy_circuits(offset=2e-3, gain_err=0.03, nz=81) -> CircuitModel:
    """A circuit model without ngspice: the analytic update with a gain error, a y error
    and an offset at x = 0 (sizes like the extracted ones), to test the kernels."""
    z = np.linspace(-20, 20, nz)
    k = -1.6e-5
    y = np.tanh(z / 2) * 1.01 + 0.01
    eh = 0.05
    dw = np.stack([eh * (Y - y) * (1 - y * y) for Y in (-1.0, 1.0)])
    coef = np.stack([k * offset * np.ones_like(dw), k * dw * (1 + gain_err), k * 0.01 * dw], axis=-1)
    X = np.linspace(0, 1, 12)
    i_in = coef[..., :1] + coef[..., 1:2] * X + coef[..., 2:3] * X ** 2
    return CircuitModel(z=z, y=y, i_bias_A=k * dw, x_levels=X, i_input_A=i_in, coef_A=coef,
                        i_write_per_dw_A=k, eta_lambda_half=eh, meta={"spec": {"pulse": "0.5ns"}})


# ------------------------------------------------------------------ the ideal limit

@pytest.mark.slow
def test_every_nonideality_off_is_the_reference_bit_for_bit():
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=3)
    ref = train(x, y, xt, yt, cfg)
    hw = train_hardware(x, y, xt, yt, cfg, HardwareSpec("ideal", None, PAPER_DEV), ref.w_max)
    assert np.array_equal(hw.weights, ref.weights)  # same arithmetic, bounds never reached
    assert hw.train_accuracy == ref.train_accuracy and hw.test_accuracy == ref.test_accuracy
    # energy bookkeeping: per synapse it is summed pulse by pulse (reference: one product per
    # sample), so rounding differs; 1e-12 relative is far above that rounding (~1e-15)
    assert np.allclose(hw.sumsq_dw_per_epoch, ref.sumsq_dw_per_epoch, rtol=1e-12, atol=0)
    assert np.allclose(hw.sumsq_dw_per_synapse, ref.sumsq_dw_per_synapse, rtol=1e-12, atol=1e-300)
    assert hw.clipped_per_epoch.sum() == 0
    # an explicitly "all zero" config is the same as the paper preset
    zero = SynapseDeviceConfig(name="zero", n_states=None, edge_nonlinearity=0.0, asymmetry=0.0)
    hw0 = train_hardware(x, y, xt, yt, cfg, HardwareSpec("zero", None, zero), ref.w_max)
    assert np.array_equal(hw0.weights, ref.weights)


def test_smaller_w_max_clips_at_the_edges():
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=2)
    ref = train(x, y, xt, yt, cfg)
    hw = train_hardware(x, y, xt, yt, cfg, HardwareSpec("edges", None, PAPER_DEV), 0.5 * ref.w_max)
    assert hw.clipped_per_epoch.sum() > 0
    assert np.max(np.abs(hw.weights)) <= 0.5 * ref.w_max * (1 + 1e-15)


# ------------------------------------------------------------------ the device law vs cosim.devices.synapse

@pytest.mark.parametrize("cfg", [
    SynapseDeviceConfig(name="asym", asymmetry=0.3),
    SynapseDeviceConfig(name="edge", edge_nonlinearity=1.0),
    SynapseDeviceConfig(name="notch", n_states=5),
    SynapseDeviceConfig(name="d2d", d2d_didc_rel=0.05, d2d_range_rel=0.05),
    SynapseDeviceConfig(name="mix", n_states=32, edge_nonlinearity=0.5, asymmetry=0.1, d2d_didc_rel=0.05,
                        d2d_range_rel=0.05),
], ids=lambda c: c.name)
def test_device_law_agrees_with_the_synapse_model(cfg):
    w_max, pulse, seed = 3.0, "0.5ns", 11
    shape = (10, 785)
    from circuits.device import PAPER

    scale = PAPER.conductance_scale_S(w_max)
    rng = np.random.default_rng(5)
    w0 = rng.uniform(-w_max, w_max, shape)
    arr = SynapseArray(shape, cfg, pulse, seed=seed)
    arr.set_weights(w0, w_max)
    dev = DeviceArrays.build(cfg, w_max, pulse, shape, seed=seed)
    W = dev.initial(w0)
    # same start (clipped and snapped alike); 1e-12 weight units is ~1e3 ulp of |w| <= 3
    assert np.allclose(W.T, arr.weights(w_max), rtol=0, atol=1e-12)
    k = PAPER.di_dC_A_per_S(pulse) * scale  # i_write per unit dw (eq. 14)
    for step in range(20):
        dw = rng.normal(0, 0.3, shape) * (rng.random(shape) < 0.7)
        arr.write(k * dw)
        dev.write(W, dw.T)
        # the numpy model works in S (offset from C_parallel), the kernel in weight units:
        # same law, rounding apart (a notch decision flipping at a tie would show as a level)
        assert np.allclose(W.T, arr.weights(w_max), rtol=0, atol=1e-11), step


def test_cycle_noise_statistics_agree_with_the_synapse_model():
    cfg = SynapseDeviceConfig(name="cyc", cycle_noise_rel=0.1)
    w_max, pulse, n = 3.0, "0.5ns", (200, 100)
    from circuits.device import PAPER

    k = PAPER.di_dC_A_per_S(pulse) * PAPER.conductance_scale_S(w_max)
    arr = SynapseArray(n, cfg, pulse, seed=1)
    arr.set_weights(0.0, w_max)
    dev = DeviceArrays.build(cfg, w_max, pulse, n, seed=1)
    W = dev.initial(np.zeros(n))
    arr.write(k * 0.2 * np.ones(n))
    from cosim.circuit_training.kernels import seed_kernel_rng

    seed_kernel_rng(3)
    dev.write(W, 0.2 * np.ones(n[::-1]))
    a, b = arr.weights(w_max).ravel() / 0.2, W.ravel() / 0.2
    # 20000 draws: mean 1 +- 0.1/sqrt(2e4) = 7e-4 (5 sigma = 0.0035), std 0.1 +- 0.0005 (5 sigma 0.0025)
    for v in (a, b):
        assert abs(v.mean() - 1) < 0.0035 and abs(v.std() - 0.1) < 0.0025
    assert not np.array_equal(a, b)  # different generators (documented)


# ------------------------------------------------------------------ circuits: lazy vs dense kernel

@pytest.mark.parametrize("w_max_factor", [1.0, 0.2])
def test_lazy_offset_kernel_equals_the_dense_one(w_max_factor):
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=2)
    ref = train(x, y, xt, yt, cfg)
    model = _toy_circuits()
    spec = HardwareSpec("c", model, PAPER_DEV)
    w_max = w_max_factor * ref.w_max
    lazy = train_hardware(x, y, xt, yt, cfg, spec, w_max, lazy=True)
    dense = train_hardware(x, y, xt, yt, cfg, spec, w_max, lazy=False)
    # same pulses, the offsets of a gap added at once instead of one by one: rounding only
    # (2 epochs of 120 samples: the chaotic growth stays far below 1e-9)
    assert np.allclose(lazy.weights, dense.weights, rtol=0, atol=1e-9)
    assert np.allclose(lazy.sumsq_dw_per_epoch, dense.sumsq_dw_per_epoch, rtol=1e-9)
    assert np.allclose(lazy.sumsq_dw_per_synapse, dense.sumsq_dw_per_synapse, rtol=1e-9, atol=1e-18)
    # the offsets really act on the zero inputs: without them the weights differ
    no_off = train_hardware(x, y, xt, yt, cfg, HardwareSpec("c", _toy_circuits(offset=0.0), PAPER_DEV), w_max)
    assert np.max(np.abs(no_off.weights - dense.weights)) > 1e-3
    if w_max_factor < 1:
        assert dense.clipped_per_epoch.sum() > 0 and np.isclose(np.abs(dense.weights).max(), w_max)


def test_circuits_change_the_training_and_energy_counts_every_pulse():
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=2)
    ref = train(x, y, xt, yt, cfg)
    hw = train_hardware(x, y, xt, yt, cfg, HardwareSpec("c", _toy_circuits(offset=0.0, gain_err=0.0), PAPER_DEV),
                        ref.w_max, lazy=False)
    assert not np.array_equal(hw.weights, ref.weights)
    # with no offset only the non-zero inputs are written: energy close to the ideal's
    assert hw.sumsq_dw_per_epoch[0] == pytest.approx(ref.sumsq_dw_per_epoch[0], rel=0.2)
    off = train_hardware(x, y, xt, yt, cfg, HardwareSpec("c", _toy_circuits(offset=2e-3), PAPER_DEV), ref.w_max)
    # 665 zero inputs x 10 outputs x (2e-3)^2 per sample, on top
    assert off.sumsq_dw_per_epoch[0] > hw.sumsq_dw_per_epoch[0] + 0.5 * 120 * 6000 * 4e-6


def test_determinism_with_a_seed():
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=2)
    noisy = get_preset("noisy")
    spec = HardwareSpec("n", _toy_circuits(), noisy)
    a = train_hardware(x, y, xt, yt, cfg, spec, 2.0, device_seed=4)
    b = train_hardware(x, y, xt, yt, cfg, spec, 2.0, device_seed=4)
    c = train_hardware(x, y, xt, yt, cfg, spec, 2.0, device_seed=5)
    assert np.array_equal(a.weights, b.weights) and a.test_accuracy == b.test_accuracy
    assert not np.array_equal(a.weights, c.weights)


# ------------------------------------------------------------------ the table

def test_table_rows():
    preset = get_preset("all_effects")
    specs = table_specs(object(), preset, "0.5ns")
    labels = [s.label for s in specs]
    assert labels[0] == "circuits only" and specs[0].device_config.is_ideal and specs[0].circuits is not None
    singles = [s for s in specs if s.label.startswith("devices only:") and "all" not in s.label]
    assert len(singles) == len(NONIDEALITIES)  # all_effects has every effect on
    for s in singles:
        on = [f for f in NONIDEALITIES if getattr(s.device_config, f) not in (None, 0, 0.0)]
        assert len(on) == 1 and s.circuits is None
    assert labels[-2] == "devices only: all (all_effects)" and specs[-2].device_config == preset
    assert labels[-1] == "circuits and devices (all_effects)" and specs[-1].circuits is not None
    assert len(single_effect_configs(get_preset("paper"))) == 0


@pytest.mark.slow
def test_cli_short_run_writes_the_reference_outputs_and_the_table(tmp_path, monkeypatch):
    d = mnist_dir()
    from cosim.cli import main

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    code = main(["train", "--mnist", str(d), "--hardware", "circuits,devices", "--device-preset", "noisy",
                 "--epochs", "2", "--n-train", "300", "--n-test", "300", "--w-max", "21.54153507143805",
                 "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "train.json").read_text())
    ideal = json.loads((out / "ideal" / "train.json").read_text())
    for key in ideal:  # the reference's keys, plus the hardware section
        assert key in summary
    assert len(summary["train_accuracy"]) == 2 and summary["hardware"]["row"] == "circuits and devices (noisy)"
    for name in ("fig6_accuracy.png", "fig8_energy.png", "hardware_table.png", "hardware_table.md",
                 "energy_per_synapse_J.npz", "epochs.csv", "ideal/epochs.csv", "energy.csv", "energy.json",
                 "fig8_breakdown.png"):
        assert (out / name).stat().st_size > 0
    epochs = (out / "epochs.csv").read_text().splitlines()
    assert epochs[0].startswith("epoch,train_accuracy [%],test_accuracy [%],ideal_train_accuracy [%]")
    assert len(epochs) == 3
    # the energy by term of the run's own configuration (voltage neuron at 0.5 ns), per epoch
    energy = json.loads((out / "energy.json").read_text())
    assert [b["pulse"] for b in energy["breakdowns"]] == ["0.5ns"]
    assert len((out / "energy.csv").read_text().splitlines()) == 1 + 2
    assert summary["hardware"]["energy_breakdown"]["total_J"]["feedback"] > 0
    table = json.loads((out / "hardware_table.json").read_text())
    rows = [r["row"] for r in table["rows"]]
    assert rows[0] == "ideal" and rows[1] == "circuits only" and rows[-1] == "circuits and devices (noisy)"
    assert "devices only: all (noisy)" in rows
    assert sum(r.startswith("devices only: ") for r in rows) == 5  # 4 effects of 'noisy' + all
    assert all(0.0 <= r["final_test_accuracy"] <= 1.0 and r["energy_total_J"] > 0 for r in table["rows"])
    assert table["meta"]["circuit_model"]["fit"]["quadratic_fit_max_residual_pct_fs"] < 0.2
