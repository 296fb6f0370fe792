"""opfree_feedback's energy levers, measured (issue 19; docs/blocks/opfree_feedback.md).

Issue 19 asks for 5 pJ per output node and sample; the op-amp-free feedback takes 363 pJ (196 copies of
4 inputs each, 1.85 mW a copy, 1 ns). This study lowers its currents step by step, each step on top of the
last, and measures what each step costs: the block's checks (DC error, 1 % settling) and the co-simulated
write NRMSE at 1 ns per sample. Every design point is re-tuned as a designer would before it is measured:
its stage gains (k_write_bias, k_write_x) are re-measured and its output trims (i_trim_bias, i_trim_x)
re-solved, on the nominal circuit at 27 C (no mismatch: the points' yield is not measured).

One more step is measured as the limit: the bias write's transconductor cannot be halved, because its
short-circuit current per unit (Y - y)(1 - y^2) would fall below the write current the divider must pass
(the block refuses it, and the study records the refusal).

Per copy, P(1 input) and P(3 inputs) from the characterization give the shared part P0 and the per-input
part; a node is ``feedback_copies_per_node()`` copies of P0 + 4 inputs, for 1 ns.

Then the fan-out, at the last design point: one dw cell (the shared part) driving F input cells instead of 4,
the extra cells real input cells on its dw node (``n_dw_loads``), measured in the testbench and co-simulated;
a node is then ceil(784 / F) shared parts and 784 input stages.

    python -m cosim.circuit_training.energy_levers --out docs/results/energy_levers [--mnist DIR]

writes energy_levers.json, energy_levers.csv (the design points), energy_levers_fanout.csv (the fan-out)
and energy_levers.md. Without MNIST the co-simulation runs on the golden stream (bias
synapse only: no input NRMSE).
"""

from __future__ import annotations

import io
import sys

import numpy as np

#: Cumulative design points: (name, the overrides on opfree_feedback's defaults).
LEVERS = (
    ("as designed", {}),
    ("x_k pin networks x4 (57 -> 14 uA)", {"x_pin_net_scale": 4.0}),
    ("+ input transconductor tails 40 -> 20 uA", {"x_pin_net_scale": 4.0, "i_gm_x": 20e-6}),
    ("+ input Gilbert cells 34 -> 17 uA (load x2)",
     {"x_pin_net_scale": 4.0, "i_gm_x": 20e-6, "i_bias_x": 17e-6, "r_load_x": 53.2e3}),
    # the doubled Gilbert load raises the input stage's gain 1.4x, which lets its tail be halved again
    ("+ input transconductor tails 20 -> 10 uA",
     {"x_pin_net_scale": 4.0, "i_gm_x": 10e-6, "i_bias_x": 17e-6, "r_load_x": 53.2e3}),
)
#: The step that cannot be taken: the bias transconductor's tail halved (the block refuses it).
LIMIT = ("bias transconductor tail 40 -> 20 uA", {"i_gm_bias": 20e-6})
#: The fan-out study, at the last design point: how many input cells one dw cell drives (today 4 per copy). Each
#: extra cell is a real input cell on the dw node without a write stage (opfree_feedback's n_dw_loads).
FANOUTS = (4, 6, 8, 16)
#: The testbench's hold per step level in the fan-out study (s): long enough that 1 % settling is measured, not
#: clipped (16 cells settle in about 4.3 ns; the block's default hold is 3 ns).
FANOUT_HOLD_S = 10e-9
#: The co-simulation each point runs: the fast path at 0.5 ns pulses and 1 ns per sample, two inputs.
COSIM_T_SAMPLE_S = 1e-9
#: Issue 19's stretch: 0.5 ns per sample; the fan-out is co-simulated there too.
STRETCH_T_SAMPLE_S = 0.5e-9
COSIM_INPUTS = (300, 400)
COSIM_ITERATIONS = (0, 50)
#: Gain re-measurements per point: k_write follows the slope of circuit against analytic, so two passes agree
#: to well under 0.1 % (measured: the second pass moves k by < 0.05 %).
GAIN_PASSES = 2
LEAVES_OUT = ("mismatch (nominal devices; the points' yield is not measured)",
              "the testbench steps y and Y, not x: the x_k pins' settling is seen only in the co-simulation",
              "the read path (ideal current source), clocking, bias generation, trim DACs")


def tuned(engine, overrides: dict) -> dict:
    """``overrides`` with the stage gains re-measured and the output trims re-solved for them (nominal, 27 C)."""
    from cosim.characterize import characterize
    from cosim.characterize.opfree_feedback import solve_offset_trims

    values = dict(overrides)
    for _ in range(GAIN_PASSES):
        m = characterize("opfree_feedback", engine, values).metrics
        values.update(k_write_bias=m["k_write_bias_measured_A"], k_write_x=m["k_write_x_measured_A"])
        values.update(zip(("i_trim_bias", "i_trim_x"), solve_offset_trims(engine, values)))
    return values


def measure(engine, name: str, overrides: dict, stream: dict) -> dict:
    """One design point: the block's checks at 3 inputs, its power at 1 and 3 inputs, the node's energy, and the
    co-simulated NRMSE at 1 ns per sample."""
    from cosim.characterize import characterize
    from cosim.cosimulation.training_energy import FEEDBACK_INPUTS_PER_COPY

    values = tuned(engine, overrides)
    three = characterize("opfree_feedback", engine, values)
    one = characterize("opfree_feedback", engine, {**values, "n_inputs": 1})
    per_input = (three.metrics["power_W"] - one.metrics["power_W"]) / (three.metrics["n_inputs"] - 1)
    shared = one.metrics["power_W"] - per_input
    copy_W = shared + FEEDBACK_INPUTS_PER_COPY * per_input
    return {
        "design": name, "overrides": overrides, "tuned": {k: values[k] for k in
                                                          ("k_write_bias", "k_write_x", "i_trim_bias", "i_trim_x")},
        "bias_max_error_pct_fs": three.metrics["bias_max_error_pct_fs"],
        "inputs_max_error_pct_fs": three.metrics["inputs_max_error_pct_fs"],
        "settling_1pct_fs_s": three.metrics["settling_1pct_fs_s"], "checks_pass": three.ok,
        "power_shared_W": shared, "power_per_input_W": per_input, "power_copy_4_inputs_W": copy_W,
        "energy_per_node_sample_J": node_energy_J(shared, per_input, FEEDBACK_INPUTS_PER_COPY),
        **cosimulated(engine, values, stream),
    }


def node_energy_J(shared_W: float, per_input_W: float, inputs_per_shared_part: int,
                  t_sample_s: float = COSIM_T_SAMPLE_S) -> float:
    """A node's feedback energy per sample (J): one shared part per ``inputs_per_shared_part`` of its inputs, an
    input stage per input, for ``t_sample_s`` (static power: the energy goes as the sample time)."""
    from cosim.cosimulation.training_energy import NODE_INPUTS, feedback_copies_per_node

    return (feedback_copies_per_node(NODE_INPUTS, inputs_per_shared_part) * shared_W
            + NODE_INPUTS * per_input_W) * t_sample_s


def shared_path_floor(samples: list[dict], input_k: int) -> float:
    """Input ``input_k``'s write NRMSE that a perfect input cell would give on this run: x_k times the circuit's own
    bias write (the dw every cell is given: neuron, sums, dw cell) against the analytic input write."""
    bias = np.array([s["i_write_analytic_A"] for s in samples])
    bias_circuit = np.array([s["i_write_circuit_A"] for s in samples])
    write = np.array([s[f"i_write_input_{input_k}_analytic_A"] for s in samples])
    x = np.divide(write, bias, out=np.zeros_like(write), where=bias != 0)
    return float(np.sqrt(np.mean((x * bias_circuit - write) ** 2)) / (write.max() - write.min()))


def cosim_config(values: dict, inputs: tuple, t_sample_s: float = COSIM_T_SAMPLE_S, read=None,
                 neuron_overrides: dict | None = None):
    """The co-simulation every opfree_feedback study runs: current_opfree, 0.5 ns pulses, ``t_sample_s`` per
    sample, these feedback values, iterations COSIM_ITERATIONS; ``read`` (a ReadPath: default the ideal current
    source) and ``neuron_overrides`` (the current neuron's parameters) as given."""
    from cosim.cosimulation import harness

    return harness.CosimConfig(neuron="current_opfree", pulse="0.5ns", t_sample=t_sample_s, inputs=tuple(inputs),
                               start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1],
                               feedback_overrides={k: v for k, v in values.items() if k != "n_inputs"},
                               neuron_overrides=dict(neuron_overrides or {}),
                               **({} if read is None else {"read": read}))


def cosim_metrics(result, floor: bool = False) -> dict:
    """A co-simulation's write NRMSE (bias and each input), feedback energy and unsettled samples; ``floor``: each
    input's shared_path_floor too (``cosim_shared_path_floor_input_<k>``)."""
    inputs = result.config.inputs
    m = result.metrics
    return {"cosim_i_write_nrmse_bias": m["i_write"]["nrmse"],
            **{f"cosim_i_write_nrmse_input_{k}": m[f"i_write_input_{k}"]["nrmse"] for k in inputs},
            "cosim_feedback_energy_per_sample_J": result.energy["per_sample_mean_J"]["feedback"],
            "cosim_samples_unsettled": m["settling_margin_s"]["samples_unsettled"],
            **({f"cosim_shared_path_floor_input_{k}": shared_path_floor(result.samples, k) for k in inputs}
               if floor else {})}


def cosimulated(engine, values: dict, stream: dict, t_sample_s: float = COSIM_T_SAMPLE_S, floor: bool = False) -> dict:
    """The co-simulation's write NRMSE (bias and each input), feedback energy and unsettled samples with these
    feedback values, at 0.5 ns pulses and ``t_sample_s`` per sample (default 1 ns), on the ideal read path;
    ``floor``: each input's shared_path_floor too (``cosim_shared_path_floor_input_<k>``)."""
    from cosim.cosimulation import harness

    config = cosim_config(values, tuple(stream.get("inputs", ())), t_sample_s)
    return cosim_metrics(harness.run(config, engine, stream=stream), floor)


def fanout(engine, row: dict, stream: dict, log=None) -> list[dict]:
    """One dw cell driving F input cells, for F in FANOUTS, at design point ``row`` (its tuned values, not
    re-tuned: the gains move by < 0.2 % up to 8 cells): the testbench's settling with F - 3 extra cells, the
    co-simulation with F - (its inputs) extra cells, and the node's energy with one shared part per F inputs
    (``row``'s shared and per-input power); then the same at the stretch, STRETCH_T_SAMPLE_S per sample
    (``stretch_`` keys)."""
    from circuits.feedback_contract import TB_INPUTS
    from cosim.characterize import characterize
    from cosim.cosimulation.training_energy import NODE_INPUTS, feedback_copies_per_node

    log = log or (lambda msg: None)
    values = {**row["overrides"], **row["tuned"]}
    n_cosim = len(stream.get("inputs", ()))
    out = []
    for cells in FANOUTS:
        log(f"  fan-out {cells}: characterizing, co-simulating ...")
        bench = characterize("opfree_feedback", engine, {**values, "tb_t_hold": FANOUT_HOLD_S,
                                                          "n_dw_loads": cells - TB_INPUTS})
        shared_parts = feedback_copies_per_node(NODE_INPUTS, cells)
        loaded = {**values, "n_dw_loads": cells - n_cosim}  # the co-simulation's 2 inputs plus the extra cells
        out.append({
            "cells_per_dw": cells, "shared_parts_per_node": shared_parts,
            "settling_1pct_fs_s": bench.metrics["settling_1pct_fs_s"], "checks_pass": bench.ok,
            "bias_max_error_pct_fs": bench.metrics["bias_max_error_pct_fs"],
            "inputs_max_error_pct_fs": bench.metrics["inputs_max_error_pct_fs"],
            "energy_per_node_sample_J": node_energy_J(row["power_shared_W"], row["power_per_input_W"], cells),
            **cosimulated(engine, loaded, stream),
            "stretch_energy_per_node_sample_J": node_energy_J(row["power_shared_W"], row["power_per_input_W"], cells,
                                                              STRETCH_T_SAMPLE_S),
            **{f"stretch_{k}": v for k, v in cosimulated(engine, loaded, stream, STRETCH_T_SAMPLE_S).items()},
        })
    return out


def limit(engine, name: str, overrides: dict) -> dict:
    """The step the block refuses: its stage gain measured there (with the default divider), then the block asked
    for that gain, and its words."""
    from circuits.errors import ParameterError
    from circuits.registry import get_block
    from cosim.characterize import characterize

    k_bias = characterize("opfree_feedback", engine, overrides).metrics["k_write_bias_measured_A"]
    block = get_block("opfree_feedback")
    try:
        block.resolve({**block.testbench_overrides, **overrides, "k_write_bias": k_bias})
    except ParameterError as exc:
        return {"design": name, "overrides": overrides, "k_write_bias_measured_A": k_bias, "refused": str(exc)}
    raise AssertionError(f"{name}: the block accepts k_write_bias {k_bias:.4g} A; LIMIT is no longer a limit")


def energy_levers(engine, mnist=None, log=None) -> dict:
    """Every design point of LEVERS, then LIMIT; a dict for energy_levers.json."""
    from cosim.cosimulation import harness
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    # without MNIST (none given, none found) the golden stream, which has the bias synapse only
    inputs = COSIM_INPUTS if locate_if_any(mnist) is not None else ()
    stream, source = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=COSIM_T_SAMPLE_S, inputs=inputs,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist)
    if inputs:  # the words without this machine's MNIST directory: the table is committed
        source = "reference training on MNIST (paper setup, 200 epochs for w_max)"
    rows = []
    for i, (name, overrides) in enumerate(LEVERS, 1):
        log(f"[{i}/{len(LEVERS)}] {name}: tuning, characterizing, co-simulating ...")
        rows.append(measure(engine, name, overrides, stream))
        log(f"  {rows[-1]['energy_per_node_sample_J'] * 1e12:.0f} pJ per node and sample, "
            f"bias NRMSE {rows[-1]['cosim_i_write_nrmse_bias']:.4f}")
    log(f"fan-out of one dw cell at '{rows[-1]['design']}' ...")
    return {"stream_source": source, "t_sample_s": COSIM_T_SAMPLE_S, "iterations": list(COSIM_ITERATIONS),
            "target_J": 5e-12, "rows": rows, "limit": limit(engine, *LIMIT),
            "fanout": {"design": rows[-1]["design"], "tb_t_hold_s": FANOUT_HOLD_S,
                       "rows": fanout(engine, rows[-1], stream, log)},
            "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.energy_levers --out docs/results/energy_levers "
                          "--mnist ../shared/data/mnist"}


def _inputs_nrmse(row: dict) -> str:
    keys = [f"cosim_i_write_nrmse_input_{k}" for k in COSIM_INPUTS if f"cosim_i_write_nrmse_input_{k}" in row]
    return " / ".join(f"{row[k]:.3f}" for k in keys) or "(golden stream: bias only)"


def summary_line(table: dict | None) -> str:
    """One sentence for the report: the node's feedback energy as designed and after the levers, against the
    target, with what the table leaves out."""
    if table is None:
        return "no committed energy-levers table (python -m cosim.circuit_training.energy_levers)"
    first, last = table["rows"][0], table["rows"][-1]
    pj = 1e12
    return (f"Per output node and {table['t_sample_s'] * 1e9:g} ns sample, the op-amp-free feedback costs "
            f"{first['energy_per_node_sample_J'] * pj:.0f} pJ as designed and {last['energy_per_node_sample_J'] * pj:.0f}"
            f" pJ after its measured energy levers ({len(table['rows']) - 1} cumulative steps; input-write NRMSE "
            f"{_inputs_nrmse(first)} as designed, {_inputs_nrmse(last)} after), "
            f"{last['energy_per_node_sample_J'] / table['target_J']:.0f}x issue 19's {table['target_J'] * pj:g} pJ. "
            f"A further step, {table['limit']['design']}, is refused by the block: the write current sets a minimum "
            f"tail current. {_fanout_words(table)} Leaves out: " + "; ".join(table["leaves_out"]) + ".")


def _fanout_words(table: dict) -> str:
    cells = max_cells_within_check(table)
    if not cells:
        return "No fan-out of the study meets the block's checks."
    best = next(r for r in table["fanout"]["rows"] if r["cells_per_dw"] == cells)
    words = (f"One dw cell serves at most {cells} input cells within the block's settling check (fan-out measured): "
             f"{best['energy_per_node_sample_J'] * 1e12:.0f} pJ, "
             f"{best['energy_per_node_sample_J'] / table['target_J']:.0f}x the target.")
    if "stretch_energy_per_node_sample_J" in best:
        words += (f" At {STRETCH_T_SAMPLE_S * 1e9:g} ns per sample the same point takes "
                  f"{best['stretch_energy_per_node_sample_J'] * 1e12:.0f} pJ, but its bias write's NRMSE is "
                  f"{best['stretch_cosim_i_write_nrmse_bias']:.3f}.")
    return words


def max_cells_within_check(table: dict) -> int:
    """The largest fan-out of the study whose testbench still meets the block's checks (0: none)."""
    return max((r["cells_per_dw"] for r in table["fanout"]["rows"] if r["checks_pass"]), default=0)


CSV_FIELDS = ("design", "energy_per_node_sample_J", "power_copy_4_inputs_W", "power_shared_W", "power_per_input_W",
              "bias_max_error_pct_fs", "inputs_max_error_pct_fs", "settling_1pct_fs_s", "checks_pass",
              "cosim_i_write_nrmse_bias", "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400",
              "cosim_feedback_energy_per_sample_J", "cosim_samples_unsettled")


FANOUT_CSV_FIELDS = ("cells_per_dw", "shared_parts_per_node", "energy_per_node_sample_J", "settling_1pct_fs_s",
                     "checks_pass", "bias_max_error_pct_fs", "inputs_max_error_pct_fs", "cosim_i_write_nrmse_bias",
                     "cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400",
                     "cosim_feedback_energy_per_sample_J", "cosim_samples_unsettled",
                     "stretch_energy_per_node_sample_J", "stretch_cosim_i_write_nrmse_bias",
                     "stretch_cosim_i_write_nrmse_input_300", "stretch_cosim_i_write_nrmse_input_400",
                     "stretch_cosim_samples_unsettled")


def _measured_cells(r: dict) -> str:
    """A row's checks and co-simulation, as the tables' last columns: DC error | 1 % settling | cosim NRMSE."""
    return (f"{r['bias_max_error_pct_fs']:.2f} / {r['inputs_max_error_pct_fs']:.2f} | "
            f"{r['settling_1pct_fs_s'] * 1e9:.2f}{'' if r['checks_pass'] else ' (fails its check)'} | "
            f"{r['cosim_i_write_nrmse_bias']:.3f} / {_inputs_nrmse(r)}")


MEASURED_HEADER = "DC error bias / inputs (% FS) | 1 % settling (ns) | cosim NRMSE bias / in 300 / in 400"


def table_markdown(table: dict) -> str:
    """The table as the docs quote it, with what it leaves out beside it."""
    lines = [f"| design (cumulative) | pJ per node and sample | per input (uW) | {MEASURED_HEADER} |",
             "|---|---|---|---|---|---|"]
    for r in table["rows"]:
        lines.append(f"| {r['design']} | {r['energy_per_node_sample_J'] * 1e12:.0f} | {r['power_per_input_W'] * 1e6:.0f} | "
                     f"{_measured_cells(r)} |")
    fan = table["fanout"]
    lines += ["", f"Fan-out of one dw cell, at '{fan['design']}' (testbench hold {fan['tb_t_hold_s'] * 1e9:g} ns per "
              "step level):", "",
              f"| input cells per dw cell | shared parts per node | pJ per node and sample | {MEASURED_HEADER} | "
              "cosim samples unsettled |", "|---|---|---|---|---|---|---|"]
    for r in fan["rows"]:
        lines.append(f"| {r['cells_per_dw']} | {r['shared_parts_per_node']} | {r['energy_per_node_sample_J'] * 1e12:.0f} | "
                     f"{_measured_cells(r)} | {r['cosim_samples_unsettled']} |")
    if "stretch_energy_per_node_sample_J" in fan["rows"][0]:
        lines += ["", f"The same fan-out at the stretch, {STRETCH_T_SAMPLE_S * 1e9:g} ns per sample (the energy halves: "
                  "the power is static):", "",
                  "| input cells per dw cell | pJ per node and sample | cosim NRMSE bias / in 300 / in 400 | "
                  "cosim samples unsettled |", "|---|---|---|---|"]
        for r in fan["rows"]:
            stretch = {k.removeprefix("stretch_"): v for k, v in r.items() if k.startswith("stretch_")}
            lines.append(f"| {r['cells_per_dw']} | {stretch['energy_per_node_sample_J'] * 1e12:.0f} | "
                         f"{stretch['cosim_i_write_nrmse_bias']:.3f} / {_inputs_nrmse(stretch)} | "
                         f"{stretch['cosim_samples_unsettled']} |")
    lim = table["limit"]
    lines += ["", f"Not possible: {lim['design']}: its transconductor gives {lim['k_write_bias_measured_A'] * 1e6:.3f} uA "
              f"per unit there, and the block refuses it: {lim['refused']}", "",
              f"Target {table['target_J'] * 1e12:g} pJ. Stream: {table['stream_source']}, iterations "
              f"{table['iterations'][0]}:{table['iterations'][1]}, {table['t_sample_s'] * 1e9:g} ns per sample. "
              "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`"]
    return "\n".join(lines) + "\n"


def _csv_text(rows: list[dict], fields: tuple[str, ...]) -> str:
    import csv

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def files(table: dict) -> dict:
    """The result files of a table: ``{name: text}``."""
    from cosim.output.files import to_json

    return {"energy_levers.json": to_json(table) + "\n", "energy_levers.csv": _csv_text(table["rows"], CSV_FIELDS),
            "energy_levers_fanout.csv": _csv_text(table["fanout"]["rows"], FANOUT_CSV_FIELDS),
            "energy_levers.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, "cosim.circuit_training.energy_levers", __doc__,
                             "energy_levers.json, the two .csv files and .md", energy_levers, files)


if __name__ == "__main__":
    sys.exit(main())
