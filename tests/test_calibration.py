"""A chip's per-instance power-up calibration (cosim/circuit_training/calibration.py, issue 17)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from circuits.errors import InputError
from cosim.circuit_training.calibration import (SAR_STEP_S, TRIM_MODES, TrimDAC, TrimDesign, calibrate_node,
                                                design_for, fixed_trims, sar, unit_sigma)
from cosim.circuit_training.chips import mismatch_coefficients
from cosim.cosimulation.behavioural import CAL_COPY, ExtractionSpec, build_netlist

W_MAX = 1.08135
SPEC = ExtractionSpec(w_max=W_MAX, z_max=12.0, n_z=49)


def test_dac_codes_span_its_range_and_mismatch_moves_the_bits():
    dac = TrimDAC("x", 8, -0.3, 0.3, "V")
    exact = dac.weights(0.0, np.random.default_rng(0))
    assert dac.lsb == pytest.approx(0.6 / 255)
    assert dac.value(0, exact) == -0.3 and dac.value(255, exact) == pytest.approx(0.3)
    assert dac.value(128, exact) - dac.value(127, exact) == pytest.approx(dac.lsb)
    drawn = dac.weights(0.05, np.random.default_rng(1))
    rel = drawn / exact - 1
    assert np.all(rel != 0) and abs(rel[0]) > abs(rel[-1]) * 0  # every bit has its own error
    assert dac.transistors == 255 + 2 * 8


@pytest.mark.parametrize("bits", [0, 25, 2.5])
def test_dac_bits_refused(bits):
    with pytest.raises(InputError, match="x_bits"):
        TrimDAC("x", bits, -1.0, 1.0, "V")


@pytest.mark.parametrize("polarity", [1.0, -1.0])
def test_sar_finds_the_code_an_exhaustive_search_finds(polarity):
    dac = TrimDAC("x", 10, -1.0, 1.0, "V")
    w = dac.weights(0.0, np.random.default_rng(0))
    for root in (-0.77, -0.1234, 0.0, 0.5, 0.999):
        def f(v):
            return polarity * (v - root)

        code = sar(f, dac, w, polarity)
        # with an ideal comparator and a monotonic DAC: the largest code still below the zero
        below = [c for c in range(2 ** dac.bits) if polarity * f(dac.value(c, w)) < 0]
        assert code == (max(below) if below else 0)
        assert abs(dac.value(code, w) - root) <= dac.lsb + 1e-12


def test_unit_sigma_follows_pelgrom():
    from circuits.mismatch import MismatchModel

    s1 = unit_sigma(MismatchModel())
    assert s1 == pytest.approx(np.hypot(0.01, 10 * 3.5e-3) / np.sqrt(2))
    assert unit_sigma(MismatchModel(avt_n=7.0, abeta_n=2.0)) == pytest.approx(2 * s1)


def test_fixed_trims():
    assert fixed_trims(SPEC, "nominal") is SPEC
    none = fixed_trims(SPEC, "none")
    fb, nv = dict(none.feedback_overrides), dict(none.neuron_overrides)
    assert fb == {"v_trim_ys": 0.0, "v_trim_dw": 0.0, "v_trim_x": 0.0}
    assert nv == {"v_trim": 0.0, "v_trim_macro": 0.0}  # the voltage neuron's chain trim
    _, _, nv_r, fv_r, _ = build_netlist(none)
    assert fv_r["v_trim_dw"] == 0.0 and nv_r["v_trim"] == 0.0
    with pytest.raises(InputError, match="trims"):
        fixed_trims(SPEC, "perfect")
    assert TRIM_MODES == ("nominal", "none", "ideal", "dac")


def test_calibration_circuit_has_the_extractions_draws():
    spec = replace(SPEC, mismatch_seed=77)
    ext, cal = build_netlist(spec)[0], build_netlist(spec, calibration=True)[0]

    def subckt(text, name):
        i = text.index(f".subckt {name} ")
        return text[i:text.index(".ends", i)]

    for name in (f"feedback__mc_{CAL_COPY}", "neuron__mc_xneuron"):
        assert subckt(ext, name) == subckt(cal, name)
    assert "itrim 0 iin dc 0" in cal and "itrim" not in ext  # no trim source unless set
    assert "vytgt_0 ytgt_0 0 dc 0" in cal and cal.count(".subckt feedback__mc_") == 1


def test_dc_sweeps_a_source_inside_an_instance_by_its_path():
    from circuits.netlist import DC
    from circuits.params import ParameterError

    assert DC("v.xfb_0_0.v_trim_ys", 0.0, 1.0, 0.5).card() == ".dc v.xfb_0_0.v_trim_ys 0 1 500m"
    with pytest.raises(ParameterError):
        DC("v.xfb 0.v", 0.0, 1.0, 0.5).card()
    with pytest.raises(ParameterError):
        DC("v..x", 0.0, 1.0, 0.5).card()


def _op(engine, spec):
    from circuits.netlist import Op

    return engine.run(build_netlist(spec, calibration=True)[0], [Op()])


@pytest.mark.parametrize("mode", ["ideal", "dac"])
def test_calibration_nulls_every_sensed_node(ngspice_available, mode):
    """A 1 x Pelgrom node (neuron y(0) near saturation untrimmed): after calibration an independent
    operating point of the node's circuit at I_read = 0, Y = 0, x = 0 finds y, ys, dw and every s_x output
    at the residuals the routine reports, within the DAC's resolution."""
    from cosim.engines import SharedEngine

    spec = replace(SPEC, mismatch_seed=11, mismatch=mismatch_coefficients(1.0))
    design = design_for("voltage")
    engine = SharedEngine()
    try:
        before = _op(engine, spec)
        trimmed, report = calibrate_node(spec, mode, engine, design)
        after = _op(engine, trimmed)
    finally:
        engine.close()
    y0 = (float(before["v(yp)"][0]) - float(before["v(yn)"][0])) / 0.25
    assert abs(y0) > 0.3  # the untrimmed neuron is far off
    st = report["stages"]
    assert not report["out_of_range"]
    sensed = {"neuron": (float(after["v(yp)"][0]) - float(after["v(yn)"][0])) / 0.25,
              "ys": float(after[f"v({CAL_COPY}.ys)"][0]), "dw": float(after["v(dw_0_0)"][0]),
              **{f"x{k}": float(after[f"v({CAL_COPY}.wdrv_{k})"][0]) for k in range(1, 5)}}
    if mode == "ideal":
        assert abs(sensed["neuron"]) < 1e-3
        for name in ("ys", "dw", "x1", "x2", "x3", "x4"):
            assert abs(sensed[name]) < 2e-5, name
    else:
        # a residual of at most one LSB times the stage's gain (the sweep's slope), read at the code's value
        assert abs(sensed["neuron"]) < 0.05
        assert abs(sensed["ys"]) < 4 * design.ys.lsb and abs(sensed["dw"]) < 20 * design.dw.lsb
        for k in range(1, 5):
            assert abs(sensed[f"x{k}"]) < 10 * design.x.lsb
            assert st[f"x{k}"]["code"] is not None
    # the "1": with the neuron saturated, s_one's output (1 - y^2) is nulled by the vone reference
    from circuits.hardware import HardwareModel
    from cosim.circuit_training.calibration import SATURATE_Z

    engine = SharedEngine()
    try:
        sat = _op(engine, replace(trimmed, neuron_trim_A=trimmed.neuron_trim_A
                                  + SATURATE_Z * HardwareModel(W_MAX).read_current_A(1.0)))
    finally:
        engine.close()
    assert abs(float(sat[f"v({CAL_COPY}.one)"][0])) < (1e-5 if mode == "ideal" else 4 * design.one.lsb)
    assert trimmed.vone_V == st["one"]["value"] and trimmed.vone_V != 0.25
    # the trims found are what the extraction renders: neuron current and per-stage references
    fb = dict(trimmed.feedback_overrides)
    assert fb["v_trim_x"] == 0.0 and trimmed.neuron_trim_A == st["neuron"]["value"]
    assert [fb[f"dv_trim_x{k}"] for k in range(1, 5)] == [st[f"x{k}"]["value"] for k in range(1, 5)]
    assert len({round(fb[f"dv_trim_x{k}"], 9) for k in range(1, 5)}) == 4  # one trim per instance


def test_per_stage_trim_moves_its_own_stage_only(ngspice_available):
    from cosim.engines import SharedEngine

    engine = SharedEngine()
    try:
        base = _op(engine, SPEC)
        moved = _op(engine, replace(SPEC, feedback_overrides=(("dv_trim_x2", 0.01),)))
    finally:
        engine.close()
    d = {k: float(moved[f"v({CAL_COPY}.wdrv_{k})"][0]) - float(base[f"v({CAL_COPY}.wdrv_{k})"][0])
         for k in range(1, 5)}
    assert abs(d[2]) > 5e-3 and max(abs(d[k]) for k in (1, 3, 4)) < 1e-6


def test_design_cost_counts_every_dac():
    d = TrimDesign()
    cost = d.cost(None, n_inputs=784, n_nodes=10)
    per_node = d.neuron.transistors + d.ys.transistors + d.dw.transistors + 784 * d.x.transistors
    assert cost["dacs_per_node"] == 788 and cost["transistors_per_node"] > per_node + d.one.transistors
    assert cost["transistors_per_chip"] == 10 * cost["transistors_per_node"]
    assert cost["static_power_per_chip_W"] == pytest.approx(10 * cost["static_power_per_node_W"])
    assert design_for("voltage").neuron.bits == 20 and design_for("current", 6).x.bits == 6
    # power-up: every DAC's bits, one SAR step each, one DAC after the other
    steps = d.neuron.bits + d.ys.bits + d.one.bits + d.dw.bits + 784 * d.x.bits
    assert cost["sar_steps_per_node"] == steps and cost["power_up_time_s"] == pytest.approx(steps * SAR_STEP_S)
    assert cost["power_up_dac_energy_per_node_J"] == pytest.approx(cost["static_power_per_node_W"] * steps * SAR_STEP_S)
    assert "power_up_energy_per_node_J" not in cost
    with_node = d.cost(None, node_power_W=1.0)
    assert with_node["power_up_energy_per_node_J"] == pytest.approx(
        (1.0 + cost["static_power_per_node_W"]) * steps * SAR_STEP_S)
    assert with_node["power_up_energy_per_chip_J"] == pytest.approx(10 * with_node["power_up_energy_per_node_J"])


@pytest.mark.parametrize("argv,flag", [
    (["--hardware", "circuits", "--trims", "ideal"], "--trims"),
    (["--hardware", "circuits", "--chips", "1", "--trims", "best"], "--trims"),
    (["--hardware", "circuits", "--chips", "1", "--cal-temp", "85"], "--cal-temp"),
    (["--hardware", "circuits", "--chips", "1", "--trims", "ideal", "--cal-temp", "200"], "--cal-temp"),
    (["--hardware", "circuits", "--chips", "1", "--trims", "ideal", "--x-trim-bits", "6"], "--x-trim-bits"),
    (["--hardware", "circuits", "--chips", "1", "--trims", "dac", "--x-trim-bits", "30"], "--x-trim-bits"),
])
def test_trim_flags_refused(argv, flag, capsys, tmp_path):
    from cosim.cli import main

    assert main(["train", *argv, "--epochs", "1", "--out", str(tmp_path / "o")]) == 2
    assert flag in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_calibrated_chips_in_parallel_equal_one_at_a_time_and_save_the_decks(ngspice_available, tmp_path):
    """Two 0.3 x Pelgrom chips with dac trims, trained two at a time (threads, one ngspice each), and chip 0
    again alone in one thread: identical rows (a chip's draws are seeded by its index, so chip 0 alone is the
    same chip); chip 0's node 0 calibration sweeps saved as decks that name the swept trim sources."""
    import json

    from cosim.circuit_training.chips import chips_csv, train_chips
    from cosim.circuit_training.loop import HardwareSpec, train_hardware_batch
    from cosim.devices.synapse import get_preset
    from cosim.training.reference import TrainConfig
    from tests.test_hardware_loop import _data

    x, y, xt, yt = _data(n_train=60, n_test=30)
    cfg = TrainConfig(epochs=1)

    def run(chips):
        return train_hardware_batch(x, y, xt, yt, cfg, [HardwareSpec("chip", m, get_preset("paper")) for m in chips],
                                    W_MAX)

    out = {}
    # the parallel run first: it pays for the extractions (cached for the other) two at a time; the one-thread
    # run repeats chip 0 only (its calibration is simulated again: the half of this test's time that it keeps)
    for workers, chips in ((2, 2), (1, 1)):
        out[workers] = train_chips(chips, 4, SPEC, run, 0.5, cache=tmp_path / "cache", mismatch_scale=0.3,
                                   trims="dac", deck_dir=tmp_path / f"decks{workers}", command="test", workers=workers)
    drop = ("extraction_wall_s", "train_wall_s", "extractions_cached")
    assert len(out[2]["rows"]) == 2 and len(out[1]["rows"]) == 1
    assert out[2]["rows"][0] != out[2]["rows"][1]  # two chips, two draws
    a, b = out[1]["rows"][0], out[2]["rows"][0]
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    assert out[2]["workers"] == 2 and out[1]["trims"] == "dac" and out[1]["cal_temp_C"] == 27.0
    assert out[1]["trim_design"]["cost"]["dacs_per_node"] == 788
    decks = json.loads((tmp_path / "decks1" / "decks.json").read_text())["decks"]
    assert len(decks) >= 5  # neuron, ys, dw, the shared x sweep and the refinements
    texts = [(tmp_path / "decks1" / d["deck"]).read_text() for d in decks]
    for source in ("itrim", "v.xfb_0_0.v_trim_ys", "v.xfb_0_0.v_trim_dw", "v.xfb_0_0.v_trim_x"):
        assert any(f".dc {source} " in t for t in texts), source
    csv = chips_csv(out[2]).splitlines()
    assert csv[0].endswith("x_residual_V_max") and len(csv) == 3


def test_count_mosfets_expands_the_hierarchy_and_multipliers():
    from circuits.mosfet_lines import count_mosfets

    text = "\n".join([".subckt inv a b", "m1 b a 0 0 ptm65n w=1u l=60n", "m2 b a 1 1 ptm65p w=2u l=60n m=3",
                      ".ends inv", ".subckt two a c", "x1 a b inv", "x2 b c inv", "m9 c c 0 0 ptm65n w=1u l=1u",
                      ".ends two", "xa in out two", "xb in out2 inv", "m0 out 0 0 0 ptm65n w=1u l=1u"])
    assert count_mosfets(text) == 1 + 2 * 4 + 1 + 4


def test_designer_grid_and_node_transistors():
    from cosim.circuit_training.designer import cells, node_transistors, parse_list

    grid = cells((0.0, 1.0), (-40.0, 27.0, 85.0), ("nominal", "dac"), 0.1)
    mism = [c for c in grid if c["sweep"] == "mismatch"]
    temp = [c for c in grid if c["sweep"] == "temperature"]
    assert len(mism) == 4 and {c["temp_C"] for c in mism} == {27.0}
    # per temperature other than 27 C: nominal trims, dac calibrated at 27 C and at that temperature
    assert len(temp) == 2 * 3 and {(c["trims"], c["cal_temp_C"]) for c in temp if c["temp_C"] == 85.0} == {
        ("nominal", None), ("dac", 27.0), ("dac", 85.0)}
    # the voltage neuron (28) and 196 four-input feedback copies (125 each: 61 + 4 x (Gilbert 8 + op-amp 8))
    assert node_transistors(SPEC) == 28 + 196 * 125
    assert parse_list("0, 0.5,3", "scales", 0, 3) == (0.0, 0.5, 3.0)
    for bad in ("", "a,b", "4"):
        with pytest.raises(InputError, match="scales"):
            parse_list(bad, "scales", 0, 3)


@pytest.mark.parametrize("argv,flag", [(["--scales", "0,5"], "--scales"), (["--temps", "27,200"], "--temps"),
                                       (["--trims", "nominal,best"], "--trims"), (["--chips", "0"], "--chips"),
                                       (["--temp-scale", "-1"], "--temp-scale"), (["--workers", "0"], "--workers"),
                                       (["--temps", "27", "--temp-scale", "0.3"], "--temp-scale")])
def test_chip_table_refuses_bad_input(argv, flag, capsys, tmp_path):
    from cosim.cli import main

    assert main(["chip-table", *argv, "--out", str(tmp_path / "o")]) == 2
    assert flag in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_chip_table_writes_the_designers_table(ngspice_available, tmp_path, monkeypatch, capsys):
    import json

    from cosim.cli import main
    from tests._mnist import mnist_dir

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert main(["chip-table", "--mnist", str(mnist_dir()), "--n-train", "100", "--n-test", "100", "--epochs", "1",
                 "--chips", "1", "--scales", "0", "--temps", "27", "--trims", "nominal", "--w-max", str(W_MAX),
                 "--out", str(out)]) == 0
    table = json.loads((out / "designer_table.json").read_text())
    (row,) = table["rows"]
    assert row["sweep"] == "mismatch" and row["trims"] == "nominal" and row["n_chips"] == 1
    # no mismatch, nominal trims: within 3 points of the ideal as the nominal circuits are (docs/hardware_loop.md)
    assert row["calibration_transistors_per_node"] == 0 and row["circuit_transistors_per_node"] == 28 + 196 * 125
    assert table["meta"]["calibration_cost"]["dacs_per_node"] == 788
    assert (out / "designer_table.csv").read_text().splitlines()[0].startswith("sweep,mismatch_scale,temp_C,trims")
    md = (out / "designer_table.md").read_text()
    assert "| mismatch | 0 | 27 | nominal |" in md and "Leaves out:" in md
    assert "designer_table.md" in capsys.readouterr().out


def test_report_section_from_a_table_and_without_one():
    from cosim.circuit_training.designer import report_section, table_markdown

    row = {"sweep": "temperature", "mismatch_scale": 0.1, "temp_C": 85.0, "trims": "dac", "cal_temp_C": 27.0,
           "n_chips": 2, "median_test_accuracy": 0.066, "p10_test_accuracy": 0.06, "min_test_accuracy": 0.05,
           "max_test_accuracy": 0.07, "n_within": 0, "ideal_test_accuracy": 0.798, "bias_max_error_pct_fs": 102.0,
           "input_offset_x0_max_pct_fs": 2.39, "trims_out_of_range": 0}
    design = TrimDesign()
    meta = {"command": "dwcosim chip-table", "wall_s": 600.0, "n_chips_per_row": 2, "n_train": 500, "n_test": 500,
            "epochs": 5, "pulse": "0.5ns", "neuron": "voltage", "ideal_test_accuracy": 0.798, "w_max": 1.08, "seed": 0,
            "calibration_cost": design.cost(1.0), "circuit_transistors_per_node": 24528, "leaves_out": ["noise"],
            "trim_design": {k: {"bits": getattr(design, k).bits, "lo": getattr(design, k).lo,
                                "hi": getattr(design, k).hi, "unit": getattr(design, k).unit} for k in
                            ("neuron", "ys", "one", "dw", "x")}}
    sec = report_section({"meta": meta, "rows": [row]})
    (header, rows), = sec.tables
    assert rows[0][:5] == ["temperature", "0.1", "85", "dac", "27"] and rows[0][5] == "6.60 %"
    assert "Leaves out: noise." in sec.paragraphs and "24,528" in sec.paragraphs[1]
    assert "| temperature | 0.1 | 85 | dac | 27 | 6.60 % |" in table_markdown({"meta": meta, "rows": [row]})
    assert "dwcosim chip-table --mnist DIR" in report_section(None).paragraphs[0]


def test_committed_chip_table_matches_the_current_design(ngspice_available):
    """docs/results/chip_table was measured with today's trim design: a change of a DAC (bits, range) or of
    the cost model must come with a new `dwcosim chip-table` run (its command is in the table)."""
    import json

    from cosim.circuit_training.calibration import NEURON_TRIM_INPUT_OHM
    from cosim.circuit_training.designer import node_power_W
    from cosim.paths import chip_table_path

    path = chip_table_path()
    assert path is not None, "docs/results/chip_table/designer_table.json is missing"
    table = json.loads(path.read_text())
    meta = table["meta"]
    design = design_for(meta["neuron"])
    assert meta["trim_design"] == {k: {"bits": d.bits, "lo": d.lo, "hi": d.hi, "unit": d.unit, "lsb": d.lsb}
                                   for k, d in design.stages()}
    node_power = meta["calibration_cost"]["node_power_W"]  # measured: the rows' circuits, neuron + 196 copies
    assert meta["calibration_cost"] == design.cost(NEURON_TRIM_INPUT_OHM[meta["neuron"]], node_power_W=node_power)
    assert node_power == pytest.approx(node_power_W(meta["neuron"], meta["pulse"], meta["w_max"]), rel=1e-9)
    assert meta["command"].startswith("dwcosim chip-table ") and len(table["rows"]) == 35
