"""The op-amp characterization shared by ``opamp`` and ``opamp_macro`` (same testbench, same
metrics); its waveform measures are in :mod:`cosim.characterize.measures`."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.render import render
from cosim.characterize import Characterization, Check
from cosim.characterize.measures import bode_metrics, output_swing, settling_time, slew_rate

# Limits of the op-amp checks (what later blocks rely on; see docs/blocks/opamp.md).
MIN_PHASE_MARGIN_DEG = 60.0      # unity gain, c_load + r_load: no ringing worth the name
MIN_UGBW_HZ = 1.0e9              # GHz-range unity-gain bandwidth asked for the gain chain
MIN_DC_GAIN_DB = 55.0            # 1/A0 below 0.2 % of error in unity gain
MAX_OFFSET_V = 2e-3              # systematic offset, 2 mV
MAX_SETTLING_S = 1.0e-9          # 1 % settling of a 0.1 V follower step
MIN_SWING_V = 0.8                # output range (peak-to-peak) with the 10 kohm load


UNITS = {
    "dc_gain": "V/V", "dc_gain_db": "dB", "f_3db_Hz": "Hz", "ugbw_Hz": "Hz", "phase_margin_deg": "deg",
    "offset_V": "V", "v_out_min_V": "V", "v_out_max_V": "V", "output_swing_V": "V",
    "slew_rate_rise_V_per_s": "V/s", "slew_rate_fall_V_per_s": "V/s", "slew_rate_V_per_s": "V/s",
    "settling_1pct_rise_s": "s", "settling_1pct_fall_s": "s", "settling_1pct_s": "s",
    "follower_error_V": "V", "supply_current_A": "A", "power_W": "W",
}


def characterize_opamp(block: str, engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    """Run the shared op-amp bench of ``block`` (opamp or opamp_macro) and measure it."""
    netlist = render(block, overrides, kind="testbench")
    v = netlist.values
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=120)

    op = result.plot("op").vectors
    offset = float(op["v(out_fs)"][0] - op["v(in_fs)"][0])
    i_supply = float(-op["i(vvdd_ol)"][0])

    dc = result.plot("dc").vectors
    v_sw, out_sw = dc["sweep"], dc["v(out_sw)"]
    gain_sw = -v["r_sw_fb"] / v["r_sw_in"]
    v_lo, v_hi = output_swing(v_sw, out_sw, gain_sw)

    ac = result.plot("ac").vectors
    freq = np.real(ac["frequency"])
    h = ac["v(out_ol)"]
    bode = bode_metrics(freq, h)

    tr = result.plot("tran").vectors
    t = tr["time"]
    t_rise, t_fall = 100e-12, 100e-12 + 1e-12 + v["t_edge"]
    t_end = t[-1]
    step = v["v_step"]
    s_rise = settling_time(t, tr["v(out_fs)"], t_rise, t_fall, 0.0, step)
    s_fall = settling_time(t, tr["v(out_fs)"], t_fall, t_end, step, 0.0)
    sr_rise = slew_rate(t, tr["v(out_fl)"], t_rise, t_fall)
    sr_fall = slew_rate(t, tr["v(out_fl)"], t_fall, t_end)
    follower_error = float(np.interp(t_fall, t, tr["v(out_fs)"]) - np.interp(t_fall, t, tr["v(in_fs)"]))

    metrics = {
        **bode,
        "offset_V": offset,
        "v_out_min_V": v_lo, "v_out_max_V": v_hi, "output_swing_V": v_hi - v_lo,
        "slew_rate_rise_V_per_s": sr_rise, "slew_rate_fall_V_per_s": sr_fall,
        "slew_rate_V_per_s": min(sr_rise, sr_fall),
        "settling_1pct_rise_s": s_rise, "settling_1pct_fall_s": s_fall,
        "settling_1pct_s": max(s_rise, s_fall),
        "follower_error_V": follower_error,
        "supply_current_A": i_supply, "power_W": i_supply * (v["vdd"] - v["vss"]),
    }
    checks = [
        Check("phase_margin_deg", bode["phase_margin_deg"], MIN_PHASE_MARGIN_DEG, "deg", at_least=True),
        Check("ugbw_Hz", bode["ugbw_Hz"], MIN_UGBW_HZ, "Hz", at_least=True),
        Check("dc_gain_db", bode["dc_gain_db"], MIN_DC_GAIN_DB, "dB", at_least=True),
        Check("abs_offset_V", abs(offset), MAX_OFFSET_V, "V"),
        Check("settling_1pct_s", metrics["settling_1pct_s"], MAX_SETTLING_S, "s"),
        Check("output_swing_V", metrics["output_swing_V"], MIN_SWING_V, "V", at_least=True),
    ]

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(2, 2, size=(11.0, 7.5))
        (ax_m, ax_s), (ax_p, ax_t) = axes
        a0, f_p1 = bode["dc_gain"], bode["f_3db_Hz"]
        h_1pole = a0 / (1 + 1j * freq / f_p1)
        ax_m.semilogx(freq, 20 * np.log10(np.abs(h)), lw=2, label=f"{block} (ngspice)")
        ax_m.semilogx(freq, 20 * np.log10(np.abs(h_1pole)), "--", label="one-pole A0/(1+jf/f_3dB)")
        ax_m.axhline(0, color="k", lw=0.5)
        ax_m.set_ylabel("|A| (dB)")
        ax_m.set_title(f"open loop: A0 = {bode['dc_gain_db']:.1f} dB, UGBW = {bode['ugbw_Hz'] / 1e9:.2f} GHz, "
                       f"PM = {bode['phase_margin_deg']:.0f} deg", fontsize=9)
        ax_m.legend(fontsize=8)
        ph = np.degrees(np.unwrap(np.angle(h)))
        ax_p.semilogx(freq, ph - ph[0], lw=2, label=block)
        ax_p.semilogx(freq, np.degrees(np.angle(h_1pole)), "--", label="one-pole")
        ax_p.set_xlabel("frequency (Hz)")
        ax_p.set_ylabel("phase (deg)")
        ax_s.plot(v_sw, out_sw, lw=2, label="inverting bench (ngspice)")
        ax_s.plot(v_sw, gain_sw * v_sw, "--", label=f"ideal, gain {gain_sw:g}")
        ax_s.axhspan(v_lo, v_hi, alpha=0.1, label=f"swing {v_lo:.2f} .. {v_hi:.2f} V")
        ax_s.set_ylim(v["vss"] - 0.05, v["vdd"] + 0.05)
        ax_s.set_xlabel("V_in (V)")
        ax_s.set_ylabel("V_out (V)")
        ax_s.set_title("DC transfer vs analytic", fontsize=9)
        ax_s.legend(fontsize=8)
        ax_t.plot(t * 1e9, tr["v(in_fs)"], ":", label="input (ideal follower)")
        ax_t.plot(t * 1e9, tr["v(out_fs)"], lw=2, label=f"follower, {step * 1e3:g} mV step")
        ax_t.plot(t * 1e9, tr["v(out_fl)"], lw=1.5, label="follower, large step")
        ax_t.set_xlabel("time (ns)")
        ax_t.set_ylabel("V (V)")
        ax_t.set_title(f"1 % settling {metrics['settling_1pct_s'] * 1e12:.0f} ps, "
                       f"SR {metrics['slew_rate_V_per_s'] / 1e9:.2f} V/ns", fontsize=9)
        ax_t.legend(fontsize=8)
        return save_figure(fig, out_dir / f"{block}_transfer.png", curves_csv=True)

    return Characterization(block=block, parameters=dict(v), metrics=metrics, units=dict(UNITS),
                            checks=checks, engine=result.engine, plot=plot)
