"""Issue 11, item 5: a sweep over the point limit is refused before anything large is built."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from circuits.errors import InputError
from cosim.sweep.spec import MAX_POINTS, spec_from_mapping

REPO = Path(__file__).resolve().parents[1]

OVER_THE_LIMIT = {
    "grid_num": {"block": "diffpair_neuron", "params": {"w_in": {"lin": ["60n", "1u"], "num": 1_000_000_000}}},
    "grid_product": {"block": "diffpair_neuron", "params": {
        "w_in": {"lin": ["60n", "1u"], "num": 1000}, "l_in": {"lin": ["80n", "1u"], "num": 1001}}},
    "lhs_samples": {"block": "diffpair_neuron", "method": "lhs", "samples": 300_000_000,
                    "params": {"w_in": {"lin": ["60n", "1u"]}}},
    "montecarlo_samples": {"block": "diffpair_neuron", "params": {"w_in": ["60n"]},
                           "montecarlo": {"samples": 300_000_000}},
}

# Each spec in-process, under a 2 GiB address-space limit (a 1e9-point axis alone is 8 GB
# of floats), with tracemalloc measuring what was allocated before the refusal.
PROBE = r"""
import json, resource, sys, time, tracemalloc
resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
from circuits.errors import InputError
from cosim.sweep.spec import spec_from_mapping
specs = json.loads(sys.argv[1])
report = {}
for name, data in specs.items():
    tracemalloc.start()
    start = time.perf_counter()
    try:
        spec_from_mapping(data).points()
        outcome = "accepted"
    except InputError as exc:
        outcome = str(exc)
    except MemoryError:
        outcome = "MemoryError"
    seconds = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    report[name] = {"outcome": outcome, "seconds": seconds, "peak_bytes": peak}
print(json.dumps(report))
"""


def test_counts_are_checked_before_anything_is_built():
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(OVER_THE_LIMIT)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    for name, r in report.items():
        assert f"at most {MAX_POINTS} are allowed" in r["outcome"], (name, r)
        assert r["seconds"] < 1.0 and r["peak_bytes"] < 1 << 20, (name, r)  # under 1 MiB
    assert "the sweep has 1000000000 points" in report["grid_num"]["outcome"]
    assert "1001000 points" in report["grid_product"]["outcome"]
    assert "300000000 Monte-Carlo samples" in report["montecarlo_samples"]["outcome"]


def _address_space_limit() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


@pytest.mark.parametrize("options", [["--mc", "300000000"],
                                     ["--method", "lhs", "--samples", "300000000"]])
def test_command_line_refuses_with_exit_2(tmp_path, options):
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "--block", "diffpair_neuron",
                           "--vary", "w_in=lin:60n:1u" if "lhs" in options else "w_in=60n", *options,
                           "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=60,
                          preexec_fn=_address_space_limit)
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("dwcosim sweep: error: the sweep has 300000000 points")
    assert done.stderr.count("\n") == 1 and not out.exists()


def test_count_matches_the_points_and_the_limit_itself_is_allowed():
    spec = spec_from_mapping({"block": "diffpair_neuron", "params": {
        "w_in": ["60n", "120n", "240n"], "i_bias": {"log": ["2u", "10u"], "num": 2}},
        "montecarlo": {"samples": 2}})
    assert spec.count() == len(spec.points()) == 12
    at_limit = spec_from_mapping({"block": "diffpair_neuron", "params": {
        "w_in": {"lin": ["60n", "1u"], "num": 1000}, "l_in": {"lin": ["80n", "1u"], "num": 1000}}})
    assert at_limit.count() == MAX_POINTS
    with pytest.raises(InputError, match="needs num"):
        spec_from_mapping({"block": "diffpair_neuron", "params": {"w_in": {"lin": ["60n", "1u"]}}}).count()
