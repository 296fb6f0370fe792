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
