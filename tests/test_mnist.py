"""MNIST IDX reading, locating, selection, errors and fetch (synthetic files + local HTTP)."""

from __future__ import annotations

import functools
import gzip
import hashlib
import http.server
import threading
from pathlib import Path

import numpy as np
import pytest

from _mnist import idx_bytes, make_synthetic_mnist, mnist_dir, write_idx
from cosim.training import mnist
from circuits.errors import InputError


@pytest.fixture(autouse=True)
def _isolated_env(monkeypatch, tmp_path):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.delenv(mnist.MIRROR_ENV, raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))


@pytest.mark.parametrize("gz", [False, True])
def test_read_idx_round_trip(tmp_path, gz):
    array = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    path = write_idx(tmp_path / "a-idx3-ubyte", array, gz=gz)
    out = mnist.read_idx(path)
    assert out.dtype == np.uint8 and out.shape == (2, 3, 4)
    np.testing.assert_array_equal(out, array)


def test_corrupt_and_truncated_files_are_clear_errors(tmp_path):
    good = idx_bytes(np.zeros((3, 28, 28), np.uint8))
    cases = {
        "truncated": good[:-5],
        "trailing": good + b"\x00",
        "magic": b"\x01\x02" + good[2:],
        "header": good[:6],
        "gzip": gzip.compress(good)[:-20],
    }
    for name, payload in cases.items():
        path = tmp_path / f"{name}-idx3-ubyte"
        path.write_bytes(payload)
        with pytest.raises(mnist.MnistError) as exc:
            mnist.read_idx(path)
        assert str(path) in str(exc.value)
        assert isinstance(exc.value, InputError)
    assert "truncated" in str(pytest.raises(mnist.MnistError, mnist.parse_idx, good[:-5]).value)


def test_label_count_mismatch_and_bad_labels(tmp_path):
    write_idx(tmp_path / "i", np.zeros((4, 28, 28), np.uint8))
    write_idx(tmp_path / "l", np.zeros(3, np.uint8))
    with pytest.raises(mnist.MnistError, match="4 images but"):
        mnist.load_pair(tmp_path / "i", tmp_path / "l")
    write_idx(tmp_path / "l2", np.array([0, 1, 12, 3], np.uint8))
    with pytest.raises(mnist.MnistError, match="0-9"):
        mnist.load_pair(tmp_path / "i", tmp_path / "l2")


def test_missing_data_says_what_to_do(tmp_path):
    with pytest.raises(mnist.MnistError) as exc:
        mnist.load_dataset()
    text = str(exc.value)
    assert "a directory with the IDX files" in text and "MNIST_DIR" in text and "fetch-mnist" in text
    with pytest.raises(mnist.MnistError, match="^mnist: ") as exc:
        mnist.locate(tmp_path / "nowhere")
    assert "no such directory" in str(exc.value)


def test_locate_order_and_relative_paths(tmp_path, monkeypatch):
    make_synthetic_mnist(tmp_path / "env", gz=False, prefix="train5k")
    make_synthetic_mnist(tmp_path / "arg", gz=True, prefix="train")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MNIST_DIR", "env")  # relative to the working directory
    files = mnist.locate()
    assert files.directory == (tmp_path / "env").resolve() and files.train_kind == "5k"
    files = mnist.locate("arg")  # --mnist beats MNIST_DIR
    assert files.directory == (tmp_path / "arg").resolve() and files.train_kind == "full"
    assert files.train_images.name == "train-images-idx3-ubyte.gz"
    # the cache directory is the last resort
    monkeypatch.delenv("MNIST_DIR")
    make_synthetic_mnist(tmp_path / "cache" / "mnist", gz=False)
    assert mnist.locate().directory == tmp_path / "cache" / "mnist"


def test_full_set_preferred_over_5k(tmp_path):
    make_synthetic_mnist(tmp_path, prefix="train5k", seed=1)
    make_synthetic_mnist(tmp_path, prefix="train", seed=2)
    assert mnist.locate(tmp_path).train_kind == "full"


def test_selection_first_k_per_digit_in_file_order():
    labels = np.array([3, 1, 3, 0, 1, 3, 2, 0, 1, 2, 4, 5, 6, 7, 8, 9, 4, 5, 6, 7, 8, 9])
    idx = mnist.select_indices(labels, per_digit=2)
    assert list(idx) == sorted(idx)
    for d in range(10):
        assert list(idx[labels[idx] == d]) == list(np.flatnonzero(labels == d)[:2])
    assert list(mnist.select_indices(labels, n_first=5)) == [0, 1, 2, 3, 4]
    with pytest.raises(InputError, match="digit 0 has only 2"):
        mnist.select_indices(labels, per_digit=3)
    with pytest.raises(InputError, match="^n_train: "):
        mnist.select_indices(labels, n_first=23)
    with pytest.raises(InputError):
        mnist.select_indices(labels, n_first=2, per_digit=2)


def test_load_dataset_scaling_and_selection(tmp_path):
    data = make_synthetic_mnist(tmp_path, n_train_per_digit=8, n_test=40)
    ds = mnist.load_dataset(tmp_path, per_digit=5, n_test=30)
    assert ds.n_train == 50 and ds.n_test == 30
    raw = data["train-images-idx3-ubyte"].reshape(80, -1)
    np.testing.assert_array_equal(ds.x_train, raw[ds.train_index] / 255.0)
    assert ds.x_train.max() <= 1.0
    ds2 = mnist.load_dataset(tmp_path, n_train=7, pixel_scale=1.0)
    np.testing.assert_array_equal(ds2.x_train, raw[:7].astype(float))
    with pytest.raises(InputError, match="^pixel_scale: "):
        mnist.load_dataset(tmp_path, pixel_scale=0.0)
    with pytest.raises(InputError, match="^n_test: "):
        mnist.load_dataset(tmp_path, per_digit=5, n_test=41)


def test_standard_checksums_match_the_real_test_files():
    directory = mnist_dir()
    for name in ("t10k-images-idx3-ubyte", "t10k-labels-idx1-ubyte"):
        path = next(p for p in (directory / name, directory / f"{name}.gz") if p.is_file())
        data = mnist.decompress_if_gzip(path.read_bytes())
        assert hashlib.sha256(data).hexdigest() == mnist.STANDARD_SHA256[name]


# ------------------------------------------------------------------ fetch

@pytest.fixture
def http_dir(tmp_path):
    """A local HTTP server on 127.0.0.1 serving tmp_path/www; yields (dir, base_url)."""
    www = tmp_path / "www"
    www.mkdir()
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(www))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield www, f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def _serve(www: Path) -> dict:
    data = make_synthetic_mnist(www, gz=True)
    return {name: hashlib.sha256(idx_bytes(a)).hexdigest() for name, a in data.items()}


def test_fetch_downloads_checks_and_writes(http_dir, tmp_path):
    www, url = http_dir
    sums = _serve(www)
    dest = tmp_path / "dest"
    logs = []
    status = mnist.fetch_mnist(dest, mirrors=["http://127.0.0.1:9/", url], expected_sha256=sums,
                               timeout_s=5, log=logs.append)
    assert set(status.values()) == {"downloaded"}
    for name, sha in sums.items():
        assert hashlib.sha256((dest / name).read_bytes()).hexdigest() == sha
    assert mnist.locate(dest).train_kind == "full"
    again = mnist.fetch_mnist(dest, mirrors=[url], expected_sha256=sums, log=logs.append)
    assert set(again.values()) == {"present"}


def test_fetch_sha_mismatch_writes_nothing(http_dir, tmp_path):
    www, url = http_dir
    sums = _serve(www)
    bad = dict(sums, **{"t10k-labels-idx1-ubyte": "0" * 64})
    dest = tmp_path / "dest"
    with pytest.raises(mnist.FetchError, match="SHA-256"):
        mnist.fetch_mnist(dest, mirrors=[url], expected_sha256=bad, log=lambda m: None)
    assert not (dest / "t10k-labels-idx1-ubyte").exists()
    assert not [p for p in dest.iterdir() if p.name.endswith(".tmp")]


def test_fetch_missing_file_and_bad_mirror(http_dir, tmp_path):
    www, url = http_dir
    with pytest.raises(mnist.FetchError, match="Offline"):
        mnist.fetch_mnist(tmp_path / "d", mirrors=[url], log=lambda m: None)
    with pytest.raises(InputError, match="^mirrors: "):
        mnist.fetch_mnist(tmp_path / "d", mirrors=["ftp://x/"], log=lambda m: None)


def test_fetch_cli_uses_mirror_env_and_reports_checksum_failure(http_dir, tmp_path, monkeypatch,
                                                                capsys):
    from cosim.cli import main

    www, url = http_dir
    _serve(www)  # synthetic files: their sums differ from the real MNIST sums
    monkeypatch.setenv(mnist.MIRROR_ENV, url)
    assert main(["fetch-mnist", "--dest", str(tmp_path / "d")]) == 1
    err = capsys.readouterr().err
    assert "SHA-256" in err and "expected" in err
    assert not (tmp_path / "d" / "train-images-idx3-ubyte").exists()
