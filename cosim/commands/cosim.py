"""``dwcosim cosim``: neuron + feedback circuits on the analytic I_read stream (paper Fig. 7)."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from circuits.errors import InputError
from circuits.params import parse_assignments, parse_number
from circuits.validate import check_int, check_real
from cosim.commands._common import (add_conditions_options, add_engine_option, add_front_end_noise_option,
                                   add_keep_raw_option, conditions_from_args)
from cosim.engines.conditions import AtConditions
from cosim.engines.recorder import DeckRecorder
from cosim.output.files import to_json

DEFAULT_CHUNK = 2000


def _parse_pulse(text: str) -> str:
    from circuits.device import pulse_key

    return pulse_key(text.strip().replace(" ", ""))


def _read_path(args):
    """The read path the flags ask for. With --read-ladder it is the ladder's loaded base (norton:
    its V_source, front end and cell capacitance; the ladder adds parasitics and noise itself)."""
    from circuits.device import PAPER
    from cosim.cosimulation.read_path import ReadPath

    if args.read_ladder:
        for flag, given in (("read", args.read != "ideal"), ("parasitics", args.parasitics), ("noise", args.noise)):
            if given:
                raise InputError("not with --read-ladder: the ladder runs ideal, norton, + parasitics and "
                                 "+ noise itself", flag)
    seeded = args.noise or args.read_ladder
    for flag, given in (("noise_seed", args.noise_seed), ("noise_seeds", args.noise_seeds),
                        ("front_end_noise", args.front_end_noise)):
        if given is not None and not seeded:
            raise InputError("applies only with --noise (or --read-ladder)", flag)
    return ReadPath(model="norton" if args.read_ladder else args.read,
                    v_source_V=PAPER.V_source_V if args.v_source is None else parse_number(args.v_source, "--v-source"),
                    front_end=args.front_end,
                    c_cell_F=None if args.c_cell is None else parse_number(args.c_cell, "--c-cell"),
                    parasitics=args.parasitics, noise=args.noise,
                    noise_seed=0 if args.noise_seed is None else args.noise_seed, row_gating=args.row_gating,
                    front_end_e_n_V_per_rtHz=(None if args.front_end_noise is None
                                              else parse_number(args.front_end_noise, "--front-end-noise")),
                    neuron_gain=1.0 if args.neuron_gain is None else parse_number(args.neuron_gain, "--neuron-gain"))


def _metric_line(name: str, m: dict, spread: dict | None, unit: str = "") -> str:
    """One metric group; over several noise seeds the mean of each figure (the seed-0 run's own
    NRMSE in brackets: its waveforms are the ones written)."""
    err_key = f"max_abs_error{'_' + unit if unit else ''}"
    if spread and spread[f"{name}.nrmse"]["n"] > 1:
        mean = {k: spread[f"{name}.{k}"]["mean"] for k in ("nrmse", "nrmse_rms", "median_rel_error", err_key,
                                                           "pearson_r")}
        s = spread[f"{name}.nrmse"]
        return (f"NRMSE {mean['nrmse']:.4f} +- {s['std']:.4f} (mean over {s['n']} noise seeds; the written seed's "
                f"{m['nrmse']:.4f}), over RMS {mean['nrmse_rms']:.4f}, median rel. error {mean['median_rel_error']:.3g}, "
                f"max |error| {mean[err_key]:.3g}{' ' + unit if unit else ''}, r {mean['pearson_r']:.4f} (means)")
    return (f"NRMSE {m['nrmse']:.4f}, over RMS {m['nrmse_rms']:.4f}, median rel. error "
            f"{m['median_rel_error']:.3g}, max |error| {m[err_key]:.3g}{' ' + unit if unit else ''}, r {m['pearson_r']:.4f}")


def _cmd_cosim(args) -> int:
    from cosim.cosimulation import harness
    from cosim.engines import get_engine
    from cosim.training.streams import check_node, parse_iterations

    start, stop = parse_iterations(args.iterations)
    config = harness.CosimConfig(
        neuron=args.neuron, pulse=_parse_pulse(args.t_pulse) if args.t_pulse else None,
        node=check_node(args.node), epoch=args.epoch, start=start, stop=stop, inputs=tuple(args.input),
        sample_fraction=args.sample_fraction,
        t_sample=None if args.t_sample is None else parse_number(args.t_sample, "--t-sample"),
        neuron_overrides=parse_assignments(args.set_neuron), feedback_overrides=parse_assignments(args.set_feedback),
        read=_read_path(args), probe_stages=args.stage_budget is not None,
    )
    settled = _settled_config(args, config)
    if args.require_nrmse is not None:
        check_real("require_nrmse", args.require_nrmse, 0.0, lo_open=True)
    if args.noise_seeds is None:
        args.noise_seeds = harness.NOISE_SEEDS
    check_int("noise_seeds", args.noise_seeds, 1, 1000)
    n = stop - start
    if config.read.noise and n > args.chunk:
        raise InputError(f"noise is simulated in one window of up to --chunk samples; {n} samples were asked "
                         "for: give a shorter --iterations or a larger --chunk", "noise")
    if settled is not None and n > args.chunk:
        raise InputError(f"the stage budget runs one window of up to --chunk samples; {n} were asked for",
                         "stage_budget")
    if args.read_ladder and n > args.chunk:
        raise InputError(f"the read-path ladder runs one window of up to --chunk samples; {n} were asked for",
                         "read_ladder")
    conditions = conditions_from_args(args)
    out = Path(args.out)
    stream, source = harness.load_stream(config, args.mnist)
    harness.refuse_ineffective_overrides(config, stream)  # refuse bad --set values before ngspice starts
    harness.print_progress(f"stream: {source}")
    with get_engine(args.engine) as engine, tempfile.TemporaryDirectory(prefix="dwcosim-cosim-") as tmp:
        if args.read_ladder:
            return _ladder(args, config, engine, stream, source, out, conditions)
        engine = AtConditions(DeckRecorder(engine, out / "netlists", args.command_line, args.keep_raw), conditions)
        spread = None
        if n > args.chunk:
            result = harness.run_chunked(config, engine, stream, args.chunk, out / "samples.csv",
                                         progress=harness.print_progress, data_dir=Path(tmp))
        else:
            runs, spread = harness.run_seeds(config, engine, stream, args.noise_seeds, harness.print_progress,
                                             data_dir=Path(tmp))
            result = runs[0]
        budget = None
        if settled is not None:
            from cosim.cosimulation.stage_budget import stage_budget

            harness.print_progress(f"stage budget: the same co-simulation at {settled.t_sample_s * 1e9:g} ns per sample")
            budget = stage_budget(result, harness.run(settled, engine, stream=stream, data_dir=Path(tmp)))
    result.source = source
    paths = harness.write_outputs(result, out, over_seeds=spread, decks=engine.summary(),
                                  conditions=conditions.describe())
    data = harness.results_dict(result, spread)
    if budget is not None:
        from cosim.cosimulation.stage_budget import write_files

        paths += write_files(budget, out)
        data["stage_budget"] = budget
    m = result.metrics
    nrmse = data["headline"]["i_write_nrmse"]
    if args.json:
        print(to_json(data))
    else:
        print(f"{config.neuron_block} + {config.feedback_block}, {config.pulse} pulses, {config.t_sample_s * 1e9:g} ns per sample, "
              f"node {config.node}, iterations {start}:{stop} ({source})")
        rp = data["read_path"]
        print(f"  read path: {rp['label']}" + (f", front end {rp['front_end']}" if rp.get("front_end") else "")
              + (f", neuron gain {config.read.neuron_gain:g}" if config.read.neuron_gain != 1.0 else "")
              + f", V_source {config.read.v_source_V:g} V; leaves out: {'; '.join(rp['leaves_out'])}")
        print(f"  i_write: {_metric_line('i_write', m['i_write'], spread, 'A')}")
        print(f"  y:       {_metric_line('y', m['y'], spread)}")
        print(f"  settling margin: min {m['settling_margin_s']['min'] * 1e9:.3f} ns, "
              f"{m['settling_margin_s']['samples_unsettled']} of {len(result.samples)} samples unsettled "
              "(not settled to 1 % of full scale, or late)")
        if data.get("energy"):
            from cosim.cosimulation.energy import summary_line

            print(f"  {summary_line(data['energy'])}; leaves out: {'; '.join(data['energy']['leaves_out'])}")
        if result.solver.get("retried"):
            print(f"  solver: {result.solver['note']} ({result.solver.get('first_run', '')})")
        if budget is not None:
            from cosim.cosimulation.stage_budget import budget_lines

            print("\n".join("  " + line for line in budget_lines(budget)))
        print(f"  wall {result.wall_s:.2f} s (ngspice {result.ngspice_s:.2f} s); wrote " + ", ".join(map(str, paths))
              + f"; the {len(engine.decks)} simulated decks in {out / 'netlists'} (ngspice -b -r NAME.raw NAME.cir)")
    return _require(args, nrmse, config)


def _settled_config(args, config):
    """--stage-budget SECONDS: the same co-simulation at that (slower) sample time, or None. Refused with what it
    cannot separate from lateness: read noise, the read-path ladder."""
    import dataclasses

    if args.stage_budget is None:
        return None
    for flag, given in (("read_ladder", args.read_ladder), ("noise", args.noise)):
        if given:
            raise InputError(f"not with --{flag.replace('_', '-')}: the stage budget compares one noiseless "
                             "co-simulation at two sample times", "stage_budget")
    t_settled = parse_number(args.stage_budget, "--stage-budget")
    check_real("stage_budget", t_settled, config.t_sample_s, 1e-6, lo_open=True, unit="s")
    return dataclasses.replace(config, t_sample=t_settled)


def _require(args, nrmse: float, config=None) -> int:
    """PASS / FAIL (stdout; stderr with --json): against --require-nrmse, which sets the exit status (a miss exits 1), or,
    without it, against the target of the paper's figure this configuration is (informational)."""
    if args.require_nrmse is None:
        from cosim.presets import preset_for

        preset = config and preset_for(config.neuron, config.pulse, config.t_sample_s)
        if preset and preset.i_write_nrmse_target is not None:
            ok = nrmse <= preset.i_write_nrmse_target
            print(f"{'PASS' if ok else 'FAIL'}: i_write NRMSE {nrmse:.4f} {'<=' if ok else '>'} "
                  f"{preset.i_write_nrmse_target:g}, the match {preset.figure} implies (informational: "
                  "--require-nrmse X sets the exit status)", file=sys.stderr if args.json else sys.stdout)
        return 0
    ok = nrmse <= args.require_nrmse
    print(f"{'PASS' if ok else 'FAIL'}: i_write NRMSE {nrmse:.4f} {'<=' if ok else '>'} {args.require_nrmse:g} "
          "(--require-nrmse)", file=sys.stderr if args.json else sys.stdout)
    return 0 if ok else 1


def _ladder(args, config, engine, stream, source, out: Path, conditions) -> int:
    """The honest Fig. 7: ideal, norton, + parasitics, + noise, side by side."""
    from cosim.cosimulation import harness
    from cosim.output.files import write_json

    recorders = {}

    def step_engine(label: str):
        return recorders.setdefault(label, AtConditions(DeckRecorder(
            engine, out / harness.ladder_slug(label) / "netlists", args.command_line, args.keep_raw), conditions))

    rows = harness.read_ladder(config, engine, stream, args.noise_seeds, harness.print_progress, step_engine)
    paths = []
    for row in rows:
        row["result"].source = source
        paths += harness.write_outputs(row["result"], out / harness.ladder_slug(row["label"]),
                                       over_seeds=row["over_seeds"], decks=recorders[row["label"]].summary(),
                                       conditions=conditions.describe())
    data = {"configuration": {"neuron": config.neuron_block, "t_pulse": config.pulse, "t_sample_s": config.t_sample_s,
                              "node": config.node, "iterations": [config.start, config.stop], "stream_source": source,
                              "conditions": conditions.describe()},
            "ladder": [{k: v for k, v in row.items() if k != "result"} for row in rows]}
    paths.append(out / "read_ladder.json")
    write_json(paths[-1], data)
    paths.append(harness.ladder_png(rows, config, out / "read_ladder.png"))
    if args.json:
        print(to_json(data))
    else:
        print(f"{config.neuron_block}, {config.pulse} pulses, {config.t_sample_s * 1e9:g} ns per sample ({source}): "
              "what the ideal read path hides")
        width = max(30, *(len(row["label"]) for row in rows))
        for row in rows:
            s = row["over_seeds"]["i_write.nrmse"]
            spread = f" +- {s['std']:.4f} over {s['n']} seeds" if s["n"] > 1 else ""
            print(f"  {row['label']:<{width}} i_write NRMSE {s['mean']:.4f}{spread} (over RMS "
                  f"{row['over_seeds']['i_write.nrmse_rms']['mean']:.3f}), y NRMSE "
                  f"{row['over_seeds']['y.nrmse']['mean']:.4f}; leaves out: {'; '.join(row['read_path']['leaves_out'])}")
        print("  wrote " + ", ".join(map(str, paths)))
    return _require(args, rows[-1]["over_seeds"]["i_write.nrmse"]["mean"], config)


def register(sub) -> None:
    p = sub.add_parser(
        "cosim", help="run the neuron + SGD feedback circuits on an analytic I_read stream (paper Fig. 7)",
        description="Drive the transistor-level neuron and feedback circuits with the analytic I_read of one "
                    "output node (held for one t_pulse per sample) and the target Y; compare the circuit's "
                    "y and write currents with the SGD reference. Writes results.json, samples.csv and "
                    "the Fig. 7 PNGs under --out.")
    p.add_argument("--neuron", choices=("voltage", "current", "current_opfree"), default="voltage",
                   help="voltage: gain chain + differential pair (Fig. 3(a)); current: current-input neuron "
                        "(Fig. 4(a)); current_opfree: the current neuron with the op-amp-free feedback "
                        "(opfree_feedback, issue 19; 0.5ns pulses by default). Default: voltage")
    p.add_argument("--t-pulse", default=None, metavar="WIDTH",
                   help="time per sample = write pulse width, 0.5ns or 5ns (default: 0.5ns for the voltage and current_opfree "
                        "neuron, 5ns for the current neuron, as in the paper)")
    p.add_argument("--t-sample", default=None, metavar="SECONDS",
                   help="time each sample is held, e.g. 200n for 200 ns (default: the pulse width); the "
                        "write-current scale still follows --t-pulse. Shows what longer samples would give")
    p.add_argument("--node", type=int, default=1, help="output node 1..10 (node 1 = digit 0; default 1)")
    p.add_argument("--epoch", type=int, default=1, help="training epoch, from 1 (default 1)")
    p.add_argument("--iterations", default="0:50", metavar="A:B",
                   help="iterations A..B-1 within the epoch (default 0:50, the paper's Fig. 7)")
    p.add_argument("--input", type=int, action="append", default=[], metavar="M",
                   help="also compare the write current of input synapse M (1..784); repeatable; needs MNIST")
    p.add_argument("--sample-fraction", type=float, default=0.9,
                   help="where in each sample period the circuit is read, as a fraction of t_pulse (default 0.9)")
    p.add_argument("--set-neuron", action="append", default=[], metavar="NAME=VALUE",
                   help="override a neuron block parameter (see `dwcosim params voltage_neuron`)")
    p.add_argument("--set-feedback", action="append", default=[], metavar="NAME=VALUE",
                   help="override a feedback parameter: sgd_feedback's, or opfree_feedback's with --neuron current_opfree "
                        "(see `dwcosim params sgd_feedback`)")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="N",
                   help=f"simulate streams longer than N samples in windows of N (bounded memory; default {DEFAULT_CHUNK})")
    add_engine_option(p)
    add_conditions_options(p)
    p.add_argument("--mnist", default=None, metavar="DIR",
                   help="MNIST directory (else $MNIST_DIR, else the cache; without MNIST the committed golden "
                        "stream is used when it covers the request)")
    r = p.add_argument_group("read path (docs/read_path.md)")
    r.add_argument("--read", choices=("ideal", "norton", "column"), default="ideal",
                   help="ideal: the analytic I_read as an ideal current source (the paper's assumption; default); "
                        "norton: the column's short-circuit current with its output conductance G_col (about 7 S) "
                        "and capacitance; column: the node's real 785-row column (slow: validation windows)")
    r.add_argument("--v-source", default=None, metavar="VOLTS",
                   help="read voltage per unit input, 100u .. 500m (default 1m, the paper's); the neuron's input scale "
                        "follows it")
    r.add_argument("--front-end", default=None, metavar="NAME",
                   help="between the column and the neuron: voltage neuron 'recalibrated' (default: the rload_front_end block, "
                        "eq. 8's gain x (1 + G_col R_load), trims solved for the window's G_col) or 'direct'; current "
                        "neuron 'direct' (default), "
                        "'virtual_ground' (the vg_front_end block, V_source 0.082..0.6 V) or 'ideal_virtual_ground' (a bound)")
    add_front_end_noise_option(r, "--front-end ideal_virtual_ground and --noise or --read-ladder")
    r.add_argument("--neuron-gain", default=None, metavar="K",
                   help="the virtual ground (virtual_ground or ideal_virtual_ground) delivers K x eq. 7's current per "
                        "unit z at 1 mV and the current neuron's r_in is sized for it (r_in / K): the same input swing, "
                        "a K times faster input pole; 1 .. 32 with ideal_virtual_ground, 1 .. 16 with virtual_ground "
                        "(default 1)")
    r.add_argument("--c-cell", default=None, metavar="FARADS",
                   help="capacitance per cell on the column line, 0 .. 20f (default 1.25f, an assumption)")
    r.add_argument("--row-gating", action="store_true",
                   help="switch each sample's undriven rows (x = 0) off the column (ideal switches): G_col, its noise "
                        "and the front end's e_n G_col fall with the share of rows driven (needs --read norton or "
                        "column, or --read-ladder; streams with inputs)")
    r.add_argument("--parasitics", action="store_true",
                   help="put the neuron's c_in and c_load (--set-neuron) in the circuit")
    r.add_argument("--noise", action="store_true",
                   help="thermal noise of the column (and R_load) and the front end's input noise, seeded")
    r.add_argument("--noise-seed", type=int, default=None, metavar="S",
                   help="first noise seed (default 0; with --noise or --read-ladder)")
    r.add_argument("--noise-seeds", type=int, default=None, metavar="N",
                   help="noise seeds to run, from --noise-seed; NRMSE reported as their mean and spread (default 5; "
                        "with --noise or --read-ladder)")
    r.add_argument("--read-ladder", action="store_true",
                   help="run ideal, norton, norton + parasitics and norton + parasitics + noise side by side "
                        "(the honest Fig. 7); --v-source, --front-end, --neuron-gain and --c-cell set its loaded steps (--front-end-noise "
                        "its noise step); not with "
                        "--read, --parasitics or --noise")
    p.add_argument("--stage-budget", default=None, metavar="SECONDS",
                   help="also run the same co-simulation at this slower sample time (e.g. 5n), where every stage "
                        "settles, and write stage_budget.json/.csv/.png: how late each stage of the feedback's "
                        "signal path is at the sample points, and each write's NRMSE split into settling and static "
                        "parts (feedbacks that declare their stages: current_opfree)")
    p.add_argument("--require-nrmse", type=float, default=None, metavar="X",
                   help="exit 1 when the i_write NRMSE (mean over noise seeds) is above X (for scripts and CI)")
    add_keep_raw_option(p)
    p.add_argument("--json", action="store_true", help="print results as JSON on stdout")
    p.add_argument("--out", default="dwcosim-out", metavar="DIR",
                   help="output directory (default ./dwcosim-out); the decks simulated go to DIR/netlists/")
    p.set_defaults(func=_cmd_cosim, field_flags={"pulse": "--t-pulse", "inputs": "--input", "v_source_V": "--v-source",
                                                 "v_source": "--v-source",
                                                 "c_cell_F": "--c-cell", "row_gating": "--row-gating",
                                                 "front_end_e_n": "--front-end-noise", "front_end_noise": "--front-end-noise",
                                                 "neuron_gain": "--neuron-gain",
                                                 "probe_stages": "--stage-budget",
                                                 "neuron_overrides": "--set-neuron",
                                                 "feedback_overrides": "--set-feedback"})
