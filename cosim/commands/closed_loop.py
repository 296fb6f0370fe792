"""``dwcosim closed-loop``: a reduced network trained fully in SPICE, against the Python model."""

from __future__ import annotations

import os
from pathlib import Path

from circuits.params import parse_assignments, parse_number
from cosim.commands._common import (add_conditions_options, add_engine_option, add_keep_raw_option,
                                   conditions_from_args)
from cosim.output.files import to_json
from circuits.errors import InputError
from cosim.presets import CLOSED_LOOP_NEURONS
from circuits.validate import check_int, check_timeout
from cosim.engines.remote import check_dask_address


def _seconds(text: str, name: str) -> float:
    return parse_number(text, name)


def _spice_options(items: list[str]) -> tuple:
    """``NAME=VALUE`` items of --spice-option as (name, text) pairs; ClosedLoopConfig reads and
    checks each value (cosim.cosimulation.closed_loop.check_spice_options)."""
    pairs = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise InputError(f"{item!r}: expected NAME=VALUE, e.g. reltol=1e-4", "spice_option")
        pairs.append((name.strip(), value.strip()))
    return tuple(pairs)


def _cmd_closed_loop(args) -> int:
    from cosim.cosimulation import closed_loop as cl
    from circuits.device import pulse_key
    from cosim.engines.conditions import AtConditions
    from cosim.engines.recorder import DeckRecorder
    from cosim.cosimulation.harness import print_progress
    from cosim.presets import DEFAULT_PULSE

    if args.mnist is not None and args.builtin:
        raise InputError("give either --mnist DIR or --builtin, not both")
    config = cl.ClosedLoopConfig(
        inputs_side=args.inputs_side, outputs=args.outputs, samples=args.samples,
        pulse=pulse_key((args.t_pulse or DEFAULT_PULSE[args.neuron]).strip().replace(" ", "")), neuron=args.neuron,
        t_read_s=_seconds(args.t_read, "--t-read"), t_edge_s=_seconds(args.t_edge, "--t-edge"),
        w_max=None if args.w_max is None else parse_number(args.w_max, "--w-max"),
        init_scale=args.init_scale, seed=args.seed, opamp_macro=args.opamp_macro, start=args.start,
        synapse=args.synapse, y_buffer=args.y_buffer, shard=args.shard, chunk_samples=args.chunk_samples,
        spice_options=_spice_options(args.spice_option),
        max_step_s=None if args.max_step is None else _seconds(args.max_step, "--max-step"),
        power_up_s=_seconds(args.power_up, "--power-up"),
        feedback_overrides=tuple(parse_assignments(args.set_feedback).items()))
    check_timeout(args.timeout, "timeout")  # before the inputs are read and the behaviour extracted
    conditions = conditions_from_args(args)
    shards = len(config.shard_outputs())
    if args.workers is not None:
        check_int("workers", args.workers, 1, 64)
    if args.dask is not None:
        if args.keep_raw:
            raise InputError("raw files stay on the Dask workers: --keep-raw is not available with --dask",
                             "keep_raw")
        check_dask_address(args.dask)
    cl.load_inputs(config, args.mnist, args.builtin)  # refuse bad input before ngspice starts
    out = Path(args.out)
    checkpoints = out / "checkpoints"
    if args.fresh and checkpoints.is_dir():
        for f in checkpoints.glob("*.npz"):
            f.unlink()
    if args.dask is not None:
        from cosim.engines.remote import DaskEngine

        engine_cm = DaskEngine(args.dask, engine=args.engine or "batch")
        workers = args.workers or engine_cm.workers
    else:
        from cosim.engines.threads import ThreadLocalEngine

        engine_cm = ThreadLocalEngine(args.engine or "shared")
        workers = args.workers or min(os.cpu_count() or 1, shards)
    with engine_cm as engine:
        recorder = DeckRecorder(engine, out / "netlists", args.command_line, args.keep_raw)
        res = cl.run(config, AtConditions(recorder, conditions), mnist=args.mnist, builtin=args.builtin,
                     progress=print_progress, timeout_s=args.timeout, workers=workers,
                     checkpoint_dir=checkpoints, conditions=to_json(conditions.describe()))
    res.spice.info["backend"] = f"dask {args.dask}" if args.dask else "local threads"
    paths = cl.write_outputs(res, out, decks=recorder.summary(), conditions=conditions.describe())
    data = {**cl.summary(res), "decks": recorder.summary(), "conditions": conditions.describe()}
    if args.json:
        print(to_json(data))
    else:
        c = res.comparison
        print(f"closed loop: {config.n_inputs} inputs + bias x {config.outputs} outputs "
              f"({config.n_synapses} synapses), {config.samples} samples of "
              f"{config.t_read_s * 1e9:g} ns read + {config.t_write_s * 1e9:g} ns write ({res.inputs.source})")
        print(f"  weight trajectories, SPICE vs Python: NRMSE overall {c['nrmse_overall'] * 100:.3f} %, "
              f"median {c['nrmse_median'] * 100:.3f} %, worst {c['nrmse_worst'] * 100:.3f} % "
              f"(w{c['nrmse_worst_weight']}), {c['weights_over_5pct']} weights over 5 %"
              + (f"; {c['weights_unmoved']} weights the Python model never moves (gated cells with dark pixels: "
                 f"left out), SPICE moves them by at most {c['unmoved_max_abs_error']:.3g}" if c["weights_unmoved"]
                 else ""))
        print(f"  max |z_spice - z_python| {c['z_read_max_abs_diff']:.3g}, "
              f"max |y_spice - y_python| {c['y_read_max_abs_diff']:.3g}")
        info = res.spice.info
        resumed = sum(info["resumed_samples"].values())
        print(f"  {info['shards']} netlist(s) ({config.shard} shards), {info['transients']} transients "
              f"on {info['workers']} worker(s) ({info['backend']})"
              + (f"; {resumed} shard-samples taken from {out / 'checkpoints'}" if resumed else ""))
        print(f"  wall {res.wall_s:.1f} s (ngspice {res.spice.ngspice_s:.1f} s summed over the transients, "
              f"largest netlist {res.spice.netlist_lines} lines); wrote " + ", ".join(map(str, paths))
              + f"; the {len(recorder.decks)} simulated decks in {out / 'netlists'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "closed-loop",
        help="train a reduced network fully in SPICE (crossbar, neurons, feedback, synapse states) and "
             "compare every weight's trajectory with the Python circuit-in-the-loop model",
        description="Build one ngspice netlist of a reduced network (SIDE x SIDE downsampled inputs + bias, "
                    "OUTPUTS output nodes): synapse subcircuits with state nodes, current neurons, SGD feedback "
                    "circuits whose write currents move the synapse states. Each sample is a read phase "
                    "(inputs applied, neurons and feedback settle, row currents tracked) and a write phase "
                    "(row currents held, write currents steered into the heavy-metal paths for t_pulse). The "
                    "same network is trained by the extracted behavioural models (cosim.cosimulation.behavioural) and the "
                    "device model; writes closed_loop.json, trajectories.csv/.npz, trajectories.png and "
                    "nrmse_hist.png under --out. See docs/closed_loop.md.")
    p.add_argument("--inputs-side", type=int, default=2, metavar="SIDE",
                   help="downsample the 28 x 28 images to SIDE x SIDE inputs (block means; SIDE divides 28: "
                        "1, 2, 4, 7, 14, 28; default 2)")
    p.add_argument("--outputs", type=int, default=2, metavar="N",
                   help="output nodes = classes 0..N-1 (only samples of those classes are used; default 2)")
    p.add_argument("--samples", type=int, default=20, metavar="N", help="training samples (default 20)")
    p.add_argument("--start", type=int, default=0, metavar="K", help="skip the first K selected samples (default 0)")
    p.add_argument("--t-read", default="10n", metavar="SECONDS",
                   help="read/settle phase per sample in seconds, SPICE suffixes allowed (default 10n = 10 ns)")
    p.add_argument("--t-pulse", default=None, metavar="WIDTH",
                   help="write phase = write pulse width, 5ns or 0.5ns (sets di/dC; default 5ns, 0.5ns for "
                        "current_opfree)")
    p.add_argument("--neuron", choices=CLOSED_LOOP_NEURONS, default=CLOSED_LOOP_NEURONS[0],
                   help="current (default: the paper's current neuron and sgd_feedback) or current_opfree (the same "
                        "neuron, clamped, with the op-amp-free opfree_feedback; issue 19)")
    p.add_argument("--t-edge", default="100p", metavar="SECONDS",
                   help="edge time of the input, target and clock steps in seconds (default 100p = 0.1 ns)")
    p.add_argument("--w-max", default=None, metavar="W",
                   help="eq. 3 weight scale (dimensionless; default: the paper setup's w_max, 21.54)")
    p.add_argument("--init-scale", type=float, default=1.0, metavar="W",
                   help="initial weights uniform in +-W (weight units; default 1.0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial weights and built-in inputs (default 0)")
    p.add_argument("--opamp-macro", action="store_true",
                   help="feedback op-amps as the behavioural opamp_macro (faster) instead of transistor level; "
                        "the Python model is extracted with the same setting")
    p.add_argument("--set-feedback", action="append", default=[], metavar="NAME=VALUE",
                   help="with --neuron current_opfree: an opfree_feedback parameter (repeatable), e.g. input_stage=1 "
                        "for steering input cells, standby_gate=1 to gate them (their x pins get the off code where a "
                        "cell is off); the Python model is extracted from the same circuit")
    p.add_argument("--y-buffer", action="store_true",
                   help="drive each output's ceil(K/4) feedback copies through a unity-gain follower per neuron "
                        "output (yp, yn) instead of from the neuron directly (whose 50 kOhm outputs then settle "
                        "slowly into the copies' gates at large K); the Python model is extracted with the "
                        "same buffer")
    p.add_argument("--synapse", choices=("dw_synapse", "behavioural"), default="dw_synapse",
                   help="synapse subcircuit: dw_synapse (the registered block, default) or behavioural "
                        "(cosim.cosimulation.closed_loop's cl_synapse, state = weight change)")
    p.add_argument("--mnist", default=None, metavar="DIR",
                   help="MNIST directory (else $MNIST_DIR, else the cache; without MNIST the built-in bar "
                        "patterns are used and the output says so)")
    p.add_argument("--builtin", action="store_true", help="use the built-in bar patterns even if MNIST is there")
    p.add_argument("--timeout", type=float, default=7200.0, metavar="SECONDS",
                   help="ngspice time limit of each transient in seconds (default 7200)")
    p.add_argument("--shard", choices=("column", "none"), default="column",
                   help="column (default): one netlist per output column (the columns do not interact: "
                        "ideal input drivers, no line resistance), simulated --workers at a time; none: all "
                        "outputs in one netlist")
    p.add_argument("--chunk-samples", type=int, default=1, metavar="K",
                   help="samples per ngspice transient (default 1); each transient starts from the last one's "
                        "final synapse states, and each shard's finished samples are kept in DIR/checkpoints/, "
                        "so a killed run started again with the same command simulates only what it had not "
                        "finished; 0: all samples in one transient (no checkpoint until the end)")
    p.add_argument("--fresh", action="store_true",
                   help="discard DIR/checkpoints/ first and simulate every sample")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="shards simulated at once (default: cores, at most the number of shards; on Dask: "
                        "the cluster's worker threads)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="simulate the shards on an existing Dask cluster, e.g. tcp://HOST:8786 (needs "
                        "dwcosim[dask]; the workers' engine is batch unless --engine says otherwise)")
    p.add_argument("--spice-option", action="append", default=[], metavar="NAME=VALUE",
                   help="an ngspice .options entry for the closed-loop netlists (repeatable): reltol, abstol, "
                        "vntol, chgtol, trtol, gmin, maxord, itl4, method=trap|gear; docs/closed_loop.md "
                        "measures their effect")
    p.add_argument("--max-step", default=None, metavar="SECONDS",
                   help="transient step limit in seconds (default min(2 t_edge, T/40) = 0.2 ns at the "
                        "default timing); larger is faster and less accurate")
    p.add_argument("--power-up", default="10n", metavar="SECONDS",
                   help="start each transient unpowered (no operating point: `uic`, the synapse states from "
                        ".ic) and let the circuit settle this long at the inputs before its first sample "
                        "(default 10n); 0: start from ngspice's operating point instead, which at 28 x 28 "
                        "takes minutes per transient (docs/closed_loop.md)")
    add_engine_option(p, dask=True)
    add_conditions_options(p)
    add_keep_raw_option(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--out", default="dwcosim-closed-loop", metavar="DIR",
                   help="output directory (default ./dwcosim-closed-loop); the decks simulated go to DIR/netlists/")
    p.set_defaults(func=_cmd_closed_loop,
                   field_flags={"pulse": "--t-pulse", "t_read_s": "--t-read", "t_edge_s": "--t-edge",
                                "chunk_samples": "--chunk-samples", "spice_options": "--spice-option",
                                "max_step_s": "--max-step", "workers": "--workers", "power_up_s": "--power-up"})
