"""What the steering input writes need for i_write NRMSE <= 0.10 at 1 ns per sample, on the realistic read path.

At the complementary-tails design point (docs/results/complementary_tails) the inputs' NRMSE is 0.16 / 0.11 at 1 ns
and 0.18 / 0.31 at 0.5 ns, co-simulated on the ideal read path. Probed node by node, three lags make it up, in this
order along the path:

1. The current neuron's input node. On the ideal read path at the paper's 1 mV the golden stream's w_max (21.5)
   sizes r_in at 646 kOhm, so the input node's own device capacitance alone is a pole of about 1 ns: at iteration 1,
   y reaches -0.595 of the analytic -0.878 at 0.9 T. A virtual ground that delivers K times eq. 7's current per unit
   z (``ReadPath.neuron_gain``, docs/read_path.md) sizes r_in at 646 kOhm / K, the same input swing with a K times
   faster pole.
2. The neuron's outputs: r_load (50 kOhm) on c_load (5 fF with parasitics) and the feedback's followers. Halving
   r_load with twice the tail current and a pair twice as wide keeps the pair's current density, so its gm/I_D,
   lambda_I (r_in gm/I_D) and A (I_tail r_load) are the same, and the pole is about twice as fast.
3. The dw line. A cell's steering pair loads each line by its own width: 8.72 fF at 4 um, 2.14 fF at 1 um (each
   measured as the steering study measures it: the lumped capacitance that settles like 32 real cells), while the
   pair's gain k_steer hardly moves (0.108 to 0.100), so the cells' tails, and their power, hardly grow. A line four
   times lighter lets the followers run at half their current.

:data:`STEPS` takes them one by one, each on top of the last, from the design point; every step is co-simulated at
1 ns and 0.5 ns per sample on the realistic read path (norton column, row gating, the neuron's parasitics, the
noiseless ideal virtual ground: :func:`cosim.circuit_training.front_end_floor.realistic_read`), with MNIST (inputs
300 and 400, iterations 0-50, 0.5 ns pulses, the node's line lumped). Each feedback point is tuned first and
measured as the complementary-tails study measures its points (bench, power, wake-up, the node's feedback on the
gating study's streams). The node's total puts in the node budget's learning-noise read side (its one-transistor
front end), the co-simulated neuron, and the virtual ground's output branch estimated (class A at the stream's
largest neuron current: not simulated).

Then the read noise: the design point and the last step with the noise of the front-end floor's 1 ns optimum (its
V_source and front-end e_n, the noise a read within NRMSE 0.10 may have) over CHECK_SEEDS seeds, and the last step at
the larger read voltages of QUIETER_V_SOURCES_V with that e_n: a faster neuron passes more of the noise. Last, both
points on LATER_WINDOWS of the same epoch, where the network has learned and the input writes are small, and the last
step on the last of them at SETTLED_T_SAMPLE_S, which separates settling from static error.

    python -m cosim.circuit_training.input_nrmse --out docs/results/input_nrmse [--mnist DIR]

writes input_nrmse.json and input_nrmse.md (about 5 min here). It needs MNIST (the inputs' streams).
"""

from __future__ import annotations

import json
import sys

import numpy as np

#: Issue 19's write target, the sample times measured and the neuron gain of the read's first step.
NRMSE_TARGET = 0.10
T_SAMPLES_S = (1e-9, 0.5e-9)
NEURON_GAIN = 16.0
#: The neuron at twice its tail current, half its load resistors and twice its pair's width (the current neuron's
#: defaults are 5 uA, 50 kOhm, 1 um): the same current density, so the same gm/I_D, lambda_I and A = I_tail r_load.
FAST_NEURON = {"i_bias": 10e-6, "r_load": 25e3, "w_in": 2e-6}
#: The steps, each on top of the last from the complementary design point: (name, {"neuron_gain": K,
#: "neuron": current_neuron overrides, "feedback": opfree_feedback overrides}).
STEPS = (
    ("the complementary design point", {}),
    (f"neuron gain {NEURON_GAIN:g}", {"neuron_gain": NEURON_GAIN}),
    ("+ neuron tail 10 uA, r_load 25 kOhm, pair 2 um", {"neuron": FAST_NEURON}),
    ("+ steering pairs 1 um", {"feedback": {"w_st": 1e-6}}),
    ("+ followers at 0.5 mA", {"feedback": {"i_dw_buf": 0.5e-3}}),
)
#: The committed calibrated Monte-Carlo of the last step's feedback (cosim.paths.FEEDBACK_MC_VARIANTS key).
MC_VARIANT = "steering_complementary_fast_gated_calibrated"
#: Noise seeds of the read-noise check.
CHECK_SEEDS = 10
#: Quieter reads the last step is checked at as well (V): the optimum's e_n at a larger read voltage.
QUIETER_V_SOURCES_V = (0.3, 0.4)
#: Later windows of the same epoch (iterations [a, b)) the design point and the last step are co-simulated on too, at
#: 1 ns: the golden window's writes are its first, largest ones; later the network has learned and they are smaller.
LATER_WINDOWS = ((50, 100), (100, 150))
#: The sample time the last step is run at on the last later window too (s): long enough for every stage to settle, so
#: what is left is the circuits' static error.
SETTLED_T_SAMPLE_S = 5e-9
LEAVES_OUT = (
    "the virtual ground is ideal: its current gain into the neuron (neuron gain) costs no power in the simulation; "
    "its output branch is estimated (class A at the stream's largest neuron input current), not designed",
    "everything the complementary-tails study leaves out (docs/results/complementary_tails), the x-coded tails as "
    "ideal sources among it",
    "mismatch (nominal devices; the last step's calibrated Monte-Carlo is in docs/results/feedback_mc/) and "
    "temperature (27 C)",
    "the read noise in the steps' NRMSE (the noise check gives it apart); the read side's energy is the node budget's "
    "learning-noise row, a different read from the noise check's",
)


def cumulative_steps() -> list[dict]:
    """STEPS as the points they name: {"name", "neuron_gain", "neuron", "feedback"}, each on top of the last from
    the design point (its standby)."""
    from cosim.circuit_training.complementary_tails import DESIGN_STANDBY_A

    point = {"neuron_gain": 1.0, "neuron": {}, "feedback": {"i_standby": DESIGN_STANDBY_A}}
    out = []
    for name, step in STEPS:
        point = {"neuron_gain": step.get("neuron_gain", point["neuron_gain"]),
                 "neuron": {**point["neuron"], **step.get("neuron", {})},
                 "feedback": {**point["feedback"], **step.get("feedback", {})}}
        out.append({"name": name, **point})
    return out


def line_c_per_cell_F(engine, overrides: dict, gating: dict, log) -> float:
    """Each dw line's load per cell (F) at the cells of ``overrides``: the gating study's (committed) at the block's
    default pair, else measured (steering_feedback.equivalent_line_c_per_cell_F on the tuned, ungated cell)."""
    from circuits.blocks.opfree_feedback import GATING_PARAMS
    from circuits.registry import get_block
    from cosim.circuit_training.steering_feedback import equivalent_line_c_per_cell_F, tuned

    default_w = get_block("opfree_feedback").schema["w_st"].default
    if overrides.get("w_st", default_w) == default_w:
        return gating["c_line_per_cell_F"]
    cell = tuned(engine, {"complementary_tails": 1, **{k: v for k, v in overrides.items() if k not in GATING_PARAMS}})
    return equivalent_line_c_per_cell_F(engine, cell, log)["c_per_cell_F"]


def feedback_values(feedback: dict, tuned: dict, c_line_per_cell_F: float) -> dict:
    """opfree_feedback's values at a step: the complementary study's gated cells with ``feedback`` and their ``tuned``
    gain and trims, the node's line lumped on the dw line (its cells but the co-simulated ones)."""
    from cosim.circuit_training.complementary_tails import gated_values
    from cosim.circuit_training.steering_feedback import node_line_F

    return {**gated_values(feedback, tuned), "c_dw_line": node_line_F(c_line_per_cell_F)}


def largest_neuron_current_A(stream: dict, neuron_gain: float) -> float:
    """The largest current the virtual ground delivers into the neuron on this stream (A): neuron_gain times the
    stream's I_read at the paper's 1 mV (the scale the virtual ground restores, ReadPath.front_end_current_gain)."""
    return neuron_gain * float(np.max(np.abs(stream["I_read_A"])))


def cosimulated(engine, point: dict, values: dict, stream: dict, t_sample_s: float, read=None) -> dict:
    """One step at one sample time: energy_levers.cosim_metrics with the floor, y's NRMSE and the neuron's energy
    per sample; ``read`` default the noiseless realistic read at the point's neuron gain."""
    from cosim.circuit_training.energy_levers import cosim_config, cosim_metrics
    from cosim.circuit_training.front_end_floor import realistic_read
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    config = cosim_config(values, COSIM_INPUTS, t_sample_s, read or realistic_read(point["neuron_gain"]),
                          point["neuron"])
    result = harness.run(config, engine, stream=stream)
    return {**cosim_metrics(result, floor=True), "cosim_y_nrmse": result.metrics["y"]["nrmse"],
            "cosim_neuron_energy_per_sample_J": result.energy["per_sample_mean_J"]["neuron"],
            "r_in_ohm": result.neuron_values["r_in"],
            "neuron_supply_span_V": result.neuron_values["vdd"] - result.neuron_values["vss"]}


def noise_check(engine, point: dict, values: dict, stream: dict, floor_fe: dict, v_source_V: float | None = None) -> dict:
    """``point`` at 1 ns with the read noise of the front-end floor's 1 ns optimum (its front-end e_n, and its V_source
    unless ``v_source_V`` is given) at the point's neuron gain, over CHECK_SEEDS seeds: each seed's bias and input
    NRMSE, their mean and spread, and the read side's energy (the cells' read co-simulated, the front end's bound at
    that e_n from the floor)."""
    from cosim.circuit_training import front_end_floor as ff
    from cosim.circuit_training.energy_levers import cosim_config, cosim_metrics
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    t = T_SAMPLES_S[0]
    best = ff.headline(floor_fe, t)
    v_source = best["v_source_V"] if v_source_V is None else v_source_V
    read = ff.realistic_read(point["neuron_gain"], v_source_V=v_source, noise=True,
                             front_end_e_n_V_per_rtHz=best["e_n_V_per_rtHz"])
    runs, _ = harness.run_seeds(cosim_config(values, COSIM_INPUTS, t, read, point["neuron"]), engine, stream,
                                CHECK_SEEDS)
    per_seed = [cosim_metrics(r) for r in runs]
    keys = ["cosim_i_write_nrmse_bias", *(f"cosim_i_write_nrmse_input_{k}" for k in COSIM_INPUTS)]
    return {"step": point["name"], "t_sample_s": t, "v_source_V": v_source,
            "e_n_V_per_rtHz": best["e_n_V_per_rtHz"], "neuron_gain": point["neuron_gain"], "seeds": CHECK_SEEDS,
            "per_seed": [{k: s[k] for k in keys} for s in per_seed],
            "mean": {k: float(np.mean([s[k] for s in per_seed])) for k in keys},
            "std": {k: float(np.std([s[k] for s in per_seed], ddof=1)) for k in keys},
            "y_nrmse_mean": float(np.mean([r.metrics["y"]["nrmse"] for r in runs])),
            "read_J": float(runs[0].energy["per_sample_mean_J"]["read"]), "front_end_bound_J": best["e_front_end_J"]}


def window_check(engine, point: dict, values: dict, window: tuple[int, int], mnist,
                 t_sample_s: float = T_SAMPLES_S[0]) -> dict:
    """``point`` at ``t_sample_s`` (default 1 ns) on the noiseless realistic read over another window of iterations:
    each write's NRMSE, the analytic range it is normalised by, its RMS error (A) and, for the inputs, the samples
    where the pixel is lit."""
    import dataclasses

    from cosim.circuit_training.energy_levers import cosim_config, shared_path_floor
    from cosim.circuit_training.front_end_floor import realistic_read
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    config = dataclasses.replace(cosim_config(values, COSIM_INPUTS, t_sample_s, realistic_read(point["neuron_gain"]),
                                              point["neuron"]), start=window[0], stop=window[1])
    result = harness.run(config, engine, mnist=mnist)
    writes = {"bias": ("i_write_analytic_A", "i_write_circuit_A", "i_write")}
    writes.update({f"input_{k}": (f"i_write_input_{k}_analytic_A", f"i_write_input_{k}_circuit_A", f"i_write_input_{k}")
                   for k in COSIM_INPUTS})
    out = {"step": point["name"], "iterations": list(window), "t_sample_s": t_sample_s}
    for name, (analytic, circuit, metric) in writes.items():
        a = np.array([s[analytic] for s in result.samples])
        c = np.array([s[circuit] for s in result.samples])
        out[name] = {"nrmse": result.metrics[metric]["nrmse"], "range_A": float(np.ptp(a)),
                     "rms_error_A": float(np.sqrt(np.mean((c - a) ** 2))), "lit": int(np.count_nonzero(a))}
    for k in COSIM_INPUTS:
        out[f"input_{k}"]["shared_path_floor"] = shared_path_floor(result.samples, k)
    return out


def node_total_J(fb_node_J: float, others_J: float, neuron_J: float, branch_J: float) -> float:
    """The node's total per sample (J): its feedback, the node budget's read side (learning-noise row, less its
    neuron), the co-simulated neuron and the virtual ground's estimated output branch."""
    return fb_node_J + others_J + neuron_J + branch_J


def input_nrmse(engine, mnist=None, log=None) -> dict:
    """Every step of STEPS at both sample times, the noise check, and what each costs; a dict for input_nrmse.json."""
    from circuits.errors import InputError
    from cosim.circuit_training import complementary_tails as ct
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.node_budget import TARGET_J, committed_study
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS, node_line_F
    from cosim.cosimulation import harness
    from cosim.paths import front_end_floor_path, node_budget_path, standby_gating_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    if locate_if_any(mnist) is None:
        raise InputError("the study co-simulates the inputs' writes: give --mnist DIR (or set MNIST_DIR)", "mnist")
    gating = committed_study(standby_gating_path, "standby-gating study")
    budget = committed_study(node_budget_path, "node budget")
    floor_fe = committed_study(front_end_floor_path, "front-end floor")
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=T_SAMPLES_S[0], inputs=COSIM_INPUTS,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist)
    learning = {p["t_sample_s"]: p for p in budget["points"] if p["point"].startswith("learning noise")}
    others = {t: p["without_feedback_J"] - p["terms"]["neuron"]["energy_J"] for t, p in learning.items()}
    feedback_points: dict[str, dict] = {}
    steps = []
    for i, point in enumerate(cumulative_steps(), 1):
        key = json.dumps(point["feedback"], sort_keys=True)
        if key not in feedback_points:
            log(f"[{i}/{len(STEPS)}] {point['name']}: the feedback point (tuning, bench, power, wake-up) ...")
            c_cell = line_c_per_cell_F(engine, point["feedback"], gating, log)
            ctx = {"counts": gating["counts"], "c_line_F": node_line_F(c_cell),
                   "others": others, "stream": None}
            feedback_points[key] = {"c_line_per_cell_F": c_cell,
                                    **ct.measure(engine, point["feedback"], T_SAMPLES_S, ctx)}
        fb = feedback_points[key]
        values = feedback_values(point["feedback"], fb["tuned"], fb["c_line_per_cell_F"])
        row = {**point, "feedback_tuned": fb["tuned"], "c_line_per_cell_F": fb["c_line_per_cell_F"],
               "bench": fb["bench"], "bench_node_line": fb["bench_node_line"], "power": fb["power"], "by_t": {}}
        for t in T_SAMPLES_S:
            log(f"[{i}/{len(STEPS)}] {point['name']}: co-simulating at {t * 1e9:g} ns ...")
            c = cosimulated(engine, point, values, stream, t)
            node = fb["by_t"][f"{t * 1e9:g}ns"]["node_energy_J"]
            fb_node = node["golden"]["mean"]
            branch = largest_neuron_current_A(stream, point["neuron_gain"]) * c["neuron_supply_span_V"] * t
            row["by_t"][f"{t * 1e9:g}ns"] = {
                "cosim": c, "node_energy_J": node, "read_side_J": others[t],
                "neuron_J": c["cosim_neuron_energy_per_sample_J"], "vg_output_branch_J": branch,
                "node_total_J": node_total_J(fb_node, others[t], c["cosim_neuron_energy_per_sample_J"], branch)}
            log(f"  inputs {c['cosim_i_write_nrmse_input_300']:.3f} / {c['cosim_i_write_nrmse_input_400']:.3f}, "
                f"node {row['by_t'][f'{t * 1e9:g}ns']['node_total_J'] * 1e12:.2f} pJ")
        steps.append(row)
    checks = []
    for row, v_source in ((steps[0], None), (steps[-1], None), *((steps[-1], v) for v in QUIETER_V_SOURCES_V)):
        log(f"the read noise of the front-end floor's 1 ns optimum: {row['name']}, V_source "
            f"{'the optimum' if v_source is None else f'{v_source:g} V'}, {CHECK_SEEDS} seeds ...")
        values = feedback_values(row["feedback"], row["feedback_tuned"], row["c_line_per_cell_F"])
        checks.append(noise_check(engine, row, values, stream, floor_fe, v_source))
    windows = []
    for row in (steps[0], steps[-1]):
        for window in LATER_WINDOWS:
            log(f"{row['name']} on iterations {window[0]}-{window[1]} ...")
            values = feedback_values(row["feedback"], row["feedback_tuned"], row["c_line_per_cell_F"])
            windows.append(window_check(engine, row, values, window, mnist))
    log(f"{steps[-1]['name']} on iterations {LATER_WINDOWS[-1][0]}-{LATER_WINDOWS[-1][1]} at "
        f"{SETTLED_T_SAMPLE_S * 1e9:g} ns per sample ...")
    windows.append(window_check(engine, steps[-1], feedback_values(steps[-1]["feedback"], steps[-1]["feedback_tuned"],
                                                                   steps[-1]["c_line_per_cell_F"]),
                                LATER_WINDOWS[-1], mnist, SETTLED_T_SAMPLE_S))
    return {"steps": steps, "noise_checks": checks, "windows": windows, "nrmse_target": NRMSE_TARGET,
            "target_J": TARGET_J,
            "largest_neuron_current_per_gain_A": largest_neuron_current_A(stream, 1.0),
            "iterations": list(COSIM_ITERATIONS), "inputs": list(COSIM_INPUTS), "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.input_nrmse --out docs/results/input_nrmse "
                          "--mnist ../shared/data/mnist"}


def cli_args(step: dict, t_sample: str = "1n") -> list[str]:
    """The ``dwcosim cosim`` arguments that run a committed step's co-simulation (the study's own, noiseless realistic
    read) from the command line, without ``--mnist`` and ``--out``."""
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS

    values = feedback_values(step["feedback"], step["feedback_tuned"], step["c_line_per_cell_F"])
    return (["cosim", "--neuron", "current_opfree", "--t-sample", t_sample]
            + [a for k in COSIM_INPUTS for a in ("--input", str(k))]
            + ["--read", "norton", "--front-end", "ideal_virtual_ground", "--neuron-gain", f"{step['neuron_gain']:g}",
               "--row-gating", "--parasitics"]
            + [a for k, v in step["neuron"].items() for a in ("--set-neuron", f"{k}={v!r}")]
            + [a for k, v in values.items() for a in ("--set-feedback", f"{k}={v!r}")])


def meets(c: dict, target: float = NRMSE_TARGET) -> bool:
    """Both inputs' writes within the target."""
    return all(c[f"cosim_i_write_nrmse_input_{k}"] <= target for k in (300, 400))


def best_step(table: dict, t: str = "1ns") -> dict | None:
    """The step with the least node total whose inputs meet the target at ``t``, or None."""
    ok = [s for s in table["steps"] if meets(s["by_t"][t]["cosim"], table["nrmse_target"])]
    return min(ok, key=lambda s: s["by_t"][t]["node_total_J"]) if ok else None


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README: what the input writes reach at 1 ns on the realistic read, at
    what energy, and with the read noise."""
    if table is None:
        return "no committed input-NRMSE study (python -m cosim.circuit_training.input_nrmse)"
    first, last = table["steps"][0], table["steps"][-1]
    words = []
    for t in ("1ns", "0.5ns"):
        a, b = first["by_t"][t]["cosim"], last["by_t"][t]["cosim"]
        words.append(f"at {t.removesuffix('ns')} ns {_inputs(a)} at the design point and {_inputs(b)} after the "
                     f"levers ({last['by_t'][t]['node_total_J'] * 1e12:.2f} pJ per node and sample)")
    noisy = [c for c in table["noise_checks"] if c["step"] == last["name"]]
    quiet = next((c for c in noisy if meets(c["mean"], table["nrmse_target"])), None)
    return ("On the realistic read path (norton, row gating, parasitics; noiseless ideal virtual ground), the steering "
            f"input writes' NRMSE (300 / 400) is {words[0]}; {words[1]}. With the read noise of the front-end floor's "
            f"1 ns optimum (V_source {noisy[0]['v_source_V']:.3g} V, {noisy[0]['seeds']} seeds) the levered point gives "
            f"{_inputs(noisy[0]['mean'])} on average"
            + (f"; a read at {quiet['v_source_V']:g} V brings it to {_inputs(quiet['mean'])}, for a read side of "
               f"{(quiet['read_J'] + quiet['front_end_bound_J']) * 1e12:.0f} pJ" if quiet else "")
            + late_window_words(table) + " (docs/results/input_nrmse). Leaves out: " + "; ".join(table["leaves_out"])
            + ".")


def late_window_words(table: dict) -> str:
    """The last step on the study's last later window, in words: where its inputs' writes are small, against the
    cells' errors."""
    last = table["steps"][-1]["name"]
    w = [w for w in table.get("windows", ()) if w["step"] == last and w["t_sample_s"] == T_SAMPLES_S[0]]
    if not w:
        return ""
    w = w[-1]
    a, b = w["iterations"]
    return (f". On iterations {a}-{b} of the same epoch the inputs' writes span only "
            f"{w['input_300']['range_A'] * 1e9:.0f} / {w['input_400']['range_A'] * 1e9:.0f} nA while the cells err by "
            f"{w['input_300']['rms_error_A'] * 1e9:.0f} / {w['input_400']['rms_error_A'] * 1e9:.0f} nA RMS: NRMSE "
            f"{w['input_300']['nrmse']:.2f} / {w['input_400']['nrmse']:.2f} (the bias write "
            f"{w['bias']['nrmse']:.3f}): the golden window's result does not carry over")


def _inputs(c: dict) -> str:
    return " / ".join(f"{c[f'cosim_i_write_nrmse_input_{k}']:.3f}" for k in (300, 400))


def energy_floor_J(step: dict, t: str) -> float:
    """What a step's node spends at sample time ``t`` ("1ns") before any input cell: the feedback's shared part
    (static power times T) and the read side (J)."""
    t_s = float(t.removesuffix("ns")) * 1e-9
    return step["power"]["shared_W"] * t_s + step["by_t"][t]["read_side_J"]


def energy_floor_words(table: dict) -> str:
    """The last step's energy floor against the target, in words: the node's total less its 784 cells."""
    last = table["steps"][-1]
    parts = []
    for t in last["by_t"]:
        floor = energy_floor_J(last, t)
        left = table["target_J"] - floor
        parts.append(f"{floor * 1e12:.2f} pJ at {t.removesuffix('ns')} ns (shared part "
                     f"{last['power']['shared_W'] * 1e3:.3f} mW x T, read side {last['by_t'][t]['read_side_J'] * 1e12:.2f}"
                     " pJ): " + (f"{-left * 1e12:.2f} pJ over the target before any cell is biased" if left < 0 else
                                 f"{left * 1e12:.2f} pJ left for the cells under the target"))
    return (f"The target is {table['target_J'] * 1e12:g} pJ per node and sample. Without any of its 784 input cells "
            "(and without the neuron and the virtual ground's branch), the last step's node would still spend "
            + "; ".join(parts) + ".")


def table_markdown(table: dict) -> str:
    from cosim.paths import feedback_mc_path

    pj, ns = 1e12, 1e9
    lines = ["# What the steering input writes need for i_write NRMSE <= 0.10 (issue 19)", "",
             "Complementary tails, gated by look-ahead, the followers' bias diode at 1/8 (docs/results/"
             "complementary_tails: its design point, 1 uA standby). Each step on top of the last, co-simulated on the "
             "realistic read path (norton column, row gating, the neuron's parasitics, the noiseless ideal virtual "
             f"ground) with MNIST inputs {' and '.join(str(k) for k in table['inputs'])}, iterations "
             f"{table['iterations'][0]}-{table['iterations'][1]}, 0.5 ns pulses, the node's line lumped; nominal "
             "devices, 27 C; each feedback point tuned first.", "",
             "| step | neuron gain | r_in | line per cell | T | bias NRMSE | y NRMSE | input 300 / 400 | "
             "shared-path floor 300 / 400 | unsettled | node's feedback pJ | node total pJ |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in table["steps"]:
        for t, b in s["by_t"].items():
            c = b["cosim"]
            ok = "**" if meets(c, table["nrmse_target"]) else ""
            lines.append(f"| {s['name']} | {s['neuron_gain']:g} | {c['r_in_ohm'] / 1e3:.1f} kOhm | "
                         f"{s['c_line_per_cell_F'] * 1e15:.2f} fF | {t} | {c['cosim_i_write_nrmse_bias']:.3f} | "
                         f"{c['cosim_y_nrmse']:.3f} | {ok}{_inputs(c)}{ok} | "
                         f"{c['cosim_shared_path_floor_input_300']:.3f} / {c['cosim_shared_path_floor_input_400']:.3f} "
                         f"| {c['cosim_samples_unsettled']} | {b['node_energy_J']['golden']['mean'] * pj:.2f} | "
                         f"{b['node_total_J'] * pj:.2f} |")
    last = table["steps"][-1]
    lines += ["", f"Bold: both inputs within {table['nrmse_target']:g}. The node total is the node's feedback (the "
              "gating study's golden counts), the node budget's learning-noise read side (front end and read, its "
              "one-transistor bound), the co-simulated neuron, and the virtual ground's output branch estimated: class A "
              f"at the stream's largest neuron current ({table['largest_neuron_current_per_gain_A'] * 1e9:.0f} nA "
              "times the neuron gain) across the neuron's supplies, not simulated.", "",
              energy_floor_words(table), "",
              "The feedback points (bench: three cells alone, then with the node's line lumped; the 2.5 ns check is for "
              "5 ns samples):", "",
              "| step | k_steer | DC error bias / inputs (% FS) | write at x = 0 (% FS) | 1 % settling (ns), the "
              "node's line | checks | shared part | a biased cell |", "|---|---|---|---|---|---|---|---|"]
    seen = set()
    for s in table["steps"]:
        key = json.dumps(s["feedback"], sort_keys=True)
        if key in seen:
            continue
        seen.add(key)
        b, n, w = s["bench"], s["bench_node_line"], s["power"]
        lines.append(f"| {s['name']} | {s['feedback_tuned']['k_steer']:.4f} | {b['bias_max_error_pct_fs']:.2f} / "
                     f"{b['inputs_max_error_pct_fs']:.2f} | {b['write_at_x0_pct_fs']:.3f} | "
                     f"{b['settling_1pct_fs_s'] * ns:.2f}, {n['settling_1pct_fs_s'] * ns:.2f} | "
                     f"{'pass' if b['checks_pass'] else 'FAIL'}, {'pass' if n['checks_pass'] else 'FAIL'} | "
                     f"{w['shared_W'] * 1e3:.3f} mW | {w['cell_biased_W'] * 1e6:.2f} uW |")
    lines += ["", "With the read noise of the front-end floor's 1 ns optimum (the ideal virtual ground given its e_n, "
              "at its V_source, then at larger ones; parasitics and row gating as above). The read side is the cells' "
              "read (co-simulated) and the front end's one-transistor bound at that e_n; row gating's switches come on top "
              "(docs/results/row_switches):", "",
              "| step | neuron gain | V_source | e_n | seeds | bias NRMSE mean +- std | input 300 | input 400 | "
              "y NRMSE mean | read side pJ |", "|---|---|---|---|---|---|---|---|---|---|"]
    for c in table["noise_checks"]:
        m, sd = c["mean"], c["std"]
        cell = [f"{m[k]:.3f} +- {sd[k]:.3f}" for k in ("cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300",
                                                          "cosim_i_write_nrmse_input_400")]
        ok = "**" if meets(m, table["nrmse_target"]) else ""
        cell[1:] = [f"{ok}{x}{ok}" for x in cell[1:]]
        lines.append(f"| {c['step']} | {c['neuron_gain']:g} | {c['v_source_V']:.3g} V | "
                     f"{c['e_n_V_per_rtHz'] * 1e9:.3g} nV/rtHz | {c['seeds']} | " + " | ".join(cell)
                     + f" | {c['y_nrmse_mean']:.3f} | {(c['read_J'] + c['front_end_bound_J']) * pj:.1f} |")
    lines += ["", "The design point and the last step on later windows of the same epoch (1 ns, noiseless realistic read). "
              "Each write's NRMSE is its RMS error over its own analytic range on the window; later the network has "
              "learned, the inputs' writes are small, and the errors do not shrink with them:", "",
              "| step | iterations | T | bias NRMSE (range, RMS error) | input 300 | input 400 | shared-path floor "
              "300 / 400 | lit samples 300 / 400 |", "|---|---|---|---|---|---|---|---|"]
    for w in table["windows"]:
        cells = [f"{w[k]['nrmse']:.3f} ({w[k]['range_A'] * 1e9:.0f} nA, {w[k]['rms_error_A'] * 1e9:.1f} nA)"
                 for k in ("bias", "input_300", "input_400")]
        lines.append(f"| {w['step']} | {w['iterations'][0]}-{w['iterations'][1]} | {w['t_sample_s'] * 1e9:g} ns | "
                     + " | ".join(cells) + f" | {w['input_300']['shared_path_floor']:.3f} / "
                     f"{w['input_400']['shared_path_floor']:.3f} | {w['input_300']['lit']} / {w['input_400']['lit']} |")
    lines += ["", f"At {SETTLED_T_SAMPLE_S * 1e9:g} ns per sample every stage settles: what is left there is the circuits' "
              "static error, so the rest of the error at 1 ns is settling. The shared-path floor (a perfect cell on the "
              "run's own bias write) shows how much of it the shared path makes: an input's NRMSE is over its own "
              "range, so where its writes are small against the bias write's, the bias write's error counts that many "
              "times over."]
    mc = feedback_mc_path("opfree_feedback", MC_VARIANT)
    if mc is not None:
        from cosim.circuit_training.studies import mc_yield_words

        run = json.loads(mc.read_text())["montecarlo"][0]
        lines += ["", f"Calibrated Monte-Carlo of the last step's feedback ({last['name']}; 100 draws at 1 x Pelgrom, "
                  "n_inputs 3, ideal trims, each instance calibrated first; docs/results/feedback_mc/, its command in "
                  f"its mc_summary.json): {mc_yield_words(run)}."]
    lines += ["", "The last step at 1 ns from the command line (the same co-simulation):", "",
              f"    dwcosim {' '.join(cli_args(last))} --mnist DIR --out OUT"]
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"input_nrmse.json": to_json(table) + "\n", "input_nrmse.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "input_nrmse.json and input_nrmse.md", input_nrmse, files)


if __name__ == "__main__":
    sys.exit(main())
