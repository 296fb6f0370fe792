"""Row gating on the loaded read path (``ReadPath.row_gating``, ``dwcosim cosim --row-gating``): each sample's
undriven rows are switched off the column, so G_col, its noise and the front ends follow the driven rows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from circuits.errors import InputError
from circuits.hardware import HardwareModel
from circuits.netlist import Op
from cosim.cli import main
from cosim.cosimulation import harness
from cosim.cosimulation.read_path import (ReadPath, build_read_path, column_conductance_per_sample,
                                          noise_density_A2_per_Hz, noise_waveform, virtual_ground_values)
from cosim.training.streams import load_golden, slice_stream, weights_per_sample


@pytest.fixture(scope="module")
def golden():
    return load_golden()


def test_gated_conductance_is_the_driven_rows_of_each_sample(golden):
    g = column_conductance_per_sample(golden, row_gating=True)
    hw = HardwareModel(golden["w_max"])
    x = np.asarray(golden["x_pixels"], float) / golden["pixel_scale"]
    np.testing.assert_allclose(g, hw.gated_column_conductance_S(weights_per_sample(golden), x), rtol=1e-15)
    full = column_conductance_per_sample(golden)
    share = (np.count_nonzero(x, axis=1) + 1) / 785
    # G_col is nearly proportional to the rows connected (the weights move a row's pair by < 1 %)
    np.testing.assert_allclose(g / full, share, rtol=0.05)
    assert 0.05 < share.min() < share.max() < 0.4 and g.max() / g.min() > 3  # it moves from sample to sample


def test_row_gating_needs_a_column_and_a_stream_with_inputs(golden):
    with pytest.raises(InputError) as err:
        ReadPath(row_gating=True)
    assert err.value.field == "row_gating"
    bare = {k: v for k, v in golden.items() if k != "x_pixels"}
    with pytest.raises(InputError, match="x_pixels") as err:
        column_conductance_per_sample(bare, row_gating=True)
    assert err.value.field == "row_gating"


@pytest.mark.parametrize("model", ["norton", "column"])
def test_a_load_gets_its_share_against_the_driven_rows_conductance(model, golden, tmp_path, shared_engine):
    """Op at one sample into 1 ohm: I_sc G_L / (G_L + G_col) with G_col the driven rows' (about 1.3 S against
    7.07 S), for the Norton source and for the column model whose undriven rows' cells are switched off."""
    one = slice_stream(golden, 7, 8)
    i_sc = float(one["I_read_A"][0])
    g_gated = float(column_conductance_per_sample(one, row_gating=True)[0])
    rp = build_read_path(ReadPath(model, row_gating=True), "current", one, 5e-9, 1e-10, tmp_path)
    text = "* gated column into 1 ohm\n" + "\n".join(rp.lines) + "\nvm col mid 0\nrl mid 0 1\n"
    share = float(np.ravel(shared_engine.run(text, [Op()])["i(vm)"])[0]) / i_sc
    assert share == pytest.approx(1.0 / (1.0 + g_gated), rel=1e-6 if model == "norton" else 1e-3)
    assert share > 2 * 1.0 / (1.0 + float(column_conductance_per_sample(one)[0]))
    assert rp.notes["row_gating"] is True


def test_the_noise_follows_each_samples_density():
    densities = np.tile([1e-20, 16e-20], 400)
    wave = noise_waveform(densities.size, 1e-9, densities, seed=2).values[:-1].reshape(densities.size, -1)
    ratio = np.std(wave[1::2]) / np.std(wave[0::2])
    assert ratio == pytest.approx(4.0, rel=0.03)
    # one density: the waveform it always gave
    np.testing.assert_array_equal(noise_waveform(5, 1e-9, 3e-20, 1).values, noise_waveform(5, 1e-9, 3e-20, 1).values)
    with pytest.raises(ValueError, match="one density per sample"):
        noise_waveform(4, 1e-9, densities[:3], seed=0)


def test_the_front_ends_are_set_for_the_gated_columns_mean_conductance(golden):
    base = ReadPath("norton", v_source_V=0.3, front_end="virtual_ground")
    gated = ReadPath("norton", v_source_V=0.3, front_end="virtual_ground", row_gating=True)
    a, b = virtual_ground_values(base, golden), virtual_ground_values(gated, golden)
    assert a["mirror_ratio"] != b["mirror_ratio"]
    nv, _ = harness.block_values(harness.CosimConfig(neuron="voltage", read=ReadPath("norton", row_gating=True)), golden)
    assert nv["g_col"] == pytest.approx(float(np.mean(column_conductance_per_sample(golden, True))), rel=1e-12)


def test_gated_noise_is_lower_for_the_same_seeds_and_reported(golden, shared_engine):
    """Current neuron behind the ideal virtual ground at 0.1 V, 1 ns per sample, 0.5 ns pulses, two seeds:
    gating lowers the read noise (sigma^2 by the share of rows driven) and with it y's error, seed for seed.
    The notes give the gated G_col and the mean of the per-sample densities."""
    window = slice_stream(golden, 0, 20)
    runs = {}
    for gating in (False, True):
        read = ReadPath("norton", v_source_V=0.1, front_end="ideal_virtual_ground", noise=True, row_gating=gating)
        config = harness.CosimConfig(neuron="current_opfree", t_sample=1e-9, stop=20, read=read)
        runs[gating], _ = harness.run_seeds(config, shared_engine, window, seeds=2)
    for plain, gated in zip(runs[False], runs[True]):
        assert gated.metrics["y"]["nrmse"] < plain.metrics["y"]["nrmse"]
    notes = runs[True][0].read_path
    g = column_conductance_per_sample(window, True)
    assert notes["g_col_S"]["mean"] == pytest.approx(float(g.mean()), rel=1e-12)
    assert notes["noise_model"]["density_A2_per_Hz"] == pytest.approx(
        float(np.mean(noise_density_A2_per_Hz(g, "ideal_virtual_ground", None))), rel=1e-12)
    assert "row gating" in runs[True][0].config.read.label()
    assert any("row gating with ideal switches" in s for s in runs[True][0].config.read.idealisations("current"))


def test_cli_row_gating_is_simulated_and_refused_without_a_column(tmp_path, capsys):
    assert main(["cosim", "--row-gating", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--row-gating: needs a column" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    args = ["cosim", "--neuron", "current", "--iterations", "0:5", "--read", "norton", "--front-end",
            "ideal_virtual_ground", "--v-source", "0.1"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--row-gating", "--out", str(tmp_path / "b")]) == 0
    capsys.readouterr()
    a, b = (json.loads((tmp_path / d / "results.json").read_text())["read_path"] for d in "ab")
    assert a["row_gating"] is False and b["row_gating"] is True
    assert b["g_col_S"]["mean"] < 0.4 * a["g_col_S"]["mean"]
    assert "row gating" in b["label"]
    decks = [sorted((tmp_path / d / "netlists").glob("*.cir")) for d in "ab"]
    assert decks[0] and [p.read_text() for p in decks[0]] != [p.read_text() for p in decks[1]]


def test_the_sweep_target_takes_row_gating(tmp_path):
    from cosim.sweep.target_cosim import CosimTarget

    target = CosimTarget("current", {"read": "norton", "front_end": "ideal_virtual_ground", "row_gating": True,
                                     "iterations": "0:3"})
    assert target.config.read.row_gating is True
    assert "--row-gating" in target.render_command({})
    with pytest.raises(InputError, match="true or false"):
        CosimTarget("current", {"read": "norton", "row_gating": "yes"})
    with pytest.raises(InputError) as err:
        CosimTarget("current", {"row_gating": True})
    assert err.value.field == "row_gating"


# ------------------------------------------------------------------ training with row gating

def test_training_sigma_per_sample_is_the_cosims_gated_conductance():
    """train --read-noise --row-gating: sigma_z per sample and node from the same G_col the co-simulation
    uses (HardwareModel.gated_column_conductance_S); without gating every sample has its column's sigma."""
    from cosim.circuit_training.read_noise import TrainingReadNoise
    from cosim.training.reference import SparseInputs
    from tests.test_hardware_loop import _data

    x, *_ = _data(n_train=30, n_test=5)
    inputs = SparseInputs.from_dense(x)
    rng = np.random.default_rng(5)
    W = rng.normal(0, 2, (785, 10))
    hw = HardwareModel(21.5)
    for fe in ("ideal_virtual_ground", "virtual_ground"):
        gated = TrainingReadNoise(0.3, 1e-9, "current_opfree", fe, row_gating=True)
        sigma, mean = gated.sigma_z_per_sample(W, inputs, 21.5)
        g = hw.gated_column_conductance_S(W.T[None, :, :], x[:, None, :])  # (n, 10)
        expected = np.sqrt(noise_density_A2_per_Hz(g, fe, None) / 2e-9) / (0.3 * hw.scale_S)
        np.testing.assert_allclose(sigma, expected, rtol=1e-12)
        assert mean == pytest.approx(float(expected.mean()), rel=1e-12)
        plain = TrainingReadNoise(0.3, 1e-9, "current_opfree", fe)
        s_all, m_all = plain.sigma_z_per_sample(W, inputs, 21.5)
        np.testing.assert_array_equal(s_all, np.tile(plain.sigma_z(W.sum(axis=0), 21.5), (30, 1)))
        assert m_all == float(plain.sigma_z(W.sum(axis=0), 21.5).mean())
        assert np.all(sigma < s_all)
    share = float(np.mean(np.diff(inputs.indptr))) / 785
    bound = TrainingReadNoise(0.3, 1e-9, "current_opfree", "ideal_virtual_ground", row_gating=True)
    described = bound.describe(21.5, inputs)
    assert described["row_gating"] is True and described["driven_row_share"] == pytest.approx(share, rel=1e-12)
    # the column's own noise goes as sqrt(G_col): sigma^2 falls by the share of rows driven
    ratio = described["sigma_z_at_zero_weights"] ** 2 / TrainingReadNoise(
        0.3, 1e-9, "current_opfree", "ideal_virtual_ground").sigma_z_at_zero_weights(21.5) ** 2
    assert ratio == pytest.approx(share, rel=1e-9)
    with pytest.raises(ValueError, match="give them"):
        bound.sigma_z_at_zero_weights(21.5)


def test_the_kernel_adds_each_samples_gated_noise():
    """W = 0 and a vanishing learning rate: z is the noise alone. The written dw^2 is the sum over samples of
    (eta lambda / 2)^2 sum_m x_m^2 E[(1 - y)^2 (1 - y^2)^2] at that sample's own sigma (10 nodes; quadrature,
    within 8 % over 6,000 draws); the ungated run writes what the whole column's sigma gives."""
    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.circuit_training.read_noise import TrainingReadNoise
    from cosim.devices.synapse import get_preset
    from cosim.training.reference import SparseInputs, TrainConfig
    from tests.test_hardware_loop import _data

    x, y, xt, yt = _data(n_train=600, n_test=20)
    cfg = TrainConfig(epochs=1, eta=1e-9)
    paper = get_preset("paper")
    w_max = 21.5415
    runs = {}
    for gating in (False, True):
        noise = TrainingReadNoise(0.1, 0.5e-9, "current", "ideal_virtual_ground", row_gating=gating)
        runs[gating] = train_hardware(x, y, xt, yt, cfg, HardwareSpec("n", None, paper, "0.5ns", noise), w_max)
    inputs = SparseInputs.from_dense(x)
    noise = TrainingReadNoise(0.1, 0.5e-9, "current", "ideal_virtual_ground", row_gating=True)
    sigma, mean = noise.sigma_z_per_sample(np.zeros((785, 1)), inputs, w_max)
    half = 0.5 * cfg.eta * cfg.lam

    def g(s):
        zq = np.linspace(-10 * s, 10 * s, 4001)
        yq = np.tanh(zq / 2)
        pdf = np.exp(-0.5 * (zq / s) ** 2) / (s * np.sqrt(2 * np.pi))
        return np.trapezoid(((1 - yq) ** 2) * (1 - yq ** 2) ** 2 * pdf, zq)

    expected = 10 * half ** 2 * float(np.sum(inputs.sumsq * np.array([g(s) for s in sigma[:, 0]])))
    assert runs[True].sumsq_dw_per_epoch[0] == pytest.approx(expected, rel=0.08)
    assert runs[True].sigma_z_per_epoch[0] == pytest.approx(mean, rel=1e-9)
    # the ungated column's larger sigma (1.38 against about 0.6) drives y into saturation, where (1 - y^2) and
    # with it the write vanish: it writes less, and its own sigma's quadrature says so
    assert runs[False].sumsq_dw_per_epoch[0] < 0.8 * runs[True].sumsq_dw_per_epoch[0]
    s_all = float(TrainingReadNoise(0.1, 0.5e-9, "current", "ideal_virtual_ground").sigma_z_at_zero_weights(w_max))
    assert runs[False].sumsq_dw_per_epoch[0] == pytest.approx(10 * half ** 2 * float(inputs.sumsq.sum()) * g(s_all),
                                                              rel=0.08)


def test_train_and_the_noise_table_take_row_gating(tmp_path, capsys):
    """--row-gating without --read-noise is refused by name; the table's cells train with it (tiny setup)."""
    from cosim.circuit_training.noise_table import grid

    assert main(["train", "--hardware", "circuits", "--row-gating", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--row-gating" in err and "give --read-noise" in err and not (tmp_path / "o").exists()
    cells = grid("current_opfree", (0.1, 0.3), (1e-9,), ("virtual_ground",), row_gating=True)
    assert all(c.row_gating for c in cells)
    assert not any(c.row_gating for c in grid("current_opfree", (0.3,), (1e-9,), ("virtual_ground",)))


def test_the_committed_gated_table_learns_in_every_cell_at_the_gated_sigma():
    """docs/results/read_noise_table/current_opfree_row_gating/: the same grid as the ungated table, trained with
    row gating. Every cell's sigma_z is the gated one recomputed from the training set; every cell is within 3
    points of the ideal, including 0.1 V at 0.5-1 ns, where the ungated table collapses to about 10 %."""
    from cosim.circuit_training.noise_table import table_markdown
    from cosim.circuit_training.read_noise import TrainingReadNoise
    from cosim.paths import gated_read_noise_table_path, read_noise_table_path
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs
    from tests._mnist import mnist_dir

    path = gated_read_noise_table_path("current_opfree")
    table = json.loads(path.read_text())
    plain = json.loads(read_noise_table_path("current_opfree").read_text())
    m = table["meta"]
    assert m["row_gating"] is True and "--row-gating" in m["command"] and m["epochs"] == 200
    assert (path.parent / "read_noise_table.md").read_text() == table_markdown(table)
    assert len(table["cells"]) == len(plain["cells"]) == 30
    assert all(c["points_below_ideal_noisy_read"] <= m["target_points"] for c in table["cells"])
    inputs = SparseInputs.from_dense(load_dataset(mnist_dir()).x_train)
    before = {(c["front_end"], c["v_source_V"], c["t_sample_s"]): c for c in plain["cells"]}
    for c in table["cells"]:
        noise = TrainingReadNoise(c["v_source_V"], c["t_sample_s"], "current_opfree", c["front_end"], row_gating=True)
        assert c["sigma_z_at_zero_weights"] == pytest.approx(noise.sigma_z_at_zero_weights(m["w_max"], inputs),
                                                             rel=1e-9)
        assert c["sigma_z_at_zero_weights"] < 0.5 * before[(c["front_end"], c["v_source_V"], c["t_sample_s"])][
            "sigma_z_at_zero_weights"]
    for t in (0.5e-9, 1e-9):
        assert before[("virtual_ground", 0.1, t)]["test_accuracy_noisy_read"] < 0.2
        assert next(c for c in table["cells"] if (c["front_end"], c["v_source_V"], c["t_sample_s"]) ==
                    ("virtual_ground", 0.1, t))["test_accuracy_noisy_read"] > 0.87


@pytest.mark.slow
def test_the_gated_column_equals_the_gated_norton_source_in_the_cosimulation(golden, shared_engine):
    """Voltage neuron on the recalibrated R_load path (its 1 ohm shares I_sc with G_col, so the gated G_col
    of each sample decides what it gets), 200 ns per sample, 6 samples: the 785-row column with its undriven
    rows switched off gives the gated Norton source's y and write (1 % of their span); a column that kept its
    undriven rows would load the 1 ohm with 7.07 S where the gain was set for the driven rows' 1.3 S."""
    window = slice_stream(golden, 0, 6)
    runs = {}
    for model, gating in (("norton", True), ("column", True), ("column", False)):
        read = ReadPath(model, row_gating=gating)
        runs[model, gating] = harness.run(harness.CosimConfig(neuron="voltage", t_sample=200e-9, stop=6, read=read),
                                          shared_engine, stream=window)
    fs = float(np.ptp([s["i_write_analytic_A"] for s in runs["norton", True].samples]))
    for key, scale in (("i_write_circuit_A", fs), ("y_circuit", 1.0)):
        a, b, c = (np.array([s[key] for s in runs[k].samples]) for k in (("norton", True), ("column", True),
                                                                          ("column", False)))
        assert np.max(np.abs(a - b)) <= 0.01 * scale, key
    y = [np.array([s["y_circuit"] for s in runs[k].samples]) for k in (("column", True), ("column", False))]
    assert np.max(np.abs(y[0] - y[1])) > 0.05  # gating changes what is simulated (each sample's own G_col)


def test_the_read_ladder_gates_its_loaded_steps_and_says_so(tmp_path, capsys):
    out = tmp_path / "ladder"
    assert main(["cosim", "--neuron", "current", "--iterations", "0:4", "--read-ladder", "--row-gating",
                 "--front-end", "ideal_virtual_ground", "--v-source", "0.1", "--noise-seeds", "1",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "  norton + row gating + parasitics + noise " in text
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == [
        "ideal", "norton_row_gating", "norton_row_gating_parasitics", "norton_row_gating_parasitics_noise"]
    steps = json.loads((out / "norton_row_gating" / "results.json").read_text())["read_path"]
    assert steps["row_gating"] is True and json.loads((out / "ideal" / "results.json").read_text())[
        "read_path"]["model"] == "ideal"
