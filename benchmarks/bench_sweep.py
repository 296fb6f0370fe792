"""Sweep throughput: a 64-point sweep of diffpair_neuron with 1 and 2 local workers.

Run:  python benchmarks/bench_sweep.py [--points-per-axis 8] [--repeats 3] [--json FILE]

The sweep is w_in (8 values) x l_in (8 values) at the testbench defaults (a
481-point DC sweep per point), each run with an empty cache, each in a fresh
Python process (so that no run finds another's imports warm), the runs
alternating. The time is that of ``run_sweep`` itself, two ways:

- cold: ``run_sweep(..., workers=N)`` starts its workers and their ngspice,
  computes cache keys, runs the points, writes the result files and stops the
  workers (what ``dwcosim sweep`` does);
- warm: on a ``LocalPool(N)`` started, and warmed up for the target
  (``wait_ready(spec)``), before the clock, as a program running many sweeps
  would; cache keys, points and result files.

Reported:

- points per minute with 1 and 2 workers, end to end and in steady state
  (points over the longest time one worker was busy with points, which leaves
  out start-up), the fastest of the repeats and the median;
- parallel efficiency T(1) / (2 T(2)), each way; target >= 0.85 (exit 1 if the
  warm end-to-end figure of the fastest runs, or the steady-state one, is below
  it, unless --no-check; the cold figure is reported; on a loaded machine the
  numbers are noisy);
- harness overhead per point: harness time per point with 1 worker against
  the bare ngspice time of the same netlists, ``ngspice -b FILE`` (a process
  per run, as a user would run it) and the shared library's run time (what the
  engine itself measures);
- baselines for scale, with no harness: the same netlists run by ``ngspice -b``
  in one stream and in two concurrent streams (what ngspice itself gets from 2
  cores here), and a CPU-bound Python loop alone and twice at once.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from circuits.render import render  # noqa: E402
from cosim.engines.spinit import ngspice_environment  # noqa: E402
from cosim.sweep import LocalPool, run_sweep, spec_from_mapping  # noqa: E402


def sweep_spec(n: int):
    return spec_from_mapping({"block": "diffpair_neuron", "params": {
        "w_in": {"log": ["60n", "960n"], "num": n}, "l_in": {"log": ["80n", "640n"], "num": n}}})


def timed_sweep(n: int, workers: int, warm: bool = False) -> dict:
    """One sweep in this process (the child side of :func:`timed_sweep_fresh`); ``warm``: on
    a LocalPool started and waited for before the clock starts."""
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        pool = LocalPool(workers) if warm else None
        try:
            if pool is not None:
                pool.wait_ready(sweep_spec(n))
            t0 = time.perf_counter()
            run = run_sweep(sweep_spec(n), Path(tmp), workers=workers, progress=False, plots=False,
                            pool=pool)
            wall = time.perf_counter() - t0
        finally:
            if pool is not None:
                pool.close()
    recs = [r for r in run.records if r]
    assert all(r["status"] == "ok" for r in recs), [r["error"] for r in recs if r["status"] != "ok"]
    # steady state: the longest time any one worker was busy, from its first point's start
    # to its last point's end (worker start-up, before its first point, is left out)
    spans: dict[int, list[float]] = {}
    for r in recs:
        spans.setdefault(r["pid"], []).extend([r["started_at"], r["finished_at"]])
    steady_s = max(max(v) - min(v) for v in spans.values())
    return {"workers": workers, "warm": warm, "points": len(recs), "wall_s": wall,
            "points_per_min": len(recs) / wall * 60,
            "steady_points_per_min": len(recs) / steady_s * 60 if steady_s > 0 else None,
            "workers_used": len(spans),
            "point_wall_median_s": statistics.median(r["wall_s"] for r in recs),
            "point_sim_median_s": statistics.median(r["sim_s"] for r in recs)}


def timed_sweep_fresh(n: int, workers: int, warm: bool) -> dict:
    """:func:`timed_sweep` in a new Python process; its result as a dict."""
    cmd = [sys.executable, __file__, "--child", str(workers), "--points-per-axis", str(n)]
    proc = subprocess.run(cmd + (["--child-warm"] if warm else []), capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child ({workers} workers) failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def write_netlists(n: int, directory: str) -> list[Path]:
    """The sweep's testbench netlists, one file per point, in ``directory``."""
    paths = []
    for i, point in enumerate(sweep_spec(n).points()):
        path = Path(directory) / f"p{i}.cir"
        path.write_text(render("diffpair_neuron", point.values, "testbench").text())
        paths.append(path)
    return paths


def bare_ngspice(n: int) -> dict:
    """``ngspice -b`` on each of the sweep's testbench netlists, one after the other."""
    env = ngspice_environment()
    times = []
    with tempfile.TemporaryDirectory(prefix="bench-bare-") as tmp:
        for path in write_netlists(n, tmp):
            t0 = time.perf_counter()
            subprocess.run(["ngspice", "-b", str(path)], cwd=tmp, env=env, check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            times.append(time.perf_counter() - t0)
    return {"points": len(times), "total_s": sum(times), "median_s": statistics.median(times)}


def bare_ngspice_parallel(n: int, repeats: int) -> dict:
    """The same netlists with ``ngspice -b``, in one stream and in two concurrent streams
    (each netlist once; fastest of ``repeats``): what ngspice alone gets from 2 cores here,
    with no harness at all."""
    import threading

    env = ngspice_environment()
    with tempfile.TemporaryDirectory(prefix="bench-bare2-") as tmp:
        paths = write_netlists(n, tmp)

        def stream(share: list[Path]) -> None:
            for path in share:
                subprocess.run(["ngspice", "-b", str(path)], cwd=tmp, env=env, check=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

        def timed(streams: int) -> float:
            threads = [threading.Thread(target=stream, args=(paths[k::streams],)) for k in range(streams)]
            t0 = time.perf_counter()
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            return time.perf_counter() - t0

        walls: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(repeats):
            for streams in (1, 2):
                walls[streams].append(timed(streams))
    one, two = min(walls[1]), min(walls[2])
    return {"wall_s": {"1": one, "2": two}, "efficiency": one / (2 * two)}


_CPU_LOOP = ("import time\nt = time.perf_counter()\ns = 0\nfor i in range(3_000_000):\n    s += i * i\n"
             "print(time.perf_counter() - t)")


def machine_parallel_efficiency() -> float:
    """The machine's own 2-process efficiency: the same CPU-bound Python loop alone and
    twice at once (no I/O, no shared state). On a machine whose two cores do not deliver
    twice the work, no sweep can reach its target either."""
    def loop_times(n: int) -> list[float]:
        procs = [subprocess.Popen([sys.executable, "-c", _CPU_LOOP], stdout=subprocess.PIPE, text=True)
                 for _ in range(n)]
        return [float(p.communicate()[0]) for p in procs]

    alone = min(loop_times(1)[0] for _ in range(3))
    together = min(max(loop_times(2)) for _ in range(3))
    return alone / together


def _mode(all_runs: dict[int, list[dict]]) -> dict:
    """Fastest and median runs of one mode, and its efficiencies."""
    runs = {w: min(rs, key=lambda r: r["wall_s"]) for w, rs in all_runs.items()}
    medians = {w: statistics.median(r["wall_s"] for r in rs) for w, rs in all_runs.items()}
    one, two = runs[1], runs[2]
    steady = (two["steady_points_per_min"] / (2 * one["steady_points_per_min"])
              if one["steady_points_per_min"] and two["steady_points_per_min"] else None)
    return {"runs": runs, "all_runs": all_runs, "median_wall_s": medians,
            "efficiency_end_to_end": one["wall_s"] / (2 * two["wall_s"]),
            "efficiency_end_to_end_median": medians[1] / (2 * medians[2]),
            "efficiency_steady": steady}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points-per-axis", type=int, default=8, help="grid size per axis (8: 64 points)")
    ap.add_argument("--repeats", type=int, default=3, help="repeat each measurement (fastest and median reported)")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers as JSON")
    ap.add_argument("--no-check", action="store_true", help="do not exit 1 below the efficiency target")
    ap.add_argument("--child", type=int, metavar="WORKERS", help=argparse.SUPPRESS)
    ap.add_argument("--child-warm", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    n = args.points_per_axis
    if args.child:
        print(json.dumps(timed_sweep(n, args.child, args.child_warm)))
        return 0
    load = os.getloadavg()
    collected = {mode: {1: [], 2: []} for mode in ("cold", "warm")}
    for _ in range(args.repeats):  # alternating, so that a change of load hits every mode
        for mode in ("cold", "warm"):
            for workers in (1, 2):
                collected[mode][workers].append(timed_sweep_fresh(n, workers, mode == "warm"))
    modes = {mode: _mode(runs) for mode, runs in collected.items()}
    bare = bare_ngspice(n)
    cold1 = modes["cold"]["runs"][1]
    per_point_1 = cold1["wall_s"] / cold1["points"]
    per_point_steady = 60 / cold1["steady_points_per_min"]
    result = {"points": n * n, "cores": os.cpu_count(), "load_average_before": load,
              "repeats": args.repeats, "modes": modes, "bare_ngspice_b": bare,
              "overhead_per_point_s": {
                  "end_to_end_vs_ngspice_b": per_point_1 - bare["median_s"],
                  "steady_vs_ngspice_b": per_point_steady - bare["median_s"],
                  "steady_vs_library_run": per_point_steady - cold1["point_sim_median_s"]}}
    print(f"diffpair_neuron, {n * n}-point sweep (load average before: {load[0]:.2f} on {os.cpu_count()} cores), "
          f"fastest of {args.repeats} (median in brackets)")
    for mode, title in (("cold", "cold (the sweep starts its workers)"),
                        ("warm", "warm (on a LocalPool started before the clock)")):
        m = modes[mode]
        print(f"  {title}:")
        for w, r in m["runs"].items():
            print(f"    {w} worker(s): {r['wall_s']:.3f} s ({m['median_wall_s'][w]:.3f} s), "
                  f"{r['points_per_min']:.0f} points/min end to end, "
                  f"{r['steady_points_per_min']:.0f} points/min steady; per point median "
                  f"{r['point_wall_median_s'] * 1e3:.1f} ms (ngspice library run {r['point_sim_median_s'] * 1e3:.1f} ms)")
        print(f"    parallel efficiency on 2 workers: {m['efficiency_end_to_end']:.2f} end to end "
              f"({m['efficiency_end_to_end_median']:.2f}), {m['efficiency_steady']:.2f} steady (target 0.85)")
    two, one = modes["cold"]["runs"][2], modes["cold"]["runs"][1]
    slowdown = two["point_sim_median_s"] / one["point_sim_median_s"]
    result["ngspice_run_slowdown_with_2_workers"] = slowdown
    if slowdown > 1.3:
        print(f"  note: each ngspice run took {slowdown:.1f}x longer with 2 workers than with 1: the "
              "machine's second core was busy with other work; efficiency figures are load-limited")
    machine = machine_parallel_efficiency()
    result["machine_2_process_efficiency"] = machine
    bare2 = bare_ngspice_parallel(n, args.repeats)
    result["bare_ngspice_b_2_streams"] = bare2
    print(f"  baselines on this machine, no harness: the same {n * n} netlists with `ngspice -b` in 1 and "
          f"2 concurrent streams: {bare2['wall_s']['1']:.3f} s / {bare2['wall_s']['2']:.3f} s, efficiency "
          f"{bare2['efficiency']:.2f}; a CPU-bound Python loop alone and twice at once: {machine:.2f}")
    print(f"  bare `ngspice -b` of the same netlists: median {bare['median_s'] * 1e3:.1f} ms per netlist")
    o = result["overhead_per_point_s"]
    print(f"  harness overhead per point (cold, 1 worker): {o['end_to_end_vs_ngspice_b'] * 1e3:+.1f} ms end to end, "
          f"{o['steady_vs_ngspice_b'] * 1e3:+.1f} ms steady, vs ngspice -b; "
          f"{o['steady_vs_library_run'] * 1e3:+.1f} ms steady vs the library run alone")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    warm = modes["warm"]
    below = {k: v for k, v in (("warm end to end", warm["efficiency_end_to_end"]),
                               ("steady", warm["efficiency_steady"])) if v is not None and v < 0.85}
    if below and not args.no_check:
        print("  below the 0.85 target: " + ", ".join(f"{k} {v:.2f}" for k, v in below.items()), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
