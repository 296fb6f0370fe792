"""What the steering input writes need for NRMSE 0.10 at 1 ns (cosim.circuit_training.input_nrmse) and its levers.

Tolerance: the committed study regenerates its markdown from its JSON exactly, its node totals are the sum of its
terms (rel 1e-12), and a fresh co-simulation of its last step is the committed one (rel 1e-6: ngspice is
deterministic); the neuron at twice its tail and width and half its loads keeps its DC transfer (A and lambda_I within
0.5 %); a 1 um steering pair puts under 30 % of a 4 um pair's gate capacitance on the line; the last step's
calibrated Monte-Carlo is of its feedback point and yields >= 90 % (issue 19).
"""

import json

import pytest

from _committed import assert_files_are, committed_study
from _mnist import mnist_dir


def _committed():
    from cosim.paths import input_nrmse_path

    return committed_study(input_nrmse_path, "docs/results/input_nrmse")


def test_the_committed_study_regenerates_its_files_and_its_steps_are_cumulative():
    from cosim.circuit_training import input_nrmse as st

    path, table = _committed()
    assert_files_are(path.parent, st.files(table))
    expected = st.cumulative_steps()
    assert [s["name"] for s in table["steps"]] == [name for name, _ in st.STEPS]
    for step, want in zip(table["steps"], expected):
        assert {k: step[k] for k in ("neuron_gain", "neuron", "feedback")} == {
            k: want[k] for k in ("neuron_gain", "neuron", "feedback")}
        assert list(step["by_t"]) == ["1ns", "0.5ns"]
    assert table["steps"][-1]["feedback"] == {"i_standby": 1e-6, "w_st": 1e-6, "i_dw_buf": 0.5e-3}


def test_the_node_totals_are_their_terms():
    """Feedback (the gating study's golden counts), the node budget's learning-noise read side less its neuron, the
    co-simulated neuron and the virtual ground's output branch (class A at gain x the largest 1 mV current)."""
    from cosim.circuit_training.node_budget import node_budget

    _, table = _committed()
    learning = {p["t_sample_s"]: p for p in node_budget()["points"] if p["point"].startswith("learning noise")}
    for step in table["steps"]:
        for t, b in step["by_t"].items():
            t_s = float(t.removesuffix("ns")) * 1e-9
            p = learning[t_s]
            assert b["read_side_J"] == pytest.approx(p["without_feedback_J"] - p["terms"]["neuron"]["energy_J"],
                                                     rel=1e-12)
            branch = table["largest_neuron_current_per_gain_A"] * step["neuron_gain"] * 1.2 * t_s
            assert b["vg_output_branch_J"] == pytest.approx(branch, rel=1e-12)
            assert b["node_total_J"] == pytest.approx(b["node_energy_J"]["golden"]["mean"] + b["read_side_J"]
                                                      + b["neuron_J"] + branch, rel=1e-12)


def test_the_levers_meet_the_target_at_1ns_and_not_at_half():
    """The finding the study records: at the design point neither input meets 0.10 at 1 ns; after the levers both do;
    at 0.5 ns no step does (the shared-path floor is at 0.10 there)."""
    from cosim.circuit_training import input_nrmse as st

    _, table = _committed()
    first, last = table["steps"][0], table["steps"][-1]
    assert not st.meets(first["by_t"]["1ns"]["cosim"]) and st.meets(last["by_t"]["1ns"]["cosim"])
    assert st.best_step(table)["name"] == last["name"]
    assert st.best_step(table, "0.5ns") is None
    # the neuron gain is what makes the shared path fast: the bias write's NRMSE falls with it
    assert table["steps"][1]["by_t"]["1ns"]["cosim"]["cosim_i_write_nrmse_bias"] < \
        0.75 * first["by_t"]["1ns"]["cosim"]["cosim_i_write_nrmse_bias"]
    checks = table["noise_checks"]
    assert [c["step"] for c in checks] == [first["name"]] + [last["name"]] * (1 + len(st.QUIETER_V_SOURCES_V))
    assert [c["v_source_V"] for c in checks[2:]] == list(st.QUIETER_V_SOURCES_V)
    assert all(len(c["per_seed"]) == c["seeds"] == st.CHECK_SEEDS for c in checks)
    # with the read noise, the levered point misses 0.10 at the front-end floor's optimum (on average over the seeds)
    # and meets it at 0.3 V, whose read side costs more: the circuits' own error leaves that noise budget
    assert not st.meets(checks[1]["mean"]) and st.meets(checks[2]["mean"])
    assert checks[2]["read_J"] > 2 * checks[1]["read_J"] and checks[2]["front_end_bound_J"] == checks[1]["front_end_bound_J"]
    assert f"a read at 0.3 V brings it to {st._inputs(checks[2]['mean'])}" in st.summary_line(table)
    assert st.summary_line(None).startswith("no committed input-NRMSE study")
    assert f"{last['by_t']['1ns']['cosim']['cosim_i_write_nrmse_input_300']:.3f}" in st.summary_line(table)


def test_the_last_step_is_this_checkouts_circuits(shared_engine):
    """The last step co-simulated again at 1 ns from the committed tuning: the same NRMSE and energies."""
    from cosim.circuit_training import input_nrmse as st
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    _, table = _committed()
    last = table["steps"][-1]
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=COSIM_INPUTS, start=COSIM_ITERATIONS[0],
        stop=COSIM_ITERATIONS[1]), mnist_dir())
    values = st.feedback_values(last["feedback"], last["feedback_tuned"], last["c_line_per_cell_F"])
    fresh = st.cosimulated(shared_engine, last, values, stream, 1e-9)
    for k, v in last["by_t"]["1ns"]["cosim"].items():
        assert fresh[k] == pytest.approx(v, rel=1e-6), k


def test_the_fast_neuron_keeps_its_dc_transfer(shared_engine):
    """Twice the tail and the pair's width, half the loads: the same current density, so the same A and lambda_I
    (within 0.5 %) at the golden stream's r_in; its supply current doubles."""
    from cosim.characterize import characterize
    from cosim.circuit_training.input_nrmse import FAST_NEURON

    bench = {"r_in": 646.246e3, "w_max": 21.54, "i_sweep": 0.85e-6, "i_step": 0.425e-6, "i_sweep_step": 8.5e-9}
    base = characterize("current_neuron", shared_engine, bench).metrics
    fast = characterize("current_neuron", shared_engine, {**bench, **FAST_NEURON}).metrics
    for key in ("A_V", "lambda_per_A"):
        assert fast[key] == pytest.approx(base[key], rel=5e-3), key
    assert fast["max_deviation_pct"] < 1.0
    assert fast["supply_current_A"] == pytest.approx(2 * base["supply_current_A"], rel=0.02)


def test_a_narrow_steering_pair_lightens_the_line(shared_engine):
    """The line's load per cell is the pair's gate (and what moves with it): at 1 um its cgg is under 30 % of the
    4 um pair's; the committed lumped loads (measured against 32 real cells) are in the same ratio."""
    from cosim.circuit_training.steering_feedback import line_capacitance_per_cell_F

    cells = {"input_stage": 1, "complementary_tails": 1, "i_standby": 1e-6}
    wide = line_capacitance_per_cell_F(shared_engine, cells)
    narrow = line_capacitance_per_cell_F(shared_engine, {**cells, "w_st": 1e-6})
    assert narrow < 0.3 * wide
    _, table = _committed()
    assert table["steps"][-1]["c_line_per_cell_F"] < 0.3 * table["steps"][0]["c_line_per_cell_F"]


def test_the_last_steps_monte_carlo_is_its_feedback_and_yields():
    from circuits.registry import get_block
    from cosim.circuit_training import input_nrmse as st
    from cosim.paths import feedback_mc_path
    from cosim.sweep.analysis import mc_yield_line

    _, table = _committed()
    last = table["steps"][-1]
    doc = json.loads(feedback_mc_path("opfree_feedback", st.MC_VARIANT).read_text())
    tuned = {k: last["feedback_tuned"][k] for k in ("k_steer", "v_trim_steer", "i_trim_steer")}
    assert doc["spec"]["fixed"] == {"n_inputs": 3.0, "tb_calibrate": 1.0, "input_stage": 1.0, "standby_gate": 1.0,
                                    "complementary_tails": 1.0, **last["feedback"], **tuned}
    # the run leaves the bias trim at the block's default (rounded to 5 digits), which the tuning found again
    default = get_block("opfree_feedback").schema["i_trim_bias"].default
    assert last["feedback_tuned"]["i_trim_bias"] == pytest.approx(default, rel=1e-4)
    entry = doc["montecarlo"][0]
    assert doc["spec"]["montecarlo"]["samples"] == 100 and entry["failed"] == 0
    assert entry["yield"]["overall"] >= 0.9
    assert "each instance calibrated (ideal trims)" in mc_yield_line(doc)


def test_the_reports_row_of_the_levered_point_is_the_committed_study():
    """The fast-path table's fifth row: the last step at 1 ns on the realistic read, its energy, trainings and yield
    as committed, its transistors counted from the rendered netlist (with 1 um pairs, as many as the gated cells)."""
    from cosim.commands.demo import _complementary_steering_row, _input_nrmse_row

    _, table = _committed()
    last = table["steps"][-1]["by_t"]["1ns"]
    row = _input_nrmse_row()
    assert "pairs 1 um, line followers at 0.5 mA" in row[0]
    assert "1 ns per sample" in row[1] and "neuron gain 16" in row[1] and "tail 10 uA, loads 25 kOhm" in row[1]
    assert f"{last['cosim']['cosim_i_write_nrmse_input_300']:.3f} / {last['cosim']['cosim_i_write_nrmse_input_400']:.3f}" \
        in row[2] and row[3] == f"{last['cosim']['cosim_y_nrmse']:.3f}"
    assert f"{last['node_energy_J']['golden']['mean']:.3g} J" in row[4]
    assert row[5] == _complementary_steering_row()[5]
    assert row[6].startswith("extracted, 200 epochs: 87.75 % test; through the read noise sigma_z 31.5 (V_source "
                             "0.05107 V, 1 ns): 86.32 %, read once through it 85.73 %; through the read noise "
                             "sigma_z 28 (V_source 0.0575 V, 1 ns): 86.75 %, read once through it 86.31 %; ideal 88.89 %")
    assert "(w_st 1u, i_standby 1u, i_dw_buf 500u)" in row[7] and "yield 100 % of 100 samples" in row[7]


def test_the_last_step_from_the_command_line_is_the_studys(tmp_path, capsys):
    """The command the study's markdown gives: the same NRMSE as the committed last step (rel 1e-6)."""
    from cosim.circuit_training import input_nrmse as st
    from cosim.cli import main

    _, table = _committed()
    last = table["steps"][-1]
    out = tmp_path / "cli"
    assert main([*st.cli_args(last), "--mnist", str(mnist_dir()), "--out", str(out)]) == 0
    capsys.readouterr()
    m = json.loads((out / "results.json").read_text())["metrics"]
    c = last["by_t"]["1ns"]["cosim"]
    assert m["i_write"]["nrmse"] == pytest.approx(c["cosim_i_write_nrmse_bias"], rel=1e-6)
    for k in (300, 400):
        assert m[f"i_write_input_{k}"]["nrmse"] == pytest.approx(c[f"cosim_i_write_nrmse_input_{k}"], rel=1e-6)


def test_the_later_windows_show_what_the_golden_window_does_not():
    """The two points on later windows of the epoch: each NRMSE is the RMS error over the write's own analytic range
    (rel 1e-9). On iterations 100-150 the last step's bias write still meets 0.10 but its inputs' writes are small
    against the cells' errors: their NRMSE is far above 0.10 (the golden window's result does not carry over)."""
    from cosim.circuit_training import input_nrmse as st

    _, table = _committed()
    first, last = table["steps"][0]["name"], table["steps"][-1]["name"]
    windows = table["windows"]
    assert [(w["step"], tuple(w["iterations"]), w["t_sample_s"]) for w in windows] == [
        (name, window, 1e-9) for name in (first, last) for window in st.LATER_WINDOWS] + [
        (last, st.LATER_WINDOWS[-1], st.SETTLED_T_SAMPLE_S)]
    for w in windows:
        for k in ("bias", "input_300", "input_400"):
            assert w[k]["nrmse"] == pytest.approx(w[k]["rms_error_A"] / w[k]["range_A"], rel=1e-9)
    late, settled = (w for w in windows if w["step"] == last and w["iterations"] == [100, 150])
    assert late["bias"]["nrmse"] <= 0.10 and min(late["input_300"]["nrmse"], late["input_400"]["nrmse"]) > 0.3
    assert late["input_300"]["range_A"] < 0.2 * late["bias"]["range_A"]
    # settled (5 ns per sample) the same cells meet it by far: the error at 1 ns is settling, not static; the shared
    # path's own error alone (its floor) keeps the small input writes above 0.10 there
    assert max(settled[k]["nrmse"] for k in ("bias", "input_300", "input_400")) < 0.05
    assert min(late["input_300"]["shared_path_floor"], late["input_400"]["shared_path_floor"]) > 0.10



def test_the_node_budget_puts_in_the_levered_point():
    """The budget's last column: its other terms plus the last step's node feedback at each T; the study's own total
    adds the co-simulated neuron and the virtual ground's branch instead of the budget's neuron (within 0.1 pJ)."""
    from cosim.circuit_training.node_budget import node_budget

    _, table = _committed()
    last = table["steps"][-1]
    for p in node_budget()["points"]:
        at = last["by_t"][f"{p['t_sample_s'] * 1e9:g}ns"]
        assert p["with_input_nrmse_J"] == pytest.approx(
            p["without_feedback_J"] + at["node_energy_J"]["golden"]["mean"], rel=1e-12)
        assert "input-NRMSE study's last step (pairs 1 um, followers 0.5 mA, neuron gain 16)" in p["input_nrmse_point"]
        if p["point"].startswith("learning noise"):
            assert p["with_input_nrmse_J"] == pytest.approx(at["node_total_J"], abs=1e-13)


def test_the_energy_floor_without_cells_misses_the_target_at_1ns():
    """The last step's node before any input cell (its feedback's shared part, static, and the read side): 5.90 pJ at
    1 ns, over the 5 pJ target whatever the cells cost; 3.95 pJ at 0.5 ns. Each node total is above its floor by the
    cells, the neuron and the branch."""
    from cosim.circuit_training import input_nrmse as st

    _, table = _committed()
    last = table["steps"][-1]
    floor = {t: st.energy_floor_J(last, t) for t in last["by_t"]}
    for t, f in floor.items():
        t_s = float(t.removesuffix("ns")) * 1e-9
        assert f == pytest.approx(last["power"]["shared_W"] * t_s + last["by_t"][t]["read_side_J"], rel=1e-12)
        assert f < last["by_t"][t]["node_total_J"]
    assert floor["1ns"] > table["target_J"] > floor["0.5ns"]
    assert "0.90 pJ over the target before any cell is biased" in st.energy_floor_words(table)
