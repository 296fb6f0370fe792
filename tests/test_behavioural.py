"""Extraction of the neuron + sgd_feedback behavioural tables (cosim.cosimulation.behavioural), ngspice DC."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.cosimulation.behavioural import CircuitModel, ExtractionSpec, cache_path, fit_quadratic, load_or_extract
from circuits.device import PAPER
from circuits.hardware import HardwareModel

W_MAX = 21.54153507143805  # the golden w_max: the voltage neuron's trim is calibrated for it
SPEC = ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    cache = tmp_path_factory.mktemp("behavioural")
    m, cached = load_or_extract(SPEC, cache=cache)
    assert not cached
    return m, cache


def test_grid_and_scales(model):
    m, _ = model
    assert m.z.shape == (49,) and np.allclose(np.diff(m.z), 0.5)
    assert m.i_write_per_dw_A == pytest.approx(float(HardwareModel(W_MAX).i_write_A(1.0, "0.5ns")), rel=1e-12)
    assert m.meta["i_read_per_z_A"] == pytest.approx(PAPER.V_source_V * PAPER.conductance_scale_S(W_MAX))
    # the extra feedback copies do not load the neuron: their bias writes agree to 1 pA
    assert m.meta["bias_copy_spread_A"] < 1e-12


def test_neuron_table_follows_eq9(model):
    m, _ = model
    y_a = np.tanh(m.z / 2)
    # monotone transfer; within 0.06 of eq. 9 (the block's 1.9 % swing deviation plus the
    # 4.6 mV offset the feedback's followers add by loading its 50 k outputs, y(0) = 0.019)
    assert np.all(np.diff(m.y) > 0)
    assert np.max(np.abs(m.y - y_a)) < 0.06
    assert np.max(np.abs(m.y - y_a)) > 0.005  # it is a circuit, not the formula


def test_feedback_tables_match_the_analytic_update_near_zero(model):
    m, _ = model
    fs = m.full_scale_A
    near = np.abs(m.z) <= 2.0
    for j, Y in enumerate((-1.0, 1.0)):
        i_a = m.i_write_per_dw_A * m.analytic_dw(m.z, Y)
        err = np.abs(m.i_bias_A[j] - i_a)[near] / fs
        # sgd_feedback alone: 1.2 % FS; with the neuron's y error (<= 0.05 here) up to about 8 % FS
        assert err.max() < 0.10
        # and the input at x = 1 writes about the bias current (same dw through another path)
        assert np.max(np.abs(m.i_input_A[j, near, -1] - m.i_bias_A[j, near])) / fs < 0.05
    # write at x = 0: the op-amp offsets are trimmed (sgd_feedback v_trim_*), so a zero input
    # gets almost nothing (measured 0.002 % of FS; 0.81 % untrimmed, which ruined training)
    assert m.meta["fit"]["input_offset_x0_max_pct_fs"] < 0.05


def test_quadratic_x_model_residual(model):
    m, _ = model
    fit = m.meta["fit"]
    # the Gilbert cell's x-nonlinearity is visible in a linear fit, a quadratic captures it
    assert fit["quadratic_fit_max_residual_pct_fs"] < 0.2
    assert fit["linear_fit_max_residual_pct_fs"] > 2 * fit["quadratic_fit_max_residual_pct_fs"]
    # the model reproduces the simulated levels to that residual
    for j, Y in enumerate((-1.0, 1.0)):
        pred = m.i_input_of(m.z[:, None], Y, m.x_levels[None, :])
        assert np.max(np.abs(pred - m.i_input_A[j])) <= fit["quadratic_fit_max_residual_pct_fs"] / 100 * m.full_scale_A * 1.0001


def test_cache_roundtrip_and_key(model, tmp_path):
    m, cache = model
    again, cached = load_or_extract(SPEC, cache=cache)
    assert cached
    for name in ("z", "y", "i_bias_A", "i_input_A", "coef_A"):
        assert np.array_equal(getattr(again, name), getattr(m, name))
    assert again.meta["key"] == m.meta["key"]
    # another w_max or pulse is another entry
    assert cache_path(ExtractionSpec(w_max=10.0, z_max=12.0, n_z=49), cache) != cache_path(SPEC, cache)
    assert cache_path(ExtractionSpec(w_max=W_MAX, pulse="5ns", z_max=12.0, n_z=49), cache) != cache_path(SPEC, cache)
    path = m.save(tmp_path / "m.npz")
    assert np.array_equal(CircuitModel.load(path).kernel_tables()[2], m.kernel_tables()[2])


def test_kernel_tables_are_the_model_in_weight_units(model):
    m, _ = model
    z0, inv_dz, T = m.kernel_tables()
    assert z0 == m.z[0] and inv_dz == pytest.approx(2.0)
    assert np.allclose(T[:, 1, 0] * m.i_write_per_dw_A, m.i_bias_A[1], rtol=1e-12, atol=0)
    assert np.allclose(T[:, 0, 1:] * m.i_write_per_dw_A, m.coef_A[0], rtol=1e-12, atol=0)


def test_fit_quadratic_recovers_a_quadratic():
    x = np.linspace(0, 1, 12)
    c = np.array([[[1.0, -2.0, 0.5]]])
    data = c[..., 0:1] + c[..., 1:2] * x + c[..., 2:3] * x ** 2
    assert np.allclose(fit_quadratic(x, data), c, atol=1e-12)


def test_bad_spec_is_refused():
    from circuits.errors import InputError

    with pytest.raises(InputError):
        ExtractionSpec(w_max=-1.0)
    with pytest.raises(InputError):
        ExtractionSpec(w_max=1.0, neuron="optical")
    with pytest.raises(InputError):
        ExtractionSpec(w_max=1.0, pulse="1ns")
