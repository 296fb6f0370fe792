"""Waveform measures shared by the characterizers: Bode metrics, settling, slew rate, swing.

Every function takes plain numpy arrays so it can be tested on synthetic curves.
"""

from __future__ import annotations

import numpy as np


def bode_metrics(freq: np.ndarray, h: np.ndarray) -> dict[str, float]:
    """DC gain (lowest frequency), -3 dB frequency, unity-gain frequency and phase margin."""
    freq = np.asarray(freq, float)
    mag = np.abs(h)
    phase = np.degrees(np.unwrap(np.angle(h)))
    a0 = float(mag[0])
    phase = phase - phase[0]  # 0 deg at DC for a non-inverting open-loop response
    lg = np.log(freq)

    def crossing(level: float) -> float:
        below = np.nonzero(mag < level)[0]
        if len(below) == 0 or below[0] == 0:
            return float("nan")
        k = below[0]
        return float(np.exp(np.interp(0.0, [-np.log(mag[k - 1] / level), -np.log(mag[k] / level)],
                                      [lg[k - 1], lg[k]])))

    f_u = crossing(1.0)
    f_3db = crossing(a0 / np.sqrt(2))
    pm = float(180.0 + np.interp(np.log(f_u), lg, phase)) if np.isfinite(f_u) else float("nan")
    return {"dc_gain": a0, "dc_gain_db": float(20 * np.log10(a0)), "f_3db_Hz": f_3db,
            "ugbw_Hz": f_u, "phase_margin_deg": pm}


def settling_time(t: np.ndarray, v: np.ndarray, t_step: float, t_end: float, v_from: float,
                  v_to: float, tol: float = 0.01) -> float:
    """Time after ``t_step`` when ``v`` last leaves ``v_final +- tol |v_to - v_from|``.

    ``v_final`` is the value at ``t_end`` (so a finite-gain error does not count as
    unsettled; it is reported as the static error instead).
    """
    m = (t >= t_step) & (t <= t_end)
    tt, vv = t[m], v[m]
    v_final = vv[-1]
    band = tol * abs(v_to - v_from)
    outside = np.nonzero(np.abs(vv - v_final) > band)[0]
    if len(outside) == 0:
        return 0.0
    k = outside[-1]
    if k + 1 >= len(tt):
        return float("inf")
    # interpolate the crossing into the band between samples k and k+1
    e0, e1 = abs(vv[k] - v_final) - band, abs(vv[k + 1] - v_final) - band
    frac = e0 / (e0 - e1) if e0 != e1 else 0.0
    return float(tt[k] + frac * (tt[k + 1] - tt[k]) - t_step)


def slew_rate(t: np.ndarray, v: np.ndarray, t0: float, t1: float) -> float:
    """Average |dV/dt| between 10 % and 90 % of the edge in ``[t0, t1]`` (V/s)."""
    m = (t >= t0) & (t <= t1)
    tt, vv = t[m], v[m]
    v_start, v_end = vv[0], vv[-1]
    s = (vv - v_start) / (v_end - v_start)
    k10 = np.nonzero(s >= 0.1)[0][0]
    k90 = np.nonzero(s >= 0.9)[0][0]

    def at(k, level):
        return float(np.interp(level, [s[k - 1], s[k]], [tt[k - 1], tt[k]]))

    return float(0.8 * abs(v_end - v_start) / (at(k90, 0.9) - at(k10, 0.1)))


def output_swing(v_in: np.ndarray, v_out: np.ndarray, gain: float, tol: float = 0.1) -> tuple[float, float]:
    """(low, high) output levels between which the incremental closed-loop gain stays
    within ``tol`` of ``gain`` (the ideal -r_fb/r_in), on the range around 0 V input."""
    g = np.gradient(v_out, v_in)
    good = np.abs(g / gain - 1.0) <= tol
    k0 = int(np.argmin(np.abs(v_in)))
    if not good[k0]:
        return float("nan"), float("nan")
    lo = k0
    while lo > 0 and good[lo - 1]:
        lo -= 1
    hi = k0
    while hi < len(good) - 1 and good[hi + 1]:
        hi += 1
    return float(min(v_out[lo], v_out[hi])), float(max(v_out[lo], v_out[hi]))


def integrated_rms(freq: np.ndarray, density: np.ndarray, f_lo: float, f_hi: float) -> float:
    """rms of a one-sided noise density (unit/sqrtHz) over ``[f_lo, f_hi]``: sqrt of the integral of
    density^2, trapezoidal on the sweep points with log-log interpolation at the band edges."""
    freq = np.asarray(freq, float)
    power = np.asarray(density, float) ** 2
    if not (freq[0] <= f_lo < f_hi <= freq[-1]):
        raise ValueError(f"band [{f_lo:g}, {f_hi:g}] Hz outside the sweep [{freq[0]:g}, {freq[-1]:g}] Hz")
    lg, lp = np.log(freq), np.log(power)
    inside = (freq > f_lo) & (freq < f_hi)
    f = np.concatenate([[f_lo], freq[inside], [f_hi]])
    p = np.exp(np.interp(np.log(f), lg, lp))
    return float(np.sqrt(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(f))))


def zero_crossings(f: np.ndarray) -> np.ndarray:
    """Indices k of the intervals [k, k + 1] over which the sampled ``f`` crosses (or touches) 0."""
    s = np.sign(f)
    return np.nonzero(s[:-1] * s[1:] <= 0)[0]


def sampled_root(v: np.ndarray, f: np.ndarray, near: float | None = None) -> tuple[float, bool]:
    """Where the sampled ``f(v)`` crosses 0 (linear interpolation; of several crossings the one where |f| is
    smallest, or with ``near`` the one whose v is nearest it); (value, found). Without a crossing: the end of
    ``v`` where |f| is smaller, and False."""
    idx = zero_crossings(f)
    if idx.size == 0:
        return float(v[0] if abs(f[0]) < abs(f[-1]) else v[-1]), False
    i = int(idx[np.argmin(np.abs(f[idx]) if near is None else np.abs(np.asarray(v)[idx] - near))])
    if f[i + 1] == f[i]:
        return float(v[i]), True
    return float(v[i] - f[i] * (v[i + 1] - v[i]) / (f[i + 1] - f[i])), True
