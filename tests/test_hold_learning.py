"""The hold-learning study (docs/results/hold_learning): a swap takes exactly its part of the reference's tables and
nothing else; the direct comparison and the seeds' spread are what the tables and accuracies give; the committed
files regenerate from the JSON; every committed hold is the swing hold's, and its first seeds are the swing hold's
own trainings; swaps are run exactly where a seed misses; one training comes out of ngspice and the loop again; a run
keeps the other entries; bad input is refused before anything runs."""

import numpy as np
import pytest

from _committed import assert_files_are, committed_study
from _mnist import mnist_dir
from cosim.circuit_training import hold_learning as hl
from cosim.circuit_training.condition_trims import PICK_SEEDS
from cosim.cosimulation.behavioural import CircuitModel
from cosim.paths import hold_learning_path, swing_hold_path


@pytest.fixture(scope="module")
def table():
    return committed_study(hold_learning_path, "the hold-learning study (docs/results/hold_learning)")[1]


@pytest.fixture(scope="module")
def swing():
    return committed_study(swing_hold_path, "the swing-hold study")[1]


def _model(scale: float, n_z: int = 61) -> CircuitModel:
    z = np.linspace(-12.0, 12.0, n_z)
    rng = np.random.default_rng(int(scale * 100))
    i_in = scale * (1.0 + rng.random((2, n_z, 12)))
    return CircuitModel(z=z, y=np.tanh(z / 2), i_bias_A=scale * (1.0 + rng.random((2, n_z))),
                        x_levels=np.linspace(0, 1, 12), i_input_A=i_in, coef_A=scale * (1.0 + rng.random((2, n_z, 3))),
                        i_write_per_dw_A=1e-6, eta_lambda_half=0.05)


# --- the swaps and the comparison, on synthetic models ----------------------------------------------------------

@pytest.mark.parametrize("part", list(hl.SWAPS))
def test_a_swap_takes_exactly_its_part_from_the_reference(part):
    own, ref = _model(1.0), _model(2.0)
    out = hl.swapped(own, ref, part)
    table, y_index, span = hl.SWAPS[part][:3]
    z = own.z
    mask = {"all": np.ones(z.shape, bool), "high": z > hl.Z_TAIL, "near": (z > hl.Z_TAIL) & (z <= hl.Z_FAR),
            "far": z > hl.Z_FAR, "active": np.abs(z) <= hl.Z_TAIL, "low": z < -hl.Z_TAIL}[span]
    assert mask.any() and (not mask.all() or span == "all")
    for j in (0, 1):
        taken = mask if y_index in (None, j) else np.zeros(z.shape, bool)
        for name in (("i_bias_A",) if table == "bias" else ("coef_A", "i_input_A")):
            got, mine, theirs = getattr(out, name)[j], getattr(own, name)[j], getattr(ref, name)[j]
            np.testing.assert_array_equal(got[taken], theirs[taken])
            np.testing.assert_array_equal(got[~taken], mine[~taken])
        for name in (("coef_A", "i_input_A") if table == "bias" else ("i_bias_A",)):  # the other table untouched
            np.testing.assert_array_equal(getattr(out, name), getattr(own, name))
    np.testing.assert_array_equal(out.y, own.y)
    assert own.coef_A is not out.coef_A or table == "bias"  # the hold's own model is not changed
    np.testing.assert_array_equal(hl.swapped(own, ref, part).z, own.z)


def test_a_swap_refuses_models_on_other_grids():
    with pytest.raises(ValueError, match="grids"):
        hl.swapped(_model(1.0), _model(2.0, n_z=41), "bias")


def test_the_direct_comparison_is_what_the_tables_give():
    own, ref = _model(1.0), _model(1.0)
    same = hl.write_differences(own, ref)
    assert set(same) == set(hl.COMPARED)
    for row in same.values():
        assert row["bias_max_diff_pct_fs"] == 0 and row["bias_ratio"] == 1 and row["input_x1_ratio"] == 1
        assert row["input_x1_mean_pct_fs"] == row["reference_input_x1_mean_pct_fs"]
    twice = hl.write_differences(_scaled(ref, 2.0), ref)
    for row in twice.values():
        assert row["bias_ratio"] == pytest.approx(2.0) and row["input_x1_ratio"] == pytest.approx(2.0)
        assert row["bias_max_diff_pct_fs"] > 0
        assert row["input_x1_mean_pct_fs"] == pytest.approx(2 * row["reference_input_x1_mean_pct_fs"])
    # the mean is in the analytic write's sign: a table that writes with it is above 0, its negative below
    along = _along_analytic(ref)
    for name, row in hl.write_differences(along, along).items():
        assert row["input_x1_mean_pct_fs"] > 0, name
    for name, row in hl.write_differences(_scaled(along, -1.0), along).items():
        assert row["input_x1_mean_pct_fs"] < 0 < row["reference_input_x1_mean_pct_fs"], name


def _along_analytic(model):
    """``model`` with writes that are the analytic ones (bias, and every input's coefficient set to x's)."""
    import dataclasses

    k = model.i_write_per_dw_A
    bias = np.stack([k * model.analytic_dw(model.z, Y) for Y in (-1.0, 1.0)])
    coef = np.zeros_like(model.coef_A)
    coef[..., 1] = bias
    return dataclasses.replace(model, i_bias_A=bias, coef_A=coef)


def _scaled(model, k):
    import dataclasses

    return dataclasses.replace(model, i_bias_A=k * model.i_bias_A, coef_A=k * model.coef_A)


def test_the_spread_counts_the_seeds_within_the_line():
    runs = [{"seed": s, "inference": {"40 mV": {"accuracy": a}}} for s, a in enumerate((0.87, 0.855, 0.8589, 0.86))]
    s = hl.spread(runs, "40 mV", 0.8889, 3.0)
    assert (s["within"], s["seeds"], s["worst_seed"]) == (2, 4, 1)
    assert s["min"] == 0.855 and s["max"] == 0.87 and s["mean"] == pytest.approx(np.mean([0.87, 0.855, 0.8589, 0.86]))


# --- the committed study ------------------------------------------------------------------------------------------

def test_the_committed_files_are_what_the_json_gives(table):
    assert_files_are(hold_learning_path().parent, hl.files(table))
    assert table["leaves_out"] == list(hl.LEAVES_OUT) and table["seeds"] == hl.SEEDS
    assert table["swaps"] == {k: v[3] for k, v in hl.SWAPS.items()}
    assert (table["z_tail"], table["z_far"]) == (hl.Z_TAIL, hl.Z_FAR)
    assert (table["reference"]["temp_C"], table["reference"]["corner"]) == hl.REFERENCE


def test_every_hold_is_the_swing_holds_and_its_first_seeds_are_its_trainings(table, swing):
    held = hl.held_entries(swing)
    assert [(e["temp_C"], e["corner"]) for e in table["conditions"]] == list(held) and not table["not_run"]
    for e in table["conditions"]:
        h = held[(e["temp_C"], e["corner"])]["tried"][held[(e["temp_C"], e["corner"])]["hold"]]
        assert (e["factor"], e["r_load_code"], e["k_steer_committed"]) == (h["factor"], h["r_load_code"],
                                                                           h["k_steer"])
        assert e["k_steer"] == pytest.approx(h["k_steer"], rel=1e-9)  # the calibration gives the hold again
        assert [t["seed"] for t in e["trainings"]] == list(range(table["seeds"]))
        for ours, theirs in zip(e["trainings"], h["trainings"]):
            assert ours == {k: theirs[k] for k in hl.TRAINING_KEYS}
        assert len(h["trainings"]) == len(PICK_SEEDS)


def test_swaps_are_run_exactly_where_a_seed_misses(table):
    key = "40 mV"
    assert table["inference_v_sources_V"][0] == 0.040
    swapped = 0
    for e in table["conditions"]:
        s = hl.spread(e["trainings"], key, table["ideal_test_accuracy"], table["target_points"])
        misses = s["within"] < s["seeds"] and (e["temp_C"], e["corner"]) != hl.REFERENCE
        assert ("swaps" in e) == misses and ("write_differences" in e) == misses
        if misses:
            swapped += 1
            assert set(e["swaps"]) == set(hl.SWAPS) and set(e["write_differences"]) == set(hl.COMPARED)
            for runs in e["swaps"].values():
                assert [t["seed"] for t in runs] == list(range(table["seeds"]))
    ref = next(e for e in table["conditions"] if (e["temp_C"], e["corner"]) == hl.REFERENCE)
    assert hl.spread(ref["trainings"], key, table["ideal_test_accuracy"], table["target_points"])["within"] == \
        table["seeds"]
    assert swapped >= 1


def test_the_reference_holds_first_training_comes_out_of_ngspice_and_the_loop_again(table, swing, shared_engine,
                                                                                        tmp_path, monkeypatch):
    """The 27 C, TT hold calibrated, labelled and extracted in ngspice (no cache), trained at seed 0: the committed
    training."""
    from cosim.circuit_training.condition_trims import point_start, reads_at

    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    mnist = mnist_dir()
    held = hl.held_entries(swing)
    start = point_start(shared_engine, mnist, lambda m: None)
    h, values, model = hl.hold_model(shared_engine, start, held[hl.REFERENCE], lambda m: None)
    assert values["k_steer"] == pytest.approx(h["k_steer"], rel=1e-9)
    with hl.Trainer(mnist, 1) as trainer:
        (run,) = trainer.seeds(model, reads_at(hl.REFERENCE[0], start.w_max)[0], start.w_max, (0,))
    ref = next(e for e in table["conditions"] if (e["temp_C"], e["corner"]) == hl.REFERENCE)
    assert run == ref["trainings"][0]


def test_a_run_keeps_the_other_entries_trained_at_as_many_seeds(tmp_path, table):
    out = tmp_path / "out"
    out.mkdir()
    for name, text in hl.files(table).items():
        (out / name).write_text(text)
    kept = hl.kept_table(out)
    assert kept == table and hl.kept_table(tmp_path / "none") is None


def test_conditions_are_refused_unless_the_swing_hold_holds_there(swing):
    from circuits.errors import InputError

    held = hl.held_entries(swing)
    assert hl.parse_conditions("27:ff, 27:TT", held) == [(27.0, "FF"), (27.0, "TT")]
    assert hl.parse_conditions(None, held) == list(held)
    for bad in ("45:TT", "85:TT", "27:XX", ""):
        with pytest.raises(InputError, match="not a condition") as info:
            hl.parse_conditions(bad, held)
        assert info.value.field == "conditions"


@pytest.mark.parametrize("argv, words", [(["--conditions", "45:TT"], "conditions"), (["--seeds", "2"], "seeds"),
                                         (["--seeds", "101"], "seeds"), (["--workers", "0"], "workers")])
def test_the_command_refuses_bad_input_and_writes_nothing(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    assert hl.main(["--out", str(out), *argv]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_the_summary_sentence_is_in_the_files_and_the_report(table):
    from cosim.commands.demo import _committed_hold_learning

    line = hl.summary_line(table)
    assert line in (hold_learning_path().parent / "hold_learning.md").read_text()
    assert "of 10" in line and "%" in line
    assert hl.summary_line(None).startswith("no committed hold-learning study")
    assert _committed_hold_learning() == "Committed, not rerun: " + line
