"""Commands of the software reference: ``train``, ``streams``, ``fetch-mnist``."""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

from cosim.commands._common import atomic_write_bytes, to_json, write_json
from cosim.device import PAPER, PULSE_WIDTHS_S

#: The paper's reported numbers (section III-IV, Figs 6 and 8).
PAPER_NUMBERS = {
    "train_accuracy": 0.92,
    "test_accuracy": 0.72,
    "energy_total_J": {"0.5ns": 2.33e-14, "5ns": 1.9e-16},
    "energy_per_synapse_J": {"0.5ns": 3e-18, "5ns": 2.4e-20},
    "gain_eq8": 42000.0,
}

_MNIST_HELP = ("directory with MNIST IDX files (.gz or raw: train-images-idx3-ubyte etc. or the "
               "paper's train5k-*); default $MNIST_DIR, else the per-user cache filled by "
               "`dwcosim fetch-mnist`")


# ------------------------------------------------------------------ arguments

def _positive_int(name: str, lo: int = 1, hi: int | None = None):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            rng = f"{lo}..{hi}" if hi is not None else f">= {lo}"
            raise argparse.ArgumentTypeError(f"{name} must be in {rng}, got {value}")
        return value
    return parse


def _positive_float(name: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (value > 0 and np.isfinite(value)):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {text}")
        return value
    return parse


def _add_training_options(p: argparse.ArgumentParser, epochs_default: int = 200) -> None:
    g = p.add_argument_group("data (default: the paper's setup)")
    g.add_argument("--mnist", metavar="DIR", default=None, help=_MNIST_HELP)
    sel = g.add_mutually_exclusive_group()
    sel.add_argument("--per-digit", type=_positive_int("--per-digit"), default=None, metavar="K",
                     help="train on the first K images of each digit, in file order "
                          "(default 500: the paper's 5,000 images)")
    sel.add_argument("--n-train", type=_positive_int("--n-train"), default=None, metavar="N",
                     help="train on the first N images of the training file instead")
    g.add_argument("--n-test", type=_positive_int("--n-test"), default=None, metavar="N",
                   help="test on the first N test images (default all 10,000)")
    g.add_argument("--pixel-scale", type=_positive_float("--pixel-scale"), default=255.0,
                   metavar="D", help="input x = pixel intensity / D (dimensionless; default 255, "
                                     "so x in [0, 1]; the paper does not say)")
    t = p.add_argument_group("training (eqs 2, 10-12; defaults are the paper's)")
    t.add_argument("--epochs", type=_positive_int("--epochs", 1, 100000), default=epochs_default,
                   metavar="N", help=f"epochs, 1..100000 (default {epochs_default})")
    t.add_argument("--eta", type=_positive_float("--eta"), default=0.1, metavar="ETA",
                   help="learning rate (dimensionless, default 0.1)")
    t.add_argument("--lambda", dest="lam", type=_positive_float("--lambda"), default=1.0,
                   metavar="L", help="slope lambda of y = 2/(1+exp(-lambda z)) - 1 "
                                     "(dimensionless, default 1)")
    t.add_argument("--init", choices=("zeros", "normal"), default="zeros",
                   help="initial weights: zeros (default) or normal(0, --init-std) from --seed")
    t.add_argument("--init-std", type=_positive_float("--init-std"), default=0.01, metavar="S",
                   help="standard deviation of --init normal (weight units, default 0.01)")
    t.add_argument("--shuffle", action="store_true",
                   help="shuffle the samples every epoch from --seed (default: file order)")
    t.add_argument("--seed", type=_positive_int("--seed", 0), default=0, metavar="S",
                   help="integer >= 0 seeding --init normal and --shuffle (default 0)")


def _config(args):
    from cosim.reference import TrainConfig

    return TrainConfig(epochs=args.epochs, lam=args.lam, eta=args.eta, init=args.init,
                       init_std=args.init_std, shuffle=args.shuffle, seed=args.seed).validate()


def _dataset(args):
    from cosim.mnist import load_dataset

    per_digit = args.per_digit if args.per_digit is not None else (
        None if args.n_train is not None else 500)
    return load_dataset(args.mnist, n_train=args.n_train, per_digit=per_digit,
                        n_test=args.n_test, pixel_scale=args.pixel_scale)


def _log(args, msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------- train

def train_summary(result, device=PAPER) -> tuple[dict, dict]:
    """(the ``train`` JSON with the keys fixed by the issue, the full energy summary)."""
    from cosim.hardware import HardwareModel, energy_summary, run_summary

    hw = HardwareModel(result.w_max, device, result.config.lam)
    energy = energy_summary(hw, result.sumsq_dw_per_epoch, result.sumsq_dw_per_synapse)
    return run_summary(result, device, energy["per_epoch"], energy["total"], energy["per_synapse_mean"]), energy


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()


def _figures(summary: dict) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = np.arange(1, len(summary["train_accuracy"]) + 1)
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ax.plot(epochs, 100 * np.asarray(summary["train_accuracy"]), label="train")
    ax.plot(epochs, 100 * np.asarray(summary["test_accuracy"]), label="test")
    ax.axhline(100 * PAPER_NUMBERS["train_accuracy"], color="C0", ls=":", lw=1,
               label="paper train ~92 %")
    ax.axhline(100 * PAPER_NUMBERS["test_accuracy"], color="C1", ls=":", lw=1,
               label="paper test ~72 %")
    ax.set(xlabel="epoch", ylabel="accuracy (%)",
           title=f"Accuracy vs epoch (cf. paper Fig. 6), {summary['n_train']} train / "
                 f"{summary['n_test']} test")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig6 = _png(fig)

    fig, axes = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    for ax, pulse, tag in zip(axes, PULSE_WIDTHS_S, "ab"):
        e = np.asarray(summary["energy_per_epoch_J"][pulse])
        ax.semilogy(epochs, e, color="C2")
        ax.set(ylabel="energy per epoch (J)",
               title=f"({tag}) {pulse} pulses: total {summary['energy_total_J'][pulse]:.3g} J "
                     f"(paper {PAPER_NUMBERS['energy_total_J'][pulse]:.3g} J)")
        ax.grid(True, which="both", alpha=0.3)
    axes[-1].set_xlabel("epoch")
    fig.suptitle("Write energy in all synapses per epoch (cf. paper Fig. 8)")
    fig8 = _png(fig)

    rows = _comparison_rows(summary)
    fig, ax = plt.subplots(figsize=(9.0, 0.42 * len(rows) + 2.6))
    ax.axis("off")
    table = ax.table(cellText=[r[1:] for r in rows], rowLabels=[r[0] for r in rows],
                     colLabels=["paper", "dwcosim", "ratio"], loc="upper center",
                     cellLoc="center", bbox=[0.3, 0.32, 0.7, 0.62])
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    ax.set_title("dwcosim reference vs the paper's Figs 6 and 8")
    ax.text(0.0, 0.0, "\n".join([
        f"w_max = {summary['w_max']:.4g} (the paper does not give its w_max; its gain 42000 "
        "implies w_max ~ 0.43).",
        "Gain and energies follow from w_max and the updates: gain ~ w_max, energy ~ sum(dw^2)/w_max^2.",
        "Accuracy: pixel scaling (x = intensity/255 here) and details are not given in the paper;",
        "SGD at eta = 0.1 is chaotic, so only statistics compare. See paper_comparison.md.",
    ]), transform=ax.transAxes, fontsize=8.5, va="bottom", ha="left")
    table_png = _png(fig)
    return {"fig6_accuracy.png": fig6, "fig8_energy.png": fig8,
            "paper_comparison.png": table_png}


def _comparison_rows(summary: dict) -> list[list[str]]:
    def row(label, paper, ours, fmt, pct=False):
        k = 100 if pct else 1
        unit = " %" if pct else ""
        return [label, f"{k * paper:{fmt}}{unit}", f"{k * ours:{fmt}}{unit}", f"{ours / paper:.3g}"]

    rows = [
        row("train accuracy, last epoch", PAPER_NUMBERS["train_accuracy"],
            summary["train_accuracy"][-1], ".1f", pct=True),
        row("test accuracy, last epoch", PAPER_NUMBERS["test_accuracy"],
            summary["test_accuracy"][-1], ".1f", pct=True),
        row("gain of eq. 8", PAPER_NUMBERS["gain_eq8"], summary["gain_eq8"], ".3g"),
    ]
    for pulse in PULSE_WIDTHS_S:
        rows.append(row(f"total write energy, {pulse} (J)", PAPER_NUMBERS["energy_total_J"][pulse],
                        summary["energy_total_J"][pulse], ".3g"))
    for pulse in PULSE_WIDTHS_S:
        rows.append(row(f"energy per synapse, {pulse} (J)",
                        PAPER_NUMBERS["energy_per_synapse_J"][pulse],
                        summary["energy_per_synapse_J"][pulse], ".3g"))
    return rows


def comparison_markdown(summary: dict, epochs: int) -> str:
    rows = _comparison_rows(summary)
    lines = [
        "# dwcosim reference vs the paper",
        "",
        f"Run: {summary['n_train']} training images, {summary['n_test']} test images, "
        f"{epochs} epochs; w_max = {summary['w_max']:.6g}; C_max = {summary['C_max_S']:.6g} S, "
        f"C_min = {summary['C_min_S']:.6g} S.",
        "",
        "| quantity | paper | dwcosim | ratio |",
        "|---|---|---|---|",
    ]
    lines += [f"| {' | '.join(r)} |" for r in rows]
    lines += [
        "",
        "Why they differ (details in docs/reference.md):",
        "",
        "- Accuracy: the paper does not state its pixel scaling, its exact 5,000 images or "
        "how ties are broken; a 784-10 tanh-sigmoid network trained like this on x = "
        "intensity/255 reaches a higher test accuracy here than the paper's ~72 %. The "
        "trajectory is also chaotic at eta = 0.1 (rounding differences grow ~1e4x per "
        "epoch), so only its statistics, not its exact numbers, can be compared.",
        "- Gain of eq. 8: it is proportional to w_max (G = 2 w_max/(V_source (C_max - C_min) "
        "lambda_circuit R_load)); the paper's 42000 implies w_max ~ 0.43, much smaller than "
        "the w_max of our run. The paper's w_max itself is not given.",
        "- Energies: E = (di/dC (C_max - C_min)/(2 w_max))^2 R_write t_pulse sum(dw^2); they "
        "scale as 1/w_max^2 and with the number and size of the updates, so they inherit the "
        "differences above; the 0.5 ns : 5 ns ratio (di/dC ratio squared times the pulse-width "
        "ratio, 122.5) does not depend on the run and matches the paper's 122.6.",
        "",
    ]
    return "\n".join(lines)


def train_and_write(data, config, out: Path, progress=None, result=None) -> tuple[dict, list[str]]:
    """Train, then write train.json, the Fig. 6/8 PNGs, the paper comparison and the
    per-synapse energies under ``out`` (all computed before anything is written).
    ``result``: an already trained :class:`cosim.reference.TrainResult` of ``config`` to write."""
    from cosim.reference import train

    if result is None:
        result = train(data.x_train, data.y_train, data.x_test, data.y_test, config, progress=progress)
    summary, energy = train_summary(result)
    files = {"train.json": (to_json(summary) + "\n").encode()}
    files.update(_figures(summary))
    files["paper_comparison.md"] = comparison_markdown(summary, config.epochs).encode()
    buf = io.BytesIO()
    np.savez_compressed(buf, **{p: energy["per_synapse"][p] for p in PULSE_WIDTHS_S})
    files["energy_per_synapse_J.npz"] = buf.getvalue()
    for name, payload in files.items():
        atomic_write_bytes(Path(out) / name, payload)
    return summary, sorted(files)


def _cmd_train(args) -> int:
    from cosim.reference import console_progress

    config = _config(args)
    if getattr(args, "hardware", None):
        return _cmd_train_hardware(args, config)
    data = _dataset(args)
    _log(args, f"train: {data.n_train} training / {data.n_test} test images from {data.source}; "
               f"{config.epochs} epochs")
    out = Path(args.out)
    summary, files = train_and_write(data, config, out, progress=console_progress())
    if args.json:
        print(to_json(summary))
    else:
        print(f"train accuracy {100 * summary['train_accuracy'][-1]:.2f} %, test accuracy "
              f"{100 * summary['test_accuracy'][-1]:.2f} % after {config.epochs} epochs")
        print(f"w_max {summary['w_max']:.6g}; C_max {summary['C_max_S']:.6g} S, C_min "
              f"{summary['C_min_S']:.6g} S; gain (eq. 8) {summary['gain_eq8']:.6g}")
        for p in PULSE_WIDTHS_S:
            print(f"write energy {p}: total {summary['energy_total_J'][p]:.4g} J, per synapse "
                  f"{summary['energy_per_synapse_J'][p]:.4g} J")
        print(f"wrote {', '.join(sorted(files))} in {out}")
    return 0


def _cmd_train_hardware(args, config) -> int:
    from cosim.hardware_loop import hardware_train_and_write, parse_hardware
    from cosim.reference import console_progress
    from cosim.synapse import get_preset

    hardware = parse_hardware(args.hardware)
    preset = args.device_preset or ("paper" if "devices" not in hardware else "all_effects")
    get_preset(preset)  # unknown name: InputError before any work
    data = _dataset(args)
    _log(args, f"train --hardware {','.join(hardware)}: {data.n_train} training / {data.n_test} test images "
               f"from {data.source}; {config.epochs} epochs; {args.pulse} pulses; device preset {preset}")
    out = Path(args.out)
    summary, files = hardware_train_and_write(
        data, config, out, hardware, preset, pulse=args.pulse, neuron=args.neuron, w_max=args.w_max,
        table=not args.no_table, progress=console_progress(), log=lambda m: _log(args, m))
    if args.json:
        print(to_json(summary))
    else:
        hw = summary["hardware"]
        print(f"{hw['row']}: train accuracy {100 * summary['train_accuracy'][-1]:.2f} %, test accuracy "
              f"{100 * summary['test_accuracy'][-1]:.2f} % after {config.epochs} epochs (ideal "
              f"{100 * hw['ideal_train_accuracy'][-1]:.2f} / {100 * hw['ideal_test_accuracy'][-1]:.2f} %)")
        print(f"write energy {args.pulse}: total {summary['energy_total_J'][args.pulse]:.4g} J")
        if "table" in hw:
            print((out / "hardware_table.md").read_text())
        print(f"wrote {', '.join(files)} in {out}")
    return 0


# -------------------------------------------------------------------- streams

def _cmd_streams(args) -> int:
    from cosim.reference import console_progress
    from cosim.streams import check_node, compute, parse_iterations

    check_node(args.node)
    start, stop = parse_iterations(args.iterations)
    config = _config(args)
    data = _dataset(args)
    _log(args, f"streams: training {config.epochs} epochs on {data.n_train} images for w_max")
    stream = compute(data, config, node=args.node, epoch=args.epoch, start=start, stop=stop,
                     inputs=tuple(args.input), progress=console_progress())
    out = Path(args.out)
    write_json(out / "streams.json", stream)
    if args.json:
        print(to_json(stream))
    else:
        print(f"node {args.node} (digit {args.node - 1}), epoch {args.epoch}, iterations "
              f"{start}:{stop}; w_max {stream['w_max']:.6g}; wrote {out / 'streams.json'}")
    return 0


# ---------------------------------------------------------------- fetch-mnist

def _cmd_fetch(args) -> int:
    from cosim.mnist import FetchError, fetch_mnist
    from cosim.paths import cache_dir

    dest = Path(args.dest).resolve() if args.dest else cache_dir() / "mnist"
    try:
        status = fetch_mnist(dest, mirrors=args.mirror or None, force=args.force,
                             timeout_s=args.timeout)
    except FetchError as exc:
        print(f"dwcosim fetch-mnist: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(to_json({"directory": str(dest), "files": status}))
    else:
        for name, state in status.items():
            print(f"{name}: {state}")
        print(f"MNIST in {dest}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help="train the software SGD reference and map it to the hardware (eqs 1-15)",
        description=(
            "Per-sample SGD of the paper's 784-10 network (eqs 2, 10-12; the update adds "
            "dw = (eta lambda/2)(Y-y)(1-y^2) x), fully deterministic, with train/test "
            "accuracy after every epoch, w_max (largest |w| at any iteration), the device "
            "scale factors and the write energy of eq. 15 for 0.5 ns and 5 ns pulses. "
            "Writes train.json (accuracies as fractions 0..1, conductances in S, energies in "
            "J), fig6_accuracy.png, fig8_energy.png, paper_comparison.png/.md and "
            "energy_per_synapse_J.npz (10 x 785 arrays, column 0 = bias) under --out."),
    )
    _add_training_options(p)
    h = p.add_argument_group("circuit-in-the-loop (docs/hardware_loop.md)")
    h.add_argument("--hardware", default=None, metavar="PARTS",
                   help="train with the extracted circuit behaviour and/or the synapse device model: "
                        "'circuits', 'devices' or 'circuits,devices'; writes the same outputs for that run, "
                        "the ideal reference in OUT/ideal and hardware_table.md/.json/.png with every row")
    h.add_argument("--device-preset", default=None, metavar="NAME",
                   help="synapse preset of models/dw_synapse_presets.toml (default all_effects with "
                        "'devices', else paper)")
    h.add_argument("--pulse", choices=tuple(PULSE_WIDTHS_S), default="0.5ns",
                   help="write pulse width: sets di/dC and the feedback's write-current scale (default 0.5ns)")
    h.add_argument("--neuron", choices=("voltage", "current"), default=None,
                   help="neuron circuit (default: the paper's pairing, voltage for 0.5ns, current for 5ns)")
    h.add_argument("--w-max", type=_positive_float("--w-max"), default=None, metavar="W",
                   help="w_max of the eq. 3 device scale (default: the ideal run's largest |w|)")
    h.add_argument("--no-table", action="store_true",
                   help="only the requested run, not the other rows of the table")
    p.add_argument("--out", default="dwcosim-out/train", metavar="DIR",
                   help="output directory (default dwcosim-out/train)")
    p.add_argument("--json", action="store_true",
                   help="print train.json on stdout (progress stays on stderr)")
    p.set_defaults(func=_cmd_train)

    p = subparsers.add_parser(
        "streams", help="analytic I_read, V_read, y, Y, dw and write currents of one node",
        description=(
            "Trains the reference (for w_max) and writes streams.json: for output --node, "
            "epoch --epoch and iterations A:B, one sample per write pulse: I_read_A (A, eq. 7), "
            "V_read_V (V, eq. 8), y, Y, dw_bias (weight units), i_write_bias_A (A, eq. 14, "
            "keyed by pulse width), time_s and t_pulse_s (s, keyed \"0.5ns\"/\"5ns\")."),
    )
    p.add_argument("--node", type=int, default=1, metavar="N",
                   help="output node 1..10 as in the paper (node 1 = digit 0; default 1)")
    p.add_argument("--epoch", type=_positive_int("--epoch"), default=1, metavar="E",
                   help="epoch, from 1 (default 1); must be <= --epochs")
    p.add_argument("--iterations", default="0:50", metavar="A:B",
                   help="half-open range of iterations within the epoch, from 0 (default 0:50)")
    p.add_argument("--input", type=_positive_int("--input", 1, 784), action="append", default=[],
                   metavar="M", help="also give x, dw and i_write of input synapse M (1..784, "
                                     "pixel M-1 in row-major order); repeatable")
    _add_training_options(p)
    p.add_argument("--out", default="dwcosim-out/streams", metavar="DIR",
                   help="output directory for streams.json (default dwcosim-out/streams)")
    p.add_argument("--json", action="store_true", help="print streams.json on stdout")
    p.set_defaults(func=_cmd_streams)

    p = subparsers.add_parser(
        "fetch-mnist", help="download the standard MNIST files into the per-user cache",
        description=(
            "Downloads train/t10k images and labels (gzip) from the usual public mirrors "
            "(or --mirror / $DWCOSIM_MNIST_MIRROR), checks the SHA-256 of the uncompressed "
            "data and writes the uncompressed IDX files atomically. Exit code 1 if a file "
            "cannot be fetched or its checksum is wrong."),
    )
    p.add_argument("--dest", default=None, metavar="DIR",
                   help="target directory (default: the per-user cache, $DWCOSIM_CACHE/mnist or "
                        "$XDG_CACHE_HOME/dwcosim/mnist)")
    p.add_argument("--mirror", action="append", default=[], metavar="URL",
                   help="base URL serving <name>.gz, tried in order; repeatable")
    p.add_argument("--force", action="store_true", help="download even if a file is present")
    p.add_argument("--timeout", type=_positive_float("--timeout"), default=60.0, metavar="S",
                   help="network timeout per request in seconds (default 60)")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=_cmd_fetch)
