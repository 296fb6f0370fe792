"""What the two SGD feedback characterizers (sgd_feedback, opfree_feedback) measure alike: the write
currents on the DC (y, Y, x) grid against the analytic update, and their settling after a step.

Both testbenches have DC copies ``0`` (Y = -1) and ``1`` (Y = +1) with meters ``vm_b_<copy>`` (bias
write) and ``vm_w<k>_<copy>`` (input k at x = ``xs[k - 1]``), and transient copies ``ty`` (y step)
and ``tt`` (Y step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from circuits.feedback_contract import T_EDGE_S, T_STEP_S, TB_X, analytic_dw, write_full_scale_A
from cosim.characterize.measures import settling_time


def write_curves(v: Mapping[str, float], dc: Mapping, y: np.ndarray, n: int, xs: Sequence[float]) -> dict:
    """name -> (analytic i_write, circuit i_write) on the DC grid, A."""
    k_i = v["i_write_per_dw_a"]
    curves = {}
    for tag, Y in (("0", -1.0), ("1", 1.0)):
        dwa = analytic_dw(v["eta_lambda_half"], y, Y)
        curves[f"bias Y={Y:+g}"] = (k_i * dwa, np.asarray(dc[f"i(vm_b_{tag})"]))
        for k in range(1, n + 1):
            x = xs[(k - 1) % len(xs)]
            curves[f"w{k} x={x:g} Y={Y:+g}"] = (k_i * dwa * x, np.asarray(dc[f"i(vm_w{k}_{tag})"]))
    return curves


def curve_errors(curves: Mapping, fs: float) -> tuple[dict, float, float]:
    """Largest |circuit - analytic| of each curve in % of ``fs``, and the worst bias and input ones."""
    err = {name: float(np.max(np.abs(c - a))) / fs * 100 for name, (a, c) in curves.items()}
    bias = max(e for name, e in err.items() if name.startswith("bias"))
    inputs = max((e for name, e in err.items() if name.startswith("w")), default=0.0)
    return err, bias, inputs


def write_settling(tr: Mapping, n: int, t_rise: float, t_fall: float, fs: float, band: float) -> dict:
    """Settling time (s) of the bias write (and of input n's) after each edge of both step copies."""
    t = np.asarray(tr["time"])
    settle = {}
    for label, tag in (("y_step", "ty"), ("Y_step", "tt")):
        waves = {"bias": np.asarray(tr[f"i(vm_b_{tag})"])}
        if n:
            waves[f"w{n}"] = np.asarray(tr[f"i(vm_w{n}_{tag})"])
        for wname, w in waves.items():
            settle[f"settling_{label}_{wname}_rise_s"] = settling_time(t, w, t_rise, t_fall, 0.0, fs, band)
            settle[f"settling_{label}_{wname}_fall_s"] = settling_time(t, w, t_fall, t[-1], 0.0, fs, band)
    return settle


def offset_trimmed_errors(curves: Mapping, fs: float) -> tuple[float, float]:
    """The worst bias and input errors (% of ``fs``) once each curve's constant offset is removed:
    what a per-instance offset trim of each write stage (ideal, continuous) would leave, gain error
    and nonlinearity. Each testbench copy is its own instance, so each curve gets its own offset."""
    left = {name: float(np.max(np.abs((c - a) - np.mean(c - a)))) / fs * 100 for name, (a, c) in curves.items()}
    bias = max(e for name, e in left.items() if name.startswith("bias"))
    inputs = max((e for name, e in left.items() if name.startswith("w")), default=0.0)
    return bias, inputs


def plot_transfer(ax, ax_e, curves: Mapping, y: np.ndarray, fs: float, limit_pct: float) -> None:
    """Circuit against analytic i_write (uA) on ``ax``, the error in % of FS against y on ``ax_e``."""
    for name, (a, c) in curves.items():
        line, = ax.plot(a * 1e6, c * 1e6, ".", ms=4, label=name)
        ax_e.plot(y, (c - a) / fs * 100, color=line.get_color(), lw=1, label=name)
    lim = fs * 1.1e6
    ax.plot([-lim, lim], [-lim, lim], "k:", lw=0.8)
    ax.set_xlabel("analytic i_write (uA)")
    ax.set_ylabel("circuit i_write (uA)")
    ax.legend(fontsize=6)
    for lvl in (limit_pct, -limit_pct):
        ax_e.axhline(lvl, color="r", lw=0.8)
    ax_e.set_xlabel("y")
    ax_e.set_ylabel("error (% of FS)")


def offset_circuit(block_name: str, v: Mapping[str, float], xs: tuple[float, ...] = (0.0,),
                   waveforms: Mapping[int, tuple[tuple[float, float], ...]] | None = None, y: float = 0.0) -> str:
    """The feedback alone (instance ``xfb``) at y = 0 (yp = yn at the testbench's common mode), Y = 0 and the
    inputs x1, x2, ... at ``xs`` (units of x; v's n_inputs of them), for operating points: the bias write metered
    by ``vmb``, input 1's by ``vm1``, the other inputs' writes into 100 Ohm. ``waveforms``: input k (from 1)
    follows these (time s, x) points instead (a PWL source, for a transient; its first point is its level at t = 0).
    ``y``: the neuron's output at that level instead (units of y, about the same common mode)."""
    from circuits.params import spice_number as sn
    from circuits.registry import get_block
    from circuits.render import instance_card, model_include, render_subckt

    block = get_block(block_name)
    if len(xs) != int(v["n_inputs"]):
        raise ValueError(f"offset_circuit: {len(xs)} input levels for n_inputs = {int(v['n_inputs'])}")
    lines = [f"* {block_name} offset solve: y = {y:g}, Y = 0, x = {', '.join(f'{x:g}' for x in xs)}",
             f".include {model_include()}",
             render_subckt(block, v, "fb")]
    lines += [f"v{p.name} {p.name} 0 dc {sn(v[p.bias_param])}" for p in block.port_list(v) if p.kind == "supply"]
    half = y * v["y_scale_v"] / 2
    lines += [f"vyp yp 0 dc {sn(v['tb_y_cm'] + half)}", f"vyn yn 0 dc {sn(v['tb_y_cm'] - half)}", "vytgt ytgt 0 dc 0",
              "vmb wbias wbh 0", "rwb wbh 0 100", "vm1 w1 w1h 0", "rw1 w1h 0 100"]
    waveforms = waveforms or {}
    if unknown := sorted(set(waveforms) - set(range(1, len(xs) + 1))):
        raise ValueError(f"offset_circuit: waveforms for inputs {unknown}, which the circuit has not")

    def source(k: int, x: float) -> str:
        if k not in waveforms:
            return f"dc {sn(x * v['x_scale_v'])}"
        return "pwl(" + " ".join(f"{sn(t)} {sn(level * v['x_scale_v'])}" for t, level in waveforms[k]) + ")"

    lines += [f"vx{k} x{k} 0 {source(k, x)}" for k, x in enumerate(xs, 1)]
    lines += [f"rw{k} w{k} 0 100" for k in range(2, len(xs) + 1)]
    lines.append(instance_card("fb", block, v, "fb", {}))
    return "\n".join(lines) + "\n"


def write_metrics(v: Mapping[str, float], curves: Mapping, fs: float, settle: Mapping[str, float],
                  dc: Mapping, y: np.ndarray, n: int) -> dict:
    """The metrics both feedbacks report alike: full scale, the write errors (worst, per curve, with the
    offsets trimmed), settling, and copy 1's supply currents and power at y = 0."""
    err, bias_err, input_err = curve_errors(curves, fs)
    i0 = int(np.argmin(np.abs(y)))
    i_vdd, i_vss = float(-dc["i(vvdd1)"][i0]), float(dc["i(vvss1)"][i0])
    return {
        "full_scale_A": fs,
        "i_write_per_dw_A": v["i_write_per_dw_a"],
        "bias_max_error_pct_fs": bias_err,
        "inputs_max_error_pct_fs": input_err,
        "max_error_pct_fs": max(bias_err, input_err),
        **dict(zip(("bias_error_offset_trimmed_pct_fs", "inputs_error_offset_trimmed_pct_fs"),
                   offset_trimmed_errors(curves, fs))),
        **{f"error_pct_fs[{name}]": e for name, e in err.items()},
        **settle,
        "settling_1pct_fs_s": max(settle.values()),
        "supply_current_vdd_A": i_vdd,
        "supply_current_vss_A": i_vss,
        "power_W": i_vdd * v["vdd"] - i_vss * v["vss"],
        "n_inputs": n,
    }


def metric_units(metrics: Mapping) -> dict[str, str]:
    """Each metric's unit, from its name: the suffixes _s, _A, _W, _V, _J first (``settling_1pct_fs_s`` is in
    seconds), else % where it says ``pct``, else 1."""
    suffix = {"_s": "s", "_A": "A", "_W": "W", "_V": "V", "_J": "J"}
    return {key: suffix.get(key[key.rfind("_"):], "%" if "pct" in key else "1") for key in metrics}


@dataclass(frozen=True)
class WriteBench:
    """One run of a feedback block's characterization testbench, and what both characterizers read from it."""

    values: dict
    n: int  # input synapses driven
    fs: float  # full scale: |i_write_per_dw_a| eta_lambda_half 32/27 (A)
    y: np.ndarray  # the DC sweep in units of y
    dc: Mapping
    tr: Mapping
    curves: dict  # name -> (analytic i_write, circuit i_write), write_curves
    engine: str

    def settling(self, band: float) -> dict:
        """write_settling after both edges of the testbench's steps, to ``band`` of full scale."""
        t_fall = T_STEP_S + T_EDGE_S + self.values["tb_t_hold"]
        return write_settling(self.tr, self.n, T_STEP_S, t_fall, self.fs, band)


def run_write_testbench(block_name: str, overrides: Mapping, engine) -> WriteBench:
    from circuits.render import render

    netlist = render(block_name, overrides, kind="testbench")
    v = netlist.values
    n = int(v["n_inputs"])
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=300)
    dc = result.plot("dc").vectors
    y = np.asarray(dc["sweep"]) / v["y_scale_v"]
    return WriteBench(values=v, n=n, fs=write_full_scale_A(v), y=y,
                      dc=dc, tr=result.plot("tran").vectors, curves=write_curves(v, dc, y, n, TB_X),
                      engine=result.engine)


def write_checks(metrics: Mapping[str, float], max_error_pct_fs: float, max_settling_s: float) -> list:
    """The checks of every feedback: the bias and input write errors and the 1 % settling, each its limit."""
    from cosim.characterize import Check

    return [Check("bias_max_error_pct_fs", metrics["bias_max_error_pct_fs"], max_error_pct_fs, "%"),
            Check("inputs_max_error_pct_fs", metrics["inputs_max_error_pct_fs"], max_error_pct_fs, "%"),
            Check("settling_1pct_fs_s", metrics["settling_1pct_fs_s"], max_settling_s, "s")]
