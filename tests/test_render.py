"""Registry, safe rendering, committed netlists and their freshness."""

import subprocess
from pathlib import Path

import pytest

from circuits.errors import ParameterError
from circuits.registry import all_blocks, get_block
from circuits.render import file_name, render, render_all
from cosim.cli import main

REPO = Path(__file__).resolve().parents[1]
NETLISTS = REPO / "netlists"
BLOCK_NAMES = [b.name for b in all_blocks()]


def test_registry_lists_blocks():
    assert "diffpair_neuron" in BLOCK_NAMES
    with pytest.raises(ParameterError, match="known blocks"):
        get_block("no_such_block")


@pytest.mark.parametrize("name", BLOCK_NAMES)
def test_every_block_has_a_sane_schema(name):
    block = get_block(name)
    assert block.params, name
    for p in block.params:
        assert p.unit and p.description and p.min <= p.default <= p.max
    for port in block.ports:
        assert port.kind in ("supply", "input", "output", "reference")


#: What `make netlists` runs: the provenance line of every committed netlist.
MAKE_NETLISTS = "dwcosim netlist --all --out netlists"


@pytest.fixture(scope="module")
def committed_decks():
    from cosim.engines.version import deck_provenance

    return render_all(deck_provenance(MAKE_NETLISTS))


@pytest.mark.parametrize("name", BLOCK_NAMES)
@pytest.mark.parametrize("kind", ["block", "testbench"])
def test_committed_netlist_is_current(name, kind, committed_decks):
    """Fails when netlists/ differs from what the code renders (its git commit aside): run `make netlists`."""
    from circuits.render import without_commit

    path = NETLISTS / file_name(name, kind)
    assert path.is_file(), f"{path} missing: run `make netlists`"
    assert without_commit(path.read_text()) == without_commit(committed_decks[file_name(name, kind)]), \
        f"{path} is stale: run `make netlists`"


def test_no_extra_committed_netlists(committed_decks):
    from circuits.model_cards import model_card_path

    assert {p.name for p in NETLISTS.glob("*.cir")} == set(committed_decks)
    assert (NETLISTS / "models" / "ptm65nm_bulk.lib").read_bytes() == model_card_path().read_bytes()


@pytest.mark.slow  # one ngspice process per committed deck
@pytest.mark.parametrize("name", BLOCK_NAMES)
@pytest.mark.parametrize("kind", ["block", "testbench"])
def test_committed_netlist_runs_with_plain_ngspice_from_anywhere(name, kind, tmp_path, ngspice_available):
    path = NETLISTS / file_name(name, kind)
    proc = subprocess.run(["ngspice", "-b", str(path)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "error" not in (proc.stdout + proc.stderr).lower().replace("error = 7", "")
    header = path.read_text().splitlines()[:6]
    assert header[0].startswith(f"* dwcosim {name}")
    assert any(f"with `{MAKE_NETLISTS}`" in line for line in header)


def test_netlist_header_lists_parameters():
    text = render("diffpair_neuron", {"w_in": "120n"}, "block").text()
    assert "*   w_in = 120n m" in text
    assert "w=120n" in text


INJECTION = "1u\n.control\nshell touch x\n.endc"


@pytest.mark.parametrize("value", [INJECTION, "1u .endc", "nan", "1e9", "-1u", "80n\nm1 a b c d ptm65n"])
def test_injection_through_cli_is_refused_and_writes_nothing(value, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    rc = main(["netlist", "diffpair_neuron", "--set", f"w_in={value}", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "w_in" in err and "[60n, 20u] m" in err or "w_in" in err and "not a number" in err
    assert not out.exists()
    assert not (tmp_path / "x").exists()


def test_unknown_parameter_is_refused(capsys, tmp_path):
    rc = main(["netlist", "diffpair_neuron", "--set", "w_inn=1u", "--out", str(tmp_path / "o")])
    assert rc == 2 and "w_inn" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_supply_span_constraint():
    with pytest.raises(ParameterError, match="exceeds the 1.2 V"):
        render("diffpair_neuron", {"vdd": "0.6", "vss": "-0.7"})


def test_strict_undefined_in_templates():
    import jinja2

    from circuits.render import _ENV

    with pytest.raises(jinja2.UndefinedError):
        _ENV.from_string("{{ p.no_such }}").render(p={})


def test_netlist_check_mode(tmp_path):
    assert main(["netlist", "--all", "--out", str(tmp_path)]) == 0
    assert main(["netlist", "--all", "--out", str(tmp_path), "--check"]) == 0
    first = sorted(tmp_path.glob("*.cir"))[0]
    first.write_text(first.read_text() + "* edited\n")
    assert main(["netlist", "--all", "--out", str(tmp_path), "--check"]) == 1


def test_every_registered_block_has_a_characterization_and_a_test():
    """One characterizer (cosim/characterize/<block>.py) and one test file per registered block."""
    from cosim.characterize import characterizable

    assert characterizable() == sorted(BLOCK_NAMES)
    for name in BLOCK_NAMES:
        assert (REPO / "tests" / f"test_{name}.py").is_file(), name
        assert (REPO / "docs" / "blocks" / f"{name}.md").is_file(), name
