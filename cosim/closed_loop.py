"""The closed loop fully in SPICE for a reduced network, and its Python twin (issue 7, part C).

A network of ``side x side`` downsampled inputs plus a bias and ``outputs`` output
nodes is one ngspice netlist: a crossbar of synapse subcircuits whose conductances
follow their own state nodes, one current neuron and one SGD feedback circuit per
output, and write paths that steer the feedback's write currents into the synapses'
heavy-metal layers, which move the states. The same network is trained by the Python
circuit-in-the-loop model (the extracted behaviour of the same neuron + feedback,
:mod:`cosim.behavioural`, and the device model :class:`cosim.synapse.SynapseArray`)
with the same inputs, initial weights, sample order and scales; every weight's
trajectory is compared (NRMSE). Design and numbers: docs/closed_loop.md.

Timing of sample k (period T = t_read + t_write, t_write = t_pulse):

    [k T, k T + t_read)          read: x_k and Y_k applied (edge t_edge); the track-and-hold
                                 of every row current tracks; neuron and feedback settle;
                                 the write currents flow into dummy 100 Ohm loads.
    [k T + t_read, (k+1) T)      write: the track-and-hold holds I_read (the neuron, the
                                 feedback and hence the write currents stay at the values of
                                 the read); the write switches steer each write current into
                                 its synapse's heavy-metal R_write for t_pulse: the state
                                 moves by eq. 1 (dC = i / (di/dC)).

The Python model does the same sequence: read z from the device state, y and the write
currents from the extracted DC behaviour at that z, one write pulse per synapse.
"""

from __future__ import annotations

import csv
import io
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from cosim.device import PAPER, PULSE_WIDTHS_S, pulse_key
from cosim.errors import InputError

#: Allowed sides of the downsampled image (must divide 28).
SIDES = (1, 2, 4, 7, 14, 28)
NEURON = "current"  # the Fig. 4(a) current neuron: settles in ~5 ns (the voltage neuron needs 120 ns)
#: Input stages per sgd_feedback instance (its n_inputs limit, and the extraction's): an output
#: with K inputs gets ceil(K/4) instances sharing its y and Y.
FEEDBACK_STAGES = 4
#: Track-and-hold: volts per ampere of the held row current (1 V per uA), and its time constant.
R_TRACK_OHM = 1e6
TAU_TRACK_S = 20e-12
#: Write switches (ngspice ``sw``): on/off resistance; the control clocks swing 0..1 V.
R_SWITCH_ON_OHM = 1.0
R_SWITCH_OFF_OHM = 1e12


@dataclass(frozen=True)
class ClosedLoopConfig:
    """One closed-loop run: network size, samples, timing, scales, initial weights."""

    inputs_side: int = 2
    outputs: int = 2
    samples: int = 20
    pulse: str = "5ns"
    t_read_s: float = 10e-9
    t_edge_s: float = 0.1e-9
    w_max: float | None = None  # eq. 3 scale; None: the paper setup's (golden stream) w_max
    init_scale: float = 1.0  # initial weights uniform in +-init_scale (weight units)
    seed: int = 0
    opamp_macro: bool = False  # feedback op-amps: transistor level (False) or opamp_macro
    start: int = 0  # first sample of the selection
    synapse: str = "dw_synapse"  # dw_synapse (part A's block) or behavioural (cl_synapse, this module)

    def __post_init__(self) -> None:
        if self.inputs_side not in SIDES:
            raise InputError(f"--inputs-side must divide 28 (one of {SIDES}), got {self.inputs_side}")
        if not 1 <= self.outputs <= 10:
            raise InputError(f"--outputs must be in 1..10, got {self.outputs}")
        if not 1 <= self.samples <= 100000:
            raise InputError(f"--samples must be in 1..100000, got {self.samples}")
        object.__setattr__(self, "pulse", pulse_key(self.pulse))
        if not 1e-9 <= self.t_read_s <= 1e-6:
            raise InputError(f"--t-read must be in [1n, 1u] s, got {self.t_read_s:g} s")
        if not 1e-12 <= self.t_edge_s <= 0.2 * min(self.t_read_s, self.t_write_s):
            raise InputError("--t-edge must be in [1 ps, 20 % of the shorter phase]")
        if self.w_max is not None and not (0 < self.w_max < 100):
            raise InputError(f"--w-max must be in (0, 100), got {self.w_max}")
        if not 0 <= self.init_scale < self.w_max_value:
            raise InputError(f"--init-scale must be in [0, w_max = {self.w_max_value:.4g}), got {self.init_scale}")
        if self.synapse not in ("dw_synapse", "behavioural"):
            raise InputError(f"--synapse must be dw_synapse or behavioural, got {self.synapse!r}")
        if self.start < 0:
            raise InputError(f"--start must be >= 0, got {self.start}")

    @property
    def n_inputs(self) -> int:
        return self.inputs_side ** 2

    @property
    def t_write_s(self) -> float:
        return PULSE_WIDTHS_S[self.pulse]

    @property
    def t_sample_s(self) -> float:
        return self.t_read_s + self.t_write_s

    @property
    def w_max_value(self) -> float:
        if self.w_max is not None:
            return float(self.w_max)
        from cosim.paths import golden_w_max

        return float(golden_w_max())

    @property
    def n_synapses(self) -> int:
        return self.outputs * (self.n_inputs + 1)


# ------------------------------------------------------------------------------ inputs

def downsample(x: np.ndarray, side: int) -> np.ndarray:
    """(n, 784) images -> (n, side^2): the mean of each (28/side) x (28/side) block, row major."""
    x = np.asarray(x, dtype=float)
    if side not in SIDES:
        raise InputError(f"side must divide 28 (one of {SIDES}), got {side}")
    f = 28 // side
    return x.reshape(-1, side, f, side, f).mean(axis=(2, 4)).reshape(-1, side * side)


def builtin_images(n: int, classes: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A small deterministic stand-in for MNIST when none is available: 28 x 28 images in
    [0, 1], class c lights a horizontal bar (rows 2c+2..2c+5) and a vertical bar
    (columns 2c+4..2c+7), plus sparse noise. Labels: consecutive blocks of ``classes``
    samples, each a seeded permutation of 0..classes-1. Sample k depends only on (seed, k):
    the first n samples are the same whatever n is."""
    blocks = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    labels = np.concatenate([blocks.permutation(classes) for _ in range(-(-n // classes))])[:n]
    img = np.zeros((n, 28, 28))
    for k, c in enumerate(labels):
        rng = np.random.default_rng(np.random.SeedSequence([seed, 2, k]))
        img[k, 2 * c + 2: 2 * c + 6, 3:25] = rng.uniform(0.6, 1.0, (4, 22))
        img[k, 3:25, 2 * c + 4: 2 * c + 8] = np.maximum(img[k, 3:25, 2 * c + 4: 2 * c + 8],
                                                        rng.uniform(0.6, 1.0, (22, 4)))
        noise = rng.random((28, 28)) < 0.05
        img[k][noise] = rng.uniform(0.0, 1.0, int(noise.sum()))
    return img.reshape(n, 784), labels.astype(np.int64)


@dataclass
class Inputs:
    x: np.ndarray  # (samples, n_inputs) in [0, 1]
    labels: np.ndarray  # (samples,)
    source: str

    @property
    def x_aug(self) -> np.ndarray:
        """(samples, n_inputs + 1): column 0 is the bias input x_0 = 1."""
        return np.column_stack([np.ones(len(self.x)), self.x])

    def targets(self, outputs: int) -> np.ndarray:
        """Y (samples, outputs): +1 for the sample's class, -1 for the others."""
        return np.where(self.labels[:, None] == np.arange(outputs)[None, :], 1.0, -1.0)


def load_inputs(config: ClosedLoopConfig, mnist=None, builtin: bool = False) -> Inputs:
    """The training samples: MNIST (``mnist``, $MNIST_DIR or the cache) downsampled, restricted
    to the classes 0..outputs-1 (one output per class, so every sample has one Y = +1), in
    the file's order from ``config.start``; without MNIST (or with ``builtin``) the built-in
    bar patterns, and the source says so."""
    from cosim import mnist as mnist_mod

    files = None
    if not builtin:
        try:
            files = mnist_mod.locate(mnist)
        except InputError:
            if mnist is not None:
                raise
    need = config.start + config.samples
    if files is None:
        x, labels = builtin_images(need, config.outputs, seed=config.seed)
        source = ("built-in bar patterns (no MNIST found: give --mnist DIR, set MNIST_DIR or run "
                  "`dwcosim fetch-mnist`)" if not builtin else "built-in bar patterns (--builtin)")
    else:
        images, labels = mnist_mod.load_pair(files.train_images, files.train_labels)
        keep = np.nonzero(labels < config.outputs)[0][:need]
        if keep.size < need:
            raise InputError(f"MNIST has only {keep.size} training samples of classes 0..{config.outputs - 1}")
        x = mnist_mod.scale_pixels(images[keep], 255.0)
        labels = labels[keep].astype(np.int64)
        source = (f"MNIST {files.train_images.name} in {files.directory}: the first {need} samples of "
                  f"classes 0..{config.outputs - 1}")
    x = downsample(x, config.inputs_side)[config.start:need]
    return Inputs(x=x, labels=np.asarray(labels)[config.start:need], source=source)


def initial_weights(config: ClosedLoopConfig) -> np.ndarray:
    """(outputs, n_inputs + 1) uniform in +-init_scale (column 0: bias), seeded."""
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 71]))
    return rng.uniform(-config.init_scale, config.init_scale, (config.outputs, config.n_inputs + 1))


# ------------------------------------------------------------------------------ blocks

def extraction_spec(config: ClosedLoopConfig):
    """The behavioural extraction (cosim.behavioural) of exactly the SPICE run's neuron + feedback."""
    from cosim.behavioural import ExtractionSpec

    fo = (("opamp_macro", 1.0),) if config.opamp_macro else ()
    return ExtractionSpec(w_max=config.w_max_value, neuron=NEURON, pulse=config.pulse, feedback_overrides=fo)


def block_values(config: ClosedLoopConfig) -> tuple[dict, dict]:
    """Neuron and feedback parameters: exactly those of the extraction (4 input stages per
    feedback instance, every stage loading its dw as in the extraction)."""
    nv, fv = extraction_spec(config).block_values()
    if int(fv["n_inputs"]) != FEEDBACK_STAGES:
        raise RuntimeError(f"the extraction's feedback has {fv['n_inputs']} input stages, expected {FEEDBACK_STAGES}")
    return nv, fv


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

    return SynapseCircuit(name="cl_synapse (behavioural, cosim.closed_loop)", subckt=subckt, instance=instance,
                          state_to_weight=lambda v, w0: np.asarray(w0) + np.asarray(v),
                          description="eq. 1 state integrator with hard bounds, eq. 3-4 read conductances")


def dw_synapse_circuit(config: ClosedLoopConfig, w0: np.ndarray, device=PAPER) -> SynapseCircuit:
    """Part A's ``dw_synapse`` block (circuits/blocks/dw_synapse.py): state s in [0, 1] =
    wall position, C = C_min + s (C_max - C_min), so w = (s - 1/2) 2 w_max (eq. 3). One
    subcircuit per synapse (its s_init = the initial weight's wall position is a block
    parameter); the parallel conductance of eq. 4 is added by the netlist."""
    from circuits.registry import get_block
    from circuits.render import render_subckt

    block = get_block("dw_synapse")
    w_max = config.w_max_value
    texts, names = [], {}
    for (o, m), w in np.ndenumerate(np.asarray(w0, float)):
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


SYNAPSES = ("dw_synapse", "behavioural")


def make_synapse(config: ClosedLoopConfig, w0: np.ndarray) -> SynapseCircuit:
    if config.synapse == "dw_synapse":
        return dw_synapse_circuit(config, w0)
    return behavioural_synapse(config)


# ------------------------------------------------------------------------------ netlist

def _pwl(name: str, p: str, n: str, values: np.ndarray, T: float, edge: float) -> str:
    from cosim.stimulus import HeldStream, pwl_card

    return pwl_card(name, p, n, HeldStream(np.asarray(values, float), T, edge), "v")


def _const_or_pwl(name: str, p: str, n: str, values: np.ndarray, T: float, edge: float) -> str:
    from circuits.params import spice_number

    values = np.asarray(values, float)
    if np.all(values == values[0]):
        return f"{name} {p} {n} dc {spice_number(values[0])}"
    return _pwl(name, p, n, values, T, edge)


def build_circuit(config: ClosedLoopConfig, inputs: Inputs, w0: np.ndarray,
                  synapse: SynapseCircuit | None = None) -> tuple[str, list, dict]:
    """The closed-loop netlist (title first, no .end), its transient, and a map of names.

    Returns (circuit, [Tran], info) with info["state_nodes"] (outputs, n_inputs + 1).
    """
    from circuits.netlist import Tran
    from circuits.params import spice_number as sn
    from circuits.registry import get_block
    from circuits.render import instance_card, model_include, render_subckt
    from cosim.harness import FEEDBACK, NEURONS, _nets

    synapse = synapse or make_synapse(config, w0)
    neuron = get_block(NEURONS[NEURON])
    feedback = get_block(FEEDBACK)
    nv, fv = block_values(config)
    K, N = config.n_inputs, config.outputs
    T, edge, tr = config.t_sample_s, config.t_edge_s, config.t_read_s
    xa = inputs.x_aug[: config.samples]
    Y = inputs.targets(N)[: config.samples]
    n = len(xa)
    Vs = PAPER.V_source_V
    lines = [f"* dwcosim closed loop: {K} inputs + bias x {N} outputs, {n} samples, "
             f"t_read {sn(tr)}s + t_write {sn(config.t_write_s)}s",
             f".include {model_include()}",
             render_subckt(neuron, nv, "neuron"), render_subckt(feedback, fv, "feedback"), synapse.subckt,
             f".model cl_sw sw vt=0.5 vh=0.1 ron={sn(R_SWITCH_ON_OHM)} roff={sn(R_SWITCH_OFF_OHM)}"]
    for block, values, tag in ((neuron, nv, "n"), (feedback, fv, "f")):
        for port in block.port_list(values):
            if port.kind == "supply":
                lines.append(f"v{port.name}_{tag} {port.name}_{tag} 0 dc {sn(values[port.bias_param])}")
    # clocks: clkr = 1 V during the read phase, clkw = 1 V during the write phase
    ce = edge / 2
    lines.append(f"vclkr clkr 0 pulse(1 0 {sn(tr - ce)} {sn(ce)} {sn(ce)} {sn(config.t_write_s - ce)} {sn(T)})")
    lines.append(f"vclkw clkw 0 pulse(0 1 {sn(tr - ce)} {sn(ce)} {sn(ce)} {sn(config.t_write_s - ce)} {sn(T)})")
    # input lines: crossbar read (V_source x), parallel line (-V_source x), feedback copy (x_scale_v x)
    for m in range(K + 1):
        lines.append(_const_or_pwl(f"vxp{m}", f"xp{m}", "0", Vs * xa[:, m], T, edge))
        lines.append(_const_or_pwl(f"vxn{m}", f"xn{m}", "0", -Vs * xa[:, m], T, edge))
        if m >= 1:
            lines.append(_const_or_pwl(f"vxf{m}", f"xf{m}", "0", fv["x_scale_v"] * xa[:, m], T, edge))
    state = np.empty((N, K + 1), dtype=object)
    ics, saves, dummies = [], [], []
    n_groups = -(-K // FEEDBACK_STAGES)
    g_track = 1e-12 / TAU_TRACK_S  # 1 pF hold capacitor
    for o in range(N):
        lines.append(_const_or_pwl(f"vyt{o}", f"ytgt{o}", "0", fv["ytgt_scale_v"] * Y[:, o], T, edge))
        # crossbar row at virtual ground; track-and-hold of its current; the neuron's input current
        lines.append(f"vrow{o} row{o} 0 dc 0")
        for m in range(K + 1):
            s = f"s{o}_{m}"
            state[o, m] = s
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
        nets_n = _nets(neuron, nv, "n", {"outp": f"yp{o}", "outn": f"yn{o}"})
        nets_n[next(p.name for p in neuron.port_list(nv) if p.kind == "input")] = f"inp{o}"
        lines.append(instance_card(f"neu{o}", neuron, nv, "neuron", nets_n))
        # ceil(K/4) feedback instances, each exactly the extracted one (4 input stages), sharing y
        # and Y: instance g writes the bias (g = 0 only) and inputs 4g+1..4g+4; stages beyond K
        # get x = 0 and a dummy R_write, bias writes of g > 0 go to a dummy R_write
        for g in range(n_groups):
            rename = {"yp": f"yp{o}", "yn": f"yn{o}", "ytgt": f"ytgt{o}", "dw": f"dw{o}_{g}",
                      "wbias": f"w{o}_0" if g == 0 else f"wu{o}_{g}_b"}
            if g > 0:
                dummies.append(rename["wbias"])
            for k in range(1, FEEDBACK_STAGES + 1):
                m = FEEDBACK_STAGES * g + k
                rename[f"x{k}"] = f"xf{m}" if m <= K else "0"
                rename[f"w{k}"] = f"w{o}_{m}" if m <= K else f"wu{o}_{g}_{k}"
                if m > K:
                    dummies.append(rename[f"w{k}"])
            lines.append(instance_card(f"fb{o}_{g}", feedback, fv, "feedback", _nets(feedback, fv, "f", rename)))
        # write steering: read phase into a dummy R_write, write phase into the heavy metal
        for m in range(K + 1):
            w = f"w{o}_{m}"
            lines.append(f"s_w{o}_{m} {w} hm{o}_{m} clkw 0 cl_sw")
            lines.append(f"s_d{o}_{m} {w} dm{o}_{m} clkr 0 cl_sw")
            lines.append(f"r_dm{o}_{m} dm{o}_{m} 0 {sn(PAPER.R_write_ohm)}")
        saves += [f"v(yp{o})", f"v(yn{o})", f"v(hld{o})", f"v(dw{o}_0)"]
    for w in dummies:
        lines.append(f"r_{w} {w} 0 {sn(PAPER.R_write_ohm)}")
    saves += [f"v({s})" for s in state.ravel()]
    if ics:
        lines.append(".ic " + " ".join(ics))
    for k in range(0, len(saves), 40):
        lines.append(".save " + " ".join(saves[k:k + 40]))
    tran = Tran(step_s=T / 100, stop_s=n * T, start_s=0.0, max_step_s=min(edge * 2, T / 40))
    return "\n".join(lines) + "\n", [tran], {"state_nodes": state, "neuron_values": nv, "feedback_values": fv,
                                              "synapse": synapse.name, "feedback_instances_per_output": n_groups,
                                              "unused_write_stages_per_output": n_groups * FEEDBACK_STAGES - K}


# ------------------------------------------------------------------------------ runs

@dataclass
class SpiceRun:
    weights: np.ndarray  # (samples + 1, outputs, n_inputs + 1): before sample 0, after each sample
    z_read: np.ndarray  # (samples, outputs): held I_read / (V_source scale) at the end of each read
    y_read: np.ndarray  # (samples, outputs)
    wall_s: float
    ngspice_s: float
    netlist_lines: int
    info: dict


def run_spice(config: ClosedLoopConfig, inputs: Inputs, w0: np.ndarray, engine, timeout_s: float = 7200.0,
              synapse: SynapseCircuit | None = None, progress=None) -> SpiceRun:
    from cosim.waveform import sample

    start = time.perf_counter()
    synapse = synapse or make_synapse(config, w0)
    circuit, analyses, info = build_circuit(config, inputs, w0, synapse)
    if progress:
        progress(f"ngspice: {config.n_synapses} synapses, {config.samples} samples, "
                 f"{circuit.count(chr(10))} netlist lines")
    result = engine.run(circuit, analyses, timeout_s=timeout_s)
    t = np.asarray(result["time"], float)
    n, T = config.samples, config.t_sample_s
    # states at the end of every sample (and at t = 0); the read at 98 % of the read phase
    t_end = np.concatenate([[0.0], (np.arange(1, n + 1)) * T])
    t_end[-1] = min(t_end[-1], t[-1])
    t_rd = np.arange(n) * T + 0.98 * config.t_read_s
    N, M = w0.shape
    W = np.empty((n + 1, N, M))
    for o in range(N):
        for m in range(M):
            v = sample(t, np.asarray(result[f"v({info['state_nodes'][o, m]})"], float), t_end)
            W[:, o, m] = synapse.state_to_weight(v, w0[o, m])
    scale = PAPER.conductance_scale_S(config.w_max_value)
    fv = info["feedback_values"]
    z = np.column_stack([sample(t, np.asarray(result[f"v(hld{o})"]), t_rd) / R_TRACK_OHM / (PAPER.V_source_V * scale)
                         for o in range(N)])
    y = np.column_stack([sample(t, np.asarray(result[f"v(yp{o})"]) - np.asarray(result[f"v(yn{o})"]), t_rd)
                         / fv["y_scale_v"] for o in range(N)])
    return SpiceRun(weights=W, z_read=z, y_read=y, wall_s=time.perf_counter() - start,
                    ngspice_s=float(result.elapsed_s), netlist_lines=circuit.count("\n"),
                    info={k: v for k, v in info.items() if k != "state_nodes"})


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
    writes c0 + c1 x + c2 x^2 at (z, Y) (cosim.behavioural.CircuitModel); one pulse per
    synapse through SynapseArray (eq. 1, hard bounds, paper device).

    This is a thin per-sample adapter over the extracted models: cosim.hardware_loop's
    train_hardware trains the 10 x 785 network by epochs and records no per-sample
    trajectory, so it cannot be used for a reduced network's trajectories.
    """
    from cosim.synapse import SynapseArray, get_preset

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
    """
    ws, wp = np.asarray(w_spice, float), np.asarray(w_python, float)
    err = (ws - wp)[1:]  # w(0) is the same initial state in both
    ranges = np.ptp(wp, axis=0)
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        per = np.where(ranges > 0, rms / ranges, np.inf)
    overall = float(np.sqrt(np.mean(err ** 2)) / np.sqrt(np.mean(ranges ** 2)))
    worst = np.unravel_index(int(np.argmax(per)), per.shape)
    change = np.abs(wp[-1] - wp[0])
    return {
        "nrmse_overall": overall,
        "nrmse_per_weight": per,
        "nrmse_worst": float(per.max()),
        "nrmse_worst_weight": [int(worst[0]), int(worst[1])],
        "nrmse_median": float(np.median(per)),
        "weights_over_5pct": int(np.sum(per > 0.05)),
        "max_abs_error": float(np.max(np.abs(err))),
        "range_min": float(ranges.min()),
        "range_median": float(np.median(ranges)),
        "final_error_rms": float(np.sqrt(np.mean((ws[-1] - wp[-1]) ** 2))),
        "mean_abs_change": float(change.mean()),
    }


@dataclass
class ClosedLoopResult:
    config: ClosedLoopConfig
    inputs: Inputs
    w0: np.ndarray
    spice: SpiceRun
    python: PythonRun
    comparison: dict
    model_meta: dict
    wall_s: float


def run(config: ClosedLoopConfig, engine, mnist=None, builtin: bool = False, model=None, cache=None,
        progress=None, timeout_s: float = 7200.0) -> ClosedLoopResult:
    """Load inputs, extract (or load) the behavioural model, run SPICE and Python, compare."""
    from cosim import behavioural

    start = time.perf_counter()
    inputs = load_inputs(config, mnist, builtin)
    if progress:
        progress(f"inputs: {inputs.source}")
    w0 = initial_weights(config)
    if model is None:
        model, _ = behavioural.load_or_extract(extraction_spec(config), cache=cache, engine=engine,
                                               progress=progress)
    py = run_python(config, inputs, w0, model)
    sp = run_spice(config, inputs, w0, engine, timeout_s=timeout_s, progress=progress)
    cmp = compare_trajectories(sp.weights, py.weights)
    cmp["z_read_max_abs_diff"] = float(np.max(np.abs(sp.z_read - py.z_read)))
    cmp["y_read_max_abs_diff"] = float(np.max(np.abs(sp.y_read - py.y_read)))
    # yardstick: the same SPICE trajectories against ideal SGD (analytic circuits)
    fv = sp.info["feedback_values"]
    ideal = run_python(config, inputs, w0, AnalyticCircuits(float(fv["i_write_per_dw_a"]),
                                                            float(fv["eta_lambda_half"])))
    cmp["nrmse_overall_vs_analytic"] = compare_trajectories(sp.weights, ideal.weights)["nrmse_overall"]
    return ClosedLoopResult(config=config, inputs=inputs, w0=w0, spice=sp, python=py, comparison=cmp,
                            model_meta=dict(getattr(model, "meta", {})), wall_s=time.perf_counter() - start)


# ------------------------------------------------------------------------------ outputs

def summary(res: ClosedLoopResult) -> dict:
    c = res.config
    cmp = {k: v for k, v in res.comparison.items() if k != "nrmse_per_weight"}
    return {
        "network": {"inputs_side": c.inputs_side, "inputs": c.n_inputs, "outputs": c.outputs,
                    "synapses": c.n_synapses, "samples": c.samples},
        "config": {**asdict(c), "w_max_used": c.w_max_value, "t_write_s": c.t_write_s,
                   "t_sample_s": c.t_sample_s},
        "inputs_source": res.inputs.source,
        "labels": res.inputs.labels[: c.samples],
        "comparison": cmp,
        "target_nrmse": 0.05,
        "meets_target": bool(cmp["nrmse_overall"] <= 0.05),
        "spice": {"wall_s": res.spice.wall_s, "ngspice_s": res.spice.ngspice_s,
                  "netlist_lines": res.spice.netlist_lines, **res.spice.info},
        "python": {"wall_s": res.python.wall_s,
                   "model": "cosim.behavioural extraction (DC) + cosim.synapse.SynapseArray (paper preset)",
                   "model_key": res.model_meta.get("key"), "model_fit": res.model_meta.get("fit")},
        "wall_s": res.wall_s,
    }


def trajectories_csv(res: ClosedLoopResult) -> str:
    """Long format: sample, output, input (0 = bias), w_spice, w_python."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["sample", "output", "input", "w_spice", "w_python"])
    ws, wp = res.spice.weights, res.python.weights
    for k in range(ws.shape[0]):
        for o in range(ws.shape[1]):
            for m in range(ws.shape[2]):
                w.writerow([k, o, m, repr(float(ws[k, o, m])), repr(float(wp[k, o, m]))])
    return buf.getvalue()


def write_outputs(res: ClosedLoopResult, out: Path) -> list[Path]:
    """closed_loop.json, trajectories.csv, trajectories.npz, trajectories.png, nrmse_hist.png."""
    from cosim.commands._common import atomic_write_bytes, atomic_write_text, write_json
    from cosim.plotting import new_figure, save_figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "closed_loop.json", out / "trajectories.csv", out / "trajectories.npz"]
    data = summary(res)
    data["nrmse_per_weight"] = res.comparison["nrmse_per_weight"]
    write_json(paths[0], data)
    atomic_write_text(paths[1], trajectories_csv(res))
    buf = io.BytesIO()
    np.savez_compressed(buf, w_spice=res.spice.weights, w_python=res.python.weights, w0=res.w0,
                        x=res.inputs.x[: res.config.samples], labels=res.inputs.labels[: res.config.samples],
                        z_spice=res.spice.z_read, z_python=res.python.z_read, y_spice=res.spice.y_read,
                        y_python=res.python.y_read, i_write_python_A=res.python.i_write_A,
                        nrmse_per_weight=res.comparison["nrmse_per_weight"])
    atomic_write_bytes(paths[2], buf.getvalue())

    ws, wp = res.spice.weights, res.python.weights
    per = res.comparison["nrmse_per_weight"]
    change = np.abs(wp[-1] - wp[0])
    # a few weights: the bias and the most-moving input of each output (up to 4 outputs), and the worst
    picks = []
    for o in range(min(4, ws.shape[1])):
        picks += [(o, 0), (o, 1 + int(np.argmax(change[o, 1:])))]
    wo = tuple(res.comparison["nrmse_worst_weight"])
    if wo not in picks:
        picks.append(wo)
    fig, ax = new_figure(size=(7.5, 4.5))
    k = np.arange(ws.shape[0])
    for j, (o, m) in enumerate(picks):
        color = f"C{j % 10}"
        label = f"w[{o},{'b' if m == 0 else m}] (NRMSE {per[o, m] * 100:.1f} %)"
        ax.plot(k, ws[:, o, m] - ws[0, o, m], "-", color=color, lw=1.4, label=label)
        ax.plot(k, wp[:, o, m] - wp[0, o, m], "--", color=color, lw=1.2)
    ax.set_xlabel("sample")
    ax.set_ylabel("w - w(0)")
    ax.set_title(f"closed loop {res.config.n_inputs}+1 x {res.config.outputs}: SPICE (solid) vs Python "
                 f"(dashed), NRMSE {res.comparison['nrmse_overall'] * 100:.2f} %", fontsize=9)
    ax.legend(fontsize=7, loc="best", ncol=2)
    paths.append(save_figure(fig, out / "trajectories.png"))

    fig, ax = new_figure(size=(6, 3.5))
    finite = per[np.isfinite(per)].ravel() * 100
    ax.hist(finite, bins=min(40, max(5, finite.size // 3)))
    ax.axvline(5.0, color="k", ls=":", lw=1, label="5 % target")
    ax.set_xlabel("weight-trajectory NRMSE (%)")
    ax.set_ylabel("synapses")
    ax.set_title(f"{finite.size} synapses: median {np.median(finite):.2f} %, worst {finite.max():.2f} %",
                 fontsize=9)
    ax.legend(fontsize=8)
    paths.append(save_figure(fig, out / "nrmse_hist.png"))
    return paths
