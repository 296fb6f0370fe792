"""What the sweep's plots cost the user: `dwcosim sweep` timed as a user runs it, with and
without plots.

Run:  python benchmarks/bench_sweep_plots.py [--repeats 3] [--json FILE] [--no-check]

Measured, each run a fresh `python -m cosim.cli sweep` process with an empty output folder
(start-up, simulation, result files and plots all inside the clock), with and without
`--no-plots` alternating:

1. a 64-point gilbert_multiplier sweep (w_x, 8 x l_x, 8) with its default metrics (19: 19 line
   plots per axis, 19 heat maps): wall time with plots / without, target <= 1.30;
2. a 12-point, 9-metric gilbert_multiplier sweep: the plots' own time as the command reports it
   (`plots_wall_s` in results.json), target <= 2 s;
3. the inner loop, side by side in this process on the finished 12-point run: the plots drawn in
   one process against the default (forked, one per CPU): the speed-up of drawing in parallel.

Exit 1 when a target is missed (unless --no-check); on a loaded machine the numbers are noisy.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SWEEP_64 = ["--block", "gilbert_multiplier", "--vary", "w_x=lin:0.6u:1.6u:8", "--vary", "l_x=lin:200n:340n:8"]
SWEEP_12 = ["--block", "gilbert_multiplier", "--vary", "w_x=lin:0.6u:1.6u:12", "--metric",
            "K_per_V,offset_V,max_error_pct_fs,rms_error_pct_fs,f3db_x_Hz,f3db_y_Hz,settling_time_1pct_s,"
            "supply_current_A,power_W"]


def timed_command(args: list[str], out: Path) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", *args, "--out", str(out), "--quiet",
                    "--workers", "2"], cwd=REPO, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--no-check", action="store_true")
    args = parser.parse_args()
    result = {}
    with tempfile.TemporaryDirectory(prefix="bench-plots-") as tmp:
        tmp = Path(tmp)
        with_plots, without = [], []
        for k in range(args.repeats):
            for plots, into in ((True, with_plots), (False, without)):
                extra = [] if plots else ["--no-plots"]
                into.append(timed_command(SWEEP_64 + extra, tmp / f"s64_{k}_{plots}"))
        result["sweep64_with_plots_s"] = statistics.median(with_plots)
        result["sweep64_no_plots_s"] = statistics.median(without)
        result["sweep64_ratio"] = result["sweep64_with_plots_s"] / result["sweep64_no_plots_s"]
        doc = json.loads((tmp / "s64_0_True" / "results.json").read_text())
        result["sweep64_plots"] = len(doc["plots"])

        plot_s = []
        for k in range(args.repeats):
            out = tmp / f"s12_{k}"
            timed_command(SWEEP_12, out)
            plot_s.append(json.loads((out / "results.json").read_text())["plots_wall_s"])
        result["sweep12_9metrics_plots_s"] = statistics.median(plot_s)

        # inner loop, side by side: one process vs forked workers, on the same finished run
        from cosim.commands.sweep import build_spec, register
        from cosim.sweep import analysis, run_sweep

        top = argparse.ArgumentParser()
        register(top.add_subparsers(dest="command"))
        ns = top.parse_args(["sweep", *SWEEP_12, "--out", str(tmp / "s12_0")])
        run = run_sweep(build_spec(ns), tmp / "s12_0", progress=False, plots=False)  # all from its cache
        metrics = analysis.selected_metrics(run)
        serial, parallel = [], []
        for _ in range(args.repeats):
            start = time.perf_counter()
            analysis.write_plots(run, metrics, tmp / "p1", workers=1)
            serial.append(time.perf_counter() - start)
            start = time.perf_counter()
            analysis.write_plots(run, metrics, tmp / "pn")
            parallel.append(time.perf_counter() - start)
        run.close()
        result["plots_serial_s"] = statistics.median(serial)
        result["plots_parallel_s"] = statistics.median(parallel)
        result["plots_parallel_speedup"] = result["plots_serial_s"] / result["plots_parallel_s"]

    print(f"64-point gilbert_multiplier sweep, {result['sweep64_plots']} plots (whole command, median of "
          f"{args.repeats}): {result['sweep64_with_plots_s']:.2f} s with plots, {result['sweep64_no_plots_s']:.2f} s "
          f"without: ratio {result['sweep64_ratio']:.2f} (target <= 1.30)")
    print(f"12-point, 9-metric sweep: plots {result['sweep12_9metrics_plots_s']:.2f} s as the command reports "
          "them (target <= 2 s)")
    print(f"inner loop, the 12-point run's plots: {result['plots_serial_s']:.2f} s in one process, "
          f"{result['plots_parallel_s']:.2f} s forked: speed-up {result['plots_parallel_speedup']:.2f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    missed = result["sweep64_ratio"] > 1.30 or result["sweep12_9metrics_plots_s"] > 2.0
    return 1 if missed and not args.no_check else 0


if __name__ == "__main__":
    sys.exit(main())
