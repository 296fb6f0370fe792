"""Steering cells gated by look-ahead (opfree_feedback ``standby_gate`` 1): a cell's standby is off wherever its
pixel is 0 now and in the next ``standby_lookahead`` samples, and its output reaches the write pin only where its
pixel is above 0 (a second switch grounds it otherwise). The standby was the largest term of the steering cells'
node energy (784 cells x 2 pairs at every sample, docs/results/steering_feedback), while an MNIST image lights
142 of its 784 pixels on the golden stream's mean (151 on the training subset's).

Measured, nominal devices at 27 C, at the steering study's two design points with their tuned values, and at
:data:`WIDE_MIRROR` (the cells' PMOS mirror four times as wide, for mismatch; tuned here), each gated and ungated
alike (the cells are the same devices up to their output switches; the trims are solved ungated:
cosim.characterize.opfree_feedback.solve_steering_trims):

1. the block's characterization with gating (DC error over the (y, Y, x) grid, 1 % settling, write at x = 0, where
   the gated cell's output is grounded);
2. power by operating points at y = 0, Y = 0: the shared part, a biased cell (x = 0, its output grounded), an off
   cell (its x pin at X_OFF_CODE), a cell per unit x;
3. the switches' gate capacitance (BSIM4 cgg at their operating points), for the energy of a toggle; and a cell's
   wake-up from a long dark (the operating point's off state), with and without the standby it keeps while off;
4. the co-simulation (with MNIST: inputs 300 and 400, iterations 0-50, 0.5 ns pulses) at 1 ns and 0.5 ns per
   sample, the node's line lumped on the dw line as in the steering study;
5. the streams' counts per sample (golden, and with MNIST the training subset as stored and shuffled): cells biased
   (the look-ahead), cells connected (x > 0), toggles of each;
6. the node: (P_shared + n_biased P_biased + (784 - n_biased) P_off + P_x sum_m x_m) T + toggles E_toggle.

    python -m cosim.circuit_training.standby_gating --out docs/results/standby_gating [--mnist DIR]

writes standby_gating.json and standby_gating.md. Without MNIST there is no co-simulation of the inputs and no
training-subset count.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from cosim.circuit_training.steering_feedback import NODE_CELLS
#: The look-aheads counted on the streams (samples); the block's default is the one simulated.
LOOKAHEADS = (1, 2)
#: A toggle charges one switch gate from vss to vdd (its complement discharges): C_gg V^2 from the supply; the driver's
#: own output and wire are taken equal to the gate it drives (DRIVER_FACTOR 2). An enable toggle (the DAC's standby
#: switched on or off) is counted alike, as one more switch of the same size.
DRIVER_FACTOR = 2.0
#: The mismatch-tolerant point: the cells' PMOS mirror four times as wide (sigma(V_T) halved), the standby that keeps
#: it as fast as the default's (8 uA; 3 uA leaves its wider node slow), each at these sample times. Ungated, its
#: standby on all 784 cells would cost 2.7x the default's; gated, only the biased cells pay it.
WIDE_MIRROR = {"w_st_p": 4e-6, "i_standby": 8e-6}
WIDE_MIRROR_NAME = "mirror 4 um, 8 uA standby"
WIDE_MIRROR_T_S = (1e-9, 0.5e-9)
#: The line followers' bias diode at 1/8 of their current (opfree_feedback buf_bias_ratio): the same sink currents, a
#: third of the shared part's 3 mA of follower bias saved; measured beside each gated point.
BUF_BIAS_RATIO = 8.0
#: Seed of the shuffled training order (the reference trains on a shuffled order each epoch).
SHUFFLE_SEED = 0
LEAVES_OUT = (
    "the tails, the standby and its enable are ideal x-controlled sources (an x-coded current DAC with an enable: its "
    "branch mismatch and settling are not simulated; its current is counted, its enable's toggles as one switch each)",
    "the switches' gate drivers are ideal rail-to-rail sources through r_st_sw_drive (their energy is counted from "
    f"the switches' cgg, x {DRIVER_FACTOR:g} for the driver itself); the controller that reads the input stream "
    "ahead is not counted",
    "the dw line's load in the co-simulation stays that of 784 biased cells (an off cell loads it a little less: "
    "measured here, the line of the heaviest gated sample is checked at the block's followers)",
    "mismatch (nominal devices here; the calibrated Monte-Carlo of the gated cells is in docs/results/feedback_mc/)",
    "the read path (ideal current source), clocking and control",
)


def stream_counts(x, lookahead: int) -> dict:
    """Per sample, over the samples (rows of x: the 784 pixel inputs in [0, 1]) in this order: the cells biased
    (x > 0 now or in the next ``lookahead`` samples), the cells connected (x > 0), and the toggles of each from the
    sample before (the first sample counts from all off); means and largest."""
    from circuits.feedback_contract import X_OFF_CODE, x_pin_codes

    x = np.asarray(x, float)
    codes = x_pin_codes({"standby_gate": 1, "standby_lookahead": lookahead}, x)
    biased, connected = codes > X_OFF_CODE, x > 0

    def toggles(state):
        return np.count_nonzero(np.diff(np.vstack([np.zeros_like(state[:1]), state]), axis=0), axis=1)

    out = {"samples": int(x.shape[0]), "lookahead": lookahead}
    for name, per in (("biased", biased.sum(axis=1)), ("connected", connected.sum(axis=1)),
                      ("enable_toggles", toggles(biased)), ("connect_toggles", toggles(connected)),
                      ("sum_x", x.sum(axis=1))):
        out[name] = {"mean": float(np.mean(per)), "max": float(np.max(per))}
    return out


def power_split(engine, values: dict) -> dict:
    """With gating: the shared part, a biased cell (x = 0, output grounded), an off cell (X_OFF_CODE) and a cell per
    unit x (W), from operating points at y = 0, Y = 0."""
    from circuits.feedback_contract import X_OFF_CODE
    from cosim.circuit_training.steering_feedback import _power_W

    one, two = _power_W(engine, values, (0.0,)), _power_W(engine, values, (0.0, 0.0))
    biased = two - one
    return {"shared_W": one - biased, "cell_biased_W": biased,
            "cell_off_W": _power_W(engine, values, (0.0, X_OFF_CODE)) - one,
            "cell_per_unit_x_W": _power_W(engine, values, (1.0,)) - one}


def switch_gate_capacitance_F(engine, values: dict) -> dict:
    """BSIM4 cgg of a cell's two output switches (F): the connect switch on (x = 1), the grounding switch on (x = 0)."""
    from circuits.netlist import Op
    from circuits.registry import get_block
    from cosim.characterize.feedback_writes import offset_circuit

    v = get_block("opfree_feedback").resolve({**values, "n_inputs": 1})
    out = {}
    for name, x, dev in (("connect_on_F", 1.0, "swc"), ("ground_on_F", 0.0, "swd")):
        probe = f"@m.xfb.m_{dev}x1[cgg]"
        op = engine.run(offset_circuit("opfree_feedback", v, (x,)) + f".save all {probe}\n", [Op()])
        out[name] = float(op[probe][0])
    return out


def wake_up_from_dark(engine, values: dict, t_sample_s: float) -> list[dict]:
    """A cell dark for long, then lit: its write (A, y = 0, Y = 0, where the settled write is 0) at the sample point
    (0.9 T) of the first sample its pixel (x = 0.8) is lit, starting from the operating point with its code at
    X_OFF_CODE (the state a cell dark for long drifts to), for each look-ahead of LOOKAHEADS, with no standby kept
    and with the block's standby_keep; Gear's integration (harness.SOLVER_SWITCHED)."""
    from circuits.feedback_contract import X_OFF_CODE
    from circuits.netlist import Tran
    from circuits.registry import get_block
    from cosim.characterize.feedback_writes import offset_circuit
    from cosim.cosimulation.harness import SOLVER_SWITCHED, with_solver

    block = get_block("opfree_feedback")
    T, edge, x_lit = t_sample_s, 0.02 * t_sample_s, 0.8
    rows = []
    for keep in (0.0, block.schema["standby_keep"].default):
        for la in LOOKAHEADS:
            v = block.resolve({**values, "standby_keep": keep, "standby_lookahead": la, "n_inputs": 1})
            t_on, t_lit = 2 * T, (2 + la) * T
            # dark (off from the operating point), biased la samples before the pixel, then lit
            codes = ((0.0, X_OFF_CODE), (t_on, X_OFF_CODE), (t_on + edge, 0.0), (t_lit, 0.0), (t_lit + edge, x_lit),
                     (t_lit + 2 * T, x_lit))
            deck = offset_circuit("opfree_feedback", v, (X_OFF_CODE,), waveforms={1: codes})
            r = engine.run(with_solver(deck + ".save i(vm1)\n", SOLVER_SWITCHED), [Tran(T / 50, t_lit + 2 * T, 0.0, T / 50)])
            rows.append({"standby_keep": keep, "lookahead": la,
                         "write_A": float(np.interp(t_lit + 0.9 * T, np.asarray(r["time"]), np.asarray(r["i(vm1)"])))})
    return rows


def toggle_energy_J(cgg_F: dict, values: dict) -> float:
    """One toggle's energy (J): DRIVER_FACTOR x the larger switch cgg x (vdd - vss)^2."""
    from circuits.registry import get_block

    v = get_block("opfree_feedback").resolve(values)
    return DRIVER_FACTOR * max(cgg_F.values()) * (v["vdd"] - v["vss"]) ** 2


def node_energy_J(power: dict, counts: dict, t_sample_s: float, e_toggle_J: float, cells: int = NODE_CELLS,
                  stat: str = "mean") -> float:
    """A node's gated feedback per sample (J) for a stream's counts (``stat``: their mean or largest, each taken
    alone): the shared part, the biased and the off cells, the x-coded tails, for T; and the toggles."""
    n_biased = counts["biased"][stat]
    static = (power["shared_W"] + n_biased * power["cell_biased_W"] + (cells - n_biased) * power["cell_off_W"]
              + counts["sum_x"][stat] * power["cell_per_unit_x_W"]) * t_sample_s
    return static + (counts["enable_toggles"][stat] + counts["connect_toggles"][stat]) * e_toggle_J


def _bench(engine, values: dict) -> dict:
    from cosim.characterize import characterize
    from cosim.circuit_training.steering_feedback import HOLD_S

    m = characterize("opfree_feedback", engine, {**values, "tb_t_hold": HOLD_S})
    return {k: m.metrics[k] for k in ("bias_max_error_pct_fs", "inputs_max_error_pct_fs", "write_at_x0_pct_fs",
                                      "settling_1pct_fs_s", "k_steer_measured")} | {"checks_pass": m.ok}


def off_cell_line(engine, values: dict, c_on_F: float, biased_max: float, log) -> dict:
    """The dw line's load per switched-off cell (F): the lumped capacitance whose settling matches LUMP_CELLS real off
    cells on weak followers (the steering study's method for biased cells), and the node's line when ``biased_max``
    cells are biased (each c_on_F, the steering study's) and the rest off, at the block's followers."""
    from circuits.feedback_contract import TB_INPUTS
    from cosim.circuit_training import steering_feedback as sf

    weak = {**values, **sf._followers(sf.LUMP_FOLLOWER_A)}
    extra = sf.LUMP_CELLS - TB_INPUTS
    log(f"  the line: {sf.LUMP_CELLS} real cells switched off, then the lumped capacitance that settles alike ...")
    real = _bench(engine, {**weak, "n_dw_loads": extra, "dw_loads_off": 1})
    c_off = sf.lumped_c_matching(engine, weak, extra, real["settling_1pct_fs_s"])
    lumped = _bench(engine, {**weak, "c_dw_line": extra * c_off})
    node_c = (biased_max - TB_INPUTS) * c_on_F + (NODE_CELLS - biased_max) * c_off
    return {"c_off_per_cell_F": c_off, "c_on_per_cell_F": c_on_F, "matched_at": {"cells": sf.LUMP_CELLS,
            "real": real, "lumped": lumped}, "biased_max": biased_max, "node_line_F": node_c,
            "node_line": _bench(engine, {**values, "c_dw_line": node_c})}


def design_points(steering: dict) -> list[dict]:
    """The points gated here: the steering study's two (its tuned values), then WIDE_MIRROR at each of
    WIDE_MIRROR_T_S (tuned here)."""
    from circuits.registry import get_block

    mirror_um = get_block("opfree_feedback").schema["w_st_p"].default * 1e6
    points = [{"name": f"mirror {mirror_um:g} um, {p['i_standby_A'] * 1e6:g} uA standby",
               "overrides": {"i_standby": p["i_standby_A"]},
               "t_sample_s": p["t_sample_s"], "tuned": p["tuned"]} for p in steering["points"]]
    return points + [{"name": WIDE_MIRROR_NAME, "overrides": dict(WIDE_MIRROR), "t_sample_s": t, "tuned": None}
                     for t in WIDE_MIRROR_T_S]


def _cosims(engine, values: dict, stream, c_cell: float) -> dict:
    """The co-simulation at 1 ns and 0.5 ns per sample, the node's line lumped (c_cell per cell not simulated)."""
    from cosim.circuit_training.energy_levers import cosimulated
    from cosim.circuit_training.steering_feedback import node_line_F

    loaded = {**values, "c_dw_line": node_line_F(c_cell)}
    return {f"{t * 1e9:g}ns": cosimulated(engine, loaded, stream, t) for t in (1e-9, 0.5e-9)}


def _node_energies(power: dict, counts: dict, lookahead: int, t_sample_s: float, e_toggle_J: float) -> dict:
    """node_energy_J for every stream's counts at this look-ahead, its mean and largest."""
    return {name: {stat: node_energy_J(power, c[f"{lookahead}"], t_sample_s, e_toggle_J, stat=stat)
                   for stat in ("mean", "max")} for name, c in counts.items()}


def _ungated(engine, values: dict, sums: dict, t_sample_s: float, stream, c_cell: float) -> dict:
    """The same point ungated, measured here alike (bench, power split, node energy, co-simulation)."""
    from circuits.blocks.opfree_feedback import ungated
    from cosim.circuit_training import steering_feedback as sf

    plain = ungated(values)
    power = sf.power_split(engine, plain)
    out = {"bench": _bench(engine, plain), "power": power,
           "node_energy_J": {name: {stat: sf.node_energy_J(power, s[stat], t_sample_s) for stat in ("mean", "max")}
                             for name, s in sums.items()}}
    if stream is not None:
        out["cosim"] = _cosims(engine, plain, stream, c_cell)
    return out


def standby_gating(engine, mnist=None, log=None) -> dict:
    """Every design point, gated and ungated: bench, power, switches, co-simulation, counts, node energy."""
    from circuits.feedback_contract import write_full_scale_A
    from circuits.registry import get_block
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS, tuned
    from cosim.cosimulation import harness
    from cosim.paths import golden_path, steering_feedback_path
    from cosim.training.mnist import load_dataset, locate_if_any

    log = log or (lambda msg: None)
    path = steering_feedback_path()
    if path is None:
        raise FileNotFoundError("docs/results/steering_feedback/steering_feedback.json: the steering study, whose "
                                "tuned points this study gates (python -m cosim.circuit_training.steering_feedback)")
    steering = json.loads(path.read_text())
    lookahead = int(get_block("opfree_feedback").schema["standby_lookahead"].default)
    golden = json.loads(golden_path().read_text())
    xs = {"golden": np.asarray(golden["x_pixels"], float) / float(golden["pixel_scale"])}
    stream = None
    if locate_if_any(mnist) is not None:
        train = load_dataset(mnist).x_train
        xs["train"] = train
        xs["train, shuffled"] = train[np.random.default_rng(SHUFFLE_SEED).permutation(len(train))]
        stream, _ = harness.load_stream(harness.CosimConfig(
            neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=COSIM_INPUTS, start=COSIM_ITERATIONS[0],
            stop=COSIM_ITERATIONS[1]), mnist)
    log("counting the streams ...")
    counts = {name: {f"{la}": stream_counts(x, la) for la in LOOKAHEADS} for name, x in xs.items()}
    sums = {name: c[f"{lookahead}"]["sum_x"] for name, c in counts.items()}
    c_cell = steering["points"][0]["line"]["c_per_cell_F"]
    # the most cells any sample of the streams has biased (the line's heaviest gated load)
    biased_max = max(c[f"{lookahead}"]["biased"]["max"] for c in counts.values())
    line = off_cell_line(engine, {"input_stage": 1, "i_standby": steering["points"][0]["i_standby_A"],
                                  **steering["points"][0]["tuned"]}, c_cell, biased_max, log)
    design, points, tunings = design_points(steering), [], {}
    for i, d in enumerate(design, 1):
        t_sample = d["t_sample_s"]
        log(f"[{i}/{len(design)}] {d['name']}, {t_sample * 1e9:g} ns: tuning, bench, power, switches, co-simulation ...")
        key = json.dumps(d["overrides"], sort_keys=True)
        if d["tuned"] is None and key not in tunings:
            found = tuned(engine, d["overrides"])
            tunings[key] = {k: found[k] for k in ("k_steer", "v_trim_steer", "i_trim_steer", "i_trim_bias")}
        fit = d["tuned"] or tunings[key]
        values = {"input_stage": 1, **d["overrides"], **fit, "standby_gate": 1}
        resolved = get_block("opfree_feedback").resolve(values)
        power = power_split(engine, values)
        cgg = switch_gate_capacitance_F(engine, values)
        e_toggle = toggle_energy_J(cgg, values)
        point = {"name": d["name"], "overrides": d["overrides"], "i_standby_A": values["i_standby"],
                 "t_sample_s": t_sample, "tuned": fit, "lookahead": lookahead,
                 "full_scale_A": write_full_scale_A(resolved), "standby_keep": resolved["standby_keep"],
                 "bench": _bench(engine, values), "power": power, "switch_cgg_F": cgg, "e_toggle_J": e_toggle,
                 "wake_up_from_dark": wake_up_from_dark(engine, values, t_sample),
                 "node_energy_J": _node_energies(power, counts, lookahead, t_sample, e_toggle),
                 "ungated": _ungated(engine, values, sums, t_sample, stream, c_cell)}
        # the same, gated, with the line followers' bias diode at 1/BUF_BIAS_RATIO (the shared part's lever)
        lean = {**values, "buf_bias_ratio": BUF_BIAS_RATIO}
        lean_power = power_split(engine, lean)
        point["with_bias_ratio"] = {
            "buf_bias_ratio": BUF_BIAS_RATIO, "power": lean_power, "bench": _bench(engine, lean),
            "node_energy_J": _node_energies(lean_power, counts, lookahead, t_sample, e_toggle)}
        if stream is not None:
            point["cosim"] = _cosims(engine, values, stream, c_cell)
            point["with_bias_ratio"]["cosim"] = _cosims(engine, lean, stream, c_cell)
        points.append(point)
    return {"points": points, "counts": counts, "lookahead": lookahead, "c_line_per_cell_F": c_cell, "line": line,
            "target_J": steering["target_J"], "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.standby_gating --out docs/results/standby_gating "
                          "--mnist ../shared/data/mnist"}


def table_markdown(table: dict) -> str:
    pj, ns, uw = 1e12, 1e9, 1e6
    la = table["lookahead"]
    lines = ["# Steering cells gated by look-ahead (opfree_feedback standby_gate = 1)", "",
             f"A cell's standby is off where its pixel is 0 now and in the next {la} samples (standby_lookahead); its "
             "output reaches the pin only where its pixel is above 0. The steering study's tuned points "
             "(docs/results/steering_feedback) and a point with the cells' PMOS mirror four times as wide (tuned "
             "here), each measured gated and ungated; nominal devices, 27 C.", "",
             "| point | for T | DC error bias / inputs (% FS) | write at x = 0 (% FS), ungated | 1 % settling (ns) | "
             "shared part | a biased cell | an off cell | a cell per unit x | switch cgg (connect / ground on) | "
             "a toggle |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in table["points"]:
        b, w, c = p["bench"], p["power"], p["switch_cgg_F"]
        lines.append(f"| {p['name']} | {p['t_sample_s'] * ns:g} ns | "
                     f"{b['bias_max_error_pct_fs']:.2f} / {b['inputs_max_error_pct_fs']:.2f} | "
                     f"{b['write_at_x0_pct_fs']:.3f}, {p['ungated']['bench']['write_at_x0_pct_fs']:.3f} | "
                     f"{b['settling_1pct_fs_s'] * ns:.2f} | {w['shared_W'] * 1e3:.3f} mW | "
                     f"{w['cell_biased_W'] * uw:.2f} uW | {w['cell_off_W'] * 1e9:.3g} nW | "
                     f"{w['cell_per_unit_x_W'] * uw:.2f} uW | {c['connect_on_F'] * 1e15:.2f} / "
                     f"{c['ground_on_F'] * 1e15:.2f} fF | {p['e_toggle_J'] * 1e15:.2f} fJ |")
    lines += ["", "A cell dark for long (from the operating point at X_OFF_CODE), then lit at x = 0.8 with y = 0, Y = 0 "
              "(where the settled write is 0): its write at the first lit sample's sample point, % of full scale, for "
              "each look-ahead, with no standby kept while off and with the block's standby_keep:", "",
              "| point | T | " + " | ".join(f"keep {r['standby_keep']:g}, look-ahead {r['lookahead']}"
                                           for r in table["points"][0]["wake_up_from_dark"]) + " |",
              "|---|---|" + "---|" * len(table["points"][0]["wake_up_from_dark"])]
    for p in table["points"]:
        fs = p["full_scale_A"]
        lines.append(f"| {p['name']} | {p['t_sample_s'] * ns:g} ns | " + " | ".join(
            f"{100 * r['write_A'] / fs:.1f}" for r in p["wake_up_from_dark"]) + " |")
    lines += ["", "The streams, per sample (mean / largest; the first sample's toggles count from all off): cells "
              "biased for each look-ahead, connected, toggles:", "",
              "| stream | look-ahead | biased | connected | enable toggles | connect toggles | sum x |",
              "|---|---|---|---|---|---|---|"]
    for name, by_la in table["counts"].items():
        for key, c in by_la.items():
            lines.append(f"| {name} ({c['samples']} samples) | {key} | " + " | ".join(
                f"{c[k]['mean']:.1f} / {c[k]['max']:.0f}" for k in ("biased", "connected", "enable_toggles",
                                                                      "connect_toggles")) +
                f" | {c['sum_x']['mean']:.1f} / {c['sum_x']['max']:.1f} |")
    ln, ns_ = table["line"], 1e9
    lines += ["", f"The dw line with cells switched off: {ln['matched_at']['cells']} real off cells on weak followers "
              f"settle in {ln['matched_at']['real']['settling_1pct_fs_s'] * ns_:.2f} ns, as "
              f"{ln['c_off_per_cell_F'] * 1e15:.2f} fF per cell lumped does ({ln['matched_at']['lumped']['settling_1pct_fs_s'] * ns_:.2f} "
              f"ns), against {ln['c_on_per_cell_F'] * 1e15:.2f} fF for a biased cell (the steering study): switching cells "
              "off hardly lightens the line (both are far above the gates' own cgg; the followers stay as they are). "
              f"The heaviest gated sample ({ln['biased_max']:.0f} cells biased, the rest off: "
              f"{ln['node_line_F'] * 1e12:.2f} pF on each line) settles in {ln['node_line']['settling_1pct_fs_s'] * ns_:.2f} "
              f"ns at the block's followers ({'checks pass' if ln['node_line']['checks_pass'] else 'checks FAIL'}); "
              "the co-simulations below lump the 784 biased cells' line (more).", ""]
    if any("cosim" in p for p in table["points"]):
        lines += ["", "Co-simulated i_write NRMSE (reference training on MNIST, iterations 0-50, 0.5 ns pulses, the "
                  f"node's line lumped on the dw line, {table['c_line_per_cell_F'] * 1e15:.2f} fF per cell; Gear's "
                  "integration for the switched cells, harness.SOLVER_SWITCHED), gated against ungated:", "",
                  "| point | T | bias | input 300 | input 400 | input 300, ungated | input 400, ungated | inputs, gated, "
                  f"bias diode at 1/{BUF_BIAS_RATIO:g} |", "|---|---|---|---|---|---|---|---|"]
        seen = set()
        for p in table["points"]:
            for t, c in p.get("cosim", {}).items():
                if (p["name"], t) in seen:  # a design point listed at two sample times is co-simulated alike
                    continue
                seen.add((p["name"], t))
                u = p["ungated"]["cosim"][t]
                lines.append(f"| {p['name']} | {t} | {c['cosim_i_write_nrmse_bias']:.4f} | "
                             f"{c['cosim_i_write_nrmse_input_300']:.4f} | {c['cosim_i_write_nrmse_input_400']:.4f} | "
                             f"{u['cosim_i_write_nrmse_input_300']:.4f} | {u['cosim_i_write_nrmse_input_400']:.4f} | "
                             + " / ".join(f"{p['with_bias_ratio']['cosim'][t][k]:.4f}" for k in (
                                 "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400")) + " |")
    lines += ["", f"A node's feedback per sample ({NODE_CELLS} cells, look-ahead {la}; mean / the largest of each count "
              f"taken alone), against issue 19's {table['target_J'] * pj:g} pJ for everything:", "",
              "| point | T | stream | ungated, mean / max | gated, mean / max | gated, the followers' bias diode at "
              f"1/{BUF_BIAS_RATIO:g} (shared part {table['points'][0]['with_bias_ratio']['power']['shared_W'] * 1e3:.3f} "
              "mW), mean / max |", "|---|---|---|---|---|---|"]
    for p in table["points"]:
        for name, e in p["node_energy_J"].items():
            u, b = p["ungated"]["node_energy_J"][name], p["with_bias_ratio"]["node_energy_J"][name]
            lines.append(f"| {p['name']} | {p['t_sample_s'] * ns:g} ns | {name} | {u['mean'] * pj:.2f} / "
                         f"{u['max'] * pj:.2f} pJ | {e['mean'] * pj:.2f} / {e['max'] * pj:.2f} pJ | "
                         f"**{b['mean'] * pj:.2f}** / {b['max'] * pj:.2f} pJ |")
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"standby_gating.json": to_json(table) + "\n", "standby_gating.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "standby_gating.json and standby_gating.md", standby_gating,
                             files)


if __name__ == "__main__":
    sys.exit(main())
