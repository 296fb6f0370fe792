"""The numbers of a training run: accuracies, eq. 8 gain, write energies, and the paper's.

:func:`train_summary` gives the ``train`` JSON (keys fixed by the CLI contract) and the
full energy summary of a :class:`cosim.training.reference.TrainResult`;
:data:`PAPER_NUMBERS` holds what the paper reports, for the comparison tables.
"""

from __future__ import annotations

import numpy as np

from circuits.device import PAPER, PULSE_WIDTHS_S, DeviceConstants
from circuits.hardware import HardwareModel

#: The paper's reported numbers (section III-IV, Figs 6 and 8).
PAPER_NUMBERS = {
    "train_accuracy": 0.92,
    "test_accuracy": 0.72,
    "energy_total_J": {"0.5ns": 2.33e-14, "5ns": 1.9e-16},
    "energy_per_synapse_J": {"0.5ns": 3e-18, "5ns": 2.4e-20},
    "gain_eq8": 42000.0,
}


def train_summary(result, device=PAPER) -> tuple[dict, dict]:
    """(the ``train`` JSON with the keys fixed by the issue, the full energy summary)."""
    hw = HardwareModel(result.w_max, device, result.config.lam)
    energy = energy_summary(hw, result.sumsq_dw_per_epoch, result.sumsq_dw_per_synapse)
    return run_summary(result, device, energy["per_epoch"], energy["total"], energy["per_synapse_mean"]), energy


def energy_summary(model: HardwareModel, sumsq_per_epoch, sumsq_per_synapse=None) -> dict:
    """Write energy of a run for both pulse widths (J).

    Returns {"per_epoch": {pulse: array}, "total": {pulse: float},
    "per_synapse_mean": {pulse: float}, "per_synapse": {pulse: array (10, 785)} or None}.
    The per-synapse mean is the total divided by the number of synapses (7850),
    the figure the paper quotes.
    """
    out: dict = {"per_epoch": {}, "total": {}, "per_synapse_mean": {}, "per_synapse": None}
    n_syn = None if sumsq_per_synapse is None else int(np.asarray(sumsq_per_synapse).size)
    n_syn = n_syn or 7850
    if sumsq_per_synapse is not None:
        out["per_synapse"] = {}
    for pulse in PULSE_WIDTHS_S:
        per_epoch = model.energy_from_sumsq_dw_J(np.asarray(sumsq_per_epoch, float), pulse)
        total = float(per_epoch.sum())
        out["per_epoch"][pulse] = per_epoch
        out["total"][pulse] = total
        out["per_synapse_mean"][pulse] = total / n_syn
        if sumsq_per_synapse is not None:
            out["per_synapse"][pulse] = model.energy_from_sumsq_dw_J(sumsq_per_synapse, pulse)
    return out


def run_summary(result, device: DeviceConstants, energy_per_epoch_J, energy_total_J, energy_per_synapse_J) -> dict:
    """The ``train`` JSON (keys fixed by the CLI contract) of a training run ``result``
    (``train_accuracy``, ``test_accuracy``, ``w_max``, ``config.lam``, ``n_train``,
    ``n_test``) with its energies per pulse key."""
    model = HardwareModel(result.w_max, device, result.config.lam)
    return {
        "train_accuracy": [float(a) for a in result.train_accuracy],
        "test_accuracy": [float(a) for a in result.test_accuracy],
        "w_max": result.w_max,
        "C_max_S": device.C_max_S,
        "C_min_S": device.C_min_S,
        "gain_eq8": model.gain_eq8,
        "energy_per_epoch_J": {p: np.asarray(energy_per_epoch_J[p]).tolist() for p in PULSE_WIDTHS_S},
        "energy_total_J": {p: float(energy_total_J[p]) for p in PULSE_WIDTHS_S},
        "energy_per_synapse_J": {p: float(energy_per_synapse_J[p]) for p in PULSE_WIDTHS_S},
        "n_train": result.n_train,
        "n_test": result.n_test,
    }


def comparison_rows(summary: dict) -> list[list[str]]:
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
    rows = comparison_rows(summary)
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
