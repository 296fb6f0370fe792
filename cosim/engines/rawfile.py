"""Reader of ngspice binary raw files (``ngspice -b -r FILE``) into numpy arrays."""

from __future__ import annotations

import numpy as np

from circuits.errors import SimulationError
from cosim.engines.result import Plot, normalise_name, plot_kind


class RawFileError(SimulationError):
    """The raw file is malformed or truncated."""


def read_raw(data: bytes) -> list[Plot]:
    """All plots of a binary raw file, in file order, with normalised vector names."""
    plots: list[Plot] = []
    pos = 0
    while pos < len(data):
        header: dict[str, str] = {}
        names: list[str] = []
        while True:
            end = data.find(b"\n", pos)
            if end < 0:
                raise RawFileError("raw file ends inside a header")
            line = data[pos:end].decode("latin-1")
            pos = end + 1
            if line.startswith("Variables:"):
                n_vars = int(header["no. variables"])
                for _ in range(n_vars):
                    end = data.find(b"\n", pos)
                    fields = data[pos:end].decode("latin-1").split()
                    pos = end + 1
                    if len(fields) < 3:
                        raise RawFileError(f"bad variable line {fields!r}")
                    names.append(fields[1])
                continue
            if line.startswith("Binary:"):
                break
            if line.startswith("Values:"):
                raise RawFileError("ASCII raw files are not supported; use the binary format")
            key, sep, value = line.partition(":")
            if sep:
                header[key.strip().lower()] = value.strip()
        n_vars = int(header["no. variables"])
        n_points = int(header["no. points"])
        complex_data = "complex" in header.get("flags", "").lower()
        width = 2 if complex_data else 1
        n_bytes = 8 * width * n_vars * n_points
        if pos + n_bytes > len(data):
            raise RawFileError(
                f"raw file truncated: plot {header.get('plotname')!r} needs {n_bytes} bytes, "
                f"{len(data) - pos} left"
            )
        block = np.frombuffer(data, dtype="<f8", count=width * n_vars * n_points, offset=pos)
        pos += n_bytes
        block = block.reshape(n_points, n_vars, width)
        values = block[..., 0] + 1j * block[..., 1] if complex_data else block[..., 0]
        vectors = {normalise_name(n): np.array(values[:, k]) for k, n in enumerate(names)}
        if complex_data and "frequency" in vectors:
            vectors["frequency"] = vectors["frequency"].real
        plots.append(Plot(kind=plot_kind(header.get("plotname", ""), vectors), vectors=vectors))
        while pos < len(data) and data[pos:pos + 1] in (b"\n", b"\r"):
            pos += 1
    return plots
