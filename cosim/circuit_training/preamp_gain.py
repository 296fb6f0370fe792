"""The pre-amplifier's gain: smaller tails in the cells, the dw line's wire, and what it costs in yield (issue 19).

The learning-read study (docs/results/learning_read) puts the yield point at 4.77 pJ per node and learning sample
(learn through 20 mV, classify through 40 mV), but without the dw line's wire. At an assumed 1 / 2 fF of wire per cell
the node-levers study's followers, scaled with the heavier line, add 0.61 / 1.22 pJ. Of the yield point's 3.23 pJ
feedback, the 219 biased cells take 1.63 pJ, and their x-coded tails are the write's full scale over k_steer: the
fraction of a tail that a full-scale dw steers. k_steer follows the line's swing per unit dw, which the dw
pre-amplifier sets (gain about gm r_pre).

Measured by hand (the tuned point's k_steer): with its 60 nm pair the pre-amplifier's gain barely follows r_pre. At its
output common mode (r_pre's drop held by a PMOS bleed), r_pre 10 / 20 / 40 kOhm gives k_steer 0.145 / 0.182 / 0.206.
The short pair's own output resistance is in parallel with r_pre, and that caps the gain. The same pair at 120 nm
(narrower, so that the dw node it loads is not slower) gives k_steer 0.227 at r_pre 10 kOhm and the same output
level, without a bleed. The cells' tails then shrink by about a third. The last step also shrinks the cells' mirrors
and cascodes with their tails (the same current density): measured, not taken (DESIGN_STEP is the one before).

This study measures that, on top of the yield point, at 1 ns per sample (the node-levers study's bench:
:class:`~cosim.circuit_training.node_levers.StepBench`):

1. each step of :data:`STEPS` (the yield point re-measured, then each lever on top of the last), its followers
   scaled with its line as the node-levers study's steps scale them;
2. the yield point and the design (:data:`DESIGN_STEP`) with the wire of :data:`~cosim.circuit_training.node_levers.WIRE_F_PER_CELL`
   (and none): the followers scaled with the heavier line, then up :data:`FOLLOWER_LADDER` (more current, narrower:
   a wider follower loads the pre-amplifier's output) to the first that brings both co-simulated inputs within the
   NRMSE target with the block's checks passing (:func:`sized_for`);
3. each row's node per learning sample at the learning-read study's design point (the read side at its learning read,
   20 mV), and at the node-levers study's 40 mV;
4. the design calibrated and extracted as the learning-read study's design point is, trained through the 20 mV
   learning read at :data:`~cosim.circuit_training.learning_read.TRAIN_SEEDS` seeds, and classified through the
   40 and 60 mV inference reads;
5. the design at each condition of the conditions study, calibrated there: its energy, not its learning
   (:func:`condition_energy`);
6. the calibrated Monte-Carlo runs of the design and of the last step (100 draws, 1 x Pelgrom: committed apart, in
   docs/results/feedback_mc; their commands are :func:`mc_command`'s), beside the node-levers study's two
   (:func:`yield_against_k_steer`).

    python -m cosim.circuit_training.preamp_gain --out docs/results/preamp_gain [--mnist DIR]

writes preamp_gain.json and preamp_gain.md (about 20 minutes here alone; 32 beside a Monte-Carlo run). It needs MNIST and the committed node-levers,
learning-read, conditions, input-NRMSE, gating and front-end floor studies.
"""

from __future__ import annotations

import json
import sys

from cosim.circuit_training.studies import pct as _pct

#: The levers, each on top of the last from the yield point: (name, opfree_feedback overrides).
STEPS = (
    ("the yield point", {}),
    ("+ pre-amplifier pair 1.5 um / 120 nm", {"l_pre": 120e-9, "w_pre": 1.5e-6}),
    ("+ cells' mirrors and cascodes 0.6 um", {"w_st_p": 0.6e-6, "w_st_cas": 0.6e-6}),
)
#: The design: the step the wire rows, the trainings, the conditions and the Monte-Carlo are of. The cells' smaller
#: mirrors on top of it buy NRMSE margin but cost calibrated yield (MIRRORS_MC_VARIANT): measured, not taken.
DESIGN_STEP = 1
#: The steps measured with the wire: the yield point and the design.
WIRED_STEPS = (0, DESIGN_STEP)
#: The followers tried on a line, in order (current, width) as factors of the followers scaled with the line: the same
#: current density first, then more current at less width (a wider follower loads the pre-amplifier's output).
FOLLOWER_LADDER = ((1.0, 1.0), (1.0, 0.8), (1.1, 0.9), (1.1, 0.7), (1.2, 0.8), (1.2, 0.6), (1.3, 0.7), (1.4, 0.6),
                   (1.6, 0.6))
#: The learning-read study's design point: the learning read (its key) the node per learning sample is counted at.
LEARNING_KEY = "20 mV"
#: The inference reads the design's networks are classified through (V): the design point's and the next quieter.
INFERENCE_V_SOURCES_V = (0.040, 0.060)
#: The committed calibrated Monte-Carlo runs (cosim.paths.FEEDBACK_MC_VARIANTS keys): the design's and the last
#: step's (the mirrors shrunk on top of it).
MC_VARIANT = "steering_complementary_preamp_replica_gated_calibrated"
MIRRORS_MC_VARIANT = "steering_complementary_preamp_mirrors_replica_gated_calibrated"
LEAVES_OUT = (
    "the dw line's wire is an assumption (a cell pitch at 0.2 fF/um, the node-levers study's), lumped on the line; no "
    "layout",
    "the trainings' extraction is DC, on the design without wire (the wire changes the followers only: the line's "
    "speed enters the NRMSE, not the learning)",
    "nominal devices in the steps, the wire rows, the conditions and the trainings (the calibrated Monte-Carlo runs "
    "are committed apart); 27 C, TT in the steps, the wire rows and the trainings: at the conditions the energy is "
    "measured, not the learning",
    "everything the node-levers and learning-read studies leave out (the read side is the front-end floor's "
    "one-transistor bound, its gain ideal)",
)


def follower_values(bench, line_F: float, current: float, width: float) -> dict:
    """The followers for a line of ``line_F``: those scaled with the line (node_levers.scaled_followers), their
    current and sinks times ``current``, their width times ``width``."""
    from cosim.circuit_training.node_levers import scaled_followers

    base = scaled_followers(bench.first_followers, line_F, bench.line_first)
    return {"i_dw_buf": base["i_dw_buf"] * current, "w_buf_sink": base["w_buf_sink"] * current,
            "w_buf": base["w_buf"] * width}


def sized_for(bench, step: dict, wire_F_per_cell: float, tag: str) -> dict:
    """``step`` on its line with ``wire_F_per_cell`` of wire per cell: the first followers of FOLLOWER_LADDER that
    meet (both inputs within the NRMSE target, the block's checks passing), each tuned again (the followers' V_GS
    moves the line's level); every try is kept. The row of the first (the step's own followers at no wire) is the
    step's own measurement."""
    from cosim.circuit_training.conditions_learning import replica_values
    from cosim.circuit_training.node_levers import FOLLOWER_PARAMS, meets
    from cosim.circuit_training.steering_feedback import NODE_CELLS

    line = step["c_dw_line_F"] + NODE_CELLS * wire_F_per_cell
    tries = []
    for current, width in FOLLOWER_LADDER:
        if not wire_F_per_cell and (current, width) == (1.0, 1.0):
            values, row = step["values"], {k: step[k] for k in ("bench", "bench_node_line", "power", "e_toggle_J",
                                                                  "node_feedback_J", "cosim", "node", "lookahead")}
        else:
            bench.log(f"{tag}: followers x{current:g} current, x{width:g} width ...")
            values = replica_values(bench.engine, {**step["values"], **follower_values(bench, line, current, width)})
            row = bench.measured(values, line)
        ok = meets(row) and row["bench_node_line"]["checks_pass"]
        tries.append({"current": current, "width": width, "followers": {k: values[k] for k in FOLLOWER_PARAMS},
                      "values": values, "meets": ok, **row})
        c = row["cosim"]
        bench.log(f"  inputs {c['cosim_i_write_nrmse_input_300']:.3f} / {c['cosim_i_write_nrmse_input_400']:.3f}, "
                  f"feedback {row['node_feedback_J'] * 1e12:.3f} pJ{'' if ok else ' (misses)'}")
        if ok:
            break
    chosen = next((t for t in tries if t["meets"]), None)
    return {"step": step["name"], "wire_F_per_cell": wire_F_per_cell, "c_dw_line_F": line, "tries": tries,
            "chosen": None if chosen is None else tries.index(chosen)}


def node_at(row: dict, read_side_J: float) -> dict:
    """A row's node per learning sample (J) with the read side at ``read_side_J``: its feedback, that read side, its
    neuron and the virtual ground's output branch."""
    terms = {**row["node"]["terms"], "read_side_J": float(read_side_J)}
    return {"terms": terms, "total_J": float(sum(terms.values()))}


def learning_row(learning: dict) -> dict:
    """The learning-read study's row of its design point's learning read (LEARNING_KEY): its V_source, read side."""
    return next(r for r in learning["learning"] if r["key"] == LEARNING_KEY)


def mc_command(values: dict) -> str:
    """The calibrated Monte-Carlo's command for ``values`` (as the node-levers study's runs: 3 inputs, each instance
    calibrated, 100 draws at 1 x Pelgrom, seed 1, the block's checks as the yield)."""
    from circuits.params import spice_number
    from cosim.circuit_training.studies import MC_N_INPUTS, MC_SAMPLES, MC_SEED, block_checks

    sets = " ".join(f"--set {k}={v!r}" if isinstance(v, float) else f"--set {k}={v}"
                    for k, v in {"n_inputs": MC_N_INPUTS, "tb_calibrate": 1, **values}.items())
    yields = " ".join(f"--yield '{m}<={spice_number(lim['max'])}'" for m, lim in block_checks().items())
    return (f"dwcosim sweep --block opfree_feedback {sets} --mc {MC_SAMPLES} --mc-seed {MC_SEED} {yields} --workers 2 "
            "--no-plots --out DIR")


def mc_run(variant: str = MC_VARIANT) -> dict | None:
    """A committed calibrated Monte-Carlo run (default the design's; its mc_summary.json's first "montecarlo" entry),
    or None."""
    from cosim.paths import feedback_mc_path

    path = feedback_mc_path("opfree_feedback", variant)
    return None if path is None else json.loads(path.read_text())["montecarlo"][0]


def condition_energy(engine, values: dict, w_max: float, counts: dict, v_learning_V: float, log,
                     conditions: tuple | None = None) -> list[dict]:
    """The node per learning sample of ``values`` at each condition of the conditions study (or of ``conditions``:
    (temperature C, corner) pairs), as the learning-read
    study counts it there: calibrated at the condition (CONDITION_TRIMS, then the "1" and the label levels), the
    calibrated feedback's power and toggles simulated there (learning_read.feedback_at), the read side at the
    learning read there; the yield point's neuron and virtual-ground terms. Not trained there."""
    from circuits.errors import InputError, ParameterError
    from cosim.circuit_training.conditions_learning import CONDITIONS, noisy_read
    from cosim.circuit_training.label_calibration import read_at
    from cosim.circuit_training.learning_read import CONDITION_TRIMS, feedback_at
    from cosim.circuit_training.node_levers import powered_up

    rows = []
    for temp_C, corner in conditions or CONDITIONS:
        log(f"{temp_C:g} C, {corner}: calibrated ({CONDITION_TRIMS}, the \"1\" and the label levels), its power ...")
        row = {"temp_C": temp_C, "corner": corner}
        try:
            spec, _ = powered_up(engine, values, w_max, temp_C, corner, CONDITION_TRIMS)
        except (InputError, ParameterError) as exc:
            rows.append({**row, "refused": str(exc)})
            continue
        calibrated = dict(spec.feedback_overrides)
        row["k_steer"] = float(calibrated["k_steer"])
        row["feedback_J"] = feedback_at(engine, calibrated, temp_C, corner, counts)
        row["read_side_J"] = read_at(noisy_read(temp_C), v_learning_V, w_max)[1]["read_side_J"]
        rows.append(row)
    return rows


def steps_measured(bench, levers: dict) -> list[dict]:
    """Every step of STEPS on the bench, from the node-levers study's committed yield point."""
    point = levers["yield_point"]
    steps = []
    for i, (name, overrides) in enumerate(STEPS, 1):
        before = steps[-1] if steps else point
        steps.append(bench.take(before["values"], before["c_line_per_cell_F"], name, overrides, f"[{i}/{len(STEPS)}]"))
    return steps


def preamp_gain(engine, mnist=None, log=None, epochs: int | None = None) -> dict:
    """The steps, the wire rows, the trainings and the Monte-Carlo: a dict for preamp_gain.json. ``epochs``: fewer
    than the paper's 200 for a quick look (the committed study has the 200)."""
    from cosim.circuit_training import learning_read as lr
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.input_nrmse import NRMSE_TARGET
    from cosim.circuit_training.label_calibration import read_at, training_inputs
    from cosim.circuit_training.node_budget import TARGET_J
    from cosim.circuit_training.node_levers import WIRE_F_PER_CELL, calibrated_model, committed_start
    from cosim.circuit_training.read_noise import inference_read

    log = log or (lambda msg: None)
    levers, learning, bench = committed_start(engine, mnist, log)
    w_max, ideal = float(levers["w_max"]), float(levers["ideal_test_accuracy"])
    learn = learning_row(learning)
    side = learn["read_side"]
    steps = steps_measured(bench, levers)
    wires = []
    for i in WIRED_STEPS:
        for c_wire in (0.0, *WIRE_F_PER_CELL):
            tag = f"{steps[i]['name']}, {c_wire * 1e15:g} fF of wire per cell"
            log(f"{tag} ...")
            row = sized_for(bench, steps[i], c_wire, tag)
            for t in row["tries"]:
                t["node_learning"] = node_at(t, side["read_side_J"])
            wires.append(row)
    last = steps[DESIGN_STEP]
    training = training_inputs(mnist, epochs)
    log(f"{last['name']}: calibrated at 27 C, TT (its trims as tuned, the \"1\" and the label levels), extracted ...")
    model = calibrated_model(engine, last["values"], w_max)[0]
    base = noisy_read(27.0)
    read, read_side = read_at(base, learn["v_source_V"], w_max)
    inference = {lr.v_key(v): inference_read(base, v) for v in INFERENCE_V_SOURCES_V}
    seeds = lr.trained_seeds(model, training, read, w_max, inference, log, f"the {LEARNING_KEY} learning read")
    conditions = condition_energy(engine, last["values"], w_max, bench.counts, learn["v_source_V"], log)
    for row in conditions:
        if "refused" not in row:
            row["node"] = lr.learning_J(levers, row["read_side_J"], row["feedback_J"])
    beside = [{"temp_C": r["temp_C"], "corner": r["corner"], "k_steer": r.get("k_steer"),
               "node_J": r["node"]["total_J"] if "node" in r else None} for r in learning["conditions"]]
    return {"steps": steps, "wires": wires, "conditions": conditions, "yield_point_conditions": beside,
            "training": {"step": last["name"], "learning": LEARNING_KEY, "read_side": read_side, "seeds": seeds},
            "learning_read_side": side, "read_side": bench.read, "t_sample_s": levers["t_sample_s"],
            "target_J": TARGET_J, "nrmse_target": NRMSE_TARGET, "ideal_test_accuracy": ideal,
            "target_points": learning["target_points"], "w_max": w_max, "epochs": training[1].epochs,
            "train_seeds": lr.TRAIN_SEEDS, "inference_draws": lr.INFERENCE_DRAWS,
            "design_step": DESIGN_STEP, "follower_ladder": [list(f) for f in FOLLOWER_LADDER],
            "mc_commands": {"design": mc_command(last["values"]), "mirrors": mc_command(steps[-1]["values"])},
            "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.preamp_gain --out docs/results/preamp_gain "
                          "--mnist ../shared/data/mnist"}


def chosen(row: dict) -> dict | None:
    """A wire row's chosen try, or None where no follower of the ladder meets."""
    return None if row["chosen"] is None else row["tries"][row["chosen"]]


def wire_row(table: dict, step: str, wire_F_per_cell: float) -> dict:
    return next(w for w in table["wires"] if w["step"] == step and w["wire_F_per_cell"] == wire_F_per_cell)


def _nrmse(row: dict) -> str:
    c = row["cosim"]
    return f"{c['cosim_i_write_nrmse_input_300']:.3f} / {c['cosim_i_write_nrmse_input_400']:.3f}"


def _bold_pj(total_J: float, target_pJ: float) -> str:
    text = f"{total_J * 1e12:.2f}"
    return f"**{text}**" if total_J * 1e12 <= target_pJ else text


def _yield_words() -> str:
    run = mc_run()
    return "no committed Monte-Carlo" if run is None else f"calibrated yield {100 * run['yield']['overall']:.0f} %"


def _node_words(table: dict, step: str) -> str:
    pj = 1e12
    parts = []
    for w in (w for w in table["wires"] if w["step"] == step):
        c = chosen(w)
        figure = "no follower on the ladder meets" if c is None else f"{c['node_learning']['total_J'] * pj:.2f} pJ"
        parts.append(f"{figure} at {w['wire_F_per_cell'] * 1e15:g} fF")
    return ", ".join(parts)


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README."""
    if table is None:
        return "no committed pre-amplifier-gain study (python -m cosim.circuit_training.preamp_gain)"
    from cosim.circuit_training.node_levers import YIELD_TARGET
    from cosim.circuit_training.node_levers import mc_run as levers_mc_run

    first, design = table["steps"][0], table["steps"][table["design_step"]]
    accs = [s["inference"]["40 mV"]["accuracy"] for s in table["training"]["seeds"]]
    at = [r["node"]["total_J"] * 1e12 for r in table["conditions"] if "node" in r]
    theirs = [r["node_J"] * 1e12 for r in table["yield_point_conditions"] if r["node_J"] is not None]
    point_run = levers_mc_run("yield point")
    point_yield = "-" if point_run is None else f"{100 * point_run['yield']['overall']:.0f} %"
    return (f"A 120 nm dw pre-amplifier pair (docs/results/preamp_gain) raises k_steer from "
            f"{first['values']['k_steer']:.3f} to {design['values']['k_steer']:.3f}: per learning sample (learning "
            f"read {table['training']['learning']}) the node is {_node_words(table, design['name'])} of wire per cell "
            f"(the yield point {_node_words(table, first['name'])}; target {table['target_J'] * 1e12:g} pJ; the "
            f"followers sized on each line for NRMSE {table['nrmse_target']:g}) and {min(at):.2f}-{max(at):.2f} pJ as "
            f"calibrated at the conditions (the yield point {min(theirs):.2f}-{max(theirs):.2f}); learned through "
            f"{table['training']['learning']} and classified through 40 mV it gives {_pct(min(accs))}-"
            f"{_pct(max(accs))} over {len(accs)} seeds (ideal {_pct(table['ideal_test_accuracy'])}), but at a "
            f"{_yield_words()} (the yield point's {point_yield}; issue 19 asks {100 * YIELD_TARGET:.0f} %), so it is "
            "not a design point")


def yield_against_k_steer(table: dict) -> list[tuple[str, str, float, float | None]]:
    """(point, how its k_steer is set, k_steer, calibrated yield or None) for the node-levers study's yield point and
    last step (committed) and this study's design and last step, in order of k_steer."""
    from cosim.circuit_training import node_levers as nl
    from cosim.circuit_training.node_budget import committed_study
    from cosim.paths import node_levers_path

    levers = committed_study(node_levers_path, "node-levers study")

    def overall(run):
        return None if run is None else run["yield"]["overall"]

    rows = [(f"node levers: {levers['yield_point']['name']}", "dw cell loads 12 kOhm",
             levers["yield_point"]["values"]["k_steer"], overall(nl.mc_run("yield point"))),
            (f"node levers: {levers['steps'][-1]['name']}", "dw cell loads 16 kOhm",
             levers["steps"][-1]["values"]["k_steer"], overall(nl.mc_run("last step"))),
            (table["steps"][table["design_step"]]["name"], "pre-amplifier pair 120 nm",
             table["steps"][table["design_step"]]["values"]["k_steer"], overall(mc_run(MC_VARIANT))),
            (table["steps"][-1]["name"], "pre-amplifier pair 120 nm, mirrors 0.6 um",
             table["steps"][-1]["values"]["k_steer"], overall(mc_run(MIRRORS_MC_VARIANT)))]
    return sorted(rows, key=lambda r: r[2])


def table_markdown(table: dict) -> str:
    from cosim.circuit_training.learning_read import within
    from cosim.circuit_training.node_levers import meets

    pj, target = 1e12, table["target_J"] * 1e12
    side = table["learning_read_side"]
    lines = ["# The pre-amplifier's gain: smaller cell tails, and the dw line's wire (issue 19's 5 pJ target)", "",
             summary_line(table) + ".", "",
             f"At {table['t_sample_s'] * 1e9:g} ns per sample, nominal devices, 27 C; the node-levers study's bench "
             "(docs/results/node_levers). NRMSE: co-simulated on its realistic read (noiseless; MNIST inputs 300 and "
             f"400, iterations 0-50, the node's line lumped). Bold: both inputs within {table['nrmse_target']:g}. "
             "Feedback: the gating study's golden counts at the step's look-ahead. Node per learning sample: the "
             f"feedback, the read side at the learning-read study's design-point learning read ({LEARNING_KEY}, "
             f"sigma_z {side['sigma_z_at_zero_weights']:.1f}: {side['read_side_J'] * pj:.2f} pJ, the front-end "
             "floor's one-transistor bound), the neuron and the virtual ground's output branch; beside it the same "
             f"at the node-levers study's {1e3 * table['read_side']['v_source_V']:g} mV read "
             f"({table['read_side']['read_side_J'] * pj:.2f} pJ).", "",
             "## The steps (no wire)", "",
             "Each on top of the last; the followers scaled with the step's line as the node-levers study's steps "
             "scale them.", "",
             "| step | k_steer | line per cell | followers | DC error bias / inputs (% FS) | 1 % settling, node's "
             "line (ns) | checks | shared part | a biased cell | inputs' NRMSE 300 / 400 | feedback pJ | node pJ at "
             f"{LEARNING_KEY} | node pJ at {1e3 * table['read_side']['v_source_V']:g} mV |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in table["steps"]:
        b = s["bench_node_line"]
        nrmse = _nrmse(s)
        lines.append(
            f"| {s['name']} | {s['values']['k_steer']:.4f} | {s['c_line_per_cell_F'] * 1e15:.2f} fF | "
            f"{s['values']['i_dw_buf'] * 1e3:.3f} mA | {b['bias_max_error_pct_fs']:.2f} / "
            f"{b['inputs_max_error_pct_fs']:.2f} | {b['settling_1pct_fs_s'] * 1e9:.2f} | "
            f"{'pass' if b['checks_pass'] else 'fail'} | {s['power']['shared_W'] * 1e3:.3f} mW | "
            f"{s['power']['cell_biased_W'] * 1e6:.2f} uW | {f'**{nrmse}**' if meets(s) else nrmse} | "
            f"{s['node_feedback_J'] * pj:.2f} | {node_at(s, side['read_side_J'])['total_J'] * pj:.2f} | "
            f"{s['node']['total_J'] * pj:.2f} |")
    lines += ["", "## The wire", "",
              "The yield point and the design with an assumed wire per cell on each dw line (the node-levers "
              "study's: a 5 or 10 um cell pitch at 0.2 fF/um). On each line the followers are scaled with it, then "
              "go up the ladder (current x, width x) until both inputs are within the NRMSE target and the checks "
              "pass; every try is listed. Bold node: within the target.", "",
              "| step | wire per cell | line | followers (current x, width x) | followers' current | 1 % settling "
              "(ns) | inputs' NRMSE 300 / 400 | feedback pJ | node pJ per learning sample | x target |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for w in table["wires"]:
        for i, t in enumerate(w["tries"]):
            node = t["node_learning"]["total_J"] * pj
            mark = " (chosen)" if i == w["chosen"] else ("" if t["meets"] else " (misses)")
            ok = t["meets"] and node <= target
            lines.append(
                f"| {w['step']} | {w['wire_F_per_cell'] * 1e15:g} fF | {w['c_dw_line_F'] * 1e12:.2f} pF | "
                f"x{t['current']:g}, x{t['width']:g}{mark} | {t['followers']['i_dw_buf'] * 1e3:.3f} mA | "
                f"{t['bench_node_line']['settling_1pct_fs_s'] * 1e9:.2f} | {_nrmse(t)} | "
                f"{t['node_feedback_J'] * pj:.2f} | {f'**{node:.2f}**' if ok else f'{node:.2f}'} | "
                f"{node / target:.2f} |")
    tr = table["training"]
    lines += ["", "## Learning", "",
              f"{tr['step']}, calibrated at 27 C, TT as the learning-read study's design point is (its trims as "
              f"tuned, then the \"1\" and the label levels), extracted (DC), trained ({table['epochs']} epochs, the "
              f"paper setup) through the {tr['learning']} learning read (sigma_z "
              f"{tr['read_side']['sigma_z_at_zero_weights']:.1f}) at {table['train_seeds']} seeds, and its test "
              f"images classified through each inference read ({table['inference_draws']} draws, their mean); ideal "
              f"{_pct(table['ideal_test_accuracy'])}. Bold: within {table['target_points']:g} points.", "",
              "| seed | without noise (best) | through its own read | "
              + " | ".join(f"through {k}" for k in tr["seeds"][0]["inference"]) + " |",
              "|---|---|---|" + "---|" * len(tr["seeds"][0]["inference"])]
    for s in tr["seeds"]:
        def cell(a, spread=None):
            text = _pct(a) + ("" if spread is None else f" +- {100 * spread:.2f}")
            return f"**{text}**" if within(a, table["ideal_test_accuracy"], table["target_points"]) else text
        lines.append(f"| {s['seed']} | {cell(s['test_accuracy'])} ({_pct(s['best_test_accuracy'])}) | "
                     f"{cell(s['test_accuracy_noisy_read'])} | "
                     + " | ".join(cell(r["accuracy"], r["spread"]) for r in s["inference"].values()) + " |")
    lines += ["", "## At the conditions (energy only)", "",
              f"{tr['step']} calibrated at each condition of the conditions study as the learning-read study's "
              "conditions are (gains and offsets there, then the \"1\" and the label levels): k_steer as the gain "
              "calibration solves it (the cells' tails go as its inverse), the calibrated feedback's power and toggles "
              f"simulated there, the read side at the {LEARNING_KEY} learning read there, no wire. Not trained at "
              "the conditions. Beside it the learning-read study's yield point, counted alike. Bold: within the "
              "target.", "",
              "| condition | k_steer | node per learning sample pJ | the yield point's k_steer | the yield point's node "
              "pJ |", "|---|---|---|---|---|"]
    for row in table["conditions"]:
        other = next(r for r in table["yield_point_conditions"]
                     if (r["temp_C"], r["corner"]) == (row["temp_C"], row["corner"]))
        theirs = ("refused" if other["node_J"] is None
                  else f"{other['k_steer']:.4f} | {_bold_pj(other['node_J'], target)}")
        mine = ("refused: " + row["refused"] + " | -" if "refused" in row
                else f"{row['k_steer']:.4f} | {_bold_pj(row['node']['total_J'], target)}")
        lines.append(f"| {row['temp_C']:g} C, {row['corner']} | {mine} | {theirs} |")
    lines += ["", "## Calibrated Monte-Carlo", "",
              "100 draws at 1 x Pelgrom (`--mc-seed 1`), n_inputs 3, ideal trims, each instance calibrated first, the "
              "block's checks (issue 19 asks for 90 %; docs/results/feedback_mc/, each run's command in its "
              "mc_summary.json):", ""]
    for variant, step in ((MC_VARIANT, tr["step"]), (MIRRORS_MC_VARIANT, table["steps"][-1]["name"])):
        run = mc_run(variant)
        if run is None:
            lines.append(f"- {step}: not committed (variant {variant}).")
            continue
        m = run["metrics"]
        lines.append(f"- {step}: yield **{100 * run['yield']['overall']:.0f} %**; the inputs' largest error median "
                     f"{m['inputs_max_error_pct_fs']['p50']:.2f} / max {m['inputs_max_error_pct_fs']['max']:.2f} % FS, "
                     f"the bias write's {m['bias_max_error_pct_fs']['p50']:.2f} / "
                     f"{m['bias_max_error_pct_fs']['max']:.2f} % FS, 1 % settling at most "
                     f"{m['settling_1pct_fs_s']['max'] * 1e9:.2f} ns.")
    lines += ["", "Beside them the node-levers study's two runs (its yield point and its last step, which differ in the dw "
              "cell's loads only). However k_steer is raised, the yield falls with it:", "",
              "| point | how k_steer is set | k_steer | calibrated yield |", "|---|---|---|---|"]
    for point, how, k, y in yield_against_k_steer(table):
        lines.append(f"| {point} | {how} | {k:.4f} | {'-' if y is None else f'{100 * y:.0f} %'} |")
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "",
              f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"preamp_gain.json": to_json(table) + "\n", "preamp_gain.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "preamp_gain.json and .md", preamp_gain, files)


if __name__ == "__main__":
    sys.exit(main())
