"""One closed-loop run (SPICE and its twin on the same inputs) and its output files.
"""

from __future__ import annotations

import csv
import io
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cosim.cosimulation.closed_loop.config import (
    ClosedLoopConfig,
    Inputs,
    extraction_spec,
    initial_weights,
    load_inputs,
)
from cosim.cosimulation.closed_loop.spice import SpiceRun, run_spice
from cosim.cosimulation.closed_loop.twin import AnalyticCircuits, PythonRun, compare_trajectories, run_python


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
        progress=None, timeout_s: float = 7200.0, workers: int = 1, checkpoint_dir: Path | None = None,
        conditions: str = "") -> ClosedLoopResult:
    """Load inputs, extract (or load) the behavioural model, run SPICE and Python, compare.

    ``workers``: shards simulated at once (``engine`` must then serve several threads, see
    :func:`cosim.cosimulation.closed_loop.spice.run_spice`); ``checkpoint_dir``: keep each
    shard's finished samples there and resume from them (``conditions``: the temperature and
    corner the engine applies, as text, part of the checkpoints' fingerprint)."""
    from cosim.cosimulation import behavioural

    start = time.perf_counter()
    inputs = load_inputs(config, mnist, builtin)
    if progress:
        progress(f"inputs: {inputs.source}")
    w0 = initial_weights(config)
    if model is None:
        model, _ = behavioural.load_or_extract(extraction_spec(config), cache=cache, engine=engine,
                                               progress=progress)
    py = run_python(config, inputs, w0, model)
    checkpoints = None
    if checkpoint_dir is not None:
        from cosim.cosimulation.closed_loop.checkpoints import Checkpoints

        checkpoints = Checkpoints(checkpoint_dir, config, inputs, w0, conditions=conditions, progress=progress)
    sp = run_spice(config, inputs, w0, engine, timeout_s=timeout_s, progress=progress, workers=workers,
                   checkpoints=checkpoints)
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
                    "synapses": c.n_synapses, "samples": c.samples, "neuron": c.neuron,
                    "feedback_block": c.feedback_block, "feedback_overrides": dict(c.feedback_overrides)},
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
                   "model": "cosim.cosimulation.behavioural extraction (DC) + cosim.devices.synapse.SynapseArray (paper preset)",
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


def write_outputs(res: ClosedLoopResult, out: Path, decks: dict | None = None,
                  conditions: dict | None = None) -> list[Path]:
    """closed_loop.json, trajectories.csv, trajectories.npz, trajectories.png, nrmse_hist.png;
    ``decks``: where the simulated decks are (DeckRecorder.summary), recorded in closed_loop.json."""
    from cosim.output.files import atomic_write_bytes, atomic_write_text, write_json
    from cosim.output.plotting import new_figure, save_figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "closed_loop.json", out / "trajectories.csv", out / "trajectories.npz"]
    data = summary(res)
    # a weight the Python model never moves has no NRMSE (NaN): null in the JSON
    data["nrmse_per_weight"] = [[None if np.isnan(v) else float(v) for v in row]
                                for row in np.asarray(res.comparison["nrmse_per_weight"], float)]
    if decks:
        data["decks"] = decks
    if conditions:  # the temperature and corner it ran at (circuits.conditions)
        data["conditions"] = conditions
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
        label = (f"w[{o},{'b' if m == 0 else m}] ("
                 + ("not moved by the model" if np.isnan(per[o, m]) else f"NRMSE {per[o, m] * 100:.1f} %") + ")")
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
