"""What the energy bookkeeping (issue 14) costs, measured side by side with a baseline in one run.

- ``dwcosim cosim``: :func:`cosim.cosimulation.harness.run` with ``energy=True`` (every supply's and
  stimulus source's current saved, the per-sample integrals, the read-path model's row power) against
  ``energy=False`` (only the vectors the metrics need), the same window, runs interleaved; the ratio
  of the medians (target: at most 1.05).
- ``dwcosim train``: the reference training with its energy bookkeeping (eq. 15's sum of dw^2, the
  read sums per epoch) and the breakdown (:func:`cosim.cosimulation.training_energy.training_breakdowns`,
  the blocks' power from the cache, filled before timing) against the same training with
  ``track_energy=False`` and no breakdown; the ratio of the medians (target: at most 1.10). The
  baseline has no energy bookkeeping at all, so the ratio bounds what energy costs, not only what
  this issue added.

Prints the ratios; asserts nothing (timings belong here, not in the tests).
Run: ``python benchmarks/bench_energy.py [--mnist DIR] [--samples 1000] [--epochs 200] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

TARGET_COSIM = 1.05
TARGET_TRAIN = 1.10


def _median_pair(first, second, repeats: int) -> tuple[float, float]:
    """Median wall times of ``first`` and ``second``, called alternately ``repeats`` times each."""
    a, b = [], []
    for _ in range(repeats):
        for fn, times in ((first, a), (second, b)):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
    return statistics.median(a), statistics.median(b)


def bench_cosim(args) -> float:
    from cosim.cosimulation import harness
    from cosim.engines import SharedEngine

    config = harness.CosimConfig(neuron="current", start=0, stop=args.samples)
    stream, source = harness.load_stream(config, args.mnist)
    print(f"cosim: {args.samples} samples of {config.pulse}, {config.neuron_block} ({source})")
    with SharedEngine() as engine, tempfile.TemporaryDirectory() as tmp:
        run = lambda energy: harness.run(config, engine, stream=stream, data_dir=Path(tmp), energy=energy)  # noqa: E731
        run(False)  # warm-up: the engine, numba, the page cache
        off, on = _median_pair(lambda: run(False), lambda: run(True), args.repeats)
        e = run(True).energy["per_sample_mean_J"]
    ratio = on / off
    print(f"  without energy {off:.3f} s, with {on:.3f} s (medians of {args.repeats}): ratio {ratio:.3f} "
          f"(target <= {TARGET_COSIM}); energy per sample {e['total']:.4g} J")
    return ratio


def bench_train(args) -> float:
    from cosim.cosimulation import training_energy
    from cosim.presets import NEURON_FOR_PULSE
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import TrainConfig, train

    from circuits.device import PULSE_WIDTHS_S

    data = load_dataset(args.mnist, per_digit=500, pixel_scale=255.0)
    config = TrainConfig(epochs=args.epochs)
    configs = [(p, NEURON_FOR_PULSE[p]) for p in PULSE_WIDTHS_S]
    print(f"train: {data.n_train} images, {args.epochs} epochs ({data.source})")

    def baseline():
        train(data.x_train, data.y_train, data.x_test, data.y_test, config, track_energy=False)

    def with_energy():
        result = train(data.x_train, data.y_train, data.x_test, data.y_test, config)
        training_energy.training_breakdowns(result, configs)

    def write_only():  # what train did before issue 14: eq. 15's bookkeeping (and, inseparable, the read sums)
        train(data.x_train, data.y_train, data.x_test, data.y_test, config)

    with_energy()  # warm-up: numba, and the blocks' power measured into the cache
    off, on = _median_pair(baseline, with_energy, args.repeats)
    write, on2 = _median_pair(write_only, with_energy, args.repeats)
    ratio = on / off
    print(f"  without energy {off:.3f} s, with {on:.3f} s (medians of {args.repeats}): ratio {ratio:.3f} "
          f"(target <= {TARGET_TRAIN})")
    print(f"  the breakdown alone: training with its write (and read) sums {write:.3f} s, plus the breakdown "
          f"{on2:.3f} s: ratio {on2 / write:.3f}")
    return ratio


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mnist", default=None)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--epochs", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    trained = bench_train(args)
    cosim = bench_cosim(args)
    print(f"energy bookkeeping overhead: cosim {cosim:.3f}x (target <= {TARGET_COSIM}), "
          f"train {trained:.3f}x (target <= {TARGET_TRAIN})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
