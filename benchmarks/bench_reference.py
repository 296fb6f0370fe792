"""Speed of the SGD reference: numba kernel vs a straightforward per-sample numpy loop.

Run:  python benchmarks/bench_reference.py [--mnist DIR] [--epochs N] [--blas-epochs N]

Both train the paper setup (5,000 images, 200 epochs, the same equations, with
w_max tracking and the eq. 15 energy bookkeeping) in this one run; the jit
compile is done (or loaded from numba's cache) before timing. Checks, exit 1 if
one fails: kernel at least 20x faster, weights equal to 1e-9 relative, energy
bookkeeping adding at most 10 % to the kernel's training time.

The numpy loop sums z in input order and uses the C library's exp, so that its
rounding equals the kernel's (the SGD is chaotic at eta = 0.1: with BLAS order or
numpy's exp the two runs drift apart after a few epochs). For information the
same loop with ``W @ x`` and ``np.exp`` is also timed, over --blas-epochs epochs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.training.mnist import load_dataset  # noqa: E402
from cosim.training.reference import TrainConfig, train, train_numpy_baseline  # noqa: E402


def best_of(repeats: int, fn):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mnist", default=None, help="MNIST directory (default $MNIST_DIR, else cache)")
    ap.add_argument("--epochs", type=int, default=200, help="epochs of both runs (default 200)")
    ap.add_argument("--blas-epochs", type=int, default=20,
                    help="epochs of the informational BLAS/np.exp loop (default 20; 0 skips)")
    ap.add_argument("--repeats", type=int, default=3, help="kernel timings, best of (default 3)")
    args = ap.parse_args()

    data = load_dataset(args.mnist)
    x, y = data.x_train, data.y_train
    config = TrainConfig(epochs=args.epochs)
    print(f"data: {data.n_train} training images ({data.source}); {args.epochs} epochs")

    t0 = time.perf_counter()
    train(x[:10], y[:10], config=TrainConfig(epochs=1), evaluate=False)  # compile / load cache
    train(x[:10], y[:10], config=TrainConfig(epochs=1), evaluate=False, track_energy=False)
    print(f"jit compile or cache load (not counted): {time.perf_counter() - t0:.2f} s")

    t_fast, fast = best_of(args.repeats, lambda: train(x, y, config=config, evaluate=False))
    t_noe, _ = best_of(args.repeats, lambda: train(x, y, config=config, evaluate=False,
                                                   track_energy=False))
    t_full, full = best_of(1, lambda: train(x, y, data.x_test, data.y_test, config))
    print(f"numba kernel, training with w_max + energy: {t_fast:8.3f} s")
    print(f"numba kernel, training without energy:      {t_noe:8.3f} s")
    print(f"numba kernel, plus train/test accuracy after every epoch: {t_full:8.3f} s")

    print("numpy per-sample loop (same rounding) ...", flush=True)
    t_np, (W_np, wmax_np, sumsq_np) = best_of(1, lambda: train_numpy_baseline(x, y, config))
    print(f"numpy per-sample loop, same equations:       {t_np:8.3f} s")

    rel = float(np.max(np.abs(fast.weights - W_np)) / np.max(np.abs(W_np)))
    rel_wmax = abs(fast.w_max - wmax_np) / wmax_np
    rel_e = float(np.max(np.abs(fast.sumsq_dw_per_epoch - sumsq_np) / sumsq_np))
    ratio = t_np / t_fast
    overhead = t_fast / t_noe - 1.0
    print(f"speed-up (numpy loop / numba kernel): {ratio:.1f}x  (required >= 20x)")
    print(f"weights max relative difference: {rel:.3g}  (required <= 1e-9); "
          f"w_max {rel_wmax:.3g}; sum dw^2 per epoch {rel_e:.3g}")
    print(f"energy bookkeeping overhead: {100 * overhead:.1f} %  (required <= 10 %)")
    print(f"final accuracy: train {100 * full.train_accuracy[-1]:.2f} %, "
          f"test {100 * full.test_accuracy[-1]:.2f} %, w_max {full.w_max:.6g}")

    if args.blas_epochs > 0:
        c = TrainConfig(epochs=args.blas_epochs)
        t_blas, (W_b, _, _) = best_of(1, lambda: train_numpy_baseline(x, y, c, blas=True))
        ref = train(x, y, config=c, evaluate=False)
        drift = float(np.max(np.abs(ref.weights - W_b)) / np.max(np.abs(W_b)))
        per_blas, per_fast = t_blas / args.blas_epochs, t_fast / args.epochs
        print(f"info: numpy loop with W @ x and np.exp: {1e3 * per_blas:.1f} ms/epoch = "
              f"{per_blas / per_fast:.1f}x the kernel's {1e3 * per_fast:.1f} ms/epoch; after "
              f"{args.blas_epochs} epochs its weights differ by {drift:.2g} relative "
              f"(chaotic SGD amplifies last-bit differences)")

    ok = ratio >= 20 and rel <= 1e-9 and overhead <= 0.10
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
