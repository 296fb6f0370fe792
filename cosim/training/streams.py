"""Analytic signal streams for the co-simulation, and the committed golden stream.

A stream is, for one output node, one epoch and a range of iterations, the analytic
I_read (eq. 7), V_read (eq. 8), y, Y, dw_n0 and the write currents (eq. 14) of the
bias synapse and of chosen input synapses, one sample per write pulse (time base
iteration * t_pulse for each pulse width). w_max comes from the full training run.

Numbering follows the paper: nodes 1..10 (node 1 = digit 0), epochs from 1,
iterations from 0 within the epoch (half-open ranges A:B), input synapses 1..784
(m = 0 is the bias).

The golden stream (node 1, epoch 1, iterations 0:50 of the paper setup, w_max of
the 200-epoch run) is ``tests/golden/stream_node1_epoch1_0-50.json``; regenerate with

    python -m cosim.training.streams --golden [--mnist DIR]

The co-simulation uses it (:func:`load_golden`) when no MNIST is available.
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from circuits.device import PAPER, PULSE_WIDTHS_S, W_MAX_GOLDEN, DeviceConstants
from circuits.errors import InputError
from circuits.validate import check_int
from circuits.hardware import HardwareModel
from cosim.paths import GOLDEN_NAME, golden_path, repo_root
from cosim.training.reference import N_OUT, TrainConfig, TrainResult, train

GOLDEN_SPEC = {"node": 1, "epoch": 1, "start": 0, "stop": 50}
#: The paper setup the golden stream is made from (also the CLI defaults).
PAPER_SETUP = {"per_digit": 500, "n_test": None, "pixel_scale": 255.0}



def parse_iterations(text: str) -> tuple[int, int]:
    """"A:B" -> (A, B), a half-open range of iterations within an epoch."""
    try:
        a, b = (int(part) for part in str(text).split(":"))
    except ValueError:
        raise InputError(f"must look like A:B (integers, 0 <= A < B), got {text!r}", "iterations") \
            from None
    if not 0 <= a < b:
        raise InputError(f"A:B needs 0 <= A < B, got {text!r}", "iterations")
    return a, b


def check_node(node: int) -> int:
    return check_int("node", node, 1, N_OUT)  # node 1 is digit 0


def check_inputs(inputs: Sequence[int], n_pixels: int) -> tuple[int, ...]:
    """Input synapses m in 1..n_pixels (m = 0, the bias, is always included)."""
    return tuple(check_int("inputs", m, 1, n_pixels) for m in inputs)


def extract(result: TrainResult, x_train: np.ndarray, *, node: int, epoch: int, start: int,
            stop: int, inputs: Sequence[int] = (), device: DeviceConstants = PAPER) -> dict:
    """The streams of ``node`` for iterations [start, stop) of a recorded ``epoch``."""
    check_node(node)
    if epoch not in result.records:
        raise InputError(f"epoch {epoch} was not recorded in this training run", "epoch")
    rec = result.records[epoch]
    n_iter = rec.order.shape[0]
    if not 0 <= start < stop <= n_iter:
        raise InputError(f"must lie within 0:{n_iter} (samples per epoch), got {start}:{stop}", "iterations")
    check_inputs(inputs, x_train.shape[1])
    n = node - 1
    hw = HardwareModel(result.w_max, device, result.config.lam)
    sl = slice(start, stop)
    z = rec.z[sl, n]
    dw0 = rec.dw0[sl, n]
    I_read = hw.read_current_A(z)
    iteration = np.arange(start, stop)
    out = {
        "node": node,
        "digit": n,
        "epoch": epoch,
        "w_max": result.w_max,
        "t_pulse_s": dict(PULSE_WIDTHS_S),
        "iteration": iteration,
        "time_s": {p: iteration * t for p, t in PULSE_WIDTHS_S.items()},
        "sample_index": rec.order[sl],
        "label": rec.labels[sl],
        "z": z,
        "I_read_A": I_read,
        "V_read_V": hw.v_read_V(I_read),
        "y": rec.y[sl, n],
        "Y": rec.Y[sl, n],
        "dw_bias": dw0,
        "i_write_bias_A": {p: hw.i_write_A(dw0, p) for p in PULSE_WIDTHS_S},
        "gain_eq8": hw.gain_eq8,
        "conductance_scale_S": hw.scale_S,
    }
    out.update(read_path_data(rec, x_train, n, start, stop))
    if inputs:
        samples = rec.order[sl]
        xs = {int(m): np.asarray(x_train[samples, int(m) - 1], float) for m in inputs}
        out["inputs"] = [int(m) for m in inputs]
        out["x_input"] = {str(m): x for m, x in xs.items()}
        out["dw_input"] = {str(m): dw0 * x for m, x in xs.items()}
        out["i_write_input_A"] = {p: {str(m): hw.i_write_A(dw0 * x, p) for m, x in xs.items()}
                                  for p in PULSE_WIDTHS_S}
    return out


#: Samples converted at a time by :func:`read_path_data` (bounds its memory to a few MB).
ROWS_PER_BLOCK = 512


def read_path_data(rec, x_train: np.ndarray, n: int, start: int, stop: int) -> dict:
    """What a read-path model needs beyond I_read: the inputs of every sample (``x_pixels``, the
    pixel values, with ``pixel_scale``: x = x_pixels / pixel_scale), node n's 785 weights before the
    window's first sample (``w_start``; the weights of sample k follow from the updates,
    W(k+1) = W(k) + dw_bias(k) [1, x(k)], eq. 12) and their sum at every sample (``sum_w``).

    Only for pixel data (x = pixels / 255); the weights come from the epoch's recorded start."""
    if rec.w_start is None:
        raise InputError(f"epoch {rec.epoch} was recorded without its starting weights", "epoch")
    scale = PAPER_SETUP["pixel_scale"]
    x_train = np.asarray(x_train)
    dw0 = rec.dw0[:stop, n]
    pixels = np.empty((stop, x_train.shape[1]), np.uint8)  # the samples in iteration order
    w_inputs = np.zeros(x_train.shape[1])  # sum over the samples before start of dw0 x
    for a in range(0, stop, ROWS_PER_BLOCK):  # in blocks: no (stop, 784) float copies of the data
        b = min(stop, a + ROWS_PER_BLOCK)
        x = x_train[rec.order[a:b]]
        block = np.rint(x * scale)
        if block.min() < 0 or block.max() > 255 or not np.allclose(block / scale, x, rtol=0, atol=1e-12):
            return {}  # not the paper's pixel scaling: no read-path data
        pixels[a:b] = block
        if a < start:
            k = min(b, start) - a
            w_inputs += dw0[a:a + k] @ x[:k]
    # W(k+1) - W(k) = dw0(k) [1, x(k)] (eq. 12): the window's first weights and every sample's sum,
    # without the (stop, 785) matrix of all weights
    w_start = rec.w_start[n] + np.concatenate([[dw0[:start].sum()], w_inputs])
    steps_sum = dw0[start:stop] * (1.0 + pixels[start:stop].sum(axis=1, dtype=np.int64) / scale)
    sum_w = w_start.sum() + np.concatenate([[0.0], np.cumsum(steps_sum)[:-1]])
    return {"x_pixels": pixels[start:stop].astype(np.uint8), "pixel_scale": scale, "w_start": w_start,
            "sum_w": sum_w}


def weights_per_sample(stream) -> np.ndarray:
    """(n, 785) weights of the node at each sample's read, from ``w_start`` and the updates."""
    xa = np.concatenate([np.ones((len(stream["x_pixels"]), 1)),
                         np.asarray(stream["x_pixels"], float) / float(stream["pixel_scale"])], axis=1)
    steps = np.asarray(stream["dw_bias"], float)[:, None] * xa
    return np.asarray(stream["w_start"], float) + np.concatenate([np.zeros((1, xa.shape[1])),
                                                                  np.cumsum(steps, axis=0)[:-1]])


def compute(dataset, config: TrainConfig, *, node: int, epoch: int, start: int, stop: int,
            inputs: Sequence[int] = (), progress=None) -> dict:
    """Train (``config.epochs`` epochs, for w_max) and extract one node's streams."""
    check_node(node)
    check_inputs(inputs, dataset.x_train.shape[1])
    if not 1 <= epoch <= config.epochs:
        raise InputError(f"must be in 1..{config.epochs} (the epochs trained), got {epoch}", "epoch")
    if stop > dataset.n_train:
        raise InputError(f"must lie within 0:{dataset.n_train} (samples per epoch), got {start}:{stop}",
                         "iterations")
    result = _trained(dataset, config, epoch, progress)
    # a copy: the caller owns its arrays, the memoised run stays as trained
    return copy.deepcopy(extract(result, dataset.x_train, node=node, epoch=epoch, start=start, stop=stop,
                                 inputs=inputs))


#: Training runs kept in this process (:func:`_trained`): key -> TrainResult, newest last.
_TRAINED: dict[tuple, TrainResult] = {}
_TRAINED_MAX = 2


def _trained(dataset, config: TrainConfig, epoch: int, progress=None) -> TrainResult:
    """The training run ``compute`` extracts from, memoised in this process: the run is deterministic in
    (data, config, recorded epoch), and every co-simulation on MNIST needs the same 200-epoch run (about 3 s)
    for w_max. The key hashes the data themselves, so other data never meet a stale run."""
    import hashlib

    digest = hashlib.blake2b(digest_size=16)
    for array in (dataset.x_train, dataset.y_train):
        a = np.ascontiguousarray(array)
        digest.update(f"{a.dtype}{a.shape}".encode())
        digest.update(a.tobytes())
    key = (digest.hexdigest(), config, epoch)
    if key in _TRAINED:
        _TRAINED[key] = _TRAINED.pop(key)  # newest last
        return _TRAINED[key]
    result = train(dataset.x_train, dataset.y_train, config=config, record_epochs=(epoch,),
                   evaluate=False, progress=progress)
    _TRAINED[key] = result
    while len(_TRAINED) > _TRAINED_MAX:
        del _TRAINED[next(iter(_TRAINED))]
    return result


# ------------------------------------------------------------------ golden stream

def make_golden(mnist=None) -> dict:
    """Regenerate the golden stream from MNIST (the paper setup, 200 epochs)."""
    from cosim.training.mnist import load_dataset

    data = load_dataset(mnist, per_digit=PAPER_SETUP["per_digit"],
                        pixel_scale=PAPER_SETUP["pixel_scale"])
    config = TrainConfig()
    stream = compute(data, config, **GOLDEN_SPEC)
    stream["setup"] = {
        "n_train": data.n_train, "per_digit": PAPER_SETUP["per_digit"],
        "pixel_scale": PAPER_SETUP["pixel_scale"], "epochs": config.epochs,
        "lambda": config.lam, "eta": config.eta, "init": config.init,
        "order": "file order every epoch",
    }
    return stream


#: Per-sample arrays of a stream (nested by pulse key where the pulse width matters).
STREAM_ARRAYS = ("iteration", "time_s", "sample_index", "label", "z", "I_read_A", "V_read_V", "y", "Y",
                 "dw_bias", "i_write_bias_A")


def slice_stream(stream: Mapping, lo: int, hi: int) -> dict:
    """Samples [lo, hi) of every per-sample array in ``stream`` (nested dicts included); the
    window's starting weights ``w_start`` become those of sample ``lo``."""
    n = len(stream["iteration"])

    def cut(value):
        if isinstance(value, Mapping):
            return {k: cut(v) for k, v in value.items()}
        if isinstance(value, np.ndarray) and value.ndim >= 1 and len(value) == n:
            return value[lo:hi]
        return value

    out = {k: cut(v) for k, v in stream.items() if k != "w_start"}
    if "w_start" in stream:
        out["w_start"] = weights_per_sample(stream)[lo]
    return out


def golden_stream_for(node: int, epoch: int, start: int, stop: int, inputs: Sequence[int] = ()) -> tuple[dict, str]:
    """The golden stream's samples [start, stop) when it covers the request (node 1, epoch 1,
    iterations 0:50, bias synapse only; the paper setup), and a sentence naming the source;
    otherwise an InputError saying MNIST is needed."""
    g = GOLDEN_SPEC
    if not (node == g["node"] and epoch == g["epoch"] and g["start"] <= start and stop <= g["stop"] and not inputs):
        raise InputError(
            "this stream needs MNIST (give a directory, set MNIST_DIR or run `dwcosim fetch-mnist`); without "
            f"it only the golden stream (node {g['node']}, epoch {g['epoch']}, iterations {g['start']}:{g['stop']}, "
            "bias synapse, paper setup) is available", "mnist")
    lo = start - g["start"]
    return slice_stream(load_golden(), lo, lo + stop - start), f"committed golden stream {golden_path().name} (no MNIST found)"


def load_golden(path: Path | None = None) -> dict:
    """The committed golden stream, arrays as numpy arrays; a missing, truncated or corrupt file is
    an InputError naming it and how to regenerate it."""
    import json

    path = Path(path) if path else golden_path()
    regenerate = "regenerate it with `make golden` (python -m cosim.training.streams --golden --mnist DIR)"
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path} not found; {regenerate}", "golden stream") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path} is not readable JSON ({exc}); {regenerate}", "golden stream") from None

    def arrays(obj):
        if isinstance(obj, dict):
            return {k: arrays(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return np.asarray(obj)
        return obj

    try:
        if not isinstance(data, dict):
            raise TypeError(f"a JSON object expected, got {type(data).__name__}")
        stream = arrays(data)
        n = len(stream["iteration"])
        w_max = float(stream["w_max"])
        for key in STREAM_ARRAYS:
            parts = stream[key] if isinstance(stream[key], dict) else {"": stream[key]}
            for part in parts.values():
                if np.shape(part) != (n,) or part.dtype.kind not in "iuf" or not np.all(np.isfinite(part)):
                    raise ValueError(f"{key} must hold {n} finite numbers")
        if not (n > 0 and math.isfinite(w_max) and w_max > 0):
            raise ValueError("no samples, or w_max not a finite number > 0")
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path} is corrupt ({type(exc).__name__}: {exc}); {regenerate}", "golden stream") from None
    return stream


def stream_json(stream: Mapping) -> str:
    """A stream as JSON, one top-level key per line (the (n, 784) pixels stay one line, not n x 784)."""
    from cosim.output.files import to_json

    lines = [f"  {to_json(key, indent=None)}: {to_json(value, indent=None)}" for key, value in stream.items()]
    return "{\n" + ",\n".join(lines) + "\n}\n"


def main(argv: list[str] | None = None) -> int:
    from cosim.output.files import atomic_write_text

    parser = argparse.ArgumentParser(
        prog="python -m cosim.training.streams",
        description="Regenerate the golden analytic stream (node 1, epoch 1, iterations 0:50 "
                    "of the paper setup, w_max of the 200-epoch run).")
    parser.add_argument("--golden", action="store_true", required=True,
                        help="regenerate the golden stream")
    parser.add_argument("--mnist", metavar="DIR", default=None,
                        help="MNIST directory (default $MNIST_DIR, else the per-user cache)")
    parser.add_argument("--out", metavar="FILE", default=None,
                        help=f"output file (default tests/golden/{GOLDEN_NAME} in the checkout)")
    args = parser.parse_args(argv)
    try:
        stream = make_golden(args.mnist)
    except InputError as exc:
        print(f"python -m cosim.training.streams: error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        out = Path(args.out)
    else:
        root = repo_root()
        if root is None:
            print("python -m cosim.training.streams: error: not in a source checkout; pass --out FILE",
                  file=sys.stderr)
            return 2
        out = root / "tests" / "golden" / GOLDEN_NAME
    atomic_write_text(out, stream_json(stream))
    print(f"wrote {out} (w_max {stream['w_max']:.12g})", file=sys.stderr)
    if stream["w_max"] != W_MAX_GOLDEN:  # the blocks' defaults use the literal, not the file
        print(f"w_max changed: set circuits.device.W_MAX_GOLDEN = {stream['w_max']!r}, then run "
              "make netlists and make references", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
