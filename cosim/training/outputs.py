"""Files of a training run: train.json, epochs.csv, the Fig. 6 / Fig. 8 PNGs, the paper comparison."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from circuits.device import PULSE_WIDTHS_S
from cosim.output.files import atomic_write_bytes, to_json
from cosim.training.summary import PAPER_NUMBERS, comparison_markdown, comparison_rows, train_summary


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()


def reference_figures(summary: dict) -> dict[str, bytes]:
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

    rows = comparison_rows(summary)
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


def epochs_table(summary: dict) -> tuple[list[dict], dict[str, str]]:
    """One row per epoch: accuracies (%) and the write energy of the epoch at each pulse width (J);
    with a circuit-in-the-loop summary also the ideal run's accuracies. Returns (rows, units)."""
    hw = summary.get("hardware", {})
    pulses = list(summary["energy_per_epoch_J"])
    columns = {"train_accuracy": summary["train_accuracy"], "test_accuracy": summary["test_accuracy"]}
    if "ideal_train_accuracy" in hw:
        columns.update(ideal_train_accuracy=hw["ideal_train_accuracy"], ideal_test_accuracy=hw["ideal_test_accuracy"])
    rows = []
    for k in range(len(summary["train_accuracy"])):
        row = {"epoch": k + 1, **{name: 100 * float(c[k]) for name, c in columns.items()}}
        row.update({f"write_energy_{p}": float(summary["energy_per_epoch_J"][p][k]) for p in pulses})
        rows.append(row)
    units = {**{name: "%" for name in columns}, **{f"write_energy_{p}": "J" for p in pulses}}
    return rows, units


def epochs_csv(summary: dict) -> str:
    """epochs.csv: :func:`epochs_table` with the units in the headers."""
    import csv

    rows, units = epochs_table(summary)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([f"{k} [{units[k]}]" if k in units else k for k in rows[0]])
    for row in rows:
        writer.writerow([f"{v:.6g}" if k.startswith("write_energy") else (f"{v:.4f}" if isinstance(v, float) else v)
                         for k, v in row.items()])
    return buf.getvalue()


def epochs_dataframe(summary: dict):
    """:func:`epochs_table` as a pandas DataFrame indexed by epoch (units in ``attrs["units"]``);
    ``summary``: train.json's content (as :func:`train_and_write` returns it)."""
    from cosim.output.tables import dataframe

    rows, units = epochs_table(summary)
    return dataframe(rows, units, index="epoch")


def train_and_write(data, config, out: Path, progress=None, result=None) -> tuple[dict, list[str]]:
    """Train, then write train.json, the Fig. 6/8 PNGs, the paper comparison and the
    per-synapse energies under ``out`` (all computed before anything is written).
    ``result``: an already trained :class:`cosim.training.reference.TrainResult` of ``config`` to write."""
    from cosim.training.reference import train

    if result is None:
        result = train(data.x_train, data.y_train, data.x_test, data.y_test, config, progress=progress)
    summary, energy = train_summary(result)
    files = {"train.json": (to_json(summary) + "\n").encode(), "epochs.csv": epochs_csv(summary).encode()}
    files.update(reference_figures(summary))
    files["paper_comparison.md"] = comparison_markdown(summary, config.epochs).encode()
    buf = io.BytesIO()
    np.savez_compressed(buf, **{p: energy["per_synapse"][p] for p in PULSE_WIDTHS_S})
    files["energy_per_synapse_J.npz"] = buf.getvalue()
    for name, payload in files.items():
        atomic_write_bytes(Path(out) / name, payload)
    return summary, sorted(files)
