"""Simulation results and the one normalisation of ngspice vector names.

Names: node voltages ``v(node)``, branch currents ``i(source)``, the sweep
variable of a DC analysis ``sweep``, plus ``time`` / ``frequency``; all lower case.
The library says ``out``, ``v1#branch``, ``v-sweep``; raw files say ``v(out)``,
``i(v1)``, ``v(v-sweep)``: both become the names above.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_SCALES = {"time", "frequency", "sweep", "temp-sweep", "res-sweep"}
#: Vectors of a noise analysis: densities and their integrals, named without v()/i() (the library
#: and the raw file wrap the totals differently).
NOISE_VECTORS = {"onoise_spectrum", "inoise_spectrum", "onoise_total", "inoise_total"}


def normalise_name(raw: str) -> str:
    """Map a vector name from either engine to the project's naming."""
    name = raw.strip().lower()
    if name in ("v-sweep", "i-sweep", "v(v-sweep)", "i(i-sweep)", "v(i-sweep)"):
        return "sweep"
    if name in _SCALES or name in NOISE_VECTORS:
        return name
    if name.startswith(("v(", "i(")) and name[2:-1] in NOISE_VECTORS:
        return name[2:-1]
    if name.startswith(("v(", "i(")) and name.endswith(")"):
        inner = name[2:-1]
        if name[0] == "i" and inner.endswith("#branch"):
            inner = inner[: -len("#branch")]
        return f"{name[0]}({inner})"
    if name.endswith("#branch"):
        return f"i({name[: -len('#branch')]})"
    if name.startswith("@"):  # device internals, e.g. @m1[id]
        return name
    return f"v({name})"


def is_device_internal(name: str) -> bool:
    """A vector of a device's or subcircuit's insides (``v(m.xdut.m1#body)``, ``v(xdut.tail)``,
    ``@m1[id]``), not a node or source of the top-level circuit."""
    return "." in name or "#" in name or name.startswith("@")


@dataclass
class Plot:
    """One analysis' vectors (``kind``: op, dc, tran, ac)."""

    kind: str
    vectors: dict[str, np.ndarray]


@dataclass
class SimulationResult:
    """Named vectors of a run (``result['v(out)']``), every analysis' plot, and the log."""

    plots: list[Plot]
    log: str
    engine: str
    elapsed_s: float
    warnings: list[str] = field(default_factory=list)

    @property
    def vectors(self) -> dict[str, np.ndarray]:
        """Vectors of the last analysis."""
        return self.plots[-1].vectors if self.plots else {}

    def __getitem__(self, name: str) -> np.ndarray:
        vectors = self.vectors
        key = normalise_name(name)
        if key not in vectors:
            raise KeyError(f"no vector {name!r}; have: {', '.join(sorted(vectors))}")
        return vectors[key]

    def analysis(self, kind: str) -> Plot:
        """The vectors of the ``kind`` analysis (op, dc, tran, ac, noise)."""
        for p in self.plots:
            if p.kind == kind:
                return p
        raise KeyError(f"no {kind} analysis in this result; have {[p.kind for p in self.plots]}")

    def plot(self, kind: str) -> Plot:
        """The same as :meth:`analysis` (it selects; :meth:`draw` draws)."""
        return self.analysis(kind)

    def draw(self, *names: str, ax=None, kind: str | None = None):
        """Draw vectors (default: every node voltage outside subcircuits) against the analysis' axis
        (sweep, time or frequency) on ``ax`` (a new figure if None); returns the axes."""
        vectors = (self.analysis(kind) if kind else self.plots[-1]).vectors
        axis = next((n for n in ("sweep", "time", "frequency") if n in vectors), None)
        if axis is None:
            raise ValueError("this analysis has no sweep axis to draw against (an operating point?)")
        names = names or tuple(n for n in sorted(vectors) if n.startswith("v(") and not is_device_internal(n))
        if ax is None:
            from cosim.output.plotting import new_figure

            _, ax = new_figure()
        for name in names:
            key = normalise_name(name)
            if key not in vectors:
                raise KeyError(f"no vector {name!r}; have: {', '.join(sorted(vectors))}")
            ax.plot(np.real(vectors[axis]), np.real(vectors[key]), label=key)
        ax.set_xlabel(axis)
        ax.legend(fontsize=8)
        return ax


def plot_kind(plot_name: str, vectors=()) -> str:
    """Analysis kind from an ngspice plot name ('tran1', 'DC transfer characteristic', ...) and,
    for noise, its (normalised) vector names: the library calls both noise plots 'noise<N>', the
    raw file 'Noise Spectral Density Curves' and 'Integrated Noise'; the integrated one is
    ``noise_total`` in both."""
    n = plot_name.strip().lower()
    if n.startswith("integrated noise") or (n.startswith("noise") and "inoise_total" in vectors):
        return "noise_total"
    for prefix, kind in (("tran", "tran"), ("transient", "tran"), ("dc", "dc"), ("ac", "ac"),
                         ("op", "op"), ("operating point", "op"), ("noise", "noise")):
        if n.startswith(prefix):
            return kind
    return n
