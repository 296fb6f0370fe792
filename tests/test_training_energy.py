"""Training energy by term (issue 14, docs/energy.md): the blocks' power measured by ngspice and
cached, the instance counts, the read term against a per-sample sum, energy.csv from the CLI."""

import csv
import json

import numpy as np
import pytest

from circuits.device import PAPER
from circuits.hardware import HardwareModel
from cosim.cosimulation import harness
from cosim.cosimulation import training_energy as te
from cosim.training.reference import TrainConfig, train
from cosim.training.streams import load_golden, slice_stream

N, EPOCHS = 120, 2


@pytest.fixture(scope="module")
def small_data():
    from cosim.training.mnist import load_dataset

    try:
        data = load_dataset(None, n_train=N, n_test=50, pixel_scale=255.0)
    except Exception as exc:  # noqa: BLE001 - MNIST is required for these tests
        pytest.fail(f"MNIST is needed (set MNIST_DIR): {exc}")
    return data


@pytest.fixture(scope="module")
def power(tmp_path_factory):
    return te.block_power_W("voltage", "0.5ns", 21.54153507143805, cache=tmp_path_factory.mktemp("power"))


def test_block_power_is_the_cosimulations_and_is_cached(power, tmp_path, shared_engine):
    # the voltage neuron draws what the co-simulation's transient integrates (1.63 mW at +-0.6 V)
    golden = load_golden()
    res = harness.run(harness.CosimConfig(neuron="voltage", stop=10), shared_engine, stream=slice_stream(golden, 0, 10))
    per_sample_W = res.energy["mean_power_W"]["neuron"]
    assert power["neuron_W"] == pytest.approx(per_sample_W, rel=0.01)
    assert 1.5e-3 < power["neuron_W"] < 1.8e-3 and 5e-3 < power["feedback_copy_W"] < 8e-3
    first = te.block_power_W("current", "5ns", 21.54153507143805, cache=tmp_path)
    again = te.block_power_W("current", "5ns", 21.54153507143805, cache=tmp_path)
    assert not first["cached"] and again["cached"]
    assert again["neuron_W"] == first["neuron_W"] and again["feedback_copy_W"] == first["feedback_copy_W"]
    assert len(list(tmp_path.glob("power_current_5ns_*.json"))) == 1


def test_breakdown_counts_the_instances_and_adds_up(small_data, power):
    result = train(small_data.x_train, small_data.y_train, config=TrainConfig(epochs=EPOCHS), evaluate=False)
    b = te.training_energy(result, power, "0.5ns", w_max=21.54153507143805)
    T = 0.5e-9
    per = b["per_epoch_J"]
    assert b["feedback_copies_per_node"] == 196  # ceil(784 / 4)
    np.testing.assert_allclose(per["neurons"], 10 * power["neuron_W"] * N * T, rtol=1e-12)
    np.testing.assert_allclose(per["feedback"], 10 * 196 * power["feedback_copy_W"] * N * T, rtol=1e-12)
    hw = HardwareModel(21.54153507143805, PAPER, 1.0)
    np.testing.assert_allclose(per["write"], hw.energy_from_sumsq_dw_J(result.sumsq_dw_per_epoch, "0.5ns"))
    np.testing.assert_allclose(per["total"], sum(per[t] for t in te.TRAIN_TERMS), rtol=1e-12)
    assert b["total_J"]["total"] == pytest.approx(sum(b["total_J"][t] for t in te.TRAIN_TERMS), rel=1e-12)
    assert set(b["assumptions"]) == set(te.TRAIN_TERMS) and b["leaves_out"]


def test_read_term_against_the_sum_over_every_sample(small_data, power):
    """The read term (each epoch's weights the mean of its first and last) against sum_k sum_n V^2 sum_m x_m^2 (C_nm + C_parallel) T
    with every sample's own weights, replayed with the same SGD (eqs 2, 10-12)."""
    cfg = TrainConfig(epochs=EPOCHS)
    result = train(small_data.x_train, small_data.y_train, config=cfg, evaluate=False)
    hw = HardwareModel(result.w_max, PAPER, cfg.lam)
    xa = np.concatenate([np.ones((N, 1)), np.asarray(small_data.x_train, float)], axis=1)
    Y = np.where(np.asarray(small_data.y_train)[:, None] == np.arange(10)[None, :], 1.0, -1.0)
    W = cfg.initial_weights(785)
    exact = np.zeros(EPOCHS)
    for e in range(EPOCHS):
        for i in cfg.epoch_order(e + 1, N):
            exact[e] += float(np.sum(hw.column_read_power_W(W, np.broadcast_to(xa[i, 1:], (10, 784))))) * 0.5e-9
            y = np.tanh(cfg.lam * (W @ xa[i]) / 2)
            W = W + np.outer(0.5 * cfg.eta * cfg.lam * (Y[i] - y) * (1 - y * y), xa[i])
    b = te.training_energy(result, power, "0.5ns")
    # measured: 0.55 % in the first epoch (the weights leave 0), 0.14 % in the second
    np.testing.assert_allclose(b["per_epoch_J"]["read"], exact, rtol=0.01)


def test_blocks_that_cannot_be_built_for_this_w_max_are_named(small_data):
    result = train(small_data.x_train[:20], small_data.y_train[:20], config=TrainConfig(epochs=1), evaluate=False)
    done, skipped = te.training_breakdowns(result, [("5ns", "current")], w_max=0.1)
    assert done == [] and "w_max" in skipped["5ns"] and "not computed" in skipped["5ns"]


def test_cli_train_writes_energy_csv(tmp_path, monkeypatch, capsys):
    from cosim.cli import main

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "t"
    assert main(["train", "--n-train", "300", "--n-test", "100", "--epochs", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    rows = list(csv.DictReader((out / "energy.csv").open()))
    data = json.loads((out / "energy.json").read_text())
    computed = [b["pulse"] for b in data["breakdowns"]]
    assert len(rows) == 2 * len(computed) and set(data["not_computed"]) | set(computed) == {"0.5ns", "5ns"}
    assert computed, data["not_computed"]
    for r in rows:
        parts = sum(float(r[f"e_{t}_J"]) for t in te.TRAIN_TERMS)
        assert float(r["e_total_J"]) == pytest.approx(parts, rel=1e-5)
        assert 0 <= float(r["train_accuracy"]) <= 1
    assert "feedback: 10 nodes x 196 sgd_feedback copies" in text and "leaves out: clocking" in text
    assert (out / "fig8_breakdown.png").stat().st_size > 0


def test_report_claims_rows_name_the_total_and_its_largest_term(small_data, power):
    from cosim.commands.demo import PAPER_CLAIMS, _energy_claim

    result = train(small_data.x_train, small_data.y_train, config=TrainConfig(epochs=1), evaluate=False)
    b = te.training_energy(result, power, "0.5ns", w_max=21.54153507143805)
    summary = {"energy_breakdown": {"0.5ns": {"total_J": b["total_J"], "per_synapse_J": b["per_synapse_J"]}},
               "energy_not_computed": {"5ns": "not computed: test"}}
    cell = _energy_claim(summary, "total_J")
    assert f"0.5ns: {b['total_J']['total']:.3g} J (feedback" in cell and "5ns: not computed: test" in cell
    assert f"write {b['per_synapse_J']['write']:.3g} J" in _energy_claim(summary, "per_synapse_J")
    assert "needs MNIST" in _energy_claim(None, "total_J")
    assert any(k.startswith("total energy per synapse") for k in PAPER_CLAIMS)


def test_a_failed_measurement_is_named_and_the_training_stands(small_data, tmp_path):
    from circuits.errors import SetupError

    class NoNgspice:
        def run(self, *a, **k):
            raise SetupError("ngspice not found (test)")

    result = train(small_data.x_train[:20], small_data.y_train[:20], config=TrainConfig(epochs=1), evaluate=False)
    done, skipped = te.training_breakdowns(result, [("0.5ns", "voltage")], w_max=21.54153507143805,
                                           engine=NoNgspice(), cache=tmp_path)
    assert done == [] and "could not be measured with ngspice" in skipped["0.5ns"]
    assert not list(tmp_path.iterdir())  # nothing cached
