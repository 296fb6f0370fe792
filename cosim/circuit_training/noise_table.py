"""Accuracy against read voltage x time per sample: circuit-in-the-loop training with the read noise
each point implies (``dwcosim read-noise-table``; issue 19, docs/hardware_loop.md).

Every cell is ``train --hardware circuits --read-noise --v-source V --t-sample T --front-end F`` on the
same extracted circuits (one extraction, cached) and the same ideal reference's w_max: sigma_z from
:class:`cosim.circuit_training.read_noise.TrainingReadNoise`. Each cell reports the stored weights' test
accuracy (read noiselessly: what the weights learned), the test accuracy when every test image is read
once through the same noise (what the chip classifies), and their distance from the ideal reference.
"""

from __future__ import annotations

import io
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from circuits.errors import InputError
from circuits.params import parse_number

#: The default grid: read voltages (V) and times per sample (s).
DEFAULT_V_SOURCES_V = (0.1, 0.3, 0.5)
DEFAULT_T_SAMPLES_S = (0.5e-9, 1e-9, 5e-9, 25e-9, 200e-9)
#: Distance from the ideal reference's test accuracy the issue asks for (percentage points).
TARGET_POINTS = 3.0


def parse_values(text: str, name: str) -> tuple[float, ...]:
    """Comma-separated numbers with SI suffixes (``0.5n,1n``), each checked later by its consumer."""
    try:
        values = tuple(parse_number(v.strip(), "value") for v in str(text).split(",") if v.strip())
    except InputError as exc:  # the parser names the value; the CLI maps the field to its flag
        raise InputError(exc.detail.removeprefix("value: "), name) from None
    if not values:
        raise InputError("needs at least one value", name)
    return values


def grid(neuron: str, v_sources, t_samples, front_ends, row_gating: bool = False) -> list:
    """Every cell's TrainingReadNoise, built (and so checked) before any work; ``row_gating``: each sample's
    undriven rows off the column in every cell."""
    from cosim.circuit_training.read_noise import TrainingReadNoise

    if not front_ends:
        raise InputError("needs at least one front end", "front_ends")
    for name, values in (("v_sources", v_sources), ("t_samples", t_samples), ("front_ends", front_ends)):
        if len(set(values)) != len(values):
            raise InputError(f"lists a value twice: {', '.join(map(str, values))}", name)
    return [TrainingReadNoise(float(v), float(t), neuron, fe, row_gating) for fe in front_ends for t in t_samples
            for v in v_sources]


def read_noise_table(data, config, out, *, neuron: str, pulse: str, v_sources, t_samples, front_ends,
                     w_max: float | None = None, workers: int = 1, cache=None, log=None, command: str = "",
                     row_gating: bool = False, feedback_overrides: dict | None = None) -> dict:
    """Train every cell (``workers`` threads: the kernels release the GIL) and write read_noise_table.json,
    .csv, .md and .png under ``out``; ``feedback_overrides``: the extracted feedback's parameters (train
    --set-feedback). Returns the table."""
    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.cosimulation.behavioural import ExtractionSpec, load_or_extract
    from cosim.devices.synapse import get_preset
    from cosim.output.files import atomic_write_bytes, atomic_write_text, to_json
    from cosim.training.reference import SparseInputs, train

    log = log or (lambda msg: None)
    cells = grid(neuron, v_sources, t_samples, front_ends, row_gating)
    start = time.perf_counter()
    ideal = train(data.x_train, data.y_train, data.x_test, data.y_test, config)
    w_max = float(ideal.w_max if w_max is None else w_max)
    ideal_test = float(ideal.test_accuracy[-1])
    log(f"ideal reference: test {100 * ideal_test:.2f} %, w_max {ideal.w_max:.6g}; device scale from w_max {w_max:.6g}")
    overrides = dict(feedback_overrides or {})
    model, cached = load_or_extract(ExtractionSpec(w_max=w_max, neuron=neuron, pulse=pulse,
                                                   feedback_overrides=tuple(sorted(overrides.items()))),
                                    cache=cache, progress=log)
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    paper = get_preset("paper")

    def run(noise):
        label = "circuits only" if noise is None else f"{noise.front_end} {noise.v_source_V:g} V {noise.t_sample_s:g} s"
        res = train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config,
                             HardwareSpec(label, model, paper, pulse, noise), w_max, inputs=inputs)
        return noise, res

    rows = []
    with ThreadPoolExecutor(max_workers=max(1, int(workers))) as pool:
        for k, (noise, res) in enumerate(pool.map(run, [None] + cells)):
            row = {"front_end": None if noise is None else noise.front_end,
                   "v_source_V": None if noise is None else noise.v_source_V,
                   "t_sample_s": None if noise is None else noise.t_sample_s,
                   "sigma_z_at_zero_weights": 0.0 if noise is None else noise.sigma_z_at_zero_weights(w_max, inputs[0]),
                   "sigma_z_last_epoch": 0.0 if res.sigma_z_per_epoch is None else float(res.sigma_z_per_epoch[-1]),
                   "train_accuracy": float(res.train_accuracy[-1]), "test_accuracy": float(res.test_accuracy[-1]),
                   "test_accuracy_noisy_read": (float(res.test_accuracy[-1]) if noise is None
                                                else res.test_accuracy_noisy_read),
                   "best_test_accuracy": float(max(res.test_accuracy)), "wall_s": res.wall_s}
            row["points_below_ideal_noisy_read"] = 100 * (ideal_test - row["test_accuracy_noisy_read"])
            rows.append(row)
            what = "noiseless read" if noise is None else (f"{noise.front_end}, V_source {noise.v_source_V:g} V, "
                                                           f"{noise.t_sample_s * 1e9:g} ns, sigma_z "
                                                           f"{row['sigma_z_at_zero_weights']:.3g}")
            log(f"[{k + 1}/{len(cells) + 1}] {what}: test {100 * row['test_accuracy']:.2f} % (stored weights), "
                f"{100 * row['test_accuracy_noisy_read']:.2f} % read through the noise ({res.wall_s:.1f} s)")
    table = {"meta": {"neuron": neuron, "pulse": pulse, "epochs": config.epochs, "n_train": data.n_train,
                      "n_test": data.n_test, "w_max": w_max, "ideal_w_max": float(ideal.w_max),
                      "ideal_test_accuracy": ideal_test, "ideal_train_accuracy": float(ideal.train_accuracy[-1]),
                      "target_points": TARGET_POINTS, "v_sources_V": list(map(float, v_sources)),
                      "t_samples_s": list(map(float, t_samples)), "front_ends": list(front_ends),
                      "row_gating": bool(row_gating), **({"feedback_overrides": overrides} if overrides else {}),
                      "circuit_model": {"key": model.meta["key"], "cached": cached},
                      "leaves_out": {fe: sorted({s for c in cells if c.front_end == fe for s in c.idealisations()})
                                     for fe in front_ends},
                      "wall_s": time.perf_counter() - start, "command": command},
             "noiseless": rows[0], "cells": rows[1:]}
    out = Path(out)
    atomic_write_text(out / "read_noise_table.json", to_json(table) + "\n")
    atomic_write_text(out / "read_noise_table.csv", table_csv(table))
    atomic_write_text(out / "read_noise_table.md", table_markdown(table))
    buf = io.BytesIO()
    table_png(table, buf)
    atomic_write_bytes(out / "read_noise_table.png", buf.getvalue())
    return table


def table_csv(table: dict) -> str:
    keys = ["front_end", "v_source_V", "t_sample_s", "sigma_z_at_zero_weights", "sigma_z_last_epoch", "train_accuracy",
            "test_accuracy", "test_accuracy_noisy_read", "best_test_accuracy", "points_below_ideal_noisy_read", "wall_s"]
    lines = [",".join(keys)]
    for row in [table["noiseless"]] + table["cells"]:
        lines.append(",".join("" if row[k] is None else (row[k] if isinstance(row[k], str) else f"{row[k]:.6g}")
                              for k in keys))
    return "\n".join(lines) + "\n"


def _cell(table: dict, fe: str, v: float, t: float) -> dict:
    return next(c for c in table["cells"] if (c["front_end"], c["v_source_V"], c["t_sample_s"]) == (fe, v, t))


def table_markdown(table: dict) -> str:
    m = table["meta"]
    ideal = 100 * m["ideal_test_accuracy"]
    base = table["noiseless"]
    out = [f"# Accuracy against read voltage x time per sample ({m['neuron']} path, {m['epochs']} epochs, "
           f"{m['n_train']} train / {m['n_test']} test, {m['pulse']} pulses, w_max {m['w_max']:.4g})", "",
           f"Ideal reference: {ideal:.2f} % test. The same circuits with a noiseless read: "
           f"{100 * base['test_accuracy']:.2f} %. Each cell: test accuracy when every test image is read once through "
           f"the noise / of the stored weights read noiselessly, % (sigma_z, the noise in units of z). "
           f"**Bold**: the read-through accuracy within {m['target_points']:g} points of the ideal."
           + (" Row gating: each sample's undriven rows are off the column, so its noise is that of the rows it "
              "drives (sigma_z: the rms over the training samples at zero weights)." if m.get("row_gating") else "")
           + (" The feedback extracted with " + ", ".join(f"{k}={v}" for k, v in sorted(m["feedback_overrides"].items()))
              + "." if m.get("feedback_overrides") else ""),
           ""]
    for fe in m["front_ends"]:
        out += [f"## Front end `{fe}`", "", "| T per sample | " + " | ".join(f"{v:g} V" for v in m["v_sources_V"]) + " |",
                "|---|" + "---|" * len(m["v_sources_V"])]
        for t in m["t_samples_s"]:
            cells = []
            for v in m["v_sources_V"]:
                c = _cell(table, fe, v, t)
                noisy = 100 * c["test_accuracy_noisy_read"]
                text = f"{noisy:.2f}"
                if c["points_below_ideal_noisy_read"] <= m["target_points"]:
                    text = f"**{text}**"
                cells.append(f"{text} / {100 * c['test_accuracy']:.2f} ({c['sigma_z_at_zero_weights']:.3g})")
            out.append(f"| {t * 1e9:g} ns | " + " | ".join(cells) + " |")
        out += ["", "Leaves out: " + "; ".join(m["leaves_out"][fe]) + ".", ""]
    return "\n".join(out)


def table_png(table: dict, fp) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = table["meta"]
    fes = m["front_ends"]
    fig, axes = plt.subplots(1, len(fes), figsize=(4.2 * len(fes) + 1.2, 3.8), squeeze=False, layout="constrained")
    for k, (ax, fe) in enumerate(zip(axes[0], fes)):
        acc = np.array([[100 * _cell(table, fe, v, t)["test_accuracy_noisy_read"] for v in m["v_sources_V"]]
                        for t in m["t_samples_s"]])
        im = ax.imshow(acc, vmin=0, vmax=100, cmap="viridis", aspect="auto", origin="lower")
        for i in range(acc.shape[0]):
            for j in range(acc.shape[1]):
                ax.text(j, i, f"{acc[i, j]:.1f}", ha="center", va="center", fontsize=8,
                        color="white" if acc[i, j] < 60 else "black")
        ax.set_xticks(range(len(m["v_sources_V"])), [f"{v:g}" for v in m["v_sources_V"]])
        ax.set_yticks(range(len(m["t_samples_s"])), [f"{t * 1e9:g}" for t in m["t_samples_s"]])
        ax.set_xlabel("V_source (V)")
        if k == 0:
            ax.set_ylabel("time per sample (ns)")
        ax.set_title(f"front end {fe}", fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), label="test accuracy read through the noise (%)")
    fig.suptitle(f"{m['neuron']}: ideal {100 * m['ideal_test_accuracy']:.2f} %; leaves out shot noise, 1/f, "
                 "dynamics (static circuits)", fontsize=9)
    fig.savefig(fp, format="png", dpi=110)
    plt.close(fig)


def accuracy_summary(table: dict | None, v_source_V: float, t_sample_s: float) -> str:
    """One line for a report: the ideal reference, the noiseless circuits and each front end's read-through
    test accuracy at (v_source_V, t_sample_s), from a committed table (or why there is none)."""
    if table is None:
        return "no committed read-noise table (dwcosim read-noise-table)"
    m = table["meta"]
    parts = [f"{m['epochs']} epochs: ideal {100 * m['ideal_test_accuracy']:.2f} %, noiseless read "
             f"{100 * table['noiseless']['test_accuracy']:.2f} %"]
    for fe in m["front_ends"]:
        try:
            c = _cell(table, fe, v_source_V, t_sample_s)
        except StopIteration:
            parts.append(f"{fe}: not in the table at {v_source_V:g} V, {t_sample_s * 1e9:g} ns")
            continue
        parts.append(f"{fe} at {v_source_V:g} V, {t_sample_s * 1e9:g} ns (sigma_z {c['sigma_z_at_zero_weights']:.3g}): "
                     f"{100 * c['test_accuracy_noisy_read']:.2f} % read through the noise")
    return "; ".join(parts) + " (static circuits; the noise averaged over the sample)"
