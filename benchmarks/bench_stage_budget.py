"""The stage budget's cost: ``dwcosim cosim --stage-budget 5n`` against the same command without it.

Measured side by side in one run, on the golden stream (no MNIST needed), current_opfree at 1 ns per sample:
- the inner loop: one co-simulation with every stage recorded (``probe_stages``: the stages' nodes saved) against the
  same without, as a ratio (target: at most 1.2x: saving its stages' nodes must not slow the transient);
- the budget itself: the second co-simulation at 5 ns and the analysis, against one plain co-simulation;
- the whole command as a user runs it (start-up, stream, decks, results, CSV and figures, the budget's three files)
  with ``--stage-budget 5n`` against without, as a ratio (target: at most 2.5x: one more co-simulation and figure).

Run: ``python benchmarks/bench_stage_budget.py [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cosim.cosimulation import harness
from cosim.cosimulation.stage_budget import stage_budget
from cosim.engines import SharedEngine

TARGET_PROBE_RATIO = 1.2
TARGET_COMMAND_RATIO = 2.5
COMMAND = ["cosim", "--neuron", "current_opfree", "--t-pulse", "0.5ns", "--t-sample", "1n"]


def best_of(repeat: int, fn) -> float:
    """The shortest wall time of ``repeat`` calls (s): the least disturbed by the rest of the machine."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    plain = harness.CosimConfig(neuron="current_opfree", pulse="0.5ns", t_sample=1e-9)
    probed = dataclasses.replace(plain, probe_stages=True)
    with SharedEngine() as engine:
        harness.run(plain, engine)  # warm the engine and the stream
        plain_s = best_of(args.repeat, lambda: harness.run(plain, engine))
        probed_s = best_of(args.repeat, lambda: harness.run(probed, engine))
        budget_s = best_of(args.repeat, lambda: stage_budget(
            harness.run(probed, engine), harness.run(dataclasses.replace(probed, t_sample=5e-9), engine)))
    probe_ratio = probed_s / plain_s
    print(f"one co-simulation, 50 samples at 1 ns:  {plain_s:7.3f} s")
    print(f"the same with every stage recorded:     {probed_s:7.3f} s  = {probe_ratio:.2f}x "
          f"(target <= {TARGET_PROBE_RATIO:g}x)")
    print(f"the budget (both runs and the analysis): {budget_s:7.3f} s  = {budget_s / plain_s:.2f}x one co-simulation")

    def command(*extra):
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([sys.executable, "-m", "cosim.cli", *COMMAND, *extra, "--out", str(Path(tmp) / "o")],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    without_s = best_of(args.repeat, command)
    with_s = best_of(args.repeat, lambda: command("--stage-budget", "5n"))
    command_ratio = with_s / without_s
    print(f"the whole command:                      {without_s:7.3f} s")
    print(f"the whole command with --stage-budget:  {with_s:7.3f} s  = {command_ratio:.2f}x "
          f"(target <= {TARGET_COMMAND_RATIO:g}x; start-up, decks, results and figures included)")
    return 0 if probe_ratio <= TARGET_PROBE_RATIO and command_ratio <= TARGET_COMMAND_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
