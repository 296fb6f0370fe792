"""Energy of a co-simulation (issue 14, docs/energy.md): the transient's integral of v*i of every
supply against DC power x time in a static case, the parts against the total, the read-path
model's read power against the sum over the crossbar's cells."""

import json

import numpy as np
import pytest

from circuits.hardware import HardwareModel
from circuits.netlist import Op
from cosim.cosimulation import energy as energy_mod
from cosim.cosimulation import harness
from cosim.cosimulation.read_path import ReadPath
from cosim.training.streams import load_golden, slice_stream, weights_per_sample

N_STATIC = 6


@pytest.fixture(scope="module")
def golden():
    return load_golden()


def static_stream(golden, n: int = N_STATIC) -> dict:
    """n copies of the golden stream's first sample: every source constant, the weights unchanged."""
    s = slice_stream(golden, 0, n)
    for key in ("I_read_A", "V_read_V", "y", "Y", "z", "label", "sum_w"):
        s[key] = np.full(n, np.asarray(s[key])[0])
    s["dw_bias"] = np.zeros(n)
    s["i_write_bias_A"] = {p: np.full(n, np.asarray(v)[0]) for p, v in s["i_write_bias_A"].items()}
    s["x_pixels"] = np.repeat(np.asarray(s["x_pixels"])[:1], n, axis=0)
    return s


def dc_power_W(engine, config, stream, tmp_path) -> dict:
    """Per term, the DC power of the same circuit from an operating point (W): -V i of every source,
    i^2 R_write of the writes, and the read-path model's row power."""
    nv, fv = harness.block_values(config, stream)
    circuit, _, _, built = harness._build(config, stream, tmp_path, (nv, fv))
    op = engine.run(circuit, [Op()])
    p = dict.fromkeys(energy_mod.TERMS, 0.0)
    for src in built.sources:
        v = src.dc_V if src.dc_V is not None else float(np.ravel(op[f"v({src.node})"])[0])
        p[src.term] += -v * float(np.ravel(op[f"i({src.element})"])[0])
    p["write"] = sum(float(np.ravel(op[f"i({w})"])[0]) ** 2 * harness.R_WRITE_OHM for w in built.writes)
    p["feedback"] -= p["write"]
    w = weights_per_sample(stream)[0]
    x = np.asarray(stream["x_pixels"], float)[0] / float(stream["pixel_scale"])
    v_node = float(np.ravel(op[f"v({built.read_node})"])[0])
    i_sc = float(stream["I_read_A"][0]) * config.read.v_scale
    p_rows = float(HardwareModel(float(stream["w_max"])).column_read_power_W(w, x, config.read.v_source_V))
    p["read"] = p_rows - v_node * i_sc if config.read.loaded else p_rows + v_node * i_sc
    return p


@pytest.mark.parametrize("neuron, read", [("current", ReadPath()),
                                          ("current", ReadPath(model="norton", v_source_V=0.1,
                                                               front_end="virtual_ground"))],
                         ids=["ideal", "norton_virtual_ground"])
def test_static_case_integral_equals_dc_power_times_time(shared_engine, golden, tmp_path, neuron, read):
    config = harness.CosimConfig(neuron=neuron, stop=N_STATIC, read=read)
    stream = static_stream(golden)
    res = harness.run(config, shared_engine, stream=stream)
    p = dc_power_W(shared_engine, config, stream, tmp_path)
    T = config.t_sample_s
    for term in energy_mod.TERMS:
        e = np.array([s[energy_mod.COLUMNS[term]] for s in res.samples])
        expected = p[term] * T
        if expected == 0.0:
            assert np.all(e == 0.0), term
            continue
        # every sample, the first (from the operating point) included
        np.testing.assert_allclose(e, expected, rtol=0.01, err_msg=f"{term}: transient vs DC power x T")
    assert res.energy["per_sample_mean_J"]["neuron"] > 0 and res.energy["per_sample_mean_J"]["feedback"] > 0
    if read.front_end == "virtual_ground":
        assert p["front_end"] > 0


def test_parts_sum_to_the_total_and_the_outputs_carry_them(shared_engine, golden, tmp_path):
    config = harness.CosimConfig(neuron="current", stop=10)
    res = harness.run(config, shared_engine, stream=slice_stream(golden, 0, 10))
    for s in res.samples:
        parts = sum(s[energy_mod.COLUMNS[t]] for t in energy_mod.TERMS)
        assert s["e_total_J"] == pytest.approx(parts, rel=1e-12)
        assert s["e_write_J"] > 0 and s["e_read_J"] > 0
    e = res.energy
    assert sum(e["window_total_J"][t] for t in energy_mod.TERMS) == pytest.approx(e["window_total_J"]["total"],
                                                                                  rel=1e-12)
    assert e["per_sample_mean_J"]["total"] == pytest.approx(e["window_total_J"]["total"] / 10, rel=1e-12)
    # the feedback's supplies deliver the write energy: the supplies' mean currents account for it
    assert set(e["terms"]) == set(energy_mod.TERMS) and e["leaves_out"]
    assert e["write_eq15_J"]["window_total_J"] > 0
    harness.write_outputs(res, tmp_path)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["energy"]["window_total_J"]["total"] == pytest.approx(e["window_total_J"]["total"])
    header = (tmp_path / "samples.csv").read_text().splitlines()[0].split(",")
    assert all(c in header for c in energy_mod.COLUMNS.values())


def test_chunked_run_adds_up_the_windows(shared_engine, golden, tmp_path):
    config = harness.CosimConfig(neuron="current", stop=12)
    stream = slice_stream(golden, 0, 12)
    whole = harness.run(config, shared_engine, stream=stream)
    chunked = harness.run_chunked(config, shared_engine, stream, 6, tmp_path / "s.csv")
    for term in ("neuron", "feedback", "read", "total"):
        assert chunked.energy["window_total_J"][term] == pytest.approx(whole.energy["window_total_J"][term],
                                                                       rel=0.02), term


def test_long_streams_through_filesources_count_the_same_energy(shared_engine, golden, tmp_path, monkeypatch):
    """Over PWL_MAX_SAMPLES samples the stimuli are XSPICE filesources, which have no branch current of
    their own: a 0 V meter of the source's name carries it, so the stimulus energy (and everything
    else) is the PWL run's (a long `dwcosim cosim` failed on a missing i(vytgt) before)."""
    from cosim.cosimulation import stimulus

    config = harness.CosimConfig(neuron="current", stop=12)
    stream = slice_stream(golden, 0, 12)
    pwl = harness.run(config, shared_engine, stream=stream)
    monkeypatch.setattr(stimulus, "PWL_MAX_SAMPLES", 4)
    netlist, _ = harness.build_circuit(config, stream, tmp_path)
    assert "avytgt %vd([vytgt_fs 0])" in netlist and "\nvytgt ytgt vytgt_fs 0\n" in netlist
    files = harness.run(config, shared_engine, stream=stream, data_dir=tmp_path)
    for term in ("neuron", "feedback", "stimulus", "read", "total"):
        assert files.energy["window_total_J"][term] == pytest.approx(pwl.energy["window_total_J"][term],
                                                                     rel=1e-3), term
    # the filesource sets no breakpoints at the edges: the waveform differs a little (0.2 % here)
    assert files.metrics["i_write"]["nrmse"] == pytest.approx(pwl.metrics["i_write"]["nrmse"], rel=0.01)


def test_read_power_is_the_sum_over_the_cells(golden):
    hw = HardwareModel(float(golden["w_max"]))
    w = weights_per_sample(golden)[3]
    x = np.asarray(golden["x_pixels"], float)[3] / float(golden["pixel_scale"])
    v, v_col = 0.05, 2e-4
    xa = np.concatenate([[1.0], x])
    cells = hw.scale_S * w + hw.device.C_parallel_S  # eq. 3
    rows = v * xa
    explicit = np.sum(rows * (rows - v_col) * cells) + np.sum(-rows * (-rows - v_col) * hw.device.C_parallel_S)
    assert float(hw.column_read_power_W(w, x, v, v_col)) == pytest.approx(explicit, rel=1e-12)


def test_per_sample_integral_of_a_known_waveform():
    t = np.linspace(0.0, 4.0, 4001)
    p = 2.0 + np.where(t < 2.0, 0.0, 1.0)  # 2 W, then 3 W from t = 2
    np.testing.assert_allclose(energy_mod.per_sample_J(t, p, 1.0, 4), [2.0, 2.0, 3.0, 3.0], rtol=1e-3)


def test_energy_off_saves_only_the_metrics_vectors(golden):
    config = harness.CosimConfig(neuron="current", stop=5)
    on, _ = harness.build_circuit(config, slice_stream(golden, 0, 5))
    off, _ = harness.build_circuit(config, slice_stream(golden, 0, 5), energy=False)
    save_on = next(line for line in on.splitlines() if line.startswith(".save"))
    save_off = next(line for line in off.splitlines() if line.startswith(".save"))
    assert "i(vvdd_n)" in save_on.split() and "i(vvdd_f)" in save_on.split()
    assert "i(vvdd_n)" not in save_off.split() and set(save_off.split()) < set(save_on.split())


def test_the_numbers_docs_energy_md_quotes(shared_engine, golden):
    """docs/energy.md's first row (dwcosim cosim's default: voltage neuron, 0.5 ns, node 1, 0:50)."""
    res = harness.run(harness.CosimConfig(), shared_engine, stream=golden)
    e = res.energy["per_sample_mean_J"]
    documented = {"neuron": 8.13e-13, "feedback": 1.67e-12, "read": 3.7e-16, "stimulus": 1.05e-15,
                  "total": 2.484e-12}
    for term, value in documented.items():
        assert e[term] == pytest.approx(value, rel=0.02), term
    assert e["write"] == pytest.approx(2.16e-20, rel=0.05) and e["front_end"] == 0.0
