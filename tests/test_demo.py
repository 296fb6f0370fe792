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
    # energy per sample from the transient, beside what it leaves out (issue 14)
    e = rows["current_neuron, 5ns pulses"]
    assert e["E/sample total (J)"] > e["E/sample feedback (J)"] > e["E/sample write (J)"] > 0
    assert "Energy per sample, from the transient" in html and "Leaves out: clocking" in html
    assert len(list((out / "netlists").glob("*.cir"))) >= 18
    ladder = ["ideal", "norton", "norton + parasitics", "norton + parasitics + noise"]
    steps = [r for r in summary["read_path"] if r["configuration"] == "Fig. 7(c): current_neuron, 5ns"]
    assert [r["read path"] for r in steps] == ladder
    assert steps[0]["i_write NRMSE"] < 0.02 and steps[-1]["seeds"] == 5
    assert steps[1]["i_write NRMSE"] > 0.5  # the column's 7 S take the current neuron's input away
    vg = [r for r in summary["read_path"] if "vg_front_end" in r["configuration"]]
    assert [r["read path"] for r in vg] == ladder and vg[1]["front end"] == "virtual_ground"
    for where in ("fig7b", "fig7c", "fig7c_virtual_ground"):
        assert (out / "read_path" / where / "read_ladder.png").is_file()
    # The numbers README.md and docs/read_path.md quote (ngspice 39, golden stream, seeds 0-4): 5 %
    # on the noiseless steps, 15 % on the noise means (seeded, but y saturates, so small solver
    # differences move a seed's write), so a stale table fails here.
    documented = {"Fig. 7(c): current_neuron, 5ns": (0.0052, 0.646, 0.646, 0.646),
                  "Fig. 7(b): voltage_neuron, 0.5ns": (0.538, 0.688, 0.688, 0.157),
                  "Fig. 7(c): current_neuron, 5ns, vg_front_end at V_source 0.3 V": (0.0052, 0.113, 0.110, 0.290)}
    for key, numbers in documented.items():
        got = [r["i_write NRMSE"] for r in summary["read_path"] if r["configuration"] == key]
        assert got[:3] == pytest.approx(numbers[:3], rel=0.05), (key, got)
        assert got[3] == pytest.approx(numbers[3], rel=0.15), (key, got)
    fig7b_noise = next(r for r in summary["read_path"] if r["configuration"] == "Fig. 7(b): voltage_neuron, 0.5ns"
                       and r["read path"].endswith("noise"))
    assert fig7b_noise["i_write NRMSE over RMS"] == pytest.approx(1.05, rel=0.1)  # the no-write floor
    # issue 19: the op-amp-free feedback beside the paper's at 1 ns per sample (ideal read path)
    assert "Two learning paths at nanosecond samples" in html
    assert "67.4 pJ for resistance summation" in html and "With row gating, 30 of 30 cells" in html  # committed
    assert "gated steering input cells (PMOS mirror 4 um, 8 uA standby; committed" in html  # the third path's row
    fast = {r["feedback_block"]: r for r in summary["fast_path"]}
    assert fast["opfree_feedback"]["i_write NRMSE"] <= 0.10 < fast["sgd_feedback"]["i_write NRMSE"]
    assert fast["opfree_feedback"]["E/sample feedback (J)"] < fast["sgd_feedback"]["E/sample feedback (J)"]


def test_demo_at_another_temperature(tmp_path, monkeypatch, ngspice_available, capsys):
    """--temp reaches every circuit with MOSFETs (netlists/ included), the report says which parts have
    no temperature model, and the result moves (the trims were solved at 27 C)."""
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    assert main(["demo", "--out", str(tmp_path / "bad"), "--temp", "200"]) == 2
    assert "--temp" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    out = tmp_path / "hot"
    assert main(["demo", "--out", str(out), "--temp", "85", "--quiet"]) == 0
    html = (out / "index.html").read_text()
    assert "Operating conditions: 85 C, TT" in html and "the blocks crossbar, dw_synapse, opamp_macro" in html
    assert ".temp 85\n" in (out / "netlists" / "diffpair_neuron_tb.cir").read_text()
    assert ".temp 27\n" in (out / "netlists" / "dw_synapse_tb.cir").read_text()  # no temperature model
    rows = {r["configuration"]: r for r in json.loads((out / "summary.json").read_text())["cosim"]}
    assert rows["current_neuron, 5ns pulses"]["i_write NRMSE"] > 5 * 0.0052  # measured 0.090 (0.0052 at 27 C)
