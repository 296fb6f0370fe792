"""Benchmark: circuit-in-the-loop training vs the ideal reference kernel, same process.

    MNIST_DIR=/path/to/mnist python benchmarks/bench_hardware_loop.py [--epochs 200] [--preset all_effects]
        [--read-noise]

Times (after a warm-up run that compiles the numba kernels):
- the ideal reference (cosim.training.reference.train) for --epochs epochs,
- circuit-in-the-loop ("circuits only": extracted neuron + feedback tables, paper device,
  every synapse written every sample) for the same epochs,
- optionally circuits and devices (--preset), which adds the device law per pulse,
- optionally (--read-noise) circuits with the column's read noise (its front end, 0.3 V, 1 ns), all rows and
  with row gating (sigma per sample and node from the driven rows, recomputed every epoch), against circuits
  without noise,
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
    ap.add_argument("--read-noise", action="store_true", help="also time circuits with read noise, all rows and gated")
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

    def hw(config, evaluate, device, w_max, noise=None):
        return train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config,
                              HardwareSpec("bench", model, device, "0.5ns", noise), w_max, evaluate=evaluate)

    from cosim.circuit_training.read_noise import TrainingReadNoise

    # the extracted neuron's own front end (the voltage neuron's: the recalibrated R_load path)
    noises = {gating: TrainingReadNoise(0.3, 1e-9, model.meta["spec"]["neuron"], None, gating) for gating in (False, True)}
    ref0 = ideal(warm, True)
    hw(warm, True, paper, ref0.w_max)
    if args.read_noise:
        hw(warm, True, paper, ref0.w_max, noises[True])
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
        if args.read_noise:
            for gating, name in ((False, "read_noise"), (True, "read_noise_row_gating")):
                t = time.perf_counter()
                hw(cfg, evaluate, paper, ref.w_max, noises[gating])
                t_noise = time.perf_counter() - t
                out[tag].update({f"circuits_{name}_s": t_noise, f"ratio_{name}_vs_circuits": t_noise / t_circ})
                print(f"{tag}: circuits + {name.replace('_', ' ')} {t_noise:.2f} s ({t_noise / t_circ:.2f}x circuits "
                      "without noise)", flush=True)
        print(f"{tag}: ideal {t_ideal:.2f} s, circuits {t_circ:.2f} s (ratio {t_circ / t_ideal:.2f})"
              + (f", circuits+{args.preset} {out[tag]['circuits_devices_s']:.2f} s "
                 f"(ratio {out[tag]['ratio_circuits_devices']:.2f})" if args.preset else ""), flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
