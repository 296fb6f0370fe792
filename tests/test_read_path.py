"""The read path of the co-simulation (cosim.cosimulation.read_path, docs/read_path.md).

Tolerances: the Norton model equals the full 785-row column within 1 % (of full scale for
i_write, absolute for y) on the golden stream; a load on the Norton source gets
G_load/(G_load + G_col) of I_sc to 1e-6; the seeded noise's per-sample rms is sqrt(S/(2T)) to
within its statistical error (4 sigma).
"""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from circuits.blocks import rload_front_end
from circuits.device import BOLTZMANN_J_PER_K, SIMULATION_TEMPERATURE_K
from circuits.errors import InputError
from circuits.hardware import HardwareModel
from circuits.netlist import Op
from circuits.registry import get_block
from cosim.cli import main
from cosim.cosimulation import harness
from cosim.cosimulation.read_path import (C_CELL_F, N_ROWS, ReadPath, build_read_path, column_conductance_per_sample,
                                          noise_density_A2_per_Hz, noise_waveform)
from cosim.cosimulation.waveform import compare, unsettled_samples
from cosim.engines.errors import ConvergenceError
from cosim.training.streams import load_golden, slice_stream


@pytest.fixture(scope="module")
def golden():
    return load_golden()


def test_column_conductance_follows_the_weights_of_each_sample(golden):
    g = column_conductance_per_sample(golden)
    hw = HardwareModel(golden["w_max"])
    np.testing.assert_allclose(g, 2 * N_ROWS * hw.device.C_parallel_S + hw.scale_S * golden["sum_w"], rtol=1e-15)
    assert 7.0 < g.min() < g.max() < 7.1  # the window's weights move G_col by < 0.1 %


@pytest.mark.parametrize("load_ohm", [1.0, 646e3, 1e-6])
def test_a_load_on_the_norton_source_gets_its_share_and_the_column_gives_the_same(load_ohm, golden, tmp_path,
                                                                                 shared_engine):
    """Op at one sample: the load current is I_sc G_L/(G_L + G_col) (1 Ohm: about 1/8; 646 kOhm, the
    current neuron's input: 2e-7; 1 uOhm, a virtual ground: all of it), for both models."""
    one = slice_stream(golden, 7, 8)
    i_sc = float(one["I_read_A"][0])
    g_col = float(column_conductance_per_sample(one)[0])
    shares = {}
    for model in ("norton", "column"):
        rp = build_read_path(ReadPath(model), "current", one, 5e-9, 1e-10, tmp_path)
        text = "* load on the column\n" + "\n".join(rp.lines) + f"\nvm col mid 0\nrl mid 0 {load_ohm}\n"
        shares[model] = float(np.ravel(shared_engine.run(text, [Op()])["i(vm)"])[0]) / i_sc
    expected = (1 / load_ohm) / (1 / load_ohm + g_col)
    assert shares["norton"] == pytest.approx(expected, rel=1e-6)
    assert shares["column"] == pytest.approx(expected, rel=1e-3)


def test_the_column_model_gives_the_crossbar_blocks_current(golden, tmp_path, shared_engine):
    """The read path's column is written in read_path.py (its cells follow each sample's weights), not
    an instance of the crossbar block (fixed conductances); at one sample, shorted into 0 V, the two
    give the same current for the same weights and pixels (both eqs 3-4; the block is eq. 7 to 1e-8)."""
    from cosim.devices.crossbar_array import simulate
    from cosim.training.streams import weights_per_sample

    one = slice_stream(golden, 7, 8)
    weights = weights_per_sample(one)[0]
    x = np.asarray(one["x_pixels"], float)[0] / float(one["pixel_scale"])
    block = simulate(shared_engine, weights[None, :], x, float(one["w_max"]))
    rp = build_read_path(ReadPath("column"), "current", one, 5e-9, 1e-10, tmp_path)
    text = "* column shorted\n" + "\n".join(rp.lines) + "\nvm col 0 0\n"
    i_column = float(np.ravel(shared_engine.run(text, [Op()])["i(vm)"])[0])
    assert i_column == pytest.approx(float(block["I_spice_A"][0]), rel=1e-6)
    assert i_column == pytest.approx(float(one["I_read_A"][0]), rel=1e-6)


@pytest.mark.slow
def test_norton_equals_the_full_column_in_the_cosimulation(golden, shared_engine):
    """Voltage neuron on the recalibrated R_load path, 200 ns per sample (time to settle), 20 samples."""
    window = slice_stream(golden, 0, 20)
    runs = {m: harness.run(harness.CosimConfig(neuron="voltage", t_sample=200e-9, stop=20, read=ReadPath(m)),
                           shared_engine, stream=window) for m in ("norton", "column")}
    fs = float(np.ptp([s["i_write_analytic_A"] for s in runs["norton"].samples]))
    for key, scale in (("i_write_circuit_A", fs), ("y_circuit", 1.0)):
        a = np.array([s[key] for s in runs["norton"].samples])
        b = np.array([s[key] for s in runs["column"].samples])
        assert np.max(np.abs(a - b)) <= 0.01 * scale, key


def test_the_loaded_r_load_path_is_recalibrated(golden, shared_engine):
    """The column takes 7/8 of I_sc from the 1 Ohm R_load: uncorrected the voltage neuron misses
    (y NRMSE 0.7 at 200 ns per sample), recalibrated it nearly matches the ideal source."""
    runs = {}
    for fe in ("direct", "recalibrated"):
        read = ReadPath("norton", front_end=fe)
        runs[fe] = harness.run(harness.CosimConfig(neuron="voltage", t_sample=200e-9, read=read), shared_engine,
                               stream=golden)
    assert runs["direct"].metrics["y"]["nrmse"] > 0.5
    cal = runs["recalibrated"].read_path["calibration"]
    assert abs(cal["gain_error_pct"]) < 0.1 and abs(cal["residual_offset_V"]) < 1e-6
    # the rload_front_end block, its gain set for the window's G_col: the neuron's w_max x (1 + G_col R_load)
    g_col = runs["recalibrated"].read_path["g_col_S"]["mean"]
    nv = runs["recalibrated"].neuron_values
    assert runs["recalibrated"].config.neuron_block == "rload_front_end" and nv["g_col"] == pytest.approx(g_col)
    assert rload_front_end.neuron_w_max(nv) == pytest.approx(golden["w_max"] * (1 + g_col * 1.0))
    assert runs["recalibrated"].metrics["y"]["nrmse"] < 0.1


def test_parasitics_enter_the_circuit_and_change_the_result(golden, shared_engine):
    """c_in = 2 fF and c_load = 5 fF behind the ideal source slow the current neuron: i_write NRMSE
    0.0052 -> about 0.05 at 5 ns per sample."""
    plain = harness.run(harness.CosimConfig(neuron="current"), shared_engine, stream=golden)
    loaded = harness.run(harness.CosimConfig(neuron="current", read=ReadPath(parasitics=True)), shared_engine,
                         stream=golden)
    assert plain.metrics["i_write"]["nrmse"] < 0.01
    assert 0.03 < loaded.metrics["i_write"]["nrmse"] < 0.08
    more = harness.CosimConfig(neuron="current", read=ReadPath(parasitics=True), neuron_overrides={"c_in": "20f"})
    text, _ = harness.build_circuit(more, golden)
    assert "cin_n iin 0 20f" in text


def _netlist(config, stream, tmp_path):
    return harness.build_circuit(config, stream, tmp_path)[0]


@pytest.mark.parametrize("neuron, read", [("voltage", "ideal"), ("current", "ideal"), ("voltage", "norton")])
def test_every_parameter_cosim_accepts_changes_the_circuit_or_is_refused(neuron, read, golden, tmp_path):
    """Per neuron and feedback parameter: a different valid value changes the netlist, or is refused
    with an input error (nothing is echoed that the circuit never saw). On the loaded column the voltage
    neuron is rload_front_end; its g_col and v_source are the read path's, refused as neuron settings."""
    window = slice_stream(golden, 0, 3)
    base = harness.CosimConfig(neuron=neuron, stop=3, read=ReadPath(read, parasitics=True))
    reference = _netlist(base, window, tmp_path)
    nv, fv = harness.block_values(base, window)
    for which, block, values in (("neuron", get_block(base.neuron_block), nv), ("feedback", get_block("sgd_feedback"), fv)):
        for p in block.params:
            current = values[p.name]
            other = p.min if current != p.min else p.max
            config = dataclasses.replace(base, **{f"{which}_overrides": {p.name: other}})
            try:
                harness.refuse_ineffective_overrides(config, window)  # what the CLI and the sweep target run
                changed = _netlist(config, window, tmp_path)
            except InputError:
                continue  # refused: a testbench setting, no effect here, or a value the others do not allow
            assert changed != reference, f"{which} parameter {p.name} = {other} left the circuit unchanged"
    if read == "norton":
        assert base.neuron_block == "rload_front_end"
        for name in ("g_col", "v_source"):
            with pytest.raises(InputError, match=r"set by the co-simulation \(the read path"):
                harness.block_values(dataclasses.replace(base, neuron_overrides={name: 1.0}), window)


def test_read_path_options_change_the_circuit(golden, tmp_path):
    window = slice_stream(golden, 0, 3)

    def net(**read):
        return _netlist(harness.CosimConfig(neuron="voltage", t_sample=20e-9, stop=3, read=ReadPath(**read)), window,
                        tmp_path)

    variants = [net(), net(model="norton"), net(model="norton", v_source_V=0.1), net(model="norton", c_cell_F=2e-15),
                net(model="norton", front_end="direct"), net(model="column"), net(model="norton", noise=True)]
    assert len(set(variants)) == len(variants)
    assert f"ccol col 0 {2 * N_ROWS * C_CELL_F * 1e12:g}p" in variants[1]
    seeded = [net(model="norton", noise=True, noise_seed=s) for s in (0, 0, 1)]
    noise_file = Path(tmp_path) / "inoise.txt"
    assert noise_file.is_file() and seeded[0] == seeded[1]  # the card points at the same file
    a = noise_waveform(3, 20e-9, 1e-20, 0).values
    assert np.array_equal(a, noise_waveform(3, 20e-9, 1e-20, 0).values)
    assert not np.array_equal(a, noise_waveform(3, 20e-9, 1e-20, 1).values)


def test_noise_has_the_density_it_claims():
    """The per-sample mean of the noise current over T has rms sqrt(S/(2T)): what a sample sees."""
    g_col = 7.0657
    density = noise_density_A2_per_Hz(g_col, "direct", None)
    assert density == pytest.approx(4 * BOLTZMANN_J_PER_K * SIMULATION_TEMPERATURE_K * g_col)
    T, n = 5e-9, 4000
    wave = noise_waveform(n, T, density, seed=3)
    t, v = wave.corners()
    per_sample = [np.trapezoid(v[k * 25:(k + 1) * 25 + 1], t[k * 25:(k + 1) * 25 + 1]) / T for k in range(n)]
    expected = math.sqrt(density / (2 * T))  # 3.4 uA at 5 ns: the issue's ~17 uA is the 2.5 GHz figure
    assert expected == pytest.approx(3.42e-6, rel=0.01)
    # sinc-shaped interpolation passes a little more than 1/(2T): within 10 %, 4 sigma of the estimate
    assert np.std(per_sample) == pytest.approx(expected, rel=0.10)
    with_fe = noise_density_A2_per_Hz(g_col, "recalibrated", 1.0)
    assert with_fe > density * 1e3  # the chain's 15.3 nV/sqrt(Hz) across 8 S dominates the thermal noise


def test_noise_runs_are_seeded_and_reported_over_seeds(golden, shared_engine):
    config = harness.CosimConfig(neuron="current", stop=10, read=ReadPath("norton", noise=True, noise_seed=4))
    window = slice_stream(golden, 0, 10)
    runs, spread = harness.run_seeds(config, shared_engine, window, seeds=3)
    again = harness.run(config, shared_engine, stream=window)
    assert [s["y_circuit"] for s in again.samples] == [s["y_circuit"] for s in runs[0].samples]  # same seed
    assert [s["y_circuit"] for s in runs[1].samples] != [s["y_circuit"] for s in runs[0].samples]
    assert [r.read_path["noise_model"]["seed"] for r in runs] == [4, 5, 6]
    s = spread["i_write.nrmse"]
    assert s["n"] == 3 and s["min"] <= s["mean"] <= s["max"] and s["std"] > 0


def test_metrics_over_the_rms_and_median_relative_error():
    analytic = np.array([100.0, -0.4, -0.4, -0.4, 0.5])
    circuit = analytic + np.array([0.0, 0.1, 0.1, 0.1, 0.1])
    c = compare(circuit, analytic)
    assert c.nrmse == pytest.approx(np.sqrt(0.008) / 100.4)  # over the range: the small samples are hidden
    assert c.nrmse_rms == pytest.approx(np.sqrt(0.008) / np.sqrt(np.mean(analytic ** 2)))
    assert c.median_rel_error == pytest.approx(0.25)  # 0.1 / 0.4 on most samples


def test_an_output_that_has_not_started_moving_is_unsettled():
    """The old margin test called a flat (late) output settled; the sample's own target decides now."""
    T = 5e-9
    analytic = np.array([0.0, 1.0, 1.0, 1.0])
    late = np.array([0.0, 0.0, 1.0, 1.0])  # sample 1 still reads sample 0's value
    static = np.array([0.0, 1.03, 1.03, 1.03])  # 3 % static error, settled
    flat_margins = np.full(4, T)  # flat within each period
    assert list(unsettled_samples(flat_margins, late, analytic, T, 0.01, 0.05)) == [False, True, False, False]
    assert not unsettled_samples(flat_margins, static, analytic, T, 0.01, 0.05).any()
    moving = np.array([T, 0.0, T, T])
    assert list(unsettled_samples(moving, static, analytic, T, 0.01, 0.05)) == [False, True, False, False]


@pytest.mark.parametrize("argv, shown", [
    (["--v-source", "2"], "--v-source: must be a finite number in [0.0001, 0.5] V"),
    (["--read", "norton", "--c-cell", "1p"], "--c-cell: must be a finite number in [0, 2e-14] F"),
    (["--read", "norton", "--noise", "--noise-seed", "-1"], "--noise-seed: must be an integer"),
    (["--noise"], "--noise: needs a column"),
    (["--front-end", "direct"], "--front-end: needs a column"),
    (["--neuron", "current", "--read", "norton", "--front-end", "recalibrated"],
     "--front-end: 'recalibrated' is not a front end of the current neuron"),
    (["--set-neuron", "c_in=20f", "--neuron", "current"], "--set-neuron: c_in is a parasitic capacitance"),
    (["--set-neuron", "i_sweep=1u", "--neuron", "current"], "--set-neuron: i_sweep is a current_neuron testbench"),
    (["--set-feedback", "tb_t_hold=50n"], "--set-feedback: tb_t_hold is a sgd_feedback testbench"),
    (["--set-neuron", "a0_eff_macro=800"], "--set-neuron: a0_eff_macro = 800 does not change the co-simulated circuit"),
    (["--set-feedback", "x_scale_v=0.1"], "--set-feedback: x_scale_v = 0.1 does not change the co-simulated circuit"),
    (["--read", "norton", "--noise", "--iterations", "0:3", "--noise-seeds", "0"], "--noise-seeds: must be an integer"),
    (["--require-nrmse", "nan"], "--require-nrmse: must be a finite number"),
    # seeds, ladder and empty values: refused, never silently ignored
    (["--noise-seed", "3"], "--noise-seed: applies only with --noise (or --read-ladder)"),
    (["--read", "norton", "--noise-seeds", "2"], "--noise-seeds: applies only with --noise (or --read-ladder)"),
    (["--read-ladder", "--read", "column"], "--read: not with --read-ladder"),
    (["--read-ladder", "--parasitics"], "--parasitics: not with --read-ladder"),
    (["--read-ladder", "--noise"], "--noise: not with --read-ladder"),
    (["--v-source="], "--v-source: '' is not a number"),
    (["--read", "norton", "--c-cell="], "--c-cell: '' is not a number"),
    (["--t-sample="], "--t-sample: '' is not a number"),
    # a V_source the neuron cannot be sized for: the range it can, for this neuron and front end
    (["--neuron", "current", "--v-source", "0.3"],
     "--v-source: 300 mV: the current neuron can be sized for V_source 0.216 .. 43.1 mV only"),
    (["--read", "norton", "--v-source", "100u"],
     "--v-source: 0.1 mV: the voltage neuron with the recalibrated front end can be sized for V_source 0.27 .. 500 mV"),
    (["--neuron", "current", "--read", "norton", "--front-end", "virtual_ground", "--v-source", "50m"],
     "--v-source: 50 mV: the current neuron with the virtual_ground front end can be sized for V_source 81.7 .. 500 mV"),
    # what the co-simulation sets itself is not a setting
    (["--set-feedback", "n_inputs=2"], "--set-feedback: n_inputs is set by the co-simulation"),
    (["--set-feedback", "y_scale_v=0.2"], "--set-feedback: y_scale_v is set by the co-simulation"),
    (["--set-feedback", "i_write_per_dw_a=1u"], "--set-feedback: i_write_per_dw_a is set by the co-simulation"),
    (["--neuron", "current", "--set-neuron", "r_in=100k"], "--set-neuron: r_in is set by the co-simulation"),
    (["--set-neuron", "w_max=10"], "--set-neuron: w_max is set by the co-simulation"),
])
def test_bad_read_path_input_is_exit_2_and_writes_nothing(argv, shown, tmp_path, capsys):
    assert main(["cosim", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert shown in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_require_nrmse_exits_1_when_missed(tmp_path, capsys, ngspice_available):
    args = ["cosim", "--neuron", "current", "--iterations", "0:10", "--json"]
    assert main([*args, "--require-nrmse", "0.05", "--out", str(tmp_path / "a")]) == 0
    assert "PASS: i_write NRMSE" in capsys.readouterr().err
    assert main([*args, "--require-nrmse", "1e-6", "--out", str(tmp_path / "b")]) == 1
    assert "FAIL: i_write NRMSE" in capsys.readouterr().err
    data = json.loads((tmp_path / "b" / "results.json").read_text())
    assert data["read_path"]["label"] == "ideal"
    assert "crossbar as an ideal current source" in " ".join(data["read_path"]["leaves_out"])


@pytest.mark.slow
def test_read_ladder_writes_the_four_steps_side_by_side(tmp_path, capsys, ngspice_available):
    assert main(["cosim", "--neuron", "current", "--iterations", "0:10", "--read-ladder", "--noise-seeds", "2",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "read_ladder.json").read_text())
    labels = [row["label"] for row in data["ladder"]]
    assert labels == ["ideal", "norton", "norton + parasitics", "norton + parasitics + noise"]
    assert all(label in out for label in labels) and "what the ideal read path hides" in out
    assert data["ladder"][-1]["over_seeds"]["i_write.nrmse"]["n"] == 2
    assert (tmp_path / "read_ladder.png").read_bytes()[:4] == b"\x89PNG"
    for slug in ("ideal", "norton", "norton_parasitics", "norton_parasitics_noise"):
        assert (tmp_path / slug / "results.json").is_file()


def test_the_ideal_virtual_ground_bound_delivers_the_whole_column_current(golden, tmp_path, shared_engine):
    """Held at 0 V, the column gives its short-circuit current; the mirror scales it by 1 mV / V_source."""
    one = slice_stream(golden, 7, 8)
    read = ReadPath("norton", v_source_V=0.1, front_end="ideal_virtual_ground")
    rp = build_read_path(read, "current", one, 5e-9, 1e-10, tmp_path)
    assert rp.input_node == "fe_out"
    text = "* ideal virtual ground\n" + "\n".join(rp.lines) + "\nvm fe_out 0 0\n"
    i_neuron = float(np.ravel(shared_engine.run(text, [Op()])["i(vm)"])[0])
    assert i_neuron == pytest.approx(float(one["I_read_A"][0]), rel=1e-9)  # I_sc = 100 x I_read, / 100
    assert "an ideal virtual-ground front end" in " ".join(read.idealisations("current"))


@pytest.mark.parametrize("spec", sorted(Path(__file__).resolve().parents[1].glob("examples/sweeps/*.toml")),
                         ids=lambda p: p.stem)
def test_every_example_sweep_is_valid(spec, capsys):
    assert main(["sweep", str(spec), "--dry-run"]) == 0
    assert "all valid; nothing run" in capsys.readouterr().out


def test_the_virtual_ground_front_end_delivers_the_column_to_the_current_neuron(golden, shared_engine):
    """vg_front_end at V_source 0.3 V, norton column, 25 ns per sample (its 1 % settling into the
    neuron is about 20 ns): the current neuron matches the analytic write current again (0.005,
    where the direct connection gives 0.65)."""
    read = ReadPath("norton", v_source_V=0.3, front_end="virtual_ground")
    res = harness.run(harness.CosimConfig(neuron="current", t_sample=25e-9, read=read), shared_engine, stream=golden)
    assert res.metrics["i_write"]["nrmse"] < 0.02 and res.metrics["y"]["nrmse"] < 0.02
    assert res.read_path["front_end"] == "virtual_ground" and res.read_path["front_end_mirror_ratio"] > 0


def test_the_virtual_ground_refuses_the_papers_1mV(tmp_path, capsys):
    assert main(["cosim", "--neuron", "current", "--read", "norton", "--front-end", "virtual_ground",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert ("dwcosim cosim: error: --v-source: 1 mV: the current neuron with the virtual_ground front end can be "
            "sized for V_source 81.7 .. 500 mV only at this stream's w_max 21.54 (v_source = 0.001 V: the front end "
            "would need") in err
    assert "read the column at a larger V_source" in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("front_end, block", [("virtual_ground", "vg_front_end"), ("recalibrated", "rload_front_end")])
def test_the_front_end_noise_constant_is_the_blocks_measured_noise(front_end, block):
    from cosim.cosimulation.read_path import FRONT_END_NOISE_V_PER_RTHZ

    ref = json.loads((Path(__file__).resolve().parent / "reference" / f"{block}.json").read_text())
    measured = ref["metrics"]["noise_equivalent_voltage_10MHz_V_per_rtHz"]["value"]
    assert FRONT_END_NOISE_V_PER_RTHZ[front_end] == pytest.approx(measured, rel=0.01)


def test_an_override_equal_to_the_default_is_accepted(golden):
    """Effect is probed with other values in the parameter's place: a value equal to the default
    reaches the circuit and is accepted; one the circuit never sees is refused whatever its value."""
    window = slice_stream(golden, 0, 3)
    for value in ("50k", "60k"):  # current_neuron r_load: the default, and another
        harness.refuse_ineffective_overrides(
            harness.CosimConfig(neuron="current", stop=3, neuron_overrides={"r_load": value}), window)
    default = get_block("voltage_neuron").schema["a0_eff_macro"].default
    with pytest.raises(InputError, match="does not change the co-simulated circuit"):
        harness.refuse_ineffective_overrides(
            harness.CosimConfig(stop=3, neuron_overrides={"a0_eff_macro": default}), window)


def test_v_source_range_follows_the_neuron_and_front_end(golden):
    """The interval the blocks can be sized for (refined to 0.1 %): eq. 7's w_max / (V_source / 1 mV)
    within the current neuron's [0.5, 100] gives 0.2154 .. 43.08 mV at the golden w_max 21.54."""
    window = slice_stream(golden, 0, 3)
    w_max = float(window["w_max"])
    lo, hi = harness.v_source_range(harness.CosimConfig(neuron="current", stop=3), window)
    assert lo == pytest.approx(w_max / 100 * 1e-3, rel=2e-3) and hi == pytest.approx(w_max / 0.5 * 1e-3, rel=2e-3)
    bound = harness.CosimConfig(neuron="current", stop=3, read=ReadPath("norton", front_end="ideal_virtual_ground"))
    assert harness.v_source_range(bound, window) == pytest.approx((1e-4, 0.5))  # the bound rescales: all of it


def test_leaves_out_names_what_the_noise_model_omits():
    quiet = ReadPath().idealisations("voltage")
    assert "no read disturb of the domain walls by the read current" in quiet and "no noise" in quiet
    low = ReadPath("norton", noise=True).idealisations("voltage")
    assert "no tunnel shot noise" in low and any("1/f" in x for x in low)
    high = ReadPath("norton", v_source_V=0.3, noise=True, front_end="virtual_ground").idealisations("current")
    shot = next(x for x in high if x.startswith("no tunnel shot noise"))
    assert "above 2kT/q = 51.7 mV" in shot and "optimistic" in shot


class _FailsFirst:
    """An engine whose first transient stops without converging; later runs go to ``inner``."""

    def __init__(self, inner, failures: int = 1):
        self.inner, self.failures, self.circuits = inner, failures, []

    def run(self, circuit, analyses, timeout_s=120.0, **kwargs):
        self.circuits.append(circuit)
        if len(self.circuits) <= self.failures:
            raise ConvergenceError("simulation did not converge (timestep too small): time = 4.992e-08")
        return self.inner.run(circuit, analyses, timeout_s=timeout_s, **kwargs)


def test_a_transient_that_does_not_converge_is_retried_with_gear_and_says_so(golden, shared_engine, tmp_path):
    config = harness.CosimConfig(neuron="current", stop=4)
    window = slice_stream(golden, 0, 4)
    plain = harness.run(config, shared_engine, stream=window)
    assert plain.solver == {"method": "trap", "retried": False}
    engine = _FailsFirst(shared_engine)
    res = harness.run(config, engine, stream=window)
    assert len(engine.circuits) == 2 and ".options method=gear maxord=2" in engine.circuits[1]
    assert ".options method" not in engine.circuits[0]
    assert res.solver["retried"] and res.solver["method"] == "gear" and "4.992e-08" in res.solver["first_run"]
    # Gear's result is a result of the same circuit: close to trapezoidal's, and not the same numbers
    assert res.metrics["i_write"]["nrmse"] == pytest.approx(plain.metrics["i_write"]["nrmse"], abs=0.02)
    paths = harness.write_outputs(res, tmp_path)
    assert json.loads(paths[0].read_text())["solver"]["method"] == "gear"
    with pytest.raises(ConvergenceError, match="and again with .options method=gear"):
        harness.run(config, _FailsFirst(shared_engine, failures=2), stream=window)
