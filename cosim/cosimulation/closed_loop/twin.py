"""The Python twin of the closed loop (extracted circuit behaviour + the device model) and the
comparison of its weight trajectories with SPICE's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from circuits.errors import InputError

from circuits.device import PAPER
from cosim.cosimulation.closed_loop.config import ClosedLoopConfig, Inputs


@dataclass(frozen=True)
class AnalyticCircuits:
    """The ideal circuits (eqs 9, 11-14) with the CircuitModel interface: y = tanh(z/2),
    i_write = (di/dC scale) (eta lambda/2)(Y - y)(1 - y^2) x. Used as a yardstick: how far
    the SPICE trajectories are from ideal SGD, against how far from the circuit model."""

    i_write_per_dw_A: float
    eta_lambda_half: float = 0.05

    def y_of_z(self, z):
        return np.tanh(np.asarray(z, float) / 2.0)

    def i_bias_of(self, z, Y):
        y = self.y_of_z(z)
        return self.i_write_per_dw_A * self.eta_lambda_half * (np.asarray(Y, float) - y) * (1.0 - y * y)

    def i_input_of(self, z, Y, x):
        return self.i_bias_of(z, Y) * np.asarray(x, float)


@dataclass
class PythonRun:
    weights: np.ndarray  # (samples + 1, outputs, n_inputs + 1)
    z_read: np.ndarray
    y_read: np.ndarray
    i_write_A: np.ndarray  # (samples, outputs, n_inputs + 1)
    wall_s: float


def run_python(config: ClosedLoopConfig, inputs: Inputs, w0: np.ndarray, model) -> PythonRun:
    """The circuit-in-the-loop model of the same network, sample by sample.

    Per sample: z = w_read . [1, x] from the device state (eq. 7 / (V_source scale));
    y = the extracted y(z); write currents = the extracted bias write i_b(z, Y) and input
    writes c0 + c1 x + c2 x^2 at (z, Y) (cosim.cosimulation.behavioural.CircuitModel); one pulse per
    synapse through SynapseArray (eq. 1, hard bounds, paper device).

    This is a thin per-sample adapter over the extracted models: cosim.circuit_training.loop's
    train_hardware trains the 10 x 785 network by epochs and records no per-sample
    trajectory, so it cannot be used for a reduced network's trajectories.
    """
    from cosim.devices.synapse import SynapseArray, get_preset

    start = time.perf_counter()
    w_max = config.w_max_value
    arr = SynapseArray(w0.shape, get_preset("paper"), config.pulse)
    arr.set_weights(w0, w_max)
    xa = inputs.x_aug[: config.samples]
    Y = inputs.targets(config.outputs)[: config.samples]
    n = len(xa)
    W = np.empty((n + 1,) + w0.shape)
    z_all = np.empty((n, config.outputs))
    y_all = np.empty((n, config.outputs))
    i_all = np.empty((n,) + w0.shape)
    W[0] = arr.weights(w_max)
    scale = PAPER.conductance_scale_S(w_max)
    for k in range(n):
        wr = (arr.read_S() - PAPER.C_parallel_S) / scale
        z = wr @ xa[k]
        i = np.empty(w0.shape)
        i[:, 0] = model.i_bias_of(z, Y[k])
        i[:, 1:] = model.i_input_of(z[:, None] * np.ones((1, config.n_inputs)),
                                    Y[k][:, None] * np.ones((1, config.n_inputs)),
                                    np.broadcast_to(xa[k, 1:], (config.outputs, config.n_inputs)))
        arr.write(i)
        W[k + 1] = arr.weights(w_max)
        z_all[k], y_all[k], i_all[k] = z, model.y_of_z(z), i
    return PythonRun(weights=W, z_read=z_all, y_read=y_all, i_write_A=i_all, wall_s=time.perf_counter() - start)


# ------------------------------------------------------------------------------ comparison

def compare_trajectories(w_spice: np.ndarray, w_python: np.ndarray) -> dict:
    """NRMSE of every weight's trajectory (SPICE against Python), over samples 1..n.

    Per weight: RMS over the samples of (w_spice - w_python) divided by the range (max -
    min over the trajectory, w(0) included) of the Python trajectory. Overall: the RMS
    of all the errors divided by the RMS of the per-weight ranges. Also the error of the
    final weights in units of the mean |change| per weight.

    A weight the Python model never moves (a gated steering cell whose pixel stays dark writes exactly 0) has no
    range: its per-weight NRMSE is NaN, it is left out of the worst and the median, and it is counted in
    ``weights_unmoved`` with the largest |error| SPICE leaves on such weights (``unmoved_max_abs_error``).
    """
    ws, wp = np.asarray(w_spice, float), np.asarray(w_python, float)
    err = (ws - wp)[1:]  # w(0) is the same initial state in both
    ranges = np.ptp(wp, axis=0)
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    moved = ranges > 0
    if not moved.any():
        raise InputError("the Python model moves no weight over these samples: there is no trajectory to compare "
                         "(give more samples)", "samples")
    per = np.full(ranges.shape, np.nan)
    per[moved] = rms[moved] / ranges[moved]
    overall = float(np.sqrt(np.mean(err ** 2)) / np.sqrt(np.mean(ranges ** 2)))
    worst = np.unravel_index(int(np.nanargmax(per)), per.shape)
    change = np.abs(wp[-1] - wp[0])
    unmoved = np.abs(err[:, ~moved])
    return {
        "nrmse_overall": overall,
        "nrmse_per_weight": per,
        "nrmse_worst": float(per[worst]),
        "nrmse_worst_weight": [int(worst[0]), int(worst[1])],
        "nrmse_median": float(np.nanmedian(per)),
        "weights_over_5pct": int(np.sum(per[moved] > 0.05)),
        "weights_unmoved": int(np.sum(~moved)),
        "unmoved_max_abs_error": float(unmoved.max()) if unmoved.size else 0.0,
        "max_abs_error": float(np.max(np.abs(err))),
        "range_min": float(ranges.min()),
        "range_median": float(np.median(ranges)),
        "final_error_rms": float(np.sqrt(np.mean((ws[-1] - wp[-1]) ** 2))),
        "mean_abs_change": float(change.mean()),
    }
