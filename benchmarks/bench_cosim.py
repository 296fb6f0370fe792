"""Co-simulation at scale: a full epoch (5,000 samples) of one node at 5 ns per sample.

Measured side by side in one run:
- the harness (``cosim.cosimulation.harness.run_chunked``: windows of 2,000 samples through the
  XSPICE filesource, shared-library engine, samples streamed to CSV), wall time;
- bare ``ngspice -b -r`` on the very same window netlists and data files, wall time;
- the harness overhead = harness / bare - 1 (target: at most 10 %);
- peak resident memory of this process (bounded: windows, not the whole transient);
- two windows in parallel (2 workers) against the same two serially;
- the same full epoch on the ``norton`` read path (the column's current and output conductance
  per sample) against the ideal source, as a ratio (target: at most 1.5x);
- the whole ``dwcosim cosim`` command for the same epoch (start-up, decks, results, figures)
  against the harness's run, as a ratio.

Needs MNIST (``--mnist DIR`` or ``$MNIST_DIR``) for the full-epoch stream.
Run: ``python benchmarks/bench_cosim.py [--mnist DIR] [--samples 5000]``.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from circuits.netlist import compose
from cosim.cosimulation import harness
from cosim.training.streams import slice_stream
from cosim.engines import SharedEngine
from cosim.engines.spinit import ngspice_environment

CHUNK = 2000
TARGET_OVERHEAD = 0.10
TARGET_NORTON_RATIO = 1.5


def bare_ngspice_s(config, stream, chunk: int, workdir: Path) -> float:
    """Wall time of plain ``ngspice -b -r`` on the harness's window netlists."""
    env = ngspice_environment()
    n, total = len(stream["iteration"]), 0.0
    for k, a in enumerate(range(0, n, chunk)):
        b, lo = min(n, a + chunk), max(0, a - 1)
        window = slice_stream(stream, lo, b)
        sub = harness.CosimConfig(**{**config.__dict__, "start": int(window["iteration"][0]),
                                     "stop": int(window["iteration"][-1]) + 1})
        data_dir = workdir / f"w{k}"
        data_dir.mkdir()
        circuit, analyses = harness.build_circuit(sub, window, data_dir)
        cir = data_dir / "window.cir"
        cir.write_text(compose(circuit, analyses))
        t0 = time.perf_counter()
        subprocess.run(["ngspice", "-b", "-r", str(data_dir / "out.raw"), str(cir)], env=env, check=True,
                       capture_output=True)
        total += time.perf_counter() - t0
    return total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mnist", default=None)
    parser.add_argument("--samples", type=int, default=5000)
    args = parser.parse_args(argv)
    config = harness.CosimConfig(neuron="current", start=0, stop=args.samples)
    stream, source = harness.load_stream(config, args.mnist)
    print(f"stream: {source}; {args.samples} samples of {config.pulse}")
    with tempfile.TemporaryDirectory() as tmp, SharedEngine() as engine:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        result = harness.run_chunked(config, engine, stream, CHUNK, tmp / "samples.csv",
                                     progress=harness.print_progress, data_dir=tmp)
        harness_s = time.perf_counter() - t0
        rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # the high-water mark of that run
        (tmp / "bare").mkdir()
        bare_s = bare_ngspice_s(config, stream, CHUNK, tmp / "bare")
        from cosim.cosimulation.read_path import ReadPath

        norton = harness.CosimConfig(neuron="current", start=0, stop=args.samples, read=ReadPath("norton"))
        t0 = time.perf_counter()
        harness.run_chunked(norton, engine, stream, CHUNK, tmp / "norton.csv", progress=harness.print_progress,
                            data_dir=tmp)
        norton_s = time.perf_counter() - t0
    overhead = harness_s / bare_s - 1
    print(f"full epoch, harness:        {harness_s:8.2f} s  (i_write NRMSE {result.metrics['i_write']['nrmse']:.4f})")
    print(f"same netlists, ngspice -b:  {bare_s:8.2f} s")
    print(f"harness overhead:           {100 * overhead:8.2f} %  (target <= {100 * TARGET_OVERHEAD:.0f} %)")
    print(f"peak RSS, the harness run:  {rss_mb:8.1f} MB")
    ratio = norton_s / harness_s
    print(f"full epoch, norton read:    {norton_s:8.2f} s  = {ratio:.2f}x the ideal source "
          f"(target <= {TARGET_NORTON_RATIO:g}x)")

    # The whole command as a user runs it: start-up, stream, the run, its decks (data files copied
    # beside them), results, CSV and figures; against the harness's inner loop measured above.
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "cosim.cli", "cosim", "--neuron", "current", "--iterations",
                   f"0:{args.samples}", "--out", str(Path(tmp) / "out")] + (["--mnist", args.mnist] if args.mnist else [])
        t0 = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        command_s = time.perf_counter() - t0
        decks_mb = sum(f.stat().st_size for f in (Path(tmp) / "out" / "netlists").rglob("*") if f.is_file()) / 1e6
    print(f"the whole command:          {command_s:8.2f} s  = {command_s / harness_s:.2f}x the harness's run "
          f"(start-up, decks {decks_mb:.1f} MB, results and figures included)")

    half = min(1000, args.samples // 2)
    jobs = [(harness.CosimConfig(neuron="current", start=a, stop=a + half), slice_stream(stream, a, a + half))
            for a in (0, half)]
    t0 = time.perf_counter()
    harness.run_parallel(jobs, workers=1)
    serial_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    harness.run_parallel(jobs, workers=2)
    parallel_s = time.perf_counter() - t0
    print(f"two {half}-sample windows: 1 worker {serial_s:.2f} s, 2 workers {parallel_s:.2f} s, "
          f"speed-up {serial_s / parallel_s:.2f}x (efficiency {serial_s / parallel_s / 2:.2f})")
    return 0 if overhead <= TARGET_OVERHEAD and ratio <= TARGET_NORTON_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
