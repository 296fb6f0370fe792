"""Characterization of ``subtractor``: DC transfer vs V_out = G (V_1 - V_2) and step settling.

Error: the largest |V_out - G (V_1 - V_2)| over the four DC lines (V_2 = -v_fs, 0,
+v_fs, and V_2 = V_1), in % of full scale FS = 2 G v_fs (the largest |V_out|).
Settling: 1 % of the full-scale step (V_1: -v_fs -> +v_fs, V_2 = 0), measured to
the settled value; the static error at the end of the step is reported apart.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.render import render
from cosim.characterize import Characterization, Check
from cosim.characterize.measures import settling_time

MAX_ERROR_PCT_FS = 1.0   # issue 4: error at most 1 % of full scale over the input range
MAX_SETTLING_S = 5e-9    # must fit the paper's 5 ns sample (0.5 ns is reported, see docs)


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    netlist = render("subtractor", overrides, kind="testbench")
    v = netlist.values
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=120)
    gain = v["r_fb"] / v["r_in"]
    fs = v["v_fs"]
    full_scale = 2 * gain * fs

    dc = result.plot("dc").vectors
    v1 = dc["sweep"]
    lines = {"v2=-fs": (dc["v(out_a)"], -fs * np.ones_like(v1)), "v2=0": (dc["v(out_b)"], 0 * v1),
             "v2=+fs": (dc["v(out_c)"], fs * np.ones_like(v1)), "v2=v1": (dc["v(out_cm)"], v1)}
    errors = {k: out - gain * (v1 - v2) for k, (out, v2) in lines.items()}
    max_err = max(float(np.max(np.abs(e))) for e in errors.values())
    # gain and offset from the V_2 = 0 line (least squares)
    slope, intercept = np.polyfit(v1, dc["v(out_b)"], 1)

    op = result.plot("op").vectors
    i_supply = float(-op["i(vvdd)"][0]) / 5  # five subtractors share vvdd

    tr = result.plot("tran").vectors
    t, out_s = tr["time"], tr["v(out_s)"]
    t_rise, t_fall = 100e-12, 100e-12 + 1e-12 + v["t_edge"]
    s_rise = settling_time(t, out_s, t_rise, t_fall, -gain * fs, gain * fs)
    s_fall = settling_time(t, out_s, t_fall, t[-1], gain * fs, -gain * fs)
    static_err = float(np.interp(t_fall, t, out_s) - gain * fs)

    metrics = {
        "gain_nominal": gain,
        "gain_measured": float(slope),
        "gain_error_pct": float((slope / gain - 1) * 100),
        "offset_V": float(intercept),
        "full_scale_V": full_scale,
        "max_error_V": max_err,
        "max_error_pct_fs": max_err / full_scale * 100,
        "cm_error_max_V": float(np.max(np.abs(errors["v2=v1"]))),
        "settling_1pct_rise_s": s_rise,
        "settling_1pct_fall_s": s_fall,
        "settling_1pct_s": max(s_rise, s_fall),
        "step_static_error_V": static_err,
        "supply_current_A": i_supply,
    }
    units = {"gain_nominal": "V/V", "gain_measured": "V/V", "gain_error_pct": "%", "offset_V": "V",
             "full_scale_V": "V", "max_error_V": "V", "max_error_pct_fs": "%", "cm_error_max_V": "V",
             "settling_1pct_rise_s": "s", "settling_1pct_fall_s": "s", "settling_1pct_s": "s",
             "step_static_error_V": "V", "supply_current_A": "A"}
    checks = [
        Check("max_error_pct_fs", metrics["max_error_pct_fs"], MAX_ERROR_PCT_FS, "%"),
        Check("settling_1pct_s", metrics["settling_1pct_s"], MAX_SETTLING_S, "s"),
    ]
    model = "opamp_macro" if v["opamp_macro"] >= 0.5 else "opamp"

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(2, 2, size=(11.0, 7.0))
        (ax, ax_t), (ax_e, ax_te) = axes
        for k, (out, v2) in lines.items():
            line, = ax.plot(v1, out, lw=2, label=f"{k} (ngspice)")
            ax.plot(v1, gain * (v1 - v2), "--", color=line.get_color(), lw=1)
            ax_e.plot(v1, errors[k] / full_scale * 100, label=k)
        ax.set_ylabel("V_out (V)")
        ax.set_title(f"subtractor ({model}): V_out vs G (V_1 - V_2), G = {gain:g} (dashed)", fontsize=9)
        ax.legend(fontsize=8)
        ax_e.axhline(MAX_ERROR_PCT_FS, color="r", lw=0.8)
        ax_e.axhline(-MAX_ERROR_PCT_FS, color="r", lw=0.8)
        ax_e.set_xlabel("V_1 (V)")
        ax_e.set_ylabel("error (% of FS)")
        ax_e.legend(fontsize=8)
        ideal = np.where((t >= t_rise) & (t < t_fall), gain * fs, -gain * fs)
        ax_t.plot(t * 1e9, ideal, ":", label="ideal G (V_1 - V_2)")
        ax_t.plot(t * 1e9, out_s, lw=2, label="ngspice")
        ax_t.set_ylabel("V_out (V)")
        ax_t.set_title(f"full-scale step: 1 % settling {metrics['settling_1pct_s'] * 1e12:.0f} ps", fontsize=9)
        ax_t.legend(fontsize=8)
        ax_te.plot(t * 1e9, (out_s - ideal) / (2 * gain * fs) * 100)
        ax_te.set_ylim(-5, 5)
        ax_te.axhline(1, color="r", lw=0.8)
        ax_te.axhline(-1, color="r", lw=0.8)
        ax_te.set_xlabel("time (ns)")
        ax_te.set_ylabel("error (% of step)")
        return save_figure(fig, out_dir / "subtractor_transfer.png", curves_csv=True)

    return Characterization(block="subtractor", parameters=dict(v), metrics=metrics, units=units,
                            checks=checks, engine=result.engine, plot=plot)
