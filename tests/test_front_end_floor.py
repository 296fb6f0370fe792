"""The least read-side energy a realistic front end allows (cosim.circuit_training.front_end_floor,
docs/results/front_end_floor/): the transistor it is bounded by against ngspice, the optimum against a brute-force
search, the committed table against the committed read floor, and the conclusion the docs draw from it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from circuits.blocks.vg_front_end import SUPPLY_POWER_W
from circuits.device import BOLTZMANN_J_PER_K, SIMULATION_TEMPERATURE_K
from circuits.errors import InputError
from cosim.circuit_training import front_end_floor as ff
from cosim.circuit_training.read_floor import allowed_sigma_z
from cosim.paths import front_end_floor_path, read_floor_path
from _committed import assert_files_are

KT4 = 4 * BOLTZMANN_J_PER_K * SIMULATION_TEMPERATURE_K
#: The thermal voltage at 27 C (V): gm/I_D of a MOSFET cannot exceed 1/U_T (about 38.7 /V).
U_T = KT4 / 4 / 1.602176634e-19


def _committed():
    return json.loads(front_end_floor_path().read_text())


def test_the_measured_transistor_is_what_ngspice_gives_now_and_is_physical(shared_engine):
    table = _committed()
    fresh = ff.measure(shared_engine)
    assert len(fresh["points"]) == len(ff.LENGTHS_M) * len(ff.V_GS_V)
    for old, new in zip(table["measured"]["points"], fresh["points"]):
        for key, value in old.items():
            assert new[key] == pytest.approx(value, rel=1e-6), (old["l_m"], old["v_gs_V"], key)
    for p in fresh["points"]:
        assert 0 < p["gm_per_id_per_V"] < 1 / U_T  # below the weak-inversion limit
        assert 0.5 < p["gamma"] < 3.0  # BSIM4 channel noise: 2/3 long channel, about 1-2 short
        assert p["flicker_share_at_f1"] < 0.2  # the fit is done where the white noise dominates
    by_l = {}
    for p in fresh["points"]:
        by_l.setdefault(p["l_m"], []).append(p)
    for l_m, pts in by_l.items():
        gm_id = [p["gm_per_id_per_V"] for p in pts]
        assert gm_id == sorted(gm_id, reverse=True), l_m  # gm/I_D falls as the device leaves weak inversion
    peak_60 = max(p["f_t_Hz"] for p in by_l[60e-9])
    assert 150e9 < peak_60 < 250e9  # PTM 65 nm's NMOS peaks near 180-200 GHz (physics-limits note: 181 GHz)


def test_the_optimum_is_the_least_of_a_brute_force_search_and_splits_evenly():
    point = {"gamma": 1.1, "gm_per_id_per_V": 17.0, "i_d_A_per_um": 12e-6}
    a0, b1, e_1, sigma, t = 1.3e-12, 1200e-12, 3.31e-9, 0.3, 1e-9
    bound = ff.least_energy(a0, b1, e_1, sigma, t, point, 1.2)
    c = KT4 * 1.1 * 1.2 * t / 17.0
    e_n = np.geomspace(1e-12, 1e-7, 200001)
    total = (a0 + b1 * (e_n / e_1) ** 2) / sigma ** 2 + c / e_n ** 2
    assert bound["e_min_J"] == pytest.approx(float(total.min()), rel=1e-6)
    assert bound["e_n_V_per_rtHz"] == pytest.approx(float(e_n[np.argmin(total)]), rel=1e-3)
    # the front end's bias equals the read energy its noise adds
    assert bound["e_front_end_J"] == pytest.approx(bound["e_read_J"] - a0 / sigma ** 2, rel=1e-12)
    assert bound["gm_S"] == pytest.approx(KT4 * 1.1 / bound["e_n_V_per_rtHz"] ** 2, rel=1e-12)
    assert bound["e_front_end_J"] == pytest.approx(bound["i_d_A"] * 1.2 * t, rel=1e-12)
    assert bound["width_um"] == pytest.approx(bound["i_d_A"] / 12e-6, rel=1e-12)
    with pytest.raises(InputError, match="sigma_z"):
        ff.least_energy(a0, b1, e_1, 0.0, t, point, 1.2)


def test_the_bias_point_must_be_fast_enough():
    slow = {"f_t_Hz": 5e9, "gamma": 1.0, "gm_per_id_per_V": 25.0}
    fast = {"f_t_Hz": 50e9, "gamma": 1.0, "gm_per_id_per_V": 10.0}
    assert ff.best_point([slow, fast], 1e-9) is fast  # 5 GHz < 14.7 GHz
    assert ff.best_point([slow, fast], 10e-9) is slow  # 1.47 GHz asked: the more efficient one
    with pytest.raises(InputError, match="t_sample_s"):
        ff.best_point([slow], 1e-9)


def test_the_committed_table_is_the_committed_read_floor_and_the_measurement_combined():
    table = _committed()
    where = front_end_floor_path().parent
    assert_files_are(where, ff.files(table))
    floor = json.loads(read_floor_path().read_text())
    realistic = {t: table["meta"]["cosim"]["realistic_sigma_z"][f"{t:g}"] for t in ff.T_SAMPLES_S}
    gains = {t: table["meta"]["cosim"]["neuron_gain"][f"{t:g}"] for t in ff.T_SAMPLES_S}
    assert ff.bound_rows(floor, table["measured"], SUPPLY_POWER_W, ff.targets_sigma_z(floor, realistic),
                         gains) == table["rows"]
    # the realistic target's sigma_z: the read noise left to 0.10 on top of the circuits with parasitics
    stream = ff.golden_stream()
    z, Y = np.asarray(stream["z"], float), np.asarray(stream["Y"], float)
    for t in ff.T_SAMPLES_S:
        circuits = table["meta"]["cosim"]["circuits_nrmse_with_parasitics"][f"{t:g}"]
        # the study reads at the neuron gain whose circuits err least
        assert circuits == min(table["meta"]["cosim"]["circuits_nrmse_by_neuron_gain"][f"{t:g}"].values())
        if circuits < 0.10:
            assert realistic[t] == pytest.approx(allowed_sigma_z(z, Y, circuits), rel=1e-9)
        else:
            assert realistic[t] is None
    assert table["meta"]["e_1_V_per_rtHz"] == floor["meta"]["front_end_e_n_V_per_rtHz"]["virtual_ground"]
    assert "Leaves out:" in (where / "front_end_floor.md").read_text()


def test_the_circuits_alone_and_the_check_of_the_optimum_are_what_the_cosimulation_gives_now(shared_engine):
    table = _committed()
    stream = ff.golden_stream()
    for t in ff.T_SAMPLES_S:
        gain = table["meta"]["cosim"]["neuron_gain"][f"{t:g}"]
        assert ff.circuits_nrmse(shared_engine, stream, t, gain) == pytest.approx(
            table["meta"]["cosim"]["circuits_nrmse_with_parasitics"][f"{t:g}"], rel=1e-6)
    committed = ff.check_for(table, ff.REALISTIC, 1e-9)
    row = ff.headline(table, 1e-9)
    fresh = ff.check_row(shared_engine, stream, row, parasitics=True, seeds=1)
    assert fresh["i_write_nrmse_per_seed"][0] == pytest.approx(committed["i_write_nrmse_per_seed"][0], rel=1e-6)
    assert fresh["read_energy_J"] == pytest.approx(committed["read_energy_J"], rel=1e-6)
    with pytest.raises(InputError, match="row"):
        ff.check_row(shared_engine, stream, ff.headline(table, 1e-9, 100.0), parasitics=True, seeds=1)


def test_the_conclusion_the_realistic_read_meets_nrmse_0_10_only_far_above_5_pj():
    """At 1 ns and 0.5 ns the bound's optimum, co-simulated with parasitics and noise, gives the target NRMSE (within
    its seed spread) and reads the energy the bound says; it costs 10x the 5 pJ target on the read side alone. Without
    the neuron gain the circuits with parasitics leave no noise budget at 0.5 ns. No target within 0.10 is reached
    for 5 pJ on any architecture, cell factor or sample time, and vg_front_end as it is sits above the bound
    everywhere (the bound is a bound)."""
    table = _committed()
    for r in table["rows"]:
        assert r["e_vg_front_end_J"] >= r["e_min_J"]
        if r["target"] in ("circuits 0.093", ff.REALISTIC):
            assert r["e_min_J"] > 5e-12, r
    best = ff.headline(table, 1e-9)
    assert best["architecture"] == "current_sum_gated" and best["v_source_in_range"]
    assert 40e-12 < best["e_min_J"] < 80e-12
    stretch = ff.headline(table, 0.5e-9)
    assert stretch["architecture"] == "current_sum_gated" and 40e-12 < stretch["e_min_J"] < 80e-12
    by_gain = table["meta"]["cosim"]["circuits_nrmse_by_neuron_gain"]
    assert by_gain["5e-10"]["1"] > 0.10 > min(by_gain["5e-10"].values())  # the neuron gain makes room at 0.5 ns
    for c in table["checks"]:
        assert c["read_energy_J"] == pytest.approx(c["bound_read_energy_J"], rel=1e-3)
        # the target, within two standard errors of the mean over the seeds
        assert abs(c["i_write_nrmse_mean"] - 0.10) < 2 * c["i_write_nrmse_std"] / math.sqrt(c["seeds"]) + 0.006
    for t in ff.T_SAMPLES_S:
        realistic = ff.check_for(table, ff.REALISTIC, t)
        assert realistic["parasitics"] and realistic["i_write_nrmse_mean"] <= 0.10 + realistic["i_write_nrmse_std"]
        assert realistic["neuron_gain"] == table["meta"]["cosim"]["neuron_gain"][f"{t:g}"]
    # the front end the target asks is far quieter than vg_front_end's 3.31 nV/rtHz
    assert table["meta"]["e_1_V_per_rtHz"] / best["e_n_V_per_rtHz"] > 10
    # more resistive cells lower the front end's part, but the read then needs volts
    k100 = ff.headline(table, 1e-9, 100.0)
    assert k100["e_min_J"] < best["e_min_J"] and not k100["v_source_in_range"]
    assert ff.headline(table, 2e-9) is None


def test_vg_front_end_is_far_from_the_one_transistor_line():
    """The block's own e_n for its power: a transistor at the bound's bias point would give its 3.31 nV/rtHz for
    about a twentieth of the block's 2.76 mW (the booster's pair, loads and the 1 mA common-gate path)."""
    table = _committed()
    p = ff.best_point(table["measured"]["points"], 1e-9)
    e_1 = table["meta"]["e_1_V_per_rtHz"]
    one_transistor_W = KT4 * p["gamma"] / e_1 ** 2 / p["gm_per_id_per_V"] * 1.2
    assert 10 < SUPPLY_POWER_W / one_transistor_W < 40
    assert math.isclose(table["meta"]["vg_front_end_power_W"], SUPPLY_POWER_W)


def test_the_report_quotes_the_bound_and_a_bad_command_line_is_refused(tmp_path, capsys):
    from cosim.commands.demo import _committed_front_end_floor

    line = _committed_front_end_floor()
    assert line.startswith("Committed, not rerun: With the realistic read path (norton column, row gating, parasitics")
    assert "on the read side at 1 ns (current_sum_gated" in line and "co-simulated at that optimum it gives" in line
    assert "pJ per node and sample on the read side at 0.5 ns" in line and "with the neuron gain" in line
    assert "Leaves out: row gating's switches" in line
    assert ff.summary_line(None).startswith("no committed front-end floor")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert ff.main(["--out", str(blocker / "sub")]) == 2
    assert capsys.readouterr().err.startswith("front_end_floor: error: out:") and blocker.read_text() == "x"
    with pytest.raises(SystemExit) as exc:  # it reads no MNIST, so it takes no --mnist
        ff.main(["--out", str(tmp_path / "o"), "--mnist", str(tmp_path)])
    assert exc.value.code == 2 and not (tmp_path / "o").exists()
