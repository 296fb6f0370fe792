"""Twin fidelity by size (issue 18): the y buffer between each neuron and its feedback copies,
in the closed loop's netlist and in the behavioural extraction (docs/closed_loop.md)."""

from __future__ import annotations

import json

import pytest

from circuits.errors import InputError
from cosim.cosimulation import behavioural as bh
from cosim.cli import main
from cosim.cosimulation import closed_loop as cl

from _mnist import mnist_dir

W_MAX = 21.54153507143805


def _cards(text: str, prefix: str) -> list[list[str]]:
    return [line.split() for line in text.splitlines() if line.startswith(prefix)]


# ---------------------------------------------------------------- fast: the modelling change

def test_extraction_netlist_with_y_buffer():
    """The copies see y through the two followers; y is still measured at the neuron (yp, yn)."""
    plain, *_ = bh.build_netlist(bh.ExtractionSpec(w_max=W_MAX, neuron="current", n_z=11))
    text, *_ = bh.build_netlist(bh.ExtractionSpec(w_max=W_MAX, neuron="current", n_z=11, y_buffer=True))
    assert not _cards(plain, "xyb") and f".subckt {bh.Y_BUFFER_SUBCKT}" not in plain
    buffers = _cards(text, "xyb")
    assert [b[1:4] for b in buffers] == [["yp", "ypb", "ypb"], ["yn", "ynb", "ynb"]]  # unity-gain followers
    copies = _cards(text, "xfb_")
    assert len(copies) == bh.EXTRACTION_FANOUT == 6
    assert all(c[1:3] == ["ypb", "ynb"] for c in copies)
    assert all(c[1:3] == ["yp", "yn"] for c in _cards(plain, "xfb_"))
    # rail-to-rail output: the neuron's yp/yn reach vdd
    assert bh.y_buffer_values()["v_head_hi"] == 0.0 and bh.y_buffer_values()["v_head_lo"] == 0.0


def test_extraction_cache_key_with_y_buffer():
    plain = bh.ExtractionSpec(w_max=W_MAX, neuron="current", pulse="5ns")
    buffered = bh.ExtractionSpec(w_max=W_MAX, neuron="current", pulse="5ns", y_buffer=True)
    assert bh.cache_key(plain) != bh.cache_key(buffered)
    # the closed loop asks for the buffered model exactly when it wires the buffer
    assert bh.cache_key(cl.extraction_spec(cl.ClosedLoopConfig(pulse="5ns", y_buffer=True))) == bh.cache_key(buffered)
    assert bh.cache_key(cl.extraction_spec(cl.ClosedLoopConfig(pulse="5ns"))) == bh.cache_key(plain)
    with pytest.raises(InputError, match="y_buffer"):
        bh.ExtractionSpec(w_max=W_MAX, y_buffer=1)


def test_closed_loop_netlist_with_y_buffer():
    cfg = cl.ClosedLoopConfig(inputs_side=4, outputs=2, samples=2, y_buffer=True)
    assert cfg.feedback_copies == 4
    assert cl.extraction_spec(cfg).y_buffer is True
    assert cl.extraction_spec(cl.ClosedLoopConfig()).y_buffer is False
    text, _, info = cl.build_circuit(cfg, cl.load_inputs(cfg, builtin=True), cl.initial_weights(cfg))
    assert info["y_buffer"] is True
    for o in range(2):
        assert [b[1:4] for b in _cards(text, f"xyb{o}")] == [[f"yp{o}", f"ypb{o}", f"ypb{o}"],
                                                              [f"yn{o}", f"ynb{o}", f"ynb{o}"]]
        copies = _cards(text, f"xfb{o}_")
        assert len(copies) == 4 and all(c[1:3] == [f"ypb{o}", f"ynb{o}"] for c in copies)
        # the neuron's outputs drive only the buffer inputs
        users = [line for line in text.splitlines() if not line.startswith((".save", f"xneu{o}"))
                 and f"yp{o}" in line.split()]
        assert len(users) == 1 and users[0].startswith(f"xyb{o}p")
    plain, _, info = cl.build_circuit(cl.ClosedLoopConfig(inputs_side=4, outputs=2, samples=2),
                                      cl.load_inputs(cfg, builtin=True), cl.initial_weights(cfg))
    assert info["y_buffer"] is False and not _cards(plain, "xyb")
    with pytest.raises(InputError, match="y_buffer"):
        cl.ClosedLoopConfig(y_buffer="yes")


# ---------------------------------------------------------------- slow: the twin at 14 x 14

@pytest.mark.slow
def test_twin_tracks_spice_at_14x14_with_the_y_buffer(shared_engine, tmp_path):
    """14 x 14 + 1 inputs x 2 outputs (394 synapses, 49 feedback copies per neuron), MNIST 0/1,
    macro op-amps, 2 samples (sample 0 starts from the operating point; sample 1's read is the
    first that must settle after a step of z). Without the buffer this run gave weight NRMSE
    5.2 % and |y| 0.158 (the neuron's outputs settle with tau ~ 4 ns into the copies' gates);
    with it, measured 0.13 % and 1.1e-4. About 80 s."""
    cfg = cl.ClosedLoopConfig(inputs_side=14, outputs=2, samples=2, opamp_macro=True, y_buffer=True)
    assert cfg.feedback_copies == 49
    res = cl.run(cfg, shared_engine, mnist=mnist_dir(), cache=tmp_path / "behavioural")
    c = res.comparison
    assert c["nrmse_overall"] <= 0.05, c
    assert c["nrmse_overall"] <= 0.01, c  # measured 0.134 %
    assert c["y_read_max_abs_diff"] < 2e-3, c  # measured 1.1e-4
    assert c["z_read_max_abs_diff"] < 1e-3, c
    assert c["mean_abs_change"] > 1e-3  # the weights move (measured 3.5e-3)


@pytest.mark.slow
def test_cli_y_buffer_changes_the_simulated_netlist(shared_engine, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    rc = main(["closed-loop", "--builtin", "--inputs-side", "2", "--samples", "2", "--opamp-macro", "--y-buffer",
               "--json", "--out", str(tmp_path / "out")])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["config"]["y_buffer"] is True and data["spice"]["y_buffer"] is True
    decks = [p.read_text() for p in (tmp_path / "out" / "netlists").glob("*.cir")]
    assert any("xyb0p yp0 ypb0 ypb0" in d for d in decks)  # the closed loop
    assert any("xybp yp ypb ypb" in d for d in decks)  # the extraction
    assert data["comparison"]["nrmse_overall"] <= 0.01


# ---------------------------------------------------------------- the training loop with the buffer

def test_train_y_buffer_needs_the_circuits(tmp_path, capsys):
    from cosim.cli import main

    assert main(["train", "--y-buffer", "--epochs", "1", "--out", str(tmp_path / "o")]) == 2
    assert "--y-buffer: software training simulates no circuit" in capsys.readouterr().err
    assert main(["train", "--hardware", "devices", "--no-table", "--y-buffer", "--out", str(tmp_path / "o")]) == 2
    assert "--y-buffer: the y buffer is part of the circuits" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_train_with_the_y_buffer_uses_the_buffered_extraction(tmp_path, monkeypatch, ngspice_available):
    """``train --hardware circuits --y-buffer`` trains with the model extracted behind the followers:
    another cache key than the unbuffered one, recorded in train.json."""
    import json

    from cosim.cli import main
    from tests._mnist import mnist_dir

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    keys = {}
    for flag in ([], ["--y-buffer"]):
        out = tmp_path / ("buffered" if flag else "plain")
        assert main(["train", "--mnist", str(mnist_dir()), "--hardware", "circuits", "--epochs", "1",
                     "--n-train", "100", "--n-test", "100", "--no-table", "--w-max", "21.54153507143805", *flag,
                     "--quiet", "--out", str(out)]) == 0
        hw = json.loads((out / "train.json").read_text())["hardware"]
        assert hw["y_buffer"] is bool(flag)
        keys[bool(flag)] = hw["circuit_model"]["key"]
    assert keys[True] != keys[False]
