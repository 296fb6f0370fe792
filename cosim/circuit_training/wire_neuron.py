"""The dw line's wire at 1 ns, paid for with the neuron's speed (issue 19's 5 pJ target with wire).

At 1 ns the node-levers study's yield point is 4.77 pJ per learning sample without the dw line's wire. With an assumed
1 / 2 fF of wire per cell its followers, scaled with the heavier line, bring it to 5.38 / 5.99 pJ
(docs/results/preamp_gain). The stretch study's stage budgets (docs/results/stretch) show that much of the line's
lateness comes from upstream. The neuron's output is late (its input pole), and the squarer doubles that near
|y| = 1. The neuron's levers cost almost nothing. A neuron gain of 32 (the ideal virtual ground; its r_in sized for
it) halves the input pole again. :data:`NEURON` (twice the tail current, half the loads, twice the pair's width: the
same current density, so the same transfer as the yield point's neuron and the extraction's) halves its output pole.
With that margin, the line's followers can run below the current scaled with the line. This study measures how far:

1. for each wire of :data:`WIRES_F_PER_CELL` the yield point's feedback with the followers scaled with its line (the
   same current density: preamp_gain.follower_values), then down :data:`FOLLOWER_DESCENT` (current and width times
   the factor: the same V_GS, so the same line level), each tuned again (conditions_learning.replica_values) and
   measured at 1 ns behind the fast neuron (node_levers.measure: bench alone and on the line, power, toggles, the
   node's feedback on the gating study's counts, the co-simulated NRMSE on the realistic read). The descent stops at
   the first try that misses (an input's NRMSE over the target, or the block's checks failing on the line). The
   cheapest that meets is chosen (:func:`chosen`);
2. each try's node per learning sample at the learning-read study's design point (learn through 20 mV): its
   feedback, that read side, the co-simulated neuron, the virtual ground's output branch at gain 32;
3. the chosen try of each wire calibrated and extracted as the learning-read study's design point is, trained through
   the 20 mV learning read at its seeds, and classified through its 40 mV and 60 mV inference reads;
4. the calibrated Monte-Carlo of the chosen 1 fF try, committed apart (docs/results/feedback_mc, :data:`MC_VARIANT`;
   its command is :func:`~cosim.circuit_training.preamp_gain.mc_command`'s).

    python -m cosim.circuit_training.wire_neuron --out docs/results/wire_neuron [--mnist DIR]

writes wire_neuron.json and wire_neuron.md (12.5 minutes here alone). It needs MNIST and the committed node-levers, pre-amplifier-gain,
learning-read, input-NRMSE, gating, conditions and front-end floor studies.
"""

from __future__ import annotations

import json
import sys

from cosim.circuit_training.studies import pct as _pct, pj as _pj

#: The neuron's levers: the read's current gain into it (the ideal virtual ground; vg_front_end serves up to 16) and
#: the current neuron at 20 uA, 12.5 kOhm, 4 um (the yield point's is 10 uA, 25 kOhm, 2 um: the same current density,
#: so the same gm/I_D and the same tail current x load; half the output pole with the same loads on it).
NEURON_GAIN = 32.0
NEURON = {"i_bias": 20e-6, "r_load": 12.5e3, "w_in": 4e-6}
#: Wire per cell (F): none and the node-levers study's two assumptions.
WIRES_F_PER_CELL = (0.0, 1e-15, 2e-15)
#: The followers tried on a line, in order: factors on the followers scaled with it (current and width alike).
FOLLOWER_DESCENT = (1.0, 0.8, 0.7, 0.6, 0.5, 0.45, 0.4, 0.35, 0.3)
#: The learning-read study's design point: the learning read (key) the node is counted at and the networks learn
#: through, and the inference reads (V) they are classified through.
LEARNING_KEY = "20 mV"
INFERENCE_V_SOURCES_V = (0.040, 0.060)
#: The committed calibrated Monte-Carlo of the chosen 1 fF try (cosim.paths.FEEDBACK_MC_VARIANTS key).
MC_WIRE_F_PER_CELL = 1e-15
MC_VARIANT = "steering_complementary_levered_yield_wire1ff_replica_gated_calibrated"
LEAVES_OUT = (
    "the dw line's wire is an assumption (a cell pitch at 0.2 fF/um, the node-levers study's), lumped on the line; no "
    "layout",
    "a neuron gain of 32 is beyond what vg_front_end's designed output side serves (16): the virtual ground is ideal, "
    "its class-A output branch counted",
    "nominal devices, 27 C, TT in the tries and the trainings; the calibrated Monte-Carlo of the chosen 1 fF try is "
    "committed apart (its bench has no line: the block's settling check is on the bench alone, as every committed "
    "Monte-Carlo)",
    "the trainings' extraction is DC, on the chosen try's feedback without its line, with the extraction's neuron (the "
    "same transfer as the fast neuron): the line's and the neuron's speed enter the NRMSE, not the learning",
    "everything the node-levers and learning-read studies leave out (the read side is the front-end floor's "
    "one-transistor bound)",
)


def neuron_point() -> dict:
    """The co-simulation's neuron: NEURON_GAIN and NEURON."""
    return {"neuron_gain": NEURON_GAIN, "neuron": dict(NEURON)}


def descent(bench, values: dict, line_F: float, read_side_J: float, neuron_A: float, tag: str) -> list[dict]:
    """``values`` on a line of ``line_F`` with the followers down FOLLOWER_DESCENT, each tuned and measured at 1 ns
    behind the fast neuron, until the first that misses (kept, as the evidence)."""
    from cosim.circuit_training.conditions_learning import replica_values
    from cosim.circuit_training.node_levers import FOLLOWER_PARAMS, measure, meets, node_total
    from cosim.circuit_training.preamp_gain import follower_values

    tries = []
    for factor in FOLLOWER_DESCENT:
        bench.log(f"{tag}: followers x{factor:g} of those scaled with the line ...")
        tuned = replica_values(bench.engine, {**values, **follower_values(bench, line_F, factor, factor)})
        row = measure(bench.engine, tuned, line_F, bench.counts, bench.stream, neuron_point())
        row["node"] = node_total(row, read_side_J, neuron_A)
        ok = meets(row) and row["bench_node_line"]["checks_pass"]
        tries.append({"factor": factor, "followers": {k: tuned[k] for k in FOLLOWER_PARAMS}, "values": tuned,
                      "meets": ok, **row})
        c = row["cosim"]
        bench.log(f"  inputs {c['cosim_i_write_nrmse_input_300']:.3f} / {c['cosim_i_write_nrmse_input_400']:.3f}, "
                  f"node {row['node']['total_J'] * 1e12:.2f} pJ{'' if ok else ' (misses)'}")
        if not ok:
            break
    return tries


def chosen(row: dict) -> dict | None:
    """A wire's cheapest try that meets (the last before the first miss), or None where none does."""
    met = [t for t in row["tries"] if t["meets"]]
    return met[-1] if met else None


def wire_neuron(engine, mnist=None, log=None, epochs: int | None = None) -> dict:
    """Every wire's descent and the chosen tries' trainings: a dict for wire_neuron.json. ``epochs``: fewer than the
    paper's 200 for a quick look (the committed study has the 200)."""
    from cosim.circuit_training import learning_read as lr
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.input_nrmse import NRMSE_TARGET, largest_neuron_current_A
    from cosim.circuit_training.label_calibration import read_at, training_inputs
    from cosim.circuit_training.node_budget import TARGET_J, committed_study
    from cosim.circuit_training.node_levers import calibrated_model, committed_start
    from cosim.circuit_training.read_noise import inference_read
    from cosim.circuit_training.steering_feedback import NODE_CELLS
    from cosim.paths import preamp_gain_path

    log = log or (lambda msg: None)
    levers, learning, bench = committed_start(engine, mnist, log)
    before = committed_study(preamp_gain_path, "pre-amplifier-gain study")
    w_max, ideal = float(levers["w_max"]), float(levers["ideal_test_accuracy"])
    point = levers["yield_point"]
    learn = next(r for r in learning["learning"] if r["key"] == LEARNING_KEY)
    side = learn["read_side"]
    neuron_A = largest_neuron_current_A(bench.stream, NEURON_GAIN)
    wires = []
    for c_wire in WIRES_F_PER_CELL:
        line = point["c_dw_line_F"] + NODE_CELLS * c_wire
        tag = f"{c_wire * 1e15:g} fF of wire per cell"
        wires.append({"wire_F_per_cell": c_wire, "c_dw_line_F": line,
                      "tries": descent(bench, point["values"], line, side["read_side_J"], neuron_A, tag)})
        wires[-1]["chosen"] = None if chosen(wires[-1]) is None else wires[-1]["tries"].index(chosen(wires[-1]))
    training = training_inputs(mnist, epochs)
    base = noisy_read(27.0)
    read, _ = read_at(base, learn["v_source_V"], w_max)
    inference = {lr.v_key(v): inference_read(base, v) for v in INFERENCE_V_SOURCES_V}
    trainings = []
    for w in wires:
        pick = chosen(w)
        if pick is None or not w["wire_F_per_cell"]:
            continue
        log(f"{w['wire_F_per_cell'] * 1e15:g} fF: the chosen try calibrated (its trims as tuned, the \"1\" and the "
            "label levels), extracted ...")
        model = calibrated_model(engine, pick["values"], w_max)[0]
        trainings.append({"wire_F_per_cell": w["wire_F_per_cell"],
                          "seeds": lr.trained_seeds(model, training, read, w_max, inference, log,
                                                    f"the {LEARNING_KEY} learning read")})
    return {"wires": wires, "trainings": trainings, "yield_point_wires": yield_point_wires(before),
            "neuron_gain": NEURON_GAIN, "neuron": dict(NEURON), "largest_neuron_current_A": neuron_A,
            "read_side": side, "learning": LEARNING_KEY, "t_sample_s": levers["t_sample_s"], "target_J": TARGET_J,
            "nrmse_target": NRMSE_TARGET, "ideal_test_accuracy": ideal, "target_points": learning["target_points"],
            "w_max": w_max, "epochs": training[1].epochs, "train_seeds": lr.TRAIN_SEEDS,
            "follower_descent": list(FOLLOWER_DESCENT), "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.wire_neuron --out docs/results/wire_neuron "
                          "--mnist ../shared/data/mnist"}


def yield_point_wires(before: dict) -> list[dict]:
    """The pre-amplifier-gain study's wire rows of its first step (the yield point, its own neuron): each wire's chosen
    try's node per learning sample (J, None where none meets) and co-simulation."""
    first = before["steps"][0]["name"]
    return [{"wire_F_per_cell": r["wire_F_per_cell"],
             "node_J": None if r["chosen"] is None else r["tries"][r["chosen"]]["node_learning"]["total_J"],
             "cosim": None if r["chosen"] is None else r["tries"][r["chosen"]]["cosim"]}
            for r in before["wires"] if r["step"] == first]


def mc_run() -> dict | None:
    """The committed calibrated Monte-Carlo of the chosen 1 fF try (its mc_summary.json's first entry), or None."""
    from cosim.paths import feedback_mc_path

    path = feedback_mc_path("opfree_feedback", MC_VARIANT)
    return None if path is None else json.loads(path.read_text())["montecarlo"][0]


def wire_row(table: dict, wire_F_per_cell: float) -> dict:
    return next(w for w in table["wires"] if w["wire_F_per_cell"] == wire_F_per_cell)


def learned_words(table: dict, training: dict) -> str:
    """A training's seeds through each inference read, with how many are within the target points, in words."""
    from cosim.circuit_training.learning_read import seeds_words, v_key

    reads = {v_key(v): f"through {v_key(v)}" for v in INFERENCE_V_SOURCES_V}
    return seeds_words(training["seeds"], reads, table["ideal_test_accuracy"], table["target_points"])


def _yield_words() -> str:
    from cosim.circuit_training.studies import mc_yield_words

    run = mc_run()
    return "no committed Monte-Carlo" if run is None else mc_yield_words(run)


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README."""
    if table is None:
        return "no committed wire-and-neuron study (python -m cosim.circuit_training.wire_neuron)"
    picks = [chosen(w) for w in table["wires"]]
    wires = " / ".join(f"{w['wire_F_per_cell'] * 1e15:g}" for w in table["wires"])
    nodes = " / ".join("none meets" if c is None else _pj(c["node"]["total_J"]) for c in picks)
    factors = " / ".join("-" if c is None else f"x{c['factor']:g}" for c in picks)
    theirs = " / ".join("none meets" if r["node_J"] is None else _pj(r["node_J"]) for r in table["yield_point_wires"])
    one = next((t for t in table["trainings"] if t["wire_F_per_cell"] == MC_WIRE_F_PER_CELL), None)
    learned = "" if one is None else f"; at 1 fF it learns {learned_words(table, one)}"
    return (f"Behind a faster neuron (gain {table['neuron_gain']:g}, tail {table['neuron']['i_bias'] * 1e6:g} uA; "
            f"docs/results/wire_neuron) the yield point's dw line followers can run below the current scaled with the "
            f"line ({factors}), so its node per learning sample ({table['learning']} read) is {nodes} pJ at {wires} fF "
            f"of wire per cell (target {table['target_J'] * 1e12:g} pJ; with its own neuron {theirs} pJ){learned}; the "
            f"1 fF point's calibrated Monte-Carlo: {_yield_words()}")


def table_markdown(table: dict) -> str:
    pj = 1e12
    lines = ["# The dw line's wire at 1 ns, paid for with the neuron's speed (issue 19's 5 pJ target with wire)", "",
             summary_line(table) + ".", "",
             f"The node-levers study's yield point (docs/results/node_levers) at {table['t_sample_s'] * 1e9:g} ns per "
             f"sample, nominal devices, 27 C, behind the neuron at gain {table['neuron_gain']:g} (the ideal virtual "
             f"ground) with its tail at {table['neuron']['i_bias'] * 1e6:g} uA, loads "
             f"{table['neuron']['r_load'] / 1e3:g} kOhm, pair {table['neuron']['w_in'] * 1e6:g} um (the same current "
             "density as the yield point's neuron). NRMSE co-simulated on the realistic read (noiseless; MNIST inputs "
             "300 and 400, iterations 0-50, the node's line lumped with its wire). On each line the followers go down "
             "from those scaled with it (the same current density) until one misses; the cheapest that meets is "
             "chosen (bold). Node per learning sample: the feedback, the read side at the "
             f"{table['learning']} learning read ({_pj(table['read_side']['read_side_J'])} pJ), the neuron and the "
             "virtual ground's output branch.", "",
             "| wire per cell | followers (x scaled) | i_dw_buf | NRMSE bias / in 300 / in 400 | bench on the line | "
             "feedback | node per learning sample |", "|---|---|---|---|---|---|---|"]
    for w in table["wires"]:
        for i, t in enumerate(w["tries"]):
            c, b = t["cosim"], t["bench_node_line"]
            bold = "**" if i == w["chosen"] else ""
            factor, node = f"{bold}x{t['factor']:g}{bold}", f"{bold}{_pj(t['node']['total_J'])} pJ{bold}"
            lines.append(f"| {w['wire_F_per_cell'] * 1e15:g} fF | {factor} | "
                         f"{t['followers']['i_dw_buf'] * 1e6:.0f} uA | {c['cosim_i_write_nrmse_bias']:.4f} / "
                         f"{c['cosim_i_write_nrmse_input_300']:.4f} / {c['cosim_i_write_nrmse_input_400']:.4f} | "
                         f"{'passes' if b['checks_pass'] else 'fails'} ({b['settling_1pct_fs_s'] * 1e9:.2f} ns) | "
                         f"{t['node_feedback_J'] * pj:.2f} pJ | {node} |")
    lines += ["", "With the yield point's own neuron (gain 16, 10 uA) the pre-amplifier-gain study sized its followers up "
              "from those scaled with the line (docs/results/preamp_gain): "
              + ", ".join(f"{r['wire_F_per_cell'] * 1e15:g} fF {_pj(r['node_J'])} pJ" for r in table["yield_point_wires"]
                          if r["node_J"] is not None) + ".", ""]
    from cosim.circuit_training.learning_read import v_key, within

    keys = [v_key(v) for v in INFERENCE_V_SOURCES_V]
    for tr in table["trainings"]:
        lines += [f"## Learning, {tr['wire_F_per_cell'] * 1e15:g} fF ({table['epochs']} epochs, {len(tr['seeds'])} seeds)",
                  "", f"The chosen try calibrated as the learning-read study's design point (27 C, TT; the \"1\" and the "
                  f"label levels), trained through the {table['learning']} learning read. Bold: within "
                  f"{table['target_points']:g} points of the ideal ({_pct(table['ideal_test_accuracy'])}).", "",
                  "| seed | test accuracy (no read noise) | " + " | ".join(f"through {k}" for k in keys) + " |",
                  "|---|---|" + "---|" * len(keys)]
        for s in tr["seeds"]:
            cells = []
            for k in keys:
                a = s["inference"][k]["accuracy"]
                cells.append(f"**{_pct(a)}**" if within(a, table["ideal_test_accuracy"], table["target_points"])
                             else _pct(a))
            lines.append(f"| {s['seed']} | {_pct(s['test_accuracy'])} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["Leaves out:"] + [f"- {item}" for item in table["leaves_out"]]
    lines += ["", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    return {"wire_neuron.json": json.dumps(table, indent=1, sort_keys=True) + "\n",
            "wire_neuron.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "wire_neuron.json and .md", wire_neuron, files)


if __name__ == "__main__":
    sys.exit(main())
