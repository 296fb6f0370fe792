"""Operating conditions (issue 15): temperature and the assumed global corners (circuits.conditions),
applied to every simulation (cosim.engines.conditions, the sweep's point engine), on the command line
(--temp, --corner), as sweep axes and inside Monte-Carlo."""

from __future__ import annotations

import json

import numpy as np
import pytest

from circuits.conditions import (CORNERS, FAST, SLOW, Conditions, apply_conditions, conditions_in,
                                 freepdk45_shift)
from circuits.errors import InputError, ParameterError
from circuits.model_cards import model_card_path
from circuits.netlist import DC, Op
from cosim.cli import main
from cosim.engines.conditions import AtConditions

W, L, V = "60n", "80n", 1.1


# ------------------------------------------------------------------ pure text

def test_conditions_are_validated_and_named():
    assert Conditions() == Conditions(27.0, "TT") and Conditions().nominal
    for bad, field in (({"temp_C": 126}, "temp_C"), ({"temp_C": -41}, "temp_C"), ({"temp_C": float("nan")}, "temp_C"),
                       ({"corner": "XX"}, "corner"), ({"corner": "ff"}, "corner")):
        with pytest.raises(InputError) as exc:
            Conditions(**bad)
        assert exc.value.field == field
    assert "-40, 125" in str(pytest.raises(InputError, Conditions, 200.0).value)
    assert "TT, FF, SS, FS, SF" in str(pytest.raises(InputError, Conditions, 27.0, "XX").value)


def test_apply_writes_temp_and_shifts_every_mosfet_once():
    circuit = ("* t\n.subckt s d g\nm1 d g 0 0 ptm65n w=60n l=80n\n.ends s\n"
               "mp d g vdd vdd ptm65p w=60n l=80n delvto=10m mulu0=1.1\n+ m=2\nr1 d 0 1k")
    out = apply_conditions(circuit, Conditions(85.0, "FS"))
    assert out.rstrip().endswith(".temp 85")
    assert conditions_in(out) == Conditions(85.0, "FS")
    assert "m1 d g 0 0 ptm65n w=60n l=80n delvto=-25m mulu0=1.09" in out  # fast NMOS
    # slow PMOS: |Vth| up means delvto down (vth0 < 0); added to / multiplied with the line's own
    assert "mp d g vdd vdd ptm65p w=60n l=80n m=2 delvto=-15m mulu0=1.034" in out
    assert apply_conditions(out, Conditions(85.0, "FS")) == out  # idempotent
    with pytest.raises(ParameterError, match="already at 85 C, FS"):
        apply_conditions(out, Conditions(27.0, "TT"))
    with pytest.raises(ParameterError, match="sets its own temperature"):
        apply_conditions(circuit + "\n.temp 50", Conditions())
    typical = apply_conditions(circuit, Conditions(-40.0))
    assert "delvto=-25m" not in typical and typical.rstrip().endswith(".temp -40")


def test_corner_table_is_the_documented_assumption():
    """The rounded factors are FreePDK45's shifts folded at L = 80 nm (conditions.py docstring)."""
    for kind, fast, slow in (("n", 1.088, 0.928), ("p", 1.061, 0.944)):
        assert freepdk45_shift(kind, "ff").mobility_factor == pytest.approx(fast, abs=6e-4)
        assert freepdk45_shift(kind, "ss").mobility_factor == pytest.approx(slow, abs=6e-4)
        assert freepdk45_shift(kind, "ff").delta_abs_vth_V == pytest.approx(-0.025, abs=1e-12)
        assert FAST[kind].mobility_factor == pytest.approx(freepdk45_shift(kind, "ff").mobility_factor, abs=5e-3)
        assert SLOW[kind].mobility_factor == pytest.approx(freepdk45_shift(kind, "ss").mobility_factor, abs=5e-3)
    assert CORNERS["FS"].nmos == FAST["n"] and CORNERS["FS"].pmos == SLOW["p"]
    assert CORNERS["SF"].nmos == SLOW["n"] and CORNERS["SF"].pmos == FAST["p"]


# ------------------------------------------------------------------ measured in ngspice

def _ion(engine, kind: str, conditions: Conditions) -> float:
    model = "ptm65n" if kind == "n" else "ptm65p"
    s = 1 if kind == "n" else -1
    circuit = (f"* on-current {kind}\n.include {model_card_path()}\n"
               f"vd d 0 dc {s * V}\nvg g 0 dc {s * V}\nm1 d g 0 0 {model} w={W} l={L}")
    res = AtConditions(engine, conditions).run(circuit, [DC("vd", s * V, s * V, 1)])
    return abs(float(np.asarray(res["i(vd)"])[0]))


def test_corner_on_current_shifts_as_documented(shared_engine):
    """Docstring of circuits/conditions.py: at W = 60 nm, L = 80 nm, |Vgs| = |Vds| = 1.1 V the NMOS /
    PMOS on-currents move +6.4 % / +10.9 % (FF) and -6.2 % / -10.4 % (SS) against TT; FS/SF mix them."""
    shifts = {}
    for kind in "np":
        tt = _ion(shared_engine, kind, Conditions())
        shifts[kind] = {c: _ion(shared_engine, kind, Conditions(corner=c)) / tt - 1 for c in CORNERS}
    n, p = shifts["n"], shifts["p"]
    assert n["TT"] == 0 and p["TT"] == 0
    assert n["FF"] == pytest.approx(0.064, abs=0.0015) and p["FF"] == pytest.approx(0.109, abs=0.0015)
    assert n["SS"] == pytest.approx(-0.062, abs=0.0015) and p["SS"] == pytest.approx(-0.104, abs=0.0015)
    assert n["FS"] == pytest.approx(n["FF"], abs=1e-9) and p["FS"] == pytest.approx(p["SS"], abs=1e-9)
    assert n["SF"] == pytest.approx(n["SS"], abs=1e-9) and p["SF"] == pytest.approx(p["FF"], abs=1e-9)


def test_temperature_reaches_ngspice(shared_engine):
    """.temp changes the device: the on-currents fall with temperature (measured NMOS 59.3 / 48.6 /
    32.7 uA, PMOS 31.7 / 15.7 / 7.4 uA at -40 / 27 / 125 C, the conditions.py docstring)."""
    for kind, expect in (("n", (59.3e-6, 48.6e-6, 32.7e-6)), ("p", (31.7e-6, 15.7e-6, 7.4e-6))):
        ion = [_ion(shared_engine, kind, Conditions(t)) for t in (-40.0, 27.0, 125.0)]
        assert ion == pytest.approx(expect, rel=0.01)


def test_circuit_without_mosfets_refuses_conditions(shared_engine):
    circuit = "* r only\nv1 a 0 dc 1\nr1 a 0 1k"
    assert AtConditions(shared_engine).run(circuit, [Op()]) is not None  # 27 C, TT: fine
    with pytest.raises(InputError, match="no MOSFET") as exc:
        AtConditions(shared_engine, Conditions(85.0)).run(circuit, [Op()])
    assert exc.value.field == "temp_C"


# ------------------------------------------------------------------ command line

def test_characterize_temp_changes_the_diffpair(shared_engine, tmp_path, capsys):
    out = {}
    for t in ("-40", "27", "125"):
        assert main(["characterize", "diffpair_neuron", "--temp", t, "--json", "--out", str(tmp_path / t)]) == 0
        out[t] = json.loads(capsys.readouterr().out)
        assert out[t]["conditions"]["temp_C"] == float(t)
        deck = next((tmp_path / t / "netlists").glob("*.cir")).read_text()
        assert f".temp {t}\n" in deck
    lam = [out[t]["lambda_circuit"] for t in ("-40", "27", "125")]
    assert lam[0] > lam[1] * 1.1 and lam[2] < lam[1] * 0.9  # gm/Id ~ 1/T: measured 7.24 / 5.99 / 4.57 /V
    assert main(["characterize", "diffpair_neuron", "--corner", "SS", "--json", "--out", str(tmp_path / "ss")]) == 0
    ss = json.loads(capsys.readouterr().out)
    assert ss["lambda_circuit"] != out["27"]["lambda_circuit"]
    assert "delvto=25m mulu0=930m" in next((tmp_path / "ss" / "netlists").glob("*.cir")).read_text()


def test_netlist_temp_and_corner_in_text_and_header(tmp_path):
    assert main(["netlist", "diffpair_neuron", "--temp", "85", "--corner", "SS", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "diffpair_neuron.cir").read_text()
    assert "* Conditions: 85 C (.temp 85), corner SS:" in text.split(".include")[0]
    assert "\n.temp 85\n" in text and "delvto=25m mulu0=930m" in text


@pytest.mark.parametrize("argv, flag, allowed", [
    (["--temp", "126"], "--temp", "[-40, 125]"),
    (["--temp", "-41"], "--temp", "[-40, 125]"),
    (["--temp", "hot"], "--temp", "[-40, 125]"),
    (["--corner", "XX"], "--corner", "TT, FF, SS, FS, SF"),
])
@pytest.mark.parametrize("command", [["characterize", "diffpair_neuron"], ["netlist", "diffpair_neuron"],
                                     ["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n,120n"],
                                     ["cosim", "--iterations", "0:2"], ["closed-loop", "--builtin"]])
def test_bad_conditions_exit_2_named_nothing_written(tmp_path, capsys, command, argv, flag, allowed):
    out = tmp_path / "out"
    assert main([*command, *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert flag in err and allowed in err
    assert not out.exists()


def test_sweep_temp_and_corner_axes_and_montecarlo(shared_engine, tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "temp_C=-40,125", "--vary", "corner=TT,FF",
                 "--metric", "lambda_circuit", "--workers", "1", "--quiet", "--json", "--all-plots",
                 "--out", str(out), "--cache", str(tmp_path / "cache")]) == 0
    capsys.readouterr()
    for name in ("lambda_circuit_vs_corner", "lambda_circuit_vs_temp_C"):  # a categorical axis plots too
        assert (out / "plots" / f"{name}.png").is_file() and (out / "plots" / f"{name}.csv").is_file()
    assert (out / "plots" / "lambda_circuit_heatmap.png").is_file()
    rows = json.loads((out / "results.json").read_text())
    points = {(p["swept"]["temp_C"], p["swept"]["corner"]): p for p in rows["points"]}
    assert set(points) == {(-40.0, "TT"), (-40.0, "FF"), (125.0, "TT"), (125.0, "FF")}
    lam = {k: p["metrics"]["lambda_circuit"] for k, p in points.items()}
    assert lam[(-40.0, "TT")] > lam[(125.0, "TT")] and lam[(125.0, "FF")] != lam[(125.0, "TT")]
    # inside Monte-Carlo: the same seeds at another temperature give other offsets
    offsets = {}
    for t in ("27", "125"):
        o = tmp_path / f"mc{t}"
        assert main(["sweep", "--block", "diffpair_neuron", "--mc", "3", "--temp", t, "--metric", "output_offset_V",
                     "--workers", "1", "--quiet", "--no-plots", "--out", str(o), "--cache", str(tmp_path / "cache")]) == 0
        data = json.loads((o / "results.json").read_text())
        offsets[t] = [p["metrics"]["output_offset_V"] for p in data["points"]]
        assert all(p["conditions"]["temp_C"] == float(t) for p in data["points"])
    capsys.readouterr()
    assert all(abs(a) > 1e-4 for a in offsets["27"])  # the mismatch is there
    assert offsets["27"] != offsets["125"]


def test_cosim_temp_changes_the_write_current(shared_engine, tmp_path, capsys):
    nrmse = {}
    for t in ("27", "125"):
        assert main(["cosim", "--iterations", "0:3", "--temp", t, "--json", "--out", str(tmp_path / t)]) == 0
        capsys.readouterr()
        data = json.loads((tmp_path / t / "results.json").read_text())
        assert data["conditions"]["temp_C"] == float(t)
        nrmse[t] = data["headline"]["i_write_nrmse"]
        assert any(f".temp {t}\n" in p.read_text() for p in (tmp_path / t / "netlists").glob("*.cir"))
    assert nrmse["27"] != nrmse["125"]


def test_train_hardware_extracts_at_the_conditions(shared_engine):
    from cosim.cosimulation.behavioural import ExtractionSpec, cache_key, extract

    w_max = 21.54153507143805
    nominal, hot = ExtractionSpec(w_max=w_max), ExtractionSpec(w_max=w_max, temp_C=125.0)
    assert cache_key(nominal) != cache_key(hot)
    y27, y125 = extract(nominal, shared_engine).y, extract(hot, shared_engine).y
    assert np.max(np.abs(y27 - y125)) > 0.1  # at 125 C the neuron (trimmed at 27 C) saturates
    with pytest.raises(InputError) as exc:
        ExtractionSpec(w_max=w_max, corner="XX")
    assert exc.value.field == "corner"


def test_train_refuses_conditions_it_would_not_use(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["train", "--temp", "85", "--out", str(out)]) == 2  # software training simulates nothing
    assert "--temp" in capsys.readouterr().err and not out.exists()
    assert main(["train", "--hardware", "devices", "--no-table", "--corner", "SS", "--out", str(out)]) == 2
    assert "--corner" in capsys.readouterr().err and not out.exists()
    assert main(["train", "--hardware", "circuits", "--temp", "200", "--out", str(out)]) == 2
    assert "[-40, 125]" in capsys.readouterr().err and not out.exists()


# ------------------------------------------------------------------ the conditions table

def test_conditions_table_command_on_one_block(shared_engine, tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["conditions", "diffpair_neuron", "dw_synapse", "--corners", "TT,SS", "--temps=-40,27",
                 "--json", "--out", str(out)]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table == json.loads((out / "conditions_table.json").read_text())
    dp = table["blocks"]["diffpair_neuron"]["cells"]
    assert set(dp) == {"TT@-40C", "TT@27C", "SS@-40C", "SS@27C"}
    assert dp["TT@27C"]["status"] == "ok" and dp["TT@27C"]["passed"] == 2
    # lambda_circuit follows gm/Id ~ 1/T: at -40 C its error against the 27 C model fails the 10 % check
    assert dp["TT@-40C"]["checks"]["lambda_circuit_error_pct"]["ok"] is False
    assert dp["TT@-40C"]["checks"]["lambda_circuit_error_pct"]["value"] == pytest.approx(20.7, abs=0.5)
    syn = table["blocks"]["dw_synapse"]["cells"]  # behavioural: only the nominal cell is simulated
    assert syn["TT@27C"]["status"] == "ok" and syn["SS@-40C"]["status"] == "n/a"
    md = (out / "conditions_table.md").read_text()
    assert "| diffpair_neuron | TT | 1/2: fails lambda_circuit_error_pct | ok 2/2 |" in md
    assert "| diffpair_neuron | lambda_circuit_error_pct | <= 10 % | 20.67 FAIL | 0.2078 ok |" in md
    assert (out / "conditions_table.html").read_text().startswith("<!doctype html>")


@pytest.mark.parametrize("argv, flag, allowed", [
    (["--corners", "TT,XX"], "--corners", "TT, FF, SS, FS, SF"),
    (["--temps", "27,130"], "--temps", "[-40, 125]"),
    (["--temps", "warm"], "--temps", "separated by commas"),
])
def test_conditions_table_bad_input(tmp_path, capsys, argv, flag, allowed):
    out = tmp_path / "t"
    assert main(["conditions", "diffpair_neuron", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert flag in err and allowed in err and not out.exists()


def test_conditions_table_recalibrate_solves_the_trims_again(shared_engine, tmp_path, capsys):
    """gain_chain's stored trim nulls the op-amp offset at 27 C, TT: at 125 C the 2e6 chain saturates;
    with the trims solved again there (auto_cal) it passes (measured gain error 100 % vs 0.20 %)."""
    cells = {}
    for flag in ([], ["--recalibrate"]):
        assert main(["conditions", "gain_chain", "--corners", "TT", "--temps", "125", *flag, "--json",
                     "--out", str(tmp_path / str(len(flag)))]) == 0
        table = json.loads(capsys.readouterr().out)
        cells[bool(flag)] = table["blocks"]["gain_chain"]["cells"]["TT@125C"]
        assert table["recalibrated"] == (["gain_chain"] if flag else [])
    assert cells[False]["status"] == "fail" and cells[True]["status"] == "ok"
    assert cells[True]["checks"]["abs_gain_error_pct"]["value"] == pytest.approx(0.20, abs=0.05)


@pytest.mark.parametrize("command", [["characterize", "dw_synapse"], ["netlist", "crossbar"],
                                     ["netlist", "--all"]])
def test_conditions_on_blocks_without_mosfets_are_refused(shared_engine, tmp_path, capsys, command):
    out = tmp_path / "out"
    assert main([*command, "--temp", "85", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--temp" in err and "no MOSFET" in err and not out.exists()
    assert main([*command, "--out", str(out)]) == 0  # at 27 C, TT they run


def test_sweep_of_a_block_without_mosfets_at_other_conditions_is_refused(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "--block", "dw_synapse", "--vary", "temp_C=27,85", "--out", str(out),
                 "--cache", str(tmp_path / "cache")]) == 2
    assert "no MOSFET" in capsys.readouterr().err and not out.exists()


def test_demo_report_sections_show_each_blocks_checks_across_conditions(shared_engine):
    from cosim.characterize.conditions_table import conditions_table
    from cosim.commands.demo import conditions_sections
    from cosim.output.report import Section, render_html

    table = conditions_table(shared_engine, ["diffpair_neuron"], ["TT", "FF"], [-40.0, 27.0, 125.0])
    blocks = [Section("Block diffpair_neuron"), Section("Block opamp")]
    overview = conditions_sections(table, blocks)
    header, rows = blocks[0].tables[-1]
    assert header == ["check", "limit", "-40 C", "27 C", "125 C"]
    assert rows[1] == ["lambda_circuit_error_pct", "<= 10 %", "20.67 FAIL", "0.2078 ok", "23.79 FAIL"]
    assert not blocks[1].tables  # not in the table: nothing added
    assert overview.tables[0][1][1] == ["diffpair_neuron", "FF", "1/2: fails lambda_circuit_error_pct", "ok 2/2",
                                        "1/2: fails lambda_circuit_error_pct"]
    assert "20.67 FAIL" in render_html("r", [overview] + blocks)
