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
    """Values held for ``t_sample_s`` each, with a linear edge of ``t_edge_s`` at each start;
    ``initial``: the value before sample 0 (the stream starts there and has an edge into
    sample 0 too), None: sample 0's value from t = 0. ``t_offset_s``: sample 0 starts
    then, the value before it (``initial``, else sample 0's) held from t = 0."""

    values: np.ndarray
    t_sample_s: float
    t_edge_s: float
    initial: float | None = None
    t_offset_s: float = 0.0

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
        first = self.values[0] if self.initial is None else float(self.initial)
        if self.t_offset_s > 0:
            return np.concatenate(([0.0, self.t_offset_s], times + self.t_offset_s)), np.concatenate(([first, first], vals))
        return np.concatenate(([0.0], times)), np.concatenate(([first], vals))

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


def _write_filesource_data(data_file: Path, times: np.ndarray, channels: list[np.ndarray]) -> None:
    """A filesource's data file: the corners, then one more line holding the last values at twice
    the last time. Why: ngspice's filesource marks itself at the end when the transient first
    reaches the file's last time, and keeps that mark when a rejected step takes the time back
    and the file is rewound, so it then outputs the last value at earlier times (a jump that ended
    a run with "timestep too small" near its end). The tail keeps the end of the file beyond any
    time the transient reaches (the runs stop at the last corner); it changes no value before it."""
    times = np.asarray(times, float)
    t_tail = 2.0 * times[-1] if times[-1] > 0 else 1.0
    rows = np.column_stack([times, *channels])
    np.savetxt(data_file, np.vstack([rows, np.concatenate(([t_tail], rows[-1, 1:]))]), fmt="%.12e")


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
    _write_filesource_data(data_file, times, [values])
    port = "%vd" if kind == "v" else "%id"
    meter = ""
    if kind == "v" and name[0] == "v":
        # An XSPICE output has no branch current: a 0 V source of the element's own name carries it, so
        # i(<element>) means what it means for a PWL source (the energy bookkeeping reads it).
        meter = f"{name} {spice_node(node_p)} {name}_fs 0\n"
        node_p = f"{name}_fs"
    # Like an I source "i a b": the current flows into node b (checked in tests).
    return (meter + f"a{name} {port}([{spice_node(node_p)} {spice_node(node_n)}]) {model}\n"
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


@dataclass(frozen=True)
class SampledWaveform:
    """Values on a uniform time grid ``t_k = k dt``, linearly interpolated between them (a noise
    waveform: unlike :class:`HeldStream`, nothing is held)."""

    values: np.ndarray
    dt_s: float

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=float)
        if values.ndim != 1 or len(values) < 2 or not np.all(np.isfinite(values)):
            raise ValueError("waveform values must be a 1-D array of at least 2 finite numbers")
        if not self.dt_s > 0:
            raise ValueError(f"time step {self.dt_s} must be > 0")
        object.__setattr__(self, "values", values)

    def corners(self) -> tuple[np.ndarray, np.ndarray]:
        return np.arange(len(self.values)) * self.dt_s, self.values

    def filesource_card(self, element: str, node_p: str, node_n: str, kind: str, data_file: Path) -> str:
        """The waveform as an XSPICE filesource (no breakpoints: the transient's maximum step must
        resolve ``dt_s``)."""
        return filesource_card(element, node_p, node_n, self, kind, data_file)


#: Outputs per XSPICE filesource: ngspice 39 reads each data line into a buffer of about 512
#: characters and misreads longer lines (measured: 30 columns at 12 digits gave the last output
#: the value of its neighbour; 400 columns crashed ngspice), so wide sources are split into
#: groups whose lines stay near 420 characters.
FILESOURCE_MAX_OUTPUTS = 20


def filesource_vector_card(element: str, nodes: list[str], streams: list[HeldStream], data_file: Path) -> str:
    """XSPICE filesources driving every node of ``nodes`` (each to ground, as voltages), in groups of
    :data:`FILESOURCE_MAX_OUTPUTS` (one data file ``<data_file stem>_<k>.txt`` each, columns
    ``time v1 v2 ...``); the streams share their sample time and edge."""
    if not nodes or len(nodes) != len(streams):
        raise ValueError("one stream per node, at least one")
    if len(nodes) > FILESOURCE_MAX_OUTPUTS:
        data_file = Path(data_file)
        groups = range(0, len(nodes), FILESOURCE_MAX_OUTPUTS)
        return "\n".join(filesource_vector_card(f"{element}_{k // FILESOURCE_MAX_OUTPUTS}",
                                                 nodes[k:k + FILESOURCE_MAX_OUTPUTS],
                                                 streams[k:k + FILESOURCE_MAX_OUTPUTS],
                                                 data_file.with_name(f"{data_file.stem}_{k // FILESOURCE_MAX_OUTPUTS}"
                                                                     f"{data_file.suffix}"))
                          for k in groups)
    times = streams[0].corners()[0]
    columns = [times]
    for s in streams:
        t, v = s.corners()
        if len(t) != len(times) or not np.array_equal(t, times):
            raise ValueError("the streams of one filesource must share their sample times")
        columns.append(v)
    name = spice_identifier(element, "source name")
    data_file = Path(data_file).resolve()
    path = spice_path(str(data_file), "filesource data file")
    _write_filesource_data(data_file, columns[0], columns[1:])
    ports = " ".join(f"{spice_node(n)} 0" for n in nodes)
    zeros, ones = " ".join("0" for _ in nodes), " ".join("1" for _ in nodes)
    return "\n".join([f"a{name} %vd([{ports}]) {name}_src",
                      f".model {name}_src filesource (file=\"{path}\"",
                      f"+ amploffset=[{zeros}]", f"+ amplscale=[{ones}]",
                      "+ timeoffset=0 timescale=1 timerelative=false amplstep=false)"])
