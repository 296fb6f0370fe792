"""A cached sweep result is keyed by the whole import closure of the code that computed it
(issue 11, item 11): editing a module a characterizer imports, not just its own file, misses
the cache."""

import json

import pytest

from cosim.sweep import fingerprint
from cosim.sweep.targets import BlockTarget


@pytest.fixture(autouse=True)
def own_store(tmp_path, monkeypatch):
    """Each test its own fingerprint store and empty process caches."""
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    for cached in (fingerprint._origin, fingerprint._imports_of, fingerprint.code_fingerprint):
        cached.cache_clear()
    yield
    for cached in (fingerprint._origin, fingerprint._imports_of, fingerprint.code_fingerprint):
        cached.cache_clear()


def test_the_closure_follows_imports_inside_functions_and_packages():
    current = fingerprint.import_closure("cosim.characterize.current_neuron")
    assert "cosim.characterize.fitting" in current  # the tan-sigmoid fit it borrows
    assert "circuits.blocks.current_neuron" in current and "circuits.params" in current
    assert "cosim.characterize" in current  # the package's __init__ runs on import
    opamp = fingerprint.import_closure("cosim.characterize.opamp")
    assert {"cosim.characterize.opamp_metrics", "cosim.characterize.measures"} <= set(opamp)
    assert all(m.split(".")[0] in ("circuits", "cosim") for m in opamp)  # numpy, scipy not followed


@pytest.mark.parametrize("block, edited", [("current_neuron", "cosim.characterize.fitting"),
                                           ("opamp", "cosim.characterize.measures"),
                                           ("gain_chain", "circuits.validate")])
def test_editing_any_module_of_the_closure_changes_the_cache_key(block, edited, tmp_path, monkeypatch):
    before = BlockTarget(block, {})._compute_code_hash()
    original = fingerprint._origin(edited)
    copy = tmp_path / original.name
    copy.write_text(original.read_text() + "\n# an edit\n")
    real = fingerprint._origin.__wrapped__
    for cached in (fingerprint._origin, fingerprint._imports_of, fingerprint.code_fingerprint):
        cached.cache_clear()
    monkeypatch.setattr(fingerprint, "_origin", lambda m: copy if m == edited else real(m))
    try:
        assert BlockTarget(block, {})._compute_code_hash() != before
    finally:
        monkeypatch.undo()
        for cached in (fingerprint._imports_of, fingerprint.code_fingerprint):
            cached.cache_clear()
    assert BlockTarget(block, {})._compute_code_hash() == before


def test_the_stored_fingerprint_is_reused_until_a_file_of_the_closure_changes(tmp_path, monkeypatch):
    first = fingerprint.code_fingerprint("cosim.characterize.current_neuron")
    store = json.loads((tmp_path / "cache" / "code-fingerprints.json").read_text())
    entry = store["cosim.characterize.current_neuron"]
    assert entry["sha256"] == first and "cosim.characterize.fitting" in entry["files"]
    fingerprint.code_fingerprint.cache_clear()
    parsed = []
    real = fingerprint.import_closure
    monkeypatch.setattr(fingerprint, "import_closure", lambda *m: parsed.append(m) or real(*m))
    assert fingerprint.code_fingerprint("cosim.characterize.current_neuron") == first and parsed == []  # reused
    entry["files"]["cosim.characterize.fitting"][2] -= 1  # as if fitting.py had been touched since
    (tmp_path / "cache" / "code-fingerprints.json").write_text(json.dumps(store))
    fingerprint.code_fingerprint.cache_clear()
    assert fingerprint.code_fingerprint("cosim.characterize.current_neuron") == first and len(parsed) == 1
