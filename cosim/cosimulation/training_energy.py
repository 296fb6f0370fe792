"""Energy of a training run per epoch, by term (issue 14; docs/energy.md): write (eq. 15, as the
reference counts it), read (the read-path model's row power over the run's inputs and weights),
neurons and feedback (each block's supply power, measured by ngspice on the co-simulation's own
circuit and cached, times the instances the design needs, times the sample time).

Every number comes with the assumption it rests on (``assumptions``) and what it leaves out.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from circuits.hardware import CROSSBAR_ROWS
from cosim.cosimulation.behavioural import INPUTS_PER_COPY
from cosim.training.reference import N_OUT


#: Parts of a training run's energy per epoch (energy.csv), in reporting order; they add up to ``total``.
TRAIN_TERMS = ("write", "read", "neurons", "feedback")
#: Inputs a feedback copy serves (sgd_feedback's n_inputs limit) and a node's inputs (MNIST pixels).
FEEDBACK_INPUTS_PER_COPY = INPUTS_PER_COPY
NODE_INPUTS = CROSSBAR_ROWS - 1  # the pixel inputs (a run's own count is taken from its weights)
N_NODES = N_OUT
#: The operating point the blocks' power is measured at (DC): I_read = 0 (z = 0), the 4 inputs at x = 0.5,
#: the mean over the targets Y = -1 and +1.
POWER_POINT = {"z": 0.0, "x": 0.5, "Y": (-1.0, 1.0)}
POWER_CACHE_SUBDIR = "energy"


def feedback_copies_per_node(n_inputs: int = NODE_INPUTS, inputs_per_copy: int = FEEDBACK_INPUTS_PER_COPY) -> int:
    """sgd_feedback instances a node needs: each drives the bias and up to 4 input synapses (``inputs_per_copy``:
    a design whose shared part serves more)."""
    return -(-int(n_inputs) // int(inputs_per_copy))


def _power_circuits(neuron: str, pulse: str, w_max: float):
    """The co-simulation circuit (neuron + sgd_feedback with 4 inputs, the ideal read path) at the
    power point, one per target Y, with what the bookkeeping needs."""
    import tempfile
    from pathlib import Path

    from cosim.cosimulation import harness

    config = harness.CosimConfig(neuron=neuron, pulse=pulse, inputs=tuple(range(1, FEEDBACK_INPUTS_PER_COPY + 1)))
    out = []
    for Y in POWER_POINT["Y"]:
        stream = {"w_max": float(w_max), "I_read_A": np.zeros(2), "Y": np.full(2, Y),
                  "x_input": {str(m): np.full(2, POWER_POINT["x"]) for m in config.inputs}}
        with tempfile.TemporaryDirectory(prefix="dwcosim-power-") as tmp:
            circuit, _, _, built = harness.build_parts(config, stream, Path(tmp))
            if any(Path(tmp).iterdir()):
                raise RuntimeError("the power point's circuit should need no data files")
            out.append((Y, circuit, built))
    return config, out


def block_power_W(neuron: str, pulse: str, w_max: float, engine=None, cache=None, progress=None) -> dict:
    """DC power of one neuron block and of one sgd_feedback copy with 4 inputs (W), measured by ngspice
    on the co-simulation's own circuit at :data:`POWER_POINT`, for this neuron, pulse and w_max (the
    feedback's write-current scale and the neuron's input scale follow them). Cached as JSON under
    ``<cache>/energy/`` keyed by the circuits' text and the dwcosim version."""
    import hashlib
    import json
    from pathlib import Path

    from circuits import __version__
    from circuits.netlist import Op
    from cosim.cosimulation.harness import R_WRITE_OHM
    from cosim.paths import cache_dir

    config, circuits_ = _power_circuits(neuron, pulse, w_max)
    key = hashlib.sha256("\n".join([__version__] + [c for _, c, _ in circuits_]).encode()).hexdigest()[:20]
    base = Path(cache) if cache is not None else cache_dir() / POWER_CACHE_SUBDIR
    path = base / f"power_{neuron}_{pulse}_{key}.json"
    if path.is_file():
        try:
            return {**json.loads(path.read_text()), "cached": True}
        except ValueError:  # a corrupt entry: measure again
            pass
    if progress:
        progress(f"measuring the blocks' supply power ({config.neuron_block}, {config.feedback_block} x 4 inputs) with ngspice; "
                 "cached for later runs")
    own = engine is None
    if own:
        from cosim.engines import SharedEngine

        engine = SharedEngine()
    per_y = []
    try:
        for Y, circuit, built in circuits_:  # two-sample PWL sources: no data files
            op = engine.run(circuit, [Op()])
            value = lambda name: float(np.ravel(op[name])[0])  # noqa: E731
            p = dict.fromkeys(("neuron", "feedback"), 0.0)
            for src in built.sources:
                if src.term in p:
                    p[src.term] += -src.dc_V * value(f"i({src.element})")
            p["write"] = sum(value(f"i({w})") ** 2 * R_WRITE_OHM for w in built.writes)
            p["feedback"] -= p["write"]
            per_y.append(p)
    finally:
        if own:
            engine.close()
    data = {"neuron_block": config.neuron_block, "feedback_block": config.feedback_block, "neuron_W": float(np.mean([p["neuron"] for p in per_y])),
            "feedback_copy_W": float(np.mean([p["feedback"] for p in per_y])),
            "per_Y": {f"{Y:+g}": p for (Y, _, _), p in zip(circuits_, per_y)},
            "point": f"DC operating point of the co-simulation circuit (ideal read path) at I_read = 0 (z = 0), "
                     f"{FEEDBACK_INPUTS_PER_COPY} inputs at x = {POWER_POINT['x']:g}, mean over Y = -1 and +1",
            "neuron": neuron, "pulse": pulse, "w_max": float(w_max), "key": key}
    from cosim.output.files import write_json

    write_json(path, data)
    return {**data, "cached": False}


def training_energy(result, power: Mapping, pulse: str, w_max: float | None = None, v_source_V: float | None = None,
                    t_sample_s: float | None = None) -> dict:
    """A training run's energy per epoch by term (J) from the blocks' measured ``power``
    (:func:`block_power_W`), the run's read sums and write energy, with every assumption in words.

    ``result``: a TrainResult or HardwareResult (sumsq_dw_per_epoch, read_sum_x2, read_sum_x2_w_per_epoch,
    n_train, w_max); ``t_sample_s``: the time per sample (default the pulse width, one sample per pulse)."""
    from circuits.device import PAPER
    from circuits.hardware import HardwareModel

    w_max = float(result.w_max if w_max is None else w_max)
    hw = HardwareModel(w_max, PAPER, result.config.lam)
    T = PAPER.t_pulse_s(pulse) if t_sample_s is None else float(t_sample_s)
    v = PAPER.V_source_V if v_source_V is None else float(v_source_V)
    n = int(result.n_train)
    n_nodes, n_rows = np.shape(result.weights)  # 10 nodes, 785 rows (the bias row 0 and the inputs)
    n_in = n_rows - 1
    copies = feedback_copies_per_node(n_in)
    per = {
        "write": hw.energy_from_sumsq_dw_J(np.asarray(result.sumsq_dw_per_epoch, float), pulse),
        "read": T * hw.read_power_from_sums_W(result.read_sum_x2, np.asarray(result.read_sum_x2_w_per_epoch, float),
                                              v),
        "neurons": np.full(len(result.sumsq_dw_per_epoch), n_nodes * power["neuron_W"] * n * T),
        "feedback": np.full(len(result.sumsq_dw_per_epoch), n_nodes * copies * power["feedback_copy_W"] * n * T),
    }
    per["total"] = sum(per[t] for t in TRAIN_TERMS)
    assumptions = {
        "write": f"eq. 15, i_write^2 R_write t_pulse per update, one {pulse} pulse per sample and synapse "
                 f"({n_nodes * n_rows} synapses); the feedback's continuous write current outside the "
                 "pulse not counted",
        "read": f"the crossbar's row drivers into the {n_nodes} columns held at 0 V: V_source^2 sum_m x_m^2 (C_nm + "
                f"C_parallel) x T with V_source = {v:g} V and T = {T:g} s per sample; the weights of each epoch "
                "the mean of its first and last (trapezoid); lines, drivers' own losses and a front end not counted",
        "neurons": f"{n_nodes} x {power['neuron_block']} at {power['neuron_W']:.4g} W (measured: {power['point']}) "
                   f"x {n} samples x {T:g} s",
        "feedback": f"{n_nodes} nodes x {copies} {power.get('feedback_block', 'sgd_feedback')} copies (ceil({n_in}/"
                    f"{FEEDBACK_INPUTS_PER_COPY}); each serves {FEEDBACK_INPUTS_PER_COPY} inputs and a bias output, {copies - 1} bias outputs "
                    f"per node unused) at {power['feedback_copy_W']:.4g} W (measured: the same point, write into "
                    f"R_write excluded) x {n} samples x {T:g} s",
    }
    return {"pulse": pulse, "t_sample_s": T, "v_source_V": v, "w_max": w_max, "n_train": n,
            "neuron_block": power["neuron_block"], "feedback_copies_per_node": copies, "nodes": n_nodes,
            "power_W": {"neuron": power["neuron_W"], "feedback_copy": power["feedback_copy_W"]},
            "per_epoch_J": {k: np.asarray(v_, float) for k, v_ in per.items()},
            "total_J": {k: float(np.sum(v_)) for k, v_ in per.items()},
            "per_synapse_J": {k: float(np.sum(v_)) / (n_nodes * n_rows) for k, v_ in per.items()},
            "assumptions": assumptions,
            "leaves_out": ["clocking, control and sequencing logic", "wires (row/column lines, C V^2)",
                           "the input and label drivers (the co-simulation's stimulus term)",
                           "the read path's front end (ideal source: eq. 7 at V_source)",
                           "power gating: every block on for the whole of every sample",
                           "variation of the blocks' power with the operating point (measured at one point)"]}


def energy_csv(breakdowns, train_accuracy, test_accuracy) -> str:
    """energy.csv: per configuration (pulse, neuron block) and epoch, the accuracies and every term (J)."""
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf)
    names = [*TRAIN_TERMS, "total"]
    writer.writerow(["pulse", "neuron_block", "epoch", "train_accuracy", "test_accuracy",
                     *[f"e_{k}_J" for k in names]])
    for b in breakdowns:
        per = b["per_epoch_J"]
        for k in range(len(per["total"])):
            writer.writerow([b["pulse"], b["neuron_block"], k + 1, f"{train_accuracy[k]:.6g}", f"{test_accuracy[k]:.6g}",
                             *[f"{per[t][k]:.6e}" for t in names]])
    return buf.getvalue()


def breakdown_json(breakdown: Mapping) -> dict:
    """The breakdown with its arrays as lists (energy.json)."""
    return {**breakdown, "per_epoch_J": {k: np.asarray(v).tolist() for k, v in breakdown["per_epoch_J"].items()}}


def fig8_breakdown_png(breakdowns, path, paper_write_J: Mapping[str, float]):
    """Fig. 8 beside the paper's: per configuration the run's energy by term (log axis), the terms
    stacked in one bar beside a bar per term, the paper's write-only number marked."""
    from cosim.output.plotting import new_figure, save_figure

    fig, ax = new_figure(size=(9, 5))
    colors = {"write": "C2", "read": "C0", "neurons": "C1", "feedback": "C3"}
    width = 0.15
    for g, b in enumerate(breakdowns):
        tot = b["total_J"]
        bottom = 0.0
        for t in TRAIN_TERMS:  # stacked: the total, its parts in order
            ax.bar(g - 0.3, tot[t], width, bottom=bottom, color=colors[t], edgecolor="k", lw=0.4)
            bottom += tot[t]
        for j, t in enumerate(TRAIN_TERMS):
            ax.bar(g - 0.1 + j * width, tot[t], width, color=colors[t], label=t if g == 0 else None)
            ax.text(g - 0.1 + j * width, tot[t], f"{tot[t]:.2g}", ha="center", va="bottom", fontsize=6, rotation=90)
        paper = paper_write_J.get(b["pulse"])
        if paper:
            ax.plot([g - 0.1 - width / 2, g - 0.1 + width / 2], [paper, paper], "k-", lw=2.5,
                    label="paper (write only)" if g == 0 else None)
            ax.text(g - 0.1 + width / 2, paper, f" paper {paper:.3g} J (200 epochs)", fontsize=6, va="center")
    ax.set_yscale("log")
    values = [b["total_J"][t] for b in breakdowns for t in TRAIN_TERMS if b["total_J"][t] > 0]
    values += [v for v in paper_write_J.values() if v]
    ax.set_ylim(min(values) / 10, max(values) * 30)
    ax.set_xticks(range(len(breakdowns)), [f"{b['neuron_block']}, {b['pulse']}\n(left: the terms stacked)"
                                           for b in breakdowns], fontsize=8)
    ax.set_ylabel(f"energy over {len(breakdowns[0]['per_epoch_J']['total'])} epochs (J)")
    ax.set_title("Training energy by term (cf. paper Fig. 8, which gives the write energy only)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path)


def training_breakdowns(result, configs, w_max: float | None = None, engine=None, progress=None,
                        cache=None, v_source_V: float | None = None,
                        t_sample_s: float | None = None) -> tuple[list[dict], dict]:
    """The breakdown of a training run for each (pulse, neuron) of ``configs`` (``v_source_V``,
    ``t_sample_s``: :func:`training_energy`'s, the run's read voltage and time per sample), and {pulse: why not}
    for a configuration whose blocks cannot be sized for this run's w_max (a short run's small w_max)
    or whose power ngspice could not measure (the training's own results stand without it)."""
    from circuits.errors import InputError, SetupError, SimulationError

    done, skipped = [], {}
    w = float(result.w_max if w_max is None else w_max)
    for pulse, neuron in configs:
        try:
            power = block_power_W(neuron, pulse, w, engine, cache, progress)
        except InputError as exc:
            skipped[pulse] = f"not computed: the {neuron} neuron's blocks cannot be built for w_max {w:.4g} ({exc})"
            continue
        except (SetupError, SimulationError) as exc:  # no ngspice here, or it failed: the training stands
            skipped[pulse] = f"not computed: the blocks' power could not be measured with ngspice ({exc})"
            continue
        done.append(training_energy(result, power, pulse, w, v_source_V, t_sample_s))
    return done, skipped


def write_training_energy(out, breakdowns: list[dict], skipped: Mapping, train_accuracy, test_accuracy,
                          paper_write_J: Mapping[str, float]) -> list[str]:
    """energy.json, energy.csv (when a breakdown was computed) and fig8_breakdown.png under ``out``."""
    from pathlib import Path

    from cosim.output.files import atomic_write_text, write_json

    out = Path(out)
    write_json(out / "energy.json", {"breakdowns": [breakdown_json(b) for b in breakdowns], "not_computed": dict(skipped),
                                     "terms": list(TRAIN_TERMS)})
    names = ["energy.json"]
    if breakdowns:
        atomic_write_text(out / "energy.csv", energy_csv(breakdowns, train_accuracy, test_accuracy))
        fig8_breakdown_png(breakdowns, out / "fig8_breakdown.png", paper_write_J)
        names += ["energy.csv", "fig8_breakdown.png"]
    return names


def breakdown_lines(breakdowns: list[dict], skipped: Mapping) -> list[str]:
    """The CLI's lines: per configuration the run's total by term, per synapse, the assumptions."""
    lines = []
    for b in breakdowns:
        t = b["total_J"]
        lines.append(f"energy {b['pulse']} ({b['neuron_block']}, {b['t_sample_s']:g} s per sample): total {t['total']:.4g} J = "
                     + " + ".join(f"{k} {t[k]:.3g}" for k in TRAIN_TERMS)
                     + f"; per synapse {b['per_synapse_J']['total']:.3g} J")
        lines += [f"  {k}: {b['assumptions'][k]}" for k in TRAIN_TERMS]
        lines.append("  leaves out: " + "; ".join(b["leaves_out"]))
    lines += [f"energy {p}: {why}" for p, why in skipped.items()]
    return lines
