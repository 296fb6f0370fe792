"""Issue 15: the exact decks of every run, for a reviewer, and ngspice's raw files.

Every simulating command writes what it simulated under ``--out`` (``netlists/``): runnable with
plain ``ngspice -b -r NAME.raw NAME.cir`` from any folder (model card and stimulus data copied
beside the decks), and with ``--keep-raw`` ngspice's own binary raw files, read here with
spicelib's RawRead (a test-only dependency) against the engine's vectors.

Tolerances: the saved co-simulation deck rerun by the ngspice binary gives results.json's i_write
NRMSE to 1e-6 relative (the same netlist, the same solver; measured: equal to the last digit);
raw-file vectors equal the engine's exactly (the same numbers, written by ngspice itself).
"""

import json
import shutil
import subprocess

import numpy as np
import pytest
from spicelib import RawRead

from cosim.cli import main
from cosim.cosimulation.stimulus import HeldStream
from cosim.cosimulation.waveform import compare, sample
from cosim.engines.rawfile import read_raw


def _rerun(deck_dir, deck: str, tmp_path):
    """The deck folder moved elsewhere, run by the ngspice binary from yet another folder."""
    moved = tmp_path / "moved"
    shutil.copytree(deck_dir, moved)
    shutil.rmtree(deck_dir)  # nothing left behind to lean on
    raw = tmp_path / "rerun.raw"
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    done = subprocess.run(["ngspice", "-b", "-r", str(raw), str(moved / deck)], cwd=cwd, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return read_raw(raw.read_bytes())


@pytest.mark.slow
def test_the_saved_cosim_deck_reruns_in_plain_ngspice_to_the_same_nrmse(tmp_path, ngspice_available, monkeypatch):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    out = tmp_path / "run"
    # the norton read path with noise: stimulus data in filesources, copied beside the deck
    assert main(["cosim", "--neuron", "current", "--read", "norton", "--front-end", "ideal_virtual_ground",
                 "--v-source", "0.1", "--noise", "--noise-seeds", "1", "--iterations", "0:12", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    listing = json.loads((out / "netlists" / "decks.json").read_text())
    assert data["decks"]["files"] == [d["deck"] for d in listing["decks"]]
    deck = listing["decks"][-1]
    assert deck["data"], "the noise source's data file is copied beside the deck"
    text = (out / "netlists" / deck["deck"]).read_text()
    cards = [line for line in text.splitlines() if not line.startswith("*")]
    assert not any(f"{tmp_path}" in line or '"/' in line for line in cards), "every path is the folder's own"
    assert ".include models/ptm65nm_bulk.lib" in cards
    plots = _rerun(out / "netlists", deck["deck"], tmp_path)
    tran = plots[-1].vectors
    T = data["t_sample_s"]
    at = HeldStream(np.zeros(len(data["samples"])), T, T / 10).sample_times(data["sample_fraction"])
    analytic = [s["i_write_analytic_A"] for s in data["samples"]]
    again = compare(sample(tran["time"], tran["i(vm_wbias)"], at), analytic)
    assert again.nrmse == pytest.approx(data["metrics"]["i_write"]["nrmse"], rel=1e-6)
    assert data["metrics"]["i_write"]["nrmse"] > 0.01  # a real comparison, not two zeros


@pytest.mark.slow
def test_keep_raw_writes_ngspice_raw_files_spicelib_reads_back(tmp_path, ngspice_available, monkeypatch):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    out = tmp_path / "run"
    assert main(["cosim", "--neuron", "current", "--iterations", "0:6", "--keep-raw", "--json",
                 "--out", str(out)]) == 0
    listing = json.loads((out / "netlists" / "decks.json").read_text())
    raw_file = out / "netlists" / listing["decks"][0]["raw"]
    raw = RawRead(str(raw_file), verbose=False, dialect="ngspice")
    assert raw.get_plot_names() == ["Transient Analysis"]
    data = json.loads((out / "results.json").read_text())
    time = raw.get_trace("time").get_wave()
    i_write = raw.get_trace("i(vm_wbias)").get_wave()
    T = data["t_sample_s"]
    at = HeldStream(np.zeros(len(data["samples"])), T, T / 10).sample_times(data["sample_fraction"])
    circuit = [s["i_write_circuit_A"] for s in data["samples"]]
    np.testing.assert_array_equal(sample(time, i_write, at), circuit)  # the engine's own numbers


def test_the_recorder_writes_each_deck_before_it_runs_and_keeps_raw_per_plot(tmp_path, shared_engine):
    """Two analyses in one run: both plots in the kept raw file, equal to the engine's vectors; the
    deck and decks.json are there and name the analyses."""
    from circuits.netlist import Op, Tran
    from cosim.engines.recorder import DeckRecorder

    recorder = DeckRecorder(shared_engine, tmp_path / "netlists", "dwcosim test", keep_raw=True)
    circuit = "* rc step for the recorder\nv1 a 0 pulse(0 1 1n 1n 1n 10n 20n)\nr1 a b 1k\nc1 b 0 1p\n"
    result = recorder.run(circuit, [Op(), Tran(step_s=1e-10, stop_s=20e-9)])
    listing = json.loads((tmp_path / "netlists" / "decks.json").read_text())
    assert listing["decks"][0]["deck"] == "001_rc_step_for_the_recorder.cir"
    assert listing["decks"][0]["analyses"][1].startswith(".tran")
    raw = RawRead(str(tmp_path / "netlists" / listing["decks"][0]["raw"]), verbose=False, dialect="ngspice")
    assert raw.get_plot_names() == ["Operating Point", "Transient Analysis"]
    for plot, ours in zip(raw.plots, result.plots):
        for name in ("v(b)", "i(v1)"):
            np.testing.assert_array_equal(plot.get_trace(name).get_wave(), ours.vectors[name])


def test_characterize_writes_its_decks_and_curves_and_the_moved_decks_give_the_same_vectors(
        tmp_path, ngspice_available):
    out = tmp_path / "run"
    assert main(["characterize", "diffpair_neuron", "--keep-raw", "--json", "--out", str(out)]) == 0
    data = json.loads((out / "diffpair_neuron_characterization.json").read_text())
    assert data["decks"]["files"] and data["curves"].endswith("diffpair_neuron_transfer.csv")
    curves = (out / "diffpair_neuron_transfer.csv").read_text().splitlines()
    assert curves[0] == "panel,panel_title,x_label,y_label,series,x,y"
    circuit = [line for line in curves if '"circuit (PTM 65 nm), V_out / A"' in line]
    assert len(circuit) > 100  # the whole DC sweep, point by point
    deck = data["decks"]["files"][0]
    kept = read_raw((out / "netlists" / data["decks"]["raw"][0]).read_bytes())
    again = _rerun(out / "netlists", deck, tmp_path)
    for name, values in kept[-1].vectors.items():
        np.testing.assert_allclose(again[-1].vectors[name], values, rtol=1e-12, atol=0, err_msg=name)


@pytest.mark.slow
def test_closed_loop_and_sweep_best_write_the_decks_they_simulated(tmp_path, ngspice_available, monkeypatch):
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    loop = tmp_path / "loop"
    assert main(["closed-loop", "--builtin", "--samples", "4", "--json", "--out", str(loop)]) == 0
    summary = json.loads((loop / "closed_loop.json").read_text())
    assert any("closed_loop" in f for f in summary["decks"]["files"])
    assert all((loop / "netlists" / f).is_file() for f in summary["decks"]["files"])
    sweep = tmp_path / "sweep"
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n,120n", "--mc", "2",
                 "--minimize", "max_deviation_pct", "--keep-raw", "--quiet", "--json", "--out", str(sweep)]) == 0
    best = json.loads((sweep / "best.json").read_text())
    decks = best["decks"]
    assert decks["dir"] == "best/netlists" and decks["rerun_max_relative_difference"] < 1e-9
    text = (sweep / decks["dir"] / decks["files"][0]).read_text()
    assert "diffpair_neuron__mc_xdut" in text  # the best Monte-Carlo sample's draws are in its deck
    assert (sweep / decks["dir"] / decks["raw"][0]).is_file()


def test_sweep_keep_raw_without_an_objective_is_refused(tmp_path, capsys):
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n,120n", "--keep-raw",
                 "--out", str(tmp_path / "o")]) == 2
    assert "--keep-raw: keeps the raw files of the best point's decks" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
