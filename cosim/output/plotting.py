"""Figure helpers (matplotlib, Agg backend): one style, atomic PNG writes."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from cosim.output.files import atomic_write_bytes


def new_figure(rows: int = 1, cols: int = 1, height_ratios=None, sharex: bool = False,
               size=(7.0, 5.0)):
    kw = {"gridspec_kw": {"height_ratios": height_ratios}} if height_ratios else {}
    # A bare Figure (no pyplot): nothing to register or close, and a little faster to draw.
    fig = Figure(figsize=size)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=True, **kw)
    for ax in (axes.flat if hasattr(axes, "flat") else [axes]):
        ax.grid(True, alpha=0.3)
    return fig, axes


#: Units an axis shows with engineering prefixes (100 nm, 2.5 uA); others keep plain numbers.
SI_UNITS = frozenset({"m", "V", "A", "s", "Hz", "W", "J", "F", "S", "ohm", "Ohm", "C"})


def axis_label(name: str, unit: str | None, axis) -> str:
    """Give ``axis`` (ax.xaxis / ax.yaxis) engineering-prefix ticks when ``unit`` is an SI unit
    (the ticks then carry the unit: '100 nm', '2.5 uA') and return the label to set: the name alone,
    or ``name [unit]`` for other units ('%', '/V')."""
    if unit in SI_UNITS:
        from matplotlib.ticker import EngFormatter

        axis.set_major_formatter(EngFormatter(unit="\u03a9" if unit.lower() == "ohm" else unit))
        return name
    return f"{name} [{unit}]" if unit else name


def figure_curves(fig) -> list[dict]:
    """Every curve drawn in ``fig`` as rows (panel, its title and axis labels, series, x, y): the
    data behind the picture, for a CSV a person can open. Lines, markers (scatter) and bars."""
    rows = []
    for panel, ax in enumerate(fig.axes, start=1):
        where = {"panel": panel, "panel_title": ax.get_title(), "x_label": ax.get_xlabel(), "y_label": ax.get_ylabel()}
        series = []
        for k, line in enumerate(ax.get_lines(), start=1):
            series.append((line.get_label(), k, line.get_xdata(), line.get_ydata()))
        for k, collection in enumerate(ax.collections, start=1):
            offsets = collection.get_offsets()
            if len(offsets):
                series.append((collection.get_label(), k, offsets[:, 0], offsets[:, 1]))
        for k, container in enumerate(ax.containers, start=1):  # bar charts
            bars = [b for b in container if hasattr(b, "get_height")]
            if bars:
                series.append((container.get_label(), k, [b.get_x() + b.get_width() / 2 for b in bars],
                               [b.get_height() for b in bars]))
        for label, k, xs, ys in series:
            name = label if label and not str(label).startswith("_") else f"series {k}"
            rows += [{**where, "series": name, "x": float(x), "y": float(y)} for x, y in zip(xs, ys)]
    return rows


def save_figure(fig, path: Path, dpi: int = 120, curves_csv: bool = False) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically and close it; with ``curves_csv`` also the data of
    every curve in it, beside it (same name, ``.csv``: :func:`figure_curves`)."""
    fig.tight_layout()
    if curves_csv:
        import csv

        from cosim.output.files import atomic_write_text

        rows = figure_curves(fig)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=["panel", "panel_title", "x_label", "y_label", "series", "x", "y"],
                                lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(Path(path).with_suffix(".csv"), buf.getvalue())
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(Path(path), buf.getvalue())
    return Path(path)
