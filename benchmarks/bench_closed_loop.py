"""The closed loop fully in SPICE: time against size, the speed-up of column sharding, and
the solver settings (docs/closed_loop.md, issue 18).

Every measurement is the whole ``dwcosim closed-loop`` command as a user runs it (a fresh
process: start-up, the behavioural extraction from a warm cache, decks, results, figures),
beside the inner loop (the SPICE part, ``spice.wall_s`` of closed_loop.json, and ngspice's
own time summed over the transients).

``python benchmarks/bench_closed_loop.py [scaling] [--sides 2 4 7 14 28] [--outputs 2] [--samples 2]``
    time per simulated column-sample against the synapses per column (SIDE^2 + 1), the
    fitted exponent, and the 2-worker speed-up of sharding (1 worker is the baseline, run
    beside it).
``python benchmarks/bench_closed_loop.py solver [--side 7] [--outputs 10] [--samples 4]``
    the netlist and solver settings (shards, transient length, .options, step limit,
    transistor-level op-amps) against the default run: time, the twin's NRMSE, and how far
    each moves the SPICE trajectories from the default's.

Inputs: MNIST from $MNIST_DIR if set, else the built-in patterns. Macro op-amps and the y
buffer throughout (the configuration the full-size run needs), unless a variant says otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BASE = ["--opamp-macro", "--y-buffer"]


def run_command(out: Path, side: int, outputs: int, samples: int, extra: list[str], cache: Path) -> dict:
    """One ``dwcosim closed-loop`` in a fresh process; its closed_loop.json plus the command's wall."""
    base = list(BASE)
    if "--transistor-opamps" in extra:  # this script's marker: the feedback's op-amps at transistor level
        extra = [e for e in extra if e != "--transistor-opamps"]
        base.remove("--opamp-macro")
    argv = [sys.executable, "-m", "cosim.cli", "closed-loop", "--inputs-side", str(side), "--outputs", str(outputs),
            "--samples", str(samples), "--fresh", "--quiet", "--out", str(out), *base, *extra]
    if not os.environ.get("MNIST_DIR"):
        argv.append("--builtin")
    env = {**os.environ, "DWCOSIM_CACHE": str(cache)}
    start = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed:\n{proc.stderr[-2000:]}")
    data = json.loads((out / "closed_loop.json").read_text())
    data["command_wall_s"] = wall
    data["w_spice"] = np.load(out / "trajectories.npz")["w_spice"]
    return data


def warm(cache: Path, root: Path, extra_sets: list[list[str]]) -> None:
    """Extract the behavioural models once, outside the timings (a user's second run)."""
    for extra in extra_sets:
        run_command(root / "warm", 1, 1, 1, extra, cache)


def scaling(args) -> None:
    root = Path(tempfile.mkdtemp(prefix="dwcosim-bench-cl-"))
    cache = root / "cache"
    warm(cache, root, [[]])
    rows = []
    for side in args.sides:
        samples = args.samples if side < 28 else max(1, min(args.samples, 2))
        one = run_command(root / f"s{side}_w1", side, args.outputs, samples, ["--workers", "1"], cache)
        two = run_command(root / f"s{side}_w2", side, args.outputs, samples, ["--workers", "2"], cache)
        same = float(np.max(np.abs(one["w_spice"] - two["w_spice"])))
        per = one["spice"]["wall_s"] / (samples * args.outputs)
        rows.append({"side": side, "synapses_per_column": side * side + 1, "samples": samples,
                     "per_column_sample_s": per, "spice_1w_s": one["spice"]["wall_s"],
                     "spice_2w_s": two["spice"]["wall_s"], "command_1w_s": one["command_wall_s"],
                     "command_2w_s": two["command_wall_s"], "ngspice_s": one["spice"]["ngspice_s"],
                     "nrmse": one["comparison"]["nrmse_overall"], "max_lines": one["spice"]["netlist_lines"],
                     "same_weights": same})
        r = rows[-1]
        print(f"side {side:>2}: {r['synapses_per_column']:>4} synapses/column, {samples} samples x {args.outputs} "
              f"columns: {per:8.2f} s per column-sample; 1 worker {r['spice_1w_s']:.1f} s, 2 workers "
              f"{r['spice_2w_s']:.1f} s (speed-up {r['spice_1w_s'] / r['spice_2w_s']:.2f}); whole command "
              f"{r['command_1w_s']:.1f} / {r['command_2w_s']:.1f} s; NRMSE {r['nrmse'] * 100:.3f} %; "
              f"|w(1 worker) - w(2 workers)| max {same:.1e}", flush=True)
    n = np.array([r["synapses_per_column"] for r in rows], float)
    t = np.array([r["per_column_sample_s"] for r in rows], float)
    print()
    print("| side | synapses per column | time per column-sample | vs side 2 | 2-worker speed-up (SPICE) | "
          "whole command 1 / 2 workers | twin NRMSE |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['side']} | {r['synapses_per_column']} | {r['per_column_sample_s']:.2f} s | "
              f"{r['per_column_sample_s'] / rows[0]['per_column_sample_s']:.1f}x | "
              f"{r['spice_1w_s'] / r['spice_2w_s']:.2f} | {r['command_1w_s']:.1f} / {r['command_2w_s']:.1f} s | "
              f"{r['nrmse'] * 100:.3f} % |")
    if len(rows) >= 3:
        big = n >= 50  # the fixed costs (start-up, parsing) dominate the small ones
        use = big if big.sum() >= 2 else np.ones_like(big)
        slope, _ = np.polyfit(np.log(n[use]), np.log(t[use]), 1)
        slope_all, _ = np.polyfit(np.log(n), np.log(t), 1)
        print(f"\nfitted exponent: time per column-sample ~ synapses^{slope:.2f} "
              f"(sides with >= 50 synapses per column; all sides: ^{slope_all:.2f})")
    if args.json_out:
        Path(args.json_out).write_text(json.dumps(rows, indent=2))


SOLVER_VARIANTS = [
    ("default: column shards, 1 sample per transient", []),
    ("one transient per column (--chunk-samples 0)", ["--chunk-samples", "0"]),
    ("one netlist, one transient (--shard none --chunk-samples 0)", ["--shard", "none", "--chunk-samples", "0"]),
    ("reltol 1e-4 (default 1e-3)", ["--spice-option", "reltol=1e-4"]),
    ("reltol 1e-2", ["--spice-option", "reltol=1e-2"]),
    ("method gear (default trap)", ["--spice-option", "method=gear"]),
    ("step limit 0.5 ns (default 0.2 ns)", ["--max-step", "0.5n"]),
    ("step limit 0.05 ns", ["--max-step", "50p"]),
    ("transistor-level op-amps (no --opamp-macro)", ["--transistor-opamps"]),
]


def solver(args) -> None:
    root = Path(tempfile.mkdtemp(prefix="dwcosim-bench-cls-"))
    cache = root / "cache"
    warm(cache, root, [[], ["--transistor-opamps"]])
    results = []
    for k, (label, extra) in enumerate(SOLVER_VARIANTS):
        if args.only and k not in args.only:
            continue
        data = run_command(root / f"v{k}", args.side, args.outputs, args.samples, extra, cache)
        results.append((label, data))
        print(f"{label}: SPICE {data['spice']['wall_s']:.1f} s (ngspice {data['spice']['ngspice_s']:.1f} s, "
              f"{data['spice']['transients']} transients), NRMSE {data['comparison']['nrmse_overall'] * 100:.3f} %",
              flush=True)
    ref = results[0][1]["w_spice"]
    change = float(np.max(np.abs(ref - ref[0])))
    print(f"\n{args.side} x {args.side} + 1 inputs x {args.outputs} outputs, {args.samples} samples, "
          f"{'MNIST' if os.environ.get('MNIST_DIR') else 'built-in inputs'}, 2 workers")
    print("| setting | SPICE wall | vs default | ngspice (summed) | transients | twin NRMSE | "
          "max \\|w - w_default\\| / max change |")
    print("|---|---|---|---|---|---|---|")
    t0 = results[0][1]["spice"]["wall_s"]
    for label, data in results:
        d = float(np.max(np.abs(data["w_spice"] - ref))) / change
        print(f"| {label} | {data['spice']['wall_s']:.1f} s | {data['spice']['wall_s'] / t0:.2f}x | "
              f"{data['spice']['ngspice_s']:.1f} s | {data['spice']['transients']} | "
              f"{data['comparison']['nrmse_overall'] * 100:.3f} % | {d:.1e} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what")  # none given (make benchmarks): scaling at its defaults
    s = sub.add_parser("scaling")
    s.add_argument("--sides", type=int, nargs="+", default=[2, 4, 7, 14, 28])
    s.add_argument("--outputs", type=int, default=2)
    s.add_argument("--samples", type=int, default=2)
    s.add_argument("--json-out", default=None)
    v = sub.add_parser("solver")
    v.add_argument("--side", type=int, default=7)
    v.add_argument("--outputs", type=int, default=10)
    v.add_argument("--samples", type=int, default=4)
    v.add_argument("--only", type=int, nargs="*", default=None, help="indices of the variants to run")
    args = parser.parse_args()
    if args.what is None:
        args = parser.parse_args(["scaling"])
    scaling(args) if args.what == "scaling" else solver(args)


if __name__ == "__main__":
    main()
