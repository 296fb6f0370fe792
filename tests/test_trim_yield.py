"""The trim-yield study (docs/results/trim_yield): its files regenerate from its JSON; it runs the Monte-Carlo of
exactly what the condition-trims study serves (each point's committed values, at its condition, the committed
Monte-Carlo's draws, inputs, per-instance calibration and the block's own checks as the yield); each yield and each
failing draw follows from the draws written beside it; one draw comes out of ngspice again at its condition; bad
input is refused before anything runs."""

import json

import pytest

from _committed import assert_files_are, assert_yield_follows_from_draws, committed_study, csv_rows, wire_tries
from cosim.circuit_training import trim_yield as ty
from cosim.paths import condition_trims_path, trim_yield_path


@pytest.fixture(scope="module")
def study():
    return committed_study(condition_trims_path, "the condition-trims study")[1]


@pytest.fixture(scope="module")
def table():
    path, data = committed_study(trim_yield_path, "the trim-yield study (docs/results/trim_yield)")
    data["csv"] = {ty.condition_tag(e["temp_C"], e["corner"]):
                   (path.parent / f"trim_yield_{ty.condition_tag(e['temp_C'], e['corner'])}.csv").read_text()
                   for e in data["conditions"]}
    return data


def test_the_committed_files_are_what_the_json_gives(table):
    assert_files_are(trim_yield_path().parent, ty.files(table))
    assert table["leaves_out"] == list(ty.LEAVES_OUT)
    assert (table["samples"], table["mc_seed"], table["n_inputs"]) == (ty.MC_SAMPLES, ty.MC_SEED, ty.MC_N_INPUTS)
    assert table["yield_limits"] == ty.block_checks()
    from cosim.circuit_training.node_levers import YIELD_TARGET

    assert table["yield_target"] == YIELD_TARGET


def test_what_is_served_is_the_pick_or_the_point_as_chosen_where_it_meets(study):
    kinds = {}
    for r in study["conditions"]:
        s = ty.served(r)
        kinds[(r["temp_C"], r["corner"])] = None if s is None else s[0]
        if s is None:
            assert r.get("pick") is None and not r["as_chosen"]["meets"]["all"]
        elif s[0] == "trimmed":
            assert s[1] is r["candidates"][r["pick"]] and s[1]["meets"]["nrmse"] and s[1]["meets"]["checks"]
        else:
            assert r.get("pick") is None and s[1] is r["as_chosen"] and s[1]["meets"]["all"]
    assert kinds[(85.0, "TT")] is None
    assert kinds[(10.0, "TT")] == kinds[(27.0, "FF")] == "as chosen"
    assert kinds[(27.0, "TT")] == kinds[(0.0, "TT")] == kinds[(27.0, "SS")] == "trimmed"


def test_the_yield_is_the_committed_monte_carlos_own():
    """The same draws, mismatch, inputs and checks as the wire study's committed calibrated Monte-Carlo."""
    from cosim.circuit_training.wire_neuron import MC_VARIANT
    from cosim.paths import feedback_mc_path

    committed = json.loads(feedback_mc_path("opfree_feedback", MC_VARIANT).read_text())["spec"]
    spec = ty.mc_spec({"input_stage": 1}, 27.0, "TT").describe()
    assert spec["montecarlo"] == committed["montecarlo"]
    assert spec["fixed"]["n_inputs"] == committed["fixed"]["n_inputs"] == ty.MC_N_INPUTS
    assert spec["fixed"]["tb_calibrate"] == committed["fixed"]["tb_calibrate"] == 1
    assert spec["timeout_s"] == committed["timeout_s"]


def test_each_run_is_of_the_served_point_at_its_condition(table, study):
    rows = {(r["temp_C"], r["corner"]): r for r in study["conditions"]}
    for e in table["conditions"]:
        kind, point = ty.served(rows[(e["temp_C"], e["corner"])])
        assert e["served"] == kind and e["values"] == point["values"]
        assert e["node_J"] == point["node"]["total_J"] and e["k_steer"] == point["k_steer"]
        assert e["meets"] == point["meets"] and e["seeds"] == [t["seed"] for t in point.get("trainings", [])]
        from cosim.circuit_training.condition_trims import learns

        assert e["seeds_within"] == sum(learns(t, study["ideal_test_accuracy"], study["target_points"])
                                        for t in point.get("trainings", []))
        assert ty.every_target(e, table) == (point["meets"]["all"] and e["seeds_within"] == len(e["seeds"]) > 0
                                             and e["montecarlo"]["yield"]["overall"] >= table["yield_target"])
        assert ("yield" in ty.missed_targets(e, table)) == (e["montecarlo"]["yield"]["overall"] < 0.90)
        fixed = e["spec"]["fixed"]
        assert (fixed["temp_C"], fixed["corner"]) == (e["temp_C"], e["corner"])
        for key, value in point["values"].items():
            assert fixed[key] == pytest.approx(float(value), rel=0, abs=0), key
        assert e["spec"]["montecarlo"] == ty.mc_spec(point["values"], e["temp_C"], e["corner"]).describe()["montecarlo"]
        assert e["summary"]["complete"] and e["summary"]["points"] == table["samples"]
    ran = [(e["temp_C"], e["corner"]) for e in table["conditions"]]
    left = [(e["temp_C"], e["corner"]) for e in table["not_run"]]
    assert sorted(ran + left) == sorted(ty.parse_conditions(None, study)) and not set(ran) & set(left)
    assert [(e["temp_C"], e["corner"]) for e in table["unserved"]] == [
        k for k, r in rows.items() if ty.served(r) is None]


def test_each_yield_and_each_failing_draw_follow_from_the_draws(table):
    for e in table["conditions"]:
        assert_yield_follows_from_draws(e["montecarlo"], e["misses"],
                                        table["csv"][ty.condition_tag(e["temp_C"], e["corner"])], table["samples"])


def test_draw_misses_names_each_failing_check_or_the_status():
    ok = {"bias_max_error_pct_fs": 1.0, "inputs_max_error_pct_fs": 2.0, "settling_1pct_fs_s": 1e-9}
    points = [{"sample": 0, "seed": 1, "status": "ok", "all_metrics": ok},
              {"sample": 1, "seed": 2, "status": "ok", "all_metrics": {**ok, "inputs_max_error_pct_fs": 5.01}},
              {"sample": 2, "seed": 3, "status": "ok", "all_metrics": {**ok, "settling_1pct_fs_s": None}},
              {"sample": 3, "seed": 4, "status": "timeout", "all_metrics": {}},
              {"sample": 4, "seed": 5, "status": "ok", "all_metrics": {**ok, "bias_max_error_pct_fs": 5.0}}]
    misses = ty.draw_misses(points, ty.mc_spec({"input_stage": 1}, 27.0, "TT").montecarlo.yields)
    assert [(m["sample"], m["misses"]) for m in misses] == [
        (1, ["inputs_max_error_pct_fs"]), (2, ["settling_1pct_fs_s"]), (3, ["timeout"])]


def test_conditions_are_refused_unless_the_study_serves_a_point_there(study):
    assert ty.parse_conditions("27:tt, 0:TT,27:TT", study) == [(27.0, "TT"), (0.0, "TT")]
    from circuits.errors import InputError

    for bad, words in (("85:TT", "serves no point there"), ("27:XX", "not a condition"), ("27", "not a condition"),
                       ("hot:TT", "not a condition"), ("", "not a condition")):
        with pytest.raises(InputError, match=words) as info:
            ty.parse_conditions(bad, study)
        assert info.value.field == "conditions" and "allowed: 27:TT" in str(info.value)


@pytest.mark.parametrize("argv, words", [(["--conditions", "85:TT"], "conditions"),
                                         (["--workers", "0"], "workers")])
def test_the_command_refuses_bad_input_and_writes_nothing(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    assert ty.main(["--out", str(out), *argv]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_one_draw_comes_out_of_ngspice_again_at_its_condition(table, tmp_path):
    """The first draw of the first run off 27 C, TT (or of the first run), re-simulated: every check's metric and
    the calibration's residual equal the committed row."""
    from cosim.sweep.runner import run_sweep

    entry = next((e for e in table["conditions"] if (e["temp_C"], e["corner"]) != (27.0, "TT")),
                 table["conditions"][0])
    spec = ty.mc_spec(entry["values"], entry["temp_C"], entry["corner"], samples=1)
    with run_sweep(spec, tmp_path / "out", workers=1, cache_dir=tmp_path / "cache", write=False, plots=False,
                   progress=False) as run:
        record = run.records[0]
    assert record["status"] == "ok"
    row = csv_rows(table["csv"][ty.condition_tag(entry["temp_C"], entry["corner"])])[0]
    assert int(row["sample"]) == 0 and int(row["seed"]) == ty.MC_SEED
    for metric in (*ty.block_checks(), "calibration_residual_max_pct_fs", "k_steer_measured"):
        assert record["metrics"][metric] == pytest.approx(float(row[metric]), rel=1e-6), metric


#: The swing-hold runs (by hand, docs/blocks/opfree_feedback.md): variant -> (temperature C, r_load_dw scale).
SWING_HOLDS = {"swing_hold_0C": (0.0, 0.5), "swing_hold_10C": (10.0, 0.65), "swing_hold_27C": (27.0, 0.95)}


def test_the_swing_hold_runs_are_the_x05_try_with_its_dw_loads_scaled_down():
    from circuits.registry import get_block
    from cosim.paths import feedback_mc_path

    base = wire_tries()[0.5]
    for variant, (temp_C, r_scale) in SWING_HOLDS.items():
        path = feedback_mc_path("opfree_feedback", variant)
        assert path is not None and (path.parent / "results.csv").is_file(), variant
        doc = json.loads(path.read_text())
        fixed = doc["spec"]["fixed"]
        assert (fixed["temp_C"], fixed["corner"], fixed["n_inputs"], fixed["tb_calibrate"]) == (temp_C, "TT", 3, 1)
        assert fixed["r_load_dw"] == pytest.approx(r_scale * base["r_load_dw"], rel=1e-12), variant
        assert fixed["i_pre"] == pytest.approx(get_block("opfree_feedback").resolve(base)["i_pre"], rel=1e-12)
        assert doc["spec"]["montecarlo"] == ty.mc_spec({"input_stage": 1}, temp_C, "TT").describe()["montecarlo"]
        assert doc["summary"]["complete"] and doc["montecarlo"][0]["samples"] == ty.MC_SAMPLES
        assert f"--temp {temp_C:g} --corner TT" in doc["regenerate"] and f"r_load_dw x{r_scale:g}" in doc["regenerate"]


def test_the_0_c_swing_hold_values_are_that_codes_power_up_there(study, shared_engine):
    """The committed 0 C run's values are condition_trims.calibrated_at of the x0.5 try at r_load_dw x0.5, 0 C."""
    from cosim.circuit_training import condition_trims as ct
    from cosim.paths import feedback_mc_path

    values, clamped, _ = ct.calibrated_at(shared_engine, ct.swung(wire_tries()[0.5], (0.5, 1.0)), study["w_max"], 0.0, "TT")
    fixed = json.loads(feedback_mc_path("opfree_feedback", "swing_hold_0C").read_text())["spec"]["fixed"]
    assert clamped == []
    assert {k: fixed[k] for k in values} == pytest.approx(values, rel=1e-9)
    assert set(fixed) - set(values) == {"n_inputs", "tb_calibrate", "temp_C", "corner"}


def test_the_summary_sentence_is_in_the_files_and_the_report(table):
    from cosim.commands.demo import _committed_trim_yield

    line = ty.summary_line(table)
    assert line in (trim_yield_path().parent / "trim_yield.md").read_text()
    assert "27 C, TT" in line and "%" in line
    assert ty.summary_line(None).startswith("no committed trim-yield study")
    assert _committed_trim_yield() == "Committed, not rerun: " + line
