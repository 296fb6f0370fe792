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
import sys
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
from circuits.errors import InputError
from circuits.validate import check_choice, check_int, check_real
from cosim.presets import NEURONS, PAPER_PULSE
from circuits.hardware import HardwareModel
from cosim.cosimulation.stimulus import HeldStream, source_card
from cosim.cosimulation.waveform import compare, sample, settling_margins

FEEDBACK = "sgd_feedback"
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

    def __post_init__(self) -> None:
        check_choice("neuron", self.neuron, NEURONS)
        object.__setattr__(self, "pulse", pulse_key(self.pulse or PAPER_PULSE[self.neuron]))
        check_int("node", self.node, 1, 10)
        check_int("epoch", self.epoch, 1)
        check_int("start", self.start, 0)
        check_int("stop", self.stop, self.start + 1)
        check_real("sample_fraction", self.sample_fraction, 0.05, 1.0)
        check_real("edge_fraction", self.edge_fraction, 0.001, self.sample_fraction, hi_open=True)
        if self.t_sample is not None:
            check_real("t_sample", self.t_sample, 0.1e-9, 1e-6, unit="s")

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
        return NEURONS[self.neuron]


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


def block_values(config: CosimConfig, stream: Mapping) -> tuple[dict, dict]:
    """Validated parameters of the neuron and feedback blocks for this stream."""
    hw = HardwareModel(float(stream["w_max"]))
    neuron = get_block(config.neuron_block)
    neuron_values = neuron.resolve({**neuron_input_overrides(neuron.name, hw.w_max), **config.neuron_overrides})
    y_scale = neuron.scales(neuron_values)["y_V"]
    feedback = get_block(FEEDBACK)
    feedback_values = feedback.resolve({
        "y_scale_v": y_scale,
        "n_inputs": len(config.inputs),
        "i_write_per_dw_a": float(hw.i_write_A(1.0, config.pulse)),
        **config.feedback_overrides,
    })
    return neuron_values, feedback_values


def build_circuit(config: CosimConfig, stream: Mapping, data_dir: Path | None = None) -> tuple[str, list]:
    """The co-simulation netlist (title first, no .end) and its transient analysis."""
    neuron = get_block(config.neuron_block)
    feedback = get_block(FEEDBACK)
    nv, fv = block_values(config, stream)
    T = config.t_sample_s
    edge = config.edge_fraction * T

    def held(values) -> HeldStream:
        return HeldStream(np.asarray(values, dtype=float), T, edge)

    lines = [f"* dwcosim co-simulation: {neuron.name} + {FEEDBACK}, node {config.node}, epoch {config.epoch}, "
             f"iterations {config.start}:{config.stop}, t_pulse {config.pulse}",
             f".include {model_include()}",
             render_subckt(neuron, nv, "neuron"),
             render_subckt(feedback, fv, "feedback")]
    nets_n = port_nets(neuron, nv, "n", {"outp": "yp", "outn": "yn"})
    nets_n[next(p.name for p in neuron.port_list(nv) if p.kind == "input")] = "iin"
    nets_f = port_nets(feedback, fv, "f", {})
    for block, values, tag in ((neuron, nv, "n"), (feedback, fv, "f")):
        for port in block.port_list(values):
            if port.kind == "supply":
                lines.append(f"v{port.name}_{tag} {port.name}_{tag} 0 dc {spice_number(values[port.bias_param])}")
    lines.append(source_card("iread", "0", "iin", held(stream["I_read_A"]), "i", data_dir))
    lines.append(source_card("vytgt", "ytgt", "0", held(np.asarray(stream["Y"]) * fv["ytgt_scale_v"]), "v", data_dir))
    for k, m in enumerate(config.inputs, start=1):
        x = np.asarray(stream["x_input"][str(m)]) * fv["x_scale_v"]
        lines.append(source_card(f"vx{k}", f"x{k}", "0", held(x), "v", data_dir))
    lines.append(instance_card("neuron", neuron, nv, "neuron", nets_n))
    lines.append(instance_card("feedback", feedback, fv, "feedback", nets_f))
    writes = ["wbias"] + [f"w{k}" for k in range(1, len(config.inputs) + 1)]
    for w in writes:
        # i(vm_<w>) is the write current through that synapse's heavy-metal layer.
        lines.append(f"vm_{w} {w} {w}_hm 0")
        lines.append(f"rwrite_{w} {w}_hm 0 {spice_number(R_WRITE_OHM)}")
    lines.append(".save v(yp) v(yn) v(iin) v(dw) " + " ".join(f"i(vm_{w})" for w in writes))
    n = len(stream["I_read_A"])
    # The filesource adds no breakpoints: bound the step so every edge is resolved.
    tran = Tran(step_s=T / 50, stop_s=n * T, start_s=0.0, max_step_s=min(edge, T / 50))
    return "\n".join(lines) + "\n", [tran]


#: A sample counts as settled when its write current stayed within 1 % of the analytic
#: range for at least this fraction of the sample period before it was read.
SETTLED_FRACTION = 0.05


def _metrics(config: CosimConfig, i_c, i_a, y_c, y_a, margins) -> dict:
    T = config.t_sample_s
    return {"i_write": compare(i_c, i_a).as_dict("A"), "y": compare(y_c, y_a).as_dict(),
            "settling_margin_s": {"min": float(np.min(margins)), "median": float(np.median(margins)),
                                  "samples_unsettled": int(np.sum(margins < SETTLED_FRACTION * T)),
                                  "settled_means": f"within 1 % of the analytic range for the last "
                                                   f"{100 * SETTLED_FRACTION:g} % of the period before sampling"},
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


def run(config: CosimConfig, engine, mnist=None, stream: dict | None = None, progress=None,
        data_dir: Path | None = None, timeout_s: float = 3600.0) -> CosimResult:
    """Run one co-simulation and compare it with the analytic streams."""
    start = time.perf_counter()
    source = "given stream"
    if stream is None:
        stream, source = load_stream(config, mnist)
    nv, fv = block_values(config, stream)
    circuit, analyses = build_circuit(config, stream, data_dir)
    if progress:
        progress(f"simulating {len(stream['I_read_A'])} samples of {config.pulse} ({source})")
    result = engine.run(circuit, analyses, timeout_s=timeout_s)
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
    span = float(np.ptp(i_a)) or float(np.max(np.abs(i_a))) or 1.0
    margins = settling_margins(t, i_wave, T, config.sample_fraction, 0.01 * span)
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
    return CosimResult(config=config, source=source, stream=stream, samples=samples, metrics=metrics,
                       waveforms=waveforms, neuron_values=nv, feedback_values=fv,
                       wall_s=time.perf_counter() - start, ngspice_s=result.elapsed_s)


def run_chunked(config: CosimConfig, engine, stream: dict, chunk: int, csv_path: Path,
                progress=None, data_dir: Path | None = None) -> CosimResult:
    """A long stream in windows of ``chunk`` samples, each with one warm-up sample.

    The neuron and feedback circuits hold no state from one sample to the next
    beyond settling, so a window that starts one sample early and drops that
    sample reproduces the continuous run. Samples are appended to ``csv_path`` as
    each window ends; only the samples (not the time points) are kept in memory.
    """
    from cosim.training.streams import slice_stream  # streams imports numba: only when chunking

    n = len(stream["iteration"])
    if chunk < 2:
        raise InputError(f"must be at least 2 samples, got {chunk}", "chunk")
    samples: list[dict] = []
    ngspice_s, t0 = 0.0, time.perf_counter()
    partial = csv_path.with_name(f".{csv_path.name}.partial")
    partial.parent.mkdir(parents=True, exist_ok=True)
    with open(partial, "w", newline="") as fh:
        writer = None
        for a in range(0, n, chunk):
            b, lo = min(n, a + chunk), max(0, a - 1)
            window = slice_stream(stream, lo, b)
            sub = CosimConfig(**{**config.__dict__, "start": int(window["iteration"][0]),
                                 "stop": int(window["iteration"][-1]) + 1})
            res = run(sub, engine, stream=window, data_dir=data_dir)
            ngspice_s += res.ngspice_s
            fresh = res.samples[a - lo:]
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
    nv, fv = block_values(config, stream)
    times = (np.array([s["iteration"] for s in samples]) - config.start + config.sample_fraction) * config.t_sample_s
    return CosimResult(config=config, source="", stream=stream, samples=samples, metrics=metrics,
                       waveforms={"time_s": times, "y": y_c, "i_write_A": i_c},
                       neuron_values=nv, feedback_values=fv, wall_s=time.perf_counter() - t0,
                       ngspice_s=ngspice_s)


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

def results_dict(res: CosimResult) -> dict:
    c = res.config
    return {
        "neuron": c.neuron, "neuron_block": c.neuron_block, "feedback_block": FEEDBACK,
        "t_pulse": c.pulse, "t_pulse_s": c.t_pulse_s, "t_sample_s": c.t_sample_s, "node": c.node, "epoch": c.epoch,
        "iterations": [c.start, c.stop], "inputs": list(c.inputs), "stream_source": res.source,
        "w_max": float(res.stream["w_max"]), "sample_fraction": c.sample_fraction,
        "neuron_parameters": res.neuron_values, "feedback_parameters": res.feedback_values,
        "metrics": res.metrics, "samples": res.samples, "wall_time_s": res.wall_s, "ngspice_time_s": res.ngspice_s,
    }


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


def write_outputs(res: CosimResult, out: Path) -> list[Path]:
    """results.json, samples.csv, fig7a_iread.png and fig7b_iwrite.png (voltage neuron) or
    fig7c_iwrite.png (current neuron) under ``out``."""
    from cosim.output.files import atomic_write_text, write_json
    from cosim.output.plotting import new_figure, save_figure

    out = Path(out)
    paths = [out / "results.json", out / "samples.csv"]
    write_json(paths[0], results_dict(res))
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
    ax.set_title(f"{res.config.neuron_block}, {res.config.pulse}: NRMSE {m['nrmse']:.3f}, r {m['pearson_r']:.3f}")
    ax.legend(loc="best", fontsize=8)
    ax2.plot(tw, res.waveforms["y"], "-", lw=1.2, label="circuit y")
    ax2.plot(t_ns + res.config.sample_fraction * T * 1e9, [s["y_analytic"] for s in res.samples], "--o", ms=3,
             lw=1, label="analytic y")
    ax2.set_xlabel("time (ns)")
    ax2.set_ylabel("y")
    ax2.legend(loc="best", fontsize=8)
    fig_name = "fig7b" if res.config.neuron == "voltage" else "fig7c"
    paths.append(save_figure(fig, out / f"{fig_name}_iwrite.png"))
    return paths


def print_progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)

