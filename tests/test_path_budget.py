"""The committed path budget (docs/results/path_budget): stage budgets of the input-NRMSE study's points.

Its files are what its table gives, its cases are the input-NRMSE study's co-simulations (the same write NRMSE), one
case rerun gives the committed figures, and the findings the docs and the report quote hold in it.
"""

from __future__ import annotations

import pytest

from _committed import assert_files_are, committed_study
from _mnist import mnist_dir


def _committed():
    from cosim.paths import path_budget_path

    return committed_study(path_budget_path, "the path budget")


def _case(table, label):
    return next(c for c in table["cases"] if c["label"] == label)["budget"]


def _stage(budget, name):
    return next(s for s in budget["stages"] if s["name"] == name)


def test_the_committed_study_regenerates_its_files_and_has_every_case():
    from cosim.circuit_training import path_budget as pb

    path, table = _committed()
    assert_files_are(path.parent, pb.files(table))
    assert [(c["label"], c["t_sample_s"], tuple(c["iterations"]), c["neuron_parasitics"]) for c in table["cases"]] == [
        (label, t, window, parasitics) for label, _, t, window, parasitics in pb.CASES]
    assert table["settled_t_sample_s"] == pb.SETTLED_T_SAMPLE_S
    from cosim.cosimulation.stage_budget import LEAVES_OUT

    assert all(c["budget"]["leaves_out"] == LEAVES_OUT for c in table["cases"])  # the budget code that wrote it


def test_its_cases_are_the_input_nrmse_studys_co_simulations():
    """The same write NRMSE as the input-NRMSE study's steps and windows (rel 1e-6): probing saves more vectors, it
    does not change the circuit."""
    from cosim.paths import input_nrmse_path

    _, table = _committed()
    _, study = committed_study(input_nrmse_path, "the input-NRMSE study")
    for c in table["cases"]:
        if not c["neuron_parasitics"]:
            continue
        step = next(s for s in study["steps"] if s["name"] == c["step"])
        if c["iterations"] == study["iterations"]:
            want = step["by_t"][f"{c['t_sample_s'] * 1e9:g}ns"]["cosim"]
            want = [want["cosim_i_write_nrmse_bias"], want["cosim_i_write_nrmse_input_300"],
                    want["cosim_i_write_nrmse_input_400"]]
        else:
            w = next(w for w in study["windows"] if w["step"] == c["step"] and w["iterations"] == c["iterations"]
                     and w["t_sample_s"] == c["t_sample_s"])
            want = [w[k]["nrmse"] for k in ("bias", "input_300", "input_400")]
        assert [w["nrmse"] for w in c["budget"]["writes"]] == pytest.approx(want, rel=1e-6), c["label"]


def test_a_case_rerun_gives_the_committed_budget(shared_engine):
    from cosim.circuit_training import path_budget as pb
    from cosim.paths import input_nrmse_path

    _, table = _committed()
    _, study = committed_study(input_nrmse_path, "the input-NRMSE study")
    label, which, t, window, parasitics = pb.CASES[3]
    budget = pb.case_budget(shared_engine, study["steps"][which], t, window, parasitics, mnist_dir())
    committed = _case(table, label)
    for got, want in zip(budget["stages"], committed["stages"]):
        assert got["name"] == want["name"]
        assert got["lateness"] == pytest.approx(want["lateness"], abs=1e-6)
        assert (got["own_lateness"] or 0) == pytest.approx(want["own_lateness"] or 0, abs=1e-6)
    for got, want in zip(budget["writes"], committed["writes"]):
        for key in ("nrmse", "settling_nrmse", "static_nrmse", "own_lateness"):
            assert got[key] == pytest.approx(want[key], abs=1e-6), (got["name"], key)


def test_the_findings_the_docs_quote():
    """At 1 ns no stage's own lag reaches 0.03 and the lag accumulates to the line; at 0.5 ns the neuron's parasitics
    make little of the inputs' error (without them both inputs stay above 0.18), the squarer, the line and input 400's
    cells lag on their own by 0.05 or more; the bias write adds nothing of its own (a resistive divider); on iterations
    100-150 the stages are about as late as on the golden window while the inputs' NRMSE is many times larger."""
    _, table = _committed()
    one, half = _case(table, "last step, 1 ns"), _case(table, "last step, 0.5 ns")
    bare, late = _case(table, "last step, 0.5 ns, no neuron parasitics"), _case(table, "last step, 1 ns, iterations 100-150")
    assert max(s["own_lateness"] or 0 for s in one["stages"]) < 0.03
    assert max(w["own_lateness"] for w in one["writes"]) < 0.03
    assert _stage(one, "dw_line")["lateness"] > 3 * _stage(one, "followers")["lateness"]
    assert _stage(bare, "neuron")["lateness"] < 0.02 < 0.05 < _stage(half, "neuron")["lateness"]
    assert min(w["nrmse"] for w in bare["writes"][1:]) > 0.18
    for name in ("squarer", "dw_line"):
        assert _stage(half, name)["own_lateness"] > 0.05, name
    assert half["writes"][2]["own_lateness"] > 0.05
    assert all(c["budget"]["writes"][0]["own_lateness"] < 0.005 for c in table["cases"])
    assert _stage(late, "dw_line")["lateness"] < 1.2 * _stage(half, "dw_line")["lateness"]
    assert min(w["nrmse"] for w in late["writes"][1:]) > 5 * max(w["nrmse"] for w in one["writes"][1:])
    assert all(s["fit_residual"] is None or s["fit_residual"] < 0.01 for c in table["cases"]
               for s in c["budget"]["stages"])
    # the paper's path at 1 ns (ideal read): its op-amp subtractor s_dw lags on its own ten times as much as any stage
    # of the steering point at 1 ns, and its inputs are twice the steering point's
    paper = table["paper"]["budget"]
    dw = _stage(paper, "dw")
    assert dw["own_lateness"] == max(s["own_lateness"] or 0 for s in paper["stages"])
    assert dw["own_lateness"] > 10 * max(s["own_lateness"] or 0 for s in one["stages"])
    assert min(w["nrmse"] for w in paper["writes"][1:]) > 2 * max(w["nrmse"] for w in one["writes"][1:])


def test_the_report_sentence_names_the_stages():
    from cosim.circuit_training.path_budget import summary_line

    _, table = _committed()
    line = summary_line(table)
    assert "at 1 ns the largest own lags are small (" in line and "dw_line" in line and "squarer" in line
    assert "the feedback's own stages, not the neuron's parasitics, make most of the 0.5 ns error" in line
    assert "The paper's path at 1 ns on the ideal read lags in its op-amp subtractors: own lags up to dw 0.321" in line
    assert summary_line(None).startswith("no committed path budget")
