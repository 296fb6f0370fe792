"""Characterization of ``gilbert_multiplier`` against the analytic product V_out = K V_x V_y.

One testbench run (single-ended drive, xn = yn = 0 V):
- DC: V_x swept over [-v_fs, v_fs] for nine fixed V_y in [-v_fs, v_fs]. A least-squares
  fit of V_out = K V_x V_y + V_off over the whole grid gives K (1/V) and V_off; the error
  is the largest |V_out - K V_x V_y - V_off| in % of the full-scale output K v_fs^2.
  The offset (V_out at V_x = V_y = 0) and the feedthroughs (|V_out| along V_y = 0 and
  along V_x = 0) are reported too.
- AC: -3 dB bandwidth of the x port (V_y = +v_fs DC) and of the y port (V_x = +v_fs DC).
- tran: full-scale x step -v_fs -> +v_fs (V_y = +v_fs): 1 % settling time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.blocks.gilbert_multiplier import T_STEP_S, Y_LEVELS
from circuits.render import render
from cosim.characterize import Characterization, Check

MAX_ERROR_PCT_FS = 3.0  # issue 4: error at most 3 % of full scale over the four-quadrant range
MAX_OFFSET_PCT_FS = 1.0  # offset at zero inputs: a fraction of the 3 % budget
MAX_SETTLING_S = 5e-9  # the SGD feedback circuit has 5 ns per sample (paper Fig. 7(c))
SETTLE_BAND = 0.01  # settling band: 1 % of the output step


def y_levels(v_fs: float) -> np.ndarray:
    """The fixed V_y of DUT copies 0..8 in the testbench: (i - 4)/4 * v_fs."""
    return (np.arange(Y_LEVELS) - (Y_LEVELS - 1) / 2) / ((Y_LEVELS - 1) / 2) * v_fs


def fit_product(vx: np.ndarray, vy: np.ndarray, vout: np.ndarray, v_fs: float) -> dict[str, float]:
    """Fit ``vout[i, j] = K vx[j] vy[i] + V_off``; errors in % of the full-scale output K v_fs^2."""
    x, y = np.meshgrid(vx, vy)
    prod = x * y
    design = np.c_[prod.ravel(), np.ones(prod.size)]
    (k, off), *_ = np.linalg.lstsq(design, vout.ravel(), rcond=None)
    fs = abs(k) * v_fs ** 2
    resid = vout - k * prod - off
    return {"K": float(k), "fit_offset": float(off), "full_scale": float(fs),
            "max_error_pct_fs": float(np.max(np.abs(resid)) / fs * 100),
            "rms_error_pct_fs": float(np.sqrt(np.mean(resid ** 2)) / fs * 100),
            "max_error_no_offset_pct_fs": float(np.max(np.abs(vout - k * prod)) / fs * 100)}


def f_3db(freq: np.ndarray, mag: np.ndarray) -> float:
    """First frequency where |H| falls 3 dB below its low-frequency value (log interpolation)."""
    ref = mag[0]
    target = ref / np.sqrt(2.0)
    below = np.nonzero(mag < target)[0]
    if below.size == 0:
        return float("inf")
    k = below[0]
    if k == 0:
        return float(freq[0])
    f0, f1, m0, m1 = np.log(freq[k - 1]), np.log(freq[k]), mag[k - 1], mag[k]
    return float(np.exp(f0 + (target - m0) * (f1 - f0) / (m1 - m0)))


def settling_time(t: np.ndarray, v: np.ndarray, t_step: float, band: float = SETTLE_BAND,
                  final: float | None = None) -> float:
    """Time after ``t_step`` from which ``v`` stays within ``band`` of the step around ``final``.

    ``final``: the settled value (the DC solution for the new input); default the last sample.
    Returns inf when ``v`` is still outside the band at the end of the record.
    """
    v0 = float(np.interp(t_step, t, v))
    final = float(v[-1]) if final is None else float(final)
    tol = band * abs(final - v0)
    outside = np.nonzero(np.abs(v - final) > tol)[0]
    if outside.size == 0:
        return 0.0
    k = outside[-1]
    if k + 1 >= len(t):
        return float("inf")
    return float(t[k + 1] - t_step)


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    netlist = render("gilbert_multiplier", overrides, kind="testbench")
    values = netlist.values
    v_fs = values["tb_v_fs"]
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=120)
    dc = result.plot("dc").vectors
    vx = dc["sweep"]
    vy = y_levels(v_fs)
    vout = np.array([dc[f"v(outp{i})"] - dc[f"v(outn{i})"] for i in range(Y_LEVELS)])
    fit = fit_product(vx, vy, vout, v_fs)
    k, fs = fit["K"], fit["full_scale"]
    mid = Y_LEVELS // 2
    offset = float(np.interp(0.0, vx, vout[mid]))
    x_feed = float(np.max(np.abs(vout[mid])))
    y_feed = float(np.max(np.abs([np.interp(0.0, vx, row) for row in vout])))
    out_cm = float(np.interp(0.0, vx, (dc[f"v(outp{mid})"] + dc[f"v(outn{mid})"]) / 2))
    i_supply = float(-np.interp(0.0, vx, dc["i(vvdd4)"]))

    ac = result.plot("ac").vectors
    freq = np.real(ac["frequency"])
    h_x = np.abs(ac["v(outpxa)"] - ac["v(outnxa)"])
    h_y = np.abs(ac["v(outpya)"] - ac["v(outnya)"])
    bw_x, bw_y = f_3db(freq, h_x), f_3db(freq, h_y)

    tr = result.plot("tran").vectors
    t = np.real(tr["time"])
    v_step = np.real(tr["v(outpst)"] - tr["v(outnst)"])
    # settled value: the DC solution at V_x = V_y = +v_fs (copy 8 at the end of the sweep, same circuit)
    t_settle = settling_time(t, v_step, T_STEP_S, final=vout[-1][-1])
    settled = bool(np.isfinite(t_settle))
    if not settled:  # keep the JSON standard: report the record length as a lower bound
        t_settle = float(t[-1] - T_STEP_S)

    metrics = {
        "K_per_V": k,
        "offset_V": offset,
        "fit_offset_V": fit["fit_offset"],
        "full_scale_output_V": fs,
        "input_full_scale_V": v_fs,
        "max_error_pct_fs": fit["max_error_pct_fs"],
        "rms_error_pct_fs": fit["rms_error_pct_fs"],
        "max_error_no_offset_pct_fs": fit["max_error_no_offset_pct_fs"],
        "x_feedthrough_pct_fs": x_feed / fs * 100,
        "y_feedthrough_pct_fs": y_feed / fs * 100,
        "ac_gain_x_V_per_V": float(h_x[0]),
        "f3db_x_Hz": bw_x,
        "f3db_y_Hz": bw_y,
        "settling_time_1pct_s": t_settle,
        "settled_in_record": float(settled),
        "output_cm_V": out_cm,
        "supply_current_A": i_supply,
        "power_W": i_supply * (values["vdd"] - values["vss"]),
    }
    units = {"K_per_V": "1/V", "offset_V": "V", "fit_offset_V": "V", "full_scale_output_V": "V",
             "input_full_scale_V": "V", "max_error_pct_fs": "%", "rms_error_pct_fs": "%",
             "max_error_no_offset_pct_fs": "%", "x_feedthrough_pct_fs": "%", "y_feedthrough_pct_fs": "%",
             "ac_gain_x_V_per_V": "V/V", "f3db_x_Hz": "Hz", "f3db_y_Hz": "Hz", "settling_time_1pct_s": "s",
             "settled_in_record": "1", "output_cm_V": "V", "supply_current_A": "A", "power_W": "W"}
    checks = [
        Check("max_error_pct_fs", fit["max_error_pct_fs"], MAX_ERROR_PCT_FS, "%"),
        Check("offset_pct_fs", abs(offset) / fs * 100, MAX_OFFSET_PCT_FS, "%"),
        Check("settling_time_1pct_s", t_settle, MAX_SETTLING_S, "s"),  # record 6 ns > limit: unsettled fails
        Check("K_per_V", k, 0.0, "1/V", at_least=True),
    ]

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(2, 2, size=(11.0, 8.0))
        (ax_fam, ax_prod), (ax_err, ax_ac) = axes
        colors = [f"C{i % 10}" for i in range(Y_LEVELS)]
        for i, (y, row) in enumerate(zip(vy, vout)):
            ax_fam.plot(vx, row * 1e3, color=colors[i], lw=2, label=f"V_y = {y * 1e3:+.0f} mV")
            ax_fam.plot(vx, (k * vx * y + fit["fit_offset"]) * 1e3, "--", color="k", lw=0.8)
            ax_prod.plot(vx * y * 1e3, row * 1e3, color=colors[i], lw=2)
            ax_err.plot(vx, (row - k * vx * y - fit["fit_offset"]) / fs * 100, color=colors[i])
        p = np.linspace(-v_fs ** 2, v_fs ** 2, 3)
        ax_prod.plot(p * 1e3, k * p * 1e3, "k--", lw=1, label=f"analytic K V_x V_y, K = {k:.3f} /V")
        ax_fam.set_xlabel("V_x (V)")
        ax_fam.set_ylabel("V_out (mV)")
        ax_fam.set_title("circuit (solid) vs K V_x V_y (dashed), one curve per V_y")
        ax_fam.legend(fontsize=7, loc="upper left")
        ax_prod.set_xlabel("V_x * V_y (mV * V)")
        ax_prod.set_ylabel("V_out (mV)")
        ax_prod.set_title(f"V_out vs V_x V_y: full scale {fs * 1e3:.1f} mV at {v_fs:g} V, {v_fs:g} V")
        ax_prod.legend(fontsize=8, loc="upper left")
        ax_err.set_xlabel("V_x (V)")
        ax_err.set_ylabel("error (% of full scale)")
        ax_err.set_title(f"max |error| {fit['max_error_pct_fs']:.2f} % FS (limit {MAX_ERROR_PCT_FS:g} %)")
        ax_ac.semilogx(freq, 20 * np.log10(h_x / h_x[0]), label=f"x port, f3dB = {bw_x / 1e9:.2f} GHz")
        ax_ac.semilogx(freq, 20 * np.log10(h_y / h_y[0]), label=f"y port, f3dB = {bw_y / 1e9:.2f} GHz")
        ax_ac.axhline(-3, color="k", lw=0.6, ls=":")
        ax_ac.set_ylim(-20, 3)
        ax_ac.set_xlabel("frequency (Hz)")
        ax_ac.set_ylabel("|H| / |H(0)| (dB)")
        ax_ac.set_title(f"AC, other input at +{v_fs:g} V; C_load = {values['tb_c_load'] * 1e15:g} fF")
        ax_ac.legend(fontsize=8)
        return save_figure(fig, out_dir / "gilbert_multiplier_transfer.png", curves_csv=True)

    return Characterization(block="gilbert_multiplier", parameters=dict(values), metrics=metrics,
                            units=units, checks=checks, engine=result.engine, plot=plot)
