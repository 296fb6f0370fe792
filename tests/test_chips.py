"""Simulated chips (cosim.circuit_training.chips): per-node Pelgrom mismatch in the learning loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cosim.circuit_training.chips import (MAX_BATCH_CHIPS, batches, check_chips, distribution, mismatch_coefficients,
                                          node_seed, train_chips)
from cosim.circuit_training.loop import HardwareSpec, batchable, node_tables, train_hardware, train_hardware_batch
from cosim.cosimulation.behavioural import ExtractionSpec, cache_path, load_or_extract
from cosim.devices.synapse import get_preset
from cosim.training.reference import TrainConfig
from tests.test_hardware_loop import _data, _toy_circuits

W_MAX = 21.54153507143805
SPEC = ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49)
ZERO = mismatch_coefficients(0.0)


def test_node_seeds_are_distinct_and_reproducible():
    seeds = {node_seed(s, c, n) for s in (0, 1) for c in range(3) for n in range(10)}
    assert len(seeds) == 60 and node_seed(0, 1, 2) == node_seed(0, 1, 2)
    assert all(0 <= s < 2 ** 63 for s in seeds)


def test_per_node_tables_reach_the_kernel():
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=2)
    paper = get_preset("paper")
    toy = _toy_circuits()
    one = train_hardware(x, y, xt, yt, cfg, HardwareSpec("c", toy, paper), 1.0)
    same = train_hardware(x, y, xt, yt, cfg, HardwareSpec("c", (toy,) * 10, paper), 1.0)
    assert np.array_equal(one.weights, same.weights) and one.test_accuracy == same.test_accuracy
    nodes = tuple(_toy_circuits(offset=2e-3 * (1 + n)) for n in range(10))
    other = train_hardware(x, y, xt, yt, cfg, HardwareSpec("c", nodes, paper), 1.0)
    assert not np.array_equal(one.weights, other.weights)
    T = node_tables(nodes, "0.5ns")[2]
    assert T.shape == (10, toy.z.size, 2, 4) and not np.array_equal(T[0], T[1])


def test_networks_trained_side_by_side_equal_their_lone_runs_bit_for_bit():
    """train_hardware_batch stacks the chips' columns in one kernel pass: each chip's weights,
    accuracies, dw^2 sums, clip counts and weight range are exactly its lone run's."""
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=3)
    paper = get_preset("paper")
    chips = [tuple(_toy_circuits(offset=1e-3 * (c + 1) * (n % 3 - 1), gain_err=0.02 * c) for n in range(10))
             for c in range(3)]
    specs = [HardwareSpec(f"chip {c}", models, paper) for c, models in enumerate(chips)]
    assert batchable(specs[0])
    together = train_hardware_batch(x, y, xt, yt, cfg, specs, 1.0)
    alone = [train_hardware(x, y, xt, yt, cfg, s, 1.0) for s in specs]
    assert len({r.test_accuracy[-1] for r in alone}) > 1 or not np.array_equal(alone[0].weights, alone[1].weights)
    for a, t in zip(alone, together):
        assert np.array_equal(a.weights, t.weights)
        assert a.train_accuracy == t.train_accuracy and a.test_accuracy == t.test_accuracy
        assert np.array_equal(a.sumsq_dw_per_epoch, t.sumsq_dw_per_epoch)
        assert np.array_equal(a.sumsq_dw_per_synapse, t.sumsq_dw_per_synapse)
        assert np.array_equal(a.clipped_per_epoch, t.clipped_per_epoch)
        assert a.w_range_run == t.w_range_run and a.label == t.label
        np.testing.assert_allclose(a.read_sum_x2_w_per_epoch, t.read_sum_x2_w_per_epoch, rtol=1e-12)
    assert sum(int(r.clipped_per_epoch.sum()) for r in alone) > 0  # the edges are exercised
    # read noise would share one generator between the chips: those are trained one by one
    noisy = dataclasses.replace(paper, read_noise_rel=0.01)
    assert not batchable(HardwareSpec("n", chips[0], noisy))
    one_by_one = train_hardware_batch(x, y, xt, yt, TrainConfig(epochs=1), [HardwareSpec("n", m, noisy) for m in chips[:2]],
                                      1.0)
    assert one_by_one[1].weights.tolist() == train_hardware(x, y, xt, yt, TrainConfig(epochs=1),
                                                            HardwareSpec("n", chips[1], noisy), 1.0).weights.tolist()


def test_batches_cover_every_chip_once_one_per_worker_at_most_the_cap():
    assert batches(20, 2) == [list(range(10)), list(range(10, 20))]
    assert batches(1, 2) == [[0]] and batches(3, 1) == [[0, 1, 2]]
    for n, w in ((40, 2), (200, 2), (7, 3), (17, 1)):
        groups = batches(n, w)
        assert [c for g in groups for c in g] == list(range(n))
        assert len(groups) >= min(w, n) and max(map(len, groups)) <= MAX_BATCH_CHIPS
        assert max(map(len, groups)) - min(map(len, groups)) <= 1


def test_distribution_counts():
    d = distribution([0.88, 0.85, 0.90, 0.60], 0.90)
    assert d["median_test_accuracy"] == pytest.approx(0.865) and d["n_within"] == 2
    assert d["p10_test_accuracy"] == pytest.approx(np.percentile([0.88, 0.85, 0.9, 0.6], 10))


@pytest.mark.parametrize("bad", [0, 201, 1.5, True])
def test_chips_range(bad):
    from circuits.errors import InputError

    with pytest.raises(InputError, match=r"chips: must be an integer in \[1, 200\]"):
        check_chips(bad)


def test_mismatched_extractions(ngspice_available, tmp_path):
    nominal, _ = load_or_extract(SPEC, cache=tmp_path)
    zero, _ = load_or_extract(ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49, mismatch_seed=5, mismatch=ZERO),
                              cache=tmp_path)
    a, _ = load_or_extract(ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49, mismatch_seed=1), cache=tmp_path)
    b, cached = load_or_extract(ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49, mismatch_seed=2), cache=tmp_path)
    assert not cached
    # zero coefficients: delvto = 0, mulu0 = 1 on every device, the nominal circuit
    np.testing.assert_allclose(zero.kernel_tables()[2], nominal.kernel_tables()[2], rtol=0, atol=1e-12)
    # two seeds: two different circuits, neither the nominal one
    assert np.max(np.abs(a.kernel_tables()[2] - b.kernel_tables()[2])) > 1e-3
    assert np.max(np.abs(a.kernel_tables()[2] - nominal.kernel_tables()[2])) > 1e-3
    # every feedback copy of a node is the same mismatched circuit: the bias writes agree
    assert a.meta["bias_copy_spread_A"] < 1e-3 * a.full_scale_A
    # cached by seed, nominal key unchanged
    assert cache_path(SPEC, tmp_path).name.count("_mc") == 0 and "_mc1_" in cache_path(
        ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49, mismatch_seed=1), tmp_path).name


def test_a_chip_without_mismatch_trains_as_the_nominal_run(ngspice_available, tmp_path):
    x, y, xt, yt = _data(n_train=80, n_test=40)
    cfg = TrainConfig(epochs=1)
    paper = get_preset("paper")
    nominal, _ = load_or_extract(SPEC, cache=tmp_path)

    def run(models):
        return train_hardware(x, y, xt, yt, cfg, HardwareSpec("chip", models, paper), W_MAX)

    ref = run(nominal)
    zero = train_chips(1, 0, ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49), lambda chips: [run(m) for m in chips],
                       ref.test_accuracy[-1], cache=tmp_path, mismatch_scale=0.0)
    row = zero["rows"][0]
    assert row["final_test_accuracy"] == ref.test_accuracy[-1]
    assert row["final_train_accuracy"] == ref.train_accuracy[-1]
    assert zero["distribution"]["n_within"] == 1


@pytest.mark.parametrize("argv", [["--chips", "2"], ["--hardware", "devices", "--chips", "2"],
                                  ["--hardware", "circuits", "--chips", "0"]])
def test_chips_refused_without_circuits_or_out_of_range(argv, capsys, tmp_path):
    from cosim.cli import main

    assert main(["train", *argv, "--epochs", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--chips" in err
    assert "--hardware circuits" in err or "[1, 200]" in err


@pytest.mark.parametrize("argv,flag", [(["--hardware", "circuits", "--mismatch-scale", "0.5"], "--mismatch-scale"),
                                       (["--hardware", "circuits", "--chips", "1", "--mismatch-scale", "4"],
                                        "--mismatch-scale")])
def test_mismatch_scale_needs_chips_and_its_range(argv, flag, capsys, tmp_path):
    from cosim.cli import main

    assert main(["train", *argv, "--epochs", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert flag in err and ("--chips" in err or "3" in err)


def test_mismatch_coefficients_scale_the_sweeps():
    from circuits.mismatch import MismatchModel

    base = MismatchModel().as_dict()
    assert dict(mismatch_coefficients(2.0)) == {k: 2 * v for k, v in base.items()}
    assert dict(mismatch_coefficients()) == base


def test_mismatch_parts_leave_the_other_circuit_nominal():
    from cosim.cosimulation.behavioural import build_netlist

    def instances(parts):
        spec = ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49, mismatch_seed=3, mismatch_parts=parts)
        lines = build_netlist(spec)[0].splitlines()
        return ({ln.split()[-1] for ln in lines if ln.startswith("xneuron ")},
                {ln.split()[-1] for ln in lines if ln.startswith("xfb_")})

    assert instances(("neuron", "feedback")) == ({"neuron__mc_xneuron"}, {"feedback__mc_xfb_0_0"})
    assert instances(("feedback",)) == ({"neuron"}, {"feedback__mc_xfb_0_0"})
    assert instances(("neuron",)) == ({"neuron__mc_xneuron"}, {"feedback"})
    from circuits.errors import InputError
    from cosim.circuit_training.chips import parse_mismatch_parts

    assert parse_mismatch_parts("feedback,neuron") == ("neuron", "feedback")
    with pytest.raises(InputError, match="mismatch_parts"):
        parse_mismatch_parts("opamp")


def test_mismatch_parts_needs_chips(capsys, tmp_path):
    from cosim.cli import main

    assert main(["train", "--hardware", "circuits", "--mismatch-parts", "neuron", "--epochs", "1",
                 "--out", str(tmp_path)]) == 2
    assert "--mismatch-parts" in capsys.readouterr().err
    assert main(["train", "--hardware", "circuits", "--chips", "1", "--mismatch-parts", "opamp", "--epochs", "1",
                 "--out", str(tmp_path)]) == 2
    assert "--mismatch-parts" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_chips_writes_the_distribution(tmp_path, monkeypatch, capsys, ngspice_available):
    import json

    from cosim.cli import main
    from tests._mnist import mnist_dir

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert main(["train", "--mnist", str(mnist_dir()), "--hardware", "circuits", "--chips", "1", "--seed", "3",
                 "--mismatch-scale", "0", "--epochs", "1", "--n-train", "100", "--n-test", "100", "--no-table",
                 "--w-max", "21.54153507143805",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "1 chips (seed 3, Pelgrom sigma x 0 on neuron+feedback): test accuracy median" in text
    summary = json.loads((out / "train.json").read_text())
    chips = summary["hardware"]["chips"]
    assert chips["distribution"]["n_chips"] == 1 and len(chips["rows"][0]["node_seeds"]) == 10
    # no mismatch: the chip is the nominal circuits run
    assert chips["rows"][0]["final_test_accuracy"] == summary["test_accuracy"][-1]
    assert chips["distribution"]["n_within"] == int(100 * abs(summary["test_accuracy"][-1]
                                                             - summary["hardware"]["ideal_test_accuracy"][-1]) <= 3)
    rows = (out / "chips.csv").read_text().splitlines()
    assert rows[0].startswith("chip,final_train_accuracy,final_test_accuracy") and len(rows) == 2
