"""opfree_feedback with steering input cells (``input_stage`` 1): what a node's feedback costs when each input's write
stage is a few microamperes (issue 19's 5 pJ per node and sample; docs/blocks/opfree_feedback.md).

The cell: an NMOS pair on the buffered, pre-amplified dw line, cascoded, into a short cascoded PMOS mirror whose
output is the write pin. Its tail is a standby current plus x times a full scale (an x-coded current DAC); a
second pair, gates crossed, carries the standby too and takes its share of the write back out. So the write is
k_steer x_k x (tail's full scale) x dw, and the cell's nodes stay biased where x = 0. Without the standby (a cell
switched off where x = 0) its nodes take nanoseconds to come back; :data:`STANDBY_POINTS` are the standby currents
measured here, each with its co-simulation.

Measured, nominal devices at 27 C, each design point tuned first (k_steer re-measured, the three shared offset
trims re-solved, as the block's constants were):

1. the block's characterization (DC error over the (y, Y, x) grid, 1 % settling, write at x = 0);
2. power by operating points at y = 0, Y = 0: the shared part (followers, squarer, dw cell, bias write, dw
   pre-amplifier and line followers), a cell's standby (one cell more, at x = 0), and a cell's power per unit x;
3. the dw line's load per cell: the lumped capacitance (``c_dw_line``) that gives the settling of LUMP_CELLS real
   cells on weak followers, checked at LUMP_CHECK_CELLS real cells, at the block's default point (and used for the
   others); the gates' BSIM4 cgg beside it: the line sees far more than that (overlaps, and the pairs' moving
   sources and drains);
4. the line a node needs (its 784 cells), lumped: the testbench's settling at each follower bias of
   :data:`FOLLOWER_BIASES_A`;
5. the co-simulation (with MNIST: inputs 300 and 400, iterations 0-50, 0.5 ns pulses) at 1 ns and 0.5 ns per
   sample, with the node's line lumped on the co-simulated cells' dw line, at the block's followers: write NRMSE,
   bias and inputs;
6. the node: P_shared T + 784 P_standby T + P_x T sum_m x_m, over the golden stream's samples (their x_m), and
   with MNIST over the training subset.

    python -m cosim.circuit_training.steering_feedback --out docs/results/steering_feedback [--mnist DIR]

writes steering_feedback.json and steering_feedback.md. Without MNIST there is no input co-simulation (the golden
stream has the bias synapse only, which the input stage does not change).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from circuits.hardware import CROSSBAR_ROWS

#: Standby tail per pair (A) of each design point, and the sample time its co-simulation is read at: 3 uA is the
#: block's default (the 1 ns design), 8 uA the one for the 0.5 ns stretch.
STANDBY_POINTS = ((3e-6, 1e-9), (8e-6, 0.5e-9))
#: The line's load per cell is found as a lumped capacitance that gives real cells' settling: LUMP_CELLS real cells
#: on weak followers (LUMP_FOLLOWER_A, where the cells' load dominates), matched by bisection over
#: LUMP_RANGE_F in LUMP_STEPS halvings (log scale), then checked at LUMP_CHECK_CELLS real cells.
LUMP_CELLS = 32
LUMP_CHECK_CELLS = 64
LUMP_FOLLOWER_A = 50e-6
LUMP_RANGE_F = (0.5e-15, 40e-15)
LUMP_STEPS = 7
#: Follower bias currents (A, each) the node's lumped line is measured at, the followers' widths scaled with it (the
#: block's w_buf and w_buf_sink per its i_dw_buf); the block's default (1 mA) is among them.
FOLLOWER_BIASES_A = (0.5e-3, 1e-3, 2e-3)
#: The testbench's hold per step level here (s): long enough that a loaded line's 1 % settling is measured.
HOLD_S = 10e-9
#: Tuning passes: k_steer follows the slope of circuit against analytic (two passes agree to < 0.1 %).
TUNE_PASSES = 3
NODE_CELLS = CROSSBAR_ROWS - 1
COSIM_INPUTS = (300, 400)


def node_line_F(c_per_cell_F: float, cells_simulated: int = len(COSIM_INPUTS)) -> float:
    """What ``c_dw_line`` lumps on each dw line (F): the node's cells that are not simulated as real cells."""
    return (NODE_CELLS - cells_simulated) * c_per_cell_F


LEAVES_OUT = (
    "the tails and the standby are ideal x-controlled sources (an x-coded current DAC: its branch mismatch, settling "
    "and switching are not simulated; its current is counted)",
    "the cascode and line biases are ideal sources (their generation is not counted)",
    "the dw line's wire capacitance (only the 784 cells' gates are lumped on it)",
    "mismatch (nominal devices; the calibrated Monte-Carlo of the default point is in docs/results/feedback_mc/)",
    "the read path (ideal current source), clocking and control",
)


def tuned(engine, overrides: dict) -> dict:
    """``overrides`` (input_stage 1) with k_steer re-measured and the shared offset trims re-solved for it."""
    from cosim.characterize import characterize
    from cosim.characterize.opfree_feedback import solve_steering_trims

    values = {**overrides, "input_stage": 1}
    for _ in range(TUNE_PASSES):
        values.update(solve_steering_trims(engine, values))
        m = characterize("opfree_feedback", engine, values).metrics
        values["k_steer"] = m["k_steer_measured"]
    values.update(solve_steering_trims(engine, values))
    return values


def _power_W(engine, values: dict, xs: tuple[float, ...]) -> float:
    """The feedback's supply power (W) at y = 0, Y = 0 with len(xs) cells at those x (operating point)."""
    from circuits.netlist import Op
    from circuits.registry import get_block
    from cosim.characterize.feedback_writes import offset_circuit

    block = get_block("opfree_feedback")
    v = block.resolve({**values, "n_inputs": len(xs)})
    op = engine.run(offset_circuit("opfree_feedback", v, xs), [Op()])
    supplies = [p for p in block.port_list(v) if p.kind == "supply"]
    return float(-sum(v[p.bias_param] * float(op[f"i(v{p.name})"][0]) for p in supplies))


def power_split(engine, values: dict) -> dict:
    """The shared part, a cell's standby and a cell's power per unit x (W), from four operating points; and the
    cell's power at x = 0.5 against the straight line (its tail is linear in x)."""
    one, two = _power_W(engine, values, (0.0,)), _power_W(engine, values, (0.0, 0.0))
    standby = two - one
    per_x = _power_W(engine, values, (1.0,)) - one
    half = _power_W(engine, values, (0.5,)) - one
    return {"shared_W": one - standby, "cell_standby_W": standby, "cell_per_unit_x_W": per_x,
            "cell_at_half_x_over_line": half / (0.5 * per_x)}


def line_capacitance_per_cell_F(engine, values: dict) -> float:
    """Gate capacitance one cell hangs on each dw line (F): cgg of its two pair devices on dwb (the x-coded pair's
    a side, the standby pair's b side), at y = 0, Y = 0, x = 1 (the largest)."""
    from circuits.netlist import Op
    from circuits.registry import get_block
    from cosim.characterize.feedback_writes import offset_circuit

    v = get_block("opfree_feedback").resolve({**values, "n_inputs": 1})
    names = [f"@m.xfb.m_{dev}x1[cgg]" for dev in ("sa", "rb")]
    op = engine.run(offset_circuit("opfree_feedback", v, (1.0,)) + ".save all " + " ".join(names) + "\n", [Op()])
    return float(sum(float(op[name][0]) for name in names))


def _bench(engine, values: dict) -> dict:
    from circuits.feedback_contract import TB_INPUTS
    from cosim.characterize import characterize

    r = characterize("opfree_feedback", engine, {**values, "tb_t_hold": HOLD_S})
    m = r.metrics
    assert m["n_inputs"] == TB_INPUTS
    return {"bias_max_error_pct_fs": m["bias_max_error_pct_fs"], "inputs_max_error_pct_fs": m["inputs_max_error_pct_fs"],
            "write_at_x0_pct_fs": m["write_at_x0_pct_fs"], "settling_1pct_fs_s": m["settling_1pct_fs_s"],
            "checks_pass": r.ok}


def _followers(bias_A: float) -> dict:
    """The followers at ``bias_A`` each, their widths scaled from the block's defaults (the same current density)."""
    from circuits.registry import get_block

    d = get_block("opfree_feedback").schema
    scale = bias_A / d["i_dw_buf"].default
    return {"i_dw_buf": bias_A, "w_buf": d["w_buf"].default * scale, "w_buf_sink": d["w_buf_sink"].default * scale}


def lumped_c_matching(engine, values: dict, cells: int, settling_s: float) -> float:
    """The capacitance per cell (F) whose ``cells`` x lumped on each line gives the testbench ``settling_s`` with
    these values: bisection over LUMP_RANGE_F in LUMP_STEPS halvings (log scale)."""
    lo, hi = np.log(LUMP_RANGE_F[0]), np.log(LUMP_RANGE_F[1])
    for _ in range(LUMP_STEPS):
        mid = 0.5 * (lo + hi)
        settle = _bench(engine, {**values, "c_dw_line": cells * float(np.exp(mid))})["settling_1pct_fs_s"]
        lo, hi = (mid, hi) if settle < settling_s else (lo, mid)
    return float(np.exp(0.5 * (lo + hi)))


def equivalent_line_c_per_cell_F(engine, values: dict, log) -> dict:
    """The lumped capacitance per cell (F, on each line) whose settling matches LUMP_CELLS real cells on weak
    followers, and the check of it at LUMP_CHECK_CELLS real cells."""
    from circuits.feedback_contract import TB_INPUTS

    weak = {**values, **_followers(LUMP_FOLLOWER_A)}
    extra = LUMP_CELLS - TB_INPUTS
    log(f"  the line: {LUMP_CELLS} real cells, then the lumped capacitance that settles alike ...")
    real = _bench(engine, {**weak, "n_dw_loads": extra})
    c_cell = lumped_c_matching(engine, weak, extra, real["settling_1pct_fs_s"])
    log(f"  {c_cell * 1e15:.3g} fF per cell; checking at {LUMP_CHECK_CELLS} real cells ...")
    check_extra = LUMP_CHECK_CELLS - TB_INPUTS
    return {"c_per_cell_F": c_cell, "follower_A": LUMP_FOLLOWER_A, "matched_at": {
        "cells": LUMP_CELLS, "real": real, "lumped": _bench(engine, {**weak, "c_dw_line": extra * c_cell})},
        "check": {"cells": LUMP_CHECK_CELLS, "real": _bench(engine, {**weak, "n_dw_loads": check_extra}),
                  "lumped": _bench(engine, {**weak, "c_dw_line": check_extra * c_cell})}}


def node_line_rows(engine, values: dict, c_cell_F: float, log) -> list[dict]:
    """The node's 784-cell line, lumped, at each follower bias of FOLLOWER_BIASES_A."""
    from circuits.feedback_contract import TB_INPUTS

    rows = []
    for bias in FOLLOWER_BIASES_A:
        log(f"  the node's line ({NODE_CELLS} cells, lumped), followers at {bias * 1e3:g} mA ...")
        line = {**_followers(bias), "c_dw_line": node_line_F(c_cell_F, TB_INPUTS)}
        rows.append({"i_dw_buf_A": bias, "c_dw_line_F": line["c_dw_line"], **_bench(engine, {**values, **line})})
    return rows


def sum_x_per_sample(x) -> dict:
    """Mean and largest sum_m x_m over the samples (rows of x: the 784 pixel inputs in [0, 1])."""
    total = np.asarray(x, float).sum(axis=1)
    return {"samples": int(total.size), "mean": float(total.mean()), "max": float(total.max())}


def node_energy_J(power: dict, sum_x: float, t_sample_s: float, cells: int = NODE_CELLS) -> float:
    """A node's feedback energy per sample (J): the shared part, every cell's standby, and the cells' x-coded tails
    for an image with sum_m x_m = ``sum_x``, for ``t_sample_s`` (the cells' power is linear in x: power_split)."""
    return (power["shared_W"] + cells * power["cell_standby_W"] + sum_x * power["cell_per_unit_x_W"]) * t_sample_s


def steering_feedback(engine, mnist=None, log=None) -> dict:
    """Every point of STANDBY_POINTS: tuned, characterized, its power split, line and co-simulation; a dict for JSON."""
    from circuits.registry import get_block
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS, cosimulated
    from cosim.cosimulation import harness
    from cosim.paths import energy_levers_path, golden_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    golden = json.loads(golden_path().read_text())
    sums = {"golden": sum_x_per_sample(np.asarray(golden["x_pixels"], float) / float(golden["pixel_scale"]))}
    inputs = COSIM_INPUTS if locate_if_any(mnist) is not None else ()
    stream = source = None
    if inputs:
        from cosim.training.mnist import load_dataset

        sums["train"] = sum_x_per_sample(load_dataset(mnist).x_train)
        stream, _ = harness.load_stream(harness.CosimConfig(
            neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=inputs, start=COSIM_ITERATIONS[0],
            stop=COSIM_ITERATIONS[1]), mnist)
        source = "reference training on MNIST (paper setup, 200 epochs for w_max)"
    levers_path = energy_levers_path()
    levers = json.loads(levers_path.read_text()) if levers_path else None
    points = []
    for i, (standby, t_sample) in enumerate(STANDBY_POINTS, 1):
        log(f"[{i}/{len(STANDBY_POINTS)}] standby {standby * 1e6:g} uA: tuning ...")
        values = tuned(engine, {"i_standby": standby})
        power = power_split(engine, values)
        # the line's load per cell is measured at the block's default point and used for the others (the same
        # devices; the standby moves their bias a little: the gates' cgg is measured at each)
        line = (equivalent_line_c_per_cell_F(engine, values, log) if i == 1 else
                {k: v for k, v in points[0]["line"].items() if k != "node_line"})
        c_cell = line["c_per_cell_F"]
        point = {"i_standby_A": standby, "t_sample_s": t_sample,
                 "tuned": {k: values[k] for k in ("k_steer", "v_trim_steer", "i_trim_steer", "i_trim_bias")},
                 "bench": _bench(engine, values), "power": power,
                 "gates_cgg_per_cell_F": line_capacitance_per_cell_F(engine, values),
                 "line": {**line, "node_line": node_line_rows(engine, values, c_cell, log)},
                 "node_energy_J": {name: {"mean": node_energy_J(power, s["mean"], t_sample),
                                          "max": node_energy_J(power, s["max"], t_sample)} for name, s in sums.items()}}
        if stream is not None:
            log("  co-simulating (inputs 300, 400) ...")
            loaded = {**values, "c_dw_line": node_line_F(c_cell, len(inputs))}
            point["cosim"] = {f"{t * 1e9:g}ns": cosimulated(engine, loaded, stream, t) for t in (1e-9, 0.5e-9)}
        points.append(point)
    designed = None
    if levers is not None:
        row = levers["rows"][0]
        designed = {"energy_per_node_sample_J_at_1ns": row["energy_per_node_sample_J"] * 1e-9 / levers["t_sample_s"],
                    "cosim_1ns": {k: v for k, v in row.items() if k.startswith("cosim_i_write_nrmse")}}
    return {"points": points, "sum_x": sums, "stream_source": source,
            "follower_A": get_block("opfree_feedback").schema["i_dw_buf"].default,
            "as_designed": designed, "target_J": 5e-12, "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.steering_feedback --out docs/results/steering_feedback "
                          "--mnist ../shared/data/mnist"}


def table_markdown(table: dict) -> str:
    """The study as a page: one table per design point, then the node's energy."""
    pj, ns, ua = 1e12, 1e9, 1e6
    lines = ["# opfree_feedback with steering input cells (input_stage 1)", "",
             "Each design point tuned first (k_steer, the shared offset trims); nominal devices, 27 C.", "",
             "| standby per pair | for T | k_steer | DC error bias / inputs (% FS) | write at x = 0 (% FS) | 1 % settling "
             "(ns) | shared part (followers at " + f"{table['follower_A'] * 1e3:g} mA) | a cell's standby | a cell per unit "
             "x | line load per cell (settling-equivalent; the gates' cgg) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for p in table["points"]:
        b, w = p["bench"], p["power"]
        lines.append(f"| {p['i_standby_A'] * ua:g} uA | {p['t_sample_s'] * ns:g} ns | {p['tuned']['k_steer']:.4g} | "
                     f"{b['bias_max_error_pct_fs']:.2f} / {b['inputs_max_error_pct_fs']:.2f} | "
                     f"{b['write_at_x0_pct_fs']:.3f} | {b['settling_1pct_fs_s'] * ns:.2f} | {w['shared_W'] * 1e3:.3f} mW | "
                     f"{w['cell_standby_W'] * 1e6:.2f} uW | {w['cell_per_unit_x_W'] * 1e6:.2f} uW | "
                     f"{p['line']['c_per_cell_F'] * 1e15:.2f} fF ({p['gates_cgg_per_cell_F'] * 1e15:.2f} fF) |")
    lines += ["", "The dw line: 1 % settling in the testbench (hold 10 ns) with real cells on it or the settling-equivalent "
              f"capacitance lumped (followers at {LUMP_FOLLOWER_A * ua:g} uA, where the cells' load dominates; measured at "
              f"the first point, used for the others), then the node's {NODE_CELLS}-cell line lumped:", "",
              "| standby | line | followers | 1 % settling (ns) | DC error inputs (% FS) | checks |", "|---|---|---|---|---|---|"]

    def row(p, what, follower_A, r):
        return (f"| {p['i_standby_A'] * ua:g} uA | {what} | {follower_A * 1e3:g} mA | {r['settling_1pct_fs_s'] * ns:.2f} | "
                f"{r['inputs_max_error_pct_fs']:.2f} | {'pass' if r['checks_pass'] else 'FAIL'} |")

    for i, p in enumerate(table["points"]):
        ln = p["line"]
        # the line's load per cell is measured at the first (default) point only; the others use it
        for key, label in (("matched_at", "matched"), ("check", "check")) if i == 0 else ():
            for kind in ("real", "lumped"):
                lines.append(row(p, f"{ln[key]['cells']} cells, {kind} ({label})", ln["follower_A"], ln[key][kind]))
        for r in ln["node_line"]:
            lines.append(row(p, f"{NODE_CELLS} cells, lumped ({r['c_dw_line_F'] * 1e12:.2f} pF)", r["i_dw_buf_A"], r))
    if any("cosim" in p for p in table["points"]):
        lines += ["", f"Co-simulated ({table['stream_source']}; iterations 0-50, 0.5 ns pulses, the node's line lumped "
                  f"on the dw line, followers at {table['follower_A'] * 1e3:g} mA), i_write NRMSE:", "",
                  "| standby | T | bias | input 300 | input 400 | feedback's co-simulated energy per sample (2 cells) |",
                  "|---|---|---|---|---|---|"]
        for p in table["points"]:
            for t, c in p.get("cosim", {}).items():
                lines.append(f"| {p['i_standby_A'] * ua:g} uA | {t} | {c['cosim_i_write_nrmse_bias']:.4f} | "
                             f"{c['cosim_i_write_nrmse_input_300']:.4f} | {c['cosim_i_write_nrmse_input_400']:.4f} | "
                             f"{c['cosim_feedback_energy_per_sample_J'] * pj:.3g} pJ |")
        if table["as_designed"]:
            d = table["as_designed"]["cosim_1ns"]
            lines.append(f"| as designed (Gilbert and transconductor) | 1 ns | {d['cosim_i_write_nrmse_bias']:.4f} | "
                         f"{d['cosim_i_write_nrmse_input_300']:.4f} | {d['cosim_i_write_nrmse_input_400']:.4f} | |")
    lines += ["", f"A node's feedback per sample ({NODE_CELLS} cells; sum_m x_m mean / largest over the samples), against "
              f"issue 19's {table['target_J'] * pj:g} pJ for everything:", "",
              "| standby | T | stream | sum x (mean / max) | feedback per node and sample, mean / max |", "|---|---|---|---|---|"]
    for p in table["points"]:
        for name, e in p["node_energy_J"].items():
            s = table["sum_x"][name]
            lines.append(f"| {p['i_standby_A'] * ua:g} uA | {p['t_sample_s'] * ns:g} ns | {name} ({s['samples']} samples) | "
                         f"{s['mean']:.1f} / {s['max']:.1f} | **{e['mean'] * pj:.2f}** / {e['max'] * pj:.2f} pJ |")
    if table["as_designed"]:
        e = table["as_designed"]["energy_per_node_sample_J_at_1ns"]
        lines.append(f"| as designed | 1 ns (0.5 ns: half) | | | {e * pj:.0f} pJ |")
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"steering_feedback.json": to_json(table) + "\n",
            "steering_feedback.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "steering_feedback.json and steering_feedback.md",
                             steering_feedback, files)


if __name__ == "__main__":
    sys.exit(main())
