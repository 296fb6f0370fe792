"""The table a designer needs: simulated chips' accuracy against mismatch, temperature and trims.

``dwcosim chip-table`` trains the ideal reference once, then groups of simulated chips
(cosim.circuit_training.chips) over two sweeps:

- mismatch: at 27 C, every Pelgrom scale in ``scales`` x every trim mode in ``trims``;
- temperature: at ``temp_scale``, every temperature in ``temps`` with per-instance trims (ideal, dac)
  calibrated at 27 C and at the operating temperature, and the nominal trims.

Each row is a chips distribution (median, 10th percentile, chips within 3 points of the ideal) with the
calibration's cost: transistors and static power of the trim DACs (calibration.TrimDesign.cost) beside
the node's own circuits (their transistors counted from the rendered netlists), and the static energy
per sample at the pulse width. Written as designer_table.json / .csv / .md in the output folder.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from circuits.device import PULSE_WIDTHS_S
from circuits.errors import InputError
from cosim.circuit_training.calibration import CALIBRATED_MODES

#: Defaults of the sweeps (the issue's: 0 .. 3 x Pelgrom, -40 .. 125 C).
SCALES = (0.0, 0.1, 0.3, 1.0, 3.0)
TEMPS = (-40.0, 27.0, 85.0, 125.0)
TEMP_SCALE = 0.1
COLUMNS = ("sweep", "mismatch_scale", "temp_C", "trims", "cal_temp_C", "n_chips", "median_test_accuracy",
           "p10_test_accuracy", "min_test_accuracy", "max_test_accuracy", "n_within", "ideal_test_accuracy",
           "bias_max_error_pct_fs", "input_offset_x0_max_pct_fs", "trims_out_of_range",
           "calibration_transistors_per_node", "circuit_transistors_per_node", "calibration_static_power_per_node_W",
           "calibration_energy_per_sample_per_node_J", "wall_s")


def parse_list(text: str, name: str, lo: float, hi: float) -> tuple[float, ...]:
    """A comma-separated list of numbers in [lo, hi] (InputError naming ``name``)."""
    from circuits.validate import check_real

    try:
        values = tuple(float(v) for v in str(text).split(",") if v.strip())
    except ValueError:
        raise InputError(f"takes comma-separated numbers, got {text!r}", name) from None
    if not values:
        raise InputError("needs at least one value", name)
    return tuple(check_real(name, v, lo, hi) for v in values)


def node_transistors(spec) -> int:
    """MOSFETs of one output node as the chip has it: its neuron and ceil(784 / 4) feedback copies of
    4 inputs each (the layout the energy model and the closed loop use)."""
    import math

    from circuits.mosfet_lines import count_mosfets
    from circuits.registry import get_block
    from circuits.render import render_subckt
    from cosim.cosimulation.behavioural import INPUTS_PER_COPY
    from cosim.cosimulation.harness import FEEDBACK

    nv, fv = spec.block_values()
    neuron = render_subckt(get_block(spec.cosim_config().neuron_block), nv, "neuron")
    feedback = render_subckt(get_block(FEEDBACK), fv, "feedback")
    copies = math.ceil(784 / INPUTS_PER_COPY)
    return count_mosfets(neuron + "\nx1 neuron\n") + copies * count_mosfets(feedback + "\nx1 feedback\n")


def node_power_W(neuron: str, pulse: str, w_max: float, log=None) -> float | None:
    """DC power of one output node's own circuits (W): its neuron and ceil(784 / 4) feedback copies,
    measured by ngspice (training_energy.block_power_W, cached as train's energy breakdown is); None
    where the blocks cannot be built for this w_max or ngspice cannot measure them (the power-up
    energy then counts the DACs' share only, and says so)."""
    import math

    from circuits.errors import InputError, SimulationError
    from cosim.cosimulation.behavioural import INPUTS_PER_COPY
    from cosim.cosimulation.training_energy import block_power_W

    try:
        power = block_power_W(neuron, pulse, w_max, progress=log)
    except (InputError, SimulationError) as exc:
        if log:
            log(f"the node's power could not be measured ({exc}); the power-up energy counts the DACs only")
        return None
    return float(power["neuron_W"] + math.ceil(784 / INPUTS_PER_COPY) * power["feedback_copy_W"])


def power_up_text(cost: dict) -> str:
    """The power-up line of a calibration cost (TrimDesign.cost)."""
    text = (f"Power-up calibration: {cost['sar_steps_per_node']:,} SAR steps per node, "
            f"{cost['power_up_time_s'] * 1e6:.3g} us")
    if "power_up_energy_per_node_J" in cost:
        text += (f", {cost['power_up_energy_per_node_J'] * 1e6:.3g} uJ per node ({cost['node_power_W']:.3g} W of the "
                 f"node's circuits and the DACs' {cost['static_power_per_node_W']:.3g} W), "
                 f"{cost['power_up_energy_per_chip_J'] * 1e6:.3g} uJ per chip, once per power-up.")
    else:
        text += f"; the DACs' share {cost['power_up_dac_energy_per_node_J'] * 1e6:.3g} uJ per node."
    return text


def cells(scales, temps, trims, temp_scale) -> list[dict]:
    """The grid: one dict per chips group (sweep, scale, temp, trims, cal temp)."""
    out = [{"sweep": "mismatch", "mismatch_scale": s, "temp_C": 27.0, "trims": t, "cal_temp_C": None}
           for s in scales for t in trims]
    for temp in temps:
        if temp == 27.0:
            continue  # the mismatch sweep's row at temp_scale
        out.append({"sweep": "temperature", "mismatch_scale": temp_scale, "temp_C": temp, "trims": "nominal",
                    "cal_temp_C": None})
        for t in trims:
            if t in CALIBRATED_MODES:
                for cal in (27.0, temp):
                    out.append({"sweep": "temperature", "mismatch_scale": temp_scale, "temp_C": temp, "trims": t,
                                "cal_temp_C": cal})
    return out


def designer_table(data, config, out: Path, n_chips: int = 2, scales=SCALES, temps=TEMPS,
                   trims=("nominal", "none", "ideal", "dac"), temp_scale: float = TEMP_SCALE,
                   pulse: str = "0.5ns", neuron: str | None = None, w_max: float | None = None, cache=None,
                   log=None, workers: int = 1, command: str = "") -> dict:
    """Run the grid (see the module) and write designer_table.{json,csv,md} under ``out``."""
    from circuits.conditions import Conditions
    from circuits.device import pulse_key
    from cosim.circuit_training.calibration import NEURON_TRIM_INPUT_OHM, check_trims, design_for
    from cosim.circuit_training.chips import assumptions, check_chips, mismatch_coefficients, train_chips
    from cosim.circuit_training.loop import HardwareSpec, train_hardware_batch
    from cosim.cosimulation.behavioural import ExtractionSpec
    from cosim.devices.synapse import get_preset
    from cosim.output.files import atomic_write_bytes, to_json
    from cosim.presets import NEURON_FOR_PULSE
    from cosim.training.reference import SparseInputs, train

    log = log or (lambda msg: None)
    check_chips(n_chips)
    for t in trims:
        check_trims(t)
    for s in scales + (temp_scale,):
        mismatch_coefficients(s)
    for t in temps:
        Conditions(t)
    pulse = pulse_key(pulse)
    neuron = neuron or NEURON_FOR_PULSE[pulse]
    start = time.perf_counter()
    ideal = train(data.x_train, data.y_train, data.x_test, data.y_test, config)
    w_max = float(ideal.w_max) if w_max is None else float(w_max)
    ideal_test = float(ideal.test_accuracy[-1])
    log(f"ideal reference: test {100 * ideal_test:.2f} %, w_max {ideal.w_max:.6g}; device scale from {w_max:.6g}")
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    paper = get_preset("paper")

    def run(chips):
        return train_hardware_batch(data.x_train, data.y_train, data.x_test, data.y_test, config,
                                    [HardwareSpec("chip", models, paper, pulse) for models in chips], w_max,
                                    inputs=inputs)

    base = ExtractionSpec(w_max=w_max, neuron=neuron, pulse=pulse)
    circuit_t = node_transistors(base)
    design = design_for(neuron)
    cost = design.cost(NEURON_TRIM_INPUT_OHM[neuron], node_power_W=node_power_W(neuron, pulse, w_max, log))
    rows, grid = [], cells(tuple(scales), tuple(temps), tuple(trims), temp_scale)
    for i, cell in enumerate(grid, 1):
        t0 = time.perf_counter()
        spec = replace(base, temp_C=cell["temp_C"])
        cal = None if cell["cal_temp_C"] is None else Conditions(cell["cal_temp_C"])
        log(f"[{i}/{len(grid)}] {cell['sweep']}: sigma x {cell['mismatch_scale']:g}, {cell['temp_C']:g} C, trims "
            f"{cell['trims']}" + ("" if cal is None else f" calibrated at {cal.temp_C:g} C"))
        sec = train_chips(n_chips, config.seed, spec, run, ideal_test, cache=cache, mismatch_scale=cell["mismatch_scale"],
                          trims=cell["trims"], design=design if cell["trims"] in CALIBRATED_MODES else None,
                          cal_conditions=cal, workers=workers, command=command)
        d = sec["distribution"]
        calibrated = cell["trims"] in CALIBRATED_MODES
        row = {**cell, "cal_temp_C": sec["cal_temp_C"],
               **{k: d[k] for k in ("n_chips", "median_test_accuracy", "p10_test_accuracy", "min_test_accuracy",
                                    "max_test_accuracy", "n_within", "ideal_test_accuracy")},
               "bias_max_error_pct_fs": float(np.median([r["bias_max_error_pct_fs"] for r in sec["rows"]])),
               "input_offset_x0_max_pct_fs": float(np.median([r["input_offset_x0_max_pct_fs"] for r in sec["rows"]])),
               "trims_out_of_range": int(sum(r.get("trims_out_of_range", 0) for r in sec["rows"])),
               # ideal trims are exact sources: no realisable cost; dac: the DACs, SAR and comparator
               "calibration_transistors_per_node": cost["transistors_per_node"] if cell["trims"] == "dac" else 0,
               "circuit_transistors_per_node": circuit_t,
               "calibration_static_power_per_node_W": cost["static_power_per_node_W"] if cell["trims"] == "dac" else 0.0,
               "calibration_energy_per_sample_per_node_J": (cost["static_power_per_node_W"] * PULSE_WIDTHS_S[pulse]
                                                            if cell["trims"] == "dac" else 0.0),
               "wall_s": time.perf_counter() - t0,
               "assumptions": assumptions(cell["trims"], cal, spec)}
        rows.append(row)
        log(f"  test accuracy median {100 * row['median_test_accuracy']:.2f} %, 10th percentile "
            f"{100 * row['p10_test_accuracy']:.2f} %, {row['n_within']}/{n_chips} within 3 points of the ideal "
            f"{100 * ideal_test:.2f} % ({row['wall_s']:.0f} s)" + (f"; {row['trims_out_of_range']} trims out of range"
                                                                  if calibrated else ""))
    table = {"meta": {"n_train": data.n_train, "n_test": data.n_test, "epochs": config.epochs, "seed": config.seed,
                      "pulse": pulse, "neuron": neuron, "w_max": w_max, "n_chips_per_row": n_chips,
                      "ideal_test_accuracy": ideal_test, "trim_design": design.as_dict(),
                      "calibration_cost": cost, "circuit_transistors_per_node": circuit_t,
                      "leaves_out": [
                          "the SAR logic's and comparator's own energy at power-up (the power-up energy is the node's "
                          "circuits and DACs over the SAR steps, each step an assumed time)",
                          "the DACs' output resistance and the reference's temperature drift (the codes' values "
                          "are held exactly from calibration to operation)",
                          "read noise, line parasitics and device non-idealities (devices: the paper's preset)",
                          "synapse devices identical on every chip"],
                      "command": command, "wall_s": time.perf_counter() - start},
             "rows": rows}
    out = Path(out)
    atomic_write_bytes(out / "designer_table.json", (to_json(table) + "\n").encode())
    atomic_write_bytes(out / "designer_table.csv", table_csv(rows).encode())
    atomic_write_bytes(out / "designer_table.md", table_markdown(table).encode())
    return table


def table_csv(rows: list[dict]) -> str:
    lines = [",".join(COLUMNS)]
    for r in rows:
        lines.append(",".join("" if r[c] is None else (f"{r[c]:.6g}" if isinstance(r[c], float) else str(r[c]))
                              for c in COLUMNS))
    return "\n".join(lines) + "\n"


def table_markdown(table: dict) -> str:
    m = table["meta"]
    cost = m["calibration_cost"]
    lines = ["# Simulated chips: accuracy against mismatch, temperature and trims",
             "",
             f"{m['n_chips_per_row']} chips per row; {m['n_train']} training / {m['n_test']} test images, "
             f"{m['epochs']} epochs, {m['pulse']} pulses, {m['neuron']} neuron, w_max {m['w_max']:.6g}; ideal "
             f"reference {100 * m['ideal_test_accuracy']:.2f} % test. Seed {m['seed']}."
             + (f" Measured by `{m['command']}` in {m['wall_s'] / 60:.0f} min." if m.get("command") else ""),
             "",
             "| sweep | sigma x Pelgrom | T (C) | trims | calibrated at (C) | test median | 10th pct | range | "
             "within 3 pts | bias error (% FS, median) | write at x = 0 (% FS, median) | trims out of range |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in table["rows"]:
        cal = "" if r["cal_temp_C"] is None else f"{r['cal_temp_C']:g}"
        lines.append(f"| {r['sweep']} | {r['mismatch_scale']:g} | {r['temp_C']:g} | {r['trims']} | {cal} | "
                     f"{100 * r['median_test_accuracy']:.2f} % | {100 * r['p10_test_accuracy']:.2f} % | "
                     f"{100 * r['min_test_accuracy']:.2f} .. {100 * r['max_test_accuracy']:.2f} % | "
                     f"{r['n_within']}/{r['n_chips']} | {r['bias_max_error_pct_fs']:.3g} | "
                     f"{r['input_offset_x0_max_pct_fs']:.3g} | {r['trims_out_of_range']} |")
    bits = m["trim_design"]
    lines += ["",
              "Cost of the dac calibration (per output node; the ideal trims are exact sources and cost nothing "
              "realisable): " + ", ".join(f"{k} {v['bits']} bits over [{v['lo']:.4g}, {v['hi']:.4g}] {v['unit']}"
                                          for k, v in bits.items())
              + f"; {cost['dacs_per_node']} DACs, {cost['transistors_per_node']:,} transistors against the node's "
              f"own {m['circuit_transistors_per_node']:,} (neuron + 196 feedback copies); static power "
              f"{cost['static_power_per_node_W']:.4g} W per node ({cost['static_power_per_chip_W']:.4g} W per chip), "
              f"{cost['static_power_per_node_W'] * 1e12 * PULSE_WIDTHS_S[m['pulse']]:.4g} pJ per node and sample at "
              f"{m['pulse']}. {power_up_text(cost)} Assumptions: {cost['assumptions']}.",
              "",
              "Leaves out: " + "; ".join(m["leaves_out"]) + ".",
              ""]
    return "\n".join(lines)


def report_section(table: dict | None):
    """The report's section (cosim.output.report.Section) for a designer table (None: how to make one)."""
    from cosim.output.report import Section

    section = Section("Simulated chips: mismatch, temperature and trims (committed measurement)")
    if table is None:
        section.paragraphs.append("No committed chip table in this installation: `dwcosim chip-table --mnist DIR` "
                                  "measures it (about 30 minutes on 2 cores; docs/hardware_loop.md).")
        return section
    m = table["meta"]
    section.paragraphs.append(
        f"Measured by `{m['command']}` ({m['wall_s'] / 60:.0f} min), not rerun by the report: each row trains "
        f"{m['n_chips_per_row']} simulated chips ({m['n_train']} training / {m['n_test']} test images, "
        f"{m['epochs']} epochs, {m['pulse']}, {m['neuron']} neuron), each output node with its own Pelgrom draw, "
        f"calibrated (ideal / dac) by a power-up routine simulated in ngspice. Ideal reference "
        f"{100 * m['ideal_test_accuracy']:.2f} % test.")
    header = ["sweep", "sigma x Pelgrom", "T (C)", "trims", "calibrated at (C)", "test median", "10th pct",
              "within 3 pts", "bias error (% FS)", "write at x = 0 (% FS)"]
    section.tables.append((header, [[r["sweep"], f"{r['mismatch_scale']:g}", f"{r['temp_C']:g}", r["trims"],
                                     "" if r["cal_temp_C"] is None else f"{r['cal_temp_C']:g}",
                                     f"{100 * r['median_test_accuracy']:.2f} %", f"{100 * r['p10_test_accuracy']:.2f} %",
                                     f"{r['n_within']}/{r['n_chips']}", f"{r['bias_max_error_pct_fs']:.3g}",
                                     f"{r['input_offset_x0_max_pct_fs']:.3g}"] for r in table["rows"]]))
    cost = m["calibration_cost"]
    section.paragraphs.append(
        f"The dac calibration adds {cost['transistors_per_node']:,} transistors per output node "
        f"({cost['dacs_per_node']} DACs: " + ", ".join(f"{k} {v['bits']} bits" for k, v in m["trim_design"].items())
        + f") to the node's own {m['circuit_transistors_per_node']:,}, and {cost['static_power_per_node_W']:.3g} W "
        f"of static power per node. {power_up_text(cost)} ({cost['assumptions']}).")
    section.paragraphs.append("Leaves out: " + "; ".join(m["leaves_out"]) + ".")
    return section
