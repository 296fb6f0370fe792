"""The co-simulation harness: neuron + SGD feedback circuits on analytic I_read streams.

What it does (paper Fig. 7, made repeatable):
1. takes one output node's analytic streams (I_read, Y, y, i_write of the bias
   synapse and of chosen input synapses) from the reference, or the committed
   golden stream when no MNIST is available;
2. drives the neuron circuit with I_read as a current (one sample per t_pulse,
   held) and the feedback circuit with the target Y; y comes from the circuit's
   own neuron;
3. reads V_neuron and i_write at ``sample_fraction`` of every sample period and
   compares them with the analytic y and i_write.

Block contract (see docs/cosim.md): a neuron block has ports ``iin`` (I_read is
injected into it from ground), ``outp``/``outn`` (differential y) and supplies,
a parameter ``w_max`` that sets its input scale, and ``scales(values)['y_V']``
(volts per unit y). The feedback block ``sgd_feedback`` has ports ``yp``/``yn``
(y, same scale as the neuron output), ``ytgt`` (target Y), ``x1..xK`` (inputs),
``dw`` (dw_n0 as a voltage), ``wbias``, ``w1..wK`` (write currents driven into
external R_write to ground) and supplies; parameters ``y_scale_v``,
``ytgt_scale_v``, ``x_scale_v``, ``n_inputs`` and ``i_write_per_dw_a``.
"""

from __future__ import annotations

import csv
import importlib
import io
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.netlist import Tran
from circuits.params import spice_number
from circuits.registry import get_block
from circuits.render import instance_card, model_include, port_nets, render_subckt
from circuits.device import PAPER, PULSE_WIDTHS_S, pulse_key
from circuits.feedback_contract import x_pin_codes
from circuits.errors import InputError
from circuits.validate import check_choice, check_int, check_real
from cosim.presets import DEFAULT_PULSE, FEEDBACKS, NEURON_DEFAULTS, NEURONS, preset_for
from circuits.hardware import HardwareModel
from cosim.cosimulation.read_path import (READ_PATH_SET, V_SOURCE_RANGE_V, ReadPath, build_read_path,
                                           calibrate_rload_front_end, virtual_ground_values,
                                           neuron_block_for, recalibrated_overrides)
from cosim.cosimulation import energy as energy_mod
from cosim.cosimulation.stimulus import HeldStream, source_card
from cosim.cosimulation.waveform import compare, sample, settling_margins, unsettled_samples
from cosim.output.messages import get_logger

_LOG = get_logger("cosim")

FEEDBACK = "sgd_feedback"  # the paper's; a config's own is CosimConfig.feedback_block
R_WRITE_OHM = PAPER.R_write_ohm


@dataclass(frozen=True)
class CosimConfig:
    """One co-simulation: which neuron, pulse width, node and iterations, how to sample."""

    neuron: str = "voltage"
    pulse: str | None = None  # None: the paper's pairing for the neuron
    node: int = 1
    epoch: int = 1
    start: int = 0
    stop: int = 50
    inputs: tuple[int, ...] = ()
    sample_fraction: float = 0.9
    edge_fraction: float = 0.02
    t_sample: float | None = None  # time per sample (s); None: the write pulse width
    neuron_overrides: Mapping[str, object] = field(default_factory=dict)
    feedback_overrides: Mapping[str, object] = field(default_factory=dict)
    read: ReadPath = field(default_factory=ReadPath)  # what feeds the neuron (cosim.cosimulation.read_path)
    # record the neuron's output and every stage the feedback block declares (Block.stage_probes) at each sample
    # point: samples get stage_<name>_V, the result its ``stages`` (cosim.cosimulation.stage_budget)
    probe_stages: bool = False

    def __post_init__(self) -> None:
        check_choice("neuron", self.neuron, NEURONS)
        if not isinstance(self.read, ReadPath):
            raise InputError(f"must be a ReadPath, got {type(self.read).__name__}", "read")
        self.read.front_end_for(self.neuron)  # a front end of another neuron is refused here
        object.__setattr__(self, "pulse", pulse_key(self.pulse or DEFAULT_PULSE[self.neuron]))
        check_int("node", self.node, 1, 10)
        check_int("epoch", self.epoch, 1)
        check_int("start", self.start, 0)
        check_int("stop", self.stop, self.start + 1)
        check_real("sample_fraction", self.sample_fraction, 0.05, 1.0)
        check_real("edge_fraction", self.edge_fraction, 0.001, self.sample_fraction, hi_open=True)
        if self.t_sample is not None:
            check_real("t_sample", self.t_sample, 0.1e-9, 1e-6, unit="s")
        if self.probe_stages and get_block(self.feedback_block).stage_probes is None:
            raise InputError(f"the feedback of neuron {self.neuron!r} ({self.feedback_block}) declares no stages to "
                             f"record; allowed with: {', '.join(n for n, f in FEEDBACKS.items() if get_block(f).stage_probes)}",
                             "probe_stages")

    @classmethod
    def from_preset(cls, preset, **changes) -> "CosimConfig":
        """The configuration of a :class:`cosim.presets.RunPreset` (e.g. ``PRESETS["fig7c"]``)."""
        return cls(neuron=preset.neuron, pulse=preset.pulse, t_sample=preset.t_sample_s, **changes)

    @property
    def t_pulse_s(self) -> float:
        """Write pulse width (s): sets di/dC, hence the write-current scale (eq. 14)."""
        return PULSE_WIDTHS_S[self.pulse]

    @property
    def t_sample_s(self) -> float:
        """Time each sample is held (s): the pulse width unless ``t_sample`` says otherwise."""
        return self.t_sample if self.t_sample is not None else self.t_pulse_s

    @property
    def neuron_block(self) -> str:
        """The block in the neuron's place: the neuron's own, or the front end block that contains it
        (the recalibrated R_load path: rload_front_end, the voltage neuron set for the column)."""
        return neuron_block_for(self.read, self.neuron) or NEURONS[self.neuron]

    @property
    def feedback_block(self) -> str:
        """The feedback block behind the neuron: sgd_feedback (the paper's), or opfree_feedback."""
        return FEEDBACKS[self.neuron]


def load_stream(config: CosimConfig, mnist=None) -> tuple[dict, str]:
    """The analytic streams for ``config`` and a sentence saying where they came from.

    Uses MNIST (``mnist`` or ``$MNIST_DIR`` or the cache) when it is there; falls back
    to the committed golden stream when that covers the request and no location was given
    (a location that cannot be read is an error, never ignored).
    """
    from cosim.training import mnist as mnist_mod
    from cosim.training import streams

    files = mnist_mod.locate_if_any(mnist)
    if files is None:
        return streams.golden_stream_for(config.node, config.epoch, config.start, config.stop, config.inputs)
    from cosim.training.reference import TrainConfig

    data = mnist_mod.load_dataset(mnist, per_digit=streams.PAPER_SETUP["per_digit"],
                                  pixel_scale=streams.PAPER_SETUP["pixel_scale"])
    stream = streams.compute(data, TrainConfig(), node=config.node, epoch=config.epoch, start=config.start,
                             stop=config.stop, inputs=config.inputs)
    return stream, f"reference training on MNIST in {files.directory} (paper setup, 200 epochs for w_max)"


def neuron_input_overrides(block_name: str, w_max: float) -> dict:
    """Overrides giving a neuron block the eq. 7 input scale of ``w_max``.

    A block module may define ``cosim_overrides(w_max)`` (e.g. the current neuron
    derives its input resistor); otherwise its ``w_max`` parameter does it.
    """
    module = importlib.import_module(f"circuits.blocks.{block_name}")
    adapter = getattr(module, "cosim_overrides", None)
    return dict(adapter(w_max)) if adapter else {"w_max": w_max}


#: Neuron parameters the co-simulation puts in its circuit although their block uses them only in
#: its testbench: the input and output capacitances, with ``read.parasitics``.
PARASITIC_PARAMS = ("c_in", "c_load")


def _refuse_unused(block, overrides: Mapping[str, object], field_name: str, parasitics: bool,
                   set_by_cosim: Mapping[str, str] | None = None) -> None:
    """A parameter the co-simulated circuit never sees is refused, not echoed into the results; so is
    one the co-simulation sets itself (``set_by_cosim``: name -> where its value comes from)."""
    for name in overrides:
        if name not in block.schema:
            continue  # resolve() names the unknown parameter
        description = block.schema[name].description
        if description.startswith("testbench:") or description.startswith("characterization:"):
            if name in PARASITIC_PARAMS and not parasitics:
                raise InputError(f"{name} is a parasitic capacitance: it is in the co-simulated circuit only with "
                                 "parasitics on (cosim --parasitics)", field_name)
            if name not in PARASITIC_PARAMS:
                raise InputError(f"{name} is a {block.name} testbench setting ({description}); the "
                                 "co-simulation does not use it", field_name)
        elif name in (set_by_cosim or {}):
            raise InputError(f"{name} is set by the co-simulation ({set_by_cosim[name]}); it is not a "
                             f"{block.name} setting here", field_name)


#: sgd_feedback parameters the co-simulation sets so that the blocks and the reference agree.
FEEDBACK_SET_BY_COSIM = {
    "y_scale_v": "the neuron's output volts per unit y",
    "n_inputs": "one synapse input per x of the stream; other counts leave inputs floating",
    "i_write_per_dw_a": "eqs 13-14 for the stream's w_max and --pulse",
}


def _probe_values(param, value: float) -> list[float]:
    """Other valid values of ``param`` near ``value`` first (1 % either side), then its bounds:
    what :func:`refuse_ineffective_overrides` tries in the place of ``value``."""
    step = (param.max - param.min) * 0.01
    tries = [value * 1.01, value * 0.99, value + step, value - step, param.min, param.max]
    return [v for v in tries if v != value and param.min <= v <= param.max]


def _sized(config: CosimConfig, stream: Mapping) -> None:
    """Raises where the blocks cannot be sized for this read path: the neuron's input scale (or
    rload_front_end's loaded gain), the feedback, the virtual-ground front end's mirror."""
    block_values(config, stream)
    if config.read.model != "ideal" and config.read.front_end_for(config.neuron) == "virtual_ground":
        virtual_ground_values(config.read, stream)


def v_source_range(config: CosimConfig, stream: Mapping) -> tuple[float, float] | None:
    """The V_source interval (V) within the read path's own limits where the blocks can be sized for
    ``config`` (the rest of it as given), or None where no V_source can: a log grid, its edges refined
    by bisection to 0.1 %."""
    import dataclasses

    from circuits.errors import ParameterError

    lo_limit, hi_limit = V_SOURCE_RANGE_V

    def ok(v: float) -> bool:
        try:
            _sized(dataclasses.replace(config, read=dataclasses.replace(config.read, v_source_V=v)), stream)
        except (InputError, ParameterError):
            return False
        return True

    grid = np.geomspace(lo_limit, hi_limit, 97)
    good = [i for i, v in enumerate(grid) if ok(float(v))]
    if not good:
        return None

    def edge(inside: float, outside: float) -> float:
        while abs(outside / inside - 1) > 1e-3:
            mid = float(np.sqrt(inside * outside))
            inside, outside = (mid, outside) if ok(mid) else (inside, mid)
        return inside

    lo = float(grid[good[0]]) if good[0] == 0 else edge(float(grid[good[0]]), float(grid[good[0] - 1]))
    hi = float(grid[good[-1]]) if good[-1] == len(grid) - 1 else edge(float(grid[good[-1]]), float(grid[good[-1] + 1]))
    return lo, hi


def check_v_source(config: CosimConfig, stream: Mapping) -> None:
    """A V_source the blocks cannot be sized for is refused naming v_source_V (--v-source) and the
    range they can (for this neuron, front end and stream), with the block's own reason."""
    from circuits.errors import ParameterError

    try:
        _sized(config, stream)
    except (InputError, ParameterError) as exc:
        span = v_source_range(config, stream)
        if span is None or span[0] <= config.read.v_source_V <= span[1]:
            raise
        front_end = config.read.front_end_for(config.neuron) if config.read.model != "ideal" else None
        reason = exc.detail if getattr(exc, "field", None) in ("v_source", "v_source_V") else str(exc)
        raise InputError(
            f"{config.read.v_source_V * 1e3:.4g} mV: the {config.neuron} neuron"
            f"{f' with the {front_end} front end' if front_end else ''} can be sized for V_source "
            f"{span[0] * 1e3:.3g} .. {span[1] * 1e3:.3g} mV only at this stream's "
            f"w_max {float(stream['w_max']):.4g} ({reason})", "v_source_V") from None


def refuse_ineffective_overrides(config: CosimConfig, stream: Mapping) -> None:
    """Every --set-neuron / --set-feedback value must change the co-simulated netlist; one that
    does not (the other op-amp model's calibration, an input scale without inputs, ...) is refused
    rather than echoed into the results.

    "Changes" is probed with other valid values of the parameter in its place (not by leaving it
    out), so a value equal to the default is accepted when the parameter reaches the circuit."""
    import dataclasses

    from circuits.errors import ParameterError
    from circuits.params import parse_number

    blocks = {"neuron_overrides": get_block(config.neuron_block), "feedback_overrides": get_block(config.feedback_block)}
    check_v_source(config, stream)
    with tempfile.TemporaryDirectory(prefix="dwcosim-check-") as tmp:
        full = _build(config, stream, Path(tmp), None)[0]  # also validates every value given
        for which, block in blocks.items():
            overrides = getattr(config, which)
            for name, given in overrides.items():
                value = parse_number(given, name) if isinstance(given, str) else float(given)
                probed = False
                for other in _probe_values(block.schema[name], value):
                    try:
                        changed = _build(dataclasses.replace(config, **{which: {**overrides, name: other}}),
                                         stream, Path(tmp), None)[0]
                    except (InputError, ParameterError):  # a value the other parameters do not allow
                        continue
                    probed = True
                    if changed != full:
                        break
                else:
                    if probed:
                        raise InputError(f"{name} = {given} does not change the co-simulated circuit "
                                         "(it only matters to another configuration of the block)", which)


def block_values(config: CosimConfig, stream: Mapping) -> tuple[dict, dict]:
    """Validated parameters of the neuron and feedback blocks for this stream.

    The neuron's input scale follows w_max (eq. 7) and the read path: a larger V_source gives
    v_scale times the current per unit z; on the loaded R_load path the neuron is rload_front_end,
    eq. 8's gain set for the window's G_col and V_source (its cosim_overrides; :func:`run` solves its
    trims)."""
    hw = HardwareModel(float(stream["w_max"]))
    neuron = get_block(config.neuron_block)
    feedback = get_block(config.feedback_block)
    recalibrated = config.read.front_end_for(config.neuron) == "recalibrated"
    if recalibrated:  # rload_front_end: eq. 8's gain set for the window's G_col and V_source
        inputs = recalibrated_overrides(config.read, stream)
        origin = {name: "the read path: the window's column and the read voltage, --v-source"
                  for name in READ_PATH_SET}
    else:  # the neuron is sized for the current per unit z that reaches it
        gain = config.read.v_scale * config.read.front_end_current_gain(config.neuron)
        inputs = neuron_input_overrides(neuron.name, hw.w_max / gain)
        origin = {}
    origin = {**{name: "eq. 7's input scale for the stream's w_max and the read path" for name in inputs}, **origin}
    _refuse_unused(neuron, config.neuron_overrides, "neuron_overrides", config.read.parasitics, origin)
    _refuse_unused(feedback, config.feedback_overrides, "feedback_overrides", False, FEEDBACK_SET_BY_COSIM)
    kind_defaults = {k: v for k, v in NEURON_DEFAULTS.get(config.neuron, {}).items() if k in neuron.schema}
    neuron_values = neuron.resolve({**inputs, **kind_defaults, **config.neuron_overrides})
    y_scale = neuron.scales(neuron_values)["y_V"]
    feedback_values = feedback.resolve({
        "y_scale_v": y_scale,
        "n_inputs": len(config.inputs),
        "i_write_per_dw_a": float(hw.i_write_A(1.0, config.pulse)),
        **config.feedback_overrides,
    })
    return neuron_values, feedback_values


def build_circuit(config: CosimConfig, stream: Mapping, data_dir: Path | None = None,
                  values: tuple[dict, dict] | None = None, energy: bool = True) -> tuple[str, list]:
    """The co-simulation netlist (title first, no .end) and its transient analysis.
    ``values``: the (neuron, feedback) values to use, default :func:`block_values`; ``energy``: also
    save what the energy bookkeeping needs (every supply's current, the stimulus, the column node)."""
    return _build(config, stream, data_dir, values, energy)[:2]


def build_parts(config: CosimConfig, stream: Mapping, data_dir: Path | None = None,
                values: tuple[dict, dict] | None = None, energy: bool = True):
    """As :func:`build_circuit`, with the read path's notes and what the energy bookkeeping needs
    (its sources, write meters and read node): (circuit, analyses, notes, built)."""
    return _build(config, stream, data_dir, values, energy)


@dataclass(frozen=True)
class _Built:
    """What :func:`_build` knows about the netlist it wrote that the energy bookkeeping needs."""

    sources: list  # cosim.cosimulation.energy.Source
    writes: list[str]  # the 0 V meters of the write currents
    read_node: str  # the column node (loaded) or the neuron's input (ideal)
    stages: list = field(default_factory=list)  # (name, description, vector +, vector -, inputs, feeds), in order


#: The stage every probed co-simulation records first: the neuron's differential output (top-level nets).
NEURON_STAGE = ("neuron", "the neuron's output y (V(yp) - V(yn))", "v(yp)", "v(yn)", (), ())


def stage_vectors(block, values: Mapping[str, float], nets: Mapping[str, str], instance: str) -> list[tuple]:
    """Each of ``block``'s stage probes as (name, description, vector +, vector - or None, inputs, feeds) in a deck
    where it is instance ``x<instance>`` wired to ``nets``: a port is read on the net it is wired to, an internal node
    inside the instance."""
    ports = {p.name for p in block.port_list(values)}

    def vector(node):
        if node is None:
            return None
        return f"v({nets.get(node, node)})" if node in ports else f"v(x{instance}.{node})"

    probes = block.stage_probes(values)
    known = {"neuron", "target"}
    for p in probes:  # a block's own wiring: each input is a signal recorded before it
        if set(p.inputs) - known:
            raise ValueError(f"{block.name}: stage {p.name}'s inputs {sorted(set(p.inputs) - known)} are not earlier "
                             "stages, 'neuron' or 'target'")
        known.add(p.name)
    return [(p.name, p.description, vector(p.node_p), vector(p.node_n), p.inputs, p.feeds) for p in probes]


def _build(config: CosimConfig, stream: Mapping, data_dir: Path | None, values,
           energy: bool = True) -> tuple[str, list, dict, _Built]:
    neuron = get_block(config.neuron_block)
    feedback = get_block(config.feedback_block)
    nv, fv = values if values is not None else block_values(config, stream)
    T = config.t_sample_s
    edge = config.edge_fraction * T

    def held(values) -> HeldStream:
        return HeldStream(np.asarray(values, dtype=float), T, edge)

    lines = [f"* dwcosim co-simulation: {neuron.name} + {feedback.name}, node {config.node}, epoch {config.epoch}, "
             f"iterations {config.start}:{config.stop}, t_pulse {config.pulse}",
             f".include {model_include()}",
             render_subckt(neuron, nv, "neuron"),
             render_subckt(feedback, fv, "feedback")]
    r_load = None
    if config.read.front_end_for(config.neuron) == "recalibrated":
        from circuits.blocks.rload_front_end import R_LOAD_OHM

        r_load = R_LOAD_OHM
    read = build_read_path(config.read, config.neuron, stream, T, edge, data_dir, r_load)
    nets_n = port_nets(neuron, nv, "n", {"outp": "yp", "outn": "yn"})
    nets_n[next(p.name for p in neuron.port_list(nv) if p.kind == "input")] = read.input_node
    nets_f = port_nets(feedback, fv, "f", {})
    sources = []
    for block, values, tag, term in ((neuron, nv, "n", "neuron"), (feedback, fv, "f", "feedback")):
        for port in block.port_list(values):
            if port.kind == "supply":
                lines.append(f"v{port.name}_{tag} {port.name}_{tag} 0 dc {spice_number(values[port.bias_param])}")
                sources.append(energy_mod.Source(term, f"v{port.name}_{tag}", f"{port.name}_{tag}",
                                                 float(values[port.bias_param])))
    sources += [energy_mod.Source("front_end", element, node, volts) for element, node, volts in read.supplies]
    lines += read.lines
    if config.read.parasitics:  # the neuron's capacitances, as its testbench has them
        if "c_in" in nv:
            lines.append(f"cin_n {read.input_node} 0 {spice_number(nv['c_in'])}")
        if "c_load" in nv:
            lines += [f"cload_p yp 0 {spice_number(nv['c_load'])}", f"cload_n yn 0 {spice_number(nv['c_load'])}"]
    lines.append(source_card("vytgt", "ytgt", "0", held(np.asarray(stream["Y"]) * fv["ytgt_scale_v"]), "v", data_dir))
    sources.append(energy_mod.Source("stimulus", "vytgt", "ytgt"))
    for k, m in enumerate(config.inputs, start=1):
        # a gated feedback's pins carry its cells' on/off codes too (look-ahead in the stream)
        x = x_pin_codes(fv, stream["x_input"][str(m)]) * fv["x_scale_v"]
        lines.append(source_card(f"vx{k}", f"x{k}", "0", held(x), "v", data_dir))
        sources.append(energy_mod.Source("stimulus", f"vx{k}", f"x{k}"))
    lines.append(instance_card("neuron", neuron, nv, "neuron", nets_n))
    lines.append(instance_card("feedback", feedback, fv, "feedback", nets_f))
    writes = ["wbias"] + [f"w{k}" for k in range(1, len(config.inputs) + 1)]
    for w in writes:
        # i(vm_<w>) is the write current through that synapse's heavy-metal layer.
        lines.append(f"vm_{w} {w} {w}_hm 0")
        lines.append(f"rwrite_{w} {w}_hm 0 {spice_number(R_WRITE_OHM)}")
    saves = [f"v(yp) v(yn) v({read.input_node}) v(dw)"] + [f"i(vm_{w})" for w in writes]
    stages = [NEURON_STAGE, *stage_vectors(feedback, fv, nets_f, "feedback")] if config.probe_stages else []
    saves += [v for v in dict.fromkeys(vec for st in stages for vec in st[2:4] if vec) if v not in saves[0].split()]
    read_node = read.column_node or read.input_node
    if energy:  # every supply's and stimulus source's current, and the column node's voltage
        extra = [v for src in sources for v in src.saves()] + [f"v({read_node})"]
        saves += [v for v in dict.fromkeys(extra) if v not in saves[0].split()]
    lines.append(".save " + " ".join(saves))
    n = len(stream["I_read_A"])
    # The filesource adds no breakpoints: bound the step so every edge (and noise point) is resolved.
    tran = Tran(step_s=T / 50, stop_s=n * T, start_s=0.0, max_step_s=min(edge, T / 50))
    return "\n".join(lines) + "\n", [tran], read.notes, _Built(sources, [f"vm_{w}" for w in writes], read_node, stages)


#: The transient's integration: ngspice's default (trapezoidal), and the retry after a run that
#: stopped without converging (Gear's method of order 2 damps the numerical ringing trapezoidal
#: integration can sustain at a sharp edge; the retry is recorded in results.json "solver").
SOLVER_DEFAULT = {"method": "trap", "retried": False}
SOLVER_RETRY_OPTIONS = {"method": "gear", "maxord": 2}


#: Gated steering cells (opfree_feedback standby_gate = 1) are integrated with Gear's method from the start: a cell's
#: output behind its switch has a time constant of picoseconds, where trapezoidal integration at the harness's step
#: rings point to point (numerical: about 0.2 uA at a grounded cell's pin at 1 ns samples, where Gear and a 2 ps
#: step both give 0).
SOLVER_SWITCHED = {"method": "gear", "maxord": 2, "retried": False,
                   "note": "Gear's method from the start: switched steering cells (trapezoidal integration rings at "
                           "their switched outputs)"}


def solver_for(feedback_values) -> dict:
    """How the co-simulation integrates with these feedback values: SOLVER_DEFAULT, or SOLVER_SWITCHED for gated
    steering cells."""
    return dict(SOLVER_SWITCHED if feedback_values.get("standby_gate") else SOLVER_DEFAULT)


def solver_options(solver) -> str:
    """The ``.options`` assignments of a non-default integration (``solver``: SOLVER_RETRY_OPTIONS or
    SOLVER_SWITCHED, which set the same keys)."""
    return " ".join(f"{k}={solver[k]}" for k in SOLVER_RETRY_OPTIONS)


def with_solver(circuit: str, solver) -> str:
    """``circuit`` with an ``.options`` card for ``solver``'s integration appended."""
    return circuit.rstrip("\n") + f"\n.options {solver_options(solver)}\n"


def run_transient(engine, circuit: str, analyses: list, timeout_s: float, progress=None,
                  solver: dict | None = None) -> tuple[dict, dict]:
    """``engine.run`` of the co-simulation's transient; if it stops without converging, one retry
    with :data:`SOLVER_RETRY_OPTIONS`. Returns the result and how it was integrated (the retry
    names the first run's failure); a retry that fails too raises both failures. ``solver`` (from
    :func:`solver_for`) other than trapezoidal runs that way from the start, without a retry."""
    from cosim.engines.errors import ConvergenceError

    if solver is not None and solver["method"] != SOLVER_DEFAULT["method"]:
        return engine.run(with_solver(circuit, solver), analyses, timeout_s=timeout_s), dict(solver)
    try:
        return engine.run(circuit, analyses, timeout_s=timeout_s), dict(SOLVER_DEFAULT)
    except ConvergenceError as first:
        options = solver_options(SOLVER_RETRY_OPTIONS)
        if progress:
            progress(f"the transient did not converge with trapezoidal integration; retrying with {options}")
        try:
            result = engine.run(with_solver(circuit, SOLVER_RETRY_OPTIONS), analyses, timeout_s=timeout_s)
        except ConvergenceError as second:
            raise ConvergenceError(f"{first}\n  and again with .options {options}:\n{second}") from second
        return result, {**SOLVER_RETRY_OPTIONS, "retried": True,
                        "first_run": str(first).splitlines()[0][:300],
                        "note": "trapezoidal integration did not converge; these results are Gear's"}


#: A sample counts as settled when its write current stayed within 1 % of full scale (the
#: analytic range) of its end-of-sample value for at least this fraction of the sample period
#: before it was read, and moved towards the sample's own analytic value (waveform.unsettled_samples).
SETTLED_FRACTION = 0.05
SETTLING_BAND = 0.01


def _full_scale(i_a) -> float:
    return float(np.ptp(i_a)) or float(np.max(np.abs(i_a))) or 1.0


def _metrics(config: CosimConfig, i_c, i_a, y_c, y_a, margins) -> dict:
    T = config.t_sample_s
    unsettled = unsettled_samples(margins, i_c, i_a, T, SETTLING_BAND * _full_scale(i_a), SETTLED_FRACTION)
    return {"i_write": compare(i_c, i_a).as_dict("A"), "y": compare(y_c, y_a).as_dict(),
            "settling_margin_s": {"min": float(np.min(margins)), "median": float(np.median(margins)),
                                  "samples_unsettled": int(np.sum(unsettled)),
                                  "settled_means": f"within {100 * SETTLING_BAND:g} % of full scale of its "
                                                   f"end-of-sample value for the last {100 * SETTLED_FRACTION:g} % "
                                                   "of the period before sampling, and moved towards the "
                                                   "sample's own analytic value"},
            "sample_point_s": config.sample_fraction * T}


@dataclass
class CosimResult:
    config: CosimConfig
    source: str
    stream: dict
    samples: list[dict]
    metrics: dict
    waveforms: dict  # time_s, y, i_write_A of the circuit (every time point; samples only if chunked)
    neuron_values: dict
    feedback_values: dict
    wall_s: float
    ngspice_s: float
    read_path: dict = field(default_factory=dict)  # what the read path was built with (G_col, noise, ...)
    energy: dict = field(default_factory=dict)  # energy.summary (per-sample terms are in samples)
    solver: dict = field(default_factory=lambda: dict(SOLVER_DEFAULT))  # run_transient: how it integrated
    stages: list = field(default_factory=list)  # probe_stages: [{name, description, column, nodes, inputs, feeds}]

    def to_dataframe(self):
        """samples.csv as a pandas DataFrame indexed by iteration (units: the column names' suffix,
        ``_A``, ``_s``; y and Y are in units of the neuron's output)."""
        from cosim.output.tables import dataframe

        units = {k: k.rsplit("_", 1)[1] for k in (self.samples[0] if self.samples else {}) if k.endswith(("_A", "_s"))}
        return dataframe(self.samples, units, index="iteration")


def at_engine_temperature(config: CosimConfig, engine) -> CosimConfig:
    """``config`` with its read path at the temperature ``engine`` runs the circuits at (its ``conditions``:
    :class:`cosim.engines.conditions.AtConditions`, a sweep's point engine; 27 C without), so that the column's
    thermal noise is at the circuits' temperature. A read path set to another temperature is refused (InputError
    naming temp_C): its noise would not be at the temperature the circuits ran at."""
    import dataclasses

    from circuits.conditions import NOMINAL, TEMP_DEFAULT_C, Conditions

    conditions = getattr(engine, "conditions", NOMINAL)
    temp_C = conditions.temp_C if isinstance(conditions, Conditions) else NOMINAL.temp_C
    if config.read.temp_C == temp_C:
        return config
    if config.read.temp_C != TEMP_DEFAULT_C:
        raise InputError(f"the read path's noise is set for {config.read.temp_C:g} C but the engine runs the circuits "
                         f"at {temp_C:g} C; leave it at its default (the engine's temperature is taken) or run the "
                         "engine at it (cosim.engines.conditions.AtConditions)", "temp_C")
    return dataclasses.replace(config, read=dataclasses.replace(config.read, temp_C=temp_C))


def run(config: CosimConfig, engine, mnist=None, stream: dict | None = None, progress=None,
        data_dir: Path | None = None, timeout_s: float = 3600.0, energy: bool = True) -> CosimResult:
    """Run one co-simulation and compare it with the analytic streams; ``energy``: also its energy
    per sample and per block (:mod:`cosim.cosimulation.energy`). The read path's noise is at the engine's
    temperature (:func:`at_engine_temperature`)."""
    start = time.perf_counter()
    config = at_engine_temperature(config, engine)
    source = "given stream"
    if stream is None:
        stream, source = load_stream(config, mnist)
    nv, fv = block_values(config, stream)
    calibration = None
    if config.read.front_end_for(config.neuron) == "recalibrated":
        if progress:
            progress(f"calibrating {config.neuron_block} for G_col {nv['g_col']:.6g} S, V_source {nv['v_source']:g} V: "
                     "offset trim and gain correction")
        calibration = calibrate_rload_front_end(engine, nv)
        trims = {k: calibration[k] for k in calibration["start"]}
        nv = get_block(config.neuron_block).resolve({**nv, **trims, **config.neuron_overrides})
    with tempfile.TemporaryDirectory(prefix="dwcosim-cosim-") as scratch:
        circuit, analyses, notes, built = _build(config, stream, Path(data_dir or scratch), (nv, fv), energy)
        if progress:
            progress(f"simulating {len(stream['I_read_A'])} samples of {config.pulse} ({source}; "
                     f"read path {config.read.label()})")
        result, solver = run_transient(engine, circuit, analyses, timeout_s, progress, solver_for(fv))
    t = result["time"]
    T = config.t_sample_s
    held = HeldStream(np.asarray(stream["I_read_A"], float), T, config.edge_fraction * T)
    at = held.sample_times(config.sample_fraction)
    y_scale = fv["y_scale_v"]
    y_wave = (result["v(yp)"] - result["v(yn)"]) / y_scale
    i_wave = result["i(vm_wbias)"]
    y_c = sample(t, y_wave, at)
    i_c = sample(t, i_wave, at)
    i_a = np.asarray(stream["i_write_bias_A"][config.pulse], float)
    y_a = np.asarray(stream["y"], float)
    margins = settling_margins(t, i_wave, T, config.sample_fraction, SETTLING_BAND * _full_scale(i_a))
    samples = [{"iteration": int(it), "I_read_A": float(ir), "Y": float(Y), "y_analytic": float(ya),
                "y_circuit": float(yc), "i_write_analytic_A": float(ia), "i_write_circuit_A": float(ic),
                "settling_margin_s": float(mg)}
               for it, ir, Y, ya, yc, ia, ic, mg in zip(stream["iteration"], stream["I_read_A"], stream["Y"],
                                                        y_a, y_c, i_a, i_c, margins)]
    metrics = _metrics(config, i_c, i_a, y_c, y_a, margins)
    for k, m in enumerate(config.inputs, start=1):
        ia = np.asarray(stream["i_write_input_A"][config.pulse][str(m)], float)
        ic = sample(t, result[f"i(vm_w{k})"], at)
        metrics[f"i_write_input_{m}"] = compare(ic, ia).as_dict("A")
        for s, v in zip(samples, ic):
            s[f"i_write_input_{m}_circuit_A"] = float(v)
        for s, v in zip(samples, ia):
            s[f"i_write_input_{m}_analytic_A"] = float(v)
    waveforms = {"time_s": t, "y": y_wave, "i_write_A": i_wave}
    stages = []
    for name, description, plus, minus, inputs, feeds in built.stages:
        column = f"stage_{name}_V"
        sampled = sample(t, result[plus] - (result[minus] if minus else 0.0), at)
        for s, v in zip(samples, sampled):
            s[column] = float(v)
        stages.append({"name": name, "description": description, "column": column,
                       "nodes": [plus, minus or "ground"], "inputs": list(inputs), "feeds": list(feeds)})
    if calibration is not None:
        notes["calibration"] = calibration
    energy_data = {}
    if energy:
        per, e_notes = energy_mod.cosim_energy(config, stream, result, built.sources, built.writes, R_WRITE_OHM,
                                               built.read_node)
        for k, s in enumerate(samples):
            s.update({energy_mod.COLUMNS[term]: float(per[term][k]) for term in energy_mod.COLUMNS})
        energy_data = energy_mod.summary(config, per, e_notes, _energy_blocks(config), _write_eq15_J(config, stream))
    return CosimResult(config=config, source=source, stream=stream, samples=samples, metrics=metrics,
                       waveforms=waveforms, neuron_values=nv, feedback_values=fv,
                       wall_s=time.perf_counter() - start, ngspice_s=result.elapsed_s, read_path=notes,
                       energy=energy_data, solver=solver, stages=stages)


def _energy_blocks(config: CosimConfig) -> dict:
    """The block each energy term's supplies belong to (None: no block)."""
    fe = config.read.front_end_for(config.neuron)
    return {"neuron": config.neuron_block, "front_end": "vg_front_end" if fe == "virtual_ground" else None,
            "feedback": config.feedback_block, "write": "dw_synapse R_write (heavy-metal layer)",
            "read": "crossbar (read-path model)", "stimulus": None}


def _write_eq15_J(config: CosimConfig, stream: Mapping) -> dict:
    """Eq. 15 over the window, i_write^2 R_write t_pulse of the analytic write currents (J): the
    paper's write energy of the synapses simulated (bias, and the inputs given)."""
    hw = HardwareModel(float(stream["w_max"]))
    total = float(np.sum(hw.write_energy_J(np.asarray(stream["i_write_bias_A"][config.pulse], float), config.pulse)))
    for m in config.inputs:
        total += float(np.sum(hw.write_energy_J(np.asarray(stream["i_write_input_A"][config.pulse][str(m)], float),
                                                config.pulse)))
    return {"window_total_J": total, "per_sample_mean_J": total / len(stream["I_read_A"]),
            "basis": "eq. 15, i^2 R_write t_pulse of the analytic write currents, one t_pulse pulse per sample"}


def run_chunked(config: CosimConfig, engine, stream: dict, chunk: int, csv_path: Path,
                progress=None, data_dir: Path | None = None) -> CosimResult:
    """A long stream in windows of ``chunk`` samples, each with one warm-up sample.

    The neuron and feedback circuits hold no state from one sample to the next
    beyond settling, so a window that starts one sample early and drops that
    sample reproduces the continuous run. Gated steering cells (standby_gate) are
    switched on standby_lookahead samples before their pixels: their windows start
    that many samples earlier still, so that a wake-up is simulated whole, and run
    that many samples past their end, dropped too, so that the last samples' codes
    look as far ahead as in the continuous run. Samples are appended to ``csv_path``
    as each window ends; only the samples (not the time points) are kept in memory.
    """
    from cosim.training.streams import slice_stream  # streams imports numba: only when chunking

    config = at_engine_temperature(config, engine)
    n = len(stream["iteration"])
    if chunk < 2:
        raise InputError(f"must be at least 2 samples, got {chunk}", "chunk")
    nv, fv = block_values(config, stream)
    ahead = int(fv["standby_lookahead"]) if fv.get("standby_gate") else 0
    samples: list[dict] = []
    retried: list[dict] = []  # windows whose transient needed the solver retry (run_transient)
    ngspice_s, t0 = 0.0, time.perf_counter()
    partial = csv_path.with_name(f".{csv_path.name}.partial")
    partial.parent.mkdir(parents=True, exist_ok=True)
    with open(partial, "w", newline="") as fh:
        writer = None
        for a in range(0, n, chunk):
            b, lo = min(n, a + chunk), max(0, a - 1 - ahead)
            window = slice_stream(stream, lo, min(n, b + ahead))
            sub = CosimConfig(**{**config.__dict__, "start": int(window["iteration"][0]),
                                 "stop": int(window["iteration"][-1]) + 1})
            res = run(sub, engine, stream=window, data_dir=data_dir)
            ngspice_s += res.ngspice_s
            stages = res.stages
            if res.solver["retried"]:
                retried.append({"window": [int(window["iteration"][0]), int(window["iteration"][-1]) + 1],
                                "first_run": res.solver["first_run"]})
            fresh = res.samples[a - lo:b - lo]
            if writer is None:
                writer = csv.DictWriter(fh, fieldnames=list(fresh[0]))
                writer.writeheader()
            writer.writerows(fresh)
            fh.flush()
            samples += fresh
            if progress:
                done, elapsed = b, time.perf_counter() - t0
                progress(f"samples {done}/{n} ({100 * done / n:.0f} %), {elapsed:.1f} s, "
                         f"about {elapsed / done * (n - done):.0f} s left")
    partial.replace(csv_path)
    i_c, i_a, y_c, y_a, margins = (np.array([s[k] for s in samples]) for k in (
        "i_write_circuit_A", "i_write_analytic_A", "y_circuit", "y_analytic", "settling_margin_s"))
    metrics = _metrics(config, i_c, i_a, y_c, y_a, margins)
    times = (np.array([s["iteration"] for s in samples]) - config.start + config.sample_fraction) * config.t_sample_s
    per = {term: np.array([s[col] for s in samples]) for term, col in energy_mod.COLUMNS.items()}
    energy = energy_mod.summary(config, per, {"stream_has_inputs": bool(np.all(np.isfinite(per["read"])))},
                                _energy_blocks(config), _write_eq15_J(config, stream))
    return CosimResult(config=config, source="", stream=stream, samples=samples, metrics=metrics,
                       waveforms={"time_s": times, "y": y_c, "i_write_A": i_c},
                       neuron_values=nv, feedback_values=fv, wall_s=time.perf_counter() - t0,
                       ngspice_s=ngspice_s, energy=energy, stages=stages,
                       solver={**solver_for(fv), "retried": bool(retried), "retried_windows": retried,
                               **({"note": f"{len(retried)} windows were integrated with "
                                           f"{SOLVER_RETRY_OPTIONS} after trapezoidal integration did not "
                                           "converge"} if retried else {})})


#: Noise seeds a noisy read path is run with by default: the NRMSE is reported as mean and spread.
NOISE_SEEDS = 5
#: Metrics summarised over the noise seeds (mean, standard deviation, min, max).
SEED_METRICS = tuple((group, name) for group, unit in (("i_write", "_A"), ("y", "")) for name in
                     ("nrmse", "nrmse_rms", "median_rel_error", f"max_abs_error{unit}", "pearson_r"))


def run_seeds(config: CosimConfig, engine, stream: dict, seeds: int = NOISE_SEEDS, progress=None,
              data_dir: Path | None = None) -> tuple[list[CosimResult], dict]:
    """A noisy read path over ``seeds`` noise seeds (``config.read.noise_seed`` and the next ones):
    the runs and the spread of their metrics {"i_write.nrmse": {"mean", "std", "min", "max", "n"}, ...}.
    Without noise: one run (spread 0)."""
    import dataclasses

    check_int("noise_seeds", seeds, 1, 1000)
    n = seeds if config.read.noise else 1
    runs = []
    for k in range(n):
        read = dataclasses.replace(config.read, noise_seed=config.read.noise_seed + k)
        runs.append(run(dataclasses.replace(config, read=read), engine, stream=stream, data_dir=data_dir))
        if progress and n > 1:
            progress(f"noise seed {read.noise_seed}: i_write NRMSE {runs[-1].metrics['i_write']['nrmse']:.4f} "
                     f"({k + 1}/{n})")
    spread = {}
    for group, name in SEED_METRICS:
        values = np.array([r.metrics[group][name] for r in runs], float)
        spread[f"{group}.{name}"] = {"mean": float(np.mean(values)), "std": float(np.std(values, ddof=1)) if n > 1
                                     else 0.0, "min": float(values.min()), "max": float(values.max()), "n": n}
    return runs, spread


#: The read-path ladder of the honest Fig. 7: what each step adds to the paper's ideal source (each step is
#: labelled by its read path: ideal, norton, norton + parasitics, norton + parasitics + noise).
LADDER = ({}, {"model": "norton"}, {"model": "norton", "parasitics": True},
          {"model": "norton", "parasitics": True, "noise": True})


def read_ladder(config: CosimConfig, engine, stream: dict, seeds: int = NOISE_SEEDS, progress=None,
                engine_for=None) -> list[dict]:
    """``config`` with each read path of :data:`LADDER` (the ideal step is the paper's ideal source at
    1 mV; the loaded steps keep the config's V_source, front end and cell capacitance): label,
    read-path notes, metrics of the first run, and the spread over noise seeds. ``engine_for(label)``,
    when given, is the engine of each step (e.g. one that records that step's decks)."""
    import dataclasses

    rows = []
    base = config.read
    for changes in LADDER:
        if changes:
            read = ReadPath(v_source_V=base.v_source_V, front_end=base.front_end, c_cell_F=base.c_cell_F,
                            noise_seed=base.noise_seed, row_gating=base.row_gating, neuron_gain=base.neuron_gain,
                            front_end_e_n_V_per_rtHz=base.front_end_e_n_V_per_rtHz if changes.get("noise") else None,
                            **changes)
        else:  # the paper's assumption itself: the ideal source at its 1 mV
            read = ReadPath()
        label = read.label()  # e.g. "norton + row gating + parasitics"
        if progress:
            progress(f"read path: {label}")
        step_engine = engine_for(label) if engine_for else engine
        runs, spread = run_seeds(dataclasses.replace(config, read=read), step_engine, stream, seeds, progress)
        rows.append({"label": label, "read_path": results_dict(runs[0])["read_path"],
                     "metrics": runs[0].metrics, "over_seeds": spread, "result": runs[0]})
    return rows


_WORKER_ENGINE = None


def _worker_init(engine_name: str) -> None:
    global _WORKER_ENGINE
    from cosim.engines import get_engine

    _WORKER_ENGINE = get_engine(engine_name)


def _worker_run(job: tuple[CosimConfig, dict]) -> CosimResult:
    config, stream = job
    return run(config, _WORKER_ENGINE, stream=stream)


def run_parallel(jobs: list[tuple[CosimConfig, dict]], workers: int, engine_name: str = "shared",
                 progress=None) -> list[CosimResult]:
    """Several co-simulations (nodes, windows, neurons) at once: one ``spawn`` process
    per worker, each with its own ngspice; results in the order of ``jobs``."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    if workers < 1:
        raise InputError(f"must be >= 1, got {workers}", "workers")
    results: list[CosimResult | None] = [None] * len(jobs)
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                             initializer=_worker_init, initargs=(engine_name,)) as pool:
        futures = {pool.submit(_worker_run, job): k for k, job in enumerate(jobs)}
        from concurrent.futures import as_completed

        for done, future in enumerate(as_completed(futures), start=1):
            results[futures[future]] = future.result()
            if progress:
                progress(f"co-simulations done: {done}/{len(jobs)}")
    return results


# ----------------------------------------------------------------- outputs

def headline(res: CosimResult, over_seeds: dict | None = None) -> dict:
    """The figures to quote: with noise over several seeds, their mean (and spread) rather than
    one seed's; ``basis`` says which."""
    if over_seeds and over_seeds["i_write.nrmse"]["n"] > 1:
        n, first = over_seeds["i_write.nrmse"]["n"], res.config.read.noise_seed
        return {"basis": f"mean over {n} noise seeds {first}..{first + n - 1}",
                **{f"{g}_{m}": over_seeds[f"{g}.{m}"]["mean"] for g, m in SEED_METRICS},
                "i_write_nrmse_std": over_seeds["i_write.nrmse"]["std"], "y_nrmse_std": over_seeds["y.nrmse"]["std"]}
    basis = f"one run (noise seed {res.config.read.noise_seed})" if res.config.read.noise else "one run"
    return {"basis": basis, **{f"{g}_{m}": res.metrics[g][m] for g, m in SEED_METRICS}}


def results_dict(res: CosimResult, over_seeds: dict | None = None) -> dict:
    """What results.json holds. ``metrics``, ``samples`` and the figures are this run's (with noise:
    its seed's); ``headline`` is what to quote (the mean over seeds when several ran)."""
    c = res.config
    data = {
        "neuron": c.neuron, "neuron_block": c.neuron_block, "feedback_block": c.feedback_block,
        "t_pulse": c.pulse, "t_pulse_s": c.t_pulse_s, "t_sample_s": c.t_sample_s, "node": c.node, "epoch": c.epoch,
        "iterations": [c.start, c.stop], "inputs": list(c.inputs), "stream_source": res.source,
        "w_max": float(res.stream["w_max"]), "sample_fraction": c.sample_fraction,
        "neuron_parameters": res.neuron_values, "feedback_parameters": res.feedback_values,
        "read_path": {"label": c.read.label(), "model": c.read.model, "parasitics": c.read.parasitics,
                      "noise": c.read.noise, **res.read_path, "leaves_out": c.read.idealisations(c.neuron)},
        "headline": headline(res, over_seeds),
        "metrics": res.metrics, "samples": res.samples, "wall_time_s": res.wall_s, "ngspice_time_s": res.ngspice_s,
        "solver": res.solver,
    }
    if res.stages:
        data["stages"] = res.stages
    if res.energy:
        data["energy"] = res.energy
    if over_seeds:
        data["metrics_seed"] = c.read.noise_seed  # metrics, samples and figures: this seed's run
        data["over_noise_seeds"] = over_seeds
    return data


def samples_csv(samples: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(samples[0]))
    writer.writeheader()
    writer.writerows(samples)
    return buf.getvalue()


def output_tag(config: CosimConfig) -> str:
    """File-name tag: neuron and pulse, plus the sample time when it differs from the pulse."""
    tag = f"{config.neuron}_{config.pulse}"
    if config.t_sample is not None and config.t_sample != config.t_pulse_s:
        tag += f"_sample{spice_number(config.t_sample)}s"
    return tag


def ladder_slug(label: str) -> str:
    """The folder of a read-ladder step: "norton + parasitics" -> "norton_parasitics" ("row gating": "row_gating")."""
    return label.replace(" + ", "_").replace(" ", "_")


def write_outputs(res: CosimResult, out: Path, over_seeds: dict | None = None,
                  decks: dict | None = None, conditions: dict | None = None) -> list[Path]:
    """results.json, samples.csv, fig7a_iread.png and fig7b_iwrite.png (voltage neuron) or
    fig7c_iwrite.png (current neuron) under ``out``; ``over_seeds``: the metrics' spread over
    noise seeds (:func:`run_seeds`), written into results.json."""
    from cosim.output.files import atomic_write_text, write_json
    from cosim.output.plotting import new_figure, save_figure

    out = Path(out)
    paths = [out / "results.json", out / "samples.csv"]
    data = results_dict(res, over_seeds)
    if decks:  # what was simulated, runnable with plain ngspice (DeckRecorder.summary)
        data["decks"] = decks
    if conditions:  # the temperature and corner it ran at (circuits.conditions.Conditions.describe)
        data["conditions"] = conditions
    write_json(paths[0], data)
    atomic_write_text(paths[1], samples_csv(res.samples))
    T = res.config.t_sample_s
    it = np.array([s["iteration"] for s in res.samples])
    t_ns = (it - it[0]) * T * 1e9

    fig, ax = new_figure(size=(7, 3.2))
    ax.step(t_ns, np.array([s["I_read_A"] for s in res.samples]) * 1e9, where="post")
    ax.set_xlabel("time (ns)")
    ax.set_ylabel("I_read (nA)")
    ax.set_title(f"analytic I_read, node {res.config.node} (paper Fig. 7(a)), {res.config.pulse} per sample")
    paths.append(save_figure(fig, out / "fig7a_iread.png"))

    fig, (ax, ax2) = new_figure(2, 1, sharex=True, size=(7, 5.5))
    tw = res.waveforms["time_s"] * 1e9
    ax.plot(tw, res.waveforms["i_write_A"] * 1e6, "-", lw=1.2, label="circuit (transient)")
    ax.plot(t_ns + res.config.sample_fraction * T * 1e9,
            np.array([s["i_write_analytic_A"] for s in res.samples]) * 1e6, "--o", ms=3, lw=1,
            label="analytic (eq. 14)")
    m = res.metrics["i_write"]
    ax.set_ylabel("i_write bias (uA)")
    quoted = headline(res, over_seeds)
    score = (f"NRMSE {m['nrmse']:.3f}, r {m['pearson_r']:.3f}" if quoted["basis"].startswith("one run") else
             f"NRMSE {quoted['i_write_nrmse']:.3f} +- {quoted['i_write_nrmse_std']:.3f} ({quoted['basis']}; "
             f"shown: seed {res.config.read.noise_seed}, {m['nrmse']:.3f})")
    ax.set_title(f"{res.config.neuron_block}, {res.config.pulse}, read path {res.config.read.label()}: {score}",
                 fontsize=9 if quoted["basis"].startswith("one run") else 7)
    ax.legend(loc="best", fontsize=8)
    ax2.plot(tw, res.waveforms["y"], "-", lw=1.2, label="circuit y")
    ax2.plot(t_ns + res.config.sample_fraction * T * 1e9, [s["y_analytic"] for s in res.samples], "--o", ms=3,
             lw=1, label="analytic y")
    ax2.set_xlabel("time (ns); leaves out: " + "; ".join(res.config.read.idealisations(res.config.neuron)),
                   fontsize=7)
    ax2.set_ylabel("y")
    ax2.legend(loc="best", fontsize=8)
    fig_name = "fig7b" if res.config.neuron == "voltage" else "fig7c"
    paths.append(save_figure(fig, out / f"{fig_name}_iwrite.png"))
    return paths


def ladder_png(rows: list[dict], config: CosimConfig, path: Path) -> Path:
    """Bars of i_write and y NRMSE (mean, and the spread over noise seeds) for each read-path step."""
    from cosim.output.plotting import new_figure, save_figure

    fig, ax = new_figure(size=(7.5, 4.2))
    labels = [r["label"] for r in rows]
    x = np.arange(len(rows))
    for k, (group, colour) in enumerate((("i_write", "C0"), ("y", "C1"))):
        s = [r["over_seeds"][f"{group}.nrmse"] for r in rows]
        ax.bar(x + (k - 0.5) * 0.38, [v["mean"] for v in s], 0.38, yerr=[v["std"] for v in s], capsize=3,
               color=colour, label=f"{group} NRMSE")
    ax.set_yscale("log")
    ax.set_xticks(x, [lbl.replace(" + ", "\n+ ") for lbl in labels], fontsize=8)
    ax.set_ylabel("NRMSE (over the analytic range)")
    preset = preset_for(config.neuron, config.pulse, config.t_sample_s)
    target = preset.i_write_nrmse_target if preset else None
    if target:
        ax.axhline(target, color="k", ls=":", lw=1, label=f"the figure's target {target:g}")
    ax.set_title(f"What the ideal read path hides: {config.neuron_block}, {config.pulse} pulses, "
                 f"{config.t_sample_s * 1e9:g} ns per sample", fontsize=9)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def print_progress(message: str) -> None:
    """A ``progress`` callback: the message to the ``dwcosim.cosim`` logger (INFO)."""
    _LOG.info(message)

