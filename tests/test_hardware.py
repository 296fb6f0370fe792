"""Device constants and the analytic hardware mapping (eqs 1, 3-9, 13-15) against hand values."""

from __future__ import annotations

import numpy as np
import pytest

from circuits.device import PAPER, PULSE_WIDTHS_S, DeviceConstants
from circuits.errors import InputError
from circuits.hardware import HardwareModel
from cosim.training.summary import energy_summary


def test_conductances_against_hand_values():
    area = 500e-9 * 50e-9
    assert PAPER.area_m2 == pytest.approx(2.5e-14, rel=1e-15)
    assert PAPER.C_max_S == pytest.approx(1 / (4.04e-12 / area), rel=1e-14)  # 1/161.6 Ohm
    assert PAPER.C_max_S == pytest.approx(6.188118811881188e-3, rel=1e-12)
    assert PAPER.C_min_S == pytest.approx(PAPER.C_max_S / 2.2, rel=1e-14)
    assert PAPER.C_parallel_S == pytest.approx((PAPER.C_max_S + PAPER.C_min_S) / 2, rel=1e-14)
    assert PAPER.conductance_from_magnetisation_S(-1.0) == pytest.approx(PAPER.C_max_S)
    assert PAPER.conductance_from_magnetisation_S(1.0) == pytest.approx(PAPER.C_min_S)


def test_di_dC_units_and_the_400uA_statement():
    assert PAPER.di_dC_A_per_S("0.5ns") == pytest.approx(-0.21, rel=1e-14)  # -2.1e5 uA*Ohm
    assert PAPER.di_dC_A_per_S("5ns") == pytest.approx(6e-3, rel=1e-14)  # 6e3 uA*Ohm
    # C_max -> C_min with 0.5 ns: +709 uA (the paper: about +400 uA from the centre to an
    # edge, i.e. ~800 uA edge to edge; ours is 354 uA centre to edge, 11 % below)
    i = PAPER.edge_to_edge_current_A("0.5ns")
    assert i == pytest.approx(0.21 * (PAPER.C_max_S - PAPER.C_min_S), rel=1e-14)
    assert 700e-6 < i < 720e-6
    assert PULSE_WIDTHS_S == {"0.5ns": 0.5e-9, "5ns": 5e-9}
    with pytest.raises(InputError, match="pulse width"):
        PAPER.di_dC_A_per_S("1ns")


def test_gain_of_eq8():
    # the paper's 42000 corresponds to w_max = 0.425
    hw = HardwareModel(0.425)
    assert hw.gain_eq8 == pytest.approx(2 * 0.425 / (1e-3 * (PAPER.C_max_S - PAPER.C_min_S) * 6),
                                        rel=1e-14)
    assert hw.gain_eq8 == pytest.approx(42000, rel=0.01)
    assert HardwareModel(2.0).gain_eq8 == pytest.approx(hw.gain_eq8 * 2.0 / 0.425)


def test_read_path_eqs_3_to_9_are_consistent():
    rng = np.random.default_rng(0)
    w_max = 3.0
    W = rng.uniform(-w_max, w_max, size=(10, 785))
    x = rng.random(784)
    hw = HardwareModel(w_max)
    C = hw.conductance_S(W)
    assert np.all(C >= PAPER.C_min_S - 1e-18) and np.all(C <= PAPER.C_max_S + 1e-18)
    assert hw.conductance_S(w_max) == pytest.approx(PAPER.C_max_S)
    z = W @ np.concatenate([[1.0], x])
    np.testing.assert_allclose(hw.read_current_from_conductances_A(C, x), hw.read_current_A(z),
                               rtol=1e-9)
    for lam in (1.0, 2.0):
        hw = HardwareModel(w_max, lam=lam)
        y = hw.neuron_V(hw.v_read_V(hw.read_current_A(z)))
        np.testing.assert_allclose(y, 2 / (1 + np.exp(-lam * z)) - 1, rtol=1e-12, atol=1e-15)


def test_write_path_and_energy_eqs_13_to_15():
    hw = HardwareModel(2.0)
    scale = (PAPER.C_max_S - PAPER.C_min_S) / 4.0
    assert hw.delta_C_S(0.1) == pytest.approx(0.1 * scale)
    assert hw.i_write_A(0.1, "0.5ns") == pytest.approx(-0.21 * 0.1 * scale)
    # E = i^2 R t by hand: 100 uA, 100 Ohm, 0.5 ns -> 5e-16 J
    assert hw.write_energy_J(100e-6, "0.5ns") == pytest.approx(5e-16, rel=1e-12)
    assert hw.write_energy_J(100e-6, "5ns") == pytest.approx(5e-15, rel=1e-12)
    dw = np.random.default_rng(1).normal(0, 0.01, size=(7, 10, 785))
    for pulse in PULSE_WIDTHS_S:
        direct = hw.write_energy_J(hw.i_write_A(dw, pulse), pulse).sum()
        assert hw.energy_from_sumsq_dw_J((dw ** 2).sum(), pulse) == pytest.approx(direct, rel=1e-12)
    summary = energy_summary(hw, np.array([1.0, 2.0]), np.full((10, 785), 3.0 / 7850))
    ratio = summary["total"]["0.5ns"] / summary["total"]["5ns"]
    assert ratio == pytest.approx((0.21 / 6e-3) ** 2 / 10, rel=1e-12)  # 122.5
    assert summary["per_synapse_mean"]["5ns"] == pytest.approx(summary["total"]["5ns"] / 7850)
    assert summary["per_synapse"]["0.5ns"].sum() == pytest.approx(summary["total"]["0.5ns"])


def test_bad_device_values():
    with pytest.raises(InputError, match="TMR"):
        DeviceConstants(TMR=0.0)
    with pytest.raises(InputError, match="RA_ohm_m2"):
        DeviceConstants(RA_ohm_m2=-1.0)
    with pytest.raises(InputError, match="w_max"):
        HardwareModel(0.0)


def test_column_conductance_is_the_sum_of_every_cell():
    """G_col = sum over the rows of C_nm + C_parallel: 7.0657 S at zero weights, 5.74..8.39 S at the bounds."""
    from circuits.hardware import CROSSBAR_ROWS

    rng = np.random.default_rng(1)
    w_max = 21.5415
    hw = HardwareModel(w_max)
    W = rng.uniform(-w_max, w_max, size=CROSSBAR_ROWS)
    assert hw.column_conductance_S(W.sum()) == pytest.approx(np.sum(hw.conductance_S(W) + PAPER.C_parallel_S),
                                                             rel=1e-12)
    assert CROSSBAR_ROWS == 785
    assert hw.column_conductance_S(0.0) == pytest.approx(7.0657, abs=1e-4)
    # all weights at -w_max: every weight cell at C_min, plus its C_parallel
    assert hw.column_conductance_S(-w_max * CROSSBAR_ROWS) == pytest.approx(
        CROSSBAR_ROWS * (PAPER.C_min_S + PAPER.C_parallel_S), rel=1e-12)
    assert hw.column_conductance_S(-w_max * CROSSBAR_ROWS) == pytest.approx(5.741, abs=1e-3)
    assert hw.column_conductance_S(w_max * CROSSBAR_ROWS) == pytest.approx(8.391, abs=1e-3)
    assert hw.column_conductance_S(0.0, n_rows=3) == pytest.approx(6 * PAPER.C_parallel_S, rel=1e-14)
