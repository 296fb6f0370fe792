"""Issue 19's stretch: the yield point at 0.5 ns per sample, where the time goes stage by stage, and what the block's
speed levers buy at what energy.

At 1 ns per sample the node-levers study's yield point (docs/results/node_levers) meets NRMSE 0.10 on the realistic
read. At 0.5 ns its bias write is at the limit and both co-simulated inputs are near twice it. The feedback's power is
static, so half the sample time halves its energy per sample. The read side does not halve: the read noise grows with
the bandwidth. A read at sqrt(2) times the V_source at half the sample time has the same sigma_z at every weight. So
it learns exactly what the 1 ns read learns (:func:`equivalent_read`, tested), and its one-transistor bound costs
less. So there is energy to spend on speed. This study spends it:

1. each step of :data:`STEPS`, on top of the last from the yield point, co-simulated at :data:`T_SAMPLE_S` on the
   node-levers study's bench (its stream, counts and line: :class:`~cosim.circuit_training.node_levers.StepBench`).
   A step that changes the feedback is tuned as the earlier studies tune (k_steer, the shared trims, the bias write's
   gain: conditions_learning.replica_values). The block's six shared trims are then solved by its own calibration at
   nominal devices, and the step is tuned again (:func:`tuned_at_nominal`). A lever that moves the squarer's or the
   sums' levels would otherwise leave the nominal bench beyond the block's DC checks;
2. each step's stage budget (cosim.cosimulation.stage_budget): the same co-simulation probed at 0.5 ns and at the
   settled 5 ns. Each stage's lateness, and what it adds of its own, says where the time goes;
3. each step's node per learning sample at 0.5 ns: its feedback (its power for 0.5 ns, the gating's toggles), the read
   side at the equivalent of the learning-read study's design point (20 mV at 1 ns), the co-simulated neuron, and the
   virtual ground's output branch (class A at the stream's largest neuron current at the step's gain);
4. the step with the least worst write NRMSE (:func:`best_step`) calibrated and extracted as the learning-read study's
   design point is, trained through the equivalent 0.5 ns learning read at the learning-read study's seeds, and
   classified through the equivalents of its 40 mV and 60 mV inference reads.

    python -m cosim.circuit_training.stretch --out docs/results/stretch [--mnist DIR]

writes stretch.json and stretch.md (8 minutes here alone). It needs MNIST and the committed node-levers,
learning-read, input-NRMSE, gating, conditions and front-end floor studies.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

from cosim.circuit_training.studies import pct as _pct, pj as _pj

#: The stretch's sample time (s).
T_SAMPLE_S = 0.5e-9
#: The sample time the learning read is defined at (s): the node-levers study's.
BASE_T_SAMPLE_S = 1e-9
#: The levers, each on top of the last from the yield point: (name, {"neuron_gain": K, "neuron": current neuron
#: overrides, "feedback": opfree_feedback overrides, "followers": (current, width) factors on the yield point's dw
#: line followers}).
#: - a neuron gain of 32 halves the neuron's input pole again (its r_in sized for it; the ideal virtual ground);
#: - the neuron's tail at twice its current with loads at half: the same swing, half its output pole. Its pair stays
#:   2 um, so it runs at twice the current density (its tanh slope moves: a static error the settled run shows);
#: - the squarers' input networks at half their resistance halve their RC with the gates. They then draw more of the
#:   y followers' current, so the followers get twice theirs (and twice their widths);
#: - the dw line followers at 3x current, 1.5x width: the node's line (0.82 pF of cells) is driven through their
#:   1/gm;
#: - dw cell loads 8 kOhm (from 12): a faster dw node, less swing (k_steer falls, the cells' tails grow);
#: - passive sums at 35 kOhm (from 49): faster Y - y and 1 - y^2 nodes. The smaller dw swing needs the bias write's
#:   divider to pass more (r_sh 15 kOhm) to reach its full scale;
#: - the pre-amplifier pair at 120 nm (the pre-amplifier-gain study's design): its swing back, at its settling.
STEPS = (
    ("the yield point", {}),
    ("+ neuron gain 32", {"neuron_gain": 32.0}),
    ("+ neuron tail 20 uA, loads 12.5 kOhm", {"neuron": {"i_bias": 20e-6, "r_load": 12.5e3}}),
    ("+ squarer networks at 1/2, y followers 40 uA", {"feedback": {"sq_net_scale": 0.5, "i_sf": 40e-6, "w_sf": 2e-6,
                                                                   "w_sf_sink": 8e-6}}),
    ("+ dw line followers 3x current, 1.5x width", {"followers": (3.0, 1.5)}),
    ("+ dw cell loads 8 kOhm", {"feedback": {"r_load_dw": 8e3}}),
    ("+ passive sums 35 kOhm, bias divider 15 kOhm", {"feedback": {"r_sum": 35e3, "r_sh": 15e3}}),
    ("+ pre-amplifier pair 1.5 um / 120 nm", {"feedback": {"l_pre": 120e-9, "w_pre": 1.5e-6}}),
)
#: The learning-read study's design point: its learning read (key) and the inference reads (V, at 1 ns) the trained
#: networks are classified through (its design point's and the next quieter), each taken to 0.5 ns by
#: :func:`equivalent_read`.
LEARNING_KEY = "20 mV"
INFERENCE_V_SOURCES_V = (0.040, 0.060)
#: The 3-input instance whose calibration solves the shared trims (the Monte-Carlo's).
CALIBRATION_INPUTS = 3
LEAVES_OUT = (
    "nominal devices, 27 C, TT: no step's calibrated Monte-Carlo is run (none meets the NRMSE target, so none is a "
    "design point); each step's shared trims are solved at nominal devices",
    "the read noise in the co-simulated NRMSE (the training reads through it); the virtual ground is ideal (its "
    "output branch estimated, class A); a neuron gain of 32 is beyond what vg_front_end's designed output side serves "
    "(16)",
    "the dw line's wire (the node-levers study's line: its cells, no wire)",
    "the training's extraction is DC, with the extraction's neuron: the 0.5 ns settling is in the NRMSE, not in the "
    "learning, and the neuron's levers are not in it",
    "everything the node-levers and learning-read studies leave out (the read side is the front-end floor's "
    "one-transistor bound)",
)


def equivalent_read(noise, v_source_V: float, t_sample_s: float = T_SAMPLE_S, base_t_sample_s: float = BASE_T_SAMPLE_S):
    """``noise`` (a TrainingReadNoise) read at ``v_source_V`` for ``base_t_sample_s``, taken to ``t_sample_s``: the
    same read at sqrt(base / t) times the V_source. The column's and the front end's noise grow as the square root of
    the bandwidth, and the signal with V_source, so sigma_z is the same at every weight."""
    return dataclasses.replace(noise, v_source_V=float(v_source_V) * math.sqrt(base_t_sample_s / t_sample_s),
                               t_sample_s=float(t_sample_s))


def tuned_at_nominal(engine, values: dict) -> tuple[dict, dict]:
    """``values`` tuned (replica_values), its six shared trims solved by the block's calibration of a
    CALIBRATION_INPUTS-input instance at nominal devices (ungated), and tuned again: (values, the calibration's
    report)."""
    from circuits.blocks.opfree_feedback import ungated
    from circuits.registry import get_block
    from cosim.characterize.opfree_calibration import calibrate, trim_names
    from cosim.circuit_training.conditions_learning import replica_values

    values = replica_values(engine, values)
    block = get_block("opfree_feedback")
    v = block.resolve({**block.testbench_overrides, **values, "n_inputs": CALIBRATION_INPUTS})
    trims, report = calibrate(engine, ungated(v) if v["standby_gate"] else v)
    shared = {name: trims[name] for name in trim_names(0)}
    return replica_values(engine, {**values, **shared}), {"shared_trims": shared,
                                                          "residual_max_pct_fs": report["residual_max_pct_fs"]}


def step_points(bench, yield_point: dict) -> list[dict]:
    """STEPS as points, each on top of the last: {"name", "overrides", "neuron_gain", "neuron", "feedback"} (the
    feedback overrides on the yield point's values so far, the followers' factors applied)."""
    point = {"neuron_gain": bench.point["neuron_gain"], "neuron": dict(bench.point["neuron"]), "feedback": {}}
    out = []
    for name, step in STEPS:
        feedback = {**point["feedback"], **step.get("feedback", {})}
        if "followers" in step:
            current, width = step["followers"]
            feedback.update({"i_dw_buf": yield_point["i_dw_buf"] * current,
                             "w_buf_sink": yield_point["w_buf_sink"] * current, "w_buf": yield_point["w_buf"] * width})
        point = {"neuron_gain": float(step.get("neuron_gain", point["neuron_gain"])),
                 "neuron": {**point["neuron"], **step.get("neuron", {})}, "feedback": feedback}
        out.append({"name": name, "overrides": {k: (list(v) if isinstance(v, tuple) else v) for k, v in step.items()},
                    **point})
    return out


def measured_step(bench, point: dict, values: dict, line_F: float, read_side_J: float, mnist) -> dict:
    """One step at T_SAMPLE_S: node_levers.measure (bench, power, toggles, node feedback, co-simulation) with the
    step's neuron, its node per learning sample, and its stage budget against the settled 5 ns."""
    from cosim.circuit_training.energy_levers import cosim_config
    from cosim.circuit_training.front_end_floor import realistic_read
    from cosim.circuit_training.input_nrmse import largest_neuron_current_A
    from cosim.circuit_training.node_levers import measure, node_total
    from cosim.circuit_training.path_budget import budget_of
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS

    row = measure(bench.engine, values, line_F, bench.counts, bench.stream, point, T_SAMPLE_S)
    neuron_A = largest_neuron_current_A(bench.stream, point["neuron_gain"])
    row["node"] = node_total(row, read_side_J, neuron_A, T_SAMPLE_S)
    config = dataclasses.replace(cosim_config({**values, "c_dw_line": line_F}, COSIM_INPUTS, T_SAMPLE_S,
                                              realistic_read(point["neuron_gain"]), point["neuron"]), probe_stages=True)
    row["stage_budget"] = budget_of(bench.engine, config, mnist)
    row["largest_neuron_current_A"] = neuron_A
    return row


def worst_nrmse(row: dict) -> float:
    c = row["cosim"]
    return max(c["cosim_i_write_nrmse_bias"], c["cosim_i_write_nrmse_input_300"], c["cosim_i_write_nrmse_input_400"])


def best_step(table: dict) -> int:
    """The index of the step whose worst write NRMSE (bias, inputs) is least."""
    return min(range(len(table["steps"])), key=lambda i: worst_nrmse(table["steps"][i]))


def stretch(engine, mnist=None, log=None, epochs: int | None = None) -> dict:
    """Every step of STEPS at 0.5 ns, and the best step trained: a dict for stretch.json. ``epochs``: fewer than the
    paper's 200 for a quick look (the committed study has the 200)."""
    from cosim.circuit_training import learning_read as lr
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.input_nrmse import NRMSE_TARGET
    from cosim.circuit_training.label_calibration import read_side, training_inputs
    from cosim.circuit_training.node_budget import TARGET_J
    from cosim.circuit_training.node_levers import calibrated_model, committed_start

    log = log or (lambda msg: None)
    levers, learning, bench = committed_start(engine, mnist, log)
    w_max, ideal = float(levers["w_max"]), float(levers["ideal_test_accuracy"])
    yield_point = levers["yield_point"]
    line = float(yield_point["c_dw_line_F"])
    learn = next(r for r in learning["learning"] if r["key"] == LEARNING_KEY)
    base = noisy_read(27.0)
    read = equivalent_read(base, learn["v_source_V"])
    side = read_side(read, w_max)
    if abs(side["sigma_z_at_zero_weights"] / learn["read_side"]["sigma_z_at_zero_weights"] - 1) > 1e-9:
        raise RuntimeError("the equivalent 0.5 ns read does not keep the learning read's sigma_z")
    steps, values = [], dict(yield_point["values"])
    for i, point in enumerate(step_points(bench, yield_point["values"])):
        tag = f"[{i + 1}/{len(STEPS)}] {point['name']}"
        calibration = None
        if i and ("feedback" in point["overrides"] or "followers" in point["overrides"]):
            log(f"{tag}: tuning, the shared trims solved at nominal devices ...")
            values, calibration = tuned_at_nominal(engine, {**values, **point["feedback"]})
        log(f"{tag}: bench, power, co-simulation and stage budget at {T_SAMPLE_S * 1e9:g} ns ...")
        row = {**point, "values": values, "calibration": calibration,
               **measured_step(bench, point, values, line, side["read_side_J"], mnist)}
        c = row["cosim"]
        log(f"  bias {c['cosim_i_write_nrmse_bias']:.3f}, inputs {c['cosim_i_write_nrmse_input_300']:.3f} / "
            f"{c['cosim_i_write_nrmse_input_400']:.3f}, node {row['node']['total_J'] * 1e12:.2f} pJ")
        steps.append(row)
    table = {"steps": steps}
    best = steps[best_step(table)]
    training = training_inputs(mnist, epochs)
    log(f"{best['name']}: calibrated at 27 C, TT (its trims as tuned, the \"1\" and the label levels), extracted ...")
    model = calibrated_model(engine, best["values"], w_max)[0]
    inference = {lr.v_key(v): equivalent_read(base, v) for v in INFERENCE_V_SOURCES_V}
    seeds = lr.trained_seeds(model, training, read, w_max, inference, log,
                             f"the equivalent of the {LEARNING_KEY} learning read")
    return {"steps": steps, "best_step": best_step(table),
            "training": {"step": best["name"], "learning": LEARNING_KEY, "seeds": seeds,
                         "learning_v_source_V": read.v_source_V,
                         "inference_v_sources_V": {k: r.v_source_V for k, r in inference.items()}},
            "read_side": side, "learning_read_side_1ns": learn["read_side"],
            "yield_point_accuracy_1ns": {lr.v_key(v): [s["inference"][lr.v_key(v)]["accuracy"] for s in learn["seeds"]]
                                         for v in INFERENCE_V_SOURCES_V},
            "c_dw_line_F": line, "t_sample_s": T_SAMPLE_S, "base_t_sample_s": BASE_T_SAMPLE_S, "target_J": TARGET_J,
            "nrmse_target": NRMSE_TARGET, "ideal_test_accuracy": ideal, "target_points": learning["target_points"],
            "w_max": w_max, "epochs": training[1].epochs, "train_seeds": lr.TRAIN_SEEDS,
            "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.stretch --out docs/results/stretch "
                          "--mnist ../shared/data/mnist"}


def _nrmse(row: dict) -> str:
    c = row["cosim"]
    return (f"{c['cosim_i_write_nrmse_bias']:.3f} / {c['cosim_i_write_nrmse_input_300']:.3f} / "
            f"{c['cosim_i_write_nrmse_input_400']:.3f}")


def largest_own(row: dict, n: int = 3) -> list[tuple[str, float]]:
    """The ``n`` stages of a step's stage budget that add the most lateness of their own: (stage, own lateness)."""
    own = [(s["name"], s["own_lateness"]) for s in row["stage_budget"]["stages"] if s.get("own_lateness") is not None]
    return sorted(own, key=lambda t: -t[1])[:n]


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README."""
    if table is None:
        return "no committed stretch study (python -m cosim.circuit_training.stretch)"
    first, best = table["steps"][0], table["steps"][table["best_step"]]
    target = table["nrmse_target"]
    met = worst_nrmse(best) <= target
    own = ", ".join(f"{name} {value:.3f}" for name, value in largest_own(best))
    return (f"At 0.5 ns per sample (docs/results/stretch) the yield point's writes give NRMSE {_nrmse(first)} (bias / "
            f"inputs 300 / 400) for {_pj(first['node']['total_J'])} pJ per learning sample; with the block's speed "
            f"levers the least is {_nrmse(best)} ({best['name'][2:]}) for {_pj(best['node']['total_J'])} pJ (target "
            f"{table['target_J'] * 1e12:g} pJ), {'within' if met else 'not within'} {target:.2f}: the lateness is spread "
            f"along the path (most of its own: {own}); trained through the equivalent read it learns "
            f"{learned_words(table)} (ideal {_pct(table['ideal_test_accuracy'])})")


def accuracies(table: dict, key: str) -> list[float]:
    """The trained seeds' test accuracies classified through the inference read ``key`` (its 1 ns V_source)."""
    return [s["inference"][key]["accuracy"] for s in table["training"]["seeds"]]


def learned_words(table: dict) -> str:
    """The trained seeds through each inference read, with how many are within the target points, in words."""
    from cosim.circuit_training.learning_read import seeds_words, v_key

    reads = {v_key(v): f"classified through the equivalent of {v_key(v)}" for v in INFERENCE_V_SOURCES_V}
    return seeds_words(table["training"]["seeds"], reads, table["ideal_test_accuracy"], table["target_points"])


def table_markdown(table: dict) -> str:
    pj = 1e12
    side, side_1 = table["read_side"], table["learning_read_side_1ns"]
    lines = [
        "# Issue 19's stretch: the yield point at 0.5 ns per sample",
        "",
        f"Each step on top of the last from the node-levers study's yield point (docs/results/node_levers), "
        f"co-simulated at {table['t_sample_s'] * 1e9:g} ns per sample on the realistic read (norton column, row "
        "gating, the neuron's parasitics, the noiseless ideal virtual ground at the step's neuron gain; MNIST inputs "
        "300 and 400, iterations 0-50, 0.5 ns pulses, the node's line lumped); nominal devices, 27 C. A step that "
        "changes the feedback is tuned, its six shared trims are solved by the block's calibration at nominal devices, "
        "and it is tuned again. Node per learning sample at 0.5 ns: the feedback, the read side, the neuron and the "
        "virtual ground's output branch.",
        "",
        f"The read: the learning-read study's design point reads at {side_1['v_source_V'] * 1e3:g} mV for 1 ns. At "
        f"0.5 ns the same read at {side['v_source_V'] * 1e3:.4g} mV (sqrt(2) times) has the same sigma_z at every "
        f"weight ({side['sigma_z_at_zero_weights']:.4g} at zero weights), so it learns what the 1 ns read learns. "
        f"Its one-transistor bound is {_pj(side['read_side_J'])} pJ, against {_pj(side_1['read_side_J'])} pJ at 1 ns.",
        "",
        "| step | neuron gain | k_steer | NRMSE bias / in 300 / in 400 | samples unsettled (of 50) | feedback | node per "
        "learning sample | nominal bench (DC error bias / inputs % FS, 1 % settling) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, row in enumerate(table["steps"]):
        c, b = row["cosim"], row["bench_node_line"]
        name = f"**{row['name']}**" if i == table["best_step"] else row["name"]
        total = row["node"]["total_J"]
        node = f"**{_pj(total)} pJ**" if total <= table["target_J"] else f"{_pj(total)} pJ"
        checks = "passes" if b["checks_pass"] else "fails"
        lines.append(f"| {name} | {row['neuron_gain']:g} | {row['values']['k_steer']:.4g} | {_nrmse(row)} | "
                     f"{c['cosim_samples_unsettled']} | {row['node_feedback_J'] * pj:.2f} pJ | {node} | {checks} "
                     f"({b['bias_max_error_pct_fs']:.2f} / {b['inputs_max_error_pct_fs']:.2f}, "
                     f"{b['settling_1pct_fs_s'] * 1e9:.2f} ns) |")
    names = [s["name"] for s in table["steps"][0]["stage_budget"]["stages"]]
    lines += ["", "Stage budget (cosim.cosimulation.stage_budget) at 0.5 ns against 5 ns: each stage's lateness (RMS of "
              "its value at 0.5 ns against 5 ns, over its settled range), and in brackets what it adds of its own "
              "(its settled DC transfer applied to its inputs at 0.5 ns). Stages in signal order; then each write's "
              "settling part.", "",
              "| step | " + " | ".join(names) + " | bias | in 300 | in 400 |",
              "|---|" + "---|" * (len(names) + 3)]
    for row in table["steps"]:
        cells = []
        for s in row["stage_budget"]["stages"]:
            own = s.get("own_lateness")
            cells.append(f"{s['lateness']:.3f}" + ("" if own is None else f" ({own:.3f})"))
        writes = {w["name"]: w for w in row["stage_budget"]["writes"]}
        cells += [f"{writes[k]['settling_nrmse']:.3f}" for k in ("bias", "input_300", "input_400")]
        lines.append(f"| {row['name']} | " + " | ".join(cells) + " |")
    from cosim.circuit_training.learning_read import v_key, within

    tr = table["training"]
    keys = [v_key(v) for v in INFERENCE_V_SOURCES_V]
    at = ", ".join(f"{k}: {tr['inference_v_sources_V'][k] * 1e3:.4g} mV" for k in keys)
    theirs = ", ".join(f"{_pct(min(a))}-{_pct(max(a))} through {k}" for k, a in table["yield_point_accuracy_1ns"].items())
    lines += ["", f"## Learning ({tr['step']}, {table['epochs']} epochs, {len(tr['seeds'])} seeds)", "",
              f"Calibrated as the learning-read study's design point (27 C, TT; the \"1\" and the label levels), "
              f"trained through the 0.5 ns equivalent of its {tr['learning']} learning read "
              f"({tr['learning_v_source_V'] * 1e3:.4g} mV), classified through the equivalents of its inference reads "
              f"({at}). The yield point's own networks, trained at 1 ns, learn the same at 0.5 ns (the same read "
              f"noise, the same DC extraction): {theirs} (docs/results/learning_read). Bold: within "
              f"{table['target_points']:g} points of the ideal.", "",
              "| seed | test accuracy (stored weights, no read noise) | "
              + " | ".join(f"classified through the equivalent of {k}" for k in keys) + " |",
              "|---|---|" + "---|" * len(keys)]
    for s in tr["seeds"]:
        cells = []
        for k in keys:
            a = s["inference"][k]["accuracy"]
            cells.append(f"**{_pct(a)}**" if within(a, table["ideal_test_accuracy"], table["target_points"]) else _pct(a))
        lines.append(f"| {s['seed']} | {_pct(s['test_accuracy'])} | " + " | ".join(cells) + " |")
    lines += ["", f"Ideal reference {_pct(table['ideal_test_accuracy'])}; issue 19 asks within "
              f"{table['target_points']:g} points.", "", summary_line(table) + ".", "", "Leaves out:"]
    lines += [f"- {item}" for item in table["leaves_out"]]
    lines += ["", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    return {"stretch.json": json.dumps(table, indent=1, sort_keys=True) + "\n", "stretch.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "stretch.json and .md", stretch, files)


if __name__ == "__main__":
    sys.exit(main())
