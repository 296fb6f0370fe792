"""Analytic hardware mapping of the trained network (paper eqs 1, 3-9, 13-15).

Everything here is a linear or pointwise map of software quantities (w, z, dw)
once w_max is known; :class:`HardwareModel` binds a :class:`DeviceConstants` and
w_max and gives:

    eq. 3   C_nm  = scale * w_nm + C_parallel,   scale = (C_max - C_min)/(2 w_max)  [S]
    eq. 7   I_read_n = V_source * scale * z_n                                       [A]
            (the column's short-circuit current; its conductance G_col = 2 N C_par + scale sum w)
    eq. 8   V_read_n = G * I_read_n * R_load,    G = lambda/(V_source scale R_load lambda_c)
    eq. 9   V_neuron = 2/(1+exp(-lambda_c V_read)) - 1  (= y_n)                     [V]
    eq. 13  dC = scale * dw                                                         [S]
    eq. 14  i_write = (di/dC) * dC                                                  [A]
    eq. 15  E = i_write^2 R_write t_pulse                                           [J]
            read power of one column (rows at V_source x_m, inverted rows at -V_source x_m, eqs 3-4):
            P_rows = V_source^2 sum_m x_m^2 (C_nm + C_parallel) - V_col I_read             [W]

Energy of a whole run is computed from the sum of dw^2 (the reference kernel
accumulates it): E = (di/dC * scale)^2 * R_write * t_pulse * sum dw^2
(:func:`cosim.training.summary.energy_summary`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from circuits.device import PAPER, W_MAX_GOLDEN, DeviceConstants, check_w_max

#: Crossbar rows of one output node: the 784 pixel inputs plus the bias row (x_0 = 1).
CROSSBAR_ROWS = 785


@dataclass(frozen=True)
class HardwareModel:
    w_max: float
    device: DeviceConstants = PAPER
    lam: float = 1.0  # the algorithm's lambda (eq. 2)

    def __post_init__(self) -> None:
        check_w_max(self.w_max)

    @property
    def scale_S(self) -> float:
        """Eq. 3 slope: siemens per unit weight."""
        return self.device.conductance_scale_S(self.w_max)

    @property
    def gain_eq8(self) -> float:
        return self.device.gain_eq8(self.w_max, self.lam)

    # -- read path -------------------------------------------------------------
    def conductance_S(self, w):
        """Eq. 3: synapse conductance of weight(s) w (S)."""
        return self.scale_S * np.asarray(w, dtype=float) + self.device.C_parallel_S

    def read_current_A(self, z):
        """Eq. 7: total read current of output(s) with pre-activation z (A)."""
        return self.device.V_source_V * self.scale_S * np.asarray(z, dtype=float)

    def read_current_from_conductances_A(self, C, x):
        """Eqs 5-7 from the crossbar itself: sum_m (C_nm - C_parallel) V_source x_m.

        ``C`` (outputs, 785) with column 0 the bias synapse, ``x`` (784,) inputs.
        """
        xa = np.concatenate([[1.0], np.asarray(x, dtype=float)])
        return (np.asarray(C) - self.device.C_parallel_S) @ (self.device.V_source_V * xa)

    def column_conductance_S(self, sum_w, n_rows: int = CROSSBAR_ROWS):
        """Norton conductance of one output's column (S): every row's weight cell (eq. 3) and its
        parallel cell C_parallel, all in parallel, 2 n_rows C_parallel + scale * sum_m w_nm.

        It depends on the weights only through their sum (7.0657 S, 0.1415 ohm, at zero weights;
        5.74..8.39 S at the hard bounds); the Norton current is :meth:`read_current_A` (eq. 7).
        """
        return 2 * n_rows * self.device.C_parallel_S + self.scale_S * np.asarray(sum_w, dtype=float)

    def gated_column_conductance_S(self, w, x):
        """Norton conductance of one output's column when only the driven rows are connected (row
        gating: a row whose input is 0 has both its cells switched off the column): ``w`` (..., 785)
        the weights (column 0 the bias, whose row is always driven), ``x`` (..., 784) the inputs.
        The same sum as :meth:`column_conductance_S`, over the rows with x_m != 0 (S)."""
        w = np.asarray(w, float)
        x = np.asarray(x, float)
        driven = np.concatenate([np.ones(x.shape[:-1] + (1,), bool), x != 0.0], axis=-1)
        return self.column_conductance_S((w * driven).sum(axis=-1), driven.sum(axis=-1))

    def read_power_from_sums_W(self, sum_x2, sum_x2_w, v_source_V: float | None = None):
        """Power the row drivers deliver into one column held at 0 V (W), from the sums over its rows
        (bias row x_0 = 1 included) of x_m^2 and of x_m^2 w_m: every row m at V_m = V_source x_m feeds
        its weight cell C_nm = scale w_m + C_parallel (eq. 3) and its inverted row -V_m the parallel
        cell C_parallel (eq. 4), so P = V_source^2 (2 C_parallel sum x^2 + scale sum x^2 w).
        Summed over several columns, the sums are over their rows too."""
        v = self.device.V_source_V if v_source_V is None else float(v_source_V)
        return v * v * (2.0 * self.device.C_parallel_S * np.asarray(sum_x2, float)
                        + self.scale_S * np.asarray(sum_x2_w, float))

    def column_read_power_W(self, w, x, v_source_V: float | None = None, v_col_V=0.0):
        """Power the row drivers deliver into one output's column (W): ``w`` (..., 785) its weights
        (column 0 the bias), ``x`` (..., 784) the inputs, the column node at ``v_col_V``:
        V_source^2 sum_m x_m^2 (C_nm + C_parallel) - V_col I_read (what the cells take with the column at
        V_col; I_read, eq. 7, the column's short-circuit current)."""
        v = self.device.V_source_V if v_source_V is None else float(v_source_V)
        w = np.asarray(w, float)
        x = np.asarray(x, float)
        xa = np.concatenate([np.ones(x.shape[:-1] + (1,)), x], axis=-1)
        xa2 = xa * xa
        p0 = self.read_power_from_sums_W(xa2.sum(axis=-1), (xa2 * w).sum(axis=-1), v)
        i_sc = v * self.scale_S * (xa * w).sum(axis=-1)
        return p0 - np.asarray(v_col_V, float) * i_sc

    def v_read_V(self, I_read):
        """Eq. 8: amplifier output (V)."""
        return self.gain_eq8 * np.asarray(I_read, dtype=float) * self.device.R_load_ohm

    def neuron_V(self, v_read):
        """Eq. 9: differential-pair output (V), equal to y_n."""
        return 2.0 / (1.0 + np.exp(-self.device.lambda_circuit * np.asarray(v_read, float))) - 1.0

    # -- write path ------------------------------------------------------------
    def delta_C_S(self, dw):
        """Eq. 13: conductance change for weight change dw (S)."""
        return self.scale_S * np.asarray(dw, dtype=float)

    def i_write_A(self, dw, pulse: str):
        """Eq. 14: write current for weight change dw with a "0.5ns" or "5ns" pulse (A)."""
        return self.device.di_dC_A_per_S(pulse) * self.delta_C_S(dw)

    def i_write_per_dw_A(self, pulse: str) -> float:
        """Eqs 13-14 write current per unit dw, di/dC scale, for a "0.5ns" or "5ns" pulse (A, signed):
        the write-current scale of the SGD feedback circuit (its ``i_write_per_dw_a``)."""
        return float(self.i_write_A(1.0, pulse))

    def write_energy_J(self, i_write, pulse: str):
        """Eq. 15: E = i^2 R_write t_pulse (J), elementwise."""
        i = np.asarray(i_write, dtype=float)
        return i * i * self.device.R_write_ohm * self.device.t_pulse_s(pulse)

    def energy_from_sumsq_dw_J(self, sumsq_dw, pulse: str):
        """Eq. 15 summed over pulses: (di/dC * scale)^2 R_write t_pulse * sum dw^2 (J)."""
        k = self.device.di_dC_A_per_S(pulse) * self.scale_S
        return k * k * self.device.R_write_ohm * self.device.t_pulse_s(pulse) * np.asarray(sumsq_dw)


def block_write_scale_A(pulse: str) -> float:
    """The write-current scale per unit dw (A) a block default and ``--pulse`` use: eqs 13-14 at the
    golden stream's w_max (circuits.device.W_MAX_GOLDEN) for a "0.5ns" or "5ns" pulse."""
    return HardwareModel(W_MAX_GOLDEN).i_write_per_dw_A(pulse)
