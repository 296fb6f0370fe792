"""Benchmark: circuit-in-the-loop training vs the ideal reference kernel, same process.

    MNIST_DIR=/path/to/mnist python benchmarks/bench_hardware_loop.py [--epochs 200] [--preset all_effects]

Times (after a warm-up run that compiles the numba kernels):
- the ideal reference (cosim.training.reference.train) for --epochs epochs,
- circuit-in-the-loop ("circuits only": extracted neuron + feedback tables, paper device,
  every synapse written every sample) for the same epochs,
- optionally circuits and devices (--preset), which adds the device law per pulse,
each with and without the per-epoch accuracy evaluation, and prints the ratios.
The behavioural model comes from the cache (extracted with ngspice once if missing).
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--preset", default=None, help="also time circuits + this device preset")
    ap.add_argument("--mnist", default=None)
    args = ap.parse_args()

    from cosim.cosimulation.behavioural import ExtractionSpec, load_or_extract
    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import TrainConfig, train
    from cosim.devices.synapse import get_preset

    data = load_dataset(args.mnist, per_digit=500, pixel_scale=255.0)
    cfg = TrainConfig(epochs=args.epochs)
    warm = TrainConfig(epochs=1)
    t0 = time.perf_counter()
    model, cached = load_or_extract(ExtractionSpec(w_max=21.54153507143805))
    t_model = time.perf_counter() - t0
    paper = get_preset("paper")

    def ideal(config, evaluate):
        return train(data.x_train, data.y_train, data.x_test, data.y_test, config, evaluate=evaluate)

    def hw(config, evaluate, device, w_max):
        return train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config,
                              HardwareSpec("bench", model, device), w_max, evaluate=evaluate)

    ref0 = ideal(warm, True)
    hw(warm, True, paper, ref0.w_max)
    out = {"epochs": args.epochs, "n_train": data.n_train, "model_cached": cached, "model_load_s": t_model,
           "model_extraction_s": model.meta["extraction_wall_s"]}
    for evaluate in (False, True):
        tag = "with_eval" if evaluate else "no_eval"
        t = time.perf_counter()
        ref = ideal(cfg, evaluate)
        t_ideal = time.perf_counter() - t
        t = time.perf_counter()
        hw(cfg, evaluate, paper, ref.w_max)
        t_circ = time.perf_counter() - t
        out[tag] = {"ideal_s": t_ideal, "circuits_s": t_circ, "ratio_circuits": t_circ / t_ideal}
        if args.preset:
            t = time.perf_counter()
            hw(cfg, evaluate, get_preset(args.preset), ref.w_max)
            t_both = time.perf_counter() - t
            out[tag].update({"circuits_devices_s": t_both, "ratio_circuits_devices": t_both / t_ideal,
                             "preset": args.preset})
        print(f"{tag}: ideal {t_ideal:.2f} s, circuits {t_circ:.2f} s (ratio {t_circ / t_ideal:.2f})"
              + (f", circuits+{args.preset} {out[tag]['circuits_devices_s']:.2f} s "
                 f"(ratio {out[tag]['ratio_circuits_devices']:.2f})" if args.preset else ""), flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
