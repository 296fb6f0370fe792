"""``dwcosim demo``: the main job, written as a self-contained report.

1. every registered block's netlists and characterization against its analytic model;
2. the SGD reference (Figs 6 and 8) when MNIST is available;
3. both paper co-simulation configurations (Fig. 7(b): voltage neuron at 0.5 ns,
   Fig. 7(c): current neuron at 5 ns) on the default stream (the committed golden
   stream when there is no MNIST);
4. ``OUT/index.html`` with every figure, the metrics, the paper's claims beside
   ours and what limits the match.
"""

from __future__ import annotations

from cosim.output.messages import get_logger

from pathlib import Path

from circuits.device import PULSE_WIDTHS_S
from circuits.render import file_name, render, render_all
from cosim.commands._common import add_conditions_options, add_engine_option, conditions_from_args
from cosim.output.files import atomic_write_text, write_json
from circuits.errors import InputError
from cosim.output.report import Section, render_html

# The paper's claims that the report sets beside ours (section IV).
PAPER_CLAIMS = {
    "train accuracy after 200 epochs": "~92 %",
    "test accuracy after 200 epochs": "~72 %",
    "gain of eq. 8": "42000",
    "write energy, 200 epochs, 0.5 ns / 5 ns": "2.33e-14 J / 1.9e-16 J",
    "total energy (write + read + neurons + feedback), 200 epochs, 0.5 ns / 5 ns":
        "not reported (the write energy only: 2.33e-14 J / 1.9e-16 J)",
    "total energy per synapse, 200 epochs, 0.5 ns / 5 ns": "not reported (write only: 3e-18 J / 2.4e-20 J)",
    "Fig. 7 i_write, circuit vs analytic": "\"significant match\" (no number given)",
    "Fig. 7 i_write with the column, parasitics and noise": "not simulated (ideal current source)",
}


def _log(message: str) -> None:
    get_logger("demo").info(message)


def _block_sections(out: Path, engine) -> tuple[list[Section], bool, dict]:
    from cosim.characterize import characterizable, characterize

    sections, all_ok, metrics = [], True, {}
    for block in characterizable():
        _log(f"characterizing {block} ...")
        result = characterize(block, engine)
        data = result.as_dict()
        png = result.plot(out / "blocks") if result.plot else None
        write_json(out / "blocks" / f"{block}_characterization.json", data)
        all_ok &= result.ok
        metrics[block] = result.metrics
        section = Section(f"Block {block}")
        section.tables.append((["metric", "value", "unit"],
                               [[k, f"{v:.6g}", result.units.get(k, "")] for k, v in result.metrics.items()]))
        section.tables.append((["check", "value", "limit", "unit", "result"],
                               [[c.name, f"{c.value:.4g}", f"{'>=' if c.at_least else '<='} {c.limit:g}",
                                 c.unit, "ok" if c.ok else "FAIL"] for c in result.checks]))
        if png:
            section.figures.append((png, f"{block}: circuit against its analytic model"))
        sections.append(section)
    return sections, all_ok, metrics


def _reference_section(out: Path, mnist) -> tuple[Section, dict | None]:
    from cosim.training import mnist as mnist_mod
    from cosim.training.outputs import train_and_write
    from cosim.training.reference import TrainConfig, console_progress
    from cosim.training.streams import PAPER_SETUP

    section = Section("SGD reference (paper Figs 6 and 8)")
    try:
        data = mnist_mod.load_dataset(mnist, per_digit=PAPER_SETUP["per_digit"], pixel_scale=PAPER_SETUP["pixel_scale"])
    except InputError as exc:
        section.paragraphs.append(f"Not run: no MNIST here ({exc}). Figs 6 and 8 need it; "
                                  "the co-simulation below uses the committed golden stream.")
        return section, None
    _log(f"training the reference on {data.source} ...")
    from cosim.cosimulation import training_energy
    from cosim.presets import NEURON_FOR_PULSE
    from cosim.training.reference import train
    from cosim.training.summary import PAPER_NUMBERS

    result = train(data.x_train, data.y_train, data.x_test, data.y_test, TrainConfig(), progress=console_progress())
    breakdowns, skipped = training_energy.training_breakdowns(
        result, [(p, NEURON_FOR_PULSE[p]) for p in PULSE_WIDTHS_S], progress=_log)
    summary, _ = train_and_write(data, TrainConfig(), out / "reference", result=result)
    training_energy.write_training_energy(out / "reference", breakdowns, skipped, summary["train_accuracy"],
                                          summary["test_accuracy"], PAPER_NUMBERS["energy_total_J"])
    summary = {**summary, "energy_breakdown": {b["pulse"]: {"total_J": b["total_J"], "per_synapse_J": b["per_synapse_J"],
                                                            "assumptions": b["assumptions"]} for b in breakdowns},
               "energy_not_computed": skipped}
    section.paragraphs.append(f"{summary['n_train']} training and {summary['n_test']} test images, 200 epochs: "
                              f"train {100 * summary['train_accuracy'][-1]:.2f} %, test "
                              f"{100 * summary['test_accuracy'][-1]:.2f} %, w_max {summary['w_max']:.4g}, "
                              f"gain of eq. 8 {summary['gain_eq8']:.4g}.")
    section.paragraphs += training_energy.breakdown_lines(breakdowns, skipped)
    for name, caption in (("fig6_accuracy.png", "accuracy vs epoch (paper Fig. 6)"),
                          ("fig8_energy.png", "write energy per epoch (paper Fig. 8)"),
                          ("fig8_breakdown.png", "energy by term beside the paper's write-only number"),
                          ("paper_comparison.png", "reference beside the paper's numbers")):
        section.figures.append((out / "reference" / name, caption))
    return section, summary


#: The paper's two configurations, then the voltage neuron given time to settle.
DEMO_RUNS = ("fig7b", "fig7c", "fig7b_settled")


def _cosim_sections(out: Path, engine, mnist) -> tuple[list[Section], list[dict], float]:
    from cosim.cosimulation import harness
    from cosim.presets import PRESETS

    sections, rows = [], []
    for name in DEMO_RUNS:
        preset = PRESETS[name]
        config = harness.CosimConfig.from_preset(preset)
        _log(f"co-simulating {config.neuron_block} at {config.t_sample_s * 1e9:g} ns per sample ...")
        result = harness.run(config, engine, mnist=mnist, progress=_log)
        paths = harness.write_outputs(result, out / "cosim" / harness.output_tag(config))
        m = result.metrics
        label = f"{config.neuron_block}, {config.pulse} pulses" + (
            f", {config.t_sample_s * 1e9:g} ns per sample" if config.t_sample is not None else "")
        rows.append({"configuration": label, "source": result.source,
                     "i_write NRMSE": m["i_write"]["nrmse"], "i_write r": m["i_write"]["pearson_r"],
                     "i_write max |err| (A)": m["i_write"]["max_abs_error_A"], "y NRMSE": m["y"]["nrmse"],
                     "unsettled samples": m["settling_margin_s"]["samples_unsettled"],
                     "min settling margin (ns)": m["settling_margin_s"]["min"] * 1e9,
                     **{f"E/sample {k.replace('_', ' ')} (J)": v
                        for k, v in result.energy["per_sample_mean_J"].items()}})
        title = (f"Co-simulation, paper {preset.figure}: {config.neuron_block} at {config.pulse} per sample"
                 if preset.t_sample_s is None else f"Co-simulation: {label} (what longer samples give)")
        section = Section(title)
        section.paragraphs.append(f"Stream: {result.source}. The circuit is read at "
                                  f"{100 * config.sample_fraction:.0f} % of each sample period.")
        section.paragraphs.append(_energy_paragraph(result.energy))
        section.figures += [(p, f"{label}: {p.stem}") for p in paths if p.suffix == ".png"]
        sections.append(section)
    return sections, rows, float(result.stream["w_max"])


def _energy_claim(summary: dict | None, key: str) -> str:
    """The claims table's energy cell: per pulse our total (or per synapse), with its largest term."""
    if not summary:
        return "needs MNIST (the co-simulation's energy per sample is in 'Co-simulation metrics')"
    cells = []
    for pulse in PULSE_WIDTHS_S:
        b = summary["energy_breakdown"].get(pulse)
        if b is None:
            cells.append(f"{pulse}: {summary['energy_not_computed'].get(pulse, 'not computed')}")
            continue
        e = b[key]
        top = max(("write", "read", "neurons", "feedback"), key=lambda t: e[t])
        cells.append(f"{pulse}: {e['total']:.3g} J ({top} {100 * e[top] / e['total']:.1f} %, write {e['write']:.3g} J)")
    return "; ".join(cells) + " (assumptions: reference/energy.json; leaves out clocking, control, wires)"


def _energy_paragraph(energy: dict) -> str:
    """A co-simulation's energy per sample, each term with what it covers, and what it leaves out."""
    e = energy["per_sample_mean_J"]
    terms = "; ".join(f"{k.replace('_', ' ')} {e[k]:.3g} J ({energy['terms'][k]})" for k in energy["parts"])
    return (f"Energy per sample, from the transient: total {e['total']:.4g} J ({energy['mean_power_W']['total']:.4g} W "
            f"over the window): {terms}. Eq. 15 (one t_pulse write pulse per sample) gives "
            f"{energy['write_eq15_J']['per_sample_mean_J']:.3g} J for the same synapses. Leaves out: "
            + "; ".join(energy["leaves_out"]) + ".")


def _limits_section(blocks: dict, rows: list[dict], engine, w_max: float) -> Section:
    """What limits the match, in numbers taken from this run's characterizations."""
    from cosim.characterize import characterize
    from cosim.cosimulation.harness import neuron_input_overrides

    chain, fb = blocks["gain_chain"], blocks["sgd_feedback"]
    # the current neuron as the co-simulation sizes it (its input resistor follows w_max)
    cn = characterize("current_neuron", engine, neuron_input_overrides("current_neuron", w_max)).metrics
    section = Section("What limits the match")
    section.paragraphs += [
        f"Voltage neuron at 0.5 ns per sample: the three-stage gain chain (eq. 8 gain from the 1 Ohm R_load) "
        f"settles to 1 % in {chain['settling_1pct_s'] * 1e9:.0f} ns, {chain['settling_1pct_s'] / 0.5e-9:.0f} sample "
        f"periods; after 0.5 ns {chain['step_error_at_0p5ns_pct']:.2f} % of a step is still missing. The SGD "
        f"feedback settles in {fb['settling_1pct_fs_s'] * 1e9:.2f} ns. So the circuit's y and i_write at 0.5 ns "
        f"lag the analytic ones ({rows[0]['configuration']}: NRMSE {rows[0]['i_write NRMSE']:.3f}); given 200 ns per "
        f"sample the same circuits match ({rows[2]['configuration']}: NRMSE {rows[2]['i_write NRMSE']:.3f}). "
        "Reaching 0.5 ns needs roughly 100x the op-amp bandwidth or a front end without the 1 Ohm R_load "
        "(docs/blocks/gain_chain.md).",
        f"Offset vs signal: each op-amp has {1e3 * chain['offset_opamp_input_V']:.2f} mV of systematic offset, "
        f"while I_read R_load is below 1 uV; the chain is trimmed by {1e6 * chain['offset_trim_used_V']:.1f} uV "
        f"per stage (found by an operating-point solve), leaving {1e3 * chain['output_offset_V']:.2f} mV at its "
        "output.",
        f"Current neuron at 5 ns per sample, sized for w_max = {w_max:.4g} (input resistor "
        f"{cn['input_resistance_ohm'] / 1e3:.0f} kOhm): it settles in {cn['settling_time_s'] * 1e9:.2f} ns and the feedback in "
        f"{fb['settling_1pct_fs_s'] * 1e9:.2f} ns, inside the sample; what remains is the feedback's DC error "
        f"(up to {fb['bias_max_error_pct_fs']:.1f} % of full scale after its offset trims, which an "
        f"operating-point solve finds): NRMSE {rows[1]['i_write NRMSE']:.3f}.",
    ]
    return section


#: The paper's configurations whose read path the report opens up: (preset, read voltage (V),
#: front end or None for the neuron's default, what the variant is). The last is Fig. 7(c) on
#: a real virtual-ground front end, which needs a larger read voltage than the paper's 1 mV.
READ_PATH_VARIANTS = (("fig7b", 1e-3, None, ""), ("fig7c", 1e-3, None, ""),
                      ("fig7c", 0.3, "virtual_ground", ", vg_front_end at V_source 0.3 V"))


def _read_path_section(out: Path, engine, mnist) -> tuple[Section, list[dict]]:
    """What the ideal read path hides: each paper configuration on ideal, norton, + parasitics,
    + noise (mean and spread over noise seeds), side by side."""
    from cosim.cosimulation import harness
    from cosim.presets import PRESETS

    from cosim.cosimulation.read_path import FRONT_END_NOISE_V_PER_RTHZ, ReadPath

    section = Section("What the ideal read path hides")
    rows, notes = [], {}
    for name, v_source, front_end, what in READ_PATH_VARIANTS:
        preset = PRESETS[name]
        config = harness.CosimConfig.from_preset(preset, read=ReadPath(v_source_V=v_source))
        if front_end:
            config = harness.CosimConfig.from_preset(preset, read=ReadPath("norton", v_source_V=v_source,
                                                                             front_end=front_end))
        _log(f"read-path ladder of {preset.figure} ({config.neuron_block}{what}) ...")
        stream, source = harness.load_stream(config, mnist)
        ladder = harness.read_ladder(config, engine, stream, progress=_log)
        where = out / "read_path" / (name + (f"_{front_end}" if front_end else ""))
        for step in ladder:
            step["result"].source = source
            harness.write_outputs(step["result"], where / harness.ladder_slug(step["label"]),
                                  over_seeds=step["over_seeds"])
            s = step["over_seeds"]["i_write.nrmse"]
            rows.append({"configuration": f"{preset.figure}: {config.neuron_block}, {config.pulse}{what}",
                         "read path": step["label"], "front end": step["read_path"].get("front_end") or "-",
                         "i_write NRMSE": s["mean"], "spread (std over seeds)": s["std"], "seeds": s["n"],
                         "i_write NRMSE over RMS": step["over_seeds"]["i_write.nrmse_rms"]["mean"],
                         "y NRMSE": step["over_seeds"]["y.nrmse"]["mean"],
                         "leaves out": "; ".join(step["read_path"]["leaves_out"])})
            if step["read_path"].get("g_col_S"):
                notes[name] = step["read_path"]
        section.figures.append((harness.ladder_png(ladder, config, where / "read_ladder.png"),
                                f"{preset.figure}{what}: i_write and y NRMSE per read-path step"))
    header = list(rows[0])
    section.tables.append((header, [[f"{r[h]:.4g}" if isinstance(r[h], float) else str(r[h]) for h in header]
                                    for r in rows]))
    g = next(iter(notes.values()))["g_col_S"]["mean"] if notes else float("nan")
    section.paragraphs += [
        f"The paper's figures drive the neuron with the analytic I_read as an ideal current source. The node's "
        f"real column is 785 rows x 2 cells: on this window G_col = {g:.4g} S ({1 / g:.3g} Ohm) across the neuron's "
        f"input. The voltage neuron's 1 Ohm R_load then receives {1 / (1 + g):.3f} of I_read, so its eq. 8 gain is "
        "recalibrated by (1 + G_col R_load) and its trims solved again on the loaded input (the rload_front_end "
        "block, docs/blocks/rload_front_end.md); the current neuron's "
        f"input resistor (hundreds of kOhm) receives about {1 / (1 + g * 646e3):.1e} of it: without a virtual-ground "
        "front end it sees no signal at all. The vg_front_end block (a regulated common gate, docs/blocks/"
        "vg_front_end.md) holds the column at 0 V but cannot work at 1 mV; the last ladder reads the column at "
        "0.3 V through it, where the booster's own input noise across G_col is several units of z per sample.",
        "Noise: the column's thermal noise 4kT G_col, R_load's, and the front end's input voltage noise times the "
        "conductance it faces (for the R_load path the gain chain's "
        f"{FRONT_END_NOISE_V_PER_RTHZ['recalibrated'] * 1e9:.1f} nV/sqrt(Hz) across about 8 S), seeded. "
        "Cell capacitance 1.25 fF per cell is an assumption (docs/read_path.md). Every row names what it still "
        "leaves out.",
        "Read the NRMSE over the range with the NRMSE over the RMS beside it: a write current stuck near 0 (y "
        "driven into saturation by noise, so 1 - y^2 ~ 0) scores an NRMSE over the range of only rms/range "
        "(about 0.15 here) but an NRMSE over the RMS of 1: it wrote nothing.",
    ]
    return section, rows


def conditions_sections(table: dict, block_sections: list[Section]) -> Section:
    """Each block's section gets its checks at the table's temperatures (TT); returns the corner x
    temperature section (circuits.conditions: corners are assumptions)."""
    from cosim.characterize.conditions_table import check_rows, summary_rows

    header, rows = check_rows(table, "TT")
    for section in block_sections:
        block = section.title.removeprefix("Block ")
        mine = [r[1:] for r in rows if r[0] == block]
        if mine:
            section.tables.append((header[1:], mine))
            section.paragraphs.append("Checks at " + " / ".join(f"{t:g}" for t in table["temps_C"])
                                      + " C (TT; limits stated for 27 C): the last table.")
    return Section("Checks across operating conditions", paragraphs=[
        f"Every block at its defaults at each corner and temperature; limits as stated for {table['limits_at']}. "
        "Corners are assumed NMOS/PMOS threshold and mobility shifts (circuits/conditions.py, docs/conditions.md); "
        "n/a: the block has no MOSFET. Trims stored in the defaults were found at 27 C, TT."],
        tables=[summary_rows(table)])


#: The two learning paths the report sets side by side (issue 19): the paper's current neuron and feedback,
#: and the current neuron with the op-amp-free feedback, at 0.5 ns pulses and 1 ns per sample.
FAST_PATH_KINDS = ("current", "current_opfree")
FAST_PATH_T_SAMPLE_S = 1e-9


#: The read voltage the report reads the committed read-noise tables at (V): the virtual-ground design point.
FAST_PATH_V_SOURCE_V = 0.3


def _committed_accuracy(kind: str) -> str:
    """The kind's committed read-noise table at 0.3 V and 1 ns per sample (read, not rerun)."""
    import json

    from cosim.circuit_training.noise_table import accuracy_summary
    from cosim.paths import read_noise_table_path

    path = read_noise_table_path(kind)
    return ("committed, not rerun: " if path else "") + accuracy_summary(
        json.loads(path.read_text()) if path else None, FAST_PATH_V_SOURCE_V, FAST_PATH_T_SAMPLE_S)


def _committed_yield(block: str) -> str:
    """The block's committed 100-sample Monte-Carlo sweep: its yield and median errors (read, not rerun)."""
    import json

    from cosim.paths import FEEDBACK_MC_VARIANTS, feedback_mc_path
    from cosim.sweep.analysis import mc_yield_line

    paths = [p for p in (feedback_mc_path(block, variant) for variant in FEEDBACK_MC_VARIANTS) if p is not None]
    if not paths:
        return f"no committed Monte-Carlo (dwcosim sweep --block {block} --mc 100)"
    return "committed, not rerun: " + " | ".join(mc_yield_line(json.loads(p.read_text())) for p in paths)


def _committed_sentence(path, summary_line) -> str:
    """A committed study's one sentence: ``summary_line`` of the JSON at ``path`` (a cosim.paths lookup; None: not
    committed, which ``summary_line(None)`` says), marked as read, not rerun."""
    import json

    return ("Committed, not rerun: " if path else "") + summary_line(json.loads(path.read_text()) if path else None)


def _committed_energy_levers() -> str:
    """The committed energy-levers study of opfree_feedback, in one sentence (read, not rerun)."""
    from cosim.circuit_training.energy_levers import summary_line
    from cosim.paths import energy_levers_path

    return _committed_sentence(energy_levers_path(), summary_line)


def _committed_read_floor() -> str:
    """The committed read-architecture study and the row-gated accuracy table, in one sentence (read, not rerun)."""
    import json

    from cosim.circuit_training.read_floor import summary_line
    from cosim.paths import gated_read_noise_table_path, read_floor_path, row_switches_path

    paths = (read_floor_path(), gated_read_noise_table_path("current_opfree"), row_switches_path())
    floor, gated, switches = (json.loads(p.read_text()) if p else None for p in paths)
    return ("Committed, not rerun: " if floor else "") + summary_line(floor, gated, switches)


def _committed_front_end_floor() -> str:
    """The committed front-end floor (the least read-side energy at NRMSE <= 0.10), in one sentence (read, not rerun)."""
    from cosim.circuit_training.front_end_floor import summary_line
    from cosim.paths import front_end_floor_path

    return _committed_sentence(front_end_floor_path(), summary_line)


def _feedback_transistors(feedback, n_inputs: int, overrides: dict | None = None) -> int:
    """MOSFETs of one ``feedback`` instance with ``n_inputs`` inputs and these parameters."""
    from circuits.mosfet_lines import count_mosfets
    from circuits.render import render_subckt

    values = feedback.resolve({**(overrides or {}), "n_inputs": n_inputs})
    return count_mosfets(render_subckt(feedback, values, "fb") + "\nx1 fb\n")


def _gated_steering_row() -> list[str] | None:
    """The fast-path table's row of opfree_feedback with gated steering input cells (the wide mirror at 0.5 ns per
    sample, the point with the yield), read from the committed gating study and Monte-Carlo, not rerun; None
    without them."""
    import json

    from cosim.circuit_training.standby_gating import WIDE_MIRROR
    from cosim.paths import standby_gating_path

    path = standby_gating_path()
    if path is None:
        return None
    table = json.loads(path.read_text())
    point = next(p for p in table["points"] if p["overrides"] == WIDE_MIRROR and p["t_sample_s"] == 0.5e-9)
    lean = point["with_bias_ratio"]
    return _steering_row("gated steering input cells (PMOS mirror 4 um, 8 uA standby; committed, not rerun: "
                         "docs/results/standby_gating)", point["cosim"]["0.5ns"], lean["node_energy_J"],
                         lean["buf_bias_ratio"], {"standby_gate": 1, **point["tuned"], **point["overrides"]},
                         "steering_wide_gated_calibrated", ("gated_wide", "gated_wide_read_noise"))


def _complementary_steering_row() -> list[str] | None:
    """The same for the gated steering cells with complementary tails (their design point at 0.5 ns), read from the
    committed complementary-tails study and Monte-Carlo; None without them."""
    import json

    from cosim.circuit_training.complementary_tails import gated_values
    from cosim.circuit_training.standby_gating import BUF_BIAS_RATIO
    from cosim.paths import complementary_tails_path

    path = complementary_tails_path()
    if path is None:
        return None
    table = json.loads(path.read_text())
    point = next(p for p in table["points"] if p["t_sample_s"] == 0.5e-9)
    return _steering_row(f"gated steering input cells, complementary tails ({point['i_standby_A'] * 1e6:g} uA "
                         "standby; committed, not rerun: docs/results/complementary_tails)", point["cosim"]["0.5ns"],
                         point["node_energy_J"], BUF_BIAS_RATIO,
                         gated_values({"i_standby": point["i_standby_A"]}, point["tuned"]),
                         "steering_complementary_gated_calibrated", ("complementary", "complementary_read_noise"))


def _input_nrmse_row() -> list[str] | None:
    """The same for the input-NRMSE study's last step at 1 ns (its inputs within 0.10 on the realistic read path),
    read from the committed study and Monte-Carlo; None without them."""
    import json

    from cosim.circuit_training.complementary_tails import gated_values
    from cosim.circuit_training.input_nrmse import MC_VARIANT
    from cosim.circuit_training.standby_gating import BUF_BIAS_RATIO
    from cosim.paths import input_nrmse_path

    path = input_nrmse_path()
    if path is None:
        return None
    last = json.loads(path.read_text())["steps"][-1]
    at, fb, nv = last["by_t"]["1ns"], last["feedback"], last["neuron"]
    return _steering_row(f"gated steering input cells, complementary tails ({fb['i_standby'] * 1e6:g} uA standby), "
                         f"pairs {fb['w_st'] * 1e6:g} um, line followers at {fb['i_dw_buf'] * 1e3:g} mA (the "
                         "input-NRMSE study's last step; committed, not rerun: docs/results/input_nrmse)",
                         at["cosim"], at["node_energy_J"], BUF_BIAS_RATIO, gated_values(fb, last["feedback_tuned"]),
                         MC_VARIANT, ("fast", "fast_read_noise", "fast_read_noise_57mV"),
                         timing=f"0.5 ns pulse, 1 ns per sample; realistic read (norton, row gating, parasitics, "
                                f"noiseless ideal virtual ground at neuron gain {last['neuron_gain']:g}); the neuron's "
                                f"tail {nv['i_bias'] * 1e6:g} uA, loads {nv['r_load'] / 1e3:g} kOhm, pair "
                                f"{nv['w_in'] * 1e6:g} um",
                         y_nrmse=f"{at['cosim']['cosim_y_nrmse']:.3f}")


def _node_levers_row() -> list[str] | None:
    """The same for the node-levers study's yield point at 1 ns (the 1 ns point with the sizing levers that keep its
    calibrated yield), read from the committed study and Monte-Carlo; None without them."""
    import json

    from cosim.circuit_training.node_levers import MC_VARIANTS, NEURON_GAIN, training_of
    from cosim.circuit_training.standby_gating import BUF_BIAS_RATIO
    from cosim.paths import node_levers_path

    path = node_levers_path()
    if path is None:
        return None
    table = json.loads(path.read_text())
    point = table["yield_point"]
    t = training_of(table, point)
    words = (f"extracted, {table['epochs']} epochs, the \"1\" and label levels calibrated, through the read noise "
             f"(V_source {1e3 * table['learning_v_source_V']:g} mV, sigma_z "
             f"{table['read_side']['sigma_z_at_zero_weights']:.3g}): {100 * t['test_accuracy_noisy_read']:.2f} % read "
             f"through it; ideal {100 * table['ideal_test_accuracy']:.2f} % (committed, not rerun: "
             "docs/results/node_levers)")
    return _steering_row(f"the 1 ns point with the node-levers study's levers ({point['name']}; committed, not rerun: "
                         "docs/results/node_levers)",
                         point["cosim"], {"golden": {"mean": point["node_feedback_J"]}}, BUF_BIAS_RATIO,
                         point["values"], MC_VARIANTS["yield point"], (), training_words=words,
                         timing=f"0.5 ns pulse, 1 ns per sample; realistic read (norton, row gating, parasitics, "
                                f"noiseless ideal virtual ground at neuron gain {NEURON_GAIN:g}); no wire on the dw line",
                         y_nrmse=f"{point['cosim']['cosim_y_nrmse']:.3f}")


def _preamp_gain_row() -> list[str] | None:
    """The same for the pre-amplifier-gain study's design at 1 ns (the node-levers yield point with the 120 nm
    pre-amplifier pair: not a design point, its yield is below issue 19's), read from the committed study and
    Monte-Carlo; None without them."""
    import json

    from cosim.circuit_training.node_levers import NEURON_GAIN
    from cosim.circuit_training.preamp_gain import MC_VARIANT
    from cosim.circuit_training.standby_gating import BUF_BIAS_RATIO
    from cosim.paths import preamp_gain_path

    path = preamp_gain_path()
    if path is None:
        return None
    table = json.loads(path.read_text())
    design, tr = table["steps"][table["design_step"]], table["training"]
    accs = [s["inference"]["40 mV"]["accuracy"] for s in tr["seeds"]]
    words = (f"extracted, {table['epochs']} epochs, the \"1\" and label levels calibrated, learned through the read "
             f"noise at {tr['learning']} (sigma_z {tr['read_side']['sigma_z_at_zero_weights']:.3g}) and classified "
             f"through 40 mV: {100 * min(accs):.2f}-{100 * max(accs):.2f} % over {len(accs)} seeds; ideal "
             f"{100 * table['ideal_test_accuracy']:.2f} % (committed, not rerun: docs/results/preamp_gain)")
    return _steering_row(f"the node-levers yield point with the pre-amplifier's gain ({design['name']}; committed, "
                         "not rerun: docs/results/preamp_gain)",
                         design["cosim"], {"golden": {"mean": design["node_feedback_J"]}}, BUF_BIAS_RATIO,
                         design["values"], MC_VARIANT, (), training_words=words,
                         timing=f"0.5 ns pulse, 1 ns per sample; realistic read (norton, row gating, parasitics, "
                                f"noiseless ideal virtual ground at neuron gain {NEURON_GAIN:g}); no wire on the dw line",
                         y_nrmse=f"{design['cosim']['cosim_y_nrmse']:.3f}")


def _wire_neuron_row() -> list[str] | None:
    """The same for the wire-and-neuron study's chosen 1 fF try at 1 ns (the yield point's feedback with its dw line
    followers below the current scaled with 1 fF of wire per cell, behind a faster neuron), read from the committed
    study and Monte-Carlo; None without them."""
    import json

    from cosim.circuit_training.standby_gating import BUF_BIAS_RATIO
    from cosim.circuit_training.wire_neuron import MC_VARIANT, MC_WIRE_F_PER_CELL, chosen, learned_words, wire_row
    from cosim.paths import wire_neuron_path

    path = wire_neuron_path()
    if path is None:
        return None
    table = json.loads(path.read_text())
    row = wire_row(table, MC_WIRE_F_PER_CELL)
    pick = chosen(row)
    training = next((t for t in table["trainings"] if t["wire_F_per_cell"] == MC_WIRE_F_PER_CELL), None)
    if pick is None or training is None:
        return None
    words = (f"extracted, {table['epochs']} epochs, the \"1\" and label levels calibrated, learned through the read "
             f"noise at {table['learning']} (sigma_z {table['read_side']['sigma_z_at_zero_weights']:.3g}): "
             f"{learned_words(table, training)}; ideal {100 * table['ideal_test_accuracy']:.2f} % (committed, not rerun: "
             "docs/results/wire_neuron)")
    return _steering_row(f"the node-levers yield point with {MC_WIRE_F_PER_CELL * 1e15:g} fF of wire per cell on the dw "
                         f"line, its followers x{pick['factor']:g} of those scaled with it, behind a faster neuron "
                         "(committed, not rerun: docs/results/wire_neuron)",
                         pick["cosim"], {"golden": {"mean": pick["node_feedback_J"]}}, BUF_BIAS_RATIO, pick["values"],
                         MC_VARIANT, (), training_words=words,
                         timing=f"0.5 ns pulse, 1 ns per sample; realistic read (norton, row gating, parasitics, "
                                f"noiseless ideal virtual ground at neuron gain {table['neuron_gain']:g}); the neuron's "
                                f"tail {table['neuron']['i_bias'] * 1e6:g} uA, loads {table['neuron']['r_load'] / 1e3:g} "
                                f"kOhm, pair {table['neuron']['w_in'] * 1e6:g} um; {MC_WIRE_F_PER_CELL * 1e15:g} fF of "
                                "wire per cell (assumed)",
                         y_nrmse=f"{pick['cosim']['cosim_y_nrmse']:.3f}")


def _stretch_row() -> list[str] | None:
    """The same for the stretch study's best step at 0.5 ns per sample (the yield point with the block's speed levers:
    no Monte-Carlo, it misses the NRMSE target), read from the committed study; None without it."""
    import json

    from cosim.circuit_training.standby_gating import BUF_BIAS_RATIO
    from cosim.circuit_training.stretch import learned_words, worst_nrmse
    from cosim.paths import stretch_path

    path = stretch_path()
    if path is None:
        return None
    table = json.loads(path.read_text())
    best, tr = table["steps"][table["best_step"]], table["training"]
    words = (f"extracted, {table['epochs']} epochs, the \"1\" and label levels calibrated, learned through the 0.5 ns "
             f"read at {tr['learning_v_source_V'] * 1e3:.3g} mV (sigma_z "
             f"{table['read_side']['sigma_z_at_zero_weights']:.3g}; the 1 ns {tr['learning']} read's): "
             f"{learned_words(table)}; ideal {100 * table['ideal_test_accuracy']:.2f} % (committed, not rerun: "
             "docs/results/stretch)")
    met = worst_nrmse(best) <= table["nrmse_target"]
    return _steering_row(f"the node-levers yield point at 0.5 ns per sample with the block's speed levers "
                         f"({best['name']}; committed, not rerun: docs/results/stretch)",
                         best["cosim"], {"golden": {"mean": best["node_feedback_J"]}}, BUF_BIAS_RATIO,
                         best["values"], None, (), training_words=words,
                         timing=f"0.5 ns pulse, 0.5 ns per sample; realistic read (norton, row gating, parasitics, "
                                f"noiseless ideal virtual ground at neuron gain {best['neuron_gain']:g}); no wire on "
                                "the dw line",
                         y_nrmse=f"{best['cosim']['cosim_y_nrmse']:.3f}",
                         yield_words=("not run" if met else
                                      f"not run: it misses NRMSE {table['nrmse_target']:g}, so it is not a design point"))


def _steering_row(label: str, cosim: dict, node_energy_J: dict, bias_ratio: float, cells: dict,
                  mc_variant: str | None, trainings: tuple[str, ...], timing: str = "0.5 ns pulse, 0.5 ns per sample",
                  y_nrmse: str = "-", training_words: str | None = None,
                  yield_words: str | None = None) -> list[str] | None:
    """A fast-path table row of a committed steering-cell point (default at 0.5 ns per sample): its co-simulated
    NRMSE, its node's feedback energy, its transistors (counted from the rendered netlist), its trainings (the
    committed steering_training runs named, or ``training_words``) and its yield (its committed Monte-Carlo's, or
    ``yield_words`` where ``mc_variant`` is None: a point without one)."""
    import json

    from circuits.registry import get_block
    from cosim.paths import feedback_mc_path
    from cosim.sweep.analysis import mc_yield_line

    mc = None if mc_variant is None else feedback_mc_path("opfree_feedback", mc_variant)
    if mc is None and yield_words is None:
        return None
    feedback = get_block("opfree_feedback")
    cells = {"input_stage": 1, **cells}
    # with steering cells the shared line followers appear with the first input: count per input from the second
    per_input = _feedback_transistors(feedback, 2, cells) - _feedback_transistors(feedback, 1, cells)
    return [f"current_neuron + opfree_feedback, {label}", timing,
            f"{cosim['cosim_i_write_nrmse_bias']:.3f} (inputs 300 / 400: {cosim['cosim_i_write_nrmse_input_300']:.3f} / "
            f"{cosim['cosim_i_write_nrmse_input_400']:.3f})", y_nrmse,
            f"the node's whole feedback, {node_energy_J['golden']['mean']:.3g} J for its 784 inputs (the "
            f"golden stream's mean; followers' bias diode at 1/{bias_ratio:g})",
            f"{_feedback_transistors(feedback, 1, cells) - per_input} + {per_input} per input",
            training_words if training_words is not None else _steering_training_words(trainings),
            yield_words if mc is None else "committed, not rerun: " + mc_yield_line(json.loads(mc.read_text()))]


def _steering_training_words(trainings: tuple[str, ...]) -> str:
    """The committed trainings of a row's point (steering_training/<plain>, then each <noisy> run), without and with
    read noise, in words; or that there are none."""
    import json

    from cosim.paths import committed_path

    paths = [committed_path("docs", "results", "steering_training", where, "train.json") for where in trainings]
    if any(p is None for p in paths):
        return "not trained with these cells"
    s, *noisy = (json.loads(p.read_text()) for p in paths)
    words = []
    for n in noisy:
        rn = n["hardware"]["read_noise"]
        words.append(f"through the read noise sigma_z {rn['sigma_z_at_zero_weights']:.3g} (V_source {rn['v_source_V']:g} "
                     f"V, {rn['t_sample_s'] * 1e9:g} ns): {100 * n['test_accuracy'][-1]:.2f} %, read once through it "
                     f"{100 * rn['test_accuracy_noisy_read']:.2f} %")
    return (f"extracted, {len(s['test_accuracy'])} epochs: {100 * s['test_accuracy'][-1]:.2f} % test; "
            + "; ".join(words) + f"; ideal {100 * s['hardware']['ideal_test_accuracy'][-1]:.2f} % "
            "(committed, not rerun: docs/results/steering_training)")


def _committed_input_nrmse() -> str:
    """The committed input-NRMSE study (what the steering input writes need at 1 ns), in one sentence."""
    from cosim.circuit_training.input_nrmse import summary_line
    from cosim.paths import input_nrmse_path

    return _committed_sentence(input_nrmse_path(), summary_line)


def _committed_path_budget() -> str:
    """The committed path budget (which stages make the steering writes' error), in one sentence."""
    from cosim.circuit_training.path_budget import summary_line
    from cosim.paths import path_budget_path

    return _committed_sentence(path_budget_path(), summary_line)


def _committed_conditions_learning() -> str:
    """The committed conditions study's sentence (read, not rerun)."""
    from cosim.circuit_training.conditions_learning import summary_line
    from cosim.paths import conditions_learning_path

    return _committed_sentence(conditions_learning_path(), summary_line)


def _committed_label_calibration() -> str:
    """The committed label-calibration study's sentence beside the conditions study's rows it improves (read, not
    rerun)."""
    from cosim.circuit_training.label_calibration import committed_without, summary_line
    from cosim.paths import label_calibration_path

    return _committed_sentence(label_calibration_path(), lambda table: summary_line(table, committed_without()))


def _committed_node_levers() -> str:
    """The committed node-levers study (where the 1 ns point's node spends, and the sizing levers), in one sentence."""
    from cosim.circuit_training.node_levers import summary_line
    from cosim.paths import node_levers_path

    return _committed_sentence(node_levers_path(), summary_line)


def _committed_learning_read() -> str:
    """The committed learning-read study (learn through a cheap read, classify through a quiet one), in one
    sentence."""
    from cosim.circuit_training.learning_read import summary_line
    from cosim.paths import learning_read_path

    return _committed_sentence(learning_read_path(), summary_line)


def _committed_preamp_gain() -> str:
    """The committed pre-amplifier-gain study (smaller cell tails, and the dw line's wire), in one sentence."""
    from cosim.circuit_training.preamp_gain import summary_line
    from cosim.paths import preamp_gain_path

    return _committed_sentence(preamp_gain_path(), summary_line)


def _committed_wire_neuron() -> str:
    """The committed wire-and-neuron study (the dw line's wire at 1 ns behind a faster neuron), in one sentence."""
    from cosim.circuit_training.wire_neuron import summary_line
    from cosim.paths import wire_neuron_path

    return _committed_sentence(wire_neuron_path(), summary_line)


def _committed_condition_trims() -> str:
    """The committed condition-trims study (the 1 fF point at every condition, and the trims that win back what heat
    and slow corners take), in one sentence."""
    from cosim.circuit_training.condition_trims import summary_line
    from cosim.paths import condition_trims_path

    return _committed_sentence(condition_trims_path(), summary_line)


def _committed_swing_hold() -> str:
    """The committed swing-hold study (the dw cell's loads trimmed at each condition to hold k_steer within the
    yield-tested bound, with each hold's Monte-Carlo and trainings), in one sentence."""
    from cosim.circuit_training.swing_hold import summary_line
    from cosim.paths import swing_hold_path

    return _committed_sentence(swing_hold_path(), summary_line)


def _committed_hold_learning() -> str:
    """The committed hold-learning study (the swing holds trained over ten seeds, and which table lowers the
    fast-NMOS corners' learning), in one sentence."""
    from cosim.circuit_training.hold_learning import summary_line
    from cosim.paths import hold_learning_path

    return _committed_sentence(hold_learning_path(), summary_line)


def _committed_trim_yield() -> str:
    """The committed trim-yield study (the calibrated Monte-Carlo of each point the condition trims serve, at its
    condition), in one sentence."""
    from cosim.circuit_training.trim_yield import summary_line
    from cosim.paths import trim_yield_path

    return _committed_sentence(trim_yield_path(), summary_line)


def _committed_stretch() -> str:
    """The committed stretch study (the yield point at 0.5 ns per sample, stage by stage), in one sentence."""
    from cosim.circuit_training.stretch import summary_line
    from cosim.paths import stretch_path

    return _committed_sentence(stretch_path(), summary_line)


def _committed_node_budget() -> str:
    """The committed node energy budget (every term at issue 19's operating points), in one sentence."""
    from cosim.circuit_training.node_budget import summary_line
    from cosim.paths import node_budget_path

    return _committed_sentence(node_budget_path(), summary_line)


def _fast_path_section(out: Path, engine, mnist) -> tuple[Section, list[dict]]:
    """The paper's path and the op-amp-free one, side by side at nanosecond samples, simulated here."""
    from circuits.registry import get_block
    from cosim.cosimulation import harness

    rows, measured = [], []
    for kind in FAST_PATH_KINDS:
        config = harness.CosimConfig(neuron=kind, pulse="0.5ns", t_sample=FAST_PATH_T_SAMPLE_S)
        _log(f"co-simulating {config.neuron_block} + {config.feedback_block} at 1 ns per sample ...")
        result = harness.run(config, engine, mnist=mnist, progress=_log)
        harness.write_outputs(result, out / "fast_path" / harness.output_tag(config))
        feedback = get_block(config.feedback_block)

        bare = _feedback_transistors(feedback, 0)
        e = result.energy["per_sample_mean_J"]
        measured.append({"neuron": kind, "feedback_block": config.feedback_block, "t_sample_s": config.t_sample_s,
                         "i_write NRMSE": result.metrics["i_write"]["nrmse"], "y NRMSE": result.metrics["y"]["nrmse"],
                         "E/sample total (J)": e["total"], "E/sample feedback (J)": e["feedback"]})
        rows.append([f"{config.neuron_block} + {config.feedback_block}", "0.5 ns pulse, 1 ns per sample",
                     f"{result.metrics['i_write']['nrmse']:.3f}", f"{result.metrics['y']['nrmse']:.3f}",
                     f"{e['total']:.3g} J (feedback {e['feedback']:.3g} J)",
                     f"{bare} + {_feedback_transistors(feedback, 1) - bare} per input",
                     _committed_accuracy(kind),
                     _committed_yield(config.feedback_block)])
    rows += [row for row in (_gated_steering_row(), _complementary_steering_row(), _input_nrmse_row(),
                             _node_levers_row(), _preamp_gain_row(), _wire_neuron_row(), _stretch_row())
                 if row is not None]
    header = ["path", "timing", "i_write NRMSE (bias)", "y NRMSE", "energy per sample (neuron + feedback, no inputs)",
              "feedback transistors", "200-epoch accuracy", "yield"]
    return Section("Two learning paths at nanosecond samples (issue 19)", paragraphs=[
        "The paper's current neuron and SGD feedback (op-amp subtractors) beside the same neuron with opfree_feedback "
        "(followers, Gilbert cells, passive sums, transconductor writes; no op-amps), both at 0.5 ns write pulses and "
        f"1 ns per sample on {result.source}. Leaves out: the read path (ideal current source: no column, "
        "parasitics or noise; with them and vg_front_end neither path reaches NRMSE 0.10, its noise dominates; a front "
        "end bounded by one transistor lets the op-amp-free path reach it, at the read-side cost quoted below), mismatch and "
        "temperature (under 1 x Pelgrom neither feedback meets its checks with nominal trims; opfree_feedback does "
        "once each instance is calibrated: the yield column, whose calibration has ideal sensing, ideal or "
        "12-bit trim sources and no drift after it), the node's other "
        "input stages (0.29 mW each for opfree_feedback, 0.77 mW for sgd_feedback).", _committed_energy_levers(),
        _committed_read_floor(), _committed_front_end_floor(), _committed_node_budget(), _committed_input_nrmse(),
        _committed_path_budget(), _committed_conditions_learning(),
        _committed_label_calibration(), _committed_node_levers(), _committed_learning_read(),
        _committed_preamp_gain(), _committed_wire_neuron(), _committed_condition_trims(), _committed_trim_yield(),
        _committed_swing_hold(), _committed_hold_learning(), _committed_stretch()],
        tables=[(header, rows)]), measured


def _chips_section() -> Section:
    """The committed designer's table (``dwcosim chip-table``), read, not rerun."""
    import json

    from cosim.circuit_training.designer import report_section
    from cosim.paths import chip_table_path

    path = chip_table_path()
    return report_section(json.loads(path.read_text()) if path else None)


def _cmd_demo(args) -> int:
    from cosim.output.plotting import figures_in_background

    # the figures are drawn in another process while the simulations run (the engine uses one core)
    with figures_in_background():
        return _demo(args)


def _demo(args) -> int:
    from cosim.engines import get_engine

    from circuits.conditions import has_mosfets
    from circuits.registry import all_blocks
    from cosim.engines.conditions import AtConditions
    from cosim.engines.version import deck_provenance
    from cosim.output.files import write_deck

    out = Path(args.out)
    at = conditions_from_args(args)  # --temp / --corner: checked before anything runs
    provenance = deck_provenance(args.command_line)
    netlists = render_all(provenance)
    as_is = []  # blocks with no temperature or corner model: their decks stay at 27 C, TT
    if not at.nominal:
        for block in all_blocks():
            for kind in ("block", "testbench"):
                name = file_name(block.name, kind)
                if has_mosfets(netlists[name]):
                    netlists[name] = render(block.name, None, kind, provenance=provenance, conditions=at).text()
                elif block.name not in as_is:
                    as_is.append(block.name)
    write_deck(out / "netlists", netlists)
    with get_engine(args.engine) as plain:
        engine = plain if at.nominal else AtConditions(plain, at, mosfet_free_as_is=True)
        block_sections, blocks_ok, block_metrics = _block_sections(out, engine)
        conditions = None
        if args.conditions:
            from cosim.characterize.conditions_table import conditions_table

            _log("checks at every corner and temperature ...")
            table = conditions_table(engine)
            write_json(out / "conditions_table.json", table)
            conditions = conditions_sections(table, block_sections)
        reference, summary = _reference_section(out, args.mnist)
        cosim_sections, rows, w_max = _cosim_sections(out, engine, args.mnist)
        limits = _limits_section(block_metrics, rows, engine, w_max)
        read_path, read_rows = _read_path_section(out, engine, args.mnist)
        fast_path, fast_rows = _fast_path_section(out, engine, args.mnist)
    claims = Section("The paper's claims beside ours")
    ours = {
        "train accuracy after 200 epochs": f"{100 * summary['train_accuracy'][-1]:.2f} %" if summary else "needs MNIST",
        "test accuracy after 200 epochs": f"{100 * summary['test_accuracy'][-1]:.2f} %" if summary else "needs MNIST",
        "gain of eq. 8": f"{summary['gain_eq8']:.4g}" if summary else "see the golden stream (2.13e6)",
        "write energy, 200 epochs, 0.5 ns / 5 ns": (f"{summary['energy_total_J']['0.5ns']:.3g} J / "
                                                    f"{summary['energy_total_J']['5ns']:.3g} J") if summary else "needs MNIST",
        "total energy (write + read + neurons + feedback), 200 epochs, 0.5 ns / 5 ns": _energy_claim(summary, "total_J"),
        "total energy per synapse, 200 epochs, 0.5 ns / 5 ns": _energy_claim(summary, "per_synapse_J"),
        "Fig. 7 i_write, circuit vs analytic": "; ".join(
            f"{r['configuration']}: NRMSE {r['i_write NRMSE']:.3f}, r {r['i_write r']:.3f} (ideal read path)"
            for r in rows),
        "Fig. 7 i_write with the column, parasitics and noise": "; ".join(
            f"{r['configuration']}, front end {r['front end']}: NRMSE {r['i_write NRMSE']:.3f} +- "
            f"{r['spread (std over seeds)']:.3f}" for r in read_rows if r["read path"] == "norton + parasitics + noise"),
    }
    claims.tables.append((["quantity", "paper", "dwcosim"], [[k, v, ours[k]] for k, v in PAPER_CLAIMS.items()]))
    metrics = Section("Co-simulation metrics")
    if rows:
        header = list(rows[0])
        metrics.tables.append((header, [[f"{r[h]:.4g}" if isinstance(r[h], float) else str(r[h]) for h in header]
                                        for r in rows]))
    metrics.paragraphs.append("NRMSE: RMS error over the analytic range. The rows above use the ideal read path "
                              "(the crossbar as an ideal current source, no parasitics, no noise): see 'What the "
                              "ideal read path hides'. Settling margin: time between the write current's last "
                              "excursion beyond 1 % of full scale of its end-of-sample value and the sampling "
                              "instant; a sample is unsettled when that margin is under 5 % of the sample period, "
                              "or when it is late (its target moved and it did not follow). Design notes per "
                              "block: docs/blocks/.")
    intro = Section("What this is", paragraphs=[
        "Circuits of the on-chip learning design of Dankar et al. (J. Magn. Magn. Mater. 489, 165434, 2019) on "
        "the public PTM 65 nm models, simulated with ngspice and compared with the analytic SGD reference.",
        f"Netlists of every block: {len(netlists)} files under netlists/ (each runs with ngspice -b).",
    ])
    if not at.nominal:
        intro.paragraphs.append(
            f"Operating conditions: {at.label()} (--temp/--corner; corners are assumed shifts, docs/conditions.md) "
            "for every circuit with MOSFETs, netlists/ included. Without a temperature or corner model, and so as at "
            f"27 C, TT: the blocks {', '.join(as_is) or 'none'} and the behavioural parts of the co-simulations "
            "(the synapses' write resistors, the read path's sources). The paper's claims and the documented "
            "numbers are at 27 C, TT: expect them to differ here.")
    elif conditions is None:
        intro.paragraphs.append("Operating conditions: everything here is at 27 C, TT. `dwcosim demo --conditions` "
                                "adds every block's checks at -40 / 27 / 125 C and the corner x temperature table "
                                "(`dwcosim conditions`; docs/conditions.md).")
    sections = ([intro, claims, metrics, limits, read_path] + cosim_sections + [fast_path, reference, _chips_section()]
                + ([conditions] if conditions is not None else []) + block_sections)
    atomic_write_text(out / "index.html", render_html("dwcosim report", sections))
    write_json(out / "summary.json", {"cosim": rows, "read_path": read_rows, "fast_path": fast_rows, "blocks_ok": blocks_ok,
                                       "reference": summary if summary else None})
    print(f"wrote {out / 'index.html'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the main job and write a self-contained HTML report",
                       description="Characterize every block against its analytic model, run the SGD "
                                   "reference (when MNIST is available) and both paper co-simulation "
                                   "configurations, and write OUT/index.html with every figure and metric.")
    p.add_argument("--out", default="report", metavar="DIR", help="report directory (default: ./report)")
    p.add_argument("--mnist", default=None, metavar="DIR",
                   help="MNIST directory (else $MNIST_DIR, else the cache; without it the golden stream is used)")
    p.add_argument("--conditions", action="store_true",
                   help="also every block's checks at -40 / 27 / 125 C and at each corner (a few minutes more)")
    add_conditions_options(p)
    add_engine_option(p)
    p.set_defaults(func=_cmd_demo)
