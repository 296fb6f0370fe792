"""Steering cells with complementary tails (opfree_feedback ``complementary_tails`` 1) and their study.

Tolerance: the cell keeps the block's own checks (writes within 5 % of full scale; 1 % settling within 2.5 ns) and,
gated, writes under 0.05 % FS at x = 0; its supply current does not move with x (a cell per unit x under 1 % of a
biased cell: 3e-12 W against 1.15e-5 W tuned, 0.15 % at the block's default trims); the committed study regenerates its markdown and node energies from
its JSON exactly and is this checkout's circuits (bench and power again, rel 1e-6).
"""

import json

import pytest

from circuits.errors import ParameterError
from circuits.registry import get_block
from circuits.render import render_subckt
from _committed import assert_files_are, committed_study


def test_the_two_tails_write_fs_x_and_sum_to_the_same_current_at_every_x():
    from circuits.blocks.opfree_feedback import complementary_tails, steering_tail_A

    block = get_block("opfree_feedback")
    v = block.resolve({"input_stage": 1, "complementary_tails": 1, "i_standby": 1e-6, "n_inputs": 1})
    fs = steering_tail_A(v)
    t = complementary_tails(v, fs, 0.0)
    for x in (0.0, 0.3, 1.0):
        volts = x * v["x_scale_v"]
        main, cancel = t["i_base"] + t["i_half_per_v"] * volts, t["i_base_cancel"] - t["i_half_per_v"] * volts
        assert main - cancel == pytest.approx(fs * x, rel=1e-12, abs=1e-18)
        assert main + cancel == pytest.approx(2 * 1e-6 + fs, rel=1e-12)
    assert cancel == pytest.approx(1e-6, rel=1e-9)  # at x = 1 the cancelling pair keeps the standby
    assert complementary_tails(block.resolve({"input_stage": 1}), fs, 0.0) == {"complementary": False}


def test_the_netlist_has_both_tails_x_coded_gated_or_not():
    block = get_block("opfree_feedback")
    plain = render_subckt(block, block.resolve({"input_stage": 1, "complementary_tails": 1, "n_inputs": 1}), "fb")
    gated = render_subckt(block, block.resolve({"input_stage": 1, "complementary_tails": 1, "standby_gate": 1,
                                                "n_inputs": 1}), "fb")
    designed = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 1}), "fb")
    assert "complementary tails" in plain and "complementary tails" not in designed
    assert "b_srx1 srx1 vss i = max(" in plain and "- " in plain.split("b_srx1")[1].split("\n")[0]
    assert "i_srx1 srx1 vss dc 3u" in designed
    for text in (plain, gated):
        assert "* max(v(x1), 0)" in text.split("b_tailx1")[1].split("\n")[0]
    assert "min(max(1 + v(x1) / 62.5m, 0), 1)" in gated.split("b_srx1")[1].split("\n")[0]


@pytest.mark.parametrize("override, words", [
    ({"complementary_tails": 1}, "complementary_tails"),  # the Gilbert input stage has no steering cells
    ({"input_stage": 1, "complementary_tails": 0.5}, "complementary_tails must be 0 or 1"),
])
def test_complementary_tails_refuses_what_the_circuit_would_not_see(override, words):
    with pytest.raises(ParameterError, match=words):
        get_block("opfree_feedback").resolve(override)


def test_a_complementary_cell_draws_the_same_at_every_x_and_meets_its_checks(shared_engine):
    from cosim.circuit_training import standby_gating as sg
    from cosim.characterize import characterize

    values = {"input_stage": 1, "complementary_tails": 1, "i_standby": 1e-6, "standby_gate": 1}
    r = characterize("opfree_feedback", shared_engine, values)
    m = r.metrics
    assert r.ok and m["inputs_max_error_pct_fs"] <= 5.0 and m["settling_1pct_fs_s"] <= 2.5e-9
    assert m["write_at_x0_pct_fs"] <= 0.05
    power = sg.power_split(shared_engine, values)
    # at the block's default trims its write at x = 1 (y = 0, Y = 0) is a little off 0, and that moves the supply
    # current by 0.15 % (tuned: 3e-12 W)
    assert abs(power["cell_per_unit_x_W"]) < 1e-2 * power["cell_biased_W"]
    designed = sg.power_split(shared_engine, {"input_stage": 1, "standby_gate": 1})
    assert designed["cell_per_unit_x_W"] > 0.5 * designed["cell_biased_W"]  # as designed, x moves the current


def _committed():
    from cosim.paths import complementary_tails_path

    return committed_study(complementary_tails_path, "docs/results/complementary_tails")


def test_the_committed_study_regenerates_its_files_and_node_energy():
    from cosim.circuit_training import complementary_tails as ct
    from cosim.circuit_training import standby_gating as sg
    from cosim.paths import standby_gating_path

    path, table = _committed()
    assert_files_are(path.parent, ct.files(table))
    counts = json.loads(standby_gating_path().read_text())["counts"]
    for row in (*table["rows"], *table["levers"]):
        for t, by_t in row["by_t"].items():
            t_s = float(t.removesuffix("ns")) * 1e-9
            for name, e in by_t["node_energy_J"].items():
                assert e["mean"] == pytest.approx(sg.node_energy_J(row["power"], counts[name][f"{row['lookahead']}"],
                                                                   t_s, row["e_toggle_J"]), rel=1e-12)
            assert by_t["node_total_J"] == pytest.approx(table["node_other_terms_J"][t] + by_t["node_energy_J"][
                "golden"]["mean"], rel=1e-12)
            c = by_t["cosim"]
            for k in (300, 400):  # the floor is a floor on the whole run, not a bound on every cell: both reported
                assert 0 < c[f"cosim_shared_path_floor_input_{k}"] < 1
    design = next(r for r in table["rows"] if r["i_standby_A"] == ct.DESIGN_STANDBY_A)
    # cheaper than the tails as designed at 0.5 ns, where the designed cell needs 8 uA of standby
    ref = next(p for p in table["reference"] if p["t_sample_s"] == 0.5e-9)
    assert design["by_t"]["0.5ns"]["node_energy_J"]["golden"]["mean"] < 0.8 * ref["node_energy_J"]


def test_the_node_budget_puts_in_the_complementary_design_point():
    from cosim.circuit_training.node_budget import node_budget

    _, table = _committed()
    budget = node_budget()
    for p in budget["points"]:
        point = next(q for q in table["points"] if q["t_sample_s"] == p["t_sample_s"])
        assert p["with_complementary_J"] == pytest.approx(
            p["without_feedback_J"] + point["node_energy_J"]["golden"]["mean"], rel=1e-12)
        assert "complementary tails" in p["complementary_point"]
        least = [q for q in table["least_points"] if q["t_sample_s"] == p["t_sample_s"]]
        if least:  # the levers are at 0.5 ns only
            assert p["with_complementary_least_J"] == pytest.approx(
                p["without_feedback_J"] + least[0]["node_energy_J"]["golden"]["mean"], rel=1e-12)
        else:
            assert p["with_complementary_least_J"] is None


def test_the_design_points_nrmse_is_split_into_the_shared_path_the_cells_and_the_line():
    """The diagnostic: the same co-simulation without the node's line. The bias write does not see the line, so the
    shared-path floor is the design row's (within 5 %); at 0.5 ns the floor alone is above issue 19's 0.10."""
    from cosim.circuit_training import complementary_tails as ct

    _, table = _committed()
    design = next(r for r in table["rows"] if r["i_standby_A"] == ct.DESIGN_STANDBY_A)
    assert list(table["design_without_line"]) == ["1ns", "0.5ns"]
    for t, c in table["design_without_line"].items():
        for k in (300, 400):
            key = f"cosim_shared_path_floor_input_{k}"
            assert c[key] == pytest.approx(design["by_t"][t]["cosim"][key], rel=0.05)
    assert min(table["design_without_line"]["0.5ns"][f"cosim_shared_path_floor_input_{k}"] for k in (300, 400)) > 0.10


def test_the_levers_are_cumulative_from_the_design_point():
    from cosim.circuit_training import complementary_tails as ct

    _, table = _committed()
    step = {"i_standby": ct.DESIGN_STANDBY_A}
    for (name, overrides), lever in zip(ct.LEVERS, table["levers"]):
        step = {**step, **overrides}
        assert lever["name"] == name and lever["overrides"] == step and list(lever["by_t"]) == ["0.5ns"]
    assert table["levers"][-1]["overrides"] == {"i_standby": ct.DESIGN_STANDBY_A, **ct.LOOKAHEAD_LEVER[1]}
    assert table["levers"][-1]["lookahead"] == 1 and list(table["levers"][-1]["by_t"]) == ["1ns"]


def test_the_committed_study_is_the_circuits(shared_engine):
    from cosim.circuit_training import complementary_tails as ct
    from cosim.circuit_training import standby_gating as sg

    _, table = _committed()
    row = next(r for r in table["rows"] if r["i_standby_A"] == ct.DESIGN_STANDBY_A)
    values = ct.gated_values(row["overrides"], row["tuned"])
    power = sg.power_split(shared_engine, values)
    for k, v in row["power"].items():
        assert power[k] == pytest.approx(v, rel=1e-6, abs=1e-15)
    bench = sg._bench(shared_engine, values)
    for k in ("inputs_max_error_pct_fs", "settling_1pct_fs_s", "write_at_x0_pct_fs"):
        assert bench[k] == pytest.approx(row["bench"][k], rel=1e-6)


def test_the_reports_row_of_the_complementary_cells_is_the_committed_study():
    """The fast-path table's fourth row: the design point at 0.5 ns, its energy, trainings and yield as committed,
    its cells counted from the rendered netlist (10 per cell and 2 switches, as the gated cells)."""
    from cosim.commands.demo import _complementary_steering_row

    _, table = _committed()
    row = _complementary_steering_row()
    point = next(p for p in table["points"] if p["t_sample_s"] == 0.5e-9)
    assert "complementary tails (1 uA standby" in row[0]
    assert f"{point['node_energy_J']['golden']['mean']:.3g} J" in row[4] and "1/8" in row[4]
    assert row[5].endswith("+ 12 per input") and "yield 100 % of 100 samples" in row[7]
    assert "gated steering input cells with complementary tails (i_standby 1u)" in row[7]
    assert row[6].startswith("extracted, 200 epochs: 88.07 % test; through the read noise sigma_z 31.5 (V_source "
                             "0.06292 V, 0.5 ns): 86.96 %, read once through it 86.16 %; ideal 88.89 %")
