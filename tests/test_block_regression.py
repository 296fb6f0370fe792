"""One regression test per registered block, generated from the registry (as gdsfactory does for
its cells): the block's characterization at its defaults against ``tests/reference/<block>.json``.

A metric that drifts by more than its stored tolerance (0.1 % of its value, plus a per-unit floor),
a metric that appears or disappears, or a change of the checks' pass/fail fails here. After an
intended change, regenerate with ``make references`` and commit the files with the change.
"""

import json
from pathlib import Path

import pytest

from circuits.registry import all_blocks
from cosim.characterize.regression import COMMAND, compare, model_card_sha256

REFERENCE_DIR = Path(__file__).resolve().parent / "reference"
BLOCKS = [b.name for b in all_blocks()]


def _reference(block: str) -> dict:
    path = REFERENCE_DIR / f"{block}.json"
    assert path.is_file(), f"{block} has no reference file {path}; run {COMMAND}"
    return json.loads(path.read_text())


@pytest.mark.parametrize("block", BLOCKS)
def test_block_matches_its_reference(block, default_characterization):
    from cosim.engines.version import ngspice_version

    assert next(b for b in all_blocks() if b.name == block).characterizer, f"{block} names no characterizer"
    ref = _reference(block)
    assert ref["model_card_sha256"] == model_card_sha256(), f"the model card changed since {block}.json: {COMMAND}"
    assert ref["ngspice_version"] == ngspice_version(), f"{block}.json was made with {ref['ngspice_version']}"
    result = default_characterization(block)
    problems = compare(ref, result.metrics, result.ok)
    assert not problems, f"{block} differs from tests/reference/{block}.json:\n  " + "\n  ".join(problems)


def test_every_reference_file_belongs_to_a_registered_block():
    assert sorted(p.stem for p in REFERENCE_DIR.glob("*.json")) == sorted(BLOCKS)


def test_a_drift_the_limit_bands_allowed_is_caught():
    """lambda_circuit 5.99 -> 6.5 stays inside the paper's +-10 % band; the reference refuses it."""
    ref = _reference("diffpair_neuron")
    metrics = {k: float(v["value"]) for k, v in ref["metrics"].items()}
    assert compare(ref, metrics, ref["ok"]) == []
    drifted = dict(metrics, lambda_circuit=6.5)
    assert [p.split(":")[0] for p in compare(ref, drifted, ref["ok"])] == ["lambda_circuit"]
    within = dict(metrics, lambda_circuit=metrics["lambda_circuit"] * (1 + 0.5e-3))
    assert compare(ref, within, ref["ok"]) == []
    missing = {k: v for k, v in metrics.items() if k != "A_V"}
    assert compare(ref, dict(missing, new_metric=1.0), False) == [
        "A_V: in the reference, not measured any more", "new_metric: measured (1) but not in the reference",
        "checks: ok = False, reference ok = True"]
