"""The main job (`make demo` = `dwcosim demo`): offline, on the golden stream, a self-contained report."""

import json

import pytest

from cosim.cli import main

pytestmark = pytest.mark.slow  # long SPICE or subprocess runs (CI runs them: `make test`)


def test_demo_writes_a_self_contained_report(tmp_path, monkeypatch, ngspice_available):
    monkeypatch.delenv("MNIST_DIR", raising=False)  # a fresh machine: no MNIST, golden stream
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "report"
    assert main(["demo", "--out", str(out)]) == 0
    html = (out / "index.html").read_text()
    assert html.count("data:image/png;base64,") >= 15  # blocks, Fig. 7(a)-(c) of each run
    assert "src=\"http" not in html and "src='http" not in html  # nothing fetched when opened
    for text in ("The paper&#x27;s claims beside ours", "What limits the match", "Fig. 7(b)", "Fig. 7(c)",
                 "needs MNIST", "What the ideal read path hides", "norton + parasitics + noise"):
        assert text in html, text
    summary = json.loads((out / "summary.json").read_text())
    rows = {r["configuration"]: r for r in summary["cosim"]}
    assert rows["current_neuron, 5ns pulses"]["i_write NRMSE"] < 0.02
    assert "golden" in rows["current_neuron, 5ns pulses"]["source"]
    assert len(list((out / "netlists").glob("*.cir"))) >= 18
    steps = [r for r in summary["read_path"] if r["configuration"].startswith("Fig. 7(c)")]
    assert [r["read path"] for r in steps] == ["ideal", "norton", "norton + parasitics", "norton + parasitics + noise"]
    assert steps[0]["i_write NRMSE"] < 0.02 and steps[-1]["seeds"] == 5
    assert (out / "read_path" / "fig7c" / "read_ladder.png").is_file()
