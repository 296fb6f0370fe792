"""Speed of the synapse device model: one write of a 10 x 785 array per training sample.

Measured side by side in one run: ``SynapseArray.write_into`` (in place, the
circuit-in-the-loop path) against a straightforward numpy write of the same law
(allocating ``np.clip(C + i / didc, ...)``) and against the non-ideal presets.
Target: the paper preset at most 20 us per call (1e6 calls for 200 epochs of
5,000 samples: 20 s), printed with the ratio to the baseline.
Run: ``python benchmarks/bench_synapse.py``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from circuits.device import PAPER
from cosim.devices.synapse import SynapseArray, get_preset, load_presets

SHAPE = (10, 785)
TARGET_S = 20e-6


def per_call(fn, calls: int = 1000, repeats: int = 5) -> float:
    for _ in range(100):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main() -> int:
    i = np.random.default_rng(0).normal(0, 1e-5, SHAPE)
    paper = SynapseArray(SHAPE, get_preset("paper"), "0.5ns")
    t_paper = per_call(lambda: paper.write_into(i))
    didc = PAPER.di_dC_A_per_S("0.5ns")
    state = np.full(SHAPE, PAPER.C_parallel_S)

    def baseline():
        nonlocal state
        state = np.clip(state + i / didc, PAPER.C_min_S, PAPER.C_max_S)

    t_base = per_call(baseline)
    print(f"paper preset write_into: {t_paper * 1e6:7.1f} us/call; numpy baseline {t_base * 1e6:7.1f} us/call; "
          f"ratio {t_base / t_paper:.2f}x; target <= {TARGET_S * 1e6:.0f} us")
    for name in sorted(load_presets()):
        if name == "paper":
            continue
        arr = SynapseArray(SHAPE, get_preset(name), "0.5ns", seed=1)
        print(f"  preset {name:<18} {per_call(lambda: arr.write_into(i), calls=200, repeats=3) * 1e6:8.1f} us/call")
    return 0 if t_paper <= TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
