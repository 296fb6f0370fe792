"""Netlists a reviewer can take away (issue 15, first part): self-contained folders or files, and a
header that says exactly what wrote them."""

import hashlib
import shutil
import subprocess

import numpy as np
import pytest

from circuits.model_cards import model_card_path
from cosim.cli import main
from cosim.engines.rawfile import read_raw
from cosim.engines.spinit import ngspice_environment


def _run_raw(cir, cwd):
    raw = cwd / "out.raw"
    proc = subprocess.run(["ngspice", "-b", "-r", str(raw), str(cir)], cwd=cwd, capture_output=True, text=True,
                          timeout=120, env=ngspice_environment())
    assert proc.returncode == 0, proc.stdout[-2000:]
    return {p.kind: p.vectors for p in read_raw(raw.read_bytes())}


@pytest.mark.parametrize("inline", [False, True])
def test_a_written_folder_runs_after_it_is_moved(inline, tmp_path, capsys, ngspice_available):
    """Write to one root, move the folder to another, run it with plain ngspice -b from elsewhere:
    the same vectors (the model card travels with the netlists, or inside them)."""
    first = tmp_path / "a" / "mynets"
    argv = ["netlist", "diffpair_neuron", "--testbench", "--set", "w_in=120n", "--out", str(first)]
    assert main(argv + (["--inline-models"] if inline else [])) == 0
    capsys.readouterr()
    assert (first / "models" / "ptm65nm_bulk.lib").is_file() != inline
    reference = _run_raw(first / "diffpair_neuron_tb.cir", tmp_path)
    moved = tmp_path / "elsewhere" / "deep" / "mynets"
    moved.parent.mkdir(parents=True)
    shutil.move(str(first), str(moved))
    again = _run_raw(moved / "diffpair_neuron_tb.cir", tmp_path / "elsewhere")
    assert reference.keys() == again.keys()
    for kind in reference:
        for name, values in reference[kind].items():
            np.testing.assert_array_equal(values, again[kind][name])


def test_the_header_says_what_wrote_the_file(tmp_path, capsys):
    assert main(["netlist", "diffpair_neuron", "--set", "w_in=120n", "--set", "i_bias=6u", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    header = (tmp_path / "diffpair_neuron.cir").read_text().splitlines()[:6]
    text = "\n".join(header)
    assert f"with `dwcosim netlist diffpair_neuron --set w_in=120n --set i_bias=6u --out {tmp_path}`" in text
    assert "(git " in text  # the suite runs from a checkout
    sha = hashlib.sha256(model_card_path().read_bytes()).hexdigest()
    assert f"file models/ptm65nm_bulk.lib, SHA-256 {sha}" in text
    assert "(checked with ngspice-" in text


def test_the_same_command_writes_the_same_bytes(tmp_path, capsys):
    for k in (1, 2):
        assert main(["netlist", "--all", "--out", str(tmp_path / "n")]) == 0
    capsys.readouterr()
    first = {p.name: p.read_bytes() for p in (tmp_path / "n").rglob("*") if p.is_file()}
    assert main(["netlist", "--all", "--out", str(tmp_path / "n"), "--check"]) == 0
    assert len(first) >= 23


def test_a_command_line_cannot_inject_a_card(tmp_path, capsys):
    out = tmp_path / "x\n.control\nshell touch canary\n.endc"
    assert main(["netlist", "diffpair_neuron", "--out", str(out)]) == 0
    capsys.readouterr()
    text = (out / "diffpair_neuron.cir").read_text()
    assert "\n.control" not in text and "\\n.control" in text.splitlines()[2]


def test_inline_models_with_a_missing_card_is_exit_2(tmp_path, capsys, monkeypatch):
    import circuits.model_cards as cards

    monkeypatch.setattr(cards, "model_card_path", lambda: tmp_path / "gone.lib")
    import cosim.commands.blocks  # noqa: F401  (the command looks the card up through the module)

    assert main(["netlist", "diffpair_neuron", "--inline-models", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--inline-models: the model card" in err and "is missing" in err
    assert not (tmp_path / "o").exists()
