"""Two knobs of the virtual ground in front of the current neuron: an input voltage noise for the ideal one
(``ReadPath.front_end_e_n_V_per_rtHz``, ``dwcosim cosim --front-end-noise``, sweep ``read__front_end_noise``: what
e_n a front end may have) and a current gain into the neuron with r_in sized for it (``ReadPath.neuron_gain``,
``--neuron-gain``, ``read__neuron_gain``): each simulated, and refused where it would change nothing."""

from __future__ import annotations

import json
import re

import numpy as np

import pytest

from circuits.errors import InputError
from cosim.cli import main
from cosim.cosimulation import harness
from cosim.cosimulation.read_path import (FRONT_END_NOISE_V_PER_RTHZ, ReadPath, column_conductance_per_sample,
                                          noise_density_A2_per_Hz)
from cosim.training.streams import load_golden, slice_stream


def test_the_read_path_takes_e_n_only_for_the_ideal_virtual_ground_and_in_range():
    read = ReadPath("norton", v_source_V=0.3, front_end="ideal_virtual_ground", noise=True,
                    front_end_e_n_V_per_rtHz=0.2e-9)
    assert read.e_n_V_per_rtHz("ideal_virtual_ground") == 0.2e-9
    assert ReadPath("norton", front_end="virtual_ground", v_source_V=0.3).e_n_V_per_rtHz("virtual_ground") == \
        FRONT_END_NOISE_V_PER_RTHZ["virtual_ground"]
    assert any("given a white input noise of 0.2 nV/rtHz" in s for s in read.idealisations("current"))
    for front_end in (None, "virtual_ground", "direct"):
        with pytest.raises(InputError, match="ideal_virtual_ground") as err:
            ReadPath("norton", v_source_V=0.3, front_end=front_end, noise=True, front_end_e_n_V_per_rtHz=1e-9)
        assert err.value.field == "front_end_e_n"
    with pytest.raises(InputError, match="front_end_e_n") as err:
        ReadPath("norton", front_end="ideal_virtual_ground", noise=True, front_end_e_n_V_per_rtHz=1e-6)
    assert "[0, 3.3e-08] V/rtHz" in str(err.value)


def test_the_given_e_n_sets_the_noise_the_column_node_gets(shared_engine):
    """Current neuron behind the ideal virtual ground, row gating, 0.3 V, 1 ns: the noise density is the column's
    4kT G_col plus (e_n G_col)^2 for the e_n given, and a louder front end raises y's error, seed for seed."""
    golden = load_golden()
    window = slice_stream(golden, 0, 12)
    runs = {}
    for e_n in (None, 2e-9):
        read = ReadPath("norton", v_source_V=0.3, front_end="ideal_virtual_ground", noise=True, row_gating=True,
                        front_end_e_n_V_per_rtHz=e_n)
        config = harness.CosimConfig(neuron="current_opfree", t_sample=1e-9, stop=12, read=read)
        runs[e_n], _ = harness.run_seeds(config, shared_engine, window, seeds=2)
    g = column_conductance_per_sample(window, True)
    notes = runs[2e-9][0].read_path["noise_model"]
    assert notes["front_end_e_n_V_per_rtHz"] == 2e-9
    assert notes["density_A2_per_Hz"] == pytest.approx(
        float(np.mean(noise_density_A2_per_Hz(g, "ideal_virtual_ground", None, 2e-9))), rel=1e-12)
    assert notes["density_A2_per_Hz"] > 100 * runs[None][0].read_path["noise_model"]["density_A2_per_Hz"]
    for quiet, loud in zip(runs[None], runs[2e-9]):
        assert loud.metrics["y"]["nrmse"] > quiet.metrics["y"]["nrmse"]


def test_cli_front_end_noise_is_simulated_and_refused_where_it_changes_nothing(tmp_path, capsys):
    base = ["cosim", "--neuron", "current", "--iterations", "0:4", "--read", "norton", "--v-source", "0.3"]
    # without noise it would change nothing; with another front end it is not that front end's noise
    assert main([*base, "--front-end", "ideal_virtual_ground", "--front-end-noise", "1n", "--out", str(tmp_path / "a")]) == 2
    assert "--front-end-noise: applies only with --noise" in capsys.readouterr().err
    assert main([*base, "--front-end", "virtual_ground", "--noise", "--front-end-noise", "1n",
                 "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "--front-end-noise: applies only with front_end = ideal_virtual_ground" in err and "Traceback" not in err
    assert main([*base, "--front-end", "ideal_virtual_ground", "--noise", "--front-end-noise", "1 volt",
                 "--out", str(tmp_path / "c")]) == 2
    assert "--front-end-noise" in capsys.readouterr().err
    assert not any((tmp_path / d).exists() for d in "abc")
    assert main([*base, "--front-end", "ideal_virtual_ground", "--noise", "--noise-seeds", "1", "--front-end-noise",
                 "1n", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "given a white input noise of 1 nV/rtHz" in out
    assert "a front end of the input noise it is given needs some: docs/results/front_end_floor bounds it" in out
    rp = json.loads((tmp_path / "d" / "results.json").read_text())["read_path"]
    assert rp["noise_model"]["front_end_e_n_V_per_rtHz"] == 1e-9


def test_the_read_ladder_gives_e_n_to_its_noise_step_only_and_the_gain_to_its_loaded_steps(tmp_path, capsys):
    out = tmp_path / "ladder"
    assert main(["cosim", "--neuron", "current", "--iterations", "0:4", "--read-ladder", "--front-end",
                 "ideal_virtual_ground", "--v-source", "0.3", "--noise-seeds", "1", "--front-end-noise", "0.5n",
                 "--neuron-gain", "2", "--out", str(out)]) == 0
    capsys.readouterr()
    noisy = json.loads((out / "norton_parasitics_noise" / "results.json").read_text())["read_path"]
    assert noisy["noise_model"]["front_end_e_n_V_per_rtHz"] == 0.5e-9
    quiet = json.loads((out / "norton_parasitics" / "results.json").read_text())["read_path"]
    assert "noise_model" not in quiet and not any("white input noise" in s for s in quiet["leaves_out"])
    # the neuron gain is the loaded steps' (the ideal step is the paper's source, which has no front end)
    assert noisy["neuron_gain"] == quiet["neuron_gain"] == 2.0
    assert "neuron_gain" not in json.loads((out / "ideal" / "results.json").read_text())["read_path"]


def test_the_sweep_target_sweeps_e_n_and_refuses_it_without_noise():
    from cosim.sweep.target_cosim import CosimTarget

    options = {"read": "norton", "front_end": "ideal_virtual_ground", "iterations": "0:3"}
    target = CosimTarget("current", {**options, "noise": True})
    assert target.param("read__front_end_noise").max == pytest.approx(33e-9)
    config = target._config({"read__front_end_noise": 1e-9})
    assert config.read.front_end_e_n_V_per_rtHz == 1e-9
    assert "--front-end-noise 1n" in target.render_command({"read__front_end_noise": 1e-9})
    with pytest.raises(InputError) as err:
        CosimTarget("current", options)._config({"read__front_end_noise": 1e-9})
    assert err.value.field == "read__front_end_noise"
    with pytest.raises(InputError) as err:
        CosimTarget("current", {"read": "norton", "noise": True, "iterations": "0:3"})._config(
            {"read__front_end_noise": 1e-9})
    assert err.value.field == "front_end_e_n"


# ------------------------------------------------------------------ the virtual ground's current gain into the neuron

def test_neuron_gain_needs_a_virtual_ground_and_a_range():
    for front_end in (None, "direct"):
        with pytest.raises(InputError, match="virtual_ground") as err:
            ReadPath("norton", v_source_V=0.3, front_end=front_end, neuron_gain=2.0)
        assert err.value.field == "neuron_gain"
    # the ideal virtual ground serves up to 32, the designed one (vg_front_end) up to 16; each refusal names its range
    for front_end, gain, allowed in (("ideal_virtual_ground", 33.0, "[1, 32]"), ("virtual_ground", 17.0, "[1, 16]")):
        with pytest.raises(InputError, match=re.escape(allowed)) as err:
            ReadPath("norton", v_source_V=0.3, front_end=front_end, neuron_gain=gain)
        assert err.value.field == "neuron_gain"
    assert ReadPath("norton", v_source_V=0.3, front_end="ideal_virtual_ground", neuron_gain=32.0).neuron_gain == 32.0
    read = ReadPath("norton", v_source_V=0.3, front_end="ideal_virtual_ground", neuron_gain=4.0)
    assert read.front_end_current_gain("current") == pytest.approx(4.0 * 1e-3 / 0.3, rel=1e-12)


def test_the_neuron_is_sized_for_the_gain_and_vg_front_end_delivers_it():
    """r_in falls as the gain rises (the input node swings as before); vg_front_end's mirror delivers k times the
    current into that r_in/k, with the same share of its output current (R_out falls as 1/k too)."""
    from circuits.blocks import vg_front_end as fe
    from circuits.blocks.current_neuron import R_IN_PER_W_MAX_OHM

    golden = load_golden()
    w_max = float(golden["w_max"])
    for front_end in ("ideal_virtual_ground", "virtual_ground"):
        for k in (1.0, 4.0):
            read = ReadPath("norton", v_source_V=0.3, front_end=front_end, neuron_gain=k)
            nv, _ = harness.block_values(harness.CosimConfig(neuron="current_opfree", read=read), golden)
            assert nv["r_in"] == pytest.approx(R_IN_PER_W_MAX_OHM * w_max / k, rel=1e-12)
    one, four = fe.cosim_overrides(0.3, w_max), fe.cosim_overrides(0.3, w_max, neuron_gain=4.0)
    assert four["r_load"] == pytest.approx(one["r_load"] / 4, rel=1e-12)
    assert four["mirror_ratio"] == pytest.approx(4 * one["mirror_ratio"], rel=1e-12)
    assert four["output_multiplier"] == pytest.approx(4 * one["output_multiplier"], rel=1e-12)
    assert four["i_step"] == one["i_step"]  # the column side is unchanged
    with pytest.raises(InputError) as err:
        fe.cosim_overrides(0.3, w_max, neuron_gain=0.5)
    assert err.value.field == "neuron_gain"


def test_the_gain_speeds_the_neurons_input_at_half_a_nanosecond(shared_engine):
    """current_opfree at 0.5 ns with parasitics behind the noiseless ideal virtual ground (row gating): the neuron's
    r_in c_in pole is 1.3 ns at gain 1; at gain 4 the write error falls (0.109 -> 0.089, docs/read_path.md)."""
    golden = load_golden()
    nrmse = {}
    for k in (1.0, 4.0):
        read = ReadPath("norton", v_source_V=0.3, front_end="ideal_virtual_ground", row_gating=True, parasitics=True,
                        neuron_gain=k)
        config = harness.CosimConfig(neuron="current_opfree", pulse="0.5ns", t_sample=0.5e-9, read=read)
        nrmse[k] = harness.run(config, shared_engine, stream=golden).metrics["i_write"]["nrmse"]
    assert nrmse[1.0] > 0.10 > nrmse[4.0]
    assert nrmse[1.0] - nrmse[4.0] > 0.015


def test_cli_and_sweeps_take_the_neuron_gain(tmp_path, capsys):
    from cosim.sweep.target_cosim import CosimTarget

    base = ["cosim", "--neuron", "current", "--iterations", "0:4", "--read", "norton", "--v-source", "0.3"]
    assert main([*base, "--neuron-gain", "2", "--out", str(tmp_path / "a")]) == 2  # the default front end: direct
    assert "--neuron-gain: applies only with front_end = virtual_ground or ideal_virtual_ground" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    assert main([*base, "--front-end", "ideal_virtual_ground", "--neuron-gain", "2", "--out", str(tmp_path / "b")]) == 0
    assert "front end ideal_virtual_ground, neuron gain 2, V_source 0.3 V" in capsys.readouterr().out
    assert json.loads((tmp_path / "b" / "results.json").read_text())["read_path"]["neuron_gain"] == 2.0
    target = CosimTarget("current", {"read": "norton", "front_end": "ideal_virtual_ground", "iterations": "0:3"})
    assert target._config({"read__neuron_gain": 4.0}).read.neuron_gain == 4.0
    assert "--neuron-gain 4" in target.render_command({"read__neuron_gain": 4.0})
