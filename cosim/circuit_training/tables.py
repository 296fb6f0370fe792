"""The circuit-in-the-loop table: rows (accuracy, energy, weight range) as markdown and PNG."""

from __future__ import annotations

import numpy as np


def table_row(label: str, train_acc, test_acc, energy_J: float, weights: np.ndarray, w_max: float,
              wall_s: float, clipped: int | None = None) -> dict:
    w = np.asarray(weights)
    edge = float(np.mean(np.abs(w) >= w_max * (1 - 1e-6)))  # at a nominal edge (to rounding)
    return {"row": label, "final_train_accuracy": float(train_acc[-1]), "final_test_accuracy": float(test_acc[-1]),
            "best_test_accuracy": float(np.nanmax(test_acc)), "best_test_epoch": int(np.nanargmax(test_acc)) + 1,
            "energy_total_J": float(energy_J), "w_min": float(w.min()), "w_max": float(w.max()),
            "fraction_at_edges": edge, "pulses_clipped": clipped, "wall_s": float(wall_s)}


def table_markdown(rows: list[dict], meta: dict) -> str:
    lines = [f"# Circuit-in-the-loop training: {meta['epochs']} epochs, {meta['n_train']} train / "
             f"{meta['n_test']} test, {meta['pulse']} pulses, {meta['neuron']} neuron, device preset "
             f"{meta['device_preset']!r}, w_max {meta['w_max']:.6g}",
             "",
             "| row | final train % | final test % | best test % (epoch) | write energy (J) | w min .. max | at edges % |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['row']} | {100 * r['final_train_accuracy']:.2f} | {100 * r['final_test_accuracy']:.2f} | "
                     f"{100 * r['best_test_accuracy']:.2f} ({r['best_test_epoch']}) | {r['energy_total_J']:.4g} | "
                     f"{r['w_min']:.3g} .. {r['w_max']:.3g} | {100 * r['fraction_at_edges']:.1f} |")
    lines += ["", "Energy: E = i_write^2 R_write t_pulse summed over every pulse, with the current the circuit "
              "drives (rows with circuits include the offset writes on zero inputs). Weights: final device "
              "state in weight units, |w| <= w_max is the conductance range (edges clip).", ""]
    return "\n".join(lines)


def table_png(rows: list[dict], meta: dict) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = [[f"{100 * r['final_train_accuracy']:.2f}", f"{100 * r['final_test_accuracy']:.2f}",
              f"{100 * r['best_test_accuracy']:.2f}", f"{r['energy_total_J']:.3g}",
              f"{r['w_min']:.3g} .. {r['w_max']:.3g}"] for r in rows]
    fig, ax = plt.subplots(figsize=(11, 0.45 * len(rows) + 1.6))
    ax.axis("off")
    t = ax.table(cellText=cells, rowLabels=[r["row"] for r in rows],
                 colLabels=["final train %", "final test %", "best test %", "energy (J)", "w range"],
                 loc="center", cellLoc="center", bbox=[0.32, 0.0, 0.68, 0.9])
    t.auto_set_font_size(False)
    t.set_fontsize(8)
    ax.set_title(f"Circuit-in-the-loop training, {meta['epochs']} epochs, {meta['pulse']}, "
                 f"{meta['neuron']} neuron, preset {meta['device_preset']}", fontsize=9)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()


def accuracy_png(rows: list[dict], meta: dict) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6), sharey=True)
    for k, r in enumerate(rows):
        e = np.arange(1, len(r["train_accuracy"]) + 1)
        ls = "-" if k < 10 else "--"
        a1.plot(e, 100 * np.asarray(r["train_accuracy"]), ls, lw=1.2, label=r["row"])
        a2.plot(e, 100 * np.asarray(r["test_accuracy"]), ls, lw=1.2, label=r["row"])
    for ax, t in ((a1, "train"), (a2, "test")):
        ax.set(xlabel="epoch", title=f"{t} accuracy")
        ax.grid(True, alpha=0.3)
    a1.set_ylabel("accuracy (%)")
    a2.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Circuit-in-the-loop training ({meta['pulse']}, {meta['neuron']} neuron, "
                 f"preset {meta['device_preset']})", fontsize=10)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()
