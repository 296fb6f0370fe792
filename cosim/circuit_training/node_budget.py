"""Every energy term of one output node and sample, at the operating points issue 19 asks about (its 5 pJ target).

Composed from the committed studies, none rerun here, each term with its source:

- ``feedback``: the op-amp-free feedback for the whole node (784 input stages and the shared parts at the largest
  fan-out within the block's checks), from the energy-levers study (co-simulated at 1 ns and at its 0.5 ns
  stretch), with that point's own bias-write NRMSE on the ideal read path;
- ``read``: what the cells take, and ``front_end``: the front end's supplies, either bounded by one transistor
  (the front-end floor) or vg_front_end as designed (its 2.76 mW for the sample);
- ``row_switches``: row gating's switches at 10 % R_on, where a point gates (the row-switch study);
- ``neuron``: the current neuron's supplies, co-simulated (the front-end floor's checks).

Operating points (:data:`POINTS`): the realistic read within i_write NRMSE 0.10 (the front-end floor's optimum,
gated) at 1 ns and 0.5 ns; the cheapest read the loop learned through with the designed front end (the gated
read-noise table); the same learning noise with a one-transistor front end and no gating (the front-end floor's
"to learn" rows, current summation on all rows).

    python -m cosim.circuit_training.node_budget --out docs/results/node_budget

writes node_budget.json and node_budget.md.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from circuits.hardware import CROSSBAR_ROWS

from circuits.blocks.vg_front_end import SUPPLY_POWER_W
from circuits.errors import InputError

TERMS = ("neuron", "front_end", "read", "row_switches", "feedback")
#: The 200-epoch training at the cheapest learning point's read (train.json of the command beside it, committed).
LEARNING_TRAIN_JSON = "learning_point_train.json"
LEARNING_TRAIN_COMMAND = ("dwcosim train --hardware circuits --neuron current_opfree --read-noise --front-end "
                          "ideal_virtual_ground --front-end-noise 0.6927n --v-source 0.06292 --t-sample 0.5n --no-table "
                          "--mnist ../shared/data/mnist --out OUT; cp OUT/train.json docs/results/node_budget/"
                          + LEARNING_TRAIN_JSON)
#: Issue 19's target per output node and sample (J).
TARGET_J = 5e-12
LEAVES_OUT = (
    "the write energy itself (eq. 15, below 1 fJ per node and sample)",
    "the label and input drivers, clocking and control, wires, row drivers' own losses",
    "mismatch and its trims' own power (nominal devices, 27 C)",
    "each study's own omissions, written with it (docs/results/*)",
)


def committed_study(path_fn, what: str) -> dict:
    """A committed study's JSON (``path_fn()``, a cosim.paths function), refused naming ``what`` where it is missing."""
    path = path_fn()
    if path is None:
        raise InputError(f"needs the committed {what}", what.replace(" ", "_"))
    return json.loads(path.read_text())


def feedback_term(levers: dict, t_sample_s: float) -> dict:
    """The feedback for the whole node at ``t_sample_s`` (J): as designed (the path every NRMSE and accuracy result
    here was measured with; static power, so its energy goes as T), and the cheapest point of the energy-levers
    study whose own bias write still meets 0.10 at that T on the ideal read path, if one does (not measured with
    these reads)."""
    from cosim.circuit_training.energy_levers import STRETCH_T_SAMPLE_S

    designed = levers["rows"][0]
    prefix = "stretch_" if t_sample_s == STRETCH_T_SAMPLE_S else ""
    if not prefix and t_sample_s != levers["t_sample_s"]:
        raise InputError(f"the energy-levers study has no point at {t_sample_s:g} s", "t_sample_s")
    within = [r for r in levers["fanout"]["rows"] if r["checks_pass"] and r[f"{prefix}cosim_i_write_nrmse_bias"] <= 0.10]
    best = min(within, key=lambda r: r[f"{prefix}energy_per_node_sample_J"], default=None)
    return {"as_designed_J": designed["energy_per_node_sample_J"] * t_sample_s / levers["t_sample_s"],
            "levers_J": None if best is None else best[f"{prefix}energy_per_node_sample_J"],
            "levers_point": None if best is None else (f"fan-out {best['cells_per_dw']}, {levers['rows'][-1]['design']}, "
                                                       f"bias NRMSE {best[f'{prefix}cosim_i_write_nrmse_bias']:.3f}"),
            "source": "docs/results/energy_levers (as designed; static power, so x T / "
                      f"{levers['t_sample_s'] * 1e9:g} ns)"}


def write_stage_floor_J(t_sample_s: float, v_span_V: float, n_inputs: int = CROSSBAR_ROWS - 1) -> float:
    """The least a node's input writes can draw (J per sample): each of ``n_inputs`` class-A stages biased at the
    full-scale write current for the sample, i_fs = |di/dC dC/dw| dw_max (eqs 13-14, dw_max = eta lambda/2 x 2 x 1,
    at the golden w_max, 0.5 ns pulses), across the supplies."""
    from circuits.hardware import block_write_scale_A
    from cosim.training.reference import TrainConfig

    cfg = TrainConfig()
    dw_max = cfg.eta * cfg.lam / 2 * 2.0  # |Y - y| <= 2, 1 - y^2 <= 1
    return n_inputs * abs(block_write_scale_A("0.5ns")) * dw_max * v_span_V * t_sample_s


def steering_term(steering: dict | None, t_sample_s: float, label: str = "steering cells") -> dict | None:
    """The feedback with steering input cells for the whole node at ``t_sample_s`` (J, the golden stream's mean
    sum_m x_m), from the steering-cells study's point at that T (or the standby-gating study's, which has the same
    shape), with its co-simulated input NRMSE; None without one."""
    point = next((p for p in (steering or {}).get("points", ()) if p["t_sample_s"] == t_sample_s), None)
    if point is None:
        return None
    # the gating study's point with the followers' bias diode scaled too, where it has one
    name = point.get("name", f"standby {point['i_standby_A'] * 1e6:g} uA")
    if "with_bias_ratio" in point:
        name += f", the followers' bias diode at 1/{point['with_bias_ratio']['buf_bias_ratio']:g}"
        point = point["with_bias_ratio"]
    cosim = point.get("cosim", {}).get(f"{t_sample_s * 1e9:g}ns")
    nrmse = ("" if cosim is None else ", co-simulated input NRMSE " + " / ".join(
        f"{cosim[k]:.3f}" for k in sorted(cosim) if k.startswith("cosim_i_write_nrmse_input_")))
    return {"energy_J": point["node_energy_J"]["golden"]["mean"], "point": f"{label}, {name}{nrmse}"}


def learning_point_training() -> dict | None:
    """The committed training at the cheapest learning point's read (its train.json), or None."""
    from cosim.paths import committed_path

    path = committed_path("docs", "results", "node_budget", LEARNING_TRAIN_JSON)
    return json.loads(path.read_text()) if path else None


def training_words(train: dict | None, v_source_V: float, e_n: float, t_sample_s: float) -> str:
    """The evidence of a learning point: the committed training at its read, if one matches it (V_source, e_n and
    T within 0.1 %: the command gives them to 4 digits), else that it was not trained."""
    if train is not None:
        rn, hw = train["hardware"]["read_noise"], train["hardware"]
        if (abs(rn["v_source_V"] / v_source_V - 1) < 1e-3 and abs(rn["front_end_e_n_V_per_rtHz"] / e_n - 1) < 1e-3
                and rn["t_sample_s"] == t_sample_s and not rn["row_gating"]):
            return (f"trained at this read ({LEARNING_TRAIN_JSON}: sigma_z {rn['sigma_z_at_zero_weights']:.3g} "
                    f"at zero weights): {100 * train['test_accuracy'][-1]:.2f} % test after "
                    f"{len(train['test_accuracy'])} epochs, {100 * rn['test_accuracy_noisy_read']:.2f} % read once "
                    f"through the noise, against the ideal {100 * hw['ideal_test_accuracy'][-1]:.2f} %")
    return ("the sigma_z of the noisiest cell the loop learned through (the read-noise table); not trained at this "
            "point")


def node_budget() -> dict:
    """The table, as a dict for JSON."""
    from cosim.circuit_training import front_end_floor as ff
    from cosim.circuit_training.read_floor import cheapest_learning_read
    from cosim.paths import (complementary_tails_path, energy_levers_path, front_end_floor_path,
                             gated_read_noise_table_path, input_nrmse_path, read_floor_path, row_switches_path,
                             standby_gating_path, steering_feedback_path)

    floor_fe = committed_study(front_end_floor_path, "front-end floor")
    levers = committed_study(energy_levers_path, "energy levers")
    switches = committed_study(row_switches_path, "row switches")
    path = steering_feedback_path()
    steering = json.loads(path.read_text()) if path else None
    path = standby_gating_path()
    gating = json.loads(path.read_text()) if path else None
    path = complementary_tails_path()
    complementary = json.loads(path.read_text()) if path else None
    path = input_nrmse_path()
    fast = json.loads(path.read_text())["steps"][-1] if path else None
    floor = committed_study(read_floor_path, "read floor")
    gated = committed_study(lambda: gated_read_noise_table_path("current_opfree"), "gated read-noise table")
    switch_rows = switches["data"].get("train", switches["data"]["golden"])["rows"]
    switch = min(switch_rows, key=lambda r: r["energy_per_node_sample_J"])
    # the neuron's supplies are static: its co-simulated energy per second of sample, from the checks
    neuron_W = float(np.mean([c["neuron_energy_J"] / c["t_sample_s"] for c in floor_fe["checks"]]))
    switch_term = {"energy_J": switch["energy_per_node_sample_J"],
                   "source": f"docs/results/row_switches (R_on {100 * switch['r_on_fraction']:g} % of the largest cell)"}
    points = []
    for t in ff.T_SAMPLES_S:
        best = ff.headline(floor_fe, t)
        check = ff.check_for(floor_fe, ff.REALISTIC, t)
        points.append({"point": "i_write NRMSE <= 0.10, realistic read", "t_sample_s": t,
                       "evidence": f"co-simulated at the bound's optimum: {check['i_write_nrmse_mean']:.4f} +- "
                                   f"{check['i_write_nrmse_std']:.4f} ({check['seeds']} seeds, gated, neuron gain "
                                   f"{check['neuron_gain']:g}, V_source {best['v_source_V']:.3g} V)",
                       "terms": {"read": {"energy_J": best["e_read_J"], "source": "docs/results/front_end_floor"},
                                 "front_end": {"energy_J": best["e_front_end_J"],
                                               "source": "docs/results/front_end_floor (one transistor: a bound, "
                                                         f"e_n {best['e_n_V_per_rtHz'] * 1e9:.3g} nV/rtHz)"},
                                 "row_switches": switch_term}, "t": t})
    cheap, read_J = cheapest_learning_read(floor, gated)
    t_cheap = cheap["t_sample_s"]
    points.append({"point": "learns within 3 points, designed front end (the cheapest gated cell)", "t_sample_s": t_cheap,
                   "evidence": f"{100 * cheap['test_accuracy_noisy_read']:.2f} % test read once through the noise after "
                               f"200 epochs (the gated read-noise table, {cheap['front_end']} at {cheap['v_source_V']:g} V)",
                   "terms": {"read": {"energy_J": read_J, "source": "docs/results/read_floor x the gated table's cell"},
                             "front_end": {"energy_J": SUPPLY_POWER_W * t_cheap,
                                           "source": "vg_front_end's 2.76 mW for the sample"},
                             "row_switches": switch_term}, "t": t_cheap})
    train = learning_point_training()
    for t in ff.T_SAMPLES_S:
        (ungated,), (learn,) = (ff.golden_rows(floor_fe["rows"], t, "to learn", architecture=a)
                                for a in ("current_sum", "current_sum_gated"))
        points.append({"point": f"learning noise (sigma_z {ungated['sigma_z']:.3g}), one-transistor front end, no gating",
                       "t_sample_s": t,
                       "evidence": training_words(train, ungated["v_source_V"], ungated["e_n_V_per_rtHz"], t)
                                   + f"; with gating the read alone would be {learn['e_min_J'] * 1e12:.3g} pJ, but its "
                                   "switches cost more",
                       "terms": {"read": {"energy_J": ungated["e_read_J"], "source": "docs/results/front_end_floor"},
                                 "front_end": {"energy_J": ungated["e_front_end_J"],
                                               "source": "docs/results/front_end_floor (one transistor: a bound)"}},
                       "t": t})
    for p in points:
        t = p.pop("t")
        fb = feedback_term(levers, t)
        p["terms"]["feedback"] = {"energy_J": fb["as_designed_J"], "source": fb["source"]}
        p["terms"]["neuron"] = {"energy_J": neuron_W * t,
                                "source": f"co-simulated, {neuron_W * 1e6:.3g} uW (docs/results/front_end_floor checks)"}
        p["terms"] = {k: p["terms"][k] for k in TERMS if k in p["terms"]}
        p["total_J"] = sum(term["energy_J"] for term in p["terms"].values())
        p["over_target"] = p["total_J"] / TARGET_J
        p["without_feedback_J"] = p["total_J"] - p["terms"]["feedback"]["energy_J"]
        p["with_levers_J"] = None if fb["levers_J"] is None else p["without_feedback_J"] + fb["levers_J"]
        p["levers_point"] = fb["levers_point"]
        st = steering_term(steering, t)
        p["with_steering_J"] = None if st is None else p["without_feedback_J"] + st["energy_J"]
        p["steering_point"] = None if st is None else st["point"]
        gated = steering_term(gating, t, f"gated steering cells, look-ahead {(gating or {}).get('lookahead')}")
        p["with_gated_steering_J"] = None if gated is None else p["without_feedback_J"] + gated["energy_J"]
        p["gated_steering_point"] = None if gated is None else gated["point"]
        comp = steering_term(complementary, t, f"gated steering cells, look-ahead {(gating or {}).get('lookahead')}")
        p["with_complementary_J"] = None if comp is None else p["without_feedback_J"] + comp["energy_J"]
        p["complementary_point"] = None if comp is None else comp["point"]
        least = steering_term({"points": (complementary or {}).get("least_points", ())}, t,
                              f"gated steering cells, look-ahead {(gating or {}).get('lookahead')}")
        p["with_complementary_least_J"] = None if least is None else p["without_feedback_J"] + least["energy_J"]
        p["complementary_least_point"] = None if least is None else least["point"]
        at = None if fast is None else fast["by_t"].get(f"{t * 1e9:g}ns")
        p["with_input_nrmse_J"] = None if at is None else p["without_feedback_J"] + at["node_energy_J"]["golden"]["mean"]
        p["input_nrmse_point"] = None if at is None else (
            f"the input-NRMSE study's last step (pairs {fast['feedback']['w_st'] * 1e6:g} um, followers "
            f"{fast['feedback']['i_dw_buf'] * 1e3:g} mA, neuron gain {fast['neuron_gain']:g}), co-simulated input NRMSE "
            f"{at['cosim']['cosim_i_write_nrmse_input_300']:.3f} / {at['cosim']['cosim_i_write_nrmse_input_400']:.3f} on "
            "the noiseless realistic read")
    from cosim.circuit_training.row_switches import block_supplies_V

    vss, vdd = block_supplies_V()
    floor_words = {f"{t:g}": write_stage_floor_J(t, vdd - vss) for t in ff.T_SAMPLES_S}
    return {"meta": {"command": "python -m cosim.circuit_training.node_budget --out docs/results/node_budget",
                     "target_J": TARGET_J, "leaves_out": list(LEAVES_OUT),
                     "learning_point_training": LEARNING_TRAIN_COMMAND,
                     "write_stage_floor_J": floor_words,
                     "write_stage_floor": f"{CROSSBAR_ROWS - 1} class-A input stages at the full-scale write current "
                                          f"(eqs 13-14, 0.5 ns pulses) across the {vdd - vss:g} V supplies"},
            "points": points}


def table_markdown(table: dict) -> str:
    m = table["meta"]
    lines = ["# Every energy term of one output node and sample (issue 19's target: "
             f"{m['target_J'] * 1e12:g} pJ)", "", "Composed from the committed studies, none rerun; each term names its "
             "source.", "", f"Regenerate: `{m['command']}`", "",
             "| operating point | T ns | " + " | ".join(f"{t} pJ" for t in TERMS) + " | total pJ | x target | "
             "without the feedback pJ | total with the feedback's cheapest lever point pJ | total with steering input "
             "cells pJ | total with gated steering cells pJ | total with gated steering cells, complementary tails pJ | "
             "the same with the study's levers pJ | the same with the input-NRMSE levers pJ |",
             "|---|---|" + "---|" * (len(TERMS) + 9)]
    for p in table["points"]:
        cells = [f"{p['terms'][t]['energy_J'] * 1e12:.3g}" if t in p["terms"] else "-" for t in TERMS]
        lines.append(f"| {p['point']} | {p['t_sample_s'] * 1e9:g} | " + " | ".join(cells)
                     + f" | **{p['total_J'] * 1e12:.3g}** | {p['over_target']:.0f} | {p['without_feedback_J'] * 1e12:.3g} | "
                     + ("none meets 0.10 at this T" if p["with_levers_J"] is None else
                        f"{p['with_levers_J'] * 1e12:.3g} ({p['levers_point']})") + " | "
                     + ("-" if p.get("with_steering_J") is None else
                        f"{p['with_steering_J'] * 1e12:.3g} ({p['steering_point']})") + " | "
                     + ("-" if p.get("with_gated_steering_J") is None else
                        f"{p['with_gated_steering_J'] * 1e12:.3g} ({p['gated_steering_point']})") + " | "
                     + ("-" if p.get("with_complementary_J") is None else
                        f"{p['with_complementary_J'] * 1e12:.3g} ({p['complementary_point']})") + " | "
                     + ("-" if p.get("with_complementary_least_J") is None else
                        f"{p['with_complementary_least_J'] * 1e12:.3g} ({p['complementary_least_point']})") + " | "
                     + ("-" if p.get("with_input_nrmse_J") is None else
                        f"{p['with_input_nrmse_J'] * 1e12:.3g} ({p['input_nrmse_point']})") + " |")
    lines += ["", f"What the input writes need at least: {m['write_stage_floor']}: "
              + ", ".join(f"{v * 1e12:.3g} pJ at {float(t) * 1e9:g} ns" for t, v in m["write_stage_floor_J"].items())
              + " per node and sample, against the feedback's as designed above: a feedback within the target is not "
              "ruled out by the writes. The steering input cells (the three last columns) come within a few times the "
              "target: ungated, their standby, which keeps a cell fast where x = 0, and the followers that drive the "
              "node's 784-cell dw line are what they spend beyond the writes (docs/results/steering_feedback); gated "
              "by look-ahead, the standby of the cells whose pixels stay dark is gone and the followers are the "
              "largest part left (docs/results/standby_gating)."]
    lines += ["", "The feedback is the design every NRMSE and accuracy result here was measured with (as designed); the "
              "column of the cheapest lever point puts in the energy-levers study's cheapest point whose own bias write still meets 0.10 on "
              "the ideal read path at that T (not co-simulated with these reads). The one after it puts in the feedback "
              "with steering input cells (opfree_feedback input_stage 1: docs/results/steering_feedback), for the "
              "golden stream's mean sum_m x_m, with its input writes' NRMSE co-simulated on the ideal read path "
              "(not with these reads). The last, the same cells gated by look-ahead (standby_gate: a cell's standby "
              "off where its pixel is 0 now and in the next samples, its output switched to the pin only where its "
              "pixel is above 0; the switches' toggles counted: docs/results/standby_gating). The last, the gated "
              "cells with complementary tails (complementary_tails: the two pairs' tails sum to the same current at "
              "every x, so the standby is only the least tail either keeps: docs/results/complementary_tails), at its "
              "design point, whose bench meets the block's checks with the node's line; and with the study's levers "
              "at 0.5 ns (followers at a quarter of their current, whose line then fails the block's 2.5 ns check, a "
              "check for 5 ns samples). The last column puts in the input-NRMSE study's last step (docs/results/"
              "input_nrmse: 1 um steering pairs, followers at 0.5 mA; with it the neuron at neuron gain 16 and twice "
              "its tail, whose energy, and the virtual ground's output branch, are in that study's own total).", "",
              "## Evidence and sources", ""]
    for p in table["points"]:
        lines.append(f"- **{p['point']}, {p['t_sample_s'] * 1e9:g} ns**: {p['evidence']}. Terms: "
                     + "; ".join(f"{k}: {v['source']}" for k, v in p["terms"].items()) + ".")
    lines += ["", "Leaves out: " + "; ".join(m["leaves_out"]) + ".", ""]
    return "\n".join(lines)


def summary_line(table: dict | None) -> str:
    """One sentence for the report: the least total per node and sample, and what dominates it."""
    if table is None:
        return "no committed node budget (python -m cosim.circuit_training.node_budget)"
    least = min(table["points"], key=lambda p: p["total_J"])
    nrmse = [p for p in table["points"] if p["point"].startswith("i_write")]
    levers = [p["with_levers_J"] for p in table["points"] if p["with_levers_J"] is not None]
    steering = sorted((p for p in table["points"] if p.get("with_steering_J") is not None),
                      key=lambda p: p["with_steering_J"])
    gated = sorted((p for p in table["points"] if p.get("with_gated_steering_J") is not None),
                   key=lambda p: p["with_gated_steering_J"])
    comp = sorted((p for p in table["points"] if p.get("with_complementary_J") is not None),
                  key=lambda p: p["with_complementary_J"])
    levered = sorted((p for p in table["points"] if p.get("with_complementary_least_J") is not None),
                     key=lambda p: p["with_complementary_least_J"])
    return (f"All terms per output node and sample (docs/results/node_budget): at least "
            f"{least['total_J'] * 1e12:.3g} pJ ({least['point']}, {least['t_sample_s'] * 1e9:g} ns), "
            f"{least['over_target']:.0f}x the {table['meta']['target_J'] * 1e12:g} pJ target, of which the feedback as "
            f"designed is {least['terms']['feedback']['energy_J'] * 1e12:.3g} pJ and everything else "
            f"{least['without_feedback_J'] * 1e12:.3g} pJ; within i_write NRMSE 0.10 on the realistic read "
            + ", ".join(f"{p['total_J'] * 1e12:.3g} pJ at {p['t_sample_s'] * 1e9:g} ns" for p in nrmse)
            + (f"; with the feedback's cheapest lever point that still meets 0.10, at least {min(levers) * 1e12:.3g} pJ"
               if levers else "")
            + (f"; with steering input cells (input_stage 1), at least {steering[0]['with_steering_J'] * 1e12:.3g} pJ "
               f"({steering[0]['steering_point']}, {steering[0]['t_sample_s'] * 1e9:g} ns)" if steering else "")
            + (f"; gated by look-ahead, at least {gated[0]['with_gated_steering_J'] * 1e12:.3g} pJ "
               f"({gated[0]['gated_steering_point']}, {gated[0]['t_sample_s'] * 1e9:g} ns)" if gated else "")
            + (f"; gated with complementary tails, at least {comp[0]['with_complementary_J'] * 1e12:.3g} pJ "
               f"({comp[0]['complementary_point']}, {comp[0]['t_sample_s'] * 1e9:g} ns)" if comp else "")
            + (f", and with the study's levers {levered[0]['with_complementary_least_J'] * 1e12:.3g} pJ "
               f"({levered[0]['t_sample_s'] * 1e9:g} ns)" if levered else "")
            + f". The input writes themselves need at least {table['meta']['write_stage_floor_J']['5e-10'] * 1e12:.2g} pJ "
            f"at 0.5 ns ({table['meta']['write_stage_floor']}). Leaves out: " + "; ".join(table["meta"]["leaves_out"]) + ".")


def files(table: dict) -> dict:
    from cosim.output.files import to_json

    return {"node_budget.json": to_json(table) + "\n", "node_budget.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.output.files import study_main

    return study_main(argv, "python -m cosim.circuit_training.node_budget", __doc__.split("\n\n")[0],
                      "node_budget.json and .md", None, lambda mnist, log: node_budget(), files)


if __name__ == "__main__":
    sys.exit(main())
