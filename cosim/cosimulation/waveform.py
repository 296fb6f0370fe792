"""Comparison of circuit waveforms with analytic sample streams.

One definition of each metric, used by the harness, the CLI and
``cosim.testing.assert_waveform_close``:
- NRMSE: RMS of (circuit - analytic) divided by the analytic range (max - min);
- NRMSE over RMS: the same RMS divided by the RMS of the analytic values (small samples are
  not hidden by a few large ones, as they are in the range);
- median relative error: median of |circuit - analytic| / |analytic| over the samples whose
  analytic value is at least 1e-3 of the largest (an exact zero has no relative error);
- max_abs_error: largest |circuit - analytic|;
- pearson_r: correlation coefficient of the two sample sequences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Comparison:
    nrmse: float
    max_abs_error: float
    pearson_r: float
    worst: list[tuple[int, float, float]]  # (sample index, circuit, analytic), worst first
    nrmse_rms: float = float("nan")
    median_rel_error: float = float("nan")

    def as_dict(self, unit: str = "") -> dict:
        suffix = f"_{unit}" if unit else ""
        return {"nrmse": self.nrmse, "nrmse_rms": self.nrmse_rms, "median_rel_error": self.median_rel_error,
                f"max_abs_error{suffix}": self.max_abs_error, "pearson_r": self.pearson_r}


def compare(circuit, analytic, n_worst: int = 5) -> Comparison:
    """Metrics of ``circuit`` samples against ``analytic`` samples (same length)."""
    c = np.asarray(circuit, dtype=float)
    a = np.asarray(analytic, dtype=float)
    if c.shape != a.shape or c.ndim != 1 or len(c) == 0:
        raise ValueError(f"sample arrays must be 1-D and of equal length, got {c.shape} and {a.shape}")
    err = c - a
    span = float(np.max(a) - np.min(a))
    nrmse = float(np.sqrt(np.mean(err ** 2)) / span) if span > 0 else float("inf")
    if np.std(c) > 0 and np.std(a) > 0:
        r = float(np.corrcoef(c, a)[0, 1])
    else:
        r = float("nan")
    order = np.argsort(-np.abs(err))[:n_worst]
    rms_a = float(np.sqrt(np.mean(a ** 2)))
    nrmse_rms = float(np.sqrt(np.mean(err ** 2)) / rms_a) if rms_a > 0 else float("inf")
    sizable = np.abs(a) >= 1e-3 * float(np.max(np.abs(a))) if np.any(a) else np.zeros_like(a, bool)
    median_rel = float(np.median(np.abs(err[sizable]) / np.abs(a[sizable]))) if np.any(sizable) else float("nan")
    return Comparison(nrmse=nrmse, max_abs_error=float(np.max(np.abs(err))), pearson_r=r,
                      worst=[(int(k), float(c[k]), float(a[k])) for k in order],
                      nrmse_rms=nrmse_rms, median_rel_error=median_rel)


def sample(time: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Values of a simulated waveform at the times ``at`` (linear interpolation)."""
    time = np.asarray(time, dtype=float)
    if np.any(np.asarray(at) > time[-1] * (1 + 1e-12)) or np.any(np.asarray(at) < time[0]):
        raise ValueError("sample times outside the simulated interval")
    return np.interp(at, time, values)


def settling_margins(time: np.ndarray, values: np.ndarray, t_sample_s: float, fraction: float,
                     tolerance: float) -> np.ndarray:
    """For each sample period k, the time between settling and the sampling instant (s).

    Settled means staying within ``tolerance`` (absolute, same unit as ``values``)
    of the value at the sampling instant t_k = (k + fraction) T. The margin is
    t_k - t_settle: positive when the waveform settled before it was sampled, 0
    when it was still moving at t_k (never settled within the period).
    """
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float)
    n = int(np.floor(time[-1] / t_sample_s + 1e-9))
    margins = np.zeros(n)
    starts = np.searchsorted(time, np.arange(n) * t_sample_s, side="left")
    ends = np.searchsorted(time, (np.arange(n) + fraction) * t_sample_s, side="right")
    for k in range(n):
        t0, tk = k * t_sample_s, (k + fraction) * t_sample_s
        t_window, v_window = time[starts[k]:ends[k]], values[starts[k]:ends[k]]
        if len(t_window) == 0:
            continue
        final = np.interp(tk, time, values)
        outside = np.abs(v_window - final) > tolerance
        if not np.any(outside):
            margins[k] = tk - t0
        else:
            last_out = t_window[np.nonzero(outside)[0][-1]]
            margins[k] = max(tk - last_out, 0.0)
    return margins


def unsettled_samples(margins: np.ndarray, sampled: np.ndarray, analytic: np.ndarray, t_sample_s: float,
                      tolerance: float, settled_fraction: float) -> np.ndarray:
    """Which samples are unsettled (bool per sample), judged against each sample's own target:

    - still moving: the waveform was not within ``tolerance`` of its end-of-sample (sampled) value
      for the last ``settled_fraction`` of the period (``margins``, :func:`settling_margins`);
    - or late: the sample's analytic value moved by more than ``tolerance`` from the previous
      one, the circuit's value ended more than ``tolerance`` away from it, and it moved less than
      half of the analytic move from the previous sample's circuit value towards it (an output that
      has not started moving is flat, so the first test alone calls it settled; a static error of
      a settled circuit is not latency and is not flagged).
    """
    margins = np.asarray(margins, float)
    sampled = np.asarray(sampled, float)
    analytic = np.asarray(analytic, float)
    moving = margins < settled_fraction * t_sample_s
    late = np.zeros(len(sampled), bool)
    if len(sampled) > 1:
        target_move = analytic[1:] - analytic[:-1]
        moved = (sampled[1:] - sampled[:-1]) * np.sign(target_move)
        late[1:] = ((np.abs(target_move) > tolerance) & (np.abs(sampled[1:] - analytic[1:]) > tolerance)
                    & (moved < 0.5 * np.abs(target_move)))
    return moving | late
