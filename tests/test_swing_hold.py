"""The swing-hold study (docs/results/swing_hold): its search steps as its docstring says (on a synthetic chip); its
committed files regenerate from its JSON; each hold is the largest code within the bound that meets, built from the
wire study's try and the condition-trims study's rows; each Monte-Carlo is the committed recipe at the hold's values
and condition, its yield what its draws give; one hold's power-up comes out of ngspice again; a run keeps the other
conditions' entries; bad input is refused before anything runs."""

import json

import pytest

from _committed import assert_files_are, assert_yield_follows_from_draws, committed_study, wire_tries
from cosim.circuit_training import condition_trims as ct
from cosim.circuit_training import swing_hold as sh
from cosim.circuit_training import trim_yield as ty
from cosim.paths import condition_trims_path, swing_hold_path


@pytest.fixture(scope="module")
def trims():
    return committed_study(condition_trims_path, "the condition-trims study")[1]


@pytest.fixture(scope="module")
def table():
    path, data = committed_study(swing_hold_path, "the swing-hold study (docs/results/swing_hold)")
    return sh.kept_table(path.parent)


# --- the search, on a synthetic chip: k_steer = k_one x code, NRMSE and energy as the cases set them -------------

def _fake_chip(monkeypatch, k_one: dict, nrmse=lambda f, c: 0.09, energy_pJ=lambda f, c: 4.5, clamped=()):
    """Patches the search's calibration and measurement: k_one[factor] x code; ``nrmse(factor, code)``,
    ``energy_pJ(factor, code)``; ``clamped``: the factors whose calibration clamps a write's gain. Returns the log
    of (what, factor, code) calls."""
    calls = []

    def calibrated_at(engine, values, w_max, temp_C, corner):
        f, c = values["factor"], values["code"]
        calls.append(("calibrated", f, c))
        return {**values, "k_steer": k_one[f] * c}, (["k_write_bias"] if f in clamped else []), ("spec", f, c)

    def measured_at(engine, bench, values, line_F, temp_C, corner, side_J, neuron_A):
        f, c = values["factor"], values["code"]
        calls.append(("measured", f, c))
        return {"cosim": {"cosim_i_write_nrmse_input_300": nrmse(f, c), "cosim_i_write_nrmse_input_400": 0.05},
                "bench_node_line": {"checks_pass": True}, "node": {"total_J": energy_pJ(f, c) * 1e-12},
                "bench": {}, "power": {}, "node_feedback_J": 0.0}

    monkeypatch.setattr(ct, "calibrated_at", calibrated_at)
    monkeypatch.setattr(ct, "measured_at", measured_at)
    monkeypatch.setattr(sh, "held", lambda values, code: {**values, "code": code})
    return calls


def _start():
    return ct.PointStart(levers={}, learning={}, bench=None, pick={"factor": sh.SEARCH_FACTORS[0]},
                         tries={f: {"factor": f} for f in sh.SEARCH_FACTORS}, w_max=1.0, ideal=0.9, line_F=1e-15,
                         neuron_A=1e-6)


def _row(k_chosen: float, as_chosen_meets: bool = False, candidates=()):
    m = {"nrmse": as_chosen_meets, "checks": True, "energy": True, "all": as_chosen_meets}
    return {"temp_C": 0.0, "corner": "TT", "candidates": list(candidates),
            "as_chosen": {"k_steer": k_chosen, "values": {"factor": 0.5, "code": 1.0}, "gains_clamped": [],
                          "meets": m, "cosim": {"cosim_i_write_nrmse_input_300": 0.1001,
                                                "cosim_i_write_nrmse_input_400": 0.05},
                          "bench_node_line": {"checks_pass": True}, "node": {"total_J": 4.0e-12}, "bench": {},
                          "power": {}, "node_feedback_J": 0.0}}


def _codes(tried):
    return [(t["factor"], t["r_load_code"]) for t in tried]


def test_the_start_code_is_one_above_the_largest_predicted_within_the_bound():
    assert sh.start_code(0.30) == 0.55          # 0.5 x 0.30 = 0.15 is within, 0.55 x 0.30 is not
    assert sh.start_code(0.10) == sh.R_LOAD_CODES[0]   # every code is within: the bank's largest
    assert sh.start_code(1.0) == sh.R_LOAD_CODES[-1]   # none is: the smallest
    assert sh.R_LOAD_CODES[0] == 1.4 and sh.R_LOAD_CODES[-1] == 0.4 and 1.0 in sh.R_LOAD_CODES


def test_the_hold_is_the_largest_code_within_the_bound_that_meets(monkeypatch):
    calls = _fake_chip(monkeypatch, {0.5: 0.30})
    tried, hold, spec = sh.search(None, _start(), _row(0.30), 0.0, lambda m: None)
    assert _codes(tried) == [(0.5, 0.55), (0.5, 0.5)] and hold == 1 and spec == ("spec", 0.5, 0.5)
    assert tried[0]["k_steer"] > sh.K_STEER_BOUND >= tried[1]["k_steer"] and not tried[0].get("measured")
    assert calls == [("calibrated", 0.5, 0.55), ("calibrated", 0.5, 0.5), ("measured", 0.5, 0.5)]


def test_a_missed_nrmse_steps_down_and_a_missed_energy_ends_the_search(monkeypatch):
    _fake_chip(monkeypatch, {0.5: 0.30}, nrmse=lambda f, c: 0.09 if c <= 0.45 else 0.11)
    tried, hold, _ = sh.search(None, _start(), _row(0.30), 0.0, lambda m: None)
    assert _codes(tried) == [(0.5, 0.55), (0.5, 0.5), (0.5, 0.45)] and hold == 2
    assert not tried[1]["meets"]["nrmse"] and tried[2]["meets"]["all"]

    _fake_chip(monkeypatch, {0.5: 0.30}, energy_pJ=lambda f, c: 5.2)
    tried, hold, _ = sh.search(None, _start(), _row(0.30), 0.0, lambda m: None)
    assert _codes(tried) == [(0.5, 0.55), (0.5, 0.5)] and hold is None  # no more followers tried


def test_at_most_max_measured_per_factor_then_the_next_followers(monkeypatch):
    k_one = {f: 0.20 for f in sh.SEARCH_FACTORS}
    calls = _fake_chip(monkeypatch, k_one, nrmse=lambda f, c: 0.09 if f == 0.6 else 0.11)
    cand = {"factor": 0.6, "code": [1.0, 1.0], "bias_tail": 1.0, "k_steer": 0.20}
    tried, hold, _ = sh.search(None, _start(), _row(0.20, candidates=[cand]), 0.0, lambda m: None)
    assert _codes(tried)[:1 + sh.MAX_MEASURED] == [(0.5, c) for c in (0.8, 0.75, 0.7, 0.65, 0.6)]
    assert sum(1 for t in tried if t["factor"] == 0.5 and t.get("measured")) == sh.MAX_MEASURED
    assert tried[hold]["factor"] == 0.6 and tried[hold]["r_load_code"] == 0.75
    assert ("calibrated", 0.6, 1.0) not in calls  # k at code 1 read from the condition-trims row


def test_a_clamped_gain_ends_the_followers_and_code_one_is_the_point_as_chosen(monkeypatch):
    calls = _fake_chip(monkeypatch, {0.5: 0.145, 0.6: 0.145}, clamped=(0.5,))
    tried, hold, _ = sh.search(None, _start(), _row(0.145), 0.0, lambda m: None)
    assert _codes(tried)[:1] == [(0.5, 1.1)] and tried[0]["gains_clamped"]
    assert ("calibrated", 0.6, 1.0) in calls  # no condition-trims candidate at x0.6: calibrated for the prediction
    assert tried[hold]["factor"] == 0.6

    # the prediction's calibration of code 1 serves when the walk reaches code 1 (calibrated once)
    calls = _fake_chip(monkeypatch, {0.5: 0.145, 0.6: 0.16}, nrmse=lambda f, c: 0.09 if c < 1 else 0.11,
                       clamped=(0.5,))
    tried, hold, _ = sh.search(None, _start(), _row(0.145), 0.0, lambda m: None)
    assert [t["r_load_code"] for t in tried if t["factor"] == 0.6][:2] == [1.0, 0.95]
    assert calls.count(("calibrated", 0.6, 1.0)) == 1 and tried[hold]["r_load_code"] == 0.95

    calls = _fake_chip(monkeypatch, {0.5: 0.145}, nrmse=lambda f, c: 0.09 if c < 1 else 0.11)
    tried, hold, _ = sh.search(None, _start(), _row(0.145), 0.0, lambda m: None)
    assert _codes(tried) == [(0.5, 1.1), (0.5, 1.05), (0.5, 1.0), (0.5, 0.95)] and hold == 3
    assert tried[2]["as_chosen"] and not tried[2]["meets"]["nrmse"]  # the row's measurement (0.1001)
    assert ("calibrated", 0.5, 1.0) not in calls and ("measured", 0.5, 1.0) not in calls


# --- the committed study ------------------------------------------------------------------------------------------

def test_the_committed_files_are_what_the_json_gives(table):
    assert_files_are(swing_hold_path().parent, sh.files(table))
    assert table["leaves_out"] == list(sh.LEAVES_OUT)
    assert (table["k_steer_bound"], table["r_load_codes"], table["max_measured"]) == (
        sh.K_STEER_BOUND, list(sh.R_LOAD_CODES), sh.MAX_MEASURED)
    assert table["samples"] == ty.MC_SAMPLES and table["pick_seeds"] == list(ct.PICK_SEEDS)


def test_each_hold_is_the_largest_code_within_the_bound_that_meets(table, trims):
    rows = {(r["temp_C"], r["corner"]): r for r in trims["conditions"]}
    base = wire_tries()
    for e in table["conditions"]:
        row, label = rows[(e["temp_C"], e["corner"])], (e["temp_C"], e["corner"])
        assert e["k_chosen"] == row["as_chosen"]["k_steer"] and e["node_chosen_J"] == row["as_chosen"]["node"]["total_J"]
        if "not_held" in e:
            assert row["as_chosen"]["gains_clamped"] or "refused" in row
            continue
        by_factor = {}
        for t in e["tried"]:
            by_factor.setdefault(t["factor"], []).append(t)
        for factor, ts in by_factor.items():
            k_one = sh.k_at_code_one(row, factor, 0.5)
            if k_one is not None:
                assert ts[0]["k_one"] == k_one, label
            assert ts[0]["r_load_code"] == sh.start_code(ts[0]["k_one"]), label
            codes = [t["r_load_code"] for t in ts]
            assert codes == list(sh.R_LOAD_CODES[sh.R_LOAD_CODES.index(codes[0]):][:len(codes)]), label
        h = e["tried"][e["hold"]] if e["hold"] is not None else None
        for t in e["tried"][:e["hold"]]:  # everything tried before the hold: over the bound, or missed
            assert t["gains_clamped"] or t["k_steer"] > sh.K_STEER_BOUND or not t["meets"]["all"], label
        if h is None:
            continue
        assert h["k_steer"] <= sh.K_STEER_BOUND and h["meets"]["all"] and not h["gains_clamped"], label
        assert h["meets"] == ct.meets_all(h, table["target_J"]), label
        r_load = ct.swung(base[h["factor"]], (h["r_load_code"], 1.0))["r_load_dw"]
        assert h["values"]["r_load_dw"] == pytest.approx(r_load, rel=1e-12), label
        assert [t["seed"] for t in h["trainings"]] == list(ct.PICK_SEEDS)
        fixed = e["spec"]["fixed"]
        assert (fixed["temp_C"], fixed["corner"]) == label
        for key, value in h["values"].items():
            assert fixed[key] == pytest.approx(float(value), rel=0, abs=0), key
        assert e["spec"]["montecarlo"] == ty.mc_spec(h["values"], *label).describe()["montecarlo"]
        assert e["summary"]["complete"] and e["summary"]["points"] == table["samples"]
        assert ("yield" in sh.missed_targets(e, table)) == (e["montecarlo"]["yield"]["overall"] < 0.90)


def test_each_yield_and_each_failing_draw_follow_from_the_draws(table):
    held = [e for e in table["conditions"] if e.get("hold") is not None]
    assert held
    for e in held:
        assert_yield_follows_from_draws(e["montecarlo"], e["misses"],
                                        table["csv"][ty.condition_tag(e["temp_C"], e["corner"])], table["samples"])


def test_a_hold_the_by_hand_runs_made_is_the_same_point(table):
    """Where the study holds at a code a by-hand swing-hold run (feedback_mc variants swing_hold_*) used, its values
    are that run's and so are its draws' yield."""
    from cosim.paths import feedback_mc_path

    by_hand = {(0.0, "TT"): "swing_hold_0C", (10.0, "TT"): "swing_hold_10C", (27.0, "TT"): "swing_hold_27C"}
    same = 0
    for e in table["conditions"]:
        variant = by_hand.get((e["temp_C"], e["corner"]))
        if variant is None or e.get("hold") is None:
            continue
        doc = json.loads(feedback_mc_path("opfree_feedback", variant).read_text())
        h = e["tried"][e["hold"]]
        if doc["spec"]["fixed"]["r_load_dw"] != pytest.approx(h["values"]["r_load_dw"], rel=1e-12):
            continue
        same += 1
        assert {k: doc["spec"]["fixed"][k] for k in h["values"]} == pytest.approx(h["values"], rel=1e-9)
        assert e["montecarlo"]["yield"] == doc["montecarlo"][0]["yield"]
    assert same >= 1


def test_one_holds_power_up_comes_out_of_ngspice_again(table, trims, shared_engine):
    """The first hold off 27 C, TT: condition_trims.calibrated_at of its try at its code, at its condition, gives its
    committed values."""
    entry = next(e for e in table["conditions"] if e.get("hold") is not None)
    h = entry["tried"][entry["hold"]]
    values, clamped, _ = ct.calibrated_at(shared_engine, sh.held(wire_tries()[h["factor"]], h["r_load_code"]),
                                          trims["w_max"], entry["temp_C"], entry["corner"])
    assert clamped == [] and values == pytest.approx(h["values"], rel=1e-9)


def test_a_run_keeps_the_other_conditions_entries(tmp_path, trims):
    order = [(float(r["temp_C"]), r["corner"]) for r in trims["conditions"]]
    old = {"temp_C": 0.0, "corner": "TT", "hold": None, "tried": [], "k_chosen": 0.3, "node_chosen_J": 4e-12,
           "run_on": "2026-01-01", "commit": "abc"}
    table = sh.assembled(order, {(0.0, "TT"): old}, {}, trims, ty.MC_SAMPLES)
    assert table["conditions"] == [old] and len(table["not_run"]) == len(order) - 1
    table["csv"] = {"0_C_TT": "sample\n0\n"}
    out = tmp_path / "out"
    out.mkdir()
    for name, text in sh.files(table).items():
        (out / name).write_text(text)
    kept = sh.kept_table(out)
    assert kept["conditions"] == [old] and kept["csv"] == {"0_C_TT": "sample\n0\n"}
    assert sh.kept_table(tmp_path / "none") is None
    new = {**old, "temp_C": 27.0, "corner": "FF"}
    merged = sh.assembled(order, {**{(e["temp_C"], e["corner"]): e for e in kept["conditions"]}, (27.0, "FF"): new},
                          kept["csv"], trims, ty.MC_SAMPLES)
    assert [(e["temp_C"], e["corner"]) for e in merged["conditions"]] == [(0.0, "TT"), (27.0, "FF")]


def test_conditions_are_refused_unless_the_study_knows_them():
    assert sh.parse_conditions("27:tt, 0:TT,27:TT") == [(27.0, "TT"), (0.0, "TT")]
    assert len(sh.parse_conditions(None)) == 10
    from circuits.errors import InputError

    for bad in ("27:XX", "27", "hot:TT", "", "99:TT"):
        with pytest.raises(InputError, match="not a condition") as info:
            sh.parse_conditions(bad)
        assert info.value.field == "conditions" and "allowed: 27:TT" in str(info.value)


@pytest.mark.parametrize("argv, words", [(["--conditions", "99:TT"], "conditions"), (["--workers", "0"], "workers")])
def test_the_command_refuses_bad_input_and_writes_nothing(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    assert sh.main(["--out", str(out), *argv]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_the_summary_sentence_is_in_the_files_and_the_report(table):
    from cosim.commands.demo import _committed_swing_hold

    line = sh.summary_line(table)
    assert line in (swing_hold_path().parent / "swing_hold.md").read_text()
    assert "k_steer" in line and "%" in line
    assert sh.summary_line(None).startswith("no committed swing-hold study")
    assert _committed_swing_hold() == "Committed, not rerun: " + line
