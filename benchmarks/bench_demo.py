"""What `dwcosim demo` (the README's first command) costs the user, timed as a user runs it, with its figures
drawn in a worker process beside the simulations (the default on two or more cores) against drawn in place
(DWCOSIM_FIGURE_WORKERS=0, the baseline), in the same run.

Run:  python benchmarks/bench_demo.py [--repeats 2] [--mnist DIR] [--json FILE] [--no-check]

Each run is a fresh `python -m cosim.cli demo` process with an empty output folder: start-up, every
simulation, the training runs, the figures and the report are inside the clock. The two settings alternate,
and which goes first alternates too (the first demo after set-up runs on cold file caches: 150 s against 125 s
measured here), so keep an even number of repeats.
Without MNIST (--mnist, else $MNIST_DIR) the demo runs on the golden stream, as a user without MNIST would.

Target: background / in place <= 0.90 (the figures take about 25 s of the demo's 125-150 s on this machine,
and in place the demo keeps one core busy: 100 % CPU measured, 127 % with the figures in a worker). Exit 1 when it is missed (unless --no-check); on a
loaded machine the numbers are noisy.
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

REPO = Path(__file__).resolve().parents[1]
TARGET_RATIO = 0.90


def timed_demo(out: Path, figure_workers: str | None, mnist: str | None) -> float:
    env = dict(os.environ)
    env.pop("DWCOSIM_FIGURE_WORKERS", None)
    if figure_workers is not None:
        env["DWCOSIM_FIGURE_WORKERS"] = figure_workers
    if mnist:
        env["MNIST_DIR"] = mnist
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cosim.cli", "demo", "--out", str(out)], cwd=REPO, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--mnist", default=os.environ.get("MNIST_DIR"))
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--no-check", action="store_true")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be 1 or more, got {args.repeats}")
    in_place, background = [], []
    with tempfile.TemporaryDirectory(prefix="bench-demo-") as tmp:
        for k in range(args.repeats):
            runs = [(in_place, "in_place", "0"), (background, "background", None)]
            for times, name, workers in (runs if k % 2 == 0 else runs[::-1]):
                times.append(timed_demo(Path(tmp) / f"{name}_{k}", workers, args.mnist))
                print(f"  repeat {k + 1}/{args.repeats}, figures {name.replace('_', ' ')}: {times[-1]:.1f} s",
                      flush=True)
    result = {"demo_figures_in_place_s": statistics.median(in_place),
              "demo_figures_in_background_s": statistics.median(background),
              "stream": "MNIST" if args.mnist else "golden stream (no MNIST)"}
    result["ratio_background_over_in_place"] = result["demo_figures_in_background_s"] / result["demo_figures_in_place_s"]
    print(f"dwcosim demo ({result['stream']}), median of {args.repeats}: figures drawn in place "
          f"{result['demo_figures_in_place_s']:.1f} s, in a worker process {result['demo_figures_in_background_s']:.1f} s: "
          f"ratio {result['ratio_background_over_in_place']:.2f} (target <= {TARGET_RATIO})")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    if not args.no_check and result["ratio_background_over_in_place"] > TARGET_RATIO:
        print("target missed", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
