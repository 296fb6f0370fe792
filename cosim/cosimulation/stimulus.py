"""Sample streams as SPICE sources: one value per sample period, held for the sample.

Short streams become PWL sources (every corner is a breakpoint: exact edges, but
about 1.1 s per 10k points); long streams go through the XSPICE ``filesource``
code model (22 ms for 100k points, no breakpoints: the caller sets the
transient's maximum step). Every number is formatted by ``spice_number`` and
every name and path is checked before it reaches a card.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from circuits.params import spice_identifier, spice_node, spice_number, spice_path

#: Streams longer than this many samples use the filesource instead of PWL.
PWL_MAX_SAMPLES = 1000


@dataclass(frozen=True)
class HeldStream:
    """Values held for ``t_sample_s`` each, with a linear edge of ``t_edge_s`` at each start."""

    values: np.ndarray
    t_sample_s: float
    t_edge_s: float

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=float)
        if values.ndim != 1 or len(values) == 0 or not np.all(np.isfinite(values)):
            raise ValueError("stream values must be a non-empty 1-D array of finite numbers")
        if not (0 < self.t_edge_s < self.t_sample_s):
            raise ValueError(f"edge time {self.t_edge_s} must be in (0, t_sample {self.t_sample_s})")
        object.__setattr__(self, "values", values)

    @property
    def duration_s(self) -> float:
        return len(self.values) * self.t_sample_s

    def corners(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, values) of the piecewise-linear waveform: the value of sample k
        from k*T + t_edge to (k+1)*T, a linear edge from the previous value before."""
        n, T, e = len(self.values), self.t_sample_s, self.t_edge_s
        starts = np.arange(n) * T
        times = np.empty(2 * n)
        vals = np.empty(2 * n)
        times[0::2] = starts + e
        times[1::2] = starts + T
        vals[0::2] = self.values
        vals[1::2] = self.values
        return np.concatenate(([0.0], times)), np.concatenate(([self.values[0]], vals))

    def sample_times(self, fraction: float) -> np.ndarray:
        """Times at ``fraction`` (0..1] of each sample period (e.g. 0.9 = 90 % into it)."""
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"sample fraction must be in (0, 1], got {fraction}")
        return (np.arange(len(self.values)) + fraction) * self.t_sample_s


def pwl_card(element: str, node_p: str, node_n: str, stream: HeldStream, kind: str) -> str:
    """A ``V``/``I`` PWL source; for ``I`` the current flows into ``node_n``."""
    if kind not in ("v", "i"):
        raise ValueError("kind must be 'v' or 'i'")
    name = spice_identifier(element, "source name")
    if not name.startswith(kind):
        raise ValueError(f"a {kind.upper()} source name must start with {kind!r}: {name}")
    times, values = stream.corners()
    pairs = [f"{spice_number(t)} {spice_number(v)}" for t, v in zip(times, values)]
    lines = [f"{name} {spice_node(node_p)} {spice_node(node_n)} pwl("]
    for k in range(0, len(pairs), 8):
        lines.append("+ " + " ".join(pairs[k:k + 8]))
    lines.append("+ )")
    return "\n".join(lines)


def filesource_card(element: str, node_p: str, node_n: str, stream: HeldStream, kind: str,
                    data_file: Path) -> str:
    """An XSPICE filesource driving ``node_n`` from ``node_p`` (``kind`` 'v' or 'i');
    writes the waveform corners to ``data_file`` (absolute path written in the card)."""
    if kind not in ("v", "i"):
        raise ValueError("kind must be 'v' or 'i'")
    name = spice_identifier(element, "source name")
    model = f"{name}_src"
    times, values = stream.corners()
    data_file = Path(data_file).resolve()
    path = spice_path(str(data_file), "filesource data file")
    np.savetxt(data_file, np.column_stack([times, values]), fmt="%.12e")
    port = "%vd" if kind == "v" else "%id"
    # Like an I source "i a b": the current flows into node b (checked in tests).
    return (f"a{name} {port}([{spice_node(node_p)} {spice_node(node_n)}]) {model}\n"
            f".model {model} filesource (file=\"{path}\" amploffset=[0] amplscale=[1] "
            f"timeoffset=0 timescale=1 timerelative=false amplstep=false)")


def source_card(element: str, node_p: str, node_n: str, stream: HeldStream, kind: str,
                data_dir: Path | None = None) -> str:
    """PWL for short streams, filesource (data under ``data_dir``) for long ones."""
    if len(stream.values) <= PWL_MAX_SAMPLES:
        return pwl_card(element, node_p, node_n, stream, kind)
    if data_dir is None:
        raise ValueError(f"streams over {PWL_MAX_SAMPLES} samples need a data_dir for the filesource")
    return filesource_card(element, node_p, node_n, stream, kind, Path(data_dir) / f"{element}.txt")
