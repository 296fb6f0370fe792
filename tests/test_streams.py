"""Streams (eqs 7, 8, 14 along iterations), the CLI commands, and the golden stream."""

from __future__ import annotations

import json

import numpy as np
import pytest

from _mnist import make_synthetic_mnist, mnist_dir
from cosim.training import streams
from cosim.cli import main
from circuits.device import PAPER
from circuits.errors import InputError
from cosim.training.mnist import load_dataset
from cosim.training.reference import TrainConfig, train

TRAIN_KEYS = ["train_accuracy", "test_accuracy", "w_max", "C_max_S", "C_min_S", "gain_eq8",
              "energy_per_epoch_J", "energy_total_J", "energy_per_synapse_J", "n_train", "n_test"]


@pytest.fixture
def synth(tmp_path, monkeypatch):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    make_synthetic_mnist(tmp_path / "mnist", n_train_per_digit=6, n_test=30)
    return tmp_path / "mnist"


def test_stream_values_follow_the_equations(synth):
    data = load_dataset(synth, per_digit=5)
    config = TrainConfig(epochs=3)
    s = streams.compute(data, config, node=3, epoch=2, start=4, stop=20, inputs=(100, 400))
    full = train(data.x_train, data.y_train, config=config, record_epochs=(2,), evaluate=False)
    assert s["w_max"] == full.w_max
    rec = full.records[2]
    scale = (PAPER.C_max_S - PAPER.C_min_S) / (2 * full.w_max)
    np.testing.assert_array_equal(s["iteration"], np.arange(4, 20))
    np.testing.assert_allclose(s["I_read_A"], 1e-3 * scale * rec.z[4:20, 2], rtol=1e-14)
    np.testing.assert_allclose(s["y"], rec.y[4:20, 2])
    assert np.all(s["Y"] == np.where(data.y_train[4:20] == 2, 1.0, -1.0))
    for pulse, didc in (("0.5ns", -0.21), ("5ns", 6e-3)):
        np.testing.assert_allclose(s["i_write_bias_A"][pulse], didc * scale * s["dw_bias"],
                                   rtol=1e-13)
        np.testing.assert_allclose(s["time_s"][pulse], s["iteration"] * s["t_pulse_s"][pulse])
        x = data.x_train[4:20, 99]
        np.testing.assert_allclose(s["i_write_input_A"][pulse]["100"],
                                   didc * scale * s["dw_bias"] * x, rtol=1e-13)
    # eq. 9 closes the loop: the neuron output of V_read is y
    np.testing.assert_allclose(2 / (1 + np.exp(-6 * s["V_read_V"])) - 1, s["y"], rtol=1e-12,
                               atol=1e-15)


def test_the_training_run_is_memoised_per_data_and_config(synth, monkeypatch):
    """compute() trains once per (data, config, epoch) in a process; what it returns is the caller's to
    change, and other data or another config train again."""
    data = load_dataset(synth, per_digit=5)
    calls = []
    real_train = streams.train
    monkeypatch.setattr(streams, "train", lambda *a, **k: calls.append(k["config"]) or real_train(*a, **k))
    monkeypatch.setattr(streams, "_TRAINED", {})
    config = TrainConfig(epochs=3)
    first = streams.compute(data, config, node=3, epoch=2, start=4, stop=20, inputs=(100,))
    first["y"][:] = 99.0  # the caller's copy
    first["i_write_bias_A"]["5ns"][:] = 0.0
    again = streams.compute(data, config, node=3, epoch=2, start=4, stop=20, inputs=(100,))
    assert len(calls) == 1
    assert not np.any(again["y"] == 99.0) and np.any(again["i_write_bias_A"]["5ns"] != 0.0)
    fresh = streams.extract(real_train(data.x_train, data.y_train, config=config, record_epochs=(2,),
                                       evaluate=False), data.x_train, node=3, epoch=2, start=4, stop=20, inputs=(100,))
    np.testing.assert_array_equal(again["y"], fresh["y"])
    np.testing.assert_array_equal(again["i_write_bias_A"]["5ns"], fresh["i_write_bias_A"]["5ns"])
    streams.compute(data, TrainConfig(epochs=3, eta=0.05), node=3, epoch=2, start=4, stop=20)
    other = load_dataset(synth, per_digit=4)
    streams.compute(other, config, node=3, epoch=2, start=4, stop=20)
    assert calls == [config, TrainConfig(epochs=3, eta=0.05), config] and len(streams._TRAINED) == 2


def test_stream_argument_errors(synth):
    data = load_dataset(synth, per_digit=5)
    config = TrainConfig(epochs=2)
    for kwargs, match in ((dict(node=0), "^node: "), (dict(node=11), "^node: "),
                          (dict(epoch=3), "^epoch: "), (dict(stop=51), "^iterations: "),
                          (dict(inputs=(785,)), "^inputs: ")):
        args = dict(node=1, epoch=1, start=0, stop=10) | kwargs
        with pytest.raises(InputError, match=match):
            streams.compute(data, config, **args)
    assert streams.parse_iterations("0:50") == (0, 50)
    for bad in ("5", "5:5", "a:b", "-1:4"):
        with pytest.raises(InputError, match="^iterations: "):
            streams.parse_iterations(bad)


def test_cli_train_json_and_files(synth, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["train", "--mnist", str(synth), "--per-digit", "5", "--epochs", "3",
               "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    result = json.loads(captured.out)  # stdout is JSON only
    assert list(result) == TRAIN_KEYS
    assert len(result["train_accuracy"]) == 3 and result["n_train"] == 50 and result["n_test"] == 30
    for key in ("energy_per_epoch_J", "energy_total_J", "energy_per_synapse_J"):
        assert set(result[key]) == {"0.5ns", "5ns"}
    assert sum(result["energy_per_epoch_J"]["5ns"]) == pytest.approx(result["energy_total_J"]["5ns"])
    assert "epoch 3/3" in captured.err
    assert json.loads((out / "train.json").read_text()) == result
    for name in ("fig6_accuracy.png", "fig8_energy.png", "paper_comparison.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| train accuracy" in (out / "paper_comparison.md").read_text()
    npz = np.load(out / "energy_per_synapse_J.npz")
    assert npz["0.5ns"].shape == (10, 785)
    assert npz["0.5ns"].sum() == pytest.approx(result["energy_total_J"]["0.5ns"], rel=1e-9)


def test_cli_train_epochs_csv_and_accuracy_targets(synth, tmp_path, capsys):
    """epochs.csv holds what train.json holds per epoch (units in the header); --require-*-accuracy
    print PASS / FAIL and a miss exits 1 (the files are still written: the run finished)."""
    import csv

    out = tmp_path / "out"
    # inputs scaled to ~0 leave only the bias to learn: about chance accuracy, so 90 % is missed
    rc = main(["train", "--mnist", str(synth), "--per-digit", "5", "--epochs", "3", "--out", str(out),
               "--pixel-scale", "1e9", "--require-train-accuracy", "1", "--require-test-accuracy", "90"])
    printed = capsys.readouterr().out
    summary = json.loads((out / "train.json").read_text())
    assert rc == 1
    got = 100 * summary["train_accuracy"][-1]
    assert f"PASS: train accuracy {got:.2f} % >= 1 % (--require-train-accuracy)" in printed
    assert "FAIL: test accuracy" in printed and "< 90 % (--require-test-accuracy)" in printed
    rows = list(csv.DictReader((out / "epochs.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]
    for k, r in enumerate(rows):
        assert float(r["train_accuracy [%]"]) == pytest.approx(100 * summary["train_accuracy"][k], abs=1e-4)
        assert float(r["test_accuracy [%]"]) == pytest.approx(100 * summary["test_accuracy"][k], abs=1e-4)
        assert float(r["write_energy_0.5ns [J]"]) == pytest.approx(summary["energy_per_epoch_J"]["0.5ns"][k], rel=1e-5)
    assert main(["train", "--mnist", str(synth), "--per-digit", "5", "--epochs", "1", "--out", str(out),
                 "--require-test-accuracy", "1"]) == 0
    capsys.readouterr()
    for bad in ("0", "101", "nan"):
        assert main(["train", "--require-test-accuracy", bad, "--out", str(tmp_path / "bad")]) == 2
        assert "--require-test-accuracy: must be a finite number in (0, 100]" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_cli_streams_json(synth, tmp_path, capsys):
    out = tmp_path / "s"
    rc = main(["streams", "--mnist", str(synth), "--per-digit", "5", "--epochs", "2",
               "--node", "2", "--epoch", "2", "--iterations", "3:13", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    s = json.loads(captured.out)
    for key in ("node", "w_max", "t_pulse_s", "iteration", "I_read_A", "y", "Y", "dw_bias",
                "i_write_bias_A"):
        assert key in s
    assert s["node"] == 2 and s["iteration"] == list(range(3, 13))
    assert set(s["i_write_bias_A"]) == {"0.5ns", "5ns"} and len(s["i_write_bias_A"]["5ns"]) == 10
    assert s["t_pulse_s"] == {"0.5ns": 5e-10, "5ns": 5e-9}
    assert json.loads((out / "streams.json").read_text()) == s


def test_cli_bad_inputs_exit_2_and_write_nothing(synth, tmp_path, capsys, monkeypatch):
    out = tmp_path / "bad"
    assert main(["streams", "--mnist", str(synth), "--per-digit", "5", "--node", "11",
                 "--out", str(out)]) == 2
    assert "--node" in capsys.readouterr().err
    assert main(["train", "--mnist", str(synth), "--per-digit", "7", "--out", str(out)]) == 2
    assert "--per-digit" in capsys.readouterr().err
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "empty-cache"))
    assert main(["train", "--out", str(out)]) == 2
    assert "fetch-mnist" in capsys.readouterr().err
    assert not out.exists()
    assert main(["train", "--epochs", "0", "--out", str(out)]) == 2  # refused before any data is read
    assert "train: error: --epochs: must be an integer in 1..100000, got 0" in capsys.readouterr().err
    assert not out.exists()


def test_golden_stream_loads_without_mnist():
    g = streams.load_golden()
    assert g["node"] == 1 and g["epoch"] == 1 and list(g["iteration"]) == list(range(50))
    assert g["setup"]["n_train"] == 5000 and g["setup"]["epochs"] == 200
    scale = (PAPER.C_max_S - PAPER.C_min_S) / (2 * g["w_max"])
    np.testing.assert_allclose(g["i_write_bias_A"]["0.5ns"], -0.21 * scale * g["dw_bias"],
                               rtol=1e-13)
    assert np.abs(g["I_read_A"]).max() > 0 and g["I_read_A"][0] == 0.0  # zero initial weights


@pytest.mark.slow
def test_golden_stream_regenerates_from_mnist():
    directory = mnist_dir()
    fresh = json.loads(json.dumps(streams.make_golden(directory), default=lambda o: o.tolist()))
    committed = json.loads(streams.golden_path().read_text())
    assert set(fresh) == set(committed)

    def compare(a, b, key):
        if isinstance(a, dict):
            assert set(a) == set(b), key
            for k in a:
                compare(a[k], b[k], f"{key}.{k}")
        elif isinstance(a, (list, float)):
            np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-9,
                                       atol=1e-30, err_msg=key)
        else:
            assert a == b, key
    compare(fresh, committed, "golden")


def test_read_path_data_reconstructs_the_weights_of_every_sample():
    """x_pixels, w_start and the eq. 12 updates give the node's weights at each read: z = W(k) [1, x(k)]
    equals the reference's z, and sum_w their sum (what the Norton column conductance needs)."""
    g = streams.load_golden()
    W = streams.weights_per_sample(g)
    assert W.shape == (50, 785) and g["x_pixels"].shape == (50, 784) and g["x_pixels"].dtype.kind in "iu"
    xa = np.concatenate([np.ones((50, 1)), g["x_pixels"] / g["pixel_scale"]], axis=1)
    np.testing.assert_allclose((W * xa).sum(axis=1), g["z"], rtol=0, atol=1e-12 * np.max(np.abs(g["z"])))
    np.testing.assert_allclose(W.sum(axis=1), g["sum_w"], rtol=1e-12, atol=1e-12)
    assert np.all(g["w_start"] == 0)  # epoch 1 from zero weights
    part = streams.slice_stream(g, 20, 30)  # a window starts from the weights of its first sample
    np.testing.assert_allclose(streams.weights_per_sample(part), W[20:30], rtol=1e-12, atol=1e-12)


def test_read_path_data_of_a_later_window_rebuilds_its_weights():
    """A window from iteration 300: its starting weights come from the epoch's start and the
    updates before it; W(k) [1, x(k)] is the reference's z again."""
    from cosim.training.reference import TrainConfig

    data = load_dataset(mnist_dir(), per_digit=500)
    s = streams.compute(data, TrainConfig(), node=3, epoch=2, start=300, stop=320)
    W = streams.weights_per_sample(s)
    xa = np.concatenate([np.ones((20, 1)), s["x_pixels"] / s["pixel_scale"]], axis=1)
    np.testing.assert_allclose((W * xa).sum(axis=1), s["z"], rtol=0, atol=1e-9 * np.max(np.abs(s["z"])))
    np.testing.assert_allclose(W.sum(axis=1), s["sum_w"], rtol=1e-9)
