"""Checkpoints of a closed-loop SPICE run: each shard's finished samples, kept after every
transient, so that a killed run, started again with the same command, simulates only the
samples it had not finished (and a rerun with more ``--samples`` only the new ones).

One file per shard, ``DIR/<shard>.npz``: the weights before sample 0 and after each finished
sample, the z and y read of each, the ngspice seconds spent, and a fingerprint of what the
shard simulates. The fingerprint is the SHA-256 of the shard's first netlist (the one of
samples 0..chunk-1, from the initial weights, at the run's temperature and corner: every
block value, model card path, option and input of those samples), of the configuration
except the sample count, and of the inputs of the finished samples. A checkpoint whose
fingerprint differs (another configuration, other inputs, changed code) is not used: the
shard starts from sample 0 and says so.
"""

from __future__ import annotations

import hashlib
import io
import json
import threading
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cosim.cosimulation.closed_loop.config import ClosedLoopConfig, Inputs


@dataclass
class ShardCheckpoint:
    samples: int  # finished samples 0..samples-1
    weights: np.ndarray  # (samples + 1, len(outputs), n_inputs + 1)
    z_read: np.ndarray  # (samples, len(outputs))
    y_read: np.ndarray
    ngspice_s: np.ndarray  # (samples,) ngspice seconds of each


class Checkpoints:
    """The checkpoints of one run (``config``, ``inputs``, initial weights ``w0``) in
    ``directory``; ``conditions``: text naming the temperature and corner the engine applies
    (part of the fingerprint)."""

    def __init__(self, directory: Path, config: ClosedLoopConfig, inputs: Inputs, w0: np.ndarray,
                 conditions: str = "", progress=None):
        self.directory = Path(directory)
        self.config = config
        self.inputs = inputs
        self.w0 = np.asarray(w0, float)
        self.conditions = conditions
        self.progress = progress
        self._lock = threading.Lock()
        self._fingerprints: dict[tuple[int, ...], str] = {}
        self.discarded: list[str] = []

    def path(self, outputs: tuple[int, ...]) -> Path:
        name = f"column_{outputs[0]:02d}" if self.config.shard == "column" else "network"
        return self.directory / f"{name}.npz"

    def fingerprint(self, outputs: tuple[int, ...]) -> str:
        if outputs not in self._fingerprints:
            config = {k: v for k, v in asdict(self.config).items() if k != "samples"}
            h = hashlib.sha256()
            h.update(self.first_netlist(outputs).encode())
            h.update(json.dumps(config, sort_keys=True, default=str).encode())
            h.update(self.conditions.encode())
            self._fingerprints[outputs] = h.hexdigest()
        return self._fingerprints[outputs]

    def first_netlist(self, outputs: tuple[int, ...]) -> str:
        """The shard's first transient's netlist, as the run builds it."""
        from cosim.cosimulation.closed_loop.spice import build_circuit

        circuit, analyses, _ = build_circuit(self.config, self.inputs, self.w0, outputs=outputs,
                                             window=self.config.windows(0)[0])
        return circuit + "\n".join(a.card() for a in analyses)

    def _inputs_digest(self, samples: int, outputs: tuple[int, ...]) -> str:
        x = np.ascontiguousarray(self.inputs.x_aug[:samples], dtype=float)
        Y = np.ascontiguousarray(self.inputs.targets(self.config.outputs)[:samples, list(outputs)], dtype=float)
        return hashlib.sha256(x.tobytes() + Y.tobytes()).hexdigest()

    def load(self, outputs: tuple[int, ...]) -> ShardCheckpoint | None:
        """The shard's finished samples, or None (no checkpoint, or one of another run)."""
        path = self.path(outputs)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                weights, z, y, spent = data["weights"], data["z_read"], data["y_read"], data["ngspice_s"]
        except Exception as exc:  # a torn or foreign file: start again
            return self._discard(path, f"unreadable ({type(exc).__name__})")
        k = int(meta.get("samples", -1))
        if meta.get("fingerprint") != self.fingerprint(outputs):
            return self._discard(path, "another configuration, other inputs or changed code")
        k = min(k, self.config.samples)
        if k < 0 or weights.shape[0] < k + 1 or meta.get("inputs") != self._inputs_digest(int(meta["samples"]), outputs):
            return self._discard(path, "other inputs")
        return ShardCheckpoint(samples=k, weights=weights[: k + 1], z_read=z[:k], y_read=y[:k],
                               ngspice_s=np.asarray(spent[:k], float))

    def _discard(self, path: Path, why: str) -> None:
        message = f"checkpoint {path.name} not used ({why}): that shard starts from sample 0"
        self.discarded.append(message)
        if self.progress:
            self.progress(message)
        return None

    def save(self, outputs: tuple[int, ...], weights: np.ndarray, z_read: np.ndarray, y_read: np.ndarray,
             ngspice_s: np.ndarray) -> Path:
        """Replace the shard's checkpoint by its samples 0..len(z_read)-1; ``ngspice_s``: the
        ngspice seconds of each sample (a transient's time shared equally by its samples)."""
        from cosim.output.files import atomic_write_bytes

        path = self.path(outputs)
        k = int(z_read.shape[0])
        meta = {"samples": k, "outputs": list(outputs), "fingerprint": self.fingerprint(outputs),
                "inputs": self._inputs_digest(k, outputs), "config": asdict(self.config)}
        buf = io.BytesIO()
        np.savez_compressed(buf, weights=np.asarray(weights, float), z_read=np.asarray(z_read, float),
                            y_read=np.asarray(y_read, float), ngspice_s=np.asarray(ngspice_s, float),
                            meta=np.array(json.dumps(meta, default=str)))
        with self._lock:
            self.directory.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, buf.getvalue())
        return path
