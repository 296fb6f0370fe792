"""Benchmark: N simulated chips x 200 epochs of circuit-in-the-loop training against one chip.

    MNIST_DIR=/path/to/mnist python benchmarks/bench_chips.py [--chips 20] [--epochs 200] [--workers W]

Target (issue 17): N = 20 chips within 10x one chip's time. Measured side by side in this run:

1. inner loop: cosim.circuit_training.chips.train_chips for 1 chip (1 worker) and for N chips
   (``--workers``, default the cores: each thread its own ngspice, then a batch of chips trained side
   by side in one kernel pass, loop.train_hardware_batch; numba's kernels release the GIL), every
   node's extracted model read from the cache (warmed first, untimed, and reported); and, as the
   baseline, the N chips trained one by one in the same threads (the previous way);
2. the whole command as a user runs it: ``dwcosim train --hardware circuits --no-table --chips K``
   for K = 1 and K = N (ideal reference, the nominal circuits run, the chips, energy, files).

The chips: 0.1 x Pelgrom on neuron and feedback, nominal trims (calibration costs SPICE time per node,
not training time: its cost is the extraction column of chips.csv). Paper setup: 5,000 training and
10,000 test images; the device scale is the ideal run's w_max.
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

SCALE = 0.1
W_MAX = 21.54153507143805  # the ideal 200-epoch run's w_max on the paper's data (bench_hardware_loop.py)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--chips", type=int, default=20)
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--mnist", default=None)
    ap.add_argument("--no-whole", action="store_true", help="skip the whole-command timing")
    args = ap.parse_args()

    from cosim.circuit_training.chips import train_chips
    from cosim.circuit_training.loop import HardwareSpec, train_hardware, train_hardware_batch
    from cosim.cosimulation.behavioural import ExtractionSpec
    from cosim.devices.synapse import get_preset
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs, TrainConfig

    data = load_dataset(args.mnist, per_digit=500, pixel_scale=255.0)
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    paper = get_preset("paper")
    base = ExtractionSpec(w_max=W_MAX)

    def runner(epochs, batched=True):
        cfg = TrainConfig(epochs=epochs)

        def run(chips):
            specs = [HardwareSpec("chip", models, paper) for models in chips]
            if batched:
                return train_hardware_batch(data.x_train, data.y_train, data.x_test, data.y_test, cfg, specs, W_MAX,
                                            inputs=inputs)
            return [train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, cfg, s, W_MAX,
                                   inputs=inputs) for s in specs]
        return run

    # warm the cache (extractions) and the numba kernels: one epoch per chip, untimed in the ratio
    t = time.perf_counter()
    warm = train_chips(args.chips, 0, base, runner(1), 0.9, mismatch_scale=SCALE, workers=args.workers)
    t_warm = time.perf_counter() - t
    fresh = sum(10 - r["extractions_cached"] for r in warm["rows"])
    print(f"warm-up: {fresh} extractions simulated, {t_warm:.1f} s (extraction of one chip: "
          f"{warm['rows'][0]['extraction_wall_s']:.1f} s)", flush=True)

    t = time.perf_counter()
    one = train_chips(1, 0, base, runner(args.epochs), 0.9, mismatch_scale=SCALE, workers=1)
    t_one = time.perf_counter() - t
    t = time.perf_counter()
    many = train_chips(args.chips, 0, base, runner(args.epochs), 0.9, mismatch_scale=SCALE, workers=args.workers)
    t_many = time.perf_counter() - t
    t = time.perf_counter()
    apart = train_chips(args.chips, 0, base, runner(args.epochs, batched=False), 0.9, mismatch_scale=SCALE,
                        workers=args.workers)
    t_apart = time.perf_counter() - t
    same = one["rows"][0]["final_test_accuracy"] == many["rows"][0]["final_test_accuracy"]
    same_all = [r["final_test_accuracy"] for r in many["rows"]] == [r["final_test_accuracy"] for r in apart["rows"]]
    out = {"chips": args.chips, "epochs": args.epochs, "workers": args.workers, "cores": os.cpu_count(),
           "inner_one_chip_s": t_one, "inner_n_chips_s": t_many, "inner_ratio": t_many / t_one,
           "inner_n_chips_one_by_one_s": t_apart, "batching_speedup": t_apart / t_many,
           "train_batches": many["train_batches"], "per_chip_train_s": one["rows"][0]["train_wall_s"],
           "chip0_identical": same, "batched_equals_one_by_one": same_all}
    print(f"inner: 1 chip {t_one:.1f} s, {args.chips} chips ({args.workers} workers, batches "
          f"{many['train_batches']}) {t_many:.1f} s: ratio {t_many / t_one:.2f} (target <= 10); chip 0 identical "
          f"in both: {same}", flush=True)
    print(f"baseline: {args.chips} chips one by one ({args.workers} workers) {t_apart:.1f} s: ratio "
          f"{t_apart / t_one:.2f}; batching {t_apart / t_many:.2f}x faster; same accuracies: {same_all}", flush=True)

    if not args.no_whole:
        with tempfile.TemporaryDirectory() as tmp:
            times = {}
            for k in (1, args.chips):
                cmd = [sys.executable, "-m", "cosim.cli", "train", "--hardware", "circuits", "--no-table",
                       "--chips", str(k), "--workers", str(min(k, args.workers)), "--mismatch-scale", str(SCALE),
                       "--epochs", str(args.epochs), "--w-max", repr(W_MAX), "--out", str(Path(tmp) / f"c{k}")]
                if args.mnist:
                    cmd += ["--mnist", args.mnist]
                t = time.perf_counter()
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                times[k] = time.perf_counter() - t
                print(f"whole command, --chips {k}: {times[k]:.1f} s", flush=True)
        out.update({"whole_one_chip_s": times[1], "whole_n_chips_s": times[args.chips],
                    "whole_ratio": times[args.chips] / times[1]})
        print(f"whole command ratio {times[args.chips] / times[1]:.2f}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
