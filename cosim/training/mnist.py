"""MNIST: IDX reading, locating the data, selecting the training set, and fetching.

Where the data lives, in order: an explicit directory (``--mnist DIR``), else
``$MNIST_DIR``, else ``<cache_dir()>/mnist`` (filled by ``dwcosim fetch-mnist``).
Relative paths are resolved against the current working directory.

A directory may hold the four standard files (``train-images-idx3-ubyte`` ...,
gzip-compressed with ``.gz`` or raw) and/or the paper's 5,000-image subset
``train5k-images-idx3-ubyte[.gz]`` / ``train5k-labels-idx1-ubyte[.gz]`` (the first
500 of each digit of the 60,000-image set, in file order). The full training set
is preferred when both are present; selecting the first 500 of each digit gives the
same 5,000 images in the same order from either.
"""

from __future__ import annotations

import gzip
import hashlib
import math
import os
import urllib.error
import urllib.request
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np

from cosim.output.files import atomic_write_bytes
from circuits.errors import InputError, SetupError
from cosim.paths import cache_dir

#: IDX element-type codes (third byte of the magic number) -> numpy dtype (big-endian).
_IDX_DTYPES = {
    0x08: np.dtype(np.uint8),
    0x09: np.dtype(np.int8),
    0x0B: np.dtype(">i2"),
    0x0C: np.dtype(">i4"),
    0x0D: np.dtype(">f4"),
    0x0E: np.dtype(">f8"),
}

#: SHA-256 of the *uncompressed* standard files. The t10k sums were computed from
#: the shared offline copy (whose uncompressed md5 sums are the well-known ones);
#: the train sums are the values published by many independent projects (they
#: could not be recomputed here: the 60,000-image files are not available offline).
STANDARD_SHA256 = {
    "train-images-idx3-ubyte": "ba891046e6505d7aadcbbe25680a0738ad16aec93bde7f9b65e87a2fc25776db",
    "train-labels-idx1-ubyte": "65a50cbbf4e906d70832878ad85ccda5333a97f0f4c3dd2ef09a8a9eef7101c5",
    "t10k-images-idx3-ubyte": "0fa7898d509279e482958e8ce81c8e77db3f2f8254e26661ceb7762c4d494ce7",
    "t10k-labels-idx1-ubyte": "ff7bcfd416de33731a308c3f266cc351222c34898ecbeaf847f06e48f7ec33f2",
}

#: Usual public mirrors of the original gzip files (tried in order).
DEFAULT_MIRRORS = (
    "https://ossci-datasets.s3.amazonaws.com/mnist/",
    "https://storage.googleapis.com/cvdf-datasets/mnist/",
)

#: Environment variable overriding the mirror list (one base URL, or several separated by spaces).
MIRROR_ENV = "DWCOSIM_MNIST_MIRROR"

_TRAIN_CANDIDATES = (
    ("train-images-idx3-ubyte", "train-labels-idx1-ubyte", "full"),
    ("train-images.idx3-ubyte", "train-labels.idx1-ubyte", "full"),
    ("train5k-images-idx3-ubyte", "train5k-labels-idx1-ubyte", "5k"),
)
_TEST_CANDIDATES = (
    ("t10k-images-idx3-ubyte", "t10k-labels-idx1-ubyte"),
    ("t10k-images.idx3-ubyte", "t10k-labels.idx1-ubyte"),
)


class MnistError(InputError):
    """MNIST missing, corrupt or truncated (a user-fixable problem: exit code 2)."""


class FetchError(SetupError):
    """Downloading MNIST failed (network, or a checksum mismatch)."""


# --------------------------------------------------------------------------- IDX

def parse_idx(payload: bytes, name: str = "<bytes>") -> np.ndarray:
    """Decode IDX bytes (already decompressed). Raises MnistError if malformed."""
    if len(payload) < 4:
        raise MnistError(f"{name}: truncated IDX file ({len(payload)} bytes, no header)")
    if payload[0] != 0 or payload[1] != 0 or payload[2] not in _IDX_DTYPES:
        raise MnistError(f"{name}: not an IDX file (bad magic number {payload[:4].hex()})")
    dtype = _IDX_DTYPES[payload[2]]
    ndim = payload[3]
    header = 4 + 4 * ndim
    if ndim == 0 or len(payload) < header:
        raise MnistError(f"{name}: truncated IDX header (ndim {ndim}, {len(payload)} bytes)")
    shape = tuple(int(d) for d in np.frombuffer(payload, dtype=">u4", count=ndim, offset=4))
    expected = header + math.prod(shape) * dtype.itemsize  # Python ints: no overflow (np.prod wraps)
    if len(payload) < expected:
        raise MnistError(f"{name}: truncated IDX file: {len(payload)} bytes, "
                         f"shape {shape} needs {expected}")
    if len(payload) > expected:
        raise MnistError(f"{name}: corrupt IDX file: {len(payload) - expected} bytes "
                         f"after the data of shape {shape}")
    data = np.frombuffer(payload, dtype=dtype, offset=header).reshape(shape)
    return data.astype(dtype.newbyteorder("="), copy=False)


def decompress_if_gzip(payload: bytes, name: str = "<bytes>") -> bytes:
    """Return the uncompressed bytes of gzip data, or ``payload`` itself if not gzip."""
    if payload[:2] != b"\x1f\x8b":
        return payload
    try:
        return gzip.decompress(payload)
    except (OSError, EOFError, zlib.error) as exc:
        raise MnistError(f"{name}: corrupt or truncated gzip data ({exc}); "
                         "delete the file and fetch it again") from None


def read_idx(path: Path) -> np.ndarray:
    """Read an IDX file, gzip-compressed or raw."""
    path = Path(path)
    try:
        payload = path.read_bytes()
    except OSError as exc:
        raise MnistError(f"cannot read {path}: {exc.strerror or exc}") from None
    return parse_idx(decompress_if_gzip(payload, str(path)), str(path))


# ---------------------------------------------------------------------- locating

def _how_to_get() -> str:
    return (f"give a directory with the IDX files (mnist), set MNIST_DIR, or run "
            f"`dwcosim fetch-mnist` to download them into {cache_dir() / 'mnist'}")


def resolve_dir(mnist: str | os.PathLike | None = None) -> Path:
    """The MNIST directory: ``mnist`` argument, else ``$MNIST_DIR``, else the cache."""
    if mnist is not None and str(mnist) != "":
        path = Path(mnist).expanduser().resolve()
        if not path.is_dir():
            raise MnistError(f"{mnist}: no such directory ({path}); {_how_to_get()}", "mnist")
        return path
    env = os.environ.get("MNIST_DIR")
    if env:
        path = Path(env).expanduser().resolve()
        if not path.is_dir():
            raise MnistError(f"MNIST_DIR={env}: no such directory ({path}); {_how_to_get()}")
        return path
    return cache_dir() / "mnist"


def _find(directory: Path, stem: str) -> Path | None:
    for candidate in (directory / stem, directory / f"{stem}.gz"):
        if candidate.is_file():
            return candidate
    return None


@dataclass(frozen=True)
class MnistFiles:
    directory: Path
    train_images: Path
    train_labels: Path
    train_kind: str  # "full" (60,000) or "5k" (the paper's subset)
    test_images: Path
    test_labels: Path


def locate(mnist: str | os.PathLike | None = None) -> MnistFiles:
    """Find the training and test IDX files; MnistError saying what to do if absent."""
    directory = resolve_dir(mnist)
    train = test = None
    for images, labels, kind in _TRAIN_CANDIDATES:
        pi, pl = _find(directory, images), _find(directory, labels)
        if pi and pl:
            train = (pi, pl, kind)
            break
    for images, labels in _TEST_CANDIDATES:
        pi, pl = _find(directory, images), _find(directory, labels)
        if pi and pl:
            test = (pi, pl)
            break
    if train is None or test is None:
        missing = []
        if train is None:
            missing.append("train-images-idx3-ubyte[.gz] + train-labels-idx1-ubyte[.gz] "
                           "(or train5k-*)")
        if test is None:
            missing.append("t10k-images-idx3-ubyte[.gz] + t10k-labels-idx1-ubyte[.gz]")
        raise MnistError(f"MNIST not found in {directory}: missing {' and '.join(missing)}; "
                         f"{_how_to_get()}")
    return MnistFiles(directory, train[0], train[1], train[2], test[0], test[1])


def location_given(mnist: str | os.PathLike | None = None) -> bool:
    """Whether the user named an MNIST location (the argument or ``$MNIST_DIR``), as opposed to
    the per-user cache being looked at by default."""
    return (mnist is not None and str(mnist) != "") or bool(os.environ.get("MNIST_DIR"))


def locate_if_any(mnist: str | os.PathLike | None = None) -> MnistFiles | None:
    """:func:`locate`, except that ``None`` means "no location given and none in the cache":
    a fallback (the golden stream, built-in images) may then apply. A location the user gave
    that cannot be used is always an error: it is never silently ignored."""
    try:
        return locate(mnist)
    except MnistError:
        if location_given(mnist):
            raise
        return None


def load_pair(images_path: Path, labels_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Images (n, rows*cols) uint8 and labels (n,) uint8, checked for consistency."""
    images = read_idx(images_path)
    labels = read_idx(labels_path)
    if images.ndim != 3 or images.dtype != np.uint8:
        raise MnistError(f"{images_path}: expected a 3-D uint8 image array, got "
                         f"{images.ndim}-D {images.dtype}")
    if labels.ndim != 1 or labels.dtype != np.uint8:
        raise MnistError(f"{labels_path}: expected a 1-D uint8 label array, got "
                         f"{labels.ndim}-D {labels.dtype}")
    if images.shape[0] != labels.shape[0]:
        raise MnistError(f"{images_path} has {images.shape[0]} images but {labels_path} "
                         f"has {labels.shape[0]} labels")
    if labels.size and labels.max() > 9:
        raise MnistError(f"{labels_path}: labels must be digits 0-9, found {int(labels.max())}")
    return images.reshape(images.shape[0], -1), labels


# --------------------------------------------------------------------- selection

def select_indices(labels: np.ndarray, *, n_first: int | None = None,
                   per_digit: int | None = None) -> np.ndarray:
    """Indices (file order) of the first ``n_first`` samples, or of the first
    ``per_digit`` samples of each digit 0-9; all samples if both are None."""
    n = labels.shape[0]
    if n_first is not None and per_digit is not None:
        raise InputError("give either n_train or per_digit, not both", "n_train")
    if n_first is not None:
        if not 1 <= n_first <= n:
            raise InputError(f"must be in 1..{n} (samples in the file), got {n_first}", "n_train")
        return np.arange(n_first)
    if per_digit is not None:
        if per_digit < 1:
            raise InputError(f"must be >= 1, got {per_digit}", "per_digit")
        chosen = []
        for digit in range(10):
            where = np.flatnonzero(labels == digit)
            if where.size < per_digit:
                raise InputError(f"{per_digit}: digit {digit} has only {where.size} samples in the file "
                                 f"(allowed 1..{where.size})", "per_digit")
            chosen.append(where[:per_digit])
        return np.sort(np.concatenate(chosen))
    return np.arange(n)


def scale_pixels(images: np.ndarray, pixel_scale: float) -> np.ndarray:
    """x = intensity / pixel_scale as float64 (default divisor 255 gives x in [0, 1])."""
    if not (pixel_scale > 0 and np.isfinite(pixel_scale)):
        raise InputError(f"must be a finite number > 0, got {pixel_scale!r}", "pixel_scale")
    return images.astype(np.float64) / float(pixel_scale)


@dataclass(frozen=True)
class Dataset:
    """Selected, scaled data: x in rows (n, 784) float64, labels (n,) int64."""

    x_train: np.ndarray
    y_train: np.ndarray
    x_test: np.ndarray
    y_test: np.ndarray
    train_index: np.ndarray  # indices of the selection in the training file
    source: str  # description of the files used

    @property
    def n_train(self) -> int:
        return int(self.x_train.shape[0])

    @property
    def n_test(self) -> int:
        return int(self.x_test.shape[0])


def load_dataset(mnist: str | os.PathLike | None = None, *, n_train: int | None = None,
                 per_digit: int | None = 500, n_test: int | None = None,
                 pixel_scale: float = 255.0) -> Dataset:
    """Load and select MNIST. Default: the paper's setup (500 per digit, all 10,000 test)."""
    if n_train is not None:
        per_digit = None
    scale_pixels(np.zeros(1, np.uint8), pixel_scale)  # validate before reading anything
    files = locate(mnist)
    tr_img, tr_lab = load_pair(files.train_images, files.train_labels)
    te_img, te_lab = load_pair(files.test_images, files.test_labels)
    if tr_img.shape[1] != te_img.shape[1]:
        raise MnistError(f"training images have {tr_img.shape[1]} pixels, test images "
                         f"{te_img.shape[1]}")
    idx = select_indices(tr_lab, n_first=n_train, per_digit=per_digit)
    if n_test is not None:
        if not 1 <= n_test <= te_lab.shape[0]:
            raise InputError(f"must be in 1..{te_lab.shape[0]}, got {n_test}", "n_test")
        te_img, te_lab = te_img[:n_test], te_lab[:n_test]
    return Dataset(
        x_train=scale_pixels(tr_img[idx], pixel_scale),
        y_train=tr_lab[idx].astype(np.int64),
        x_test=scale_pixels(te_img, pixel_scale),
        y_test=te_lab.astype(np.int64),
        train_index=idx,
        source=f"{files.train_images.name} ({files.train_kind}), {files.test_images.name} "
               f"in {files.directory}",
    )


# ------------------------------------------------------------------------- fetch

def mirrors_from_env() -> tuple[str, ...]:
    env = os.environ.get(MIRROR_ENV, "").split()
    return tuple(env) if env else DEFAULT_MIRRORS


def _download(url: str, timeout_s: float) -> bytes:
    with urllib.request.urlopen(url, timeout=timeout_s) as response:  # noqa: S310 (http/https only)
        return response.read()


def fetch_mnist(dest: Path | None = None, *, mirrors: Iterable[str] | None = None,
                expected_sha256: Mapping[str, str] = STANDARD_SHA256, force: bool = False,
                timeout_s: float = 60.0,
                log: Callable[[str], None] | None = None) -> dict[str, str]:
    """Download the standard files into ``dest`` (default ``<cache>/mnist``).

    Each ``<name>.gz`` is fetched from the first mirror that serves it, decompressed,
    its SHA-256 checked against ``expected_sha256[name]``, and written uncompressed
    atomically as ``dest/<name>``. Files already present with the right sum are kept.
    Returns {name: status}. Raises FetchError (nothing half-written) on failure. ``log``: where the
    progress lines go (default the ``dwcosim.training`` logger).
    """
    if log is None:  # default: the dwcosim.training logger (INFO)
        from cosim.output.messages import get_logger

        log = get_logger("training").info
    dest = Path(dest) if dest is not None else cache_dir() / "mnist"
    mirrors = tuple(mirrors) if mirrors else mirrors_from_env()
    for base in mirrors:
        if not base.startswith(("http://", "https://")):
            raise InputError(f"must be an http:// or https:// base URL, got {base!r}", "mirrors")
    status: dict[str, str] = {}
    for name, sha in expected_sha256.items():
        target = dest / name
        if not force and target.is_file():
            if hashlib.sha256(target.read_bytes()).hexdigest() == sha:
                status[name] = "present"
                log(f"fetch-mnist: {name}: already present, checksum ok")
                continue
        errors = []
        for base in mirrors:
            url = base.rstrip("/") + "/" + name + ".gz"
            log(f"fetch-mnist: downloading {url}")
            try:
                raw = _download(url, timeout_s)
            except (urllib.error.URLError, OSError, ValueError) as exc:
                errors.append(f"{url}: {getattr(exc, 'reason', exc)}")
                continue
            try:
                data = decompress_if_gzip(raw, url)
            except MnistError as exc:
                errors.append(str(exc))
                continue
            got = hashlib.sha256(data).hexdigest()
            if got != sha:
                errors.append(f"{url}: SHA-256 of the uncompressed data is {got}, expected {sha}")
                continue
            atomic_write_bytes(target, data)
            status[name] = "downloaded"
            break
        else:
            raise FetchError(f"could not fetch {name}: " + "; ".join(errors) +
                             ". Offline? Give a directory with local IDX files (mnist) or set MNIST_DIR.")
    return status
