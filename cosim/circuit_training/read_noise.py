"""The read noise a V_source, a time per sample and a front end imply, in units of z, for training.

The co-simulation's noise model (:mod:`cosim.cosimulation.read_path`, ``--noise``) puts one current
source of one-sided density S on the column node: the column's thermal noise 4kT G_col, the R_load
path's 4kT/R_load, and the front end's input voltage noise e_n times the conductance it sees
(:func:`~cosim.cosimulation.read_path.noise_density_A2_per_Hz`: one formula, used by both). Its rms
over one sample of T seconds is sqrt(S / (2 T)) (``rms_per_sample_A`` in the co-simulation's notes).
The signal is the column's short-circuit current V_source scale z (eq. 7), and the noise current
divides between the column and the front end exactly as the signal does, so the noise referred to z
is

    sigma_z = sqrt(S(G_col) / (2 T)) / (V_source scale(w_max))

per output node and sample, independent of the front end's current gain. Training adds
sigma_z xi (one standard normal per node and sample) to each z the circuits see
(:func:`cosim.circuit_training.kernels.hw_epoch_lazy`), with G_col = 2 N C_parallel + scale sum_m w_m
of that node's column at the start of each epoch. With ``row_gating`` (the co-simulation's
``--row-gating``) only the rows a sample drives are on the column, so G_col is theirs: the sum runs over
the sample's non-zero inputs and the bias row, and sigma_z is per node and sample.

What this leaves out (:meth:`TrainingReadNoise.idealisations`, printed with every result): a read
averaged over the whole sample (a neuron wider than 1/(2T) sees more noise: this is the least a
sample of T can have); the circuits' dynamics (the extracted behaviour is static, so a short sample's
settling error is not in it); shot noise above 2kT/q; the front end's 1/f noise, offset and gain
error; the neuron pair's own noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from circuits.errors import InputError
from circuits.hardware import CROSSBAR_ROWS, HardwareModel
from circuits.validate import check_choice, check_real
from circuits.conditions import TEMP_DEFAULT_C, TEMP_RANGE_C, ZERO_C_K
from cosim.cosimulation.read_path import (FRONT_ENDS, V_SOURCE_RANGE_V, check_front_end_e_n, e_n_temperature_note,
                                          front_end_e_n, noise_density_A2_per_Hz, shot_noise_crossover_V)

#: Times per sample training accepts (s): the co-simulation's range.
T_SAMPLE_RANGE_S = (0.1e-9, 1e-6)
#: Front ends whose read noise training can model, per neuron kind: those that deliver the column's
#: signal to the neuron (the current neuron's ``direct`` input receives 2.2e-7 of I_sc: docs/read_path.md).
TRAINING_FRONT_ENDS = {"voltage": ("recalibrated",), "current": ("virtual_ground", "ideal_virtual_ground"),
                       "current_opfree": ("virtual_ground", "ideal_virtual_ground")}


@dataclass(frozen=True)
class TrainingReadNoise:
    """Column read noise during training of a ``neuron`` kind's circuits: read voltage per unit x (V),
    time per sample (s), front end (None: the neuron's first modelled one, :data:`TRAINING_FRONT_ENDS`;
    resolved and checked on construction)."""

    v_source_V: float
    t_sample_s: float
    neuron: str
    front_end: str | None = None
    row_gating: bool = False  # undriven rows off the column: G_col of each sample's driven rows
    # the ideal virtual ground given a white input voltage noise (V/sqrt(Hz)), as the co-simulation's
    # ReadPath.front_end_e_n_V_per_rtHz: what a front end of that noise lets the loop learn
    front_end_e_n_V_per_rtHz: float | None = None
    # the temperature (C) of the column's thermal noise: the run's --temp, the one its circuits are extracted at
    temp_C: float = TEMP_DEFAULT_C

    def __post_init__(self) -> None:
        check_real("v_source", self.v_source_V, *V_SOURCE_RANGE_V, unit="V")
        check_real("temp_C", self.temp_C, *TEMP_RANGE_C, unit="C")
        check_real("t_sample", self.t_sample_s, *T_SAMPLE_RANGE_S, unit="s")
        check_choice("neuron", self.neuron, tuple(TRAINING_FRONT_ENDS))
        allowed = TRAINING_FRONT_ENDS[self.neuron]
        front_end = self.front_end or allowed[0]
        if front_end not in allowed:
            known = ", ".join(FRONT_ENDS[self.neuron])
            raise InputError(f"{front_end!r}: training models the read noise of {', '.join(allowed)} for the "
                             f"{self.neuron} neuron (its front ends: {known}; the current neuron's direct input "
                             f"receives 2.2e-7 of the column's current: no signal to train on)", "front_end")
        if front_end == "virtual_ground":
            from circuits.blocks.vg_front_end import cosim_overrides

            try:
                cosim_overrides(self.v_source_V)
            except InputError as exc:
                raise InputError(f"the virtual-ground front end cannot serve it: {exc.detail}", "v_source") from None
        if self.front_end_e_n_V_per_rtHz is not None:
            check_front_end_e_n(self.front_end_e_n_V_per_rtHz, front_end, "front_end_noise")
        object.__setattr__(self, "front_end", front_end)

    @property
    def e_n_V_per_rtHz(self) -> float:
        """The front end's white input voltage noise (V/sqrt(Hz)): the one given, else its measured value."""
        return front_end_e_n(self.front_end, self.front_end_e_n_V_per_rtHz)

    @property
    def temp_K(self) -> float:
        return self.temp_C + ZERO_C_K

    @property
    def r_load_ohm(self) -> float | None:
        if self.front_end != "recalibrated":
            return None
        from circuits.blocks.rload_front_end import R_LOAD_OHM

        return float(R_LOAD_OHM)

    def density_A2_per_Hz(self, g_col_S):
        """The co-simulation's noise density (A^2/Hz) for a column conductance, or an array of them."""
        return noise_density_A2_per_Hz(g_col_S, self.front_end, self.r_load_ohm, self.front_end_e_n_V_per_rtHz,
                                       self.temp_K)

    def sigma_z(self, sum_w, w_max: float) -> np.ndarray:
        """Noise rms per sample in units of z for columns whose weights sum to ``sum_w`` (one per node)."""
        hw = HardwareModel(float(w_max))
        dens = self.density_A2_per_Hz(np.ravel(hw.column_conductance_S(np.asarray(sum_w, float))))
        return np.sqrt(dens / (2 * self.t_sample_s)) / (self.v_source_V * hw.scale_S)

    def sigma_z_per_sample(self, W, inputs, w_max: float) -> tuple[np.ndarray, float]:
        """Noise rms in units of z per sample and column, (n_samples, columns), for columns of weights ``W``
        (785, columns) read with ``inputs`` (a SparseInputs: each sample's non-zero inputs and the bias), and
        its mean. Without row gating every sample of a column has the same (its whole column's); the mean is
        then over the columns, as training has always reported it."""
        W = np.asarray(W, float)
        if not self.row_gating:
            per_column = self.sigma_z(W.sum(axis=0), w_max)
            return np.ascontiguousarray(np.broadcast_to(per_column, (inputs.n_samples, W.shape[1]))), \
                float(per_column.mean())
        hw = HardwareModel(float(w_max))
        g_col = hw.column_conductance_S(_driven_rows(inputs) @ W, np.diff(inputs.indptr)[:, None])
        sigma = np.sqrt(self.density_A2_per_Hz(g_col) / (2 * self.t_sample_s)) / (self.v_source_V * hw.scale_S)
        return np.ascontiguousarray(sigma), float(sigma.mean())

    def sigma_z_at_zero_weights(self, w_max: float, inputs=None) -> float:
        """sigma_z of a column at zero weights; with row gating its rms over the samples of ``inputs``."""
        if not self.row_gating:
            return float(self.sigma_z(0.0, w_max)[0])
        if inputs is None:
            raise ValueError("row gating: sigma_z depends on each sample's inputs; give them")
        sigma, _ = self.sigma_z_per_sample(np.zeros((inputs.n_inputs, 1)), inputs, w_max)
        return float(np.sqrt(np.mean(sigma ** 2)))

    def describe(self, w_max: float, inputs=None) -> dict:
        """The numbers of this noise model at zero weights (train.json's ``read_noise``); with row gating,
        rms over the samples of ``inputs`` (the training set)."""
        hw = HardwareModel(float(w_max))
        g0 = float(hw.column_conductance_S(0.0))
        sigma0 = self.sigma_z_at_zero_weights(w_max, inputs)
        if self.row_gating:  # the density whose rms per sample gives that sigma_z
            dens = (sigma0 * self.v_source_V * hw.scale_S) ** 2 * 2 * self.t_sample_s
            g0 = float(np.mean(hw.column_conductance_S(0.0, np.diff(inputs.indptr))))
        else:
            dens = self.density_A2_per_Hz(g0)
        thermal = noise_density_A2_per_Hz(g0, "ideal_virtual_ground", None, temp_K=self.temp_K)
        return {"v_source_V": self.v_source_V, "t_sample_s": self.t_sample_s, "front_end": self.front_end,
                **({"temp_C": self.temp_C} if self.temp_C != TEMP_DEFAULT_C else {}),
                "front_end_e_n_V_per_rtHz": self.e_n_V_per_rtHz,
                "rows": CROSSBAR_ROWS, "row_gating": self.row_gating,
                **({"driven_row_share": float(np.mean(np.diff(inputs.indptr))) / CROSSBAR_ROWS}
                   if self.row_gating else {}),
                "g_col_at_zero_weights_S": g0,
                "density_A2_per_Hz": dens, "column_thermal_share": thermal / dens,
                "rms_per_sample_A": math.sqrt(dens / (2 * self.t_sample_s)),
                "signal_per_unit_z_A": self.v_source_V * hw.scale_S,
                "sigma_z_at_zero_weights": sigma0,
                "leaves_out": self.idealisations()}

    def idealisations(self) -> list[str]:
        """What the training's read noise leaves out, in words (printed beside the accuracies)."""
        left = ["the noise averaged over the whole sample, sqrt(S/(2T)) (a neuron wider than 1/(2T) sees more)",
                "static circuit behaviour (no settling error at short samples)"]
        crossover = shot_noise_crossover_V(self.temp_K)
        if self.v_source_V > crossover:
            left.append(f"no tunnel shot noise (above 2kT/q = {crossover * 1e3:.3g} mV it exceeds the "
                        "cells' thermal noise: optimistic)")
        else:
            left.append("no tunnel shot noise")
        if note := e_n_temperature_note(self.temp_C, self.front_end, self.front_end_e_n_V_per_rtHz):
            left.append(note)
        if self.front_end == "ideal_virtual_ground" and self.front_end_e_n_V_per_rtHz is not None:
            left.append(f"an ideal virtual-ground front end given a white input noise of "
                        f"{self.front_end_e_n_V_per_rtHz * 1e9:.4g} nV/rtHz (no 1/f noise, offset, gain error or power: "
                        "what it costs at least is in docs/results/front_end_floor)")
        elif self.front_end == "ideal_virtual_ground":
            left.append("an ideal virtual-ground front end (no noise, offset or gain error: a bound)")
        else:
            left.append("the front end's white input noise only (no 1/f noise, offset or gain error)")
        if self.neuron != "voltage":
            left.append("the neuron pair's own noise is not modelled")
        if self.row_gating:
            left.append("row gating with ideal row switches (no on-resistance, charge injection or leakage; their "
                        "energy, measured in docs/results/row_switches as more than the read they gate, not counted)")
        return left


def _driven_rows(inputs):
    """(n_samples, 785) sparse 0/1 matrix of the rows each sample drives (its non-zero inputs and the bias)."""
    from scipy.sparse import csr_matrix

    return csr_matrix((np.ones(inputs.values.shape), inputs.indices, inputs.indptr),
                      shape=(inputs.n_samples, inputs.n_inputs))


def noisy_read_accuracy(weights: np.ndarray, inputs, labels: np.ndarray, sigma_z: np.ndarray, seed: int) -> float:
    """Fraction of samples classified right when each is read once through the noisy column: argmax of
    z + sigma_z xi (``weights`` (10, 785), ``inputs`` a SparseInputs, ``sigma_z`` per node (10,) or per sample
    and node (n, 10), one draw per node and sample from ``seed``). The stored weights' noiseless accuracy is
    the usual one; this is what the chip reads."""
    from scipy.sparse import csr_matrix

    if inputs.n_samples == 0:
        return float("nan")
    x = csr_matrix((inputs.values, inputs.indices, inputs.indptr), shape=(inputs.n_samples, inputs.n_inputs))
    z = np.asarray(x @ np.asarray(weights, float).T)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A6E]))
    sigma = np.asarray(sigma_z, float)
    z = z + rng.standard_normal(z.shape) * (sigma[None, :] if sigma.ndim == 1 else sigma)
    return float(np.mean(np.argmax(z, axis=1) == np.asarray(labels)))


#: Draws of the test set's read noise whose mean is an inference read's accuracy.
INFERENCE_DRAWS = 5


def inference_read(noise: TrainingReadNoise, v_source_V: float) -> TrainingReadNoise:
    """The learning read ``noise`` at another V_source, to classify through (``train --inference-v-source``): the same
    front end, e_n, bandwidth and temperature, ``v_source_V`` checked (and named) first."""
    import dataclasses

    check_real("inference_v_source", v_source_V, *V_SOURCE_RANGE_V, unit="V")
    return dataclasses.replace(noise, v_source_V=float(v_source_V))


def inference_accuracy(weights: np.ndarray, test_inputs, labels: np.ndarray, noise: TrainingReadNoise, w_max: float,
                       seed: int, draws: int = INFERENCE_DRAWS) -> dict:
    """The test accuracy of ``weights`` (10, 785) with every test image read once through ``noise``: the mean of
    ``draws`` draws (:func:`noisy_read_accuracy`, seeds ``seed`` on) and their spread (standard deviation)."""
    sigma = noise.sigma_z_per_sample(np.asarray(weights).T, test_inputs, w_max)[0]
    accs = [noisy_read_accuracy(weights, test_inputs, labels, sigma, seed + k) for k in range(draws)]
    return {"accuracy": float(np.mean(accs)), "spread": float(np.std(accs))}


def noise_only_write_nrmse(sigma_z: float, z, Y, lam: float = 1.0, draws: int = 400, seed: int = 0) -> float:
    """The co-simulation's i_write NRMSE (``waveform.compare``: rms error over the analytic span) that the read
    noise alone gives on a stream: the bias write (Y - y)(1 - y^2), y = tanh(lam z / 2) (the reference's
    sigmoid), with every z read through N(0, sigma_z^2) and the circuits ideal; the mean of ``draws`` seeded
    draws. It says how small sigma_z must be for a write-fidelity target (docs/blocks/opfree_feedback.md)."""
    from circuits.feedback_contract import analytic_dw
    from cosim.cosimulation.waveform import compare

    check_real("sigma_z", sigma_z, 0.0, 1e6)
    z, Y = np.asarray(z, float), np.asarray(Y, float)

    def write(zz):  # eta lambda / 2 left at 1: the NRMSE does not depend on the write's scale
        return analytic_dw(1.0, np.tanh(lam * zz / 2), Y)

    exact = write(z)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
    return float(np.mean([compare(write(z + sigma_z * rng.standard_normal(z.size)), exact).nrmse
                          for _ in range(draws)]))


def _inference_lines(inference: dict | None) -> list[str]:
    if inference is None:
        return []
    return [f"classified through the same read at V_source {inference['v_source_V']:g} V (sigma_z "
            f"{inference['sigma_z_at_zero_weights']:.4g}): test accuracy {100 * inference['accuracy']:.2f} % (mean of "
            f"{inference['draws']} draws, spread {100 * inference['spread']:.2f})"]


def read_noise_lines(section: dict) -> list[str]:
    """Console lines of train.json's ``hardware.read_noise`` section."""
    acc = section.get("test_accuracy_noisy_read")
    return [f"read noise: V_source {section['v_source_V']:g} V, {section['t_sample_s'] * 1e9:g} ns per sample, front "
            f"end {section['front_end']}: {section['rms_per_sample_A'] * 1e6:.4g} uA rms per sample against "
            f"{section['signal_per_unit_z_A'] * 1e6:.4g} uA per unit z, sigma_z {section['sigma_z_at_zero_weights']:.4g} "
            f"(column thermal noise {100 * section['column_thermal_share']:.3g} % of the power"
            + (f", at {section['temp_C']:g} C)" if "temp_C" in section else ")")
            + (f"; row gating: {100 * section['driven_row_share']:.3g} % of rows driven on average (rms over the "
               "training samples)" if section.get("row_gating") else ""),
            "test accuracy read once through the noise: " + ("not evaluated" if acc is None else f"{100 * acc:.2f} %"),
            *_inference_lines(section.get("inference_read")),
            "leaves out: " + "; ".join(section["leaves_out"])]
