"""Figure helpers (matplotlib, Agg backend): one style, atomic PNG writes."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cosim.output.files import atomic_write_bytes


def new_figure(rows: int = 1, cols: int = 1, height_ratios=None, sharex: bool = False,
               size=(7.0, 5.0)):
    kw = {"gridspec_kw": {"height_ratios": height_ratios}} if height_ratios else {}
    fig, axes = plt.subplots(rows, cols, figsize=size, sharex=sharex, **kw)
    for ax in (axes.flat if hasattr(axes, "flat") else [axes]):
        ax.grid(True, alpha=0.3)
    return fig, axes


def save_figure(fig, path: Path, dpi: int = 120) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically and close it."""
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())
    return Path(path)
