"""``dwcosim cosim``: neuron + feedback circuits on the analytic I_read stream (paper Fig. 7)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from circuits.params import parse_assignments, parse_number
from cosim.commands._common import add_engine_option
from cosim.output.files import to_json

DEFAULT_CHUNK = 2000


def _parse_pulse(text: str) -> str:
    from circuits.device import pulse_key

    return pulse_key(text.strip().replace(" ", ""))


def _cmd_cosim(args) -> int:
    from cosim.cosimulation import harness
    from cosim.engines import get_engine
    from cosim.training.streams import check_node, parse_iterations

    start, stop = parse_iterations(args.iterations)
    config = harness.CosimConfig(
        neuron=args.neuron, pulse=_parse_pulse(args.t_pulse) if args.t_pulse else None,
        node=check_node(args.node), epoch=args.epoch, start=start, stop=stop, inputs=tuple(args.input),
        sample_fraction=args.sample_fraction,
        t_sample=parse_number(args.t_sample, "--t-sample") if args.t_sample else None,
        neuron_overrides=parse_assignments(args.set_neuron), feedback_overrides=parse_assignments(args.set_feedback),
    )
    out = Path(args.out)
    stream, source = harness.load_stream(config, args.mnist)
    harness.block_values(config, stream)  # refuse bad --set values before ngspice starts
    harness.print_progress(f"stream: {source}")
    n = stop - start
    with get_engine(args.engine) as engine, tempfile.TemporaryDirectory(prefix="dwcosim-cosim-") as tmp:
        if n > args.chunk:
            result = harness.run_chunked(config, engine, stream, args.chunk, out / "samples.csv",
                                         progress=harness.print_progress, data_dir=Path(tmp))
        else:
            result = harness.run(config, engine, stream=stream, progress=harness.print_progress,
                                 data_dir=Path(tmp))
    result.source = source
    paths = harness.write_outputs(result, out)
    data = harness.results_dict(result)
    if args.json:
        print(to_json(data))
    else:
        m = result.metrics
        print(f"{config.neuron_block} + sgd_feedback, {config.pulse} per sample, node {config.node}, "
              f"iterations {start}:{stop} ({source})")
        print(f"  i_write: NRMSE {m['i_write']['nrmse']:.4f}, max |error| {m['i_write']['max_abs_error_A']:.3g} A, "
              f"r {m['i_write']['pearson_r']:.4f}")
        print(f"  y:       NRMSE {m['y']['nrmse']:.4f}, max |error| {m['y']['max_abs_error']:.3g}, "
              f"r {m['y']['pearson_r']:.4f}")
        print(f"  settling margin: min {m['settling_margin_s']['min'] * 1e9:.3f} ns, "
              f"{m['settling_margin_s']['samples_unsettled']} samples unsettled at the sampling point")
        print(f"  wall {result.wall_s:.2f} s (ngspice {result.ngspice_s:.2f} s); wrote " + ", ".join(map(str, paths)))
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "cosim", help="run the neuron + SGD feedback circuits on an analytic I_read stream (paper Fig. 7)",
        description="Drive the transistor-level neuron and feedback circuits with the analytic I_read of one "
                    "output node (held for one t_pulse per sample) and the target Y; compare the circuit's "
                    "y and write currents with the SGD reference. Writes results.json, samples.csv and "
                    "the Fig. 7 PNGs under --out.")
    p.add_argument("--neuron", choices=("voltage", "current"), default="voltage",
                   help="voltage: gain chain + differential pair (Fig. 3(a)); current: current-input neuron "
                        "(Fig. 4(a)). Default: voltage")
    p.add_argument("--t-pulse", default=None, metavar="WIDTH",
                   help="time per sample = write pulse width, 0.5ns or 5ns (default: 0.5ns for the voltage "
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
                   help="override an sgd_feedback parameter (see `dwcosim params sgd_feedback`)")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="N",
                   help=f"simulate streams longer than N samples in windows of N (bounded memory; default {DEFAULT_CHUNK})")
    add_engine_option(p)
    p.add_argument("--mnist", default=None, metavar="DIR",
                   help="MNIST directory (else $MNIST_DIR, else the cache; without MNIST the committed golden "
                        "stream is used when it covers the request)")
    p.add_argument("--json", action="store_true", help="print results as JSON on stdout")
    p.add_argument("--out", default="dwcosim-out", metavar="DIR", help="output directory (default ./dwcosim-out)")
    p.set_defaults(func=_cmd_cosim, field_flags={"pulse": "--t-pulse", "inputs": "--input"})
