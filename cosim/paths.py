"""Locations of cosim's data: the per-user cache, the checkout and the golden stream.

The model cards are found by :mod:`circuits.model_cards`.
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def repo_root() -> Path | None:
    """Top of the source checkout, or None when running from an installed wheel."""
    root = _PACKAGE_DIR.parent
    return root if (root / "pyproject.toml").is_file() and (root / "models").is_dir() else None


def cache_dir() -> Path:
    """Per-user cache directory (``$DWCOSIM_CACHE``, else ``$XDG_CACHE_HOME/dwcosim``)."""
    env = os.environ.get("DWCOSIM_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "dwcosim"


#: The committed designer's table (``dwcosim chip-table``; docs/hardware_loop.md), under docs/ in a checkout.
CHIP_TABLE = ("docs", "results", "chip_table", "designer_table.json")


def committed_path(*parts: str) -> Path | None:
    """A committed result file under the checkout (``parts`` from its top), or None: not committed, or an
    installed wheel, which has none."""
    root = repo_root()
    path = root.joinpath(*parts) if root else None
    return path if path is not None and path.is_file() else None


def chip_table_path() -> Path | None:
    """The committed chip table in this checkout, or None (an installed wheel has none)."""
    return committed_path(*CHIP_TABLE)


#: The committed read-noise tables (``dwcosim read-noise-table --neuron KIND``; docs/hardware_loop.md), one
#: directory per neuron kind under this, in a checkout.
READ_NOISE_TABLES = ("docs", "results", "read_noise_table")


def read_noise_table_path(neuron: str) -> Path | None:
    """The committed read-noise table of a neuron kind in this checkout, or None."""
    return committed_path(*READ_NOISE_TABLES, neuron, "read_noise_table.json")


#: The committed 100-sample Monte-Carlo sweeps of the two feedbacks (``dwcosim sweep --block B --mc 100``;
#: docs/blocks/opfree_feedback.md), one directory per block under this, in a checkout.
FEEDBACK_MC = ("docs", "results", "feedback_mc")


#: The committed Monte-Carlo variants of a feedback, each in ``<block>`` + suffix: nominal trims; each instance
#: calibrated first (``--set tb_calibrate=1``) with ideal trims; the same with 12-bit trim DACs; with steering input
#: cells (input_stage 1), gated by look-ahead or not (standby_gate), at the default mirror or the wide one
#: (w_st_p 4 um, 8 uA standby: cosim.circuit_training.standby_gating.WIDE_MIRROR).
FEEDBACK_MC_VARIANTS = {"nominal": "", "calibrated": "_calibrated", "calibrated_12bit": "_calibrated_12bit",
                        "steering_calibrated": "_steering_calibrated",
                        "steering_gated_calibrated": "_steering_gated_calibrated",
                        "steering_wide_calibrated": "_steering_wide_calibrated",
                        "steering_wide_gated_calibrated": "_steering_wide_gated_calibrated",
                        "steering_complementary_gated_calibrated": "_steering_complementary_gated_calibrated",
                        "steering_complementary_gated_calibrated_12bit":
                            "_steering_complementary_gated_calibrated_12bit",
                        "steering_complementary_lean_gated_calibrated":
                            "_steering_complementary_lean_gated_calibrated",
                        "steering_complementary_fast_gated_calibrated":
                            "_steering_complementary_fast_gated_calibrated",
                        "steering_complementary_fast_replica_gated_calibrated":
                            "_steering_complementary_fast_replica_gated_calibrated",
                        "steering_complementary_levered_replica_gated_calibrated":
                            "_steering_complementary_levered_replica_gated_calibrated",
                        "steering_complementary_levered_yield_replica_gated_calibrated":
                            "_steering_complementary_levered_yield_replica_gated_calibrated",
                        "steering_complementary_preamp_replica_gated_calibrated":
                            "_steering_complementary_preamp_replica_gated_calibrated",
                        "steering_complementary_preamp_mirrors_replica_gated_calibrated":
                            "_steering_complementary_preamp_mirrors_replica_gated_calibrated",
                        "steering_complementary_levered_yield_wire1ff_replica_gated_calibrated":
                            "_steering_complementary_levered_yield_wire1ff_replica_gated_calibrated",
                        # the 1 fF point with its swing held near the yield-tested k_steer (by hand; trim_yield's
                        # docs): at 0, 10 and 27 C, TT
                        "swing_hold_0C": "_swing_hold_0C", "swing_hold_10C": "_swing_hold_10C",
                        "swing_hold_27C": "_swing_hold_27C"}


def feedback_mc_path(block: str, variant: str = "nominal") -> Path | None:
    """The committed Monte-Carlo summary of a feedback block in this checkout (mc_summary.json: the sweep's
    results.json without its points, beside its results.csv), or None; ``variant``: a FEEDBACK_MC_VARIANTS key."""
    return committed_path(*FEEDBACK_MC, block + FEEDBACK_MC_VARIANTS[variant], "mc_summary.json")


#: The committed energy-levers study of opfree_feedback (``python -m cosim.circuit_training.energy_levers``;
#: docs/blocks/opfree_feedback.md), under this in a checkout.
ENERGY_LEVERS = ("docs", "results", "energy_levers", "energy_levers.json")


def read_floor_path() -> Path | None:
    """The committed read-floor table (cosim.circuit_training.read_floor) in this checkout, or None."""
    return committed_path("docs", "results", "read_floor", "read_floor.json")


def row_switches_path() -> Path | None:
    """The committed row-switch study (cosim.circuit_training.row_switches) in this checkout, or None."""
    return committed_path("docs", "results", "row_switches", "row_switches.json")


def front_end_floor_path() -> Path | None:
    """The committed front-end floor (cosim.circuit_training.front_end_floor) in this checkout, or None."""
    return committed_path("docs", "results", "front_end_floor", "front_end_floor.json")


def node_budget_path() -> Path | None:
    """The committed node energy budget (cosim.circuit_training.node_budget) in this checkout, or None."""
    return committed_path("docs", "results", "node_budget", "node_budget.json")


def gated_read_noise_table_path(neuron: str) -> Path | None:
    """The committed row-gated read-noise table of a neuron kind in this checkout, or None."""
    return committed_path(*READ_NOISE_TABLES, f"{neuron}_row_gating", "read_noise_table.json")


def energy_levers_path() -> Path | None:
    """The committed energy-levers table in this checkout, or None."""
    return committed_path(*ENERGY_LEVERS)


#: The committed steering-cells study of opfree_feedback (``python -m cosim.circuit_training.steering_feedback``).
STEERING_FEEDBACK = ("docs", "results", "steering_feedback", "steering_feedback.json")


def steering_feedback_path() -> Path | None:
    """The committed steering-cells study in this checkout, or None."""
    return committed_path(*STEERING_FEEDBACK)


#: The committed look-ahead gating study of the steering cells (``python -m cosim.circuit_training.standby_gating``).
STANDBY_GATING = ("docs", "results", "standby_gating", "standby_gating.json")


def standby_gating_path() -> Path | None:
    """The committed standby-gating study in this checkout, or None."""
    return committed_path(*STANDBY_GATING)


#: The committed complementary-tails study (cosim.circuit_training.complementary_tails), under this in a checkout.
COMPLEMENTARY_TAILS = ("docs", "results", "complementary_tails", "complementary_tails.json")


def complementary_tails_path() -> Path | None:
    """The committed complementary-tails study in this checkout, or None."""
    return committed_path(*COMPLEMENTARY_TAILS)


#: The committed golden stream (node 1, epoch 1, iterations 0:50; see cosim.training.streams).
GOLDEN_NAME = "stream_node1_epoch1_0-50.json"


def input_nrmse_path() -> Path | None:
    """The committed input-NRMSE study (``python -m cosim.circuit_training.input_nrmse``: what the steering input
    writes need at 1 ns on the realistic read path) in this checkout, or None."""
    return committed_path("docs", "results", "input_nrmse", "input_nrmse.json")


def path_budget_path() -> Path | None:
    """The committed path budget (``python -m cosim.circuit_training.path_budget``: stage budgets of the input-NRMSE
    study's points) in this checkout, or None."""
    return committed_path("docs", "results", "path_budget", "path_budget.json")


def label_calibration_path() -> Path | None:
    """The committed label-calibration study (``python -m cosim.circuit_training.label_calibration``: what the 1 ns
    steering point loses off 27 C, why, and the calibrations at saturation that give it back) in this checkout, or
    None."""
    return committed_path("docs", "results", "label_calibration", "label_calibration.json")


def conditions_learning_path() -> Path | None:
    """The committed conditions study (``python -m cosim.circuit_training.conditions_learning``: how the 1 ns steering
    point learns off 27 C, TT) in this checkout, or None."""
    return committed_path("docs", "results", "conditions_learning", "conditions_learning.json")


def golden_path() -> Path:
    """Where the golden stream lives: ``tests/golden`` in a checkout, else ``cosim/_golden``."""
    root = repo_root()
    candidates = ([root / "tests" / "golden" / GOLDEN_NAME] if root else []) + \
                 [_PACKAGE_DIR / "_golden" / GOLDEN_NAME]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return candidates[0]


def git_commit() -> str | None:
    """The checkout's commit (``git rev-parse HEAD``; ``+dirty`` when files differ from it), or None
    outside a git checkout or without git."""
    import subprocess

    root = repo_root()
    if root is None or not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def node_levers_path() -> Path | None:
    """The committed node-levers study (``python -m cosim.circuit_training.node_levers``: where the 1 ns point's node
    spends, and the sizing levers that cut it) in this checkout, or None."""
    return committed_path("docs", "results", "node_levers", "node_levers.json")


def learning_read_path() -> Path | None:
    """The committed learning-read study (``python -m cosim.circuit_training.learning_read``: learn through a cheap
    read, classify through a quiet one) in this checkout, or None."""
    return committed_path("docs", "results", "learning_read", "learning_read.json")


def wire_neuron_path() -> Path | None:
    """The committed wire-and-neuron study (``python -m cosim.circuit_training.wire_neuron``: the dw line's wire at
    1 ns behind a faster neuron) in this checkout, or None."""
    return committed_path("docs", "results", "wire_neuron", "wire_neuron.json")


def condition_trims_path() -> Path | None:
    """The committed condition-trims study (``python -m cosim.circuit_training.condition_trims``: the 1 fF point at
    every condition, and the trims that win back what heat and slow corners take) in this checkout, or None."""
    return committed_path("docs", "results", "condition_trims", "condition_trims.json")


def trim_yield_path() -> Path | None:
    """The committed trim-yield study (``python -m cosim.circuit_training.trim_yield``: the calibrated Monte-Carlo of
    each point the condition trims serve, at its condition) in this checkout, or None."""
    return committed_path("docs", "results", "trim_yield", "trim_yield.json")


def swing_hold_path() -> Path | None:
    """The committed swing-hold study (``python -m cosim.circuit_training.swing_hold``: the dw cell's loads trimmed at
    each condition to hold k_steer within the yield-tested bound) in this checkout, or None."""
    return committed_path("docs", "results", "swing_hold", "swing_hold.json")


def hold_learning_path() -> Path | None:
    """The committed hold-learning study (``python -m cosim.circuit_training.hold_learning``: the swing holds trained
    over ten seeds, and the tables that lower the fast-NMOS corners' learning) in this checkout, or None."""
    return committed_path("docs", "results", "hold_learning", "hold_learning.json")


def stretch_path() -> Path | None:
    """The committed stretch study (``python -m cosim.circuit_training.stretch``: the yield point at 0.5 ns per sample,
    stage by stage) in this checkout, or None."""
    return committed_path("docs", "results", "stretch", "stretch.json")


def preamp_gain_path() -> Path | None:
    """The committed pre-amplifier-gain study (``python -m cosim.circuit_training.preamp_gain``: smaller cell tails,
    and the dw line's wire) in this checkout, or None."""
    return committed_path("docs", "results", "preamp_gain", "preamp_gain.json")
