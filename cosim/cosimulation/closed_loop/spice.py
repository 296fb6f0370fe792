"""The closed-loop netlist (synapse crossbar, current neurons, the neuron kind's feedback circuits:
sgd_feedback or opfree_feedback, write switches) and its SPICE run.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from circuits.device import PAPER
from circuits.feedback_contract import x_pin_codes
from cosim.cosimulation.closed_loop.config import (
    FEEDBACK_STAGES,
    R_SWITCH_OFF_OHM,
    R_SWITCH_ON_OHM,
    R_TRACK_OHM,
    TAU_TRACK_S,
    ClosedLoopConfig,
    Inputs,
    block_values,
)

# ------------------------------------------------------------------------------ synapse

@dataclass(frozen=True)
class SynapseCircuit:
    """How the netlist instantiates one synapse (pluggable).

    Ports of the subcircuit, in this order: ``vin`` (read line, V_source x), ``vneg`` (the
    line at -V_source x for the parallel conductance of eq. 4), ``out`` (crossbar row, at
    virtual ground), ``hp``, ``hn`` (heavy-metal write path, R_write between them; a current
    from hp to hn is the write current), ``s`` (state node, brought out for the record and
    the initial condition). ``state_to_weight(v, w0)`` converts the state voltage to weight.
    """

    name: str
    subckt: str
    instance: Callable[..., str]
    state_to_weight: Callable[[np.ndarray, np.ndarray], np.ndarray]
    description: str
    initial_state: Callable[[float], float] = lambda w0: 0.0  # .ic of the state node for initial weight w0
    parallel_outside: bool = False  # the netlist adds 1/C_parallel from vneg to out


def behavioural_synapse(config: ClosedLoopConfig, device=PAPER) -> SynapseCircuit:
    """The synapse as a behavioural subcircuit (eq. 1 with hard bounds, eq. 3 read).

    The state node holds the weight change since t = 0, dw = v(s) (1 V per unit weight;
    a change-only state keeps ngspice's relative tolerance relative to the change, not to
    w0), on a 1 pF capacitor charged by k i_hm with k = 1 pF / (di/dC scale t_pulse), so a
    write current i held for one t_pulse moves w by i / (di/dC scale): eq. 1 in weight
    units. Hard bounds: the charging stops at w0 + dw = +-w_max in the direction that
    would leave the range. Read: conductance C = C_parallel + scale (w0 + dw) from vin to
    out and 1/C_parallel from vneg to out (eqs 3-4).
    """
    from circuits.params import spice_number as sn

    w_max = config.w_max_value
    scale = device.conductance_scale_S(w_max)
    cpar = device.C_parallel_S
    didc = device.di_dC_A_per_S(config.pulse)
    k = 1e-12 / (didc * scale * config.t_write_s)
    r_hm = device.R_write_ohm
    subckt = "\n".join([
        "* behavioural DW-MTJ synapse: state = weight change since t = 0 (1 V per unit weight)",
        ".subckt cl_synapse vin vneg out hp hn s w0=0",
        f"r_hm hp hn {sn(r_hm)}",
        f"b_int 0 s i = {sn(k / r_hm)}*(max(v(hp)-v(hn),0)*u({sn(w_max)}-{{w0}}-v(s))"
        f" + min(v(hp)-v(hn),0)*u(v(s)+{{w0}}+{sn(w_max)}))",
        "c_s s 0 1p",
        f"b_rd vin out i = ({sn(cpar)}+{sn(scale)}*({{w0}}+v(s)))*(v(vin)-v(out))",
        f"r_par vneg out {sn(1.0 / cpar)}",
        ".ends cl_synapse",
    ])

    def instance(name, vin, vneg, out, hp, hn, s, w0):
        return f"x{name} {vin} {vneg} {out} {hp} {hn} {s} cl_synapse w0={sn(float(w0))}"

    return SynapseCircuit(name="cl_synapse (behavioural, cosim.cosimulation.closed_loop)", subckt=subckt, instance=instance,
                          state_to_weight=lambda v, w0: np.asarray(w0) + np.asarray(v),
                          description="eq. 1 state integrator with hard bounds, eq. 3-4 read conductances")


def dw_synapse_circuit(config: ClosedLoopConfig, w0: np.ndarray, device=PAPER,
                       outputs: Sequence[int] | None = None) -> SynapseCircuit:
    """Part A's ``dw_synapse`` block (circuits/blocks/dw_synapse.py): state s in [0, 1] =
    wall position, C = C_min + s (C_max - C_min), so w = (s - 1/2) 2 w_max (eq. 3). One
    subcircuit per synapse (its s_init = the initial weight's wall position is a block
    parameter); the parallel conductance of eq. 4 is added by the netlist. ``outputs``: the rows
    of ``w0`` whose subcircuits are rendered (default: all)."""
    from circuits.registry import get_block
    from circuits.render import render_subckt

    block = get_block("dw_synapse")
    w_max = config.w_max_value
    texts, names = [], {}
    rows = range(len(w0)) if outputs is None else outputs
    for o, m in ((o, m) for o in rows for m in range(np.shape(w0)[1])):
        w = float(w0[o][m])
        values = block.resolve({"t_pulse": config.t_write_s, "s_init": 0.5 + w / (2 * w_max),
                                "c_max": device.C_max_S, "c_min": device.C_min_S, "r_write": device.R_write_ohm})
        names[f"syn{o}_{m}"] = f"dws{o}_{m}"
        texts.append(render_subckt(block, values, f"dws{o}_{m}"))

    def instance(name, vin, vneg, out, hp, hn, s, w0_):
        return f"x{name} {hp} {hn} {vin} {out} {s} {names[name]}"

    return SynapseCircuit(name="dw_synapse (circuits/blocks/dw_synapse.py)", subckt="".join(texts),
                          instance=instance,
                          state_to_weight=lambda v, w0_: (np.asarray(v) - 0.5) * 2 * w_max,
                          description="part A's behavioural DW-MTJ block, one subcircuit per initial state",
                          initial_state=lambda w: 0.5 + float(w) / (2 * w_max), parallel_outside=True)


def make_synapse(config: ClosedLoopConfig, w0: np.ndarray, outputs: Sequence[int] | None = None) -> SynapseCircuit:
    """The synapse subcircuit(s) of ``config.synapse`` for the rows ``outputs`` of ``w0`` (default: all)."""
    if config.synapse == "dw_synapse":
        return dw_synapse_circuit(config, w0, outputs=outputs)
    return behavioural_synapse(config)


# ------------------------------------------------------------------------------ netlist

def _const_or_pwl(name: str, p: str, n: str, values: np.ndarray, T: float, edge: float,
                  initial: float | None = None, t0: float = 0.0) -> str:
    """A DC source if the stream (with its value before sample 0, ``initial``) is constant,
    else a held PWL source."""
    from circuits.params import spice_number
    from cosim.cosimulation.stimulus import HeldStream, pwl_card

    values = np.asarray(values, float)
    if np.all(values == values[0]) and (initial is None or initial == values[0]):
        return f"{name} {p} {n} dc {spice_number(values[0])}"
    return pwl_card(name, p, n, HeldStream(values, T, edge, initial, t0), "v")


def build_circuit(config: ClosedLoopConfig, inputs: Inputs, w0: np.ndarray,
                  synapse: SynapseCircuit | None = None, outputs: Sequence[int] | None = None,
                  window: tuple[int, int] | None = None) -> tuple[str, list, dict]:
    """The closed-loop netlist (title first, no .end), its transient, and a map of names.

    ``outputs``: the output columns in this netlist (default: all); ``window``: the samples
    [a, b) it simulates (default: all), starting at t = 0 from the weights ``w0`` (outputs,
    n_inputs + 1; the weights before sample a). Returns (circuit, [Tran], info) with
    info["state_nodes"] {output: [state node of input 0 (bias), 1, ...]}.
    """
    from circuits.netlist import Tran
    from circuits.params import spice_number as sn
    from circuits.registry import get_block
    from circuits.render import instance_card, model_include, render_subckt
    from circuits.render import port_nets
    from cosim.cosimulation.behavioural import y_buffer_cards, y_buffer_header
    from cosim.presets import NEURONS

    synapse = synapse or make_synapse(config, w0, outputs)
    neuron = get_block(NEURONS[config.neuron])
    feedback = get_block(config.feedback_block)
    nv, fv = block_values(config)
    K, N = config.n_inputs, config.outputs
    outs = tuple(range(N)) if outputs is None else tuple(outputs)
    a, b = (0, config.samples) if window is None else window
    T, edge, tr = config.t_sample_s, config.t_edge_s, config.t_read_s
    xa = inputs.x_aug[a:b]
    Y = inputs.targets(N)[a:b]
    n = len(xa)
    # a transient that starts at sample a > 0 starts where the previous sample left the circuit:
    # settled (power-up or operating point) at sample a - 1's inputs and targets, then the edge
    # into sample a
    x_before = inputs.x_aug[a - 1] if a > 0 else None
    Y_before = inputs.targets(N)[a - 1] if a > 0 else None

    def before(values, m, scale):  # the scaled value before sample a, or None at a = 0
        return None if values is None else scale * float(values[m])

    Vs = PAPER.V_source_V
    part = "" if outs == tuple(range(N)) else f" (output{'s' if len(outs) > 1 else ''} {', '.join(map(str, outs))})"
    part += "" if (a, b) == (0, config.samples) else f", samples {a}..{b - 1}"
    lines = [f"* dwcosim closed loop: {K} inputs + bias x {N} outputs{part}, {n} samples, "
             f"t_read {sn(tr)}s + t_write {sn(config.t_write_s)}s",
             f".include {model_include()}",
             render_subckt(neuron, nv, "neuron"), render_subckt(feedback, fv, "feedback"), synapse.subckt,
             f".model cl_sw sw vt=0.5 vh=0.1 ron={sn(R_SWITCH_ON_OHM)} roff={sn(R_SWITCH_OFF_OHM)}"]

    def supplies(block, values, tag: str) -> list[str]:
        # every instance has its own ideal supply sources: the same circuit as one shared supply
        # net, but without a matrix row that touches every transistor of the column (ngspice's
        # sparse LU reorders such a matrix far more slowly: 4.1 s -> 0.33 s at 14 x 14, one column)
        return [f"v{port.name}_{tag} {port.name}_{tag} 0 dc {sn(values[port.bias_param])}"
                for port in block.port_list(values) if port.kind == "supply"]

    # clocks: clkr = 1 V during the read phase, clkw = 1 V during the write phase
    ce = edge / 2
    t0 = config.power_up_s  # 0: the transient starts from the operating point
    lines.append(f"vclkr clkr 0 pulse(1 0 {sn(t0 + tr - ce)} {sn(ce)} {sn(ce)} {sn(config.t_write_s - ce)} {sn(T)})")
    lines.append(f"vclkw clkw 0 pulse(0 1 {sn(t0 + tr - ce)} {sn(ce)} {sn(ce)} {sn(config.t_write_s - ce)} {sn(T)})")
    # input lines: crossbar read (V_source x), parallel line (-V_source x), feedback copy (x_scale_v times the x
    # pin's code: x itself, or for gated steering cells X_OFF_CODE where the cell is off, from the whole stream so that
    # a transient's last samples look ahead into the next)
    for m in range(K + 1):
        lines.append(_const_or_pwl(f"vxp{m}", f"xp{m}", "0", Vs * xa[:, m], T, edge, before(x_before, m, Vs), t0))
        lines.append(_const_or_pwl(f"vxn{m}", f"xn{m}", "0", -Vs * xa[:, m], T, edge, before(x_before, m, -Vs), t0))
        if m >= 1:
            xs = fv["x_scale_v"]
            codes = x_pin_codes(fv, inputs.x_aug[:, m])
            lines.append(_const_or_pwl(f"vxf{m}", f"xf{m}", "0", xs * codes[a:b], T, edge,
                                       None if a == 0 else xs * float(codes[a - 1]), t0))
    if config.spice_options:
        lines.append(".options " + " ".join(f"{k}={v if isinstance(v, str) else sn(v)}"
                                            for k, v in config.spice_options))
    state: dict[int, list[str]] = {}
    ics, saves, dummies = [], [], []
    n_groups = config.feedback_copies
    if config.y_buffer:
        lines += y_buffer_header()
    g_track = 1e-12 / TAU_TRACK_S  # 1 pF hold capacitor
    for o in outs:
        state[o] = []
        ys = fv["ytgt_scale_v"]
        lines.append(_const_or_pwl(f"vyt{o}", f"ytgt{o}", "0", ys * Y[:, o], T, edge, before(Y_before, o, ys), t0))
        # crossbar row at virtual ground; track-and-hold of its current; the neuron's input current
        lines.append(f"vrow{o} row{o} 0 dc 0")
        for m in range(K + 1):
            s = f"s{o}_{m}"
            state[o].append(s)
            lines.append(synapse.instance(f"syn{o}_{m}", f"xp{m}", f"xn{m}", f"row{o}", f"hm{o}_{m}", "0", s,
                                          w0[o, m]))
            # .ic on every state: the operating point must not move the states (dw_synapse's
            # 1e15 Ohm retention resistor turns the 1e-13 A through an open write switch into
            # a large DC offset of its state; the behavioural cl_synapse has no DC path at all)
            ics.append(f"v({s})={sn(synapse.initial_state(w0[o, m]))}")
            if synapse.parallel_outside:
                lines.append(f"r_par{o}_{m} xn{m} row{o} {sn(1.0 / PAPER.C_parallel_S)}")
        lines.append(f"b_trk{o} 0 hld{o} i = {sn(g_track)}*v(clkr)*({sn(R_TRACK_OHM)}*i(vrow{o})-v(hld{o}))")
        lines.append(f"c_hld{o} hld{o} 0 1p")
        lines.append(f"b_inj{o} 0 inp{o} i = v(hld{o})/{sn(R_TRACK_OHM)}")
        lines += supplies(neuron, nv, f"n{o}")
        nets_n = port_nets(neuron, nv, f"n{o}", {"outp": f"yp{o}", "outn": f"yn{o}"})
        nets_n[next(p.name for p in neuron.port_list(nv) if p.kind == "input")] = f"inp{o}"
        lines.append(instance_card(f"neu{o}", neuron, nv, "neuron", nets_n))
        y_nets = {"yp": f"yp{o}", "yn": f"yn{o}"}
        if config.y_buffer:  # the copies see y through the buffer; the neuron drives only its inputs
            lines += y_buffer_cards(str(o), f"yp{o}", f"yn{o}", f"ypb{o}", f"ynb{o}")
            y_nets = {"yp": f"ypb{o}", "yn": f"ynb{o}"}
        # ceil(K/4) feedback instances, each exactly the extracted one (4 input stages), sharing y
        # and Y: instance g writes the bias (g = 0 only) and inputs 4g+1..4g+4; stages beyond K
        # get x = 0 and a dummy R_write, bias writes of g > 0 go to a dummy R_write
        for g in range(n_groups):
            rename = {**y_nets, "ytgt": f"ytgt{o}", "dw": f"dw{o}_{g}",
                      "wbias": f"w{o}_0" if g == 0 else f"wu{o}_{g}_b"}
            if g > 0:
                dummies.append(rename["wbias"])
            for k in range(1, FEEDBACK_STAGES + 1):
                m = FEEDBACK_STAGES * g + k
                rename[f"x{k}"] = f"xf{m}" if m <= K else "0"
                rename[f"w{k}"] = f"w{o}_{m}" if m <= K else f"wu{o}_{g}_{k}"
                if m > K:
                    dummies.append(rename[f"w{k}"])
            lines += supplies(feedback, fv, f"f{o}_{g}")
            lines.append(instance_card(f"fb{o}_{g}", feedback, fv, "feedback",
                                       port_nets(feedback, fv, f"f{o}_{g}", rename)))
        # write steering: read phase into a dummy R_write, write phase into the heavy metal
        for m in range(K + 1):
            w = f"w{o}_{m}"
            lines.append(f"s_w{o}_{m} {w} hm{o}_{m} clkw 0 cl_sw")
            lines.append(f"s_d{o}_{m} {w} dm{o}_{m} clkr 0 cl_sw")
            lines.append(f"r_dm{o}_{m} dm{o}_{m} 0 {sn(PAPER.R_write_ohm)}")
        saves += [f"v(yp{o})", f"v(yn{o})", f"v(hld{o})", f"v(dw{o}_0)"]
    for w in dummies:
        lines.append(f"r_{w} {w} 0 {sn(PAPER.R_write_ohm)}")
    saves += [f"v({s})" for o in outs for s in state[o]]
    if ics:
        lines.append(".ic " + " ".join(ics))
    for k in range(0, len(saves), 40):
        lines.append(".save " + " ".join(saves[k:k + 40]))
    # power-up start (t0 > 0): no operating point (uic): every node but the states starts at 0 V and
    # the circuit settles for t0 at the inputs before sample a, with the writes steered to the dummies
    tran = Tran(step_s=T / 100, stop_s=t0 + n * T, start_s=0.0, max_step_s=config.max_step_value_s,
                uic=t0 > 0)
    return "\n".join(lines) + "\n", [tran], {"state_nodes": state, "neuron_values": nv, "feedback_values": fv,
                                              "synapse": synapse.name, "feedback_instances_per_output": n_groups,
                                              "y_buffer": config.y_buffer, "outputs": outs, "window": (a, b),
                                              "unused_write_stages_per_output": n_groups * FEEDBACK_STAGES - K}



# ------------------------------------------------------------------------------ runs

@dataclass
class SpiceRun:
    weights: np.ndarray  # (samples + 1, outputs, n_inputs + 1): before sample 0, after each sample
    z_read: np.ndarray  # (samples, outputs): held I_read / (V_source scale) at the end of each read
    y_read: np.ndarray  # (samples, outputs)
    wall_s: float
    ngspice_s: float  # ngspice time of every transient, summed (the shards ran ``workers`` at a time)
    netlist_lines: int  # of the largest netlist
    info: dict


@dataclass
class WindowRun:
    """One transient: the outputs ``outputs`` over the samples [a, b)."""

    outputs: tuple[int, ...]
    window: tuple[int, int]
    weights: np.ndarray  # (b - a + 1, len(outputs), n_inputs + 1): at the start, after each sample
    z_read: np.ndarray  # (b - a, len(outputs))
    y_read: np.ndarray
    ngspice_s: float
    netlist_lines: int
    info: dict


def simulate_window(config: ClosedLoopConfig, inputs: Inputs, w_start: np.ndarray, engine,
                    outputs: Sequence[int], window: tuple[int, int], timeout_s: float = 7200.0) -> WindowRun:
    """Build and simulate the netlist of ``outputs`` over the samples ``window`` from the
    weights ``w_start`` (outputs x (n_inputs + 1), all outputs; only ``outputs`` are used)."""
    from cosim.cosimulation.waveform import sample

    outputs = tuple(outputs)
    synapse = make_synapse(config, w_start, outputs)
    circuit, analyses, info = build_circuit(config, inputs, w_start, synapse, outputs=outputs, window=window)
    result = engine.run(circuit, analyses, timeout_s=timeout_s)
    t = np.asarray(result["time"], float)
    n, T = window[1] - window[0], config.t_sample_s
    # states at the end of every sample (and at t = 0); the read at 98 % of the read phase
    t0 = config.power_up_s
    t_end = t0 + np.arange(n + 1) * T
    t_end[-1] = min(t_end[-1], t[-1])
    t_rd = t0 + np.arange(n) * T + 0.98 * config.t_read_s
    W = np.empty((n + 1, len(outputs), config.n_inputs + 1))
    for j, o in enumerate(outputs):
        for m, node in enumerate(info["state_nodes"][o]):
            v = sample(t, np.asarray(result[f"v({node})"], float), t_end)
            W[:, j, m] = synapse.state_to_weight(v, w_start[o, m])
    scale = PAPER.conductance_scale_S(config.w_max_value)
    fv = info["feedback_values"]
    z = np.column_stack([sample(t, np.asarray(result[f"v(hld{o})"]), t_rd) / R_TRACK_OHM / (PAPER.V_source_V * scale)
                         for o in outputs])
    y = np.column_stack([sample(t, np.asarray(result[f"v(yp{o})"]) - np.asarray(result[f"v(yn{o})"]), t_rd)
                         / fv["y_scale_v"] for o in outputs])
    return WindowRun(outputs=outputs, window=tuple(window), weights=W, z_read=z, y_read=y,
                     ngspice_s=float(result.elapsed_s), netlist_lines=circuit.count("\n"),
                     info={k: v for k, v in info.items() if k not in ("state_nodes", "outputs", "window")})


def run_spice(config: ClosedLoopConfig, inputs: Inputs, w0: np.ndarray, engine, timeout_s: float = 7200.0,
              progress=None, workers: int = 1, checkpoints=None) -> SpiceRun:
    """The whole SPICE run: every shard of ``config.shard_outputs()``, each as transients of
    ``config.chunk_samples`` samples in turn (the next starts from the last one's final
    weights), ``workers`` shards at a time (threads; ``engine`` must then run circuits from
    several threads at once: :class:`cosim.engines.threads.ThreadLocalEngine`,
    :class:`cosim.engines.remote.DaskEngine`). ``checkpoints``: a
    :class:`cosim.cosimulation.closed_loop.checkpoints.Checkpoints`, which keeps each shard's
    finished samples and gives them back on a rerun (only the rest is simulated)."""
    from concurrent.futures import ThreadPoolExecutor

    start = time.perf_counter()
    shards = config.shard_outputs()
    N, M = config.outputs, config.n_inputs + 1
    n = config.samples
    W = np.full((n + 1, N, M), np.nan)
    W[0] = w0
    z, y = np.full((n, N), np.nan), np.full((n, N), np.nan)
    nv, fv = block_values(config)
    totals = {"ngspice_s": 0.0, "lines": 0, "transients": 0, "resumed": {},
              "info": {"neuron_values": nv, "feedback_values": fv, "synapse": config.synapse,
                       "feedback_instances_per_output": config.feedback_copies, "y_buffer": config.y_buffer}}

    lock = threading.Lock()  # the shards' threads add to the totals
    stop = threading.Event()  # a shard failed (or Ctrl-C): the others stop after their transient

    def run_shard(outs: tuple[int, ...]) -> None:
        cols = list(outs)
        label = _shard_label(config, outs)
        first, w = 0, np.array(w0, float)
        spent = np.zeros(n)  # ngspice seconds of each sample of this shard
        if checkpoints is not None:
            done = checkpoints.load(outs)
            if done is not None:
                first = done.samples
                W[: first + 1, cols], z[:first, cols], y[:first, cols] = done.weights, done.z_read, done.y_read
                w[cols] = done.weights[-1]
                totals["resumed"][label] = first
                spent[:first] = done.ngspice_s
                totals["ngspice_s"] += float(done.ngspice_s.sum())
                if progress:
                    progress(f"{label}: samples 0..{first - 1} from the checkpoint, not simulated again"
                             if first else f"{label}: checkpoint empty")
        for a, b in config.windows(first):
            if stop.is_set():
                return
            part = simulate_window(config, inputs, w, engine, outs, (a, b), timeout_s=timeout_s)
            W[a + 1: b + 1, cols] = part.weights[1:]
            z[a:b, cols], y[a:b, cols] = part.z_read, part.y_read
            w[cols] = part.weights[-1]
            with lock:
                totals["ngspice_s"] += part.ngspice_s
                totals["lines"] = max(totals["lines"], part.netlist_lines)
                totals["info"].update(part.info)
                totals["transients"] += 1
            spent[a:b] = part.ngspice_s / (b - a)
            if checkpoints is not None:
                checkpoints.save(outs, W[: b + 1, cols], z[:b, cols], y[:b, cols], spent[:b])
            if progress:
                progress(f"{label}: sample{'s' if b - a > 1 else ''} {a}{f'..{b - 1}' if b - a > 1 else ''} "
                         f"of {n} done (ngspice {part.ngspice_s:.1f} s, {part.netlist_lines} netlist lines)")

    if progress:
        per = "" if config.chunk_samples == 0 else f", {config.chunk_samples} sample(s) per transient"
        progress(f"ngspice: {config.n_synapses} synapses, {n} samples, {len(shards)} netlist(s) "
                 f"({config.shard} shards{per}), {min(workers, len(shards))} at a time")
    if workers <= 1 or len(shards) == 1:
        for outs in shards:
            run_shard(outs)
    else:
        with ThreadPoolExecutor(max_workers=min(workers, len(shards)), thread_name_prefix="shard") as pool:
            futures = [pool.submit(run_shard, outs) for outs in shards]
            try:
                for f in futures:
                    f.result()  # the first failure is raised; the others stop after their transient
            except BaseException:
                stop.set()
                for f in futures:
                    f.cancel()
                raise
    info = {**totals["info"], "shards": len(shards), "shard": config.shard, "chunk_samples": config.chunk_samples,
            "transients": totals["transients"], "workers": min(workers, len(shards)),
            "resumed_samples": totals["resumed"]}
    return SpiceRun(weights=W, z_read=z, y_read=y, wall_s=time.perf_counter() - start,
                    ngspice_s=totals["ngspice_s"], netlist_lines=totals["lines"], info=info)


def _shard_label(config: ClosedLoopConfig, outs: tuple[int, ...]) -> str:
    if config.shard == "column":
        return f"column {outs[0]}"
    return "network"
