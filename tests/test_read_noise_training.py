"""Read noise in circuit-in-the-loop training (cosim.circuit_training.read_noise, noise_table; issue 19):
the z-referred noise is the co-simulation's per-sample rms over the signal, the kernels add it with that
sigma, and the commands refuse what they cannot model."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from circuits.device import BOLTZMANN_J_PER_K, SIMULATION_TEMPERATURE_K, W_MAX_GOLDEN
from circuits.errors import InputError
from circuits.hardware import HardwareModel
from cosim.circuit_training.loop import HardwareSpec, batchable, train_hardware
from cosim.circuit_training.read_noise import TrainingReadNoise, noise_only_write_nrmse, noisy_read_accuracy
from cosim.cosimulation.read_path import FRONT_END_NOISE_V_PER_RTHZ, noise_waveform
from cosim.devices.synapse import get_preset
from cosim.training.reference import SparseInputs, TrainConfig
from tests._mnist import mnist_dir
from tests.test_hardware_loop import _data, _toy_circuits

PAPER_DEV = get_preset("paper")
KT4 = 4 * BOLTZMANN_J_PER_K * SIMULATION_TEMPERATURE_K


def test_sigma_z_is_the_columns_rms_per_sample_over_the_signal_per_unit_z():
    hw = HardwareModel(W_MAX_GOLDEN)
    g0 = float(hw.column_conductance_S(0.0))
    bound = TrainingReadNoise(0.3, 1e-9, "current_opfree", "ideal_virtual_ground")
    expected = math.sqrt(KT4 * g0 / 2e-9) / (0.3 * hw.scale_S)
    assert bound.sigma_z(0.0, W_MAX_GOLDEN)[0] == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.3256, abs=1e-4)  # the number docs/hardware_loop.md quotes
    # the block's booster noise e_n across G_col dominates: (e_n G_col)^2 against 4kT G_col
    vg = TrainingReadNoise(0.3, 1e-9, "current_opfree")
    assert vg.front_end == "virtual_ground"
    e_n = FRONT_END_NOISE_V_PER_RTHZ["virtual_ground"]
    assert vg.sigma_z(0.0, W_MAX_GOLDEN)[0] == pytest.approx(
        math.sqrt((KT4 * g0 + (e_n * g0) ** 2) / 2e-9) / (0.3 * hw.scale_S), rel=1e-12)
    assert vg.describe(W_MAX_GOLDEN)["column_thermal_share"] < 1e-3
    # 1/V_source and 1/sqrt(T); the column's weight sum raises G_col, per node
    quieter = TrainingReadNoise(0.6 / 2, 4e-9, "current_opfree", "ideal_virtual_ground")
    assert quieter.sigma_z(0.0, W_MAX_GOLDEN)[0] == pytest.approx(expected / 2, rel=1e-12)
    s = bound.sigma_z(np.array([0.0, 50.0]), W_MAX_GOLDEN)
    g1 = float(hw.column_conductance_S(50.0))
    assert s[1] / s[0] == pytest.approx(math.sqrt(g1 / g0), rel=1e-12) and s[1] > s[0]
    # the voltage neuron's R_load path adds 4kT/R_load and e_n/R_load; a front end of another neuron is refused
    assert TrainingReadNoise(0.3, 1e-9, "voltage").front_end == "recalibrated"
    with pytest.raises(InputError, match="front_end"):
        TrainingReadNoise(0.3, 1e-9, "current", "recalibrated")


def test_the_cosims_noise_waveform_has_that_rms_per_sample():
    """The co-simulation's seeded noise source, averaged over each sample as the training's model
    assumes: sqrt(S / (2 T)) within 5 % (4,000 samples: 1.1 % standard error)."""
    t, dens = 1e-9, 1.2e-19
    wave = noise_waveform(4000, t, dens, seed=3)
    v = np.asarray(wave.values)
    n = 25
    per = np.array([(0.5 * v[k * n] + v[k * n + 1:(k + 1) * n].sum() + 0.5 * v[(k + 1) * n]) / n for k in range(4000)])
    assert per.std() == pytest.approx(math.sqrt(dens / (2 * t)), rel=0.05)


def test_the_kernel_adds_noise_of_that_sigma():
    """With W = 0 and a vanishing learning rate, z is the noise alone, and the written dw^2 is
    (eta lambda / 2)^2 E[(Y - y)^2 (1 - y^2)^2] per node and unit x^2, y = tanh(z / 2), z ~ N(0, sigma^2):
    the measured sum matches the quadrature within 8 % (6,000 draws); without noise it is exact."""
    x, y, xt, yt = _data(n_train=600, n_test=20)
    cfg = TrainConfig(epochs=1, eta=1e-9)
    noise = TrainingReadNoise(0.1, 0.5e-9, "current", "ideal_virtual_ground")
    sigma = float(noise.sigma_z(0.0, W_MAX_GOLDEN)[0])
    assert 1.3 < sigma < 1.5
    res = train_hardware(x, y, xt, yt, cfg, HardwareSpec("n", None, PAPER_DEV, "0.5ns", noise), W_MAX_GOLDEN)
    quiet = train_hardware(x, y, xt, yt, cfg, HardwareSpec("q", None, PAPER_DEV, "0.5ns"), W_MAX_GOLDEN)
    half = 0.5 * cfg.eta * cfg.lam
    sumsq_x = float(SparseInputs.from_dense(x).sumsq.sum())
    assert quiet.sumsq_dw_per_epoch[0] == pytest.approx(10 * half ** 2 * sumsq_x, rel=1e-9)
    zq = np.linspace(-10 * sigma, 10 * sigma, 20001)
    yq = np.tanh(zq / 2)
    pdf = np.exp(-0.5 * (zq / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))
    g = np.trapezoid(((1 - yq) ** 2) * (1 - yq ** 2) ** 2 * pdf, zq)
    assert res.sumsq_dw_per_epoch[0] == pytest.approx(10 * half ** 2 * sumsq_x * g, rel=0.08)
    assert res.sigma_z_per_epoch[0] == pytest.approx(sigma, rel=1e-6)
    assert quiet.sigma_z_per_epoch is None and quiet.test_accuracy_noisy_read is None


def test_noise_in_the_lazy_kernel_is_seeded_and_agrees_with_the_dense_one():
    x, y, xt, yt = _data()
    cfg = TrainConfig(epochs=2)
    noise = TrainingReadNoise(0.3, 1e-9, "current_opfree", "ideal_virtual_ground")
    spec = HardwareSpec("c", _toy_circuits(), PAPER_DEV, "0.5ns", noise)
    assert not batchable(spec)  # networks side by side would share the generator's draws
    a = train_hardware(x, y, xt, yt, cfg, spec, W_MAX_GOLDEN)
    b = train_hardware(x, y, xt, yt, cfg, spec, W_MAX_GOLDEN)
    dense = train_hardware(x, y, xt, yt, cfg, spec, W_MAX_GOLDEN, lazy=False)
    quiet = train_hardware(x, y, xt, yt, cfg, HardwareSpec("c", _toy_circuits(), PAPER_DEV), W_MAX_GOLDEN)
    assert np.array_equal(a.weights, b.weights) and a.test_accuracy_noisy_read == b.test_accuracy_noisy_read
    assert np.allclose(a.weights, dense.weights, rtol=0, atol=1e-9)  # the same draws in the same order
    assert np.max(np.abs(a.weights - quiet.weights)) > 1e-4


def test_noisy_read_accuracy_reads_each_image_once_through_the_noise():
    x, y, xt, yt = _data(n_train=20, n_test=400)
    inputs = SparseInputs.from_dense(xt)
    w = np.zeros((10, 785))
    w[:, 1:] = np.random.default_rng(1).normal(size=(10, 784))
    z = np.asarray(np.c_[np.ones(len(xt)), xt] @ w.T)
    labels = np.argmax(z, axis=1)  # a classifier that is right on every image without noise
    assert noisy_read_accuracy(w, inputs, labels, np.zeros(10), 0) == 1.0
    loud = noisy_read_accuracy(w, inputs, labels, np.full(10, 1e4), 0)
    assert loud < 0.3 and loud == noisy_read_accuracy(w, inputs, labels, np.full(10, 1e4), 0)


@pytest.mark.parametrize("argv, flag", [
    (["--hardware", "circuits", "--v-source", "0.3"], "--v-source"),
    (["--hardware", "circuits", "--t-sample", "1n"], "--t-sample"),
    (["--read-noise"], "--read-noise"),
    (["--hardware", "circuits", "--neuron", "current_opfree", "--read-noise", "--front-end", "direct"], "--front-end"),
    (["--hardware", "circuits", "--neuron", "current", "--read-noise", "--v-source", "0.05"], "--v-source"),
    (["--hardware", "circuits", "--neuron", "voltage", "--read-noise", "--front-end", "virtual_ground"],
     "--front-end"),
    (["--hardware", "circuits", "--read-noise", "--t-sample", "5"], "--t-sample"),
    (["--hardware", "devices", "--inference-v-source", "0.2"], "--inference-v-source"),
    (["--hardware", "devices", "--neuron", "current_opfree", "--read-noise", "--inference-v-source", "0.9"],
     "--inference-v-source"),
    (["--hardware", "devices", "--neuron", "current_opfree", "--read-noise", "--inference-v-source", "x"],
     "--inference-v-source"),
    (["--hardware", "circuits", "--neuron", "current_opfree", "--read-noise", "--chips", "2",
      "--inference-v-source", "0.1"], "--inference-v-source"),
])
def test_train_refuses_what_its_read_noise_cannot_model(argv, flag, tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "out"
    assert main(["train", *argv, "--out", str(out)]) == 2
    assert capsys.readouterr().err.count(flag) >= 1
    assert not out.exists()


@pytest.mark.parametrize("args, words", [
    (["--v-sources", "0.3,0.05"], "--v-sources"),
    (["--t-samples", "1n,x"], "--t-samples"),
    (["--front-ends", "virtual_ground,virtual_ground"], "--front-ends"),
    (["--set-feedback", "bogus=1"], "'bogus' is not a parameter of opfree_feedback"),
    (["--set-feedback", "w_st=1"], "w_st"),
])
def test_read_noise_table_refuses_bad_input_before_any_work(tmp_path, capsys, args, words):
    """A cell of the grid, or a feedback parameter, the table cannot run: exit 2, named, nothing written."""
    from cosim.cli import main

    out = tmp_path / "t"
    assert main(["read-noise-table", *args, "--out", str(out)]) == 2
    assert words in capsys.readouterr().err and not out.exists()


@pytest.mark.slow
def test_train_with_read_noise_and_the_table_on_mnist(tmp_path, ngspice_available):
    """Short runs on real MNIST through the extracted current_opfree circuits: the run with read noise
    carries it in train.json (and the energy counts its V_source and time per sample); the table has every
    cell, and the quiet bound beats the block's noisy front end at 1 ns."""
    from cosim.cli import main

    data = ["--mnist", str(mnist_dir()), "--n-train", "500", "--n-test", "500", "--epochs", "2",
            "--w-max", "21.5415"]
    out = tmp_path / "train"
    assert main(["train", *data, "--hardware", "circuits", "--neuron", "current_opfree", "--read-noise",
                 "--v-source", "0.5", "--t-sample", "2n", "--no-table", "--out", str(out)]) == 0
    summary = json.loads((out / "train.json").read_text())
    rn = summary["hardware"]["read_noise"]
    assert (rn["v_source_V"], rn["t_sample_s"], rn["front_end"]) == (0.5, 2e-9, "virtual_ground")
    assert len(rn["sigma_z_per_epoch"]) == 2 and 0 <= rn["test_accuracy_noisy_read"] <= 1
    assert "read noise" in summary["hardware"]["row"]
    energy = json.loads((out / "energy.json").read_text())
    text = json.dumps(energy)
    assert "V_source = 0.5 V" in text and "T = 2e-09 s" in text
    table_out = tmp_path / "table"
    assert main(["read-noise-table", *data, "--v-sources", "0.3", "--t-samples", "1n,200n", "--workers", "2",
                 "--out", str(table_out)]) == 0
    table = json.loads((table_out / "read_noise_table.json").read_text())
    assert len(table["cells"]) == 4 and table["noiseless"]["front_end"] is None
    cell = {(c["front_end"], c["t_sample_s"]): c for c in table["cells"]}
    assert cell[("ideal_virtual_ground", 1e-9)]["test_accuracy_noisy_read"] > \
        cell[("virtual_ground", 1e-9)]["test_accuracy_noisy_read"]
    assert cell[("virtual_ground", 1e-9)]["sigma_z_at_zero_weights"] == pytest.approx(22.25, rel=1e-3)
    for name in ("read_noise_table.csv", "read_noise_table.md", "read_noise_table.png"):
        assert (table_out / name).stat().st_size > 100
    assert "Leaves out" in (table_out / "read_noise_table.md").read_text()


def test_the_committed_tables_are_consistent_and_the_report_reads_them():
    """docs/results/read_noise_table/KIND/: every grid cell present, the markdown is the json's, and the
    report's line quotes the 0.3 V, 1 ns cell (the numbers docs/hardware_loop.md quotes)."""
    from cosim.circuit_training.noise_table import accuracy_summary, table_markdown
    from cosim.paths import read_noise_table_path

    tables = {}
    for kind in ("current_opfree", "current"):
        path = read_noise_table_path(kind)
        assert path is not None, kind
        table = tables[kind] = json.loads(path.read_text())
        m = table["meta"]
        assert m["neuron"] == kind
        assert len(table["cells"]) == len(m["front_ends"]) * len(m["v_sources_V"]) * len(m["t_samples_s"])
        assert (path.parent / "read_noise_table.md").read_text() == table_markdown(table)
        assert m["epochs"] == 200 and m["ideal_test_accuracy"] == pytest.approx(0.8889)
    table = tables["current_opfree"]
    line = accuracy_summary(table, 0.3, 1e-9)
    assert "virtual_ground at 0.3 V, 1 ns (sigma_z 22.3): 86.93 %" in line
    assert "not in the table" in accuracy_summary(table, 0.2, 1e-9)
    assert "no committed" in accuracy_summary(None, 0.3, 1e-9)


def test_noise_only_write_nrmse_on_the_golden_stream():
    """The read noise's own share of the co-simulation's i_write NRMSE, circuits ideal: 0 without noise, 0.10 at
    sigma_z 0.74 (docs/blocks/opfree_feedback.md quotes it: the realistic-read target needs sigma_z < 1, against
    22.3 at 0.3 V and 1 ns); small-sigma slope from the write's derivative."""
    from cosim.cosimulation.waveform import compare
    from cosim.paths import golden_path

    stream = json.loads(golden_path().read_text())
    z, Y = np.asarray(stream["z"]), np.asarray(stream["Y"])
    assert noise_only_write_nrmse(0.0, z, Y) == 0.0
    assert noise_only_write_nrmse(0.74, z, Y) == pytest.approx(0.0976, rel=0.03)
    values = [noise_only_write_nrmse(s, z, Y, draws=100) for s in (0.1, 0.3, 0.5, 1.0)]
    assert values == sorted(values)
    # first order: the error is the write's slope dw/dz times the noise
    y = np.tanh(z / 2)
    slope = (-(1 - y ** 2) / 2) * (1 - y ** 2) + (Y - y) * (-2 * y) * (1 - y ** 2) / 2
    exact = (Y - y) * (1 - y ** 2)
    first_order = 0.01 * np.sqrt(np.mean(slope ** 2)) / np.ptp(exact)
    assert noise_only_write_nrmse(0.01, z, Y) == pytest.approx(first_order, rel=0.05)
    assert compare(exact, exact).nrmse == 0.0
    with pytest.raises(InputError, match="sigma_z"):
        noise_only_write_nrmse(-1.0, z, Y)



def test_training_takes_the_ideal_virtual_grounds_given_noise(tmp_path, capsys):
    """train --read-noise --front-end ideal_virtual_ground --front-end-noise: the noise the co-simulation's
    --front-end-noise gives (same density formula), refused with another front end or without --read-noise."""
    from circuits.errors import InputError
    from cosim.circuit_training.read_noise import TrainingReadNoise
    from cosim.cli import main
    from cosim.cosimulation.read_path import noise_density_A2_per_Hz

    quiet = TrainingReadNoise(0.063, 0.5e-9, "current_opfree", "ideal_virtual_ground")
    given = TrainingReadNoise(0.063, 0.5e-9, "current_opfree", "ideal_virtual_ground", front_end_e_n_V_per_rtHz=0.69e-9)
    assert given.density_A2_per_Hz(7.0) == pytest.approx(
        noise_density_A2_per_Hz(7.0, "ideal_virtual_ground", None, 0.69e-9), rel=1e-12)
    # the budget's learning point (docs/results/node_budget): sigma_z about 31.5, the noisiest cell that learned
    assert 28 < given.sigma_z_at_zero_weights(21.5415) < 35 < 100 * quiet.sigma_z_at_zero_weights(21.5415)
    assert given.describe(21.5415)["front_end_e_n_V_per_rtHz"] == 0.69e-9
    assert any("given a white input noise of 0.69 nV/rtHz" in s for s in given.idealisations())
    with pytest.raises(InputError) as err:
        TrainingReadNoise(0.3, 1e-9, "current_opfree", "virtual_ground", front_end_e_n_V_per_rtHz=1e-9)
    assert err.value.field == "front_end_noise"
    assert main(["train", "--hardware", "circuits", "--front-end-noise", "1n", "--out", str(tmp_path / "a")]) == 2
    assert "--front-end-noise: sets the column's read noise in training: give --read-noise" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()


def test_read_noise_table_set_feedback_reaches_the_extraction(tmp_path, capsys, monkeypatch):
    """The overrides are the extraction's (the spec its cache key hashes), not only words in the table."""
    from circuits.errors import InputError
    from cosim.cli import main
    from cosim.cosimulation import behavioural

    seen = []

    def capture(spec, **kwargs):
        seen.append(spec)
        raise InputError("captured", "set_feedback")

    monkeypatch.setattr(behavioural, "load_or_extract", capture)
    assert main(["read-noise-table", "--mnist", str(mnist_dir()), "--n-train", "200", "--n-test", "100", "--epochs",
                 "1", "--set-feedback", "input_stage=1", "--set-feedback", "w_st=2u", "--v-sources", "0.3",
                 "--t-samples", "1n", "--out", str(tmp_path / "t")]) == 2
    assert seen and seen[0].feedback_overrides == (("input_stage", "1"), ("w_st", "2u"))
    assert "captured" in capsys.readouterr().err


def test_the_committed_table_of_the_1ns_steering_point():
    """docs/results/read_noise_table/current_opfree_fast/: the grid for the input-NRMSE study's last step, extracted
    with the feedback its committed training has; at 1 ns and 0.3 V the block's front end learns within 3 points."""
    from cosim.circuit_training.noise_table import table_markdown
    from cosim.paths import committed_path, read_noise_table_path

    path = read_noise_table_path("current_opfree_fast")
    assert path is not None
    table = json.loads(path.read_text())
    m = table["meta"]
    trained = json.loads(committed_path("docs", "results", "steering_training", "fast", "train.json").read_text())
    assert m["feedback_overrides"] == trained["hardware"]["feedback_overrides"] and m["neuron"] == "current_opfree"
    assert len(table["cells"]) == len(m["front_ends"]) * len(m["v_sources_V"]) * len(m["t_samples_s"])
    assert (path.parent / "read_noise_table.md").read_text() == table_markdown(table)
    assert table["noiseless"]["test_accuracy"] == pytest.approx(trained["test_accuracy"][-1])
    cell = {(c["front_end"], c["v_source_V"], c["t_sample_s"]): c for c in table["cells"]}
    assert cell[("virtual_ground", 0.3, 1e-9)]["points_below_ideal_noisy_read"] < 3.0
    assert cell[("virtual_ground", 0.3, 0.5e-9)]["points_below_ideal_noisy_read"] > 3.0


def test_inference_accuracy_is_the_mean_of_its_draws():
    from cosim.circuit_training.read_noise import inference_accuracy, inference_read

    x, y, xt, yt = _data(n_train=20, n_test=300)
    inputs = SparseInputs.from_dense(xt)
    w = np.zeros((10, 785))
    w[:, 1:] = np.random.default_rng(2).normal(size=(10, 784))
    labels = np.argmax(np.asarray(np.c_[np.ones(len(xt)), xt] @ w.T), axis=1)
    noise = TrainingReadNoise(0.3, 1e-9, "current_opfree", "ideal_virtual_ground")
    quiet = inference_read(noise, 0.01)
    sigma = quiet.sigma_z_per_sample(w.T, inputs, W_MAX_GOLDEN)[0]
    got = inference_accuracy(w, inputs, labels, quiet, W_MAX_GOLDEN, 4, draws=3)
    each = [noisy_read_accuracy(w, inputs, labels, sigma, 4 + k) for k in range(3)]
    assert got == {"accuracy": pytest.approx(np.mean(each), abs=1e-15), "spread": pytest.approx(np.std(each))}
    assert quiet.v_source_V == 0.01 and (quiet.front_end, quiet.t_sample_s) == (noise.front_end, noise.t_sample_s)
    with pytest.raises(InputError, match="inference_v_source"):
        inference_read(noise, 0.0)


def test_train_classifies_through_the_inference_read_it_is_given(tmp_path, capsys):
    """train --read-noise --inference-v-source: the learned weights classified through the same read at the other
    V_source. At the learning read's own V_source it agrees with the loop's one draw; through a 20x quieter read it
    is near the stored weights' noiseless accuracy and above the noisy one."""
    from cosim.circuit_training.read_noise import INFERENCE_DRAWS
    from cosim.cli import main

    base = ["train", "--mnist", str(mnist_dir()), "--n-train", "500", "--n-test", "1000", "--epochs", "3",
            "--w-max", "21.5415", "--hardware", "devices", "--device-preset", "paper", "--neuron", "current_opfree",
            "--read-noise", "--front-end", "ideal_virtual_ground", "--v-source", "0.02", "--no-table"]
    runs = {}
    for v in ("0.02", "0.4"):
        out = tmp_path / v
        assert main([*base, "--inference-v-source", v, "--out", str(out)]) == 0
        runs[v] = json.loads((out / "train.json").read_text())
        assert "classified through the same read at V_source" in capsys.readouterr().out
    same, quiet = runs["0.02"]["hardware"]["read_noise"], runs["0.4"]["hardware"]["read_noise"]
    assert same["sigma_z_per_epoch"] == quiet["sigma_z_per_epoch"]  # the learning read is the same run
    assert same["inference_read"]["sigma_z_at_zero_weights"] == pytest.approx(same["sigma_z_at_zero_weights"])
    assert quiet["inference_read"]["sigma_z_at_zero_weights"] == pytest.approx(same["sigma_z_at_zero_weights"] / 20)
    assert same["inference_read"]["draws"] == INFERENCE_DRAWS and same["inference_read"]["v_source_V"] == 0.02
    assert abs(same["inference_read"]["accuracy"] - same["test_accuracy_noisy_read"]) < 0.03
    noiseless = runs["0.4"]["test_accuracy"][-1]
    assert quiet["inference_read"]["accuracy"] > same["inference_read"]["accuracy"] + 0.02
    assert abs(quiet["inference_read"]["accuracy"] - noiseless) < 0.02
