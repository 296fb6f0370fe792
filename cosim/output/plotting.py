"""Figure helpers (matplotlib, Agg backend): one style, atomic PNG writes."""

from __future__ import annotations

import io
import os
from contextlib import contextmanager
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


def _x_value(x):
    """A curve's x as a number, or as text on a categorical axis (a sweep over corner names)."""
    return str(x) if isinstance(x, str) else float(x)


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
            rows += [{**where, "series": name, "x": _x_value(x), "y": float(y)} for x, y in zip(xs, ys)]
    return rows


def save_figure(fig, path: Path, dpi: int = 120, curves_csv: bool = False) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically and close it; with ``curves_csv`` also the data of
    every curve in it, beside it (same name, ``.csv``: :func:`figure_curves`). Inside
    :func:`figures_in_background` the drawing runs in a worker process and the files exist when it ends."""
    if _owned_background() is not None:
        return _background.submit(fig, Path(path), dpi, curves_csv)
    return _draw(fig, Path(path), dpi, curves_csv)


def _draw(fig, path: Path, dpi: int, curves_csv: bool) -> Path:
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
        atomic_write_text(path.with_suffix(".csv"), buf.getvalue())
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _draw_pickled(payload: bytes, path: str, dpi: int, curves_csv: bool) -> str:
    import pickle

    return str(_draw(pickle.loads(payload), Path(path), dpi, curves_csv))


#: Environment variable: worker processes that draw the figures inside figures_in_background (0: draw them where
#: they are made, as outside it).
FIGURE_WORKERS_ENV = "DWCOSIM_FIGURE_WORKERS"


def figure_workers() -> int:
    """``$DWCOSIM_FIGURE_WORKERS`` (a whole number from 0 to 8), else 1 on a machine with two or more cores, else 0;
    InputError naming the variable for any other value."""
    from circuits.errors import InputError

    env = os.environ.get(FIGURE_WORKERS_ENV, "").strip()
    if not env:
        return 1 if (os.cpu_count() or 1) >= 2 else 0
    if not env.isdigit() or int(env) > 8:
        raise InputError(f"must be a whole number from 0 to 8 (0: draw figures in place), got {env!r}",
                         FIGURE_WORKERS_ENV)
    return int(env)


class _BackgroundFigures:
    """A process pool that draws pickled figures; a figure that does not pickle is drawn here instead."""

    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the caller may hold engine worker processes and their pipes
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        self.futures = []
        self.pid = os.getpid()

    def submit(self, fig, path: Path, dpi: int, curves_csv: bool) -> Path:
        import pickle

        try:
            payload = pickle.dumps(fig)
        except (pickle.PicklingError, TypeError, AttributeError):
            return _draw(fig, path, dpi, curves_csv)
        self.futures.append(self.pool.submit(_draw_pickled, payload, str(path), dpi, curves_csv))
        return path

    def wait(self) -> None:
        """Every figure submitted so far is written (its error, if any, raised)."""
        for future in self.futures:
            future.result()

    def finish(self, cancel: bool) -> None:
        """Wait for every figure (or, with ``cancel``, for those already drawing), then raise the first error."""
        self.pool.shutdown(wait=True, cancel_futures=cancel)
        if not cancel:
            self.wait()


_background: _BackgroundFigures | None = None


def _owned_background() -> _BackgroundFigures | None:
    """The pool figures go to, if this process owns one (a process forked from its owner draws in place)."""
    return _background if _background is not None and _background.pid == os.getpid() else None


def figures_written() -> None:
    """Return once every figure given to :func:`save_figure` so far is on disk (at once outside
    :func:`figures_in_background`); what reads the PNGs back (the HTML report) calls it first."""
    if _owned_background() is not None:
        _background.wait()


@contextmanager
def figures_in_background(workers: int | None = None):
    """Draw the figures :func:`save_figure` is given here in ``workers`` other processes (default
    ``$DWCOSIM_FIGURE_WORKERS``, else 1 on a machine with two or more cores, else 0: drawn in place), so that
    drawing overlaps the simulations a command waits for; every file is written when the block ends, and a
    figure that failed raises its error there."""
    global _background
    if workers is None:
        workers = figure_workers()
    if workers <= 0 or _background is not None:  # nested: the outer block draws them
        yield
        return
    _background = _BackgroundFigures(workers)
    ok = False
    try:
        yield
        ok = True
    finally:
        writer, _background = _background, None
        writer.finish(cancel=not ok)
