"""opfree_feedback's energy levers (cosim.circuit_training.energy_levers; docs/blocks/opfree_feedback.md).

The committed table is checked against itself (its energies recomputed from its powers and the node's copy
count, its Markdown regenerated from its JSON) and against the circuit: one design point's power and one fan-out
point's settling are measured again and must agree to 0.01 % (ngspice is deterministic here: the same deck
gives the same result), and the refused step is refused again, at the same measured gain.
"""

import json
import math

import pytest

from circuits.blocks.opfree_feedback import X_PIN_NET
from circuits.registry import get_block
from cosim.characterize import characterize
from cosim.circuit_training import energy_levers as levers
from cosim.cosimulation.training_energy import FEEDBACK_INPUTS_PER_COPY, NODE_INPUTS, feedback_copies_per_node
from cosim.paths import energy_levers_path

#: Relative agreement of a re-measured power or gain with the committed one.
REMEASURE_RTOL = 1e-4


@pytest.fixture(scope="module")
def table():
    path = energy_levers_path()
    assert path is not None, "docs/results/energy_levers/energy_levers.json is not committed"
    return json.loads(path.read_text())


def test_the_committed_table_is_the_studys_design_points(table):
    assert [r["design"] for r in table["rows"]] == [name for name, _ in levers.LEVERS]
    assert [r["overrides"] for r in table["rows"]] == [overrides for _, overrides in levers.LEVERS]
    assert table["limit"]["overrides"] == levers.LIMIT[1]
    assert [r["cells_per_dw"] for r in table["fanout"]["rows"]] == list(levers.FANOUTS)
    assert table["fanout"]["design"] == table["rows"][-1]["design"]
    assert table["t_sample_s"] == levers.COSIM_T_SAMPLE_S
    # the MNIST stream, so the input writes are co-simulated too
    assert all(f"cosim_i_write_nrmse_input_{k}" in r for r in table["rows"] for k in levers.COSIM_INPUTS)


def test_the_stretch_fanout_takes_half_the_energy_and_is_co_simulated_at_half_the_sample(table):
    """The fan-out at 0.5 ns per sample: the static power's energy halves exactly; the co-simulation there is its
    own run (other NRMSE than at 1 ns), and the report's sentence quotes the best fan-out's."""
    from cosim.commands.demo import _committed_energy_levers

    assert levers.STRETCH_T_SAMPLE_S == 0.5 * levers.COSIM_T_SAMPLE_S
    for r in table["fanout"]["rows"]:
        assert r["stretch_energy_per_node_sample_J"] == pytest.approx(0.5 * r["energy_per_node_sample_J"], rel=1e-12)
        assert r["stretch_cosim_i_write_nrmse_bias"] != r["cosim_i_write_nrmse_bias"]
        assert r["stretch_cosim_i_write_nrmse_bias"] > 0.10  # the stretch misses the target on every fan-out
    assert "At 0.5 ns per sample the same point takes 82 pJ, but its bias write's NRMSE is 0.110." in \
        _committed_energy_levers()


def test_the_committed_energies_follow_from_their_powers(table):
    copies = feedback_copies_per_node()
    for r in table["rows"]:
        copy_W = r["power_shared_W"] + FEEDBACK_INPUTS_PER_COPY * r["power_per_input_W"]
        assert r["power_copy_4_inputs_W"] == pytest.approx(copy_W, rel=1e-12)
        assert r["energy_per_node_sample_J"] == pytest.approx(copies * copy_W * table["t_sample_s"], rel=1e-12)
    energies = [r["energy_per_node_sample_J"] for r in table["rows"]]
    assert energies == sorted(energies, reverse=True), "each cumulative lever must lower the node's energy"
    last = table["rows"][-1]
    for r in table["fanout"]["rows"]:
        parts = math.ceil(NODE_INPUTS / r["cells_per_dw"])
        assert r["shared_parts_per_node"] == parts
        assert r["energy_per_node_sample_J"] == pytest.approx(
            (parts * last["power_shared_W"] + NODE_INPUTS * last["power_per_input_W"]) * table["t_sample_s"], rel=1e-12)
    # four cells per dw cell is the copy the node's count already assumes
    assert table["fanout"]["rows"][0]["cells_per_dw"] == FEEDBACK_INPUTS_PER_COPY
    assert table["fanout"]["rows"][0]["energy_per_node_sample_J"] == pytest.approx(last["energy_per_node_sample_J"])
    # the study's one formula gives both tables' energies
    for r in table["rows"]:
        assert levers.node_energy_J(r["power_shared_W"], r["power_per_input_W"], FEEDBACK_INPUTS_PER_COPY) == \
            pytest.approx(r["energy_per_node_sample_J"], rel=1e-12)
    for r in table["fanout"]["rows"]:
        assert levers.node_energy_J(last["power_shared_W"], last["power_per_input_W"], r["cells_per_dw"]) == \
            pytest.approx(r["energy_per_node_sample_J"], rel=1e-12)
    settling = [r["settling_1pct_fs_s"] for r in table["fanout"]["rows"]]
    assert settling == sorted(settling), "more cells on the dw node must settle more slowly"


def test_the_as_designed_point_keeps_the_blocks_stated_gains(table):
    """Re-tuning the defaults must land on the gains the block states (measured at its defaults)."""
    params = {p.name: p.default for p in get_block("opfree_feedback").params}
    tuned = table["rows"][0]["tuned"]
    for name in ("k_write_bias", "k_write_x", "i_trim_bias", "i_trim_x"):
        assert tuned[name] == pytest.approx(params[name], rel=2e-3), name


def test_the_committed_markdown_is_regenerated_from_the_json(table):
    md = energy_levers_path().with_suffix(".md").read_text()
    assert md == levers.table_markdown(table)
    assert "Leaves out: mismatch" in md and "5 pJ" in md


def test_one_design_point_is_measured_again(shared_engine, table):
    row = table["rows"][1]
    assert row["overrides"] == {"x_pin_net_scale": 4.0}
    values = {**row["overrides"], **row["tuned"]}
    three = characterize("opfree_feedback", shared_engine, values).metrics
    one = characterize("opfree_feedback", shared_engine, {**values, "n_inputs": 1}).metrics
    per_input = (three["power_W"] - one["power_W"]) / (three["n_inputs"] - 1)
    assert per_input == pytest.approx(row["power_per_input_W"], rel=REMEASURE_RTOL)
    assert one["power_W"] - per_input == pytest.approx(row["power_shared_W"], rel=REMEASURE_RTOL)
    assert three["bias_max_error_pct_fs"] == pytest.approx(row["bias_max_error_pct_fs"], rel=REMEASURE_RTOL)
    # the lever itself: the x_k pin networks at 4 x the resistance draw less per input than the defaults
    assert per_input < table["rows"][0]["power_per_input_W"] - 40e-6


def test_one_fanout_point_is_measured_again(shared_engine, table):
    """Four cells on the dw node (the testbench's 3 and one extra): slower than the 3 alone, as committed."""
    from circuits.feedback_contract import TB_INPUTS

    row, last = table["fanout"]["rows"][0], table["rows"][-1]
    values = {**last["overrides"], **last["tuned"], "tb_t_hold": table["fanout"]["tb_t_hold_s"],
              "n_dw_loads": row["cells_per_dw"] - TB_INPUTS}
    bench = characterize("opfree_feedback", shared_engine, values)
    assert bench.metrics["settling_1pct_fs_s"] == pytest.approx(row["settling_1pct_fs_s"], rel=REMEASURE_RTOL)
    assert bench.ok == row["checks_pass"]
    assert row["settling_1pct_fs_s"] > last["settling_1pct_fs_s"] + 0.05e-9


def test_the_limit_is_still_refused(shared_engine, table):
    limit = levers.limit(shared_engine, *levers.LIMIT)
    assert limit["k_write_bias_measured_A"] == pytest.approx(table["limit"]["k_write_bias_measured_A"],
                                                             rel=REMEASURE_RTOL)
    assert "write stage bias's k_write_bias = " in limit["refused"]
    assert limit["refused"] == table["limit"]["refused"]


def test_x_pin_net_scale_scales_the_input_cells_pin_networks():
    block = get_block("opfree_feedback")
    cell = {p.name: p.default for p in get_block("gilbert_multiplier").params}
    kids = block.children(block.resolve({"x_pin_net_scale": 4.0, "n_inputs": 1}))
    _, mult_x = kids["mult_x"]
    for arm in X_PIN_NET:
        assert mult_x[arm] == pytest.approx(4.0 * cell[arm])


def test_a_bad_output_directory_is_refused_before_anything_runs(tmp_path, capsys):
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    assert levers.main(["--out", str(not_a_dir)]) == 2
    assert "out" in capsys.readouterr().err
    assert not_a_dir.read_text() == "x"


def test_the_reports_sentence_quotes_the_committed_table(table):
    from cosim.commands.demo import _committed_energy_levers

    line = _committed_energy_levers()
    assert line.startswith("Committed, not rerun: ")
    assert "363 pJ as designed and 207 pJ after its measured energy levers (4 cumulative steps" in line
    assert "41x issue 19's 5 pJ" in line and "Leaves out: mismatch" in line
    assert ("One dw cell serves at most 6 input cells within the block's settling check (fan-out measured): "
            "163 pJ, 33x the target.") in line
    assert levers.max_cells_within_check(table) == 6
    assert levers.summary_line(None).startswith("no committed energy-levers table")
