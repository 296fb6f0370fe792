"""Learn through a cheap read, classify through a quiet one: the learning read's share of the node (issue 19).

The node-levers study's yield point (docs/results/node_levers) spends 3.02 of its 6.28 pJ per node and sample on
the read side, at the calibrated loop's learning read (V_source 40 mV, sigma_z 40.2 at zero weights: the front-end
floor's one-transistor bound there). Its trained weights classify 89.51 % read without noise, but 86.82 % with every
test image read once through that same 40 mV noise. So most of the points lost are the test read's, not the
learning's. The row drivers' V_source is one setting of the chip, not a property of the crossbar. A chip can learn
through a cheap, noisy read and classify through a quieter one. What the learning read is allowed to cost is then
set by what learns, not by what classifies. This study measures that split at the yield point:

1. the yield point calibrated and extracted as the node-levers study trains it (27 C, TT, its trims as tuned, then
   the "1" and the label levels);
2. trained (the paper setup, 200 epochs) through each learning read of :data:`LEARNING_V_SOURCES_V`, the
   calibrated loop's read (the committed noisy training's front end and e_n) at that V_source, at
   :data:`TRAIN_SEEDS` seeds (the seed draws the read noise; the paper's file order and zero start do not change);
3. each network's test images classified through each inference read of :data:`INFERENCE_V_SOURCES_V` (the same
   read at that V_source), :data:`~cosim.circuit_training.read_noise.INFERENCE_DRAWS` draws each, and read without noise;
4. the energy: per learning sample, the yield point's node terms (docs/results/node_levers) with its read side
   replaced by the front-end floor's bound at the learning read's sigma_z; per classified sample, the bound at the
   inference read's sigma_z, the co-simulated neuron and the virtual ground's output branch, without the feedback
   (it writes nothing then, but it is not designed to power down: left on, its 3.23 pJ come on top);
5. :func:`design_point`: the cheapest learning read at which every seed, classified through the cheapest inference
   read that serves all of them, is within :data:`~cosim.circuit_training.noise_table.TARGET_POINTS` of the ideal;
6. the conditions of the conditions study (:data:`~cosim.circuit_training.conditions_learning.CONDITIONS`), each
   calibrated there (gains and offsets, then the "1" and the label levels, as the label-calibration study's
   headline) and trained through the 40 mV read and through the design point's learning read, both at the
   condition's temperature, classified through the read it learned through, through the design point's
   inference read and through the next quieter one; and the node per learning sample there (:func:`feedback_at`:
   the feedback as calibrated at the condition, its power simulated there; the gain calibration re-solves k_steer,
   and the cells' tails go as its inverse).

    python -m cosim.circuit_training.learning_read --out docs/results/learning_read [--mnist DIR]

writes learning_read.json and learning_read.md (about 12 min here; a training is about 12 s, a condition's
calibration and extraction about 20 s). It needs MNIST and the committed node-levers, conditions and front-end
floor studies.
"""

from __future__ import annotations

import dataclasses
import sys

from cosim.circuit_training.label_calibration import read_at, training_inputs
from cosim.circuit_training.read_noise import INFERENCE_DRAWS, inference_accuracy, inference_read
from cosim.circuit_training.studies import pct as _pct

#: The learning reads' V_source (V): the calibrated loop's 40 mV (the node-levers study's) and below.
LEARNING_V_SOURCES_V = (0.040, 0.030, 0.025, 0.0225, 0.020, 0.0175, 0.015)
#: The inference reads' V_source (V): the 40 mV learning read's and quieter.
INFERENCE_V_SOURCES_V = (0.040, 0.060, 0.100, 0.200)
#: Training seeds (TrainConfig.seed: the read noise's draws) per learning read; seed 0 is the node-levers study's.
TRAIN_SEEDS = 5
#: The trims the conditions are calibrated with (the label-calibration study's headline).
CONDITION_TRIMS = "gains and offsets at the condition"
LEAVES_OUT = (
    "the learning and inference reads are the calibrated loop's (its front end's e_n, its bandwidth) at another "
    "V_source: the read side's energy is the front-end floor's one-transistor bound at that read's sigma_z (at zero "
    "weights), not a designed front end; the front end's gain is ideal (the column's current per unit z falls with "
    "V_source: the neuron gain that scales it back, its offsets and its noise at that gain are not modelled)",
    "the extraction is DC (no settling): the 1 ns settling is in the co-simulated NRMSE of docs/results/node_levers "
    "(0.3 V, noiseless), not in the learning",
    "switching V_source between learning and inference (the row drivers' supply), and the feedback's quiescent during "
    "inference (not designed to power down: left on, its energy per sample, quoted beside the figures, comes on "
    "top)",
    "the wire of the dw line in the learning samples' figures (the node-levers study's assumed wire on its last step, "
    "quoted beside them), nominal devices in the trainings (the calibrated Monte-Carlo of the yield point is committed "
    "apart)",
    "everything the node-levers, conditions and label-calibration studies leave out",
)


def trained(model, data, inputs, config, noise, w_max: float, inference: dict) -> dict:
    """``model`` trained through ``noise``: its stored weights' test accuracy (read without noise; the last and the
    best epoch), the test images read once through the read it learned through (the loop's own draw, as every
    noisy training reports it), and through each read of ``inference`` ({key: TrainingReadNoise})."""
    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.devices.synapse import get_preset

    res = train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config,
                         HardwareSpec("run", model, get_preset("paper"), "0.5ns", noise), w_max, inputs=inputs)
    return {"seed": config.seed, "test_accuracy": float(res.test_accuracy[-1]),
            "best_test_accuracy": float(max(res.test_accuracy)),
            "test_accuracy_noisy_read": float(res.test_accuracy_noisy_read),
            "sigma_z_last_epoch": float(res.sigma_z_per_epoch[-1]),
            "test_accuracy_per_epoch": [float(a) for a in res.test_accuracy],
            "inference": {key: inference_accuracy(res.weights, inputs[1], data.y_test, read, w_max, config.seed)
                          for key, read in inference.items()}}


def trained_seeds(model, training: tuple, noise, w_max: float, inference: dict, log, read_words: str,
                  seeds=None) -> list[dict]:
    """``model`` trained (:func:`trained`) at ``seeds`` (default the TRAIN_SEEDS seeds 0, 1, ...) on ``training``
    (label_calibration.training_inputs) through ``noise``, classified through each read of ``inference``;
    ``read_words`` names the read in the progress."""
    data, config, inputs = training
    runs = []
    for seed in range(TRAIN_SEEDS) if seeds is None else seeds:
        log(f"  trained through {read_words}, seed {seed} ...")
        runs.append(trained(model, data, inputs, dataclasses.replace(config, seed=seed), noise, w_max, inference))
    return runs


def seeds_words(seeds: list[dict], reads: dict, ideal: float, points: float) -> str:
    """Trained seeds' accuracies through each inference read of ``reads`` ({key: how the read is named}), their range
    and how many are within ``points`` of ``ideal``, in words."""
    parts = []
    for key, named in reads.items():
        accs = [s["inference"][key]["accuracy"] for s in seeds]
        ok = sum(within(a, ideal, points) for a in accs)
        parts.append(f"{100 * min(accs):.2f} %-{100 * max(accs):.2f} % {named} ({ok} of {len(accs)} seeds within "
                     f"{points:g} points)")
    return "; ".join(parts)


def v_key(v_source_V: float) -> str:
    """A read's key in the JSON: its V_source in mV."""
    return f"{1e3 * v_source_V:g} mV"


def learning_J(levers: dict, read_side_J: float, feedback_J: float | None = None) -> dict:
    """A learning sample's node energy (J): the yield point's terms (docs/results/node_levers) with the read side at
    ``read_side_J`` (and the feedback at ``feedback_J``, if given: at a condition)."""
    terms = {**levers["yield_point"]["node"]["terms"], "read_side_J": float(read_side_J)}
    if feedback_J is not None:
        terms["feedback_J"] = float(feedback_J)
    return {"terms": terms, "total_J": float(sum(terms.values()))}


def feedback_at(engine, values: dict, temp_C: float, corner: str, counts: dict) -> float:
    """The node's feedback per learning sample (J) with ``values`` (as calibrated at the condition) at that
    condition: the gating study's power split and toggle energy simulated there, on its golden counts at the
    values' look-ahead (standby_gating.node_energy_J, at the node-levers study's 1 ns)."""
    from circuits.conditions import Conditions
    from circuits.registry import get_block
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.node_levers import T_SAMPLE_S
    from cosim.engines.conditions import AtConditions

    at = AtConditions(engine, Conditions(temp_C, corner))
    lookahead = int(get_block("opfree_feedback").resolve(values)["standby_lookahead"])
    toggle = sg.toggle_energy_J(sg.switch_gate_capacitance_F(at, values), values)
    return float(sg.node_energy_J(sg.power_split(at, values), counts[f"{lookahead}"], T_SAMPLE_S, toggle))


def inference_J(levers: dict, read_side_J: float) -> dict:
    """A classified sample's node energy (J): the read side at ``read_side_J``, the neuron and the virtual ground's
    output branch of the yield point (the feedback writes nothing: not counted, see LEAVES_OUT)."""
    t = levers["yield_point"]["node"]["terms"]
    terms = {"read_side_J": float(read_side_J), "neuron_J": t["neuron_J"], "vg_output_branch_J": t["vg_output_branch_J"]}
    return {"terms": terms, "total_J": float(sum(terms.values()))}


def wire_J(levers: dict) -> list[dict]:
    """What the dw line's assumed wire adds per learning sample (J): the node-levers study's wire rows of its last
    step (the yield point has none), as {"wire_F_per_cell", "extra_J"}."""
    last = levers["steps"][-1]
    return [{"wire_F_per_cell": w["wire_F_per_cell"], "extra_J": w["node"]["total_J"] - last["node"]["total_J"]}
            for w in levers["wires"] if w["step"] == last["name"]]


def _wire_words(table: dict) -> str:
    pj = 1e12
    return (" / ".join(f"{w['extra_J'] * pj:.2f}" for w in table["wire"]) + " pJ more at an assumed "
            + " / ".join(f"{w['wire_F_per_cell'] * 1e15:g}" for w in table["wire"])
            + " fF of wire per cell, the node-levers study's last step")


def condition_inference(table: dict) -> list[str]:
    """The inference reads the conditions are classified through: the design point's and the next quieter one."""
    keys = [r["key"] for r in sorted(table["inference_reads"], key=lambda r: r["v_source_V"])]
    i = keys.index(table["design_point"]["inference"])
    return keys[i:i + 2]


def within(accuracy: float, ideal: float, points: float) -> bool:
    return 100 * (ideal - accuracy) <= points


def design_point(table: dict) -> dict | None:
    """The cheapest learning read at which every seed, classified through one inference read (the cheapest that
    serves all of them), is within the target points of the ideal: {"learning": key, "inference": key}, or None."""
    ideal, points = table["ideal_test_accuracy"], table["target_points"]
    for row in sorted(table["learning"], key=lambda r: r["v_source_V"]):
        for inf in sorted(table["inference_reads"], key=lambda r: r["v_source_V"]):
            key = inf["key"]
            if all(within(s["inference"][key]["accuracy"], ideal, points) for s in row["seeds"]):
                return {"learning": row["key"], "inference": key}
    return None


def learning_read(engine, mnist=None, log=None, epochs: int | None = None, conditions: tuple | None = None) -> dict:
    """The learning reads, the inference reads, the design point and the conditions: a dict for learning_read.json.
    ``epochs`` / ``conditions``: fewer, for a quick look (the committed study has the paper's 200 epochs and every
    condition of the conditions study)."""
    from circuits.errors import InputError, ParameterError
    from cosim.circuit_training.conditions_learning import CONDITIONS, TRIMS, noisy_read
    from cosim.circuit_training.node_budget import TARGET_J, committed_study
    from cosim.circuit_training.node_levers import LEARNING_V_SOURCE_V, calibrated_model
    from cosim.circuit_training.noise_table import TARGET_POINTS
    from cosim.paths import node_levers_path, standby_gating_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    if locate_if_any(mnist) is None:
        raise InputError("the study trains on MNIST: give --mnist DIR (or set MNIST_DIR)", "mnist")
    levers = committed_study(node_levers_path, "node-levers study")
    counts = committed_study(standby_gating_path, "standby-gating study")["counts"]["golden"]
    point, w_max, ideal = levers["yield_point"], float(levers["w_max"]), float(levers["ideal_test_accuracy"])
    data, config, inputs = training_inputs(mnist, epochs)

    def model_at(temp_C: float, corner: str, trims: str):
        model, spec, _ = calibrated_model(engine, point["values"], w_max, temp_C, corner, trims)
        return model, dict(spec.feedback_overrides)

    def reads(temp_C: float, v_sources) -> dict:
        base = noisy_read(temp_C)
        return {v_key(v): read_at(base, v, w_max) for v in v_sources}

    log("the yield point: calibrated at 27 C, TT and extracted ...")
    model = model_at(27.0, "TT", TRIMS[0])[0]
    learning_reads, inference_reads = reads(27.0, LEARNING_V_SOURCES_V), reads(27.0, INFERENCE_V_SOURCES_V)
    inference = {key: read for key, (read, _) in inference_reads.items()}
    learning = []
    for i, (key, (read, side)) in enumerate(learning_reads.items(), 1):
        seeds = []
        for seed in range(TRAIN_SEEDS):
            log(f"[{i}/{len(learning_reads)}] learning read {key} (sigma_z {side['sigma_z_at_zero_weights']:.1f}), "
                f"seed {seed} ...")
            seeds.append(trained(model, data, inputs, dataclasses.replace(config, seed=seed), read, w_max, inference))
        learning.append({"key": key, "v_source_V": read.v_source_V, "read_side": side,
                         "node": learning_J(levers, side["read_side_J"]), "seeds": seeds})
    table = {"learning": learning,
             "inference_reads": [{"key": key, "v_source_V": read.v_source_V, "read_side": side,
                                  "node": inference_J(levers, side["read_side_J"])}
                                 for key, (read, side) in inference_reads.items()],
             "ideal_test_accuracy": ideal, "target_points": TARGET_POINTS, "target_J": TARGET_J, "w_max": w_max,
             "epochs": config.epochs, "train_seeds": TRAIN_SEEDS, "inference_draws": INFERENCE_DRAWS,
             "yield_point": {"name": point["name"], "node": point["node"]}, "condition_trims": CONDITION_TRIMS,
             "wire": wire_J(levers),
             "nodes_learning_v_source_V": LEARNING_V_SOURCE_V}
    design = design_point(table)
    table["design_point"] = design
    rows = []
    if design is not None:
        v_learn = next(r["v_source_V"] for r in learning if r["key"] == design["learning"])
        table["condition_inference"] = condition_inference(table)
        v_infer = [r["v_source_V"] for r in table["inference_reads"] if r["key"] in table["condition_inference"]]
        for temp_C, corner in (conditions or CONDITIONS):
            row = {"temp_C": temp_C, "corner": corner}
            log(f"{temp_C:g} C, {corner}: calibrated ({CONDITION_TRIMS}, the \"1\" and the label levels), extracted ...")
            try:
                cond_model, cond_values = model_at(temp_C, corner, CONDITION_TRIMS)
            except (InputError, ParameterError) as exc:
                row["refused"] = str(exc)
                rows.append(row)
                log(f"  refused: {exc}")
                continue
            learn_reads = reads(temp_C, (LEARNING_V_SOURCE_V, v_learn))
            log("  the calibrated feedback's power there ...")
            row["k_steer"] = float(cond_values["k_steer"])
            row["feedback_J"] = feedback_at(engine, cond_values, temp_C, corner, counts)
            row["node"] = learning_J(levers, learn_reads[design["learning"]][1]["read_side_J"], row["feedback_J"])
            infer = {v_key(v): inference_read(noisy_read(temp_C), v) for v in v_infer}
            row["runs"] = {}
            for key, (read, side) in learn_reads.items():
                log(f"  learning read {key} ...")
                row["runs"][key] = {**trained(cond_model, data, inputs, config, read, w_max, infer),
                                    "v_source_V": read.v_source_V,
                                    "sigma_z_at_zero_weights": side["sigma_z_at_zero_weights"]}
            rows.append(row)
    table["conditions"] = rows
    table["leaves_out"] = list(LEAVES_OUT)
    table["regenerate"] = ("python -m cosim.circuit_training.learning_read --out docs/results/learning_read "
                           "--mnist ../shared/data/mnist")
    return table


def _bold(text: str, ok: bool) -> str:
    return f"**{text}**" if ok else text


def conditions_within(table: dict, learning_key: str, inference_key: str | None) -> tuple[int, int]:
    """Of the conditions, how many learned through ``learning_key`` are within the target points, classified
    through ``inference_key`` (None: through the read they learned through); and how many there are (a refused
    condition counts as missed)."""
    ideal, points = table["ideal_test_accuracy"], table["target_points"]
    hits = 0
    for row in table["conditions"]:
        run = row.get("runs", {}).get(learning_key)
        if run is None:
            continue
        acc = run["test_accuracy_noisy_read"] if inference_key is None else run["inference"][inference_key]["accuracy"]
        hits += within(acc, ideal, points)
    return hits, len(table["conditions"])


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README: the design point, its node per learning sample, and what it
    classifies."""
    if table is None:
        return "no committed learning-read study (python -m cosim.circuit_training.learning_read)"
    pj, design = 1e12, table["design_point"]
    base = next(r for r in table["learning"] if r["v_source_V"] == table["nodes_learning_v_source_V"])
    if design is None:
        return (f"No learning read of docs/results/learning_read keeps every seed within {table['target_points']:g} "
                "points through any inference read")
    row = next(r for r in table["learning"] if r["key"] == design["learning"])
    inf = next(r for r in table["inference_reads"] if r["key"] == design["inference"])
    accs = [s["inference"][design["inference"]]["accuracy"] for s in row["seeds"]]
    hits, n = conditions_within(table, design["learning"], design["inference"])
    quieter = [k for k in table.get("condition_inference", []) if k != design["inference"]]
    more = "".join(f" ({conditions_within(table, design['learning'], k)[0]} classified through {k})" for k in quieter)
    nodes = [r["node"]["total_J"] for r in table["conditions"] if "node" in r]
    spread = ("" if not nodes else f"; as calibrated at the conditions the node is {min(nodes) * pj:.2f}-"
              f"{max(nodes) * pj:.2f} pJ per learning sample")
    return (f"Learning through a {design['learning']} read (sigma_z {row['read_side']['sigma_z_at_zero_weights']:.0f}) "
            f"and classifying through a {design['inference']} one (docs/results/learning_read), the yield point costs "
            f"{row['node']['total_J'] * pj:.2f} pJ per node and learning sample (target {table['target_J'] * pj:g}; "
            f"{base['node']['total_J'] * pj:.2f} pJ through the {base['key']} read it was trained through) and "
            f"{inf['node']['total_J'] * pj:.2f} pJ per classified sample without the feedback, and classifies "
            f"{_pct(min(accs))}-{_pct(max(accs))} over {len(accs)} seeds (ideal {_pct(table['ideal_test_accuracy'])}); "
            f"{hits} of {n} conditions within {table['target_points']:g} points so{more}{spread}; without the dw line's wire "
            f"({_wire_words(table)}), with the front end at its one-transistor bound")


def table_markdown(table: dict) -> str:
    pj, ideal, points = 1e12, table["ideal_test_accuracy"], table["target_points"]
    design = table["design_point"]
    infs = table["inference_reads"]
    lines = ["# Learn through a cheap read, classify through a quiet one (issue 19's energy target)", "",
             summary_line(table) + ".", "",
             f"The node-levers study's yield point ({table['yield_point']['name']}; docs/results/node_levers), "
             "calibrated at 27 C, "
             f"TT (its trims as tuned, the \"1\" and the label levels), the paper setup ({table['epochs']} epochs, "
             f"0.5 ns pulses, w_max {table['w_max']:.4g}); ideal reference {_pct(ideal)}. Each learning read is the "
             f"calibrated loop's read at that V_source; {table['train_seeds']} training seeds (they draw the read "
             f"noise). Each network's test images are read once through each inference read "
             f"({table['inference_draws']} draws, their mean), and without noise. Bold: within {points:g} points of "
             "the ideal.", "",
             "## The reads and their energy", "",
             "Read side: the front-end floor's one-transistor bound at the read's sigma_z (zero weights; current "
             "summation, no gating). A learning sample: the yield point's node with that read side. A classified "
             "sample: that read side, the neuron and the virtual ground's output branch, without the feedback (left "
             "on, its "
             f"{table['yield_point']['node']['terms']['feedback_J'] * pj:.2f} pJ come on top). No wire on the dw line: "
             f"a learning sample costs {_wire_words(table)}. Bold: within the {table['target_J'] * pj:g} pJ target.",
             "",
             "| read | V_source | sigma_z at zero weights | read side pJ | node per learning sample pJ | x target | "
             "node per classified sample pJ |",
             "|---|---|---|---|---|---|---|"]
    by_v = {}
    for r in table["learning"]:
        by_v.setdefault(r["v_source_V"], {})["learning"] = r
    for r in infs:
        by_v.setdefault(r["v_source_V"], {})["inference"] = r
    for v in sorted(by_v):
        both = by_v[v]
        any_row = both.get("learning") or both["inference"]
        side = any_row["read_side"]
        learn = both.get("learning")
        inf = both.get("inference")
        total = learn["node"]["total_J"] if learn else None
        kinds = " and ".join(k for k in ("learning", "inference") if k in both)
        lines.append(f"| {kinds} | {1e3 * v:g} mV | {side['sigma_z_at_zero_weights']:.1f} | "
                     f"{side['read_side_J'] * pj:.2f} | "
                     + (_bold(f"{total * pj:.2f}", total <= table["target_J"]) if learn else "-") + " | "
                     + (f"{total / table['target_J']:.2f}" if learn else "-") + " | "
                     + (f"{inf['node']['total_J'] * pj:.2f}" if inf else "-") + " |")
    head = " | ".join(f"through {r['key']}" for r in infs)
    lines += ["", "## What each learning read learns", "",
              "Per training seed: the stored weights read without noise (last epoch; best), the test images read once "
              "through the read it learned through (the loop's own draw), and through each inference read.", "",
              f"| learning read | sigma_z, last epoch | seed | without noise (best) | through its own read | {head} |",
              "|---|---|---|---|---|" + "---|" * len(infs)]
    for r in table["learning"]:
        for s in r["seeds"]:
            cells = " | ".join(_bold(f"{_pct(s['inference'][i['key']]['accuracy'])} +- "
                                     f"{100 * s['inference'][i['key']]['spread']:.2f}",
                                     within(s["inference"][i["key"]]["accuracy"], ideal, points)) for i in infs)
            lines.append(f"| {r['key']} | {s['sigma_z_last_epoch']:.1f} | {s['seed']} | "
                         f"{_bold(_pct(s['test_accuracy']), within(s['test_accuracy'], ideal, points))} "
                         f"({_pct(s['best_test_accuracy'])}) | "
                         f"{_bold(_pct(s['test_accuracy_noisy_read']), within(s['test_accuracy_noisy_read'], ideal, points))}"
                         f" | {cells} |")
    lines += [""]
    if design is None:
        lines += ["No learning read keeps every seed within the target through any inference read.", ""]
    else:
        lines += [f"**The design point**: the cheapest learning read at which every seed, classified through the "
                  f"cheapest inference read that serves all of them, is within {points:g} points: learn through "
                  f"{design['learning']}, classify through {design['inference']}.", ""]
    if table["conditions"]:
        keys = list(next(r for r in table["conditions"] if "runs" in r)["runs"])
        infs = table["condition_inference"]
        through = " / ".join(f"through {k}" for k in infs)
        lines += ["## At each condition", "",
                  f"Each condition calibrated there ({table['condition_trims']}, then the \"1\" and the label levels), "
                  "trained through each learning read at the condition's temperature (seed 0), classified through the "
                  f"read it learned through and through the design point's inference read and the next quieter "
                  f"({', '.join(infs)}). The node per learning sample at the design point's learning read "
                  f"({design['learning']}): the feedback as calibrated there, its power and toggles simulated at the "
                  "condition (k_steer: the cells' steered fraction the gain calibration solved; their tails go as its "
                  "inverse), the read side at that read's sigma_z there, the neuron and the virtual ground's branch "
                  "as at 27 C, TT.", "",
                  "| condition | k_steer | node per learning sample pJ | "
                  + " | ".join(f"learned through {k}: without noise / through it / {through}" for k in keys) + " |",
                  "|---|---|---|" + "---|" * len(keys)]
        for row in table["conditions"]:
            name = f"{row['temp_C']:g} C, {row['corner']}"
            if "refused" in row:
                lines.append(f"| {name} | - | - | " + " | ".join(f"refused: {row['refused']}" for _ in keys) + " |")
                continue
            cells = []
            for k in keys:
                run = row["runs"][k]
                acc = [run["test_accuracy"], run["test_accuracy_noisy_read"],
                       *(run["inference"][i]["accuracy"] for i in infs)]
                cells.append(" / ".join(_bold(_pct(a), within(a, ideal, points)) for a in acc))
            total = row["node"]["total_J"]
            lines.append(f"| {name} | {row['k_steer']:.4f} | {_bold(f'{total * pj:.2f}', total <= table['target_J'])} | "
                         + " | ".join(cells) + " |")
        counts = []
        for k in keys:
            own = conditions_within(table, k, None)
            words = [f"{own[0]} of {own[1]} through it"]
            words += [f"{conditions_within(table, k, i)[0]} through {i}" for i in infs]
            counts.append(f"learned through {k}, " + ", ".join(words))
        lines += ["", "Within the target: " + "; ".join(counts) + " (a refused condition counts as missed).", ""]
    lines += ["Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"learning_read.json": to_json(table) + "\n", "learning_read.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "learning_read.json and .md", learning_read, files)


if __name__ == "__main__":
    sys.exit(main())
