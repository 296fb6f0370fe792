"""Stage probes and the stage budget: where along the feedback's path a write's error is made.

Block.stage_probes (every registered block that declares them: its nodes are in its rendered subcircuit), the
harness's probe_stages (stage_<name>_V columns, refused for a feedback without probes), the budget's arithmetic
and refusals, and ``dwcosim cosim --stage-budget``.
"""

from __future__ import annotations

import dataclasses
import json
import re
import types

import numpy as np
import pytest

from _mnist import mnist_dir
from circuits.errors import InputError
from circuits.registry import StageProbe, all_blocks, get_block
from circuits.render import render_subckt
from cosim.cli import main
from cosim.cosimulation import harness
from cosim.cosimulation.stage_budget import _lateness, check_pair, own_lateness, stage_budget, y_share_nrmse

PROBED = [b.name for b in all_blocks() if b.stage_probes is not None]
#: Configurations whose probes differ: the Gilbert input cells and the steering line.
PROBE_CASES = [{"n_inputs": 2, "input_stage": 0}, {"n_inputs": 2, "input_stage": 1}, {"n_inputs": 0},
               {"n_inputs": 1, "i_write_per_dw_a": 2e-6}]


def _nodes_of(subckt: str) -> set[str]:
    """Every node an element line of a rendered subcircuit touches, and its ports (the tokens of its lines)."""
    nodes = set()
    for line in subckt.splitlines():
        if line and not line.startswith(("*", ".ends", "+")):
            nodes.update(re.split(r"[\s=()]+", line.lower()))
    return nodes


@pytest.mark.parametrize("name", PROBED)
@pytest.mark.parametrize("overrides", PROBE_CASES)
def test_every_stage_probe_names_a_node_of_its_block(name, overrides):
    block = get_block(name)
    values = block.resolve({k: v for k, v in overrides.items() if k in block.schema})
    probes = block.stage_probes(values)
    assert probes and len({p.name for p in probes}) == len(probes)
    nodes = _nodes_of(render_subckt(block, values, "dut"))
    for probe in probes:
        for node in (probe.node_p, probe.node_n):
            assert node is None or node in nodes, f"{name} {overrides}: {probe.name}'s node {node} is not in the deck"


def test_opfree_feedback_probes_follow_its_input_stage():
    block = get_block("opfree_feedback")
    steering = [p.name for p in block.stage_probes(block.resolve({"n_inputs": 2, "input_stage": 1}))]
    gilbert = [p.name for p in block.stage_probes(block.resolve({"n_inputs": 2, "input_stage": 0}))]
    assert steering[-2:] == ["preamp", "dw_line"] and "input_1_cell" not in steering
    assert gilbert[-2:] == ["input_1_cell", "input_2_cell"] and "dw_line" not in gilbert
    assert steering[:6] == gilbert[:6] == ["followers", "squarer", "target_sum", "one_minus_y2_sum", "dw",
                                           "bias_stage"]


@pytest.mark.parametrize("overrides", PROBE_CASES)
def test_opfree_feedback_stage_inputs_are_recorded_before_them(overrides):
    block = get_block("opfree_feedback")
    values = block.resolve(overrides)
    stages = harness.stage_vectors(block, values, {"dw": "dw", "dwn": "dwn"}, "feedback")
    assert [s[0] for s in stages] == [p.name for p in block.stage_probes(values)]
    assert stages[0][4] == ("neuron",) and all(s[2].startswith("v(") for s in stages)
    assert ("dw", "the dw cell's output: (Y - y)(1 - y^2)", "v(dw)", "v(dwn)",
            ("target_sum", "one_minus_y2_sum"), ()) in stages  # a port is read on its net, not inside the instance


def test_stage_vectors_refuse_an_input_not_recorded_before():
    wrong = [StageProbe("late", "sfp", "sfn", "", ("squarer",)), StageProbe("squarer", "sqp", "sqn", "")]
    block = dataclasses.replace(get_block("opfree_feedback"), stage_probes=lambda v: wrong)
    with pytest.raises(ValueError, match="late's inputs"):
        harness.stage_vectors(block, block.resolve({}), {}, "feedback")


def _fake(samples, t_sample):
    stages = [{"name": "a", "column": "stage_a_V", "inputs": [], "description": "", "nodes": []},
              {"name": "b", "column": "stage_b_V", "inputs": ["a"], "description": "", "nodes": []}]
    return types.SimpleNamespace(samples=samples, stages=stages, config=types.SimpleNamespace(t_sample_s=t_sample))


def test_own_lateness_separates_a_stage_s_lag_from_its_input_s():
    u_settled = np.sin(np.arange(40.0))
    u_fast = 0.8 * u_settled + 0.2 * np.roll(u_settled, 1)  # the input lags
    f = lambda u: 1 + 3 * u ** 2  # noqa: E731  a memoryless stage: all its lateness is its input's
    settled = _fake([{"stage_a_V": u, "stage_b_V": f(u)} for u in u_settled], 5e-9)
    fast = _fake([{"stage_a_V": u, "stage_b_V": f(u)} for u in u_fast], 1e-9)
    stage = fast.stages[1]
    assert own_lateness(fast, settled, fast.stages[0]) is None  # no inputs recorded
    memoryless = own_lateness(fast, settled, stage)
    assert memoryless["own"] < 1e-9 and memoryless["fit_residual"] < 1e-9
    assert _lateness(np.array([f(u) for u in u_fast]), f(u_settled)) > 0.05
    # the same stage lagging on its own: its output mixes in the previous sample's
    lagging = _fake([{"stage_a_V": u, "stage_b_V": 0.7 * f(u) + 0.3 * f(p)} for u, p in
                     zip(u_fast, np.roll(u_fast, 1))], 1e-9)
    assert own_lateness(lagging, settled, stage)["own"] > 0.05


def test_stage_probe_refuses_a_bad_node():
    with pytest.raises(ValueError, match="node"):
        StageProbe("x", "a b", None, "")
    with pytest.raises(ValueError):
        StageProbe("bad name", "a", None, "")


def test_probe_stages_refused_for_a_feedback_without_probes(monkeypatch):
    blocks = {b.name: b for b in all_blocks()}
    bare = dataclasses.replace(blocks["sgd_feedback"], stage_probes=None)
    monkeypatch.setattr(harness, "get_block", lambda name: bare if name == "sgd_feedback" else blocks[name])
    with pytest.raises(InputError, match="declares no stages") as err:
        harness.CosimConfig(neuron="current", probe_stages=True)
    assert err.value.field == "probe_stages" and "allowed with: current_opfree" in str(err.value)
    harness.CosimConfig(neuron="current_opfree", probe_stages=True)


def test_sgd_feedback_probes_follow_its_sign_and_inputs():
    block = get_block("sgd_feedback")
    neg = block.stage_probes(block.resolve({"n_inputs": 1, "i_write_per_dw_a": -2e-6}))
    pos = block.stage_probes(block.resolve({"n_inputs": 1, "i_write_per_dw_a": 2e-6}))
    assert [p.name for p in neg if "bias" in p.feeds] == ["bias_inverter"]
    assert [p.name for p in pos if "bias" in p.feeds] == ["dw"] and "bias_inverter" not in [p.name for p in pos]
    assert [p.name for p in pos][-2:] == ["input_1_cell", "input_1_subtractor"]


@pytest.fixture(scope="module")
def golden_pair(shared_engine):
    """current_opfree on the golden stream at 1 ns and at 5 ns per sample, stages probed."""
    fast = harness.CosimConfig(neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, probe_stages=True)
    return (harness.run(fast, shared_engine), harness.run(dataclasses.replace(fast, t_sample=5e-9), shared_engine))


def test_probed_run_records_every_stage_and_its_writes_are_unchanged(golden_pair, shared_engine):
    fast, _ = golden_pair
    names = [s["name"] for s in fast.stages]
    assert names[0] == "neuron" and names[1:] == [p.name for p in get_block("opfree_feedback").stage_probes(
        fast.feedback_values)]
    y_scale = fast.feedback_values["y_scale_v"]
    for s in fast.samples:
        assert set(s) >= {st["column"] for st in fast.stages}
        # the neuron stage is the harness's own y, in volts
        assert s["stage_neuron_V"] == pytest.approx(s["y_circuit"] * y_scale, rel=1e-9, abs=1e-12)
    plain = harness.run(dataclasses.replace(fast.config, probe_stages=False), shared_engine)
    assert not plain.stages and "stage_dw_V" not in plain.samples[0]
    # saving more vectors does not change what is simulated
    np.testing.assert_allclose([s["i_write_circuit_A"] for s in plain.samples],
                               [s["i_write_circuit_A"] for s in fast.samples], rtol=0, atol=1e-12)


def test_budget_splits_the_bias_write_into_settling_and_static(golden_pair):
    fast, settled = golden_pair
    budget = stage_budget(fast, settled)
    bias = budget["writes"][0]
    assert bias["name"] == "bias" and bias["nrmse"] == pytest.approx(fast.metrics["i_write"]["nrmse"], rel=1e-9)
    # RMS obeys the triangle inequality: the whole error lies between the parts' difference and their sum
    assert abs(bias["settling_nrmse"] - bias["static_nrmse"]) - 1e-12 <= bias["nrmse"]
    assert bias["nrmse"] <= bias["settling_nrmse"] + bias["static_nrmse"] + 1e-12
    assert budget["settled_unsettled_samples"] == 0
    stages = {s["name"]: s for s in budget["stages"]}
    # the bias stage drives the write through a fixed divider: its lateness is the write's settling part
    assert stages["bias_stage"]["lateness"] == pytest.approx(bias["settling_nrmse"], rel=0.15)
    assert all(s["settled_range_V"] > 0 and 0 < s["lateness"] < 1 for s in budget["stages"])
    # each stage but the neuron has its own figure, from a fit that describes it on the settled run
    assert stages["neuron"]["own_lateness"] is None
    for name, s in stages.items():
        if name != "neuron":
            assert s["fit_residual"] < 0.01 and 0 <= s["own_lateness"] < 1, name
    # the bias write is the bias stage through a resistive divider: nothing of its own to settle
    assert bias["fed_by"] == ["bias_stage"] and bias["own_lateness"] < 0.005
    # at 1 ns the squarer's lateness is mostly its input's, scaled by its slope (2 y): its own is less than half
    assert stages["squarer"]["own_lateness"] < 0.5 * stages["squarer"]["lateness"]


def test_y_share_is_zero_for_the_analytic_y_and_grows_with_an_error(golden_pair):
    fast, _ = golden_pair
    exact = dataclasses.replace(fast, samples=[{**s, "y_circuit": s["y_analytic"]} for s in fast.samples])
    assert y_share_nrmse(exact) < 1e-9  # the formula and scale are the stream's own
    off = dataclasses.replace(fast, samples=[{**s, "y_circuit": s["y_analytic"] + 0.05} for s in fast.samples])
    assert y_share_nrmse(off) > 0.01


def test_budget_refuses_a_pair_that_is_not_one_run_at_two_sample_times(golden_pair):
    fast, settled = golden_pair
    with pytest.raises(InputError, match="slower"):
        check_pair(settled, fast)
    other = dataclasses.replace(settled, config=dataclasses.replace(settled.config, sample_fraction=0.8))
    with pytest.raises(InputError, match="sample_fraction"):
        check_pair(fast, other)
    unprobed = dataclasses.replace(settled, stages=[])
    with pytest.raises(InputError, match="probe_stages"):
        check_pair(fast, unprobed)


def test_cli_stage_budget_files_and_steering_stages(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["cosim", "--neuron", "current_opfree", "--t-sample", "1n", "--input", "300",
               "--set-feedback", "input_stage=1", "--iterations", "0:20", "--stage-budget", "5n",
               "--mnist", str(mnist_dir()), "--json", "--out", str(out)])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    budget = data["stage_budget"]
    assert [s["name"] for s in budget["stages"]][-2:] == ["preamp", "dw_line"]
    assert [w["name"] for w in budget["writes"]] == ["bias", "input_300"]
    assert budget["writes"][1]["fed_by"] == ["dw_line", "x"] and 0 < budget["writes"][1]["own_lateness"] < 1
    assert budget["settled_t_sample_s"] == 5e-9 and budget["leaves_out"]
    assert json.loads((out / "stage_budget.json").read_text()) == budget
    assert (out / "stage_budget.csv").read_text().splitlines()[0].startswith("kind,name,lateness")
    assert (out / "stage_budget.png").read_bytes()[:4] == b"\x89PNG"
    assert "stage_dw_line_V" in (out / "samples.csv").read_text().splitlines()[0]
    assert len(json.loads((out / "netlists" / "decks.json").read_text())["decks"]) == 2  # both runs are recorded


@pytest.mark.parametrize("args, words", [
    (["--t-sample", "1n", "--stage-budget", "0.5n"], "--stage-budget: must be a finite number in (1e-09"),
    (["--iterations", "0:30", "--chunk", "20", "--stage-budget", "5n"], "the stage budget runs one window"),
    (["--t-sample", "1n", "--stage-budget", "5n", "--read", "norton", "--noise"], "not with --noise"),
    (["--stage-budget", "5n", "--read-ladder"], "not with --read-ladder"),
])
def test_cli_stage_budget_refusals(tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    out = tmp_path / "o"
    neuron = [] if "--neuron" in args else ["--neuron", "current_opfree"]
    assert main(["cosim", *neuron, *args, "--out", str(out)]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_gilbert_input_writes_are_fed_by_their_own_cells(shared_engine):
    fast = harness.CosimConfig(neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=(300,), stop=12,
                               feedback_overrides={"input_stage": 0}, probe_stages=True)
    stream, _ = harness.load_stream(fast, mnist_dir())
    budget = stage_budget(harness.run(fast, shared_engine, stream=stream),
                          harness.run(dataclasses.replace(fast, t_sample=5e-9), shared_engine, stream=stream))
    cell = next(s for s in budget["stages"] if s["name"] == "input_1_cell")
    assert cell["own_lateness"] is None  # its x is not recorded
    write = budget["writes"][1]
    assert write["fed_by"] == ["input_1_cell"] and write["own_lateness"] is not None


def test_the_papers_feedback_at_1ns_lags_in_its_op_amp_subtractors(shared_engine):
    """The paper's path (current neuron, sgd_feedback) at 1 ns per sample on the golden stream: the followers add
    nothing of their own, the op-amp subtractors do (s_dw's gain makes it the slowest), and the bias write's error
    is nearly all settling."""
    fast = harness.CosimConfig(neuron="current", pulse="0.5ns", t_sample=1e-9, probe_stages=True)
    budget = stage_budget(harness.run(fast, shared_engine),
                          harness.run(dataclasses.replace(fast, t_sample=5e-9), shared_engine))
    stages = {s["name"]: s for s in budget["stages"]}
    assert stages["followers"]["own_lateness"] < 0.01
    subtractors = ("y_subtractor", "one_minus_y2", "dw")
    assert max(stages[n]["own_lateness"] for n in subtractors) > 0.1
    assert stages["dw"]["own_lateness"] == max(s["own_lateness"] or 0 for s in budget["stages"])
    bias = budget["writes"][0]
    assert bias["fed_by"] == ["bias_inverter"] and bias["settling_nrmse"] > 5 * bias["static_nrmse"]
