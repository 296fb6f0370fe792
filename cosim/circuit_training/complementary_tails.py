"""Steering cells with complementary tails (opfree_feedback ``complementary_tails`` 1), gated by look-ahead.

A steering cell's two pairs share their cascodes and PMOS mirror. With the tails as designed (the x-coded pair
i_standby + FS x, the cancelling pair i_standby) the mirror's current moves by FS x whenever x changes, and the
write, a few percent of that current, waits for the mirror: co-simulated at 1 ns, a cell lit at x = 0.78 after a
dark sample wrote -1.7 uA for 0.2 ns where it should write +0.46 uA. With complementary tails (i_standby + FS (1 + x)
/ 2 and i_standby + FS (1 - x) / 2) their difference writes FS x as before and their sum is the same at every x: a
change of x is no common-mode step. The standby is then only the least tail either pair keeps at x = 1, so it can
be small.

Measured, nominal devices at 27 C, gated (look-ahead and kept standby at the block's defaults) with the line
followers' bias diode at 1/BUF_BIAS_RATIO as the gating study's leanest points, for each standby of
:data:`STANDBYS_A` (each tuned first: k_steer re-measured, the shared trims re-solved):

1. the block's characterization (DC error, write at x = 0, 1 % settling) and power by operating points;
2. a cell's wake-up from a long dark (as the gating study measures it);
3. the co-simulation at 1 ns and 0.5 ns per sample (with MNIST: inputs 300 and 400, iterations 0-50, 0.5 ns pulses,
   the node's line lumped), and each input's shared-path floor: the NRMSE a perfect cell would give on that run's
   own bias write (x_k times it); a cell's own lag can partly cancel the shared path's error, so on a short stream a
   cell may come in below it;
4. the node's feedback per sample, counted on the gating study's streams, and the node's total with the node
   budget's other terms (its learning-noise rows).

The design point (:data:`DESIGN_STANDBY_A`) is the one the node budget takes. Then :data:`LEVERS`, each step on top
of the last from the design point at 0.5 ns per sample, and one sample of look-ahead alone at 1 ns, measured alike.
The calibrated Monte-Carlo runs are of the design point and of the last lever (docs/results/feedback_mc/). Last, the
design point co-simulated without the node's line, which splits its input NRMSE into the shared path, the cells and
the line.

    python -m cosim.circuit_training.complementary_tails --out docs/results/complementary_tails [--mnist DIR]

writes complementary_tails.json and complementary_tails.md. Without MNIST there is no co-simulation.
"""

from __future__ import annotations

import json
import sys

#: The standbys measured (A per pair, the least tail either pair keeps at x = 1).
STANDBYS_A = (0.25e-6, 1e-6, 4e-6)
#: The design point's standby: a margin above 0, so that the cancelling pair keeps a current at x = 1.
DESIGN_STANDBY_A = 1e-6
T_SAMPLES_S = (1e-9, 0.5e-9)
#: Levers on the design point at 0.5 ns per sample, each step on top of the last: (name, overrides). The line followers
#: at half their current (their line then settles in more than the block's 2.5 ns check, which is for 5 ns samples;
#: at 0.5 ns per sample no follower current settles it within the sample); the least standby; output switches a
#: quarter as wide (a cell's output is a current source: the switch's resistance hardly matters, its gate charge does);
#: the cells' cascode gate 0.35 V (at 0.25 V the pairs sit at V_DS 0.055 V, barely saturated in weak inversion, which
#: costs gain k_steer and so tail current); the followers at a quarter of their current.
LEVERS = (
    ("followers at 0.5 mA", {"i_dw_buf": 0.5e-3}),
    ("+ 0.25 uA standby", {"i_standby": 0.25e-6}),
    ("+ output switches 0.25 um", {"w_st_sw": 0.25e-6}),
    ("+ cascode gate 0.35 V", {"v_st_cas": 0.35}),
    ("+ followers at 0.25 mA", {"i_dw_buf": 0.25e-3}),
)
LEVERS_T_S = 0.5e-9
#: One lever alone at 1 ns per sample: one sample of look-ahead (at 0.5 ns one is not enough: the wake-up table).
LOOKAHEAD_LEVER = ("look-ahead 1 (1 ns)", {"standby_lookahead": 1})
#: The last step of LEVERS: the study's least energy, whose Monte-Carlo and trainings are committed.
LEAST = LEVERS[-1][0]

#: The committed calibrated Monte-Carlo runs of this study's points: (cosim.paths.FEEDBACK_MC_VARIANTS key, point,
#: trims).
MC_RUNS = (
    ("steering_complementary_gated_calibrated", "design point (1 uA standby)", "ideal"),
    ("steering_complementary_gated_calibrated_12bit", "design point (1 uA standby)", "12-bit trim DACs"),
    ("steering_complementary_lean_gated_calibrated", f"the last lever ({LEAST}: the least energy)", "ideal"),
)
LEAVES_OUT = (
    "the two tails are ideal x-controlled sources (a complementary x-coded current DAC: its branch mismatch, "
    "settling and switching are not simulated; its current is counted)",
    "everything the gating study leaves out (docs/results/standby_gating)",
    "mismatch (nominal devices here; the calibrated Monte-Carlo of the design point is in docs/results/feedback_mc/)",
    "the read path (ideal current source) in the co-simulation; the node total takes the node budget's read terms",
)


def point_name(i_standby_A: float) -> str:
    return f"complementary tails, {i_standby_A * 1e6:g} uA standby"


def _row_name(row: dict) -> str:
    """A standby row by its standby, a lever by what it changes on the design point."""
    return f"lever: {row['name']}" if "name" in row else point_name(row["i_standby_A"])


def gated_values(overrides: dict, tuned: dict) -> dict:
    """opfree_feedback's values at a point of this study: steering cells with complementary tails, ``overrides`` and
    their ``tuned`` gain and trims, gated, the followers' bias diode at 1/BUF_BIAS_RATIO."""
    from cosim.circuit_training.standby_gating import BUF_BIAS_RATIO

    return {"input_stage": 1, "complementary_tails": 1, **overrides, **tuned, "standby_gate": 1,
            "buf_bias_ratio": BUF_BIAS_RATIO}


def measure(engine, overrides: dict, t_samples_s, ctx: dict) -> dict:
    """One complementary-tails point (``overrides`` on the gated cells with the followers' bias diode at
    1/BUF_BIAS_RATIO), tuned first: bench, power, the toggle's energy, and per sample time the wake-up from a long
    dark, the node's feedback on the gating study's streams at the point's look-ahead, the node's total with the
    node budget's other terms, and (with a stream) the co-simulation with each input's shared-path floor."""
    from circuits.blocks.opfree_feedback import GATING_PARAMS
    from circuits.feedback_contract import write_full_scale_A
    from circuits.registry import get_block
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import cosimulated
    from cosim.circuit_training.steering_feedback import tuned

    block = get_block("opfree_feedback")
    # tuned as the calibration is, ungated (the gating's own parameters are refused there)
    found = tuned(engine, {"complementary_tails": 1, **{k: v for k, v in overrides.items() if k not in GATING_PARAMS}})
    fit = {k: found[k] for k in ("k_steer", "v_trim_steer", "i_trim_steer", "i_trim_bias")}
    values = gated_values(overrides, fit)
    resolved = block.resolve(values)
    lookahead = int(resolved["standby_lookahead"])
    power = sg.power_split(engine, values)
    e_toggle = sg.toggle_energy_J(sg.switch_gate_capacitance_F(engine, values), values)
    row = {"overrides": overrides, "i_standby_A": resolved["i_standby"], "lookahead": lookahead, "tuned": fit,
           "full_scale_A": write_full_scale_A(resolved), "bench": sg._bench(engine, values),
           "bench_node_line": sg._bench(engine, {**values, "c_dw_line": ctx["c_line_F"]}), "power": power,
           "e_toggle_J": e_toggle, "by_t": {}}
    for t in t_samples_s:
        energy = {name: {stat: sg.node_energy_J(power, c[f"{lookahead}"], t, e_toggle, stat=stat)
                         for stat in ("mean", "max")} for name, c in ctx["counts"].items()}
        by_t = {"wake_up_from_dark": sg.wake_up_from_dark(engine, values, t), "node_energy_J": energy,
                "node_total_J": ctx["others"][t] + energy["golden"]["mean"]}
        if ctx["stream"] is not None:
            by_t["cosim"] = cosimulated(engine, {**values, "c_dw_line": ctx["c_line_F"]}, ctx["stream"], t, floor=True)
        row["by_t"][f"{t * 1e9:g}ns"] = by_t
    return row


def complementary_tails(engine, mnist=None, log=None) -> dict:
    """Every standby of STANDBYS_A at both sample times, then each of LEVERS on the design point: bench, power,
    wake-up, co-simulation, node energy."""
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS, cosimulated
    from cosim.circuit_training.node_budget import committed_study
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS, node_line_F
    from cosim.cosimulation import harness
    from cosim.paths import node_budget_path, standby_gating_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    gating = committed_study(standby_gating_path, "standby-gating study")
    budget = committed_study(node_budget_path, "node budget")
    stream = None
    if locate_if_any(mnist) is not None:
        stream, _ = harness.load_stream(harness.CosimConfig(
            neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=COSIM_INPUTS, start=COSIM_ITERATIONS[0],
            stop=COSIM_ITERATIONS[1]), mnist)
    # the node budget's other terms, from its learning-noise rows (the least read side per T)
    ctx = {"counts": gating["counts"], "c_line_F": node_line_F(gating["c_line_per_cell_F"]),
           "others": {p["t_sample_s"]: p["without_feedback_J"] for p in budget["points"]
                      if p["point"].startswith("learning noise")}, "stream": stream}
    rows = []
    for i, i_sb in enumerate(STANDBYS_A, 1):
        log(f"[{i}/{len(STANDBYS_A)}] {point_name(i_sb)}: tuning, bench, power, wake-up, co-simulation ...")
        rows.append(measure(engine, {"i_standby": i_sb}, T_SAMPLES_S, ctx))
    levers, step = [], {"i_standby": DESIGN_STANDBY_A}
    for i, (name, overrides) in enumerate(LEVERS, 1):
        log(f"[lever {i}/{len(LEVERS) + 1}] {name} ...")
        step = {**step, **overrides}
        levers.append({"name": name, **measure(engine, step, (LEVERS_T_S,), ctx)})
    log(f"[lever {len(LEVERS) + 1}/{len(LEVERS) + 1}] {LOOKAHEAD_LEVER[0]} ...")
    levers.append({"name": LOOKAHEAD_LEVER[0],
                   **measure(engine, {"i_standby": DESIGN_STANDBY_A, **LOOKAHEAD_LEVER[1]}, (1e-9,), ctx)})
    design = next(r for r in rows if r["i_standby_A"] == DESIGN_STANDBY_A)
    without_line = {}
    if stream is not None:
        log("the design point without the node's line (its co-simulated cells alone on the dw line) ...")
        values = gated_values(design["overrides"], design["tuned"])
        without_line = {f"{t * 1e9:g}ns": cosimulated(engine, values, stream, t, floor=True) for t in T_SAMPLES_S}
    # the design point in the gating study's shape, one per T (cosim.circuit_training.node_budget.steering_term)
    points = [{"name": f"{point_name(DESIGN_STANDBY_A)}, the followers' bias diode at 1/{sg.BUF_BIAS_RATIO:g}",
               "t_sample_s": t, "i_standby_A": DESIGN_STANDBY_A, "tuned": design["tuned"],
               "node_energy_J": design["by_t"][f"{t * 1e9:g}ns"]["node_energy_J"],
               **({"cosim": {f"{t * 1e9:g}ns": design["by_t"][f"{t * 1e9:g}ns"]["cosim"]}} if stream is not None
                  else {})} for t in T_SAMPLES_S]
    least = next(r for r in levers if r["name"] == LEAST)
    # the least-energy lever in the same shape, at its one sample time
    least_points = [{"name": f"{point_name(DESIGN_STANDBY_A)} with the levers to '{LEAST}' "
                             f"({', '.join(f'{k} {v:g}' for k, v in least['overrides'].items())})",
                     "t_sample_s": LEVERS_T_S, "i_standby_A": least["i_standby_A"], "tuned": least["tuned"],
                     "node_energy_J": least["by_t"][f"{LEVERS_T_S * 1e9:g}ns"]["node_energy_J"],
                     **({"cosim": {f"{LEVERS_T_S * 1e9:g}ns": least["by_t"][f"{LEVERS_T_S * 1e9:g}ns"]["cosim"]}}
                        if stream is not None else {})}]
    reference = [{"name": p["name"], "t_sample_s": p["t_sample_s"],
                  "node_energy_J": p["with_bias_ratio"]["node_energy_J"]["golden"]["mean"],
                  "cosim": p["with_bias_ratio"].get("cosim", {}).get(f"{p['t_sample_s'] * 1e9:g}ns")}
                 for p in gating["points"] if p["overrides"].get("w_st_p") is None]
    return {"rows": rows, "levers": levers, "points": points, "least_points": least_points, "reference": reference,
            "design_without_line": without_line, "lookahead": gating["lookahead"],
            "design_standby_A": DESIGN_STANDBY_A,
            "node_other_terms_J": {f"{t * 1e9:g}ns": v for t, v in ctx["others"].items()},
            "target_J": gating["target_J"], "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.complementary_tails --out docs/results/complementary_tails "
                          "--mnist ../shared/data/mnist"}


def table_markdown(table: dict) -> str:
    from cosim.paths import feedback_mc_path

    pj, ns, uw = 1e12, 1e9, 1e6
    lines = ["# Steering cells with complementary tails (opfree_feedback complementary_tails = 1), gated", "",
             "The two pairs' tails are i_standby + FS (1 + x) / 2 and i_standby + FS (1 - x) / 2: the same write, and "
             "the same current through the cell's mirror at every x. Gated by look-ahead "
             f"({table['lookahead']} samples), the line followers' bias diode at 1/8; nominal devices, 27 C; each "
             "standby tuned first.", "",
             "| point | DC error bias / inputs (% FS) | write at x = 0 (% FS) | 1 % settling (ns), the node's line | "
             "checks | shared part | a biased cell | an off cell | a cell per unit x |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in (*table["rows"], *table["levers"]):
        b, n, w = r["bench"], r["bench_node_line"], r["power"]
        lines.append(f"| {_row_name(r)} | {b['bias_max_error_pct_fs']:.2f} / "
                     f"{b['inputs_max_error_pct_fs']:.2f} | {b['write_at_x0_pct_fs']:.3f} | "
                     f"{b['settling_1pct_fs_s'] * ns:.2f}, {n['settling_1pct_fs_s'] * ns:.2f} | "
                     f"{'pass' if b['checks_pass'] else 'FAIL'}, {'pass' if n['checks_pass'] else 'FAIL'} | "
                     f"{w['shared_W'] * 1e3:.3f} mW | {w['cell_biased_W'] * uw:.2f} uW | {w['cell_off_W'] * 1e9:.3g} nW | "
                     f"{w['cell_per_unit_x_W'] * uw:.2g} uW |")
    cosim = all("cosim" in b for r in (*table["rows"], *table["levers"]) for b in r["by_t"].values())
    lines += ["", "The bench's settling and checks are with its three cells alone, then with the node's line lumped on "
              "the dw line (the 2.5 ns check is for 5 ns samples). The levers: each step on top of the last, from the "
              f"design point ({table['design_standby_A'] * uw:g} uA), at 0.5 ns per sample; the look-ahead lever alone "
              "on the design point at 1 ns.", "",
              "Per sample time: the inputs' co-simulated i_write NRMSE (MNIST, iterations 0-50, 0.5 ns pulses, "
              "the node's line lumped; ideal read path), the shared-path floor (a perfect cell on the same run's bias "
              "write), the wake-up from a long dark (% FS at the first lit sample, with the block's standby_keep, at "
              "the point's look-ahead), the node's feedback (golden stream, mean / largest sample) and the node's "
              "total with the node budget's other terms (its learning-noise row at that T), on the golden stream's "
              "mean and on the training subset's (more pixels are lit there: its own counts, the gating study's):", "",
              "| point | T | bias NRMSE | input 300 / 400 | shared-path floor 300 / 400 | wake-up (% FS) | feedback pJ | "
              "node total pJ | node total, training subset pJ |", "|---|---|---|---|---|---|---|---|---|"]
    keep = None
    for r in (*table["rows"], *table["levers"]):
        for t, b in r["by_t"].items():
            wake = next(w for w in b["wake_up_from_dark"] if w["lookahead"] == r["lookahead"] and w["standby_keep"] > 0)
            keep = wake["standby_keep"]
            c = b.get("cosim")
            lines.append(f"| {_row_name(r)} | {t} | "
                         + (f"{c['cosim_i_write_nrmse_bias']:.4f} | {c['cosim_i_write_nrmse_input_300']:.3f} / "
                            f"{c['cosim_i_write_nrmse_input_400']:.3f} | {c['cosim_shared_path_floor_input_300']:.3f} / "
                            f"{c['cosim_shared_path_floor_input_400']:.3f}" if c else "- | - | -")
                         + f" | {100 * wake['write_A'] / r['full_scale_A']:.1f} | "
                         f"{b['node_energy_J']['golden']['mean'] * pj:.2f} / {b['node_energy_J']['golden']['max'] * pj:.2f}"
                         f" | **{b['node_total_J'] * pj:.2f}** | "
                         f"{(table['node_other_terms_J'][t] + b['node_energy_J']['train']['mean']) * pj:.2f} |")
    for p in table["reference"]:
        t = f"{p['t_sample_s'] * ns:g}ns"
        other = table["node_other_terms_J"][t]
        c = p["cosim"]
        lines.append(f"| tails as designed: {p['name']} (the gating study) | {t} | "
                     + (f"{c['cosim_i_write_nrmse_bias']:.4f} | {c['cosim_i_write_nrmse_input_300']:.3f} / "
                        f"{c['cosim_i_write_nrmse_input_400']:.3f} | - " if c else "- | - | - ")
                     + f"| - | {p['node_energy_J'] * pj:.2f} | {(other + p['node_energy_J']) * pj:.2f} | - |")
    lines += ["", f"Wake-up with standby_keep {keep:g}. Against issue 19's {table['target_J'] * pj:g} pJ per node and "
              f"sample for everything. The design point is {table['design_standby_A'] * uw:g} uA (the node budget's "
              "column).", "", "Calibrated Monte-Carlo (100 draws at 1 x Pelgrom, n_inputs 3, each instance calibrated "
              "first; docs/results/feedback_mc/):", "",
              "| point | trims | yield | inputs' largest error, median / max (% FS) | bias, median / max (% FS) | "
              "1 % settling, max (ns) |", "|---|---|---|---|---|---|"]
    for variant, point, trims in MC_RUNS:
        mc = feedback_mc_path("opfree_feedback", variant)
        if mc is None:
            continue
        run = json.loads(mc.read_text())["montecarlo"][0]
        m = run["metrics"]
        lines.append(f"| {point} | {trims} | **{100 * run['yield']['overall']:.0f} %** | "
                     f"{m['inputs_max_error_pct_fs']['p50']:.2f} / {m['inputs_max_error_pct_fs']['max']:.2f} | "
                     f"{m['bias_max_error_pct_fs']['p50']:.2f} / {m['bias_max_error_pct_fs']['max']:.2f} | "
                     f"{m['settling_1pct_fs_s']['max'] * ns:.2f} |")
    lines += ["", "Each run's command is its mc_summary.json's `regenerate`."]
    if table.get("design_without_line"):
        lines += ["", "What the design point's input NRMSE is made of (input 300 / 400): the shared-path floor (a perfect "
                  "cell on the run's own bias write), the cells with only the co-simulated cells on the dw line, and "
                  "with the node's line lumped on it:", "", "| T | shared-path floor | cells, no node line | cells, the "
                  "node's line |", "|---|---|---|---|"]
        design = next(r for r in table["rows"] if r["i_standby_A"] == table["design_standby_A"])
        for t, c in table["design_without_line"].items():
            full = design["by_t"][t]["cosim"]
            lines.append(f"| {t} | " + " | ".join(" / ".join(f"{d[f'{key}_{k}']:.3f}" for k in (300, 400)) for d, key in (
                (c, "cosim_shared_path_floor_input"), (c, "cosim_i_write_nrmse_input"),
                (full, "cosim_i_write_nrmse_input"))) + " |")
    if not cosim:
        lines += ["", "No co-simulation: run with --mnist."]
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"complementary_tails.json": to_json(table) + "\n", "complementary_tails.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "complementary_tails.json and complementary_tails.md",
                             complementary_tails, files)


if __name__ == "__main__":
    sys.exit(main())
