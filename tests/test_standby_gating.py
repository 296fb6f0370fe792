"""Steering cells gated by look-ahead (opfree_feedback ``standby_gate`` 1) and their study.

Tolerance: the gated block keeps the block's own checks (writes within 5 % of full scale; 1 % settling within
2.5 ns) and writes under 0.05 % FS at x = 0 (its output grounded: 0.018 % measured); co-simulated, a gated cell's
input NRMSE is within 0.01 of the ungated cell's or below it at every point (measured: 0.0008 above at worst, 0.12
below at best); the committed study is this checkout's circuits (power and co-simulation again, rel 1e-6).
"""

import json

import numpy as np
import pytest

from circuits.errors import ParameterError
from circuits.feedback_contract import X_OFF_CODE, x_pin_codes
from circuits.mosfet_lines import count_mosfets
from circuits.params import parse_number
from circuits.registry import get_block
from circuits.render import render_subckt
from _committed import assert_files_are, committed_study
from _mnist import mnist_dir

X = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0])


def test_the_x_pins_carry_the_cells_on_off_codes_ahead_of_the_pixels():
    off = X_OFF_CODE
    assert np.array_equal(x_pin_codes({"standby_gate": 0, "standby_lookahead": 2}, X), X)
    assert np.array_equal(x_pin_codes({}, X), X)  # sgd_feedback has no gating
    assert np.array_equal(x_pin_codes({"standby_gate": 1, "standby_lookahead": 1}, X),
                          [off, off, 0, 0.5, off, off, off, 0, 1.0, off])
    assert np.array_equal(x_pin_codes({"standby_gate": 1, "standby_lookahead": 2}, X),
                          [off, 0, 0, 0.5, off, off, 0, 0, 1.0, off])


def test_a_gated_cell_adds_its_two_switches_and_gates_its_standby():
    block = get_block("opfree_feedback")
    plain = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 2}), "fb")
    gated = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 2, "standby_gate": 1}), "fb")
    count = lambda text: count_mosfets(text + "\nx1 fb\n")  # noqa: E731
    assert count(gated) - count(plain) == 4
    for k in (1, 2):
        assert f"m_swcx{k} w{k} gcx{k} co{k} 0 ptm65n w=1u l=60n" in gated
        assert f"m_swdx{k} 0 gdx{k} co{k} 0 ptm65n" in gated and f"i_otsx{k} 0 co{k} dc" in gated
        assert f"b_srx{k} srx{k} vss i = 3u * (20m + 980m * min(max(1 + v(x{k}) / 62.5m, 0), 1))" in gated
        assert f"r_gcx{k} gcsx{k} gcx{k} 20k" in gated
        assert f"i_srx{k} srx{k} vss dc 3u" in plain and "m_sw" not in plain and "co1" not in plain
    off = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 1, "n_dw_loads": 2, "dw_loads_off": 1}),
                        "fb")
    lean = render_subckt(block, block.resolve({"input_stage": 1, "n_inputs": 1, "buf_bias_ratio": 8}), "fb")
    assert "m_bfb bfb bfb vss vss ptm65n w=10u l=200n" in lean and "i_bf vdd bfb dc 125u" in lean
    assert "m_bfb bfb bfb vss vss ptm65n w=80u l=200n" in plain and "m_qt qs bfb vss vss ptm65n w=4u" in lean
    assert "i_taill2 ssl2 vss dc 0\n" in off and "i_srl2 srl2 vss dc 0\n" in off and "switched off" in off


@pytest.mark.parametrize("override, words", [
    ({"standby_gate": 1}, "standby_gate"),  # the Gilbert input stage has no steering cells to gate
    ({"input_stage": 1, "w_st_sw": 2e-6}, "standby_gate = 0 has no gating"),
    ({"input_stage": 1, "standby_lookahead": 3}, "standby_lookahead"),
    ({"input_stage": 1, "standby_gate": 0.5}, "standby_gate must be 0 or 1"),
    ({"input_stage": 1, "standby_gate": 1, "standby_lookahead": 5}, "standby_lookahead"),
    ({"input_stage": 1, "dw_loads_off": 1}, "needs n_dw_loads >= 1"),
    ({"buf_bias_ratio": 8}, "buf_bias_ratio"),  # the Gilbert input stage has no line followers
    ({"dw_loads_off": 1, "n_dw_loads": 2}, "dw_loads_off"),
])
def test_gating_refuses_what_the_circuit_would_not_see(override, words):
    with pytest.raises(ParameterError, match=words):
        get_block("opfree_feedback").resolve(override)


def test_the_harness_integrates_switched_cells_with_gear():
    from cosim.cosimulation.harness import SOLVER_DEFAULT, solver_for

    assert solver_for({"standby_gate": 1})["method"] == "gear"
    assert solver_for({"standby_gate": 0}) == SOLVER_DEFAULT and solver_for({}) == SOLVER_DEFAULT


def test_the_gated_block_meets_its_checks_with_its_output_grounded_at_x0(shared_engine):
    from cosim.characterize import characterize

    r = characterize("opfree_feedback", shared_engine, {"input_stage": 1, "standby_gate": 1})
    m = r.metrics
    assert r.ok and m["inputs_max_error_pct_fs"] <= 5.0 and m["settling_1pct_fs_s"] <= 2.5e-9
    assert m["write_at_x0_pct_fs"] <= 0.05


def test_a_gated_instance_is_calibrated_with_its_cells_held_connected(shared_engine):
    """The calibration senses each cell's write at x = 0, where a gated cell's output is grounded: the instance is
    calibrated ungated (the same devices and draws up to the switches), and its trims then serve the gated bench."""
    from circuits.blocks.opfree_feedback import GATING_PARAMS, ungated
    from cosim.characterize import characterize

    v = get_block("opfree_feedback").resolve({"input_stage": 1, "standby_gate": 1, "w_st_sw": 2e-6})
    plain = ungated(v)
    assert plain["standby_gate"] == 0 and plain["w_st_sw"] == 1e-6 and set(GATING_PARAMS) <= set(plain)
    get_block("opfree_feedback").resolve(plain)  # accepted: nothing of the gating is left set
    r = characterize("opfree_feedback", shared_engine, {"input_stage": 1, "standby_gate": 1, "n_inputs": 2,
                                                        "tb_calibrate": 1})
    assert r.ok and r.metrics["calibration_residual_max_pct_fs"] < 3.0 and r.metrics["write_at_x0_pct_fs"] <= 0.05


def test_the_cosim_says_the_switch_drives_are_counted_elsewhere():
    from cosim.cosimulation.energy import leaves_out
    from cosim.cosimulation.harness import CosimConfig

    gated = leaves_out(CosimConfig(neuron="current_opfree", feedback_overrides={"input_stage": 1, "standby_gate": 1}))
    plain = leaves_out(CosimConfig(neuron="current_opfree", feedback_overrides={"input_stage": 1}))
    assert any("switch drives" in w and "standby_gating" in w for w in gated)
    assert not any("switch drives" in w for w in plain)


def _committed():
    from cosim.paths import standby_gating_path

    return committed_study(standby_gating_path, "docs/results/standby_gating/standby_gating.json")


def test_the_committed_study_regenerates_its_files_counts_and_node_energy():
    from cosim.circuit_training import standby_gating as sg
    from cosim.paths import golden_path

    path, table = _committed()
    assert_files_are(path.parent, sg.files(table))
    golden = json.loads(golden_path().read_text())
    x = np.asarray(golden["x_pixels"], float) / float(golden["pixel_scale"])
    for la, counts in table["counts"]["golden"].items():
        assert counts == sg.stream_counts(x, int(la))
    assert table["lookahead"] == get_block("opfree_feedback").schema["standby_lookahead"].default
    for p in table["points"]:
        assert p["bench"]["checks_pass"]
        # an off cell draws its kept standby (2 %) and nothing else
        assert p["power"]["cell_off_W"] == pytest.approx(p["standby_keep"] * p["power"]["cell_biased_W"], rel=0.1)
        for name, e in p["node_energy_J"].items():
            counts = table["counts"][name][str(table["lookahead"])]
            assert e["mean"] == pytest.approx(sg.node_energy_J(p["power"], counts, p["t_sample_s"], p["e_toggle_J"]),
                                              rel=1e-12)
            # gating saves more than a quarter of the node's feedback at either point, on every stream
            assert e["mean"] < 0.75 * p["ungated"]["node_energy_J"][name]["mean"]
        for t, c in p["cosim"].items():
            for k in ("cosim_i_write_nrmse_input_300", "cosim_i_write_nrmse_input_400"):
                assert c[k] <= p["ungated"]["cosim"][t][k] + 0.01
    # a cell dark for long comes back within 10 % FS with the block's standby_keep and two samples of look-ahead
    # (the x step's own transient); with no standby kept, the wide mirror does not come back at 0.5 ns
    keep = get_block("opfree_feedback").schema["standby_keep"].default
    for p in table["points"]:
        woken = {(r["standby_keep"], r["lookahead"]): abs(r["write_A"]) / p["full_scale_A"] for r in p["wake_up_from_dark"]}
        assert woken[(keep, 2)] < 0.10 and woken[(keep, 2)] <= woken[(0.0, 2)] + 1e-3
    wide_fast = next(p for p in table["points"] if p["overrides"].get("w_st_p") == 4e-6 and p["t_sample_s"] == 0.5e-9)
    assert abs(wide_fast["wake_up_from_dark"][1]["write_A"]) > wide_fast["full_scale_A"]  # keep 0, look-ahead 2
    # a switched-off cell loads the line nearly as a biased one: the heaviest gated sample's line still settles
    line = table["line"]
    assert 0.5 * line["c_on_per_cell_F"] < line["c_off_per_cell_F"] < line["c_on_per_cell_F"]
    assert line["matched_at"]["lumped"]["settling_1pct_fs_s"] == pytest.approx(
        line["matched_at"]["real"]["settling_1pct_fs_s"], rel=0.05)
    assert line["node_line"]["checks_pass"] and line["node_line_F"] < sg.NODE_CELLS * line["c_on_per_cell_F"]
    # the followers' bias diode at 1/8: the same writes (NRMSE within 1e-3), about 1 mW less shared, checks pass
    for p in table["points"]:
        lean = p["with_bias_ratio"]
        assert lean["bench"]["checks_pass"] and lean["buf_bias_ratio"] == sg.BUF_BIAS_RATIO
        assert 0.9e-3 < p["power"]["shared_W"] - lean["power"]["shared_W"] < 1.1e-3
        for t, c in lean["cosim"].items():
            assert c == pytest.approx(p["cosim"][t], abs=1e-3)
        assert lean["node_energy_J"]["golden"]["mean"] < p["node_energy_J"]["golden"]["mean"]
    # the steering study's points, measured here ungated, are that study's figures
    from cosim.paths import steering_feedback_path

    steering = json.loads(steering_feedback_path().read_text())["points"]
    for p, s in zip(table["points"], steering):
        assert p["tuned"] == s["tuned"] and p["i_standby_A"] == s["i_standby_A"]
        for key, value in s["power"].items():
            assert p["ungated"]["power"][key] == pytest.approx(value, rel=1e-9)
        assert p["ungated"]["node_energy_J"]["golden"]["mean"] == pytest.approx(s["node_energy_J"]["golden"]["mean"],
                                                                                rel=1e-9)
        for t, c in s["cosim"].items():
            assert p["ungated"]["cosim"][t] == pytest.approx(c, rel=1e-9)
    # the wide mirror: gated, its node costs what the default's 8 uA point does at 0.5 ns (the same currents)
    wide = {p["t_sample_s"]: p for p in table["points"] if p["overrides"].get("w_st_p") == sg.WIDE_MIRROR["w_st_p"]}
    assert set(wide) == set(sg.WIDE_MIRROR_T_S)
    assert wide[0.5e-9]["node_energy_J"]["golden"]["mean"] == pytest.approx(
        table["points"][1]["node_energy_J"]["golden"]["mean"], rel=0.02)


def test_the_committed_study_is_the_circuits(shared_engine):
    """The 0.5 ns point's power split and switches, and its 1 ns co-simulation, run again (rel 1e-6)."""
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS, cosimulated
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS, node_line_F
    from cosim.cosimulation import harness

    _, table = _committed()
    p = table["points"][1]
    values = {"input_stage": 1, "i_standby": p["i_standby_A"], **p["tuned"], "standby_gate": 1}
    for key, value in sg.power_split(shared_engine, values).items():
        assert value == pytest.approx(p["power"][key], rel=1e-6)
    assert sg.switch_gate_capacitance_F(shared_engine, values) == pytest.approx(p["switch_cgg_F"], rel=1e-6)
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=COSIM_INPUTS, start=COSIM_ITERATIONS[0],
        stop=COSIM_ITERATIONS[1]), mnist_dir())
    loaded = {**values, "c_dw_line": node_line_F(table["c_line_per_cell_F"])}
    fresh = cosimulated(shared_engine, loaded, stream, 1e-9)
    for key, value in p["cosim"]["1ns"].items():
        assert fresh[key] == pytest.approx(value, rel=1e-6, abs=1e-18)


def test_the_reports_row_of_the_gated_path_is_the_committed_study():
    """The fast-path table's third row: the wide mirror gated at 0.5 ns, its energy and yield as committed, and its
    cells counted from the rendered netlist (10 per cell, 2 switches)."""
    from cosim.commands.demo import _gated_steering_row

    _, table = _committed()
    row = _gated_steering_row()
    point = next(p for p in table["points"] if p["overrides"].get("w_st_p") == 4e-6 and p["t_sample_s"] == 0.5e-9)
    assert f"{point['with_bias_ratio']['node_energy_J']['golden']['mean']:.3g} J" in row[4]
    assert row[5].endswith("+ 12 per input") and "yield 98 % of 100 samples" in row[7]
    assert row[6].startswith("extracted, 200 epochs: 87.80 % test; through the read noise sigma_z 31.5 (V_source "
                             "0.06292 V, 0.5 ns): 86.54 %, read once through it 85.84 %; ideal 88.89 %")


def test_a_chunked_gated_run_reproduces_the_continuous_run(shared_engine, tmp_path):
    """Windows of 12 samples start 1 + standby_lookahead samples early and run standby_lookahead past their end, so a
    gated cell's wake-up and its look-ahead are those of the continuous run (within 1e-3 of the analytic range)."""
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS
    from cosim.cosimulation import harness

    config = harness.CosimConfig(neuron="current_opfree", pulse="0.5ns", t_sample=1e-9, inputs=COSIM_INPUTS,
                                 start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1],
                                 feedback_overrides={"input_stage": 1, "standby_gate": 1})
    stream, _ = harness.load_stream(config, mnist_dir())
    full = harness.run(config, shared_engine, stream=stream)
    chunked = harness.run_chunked(config, shared_engine, stream, 12, tmp_path / "s.csv")
    assert full.solver["method"] == chunked.solver["method"] == "gear"
    for m in COSIM_INPUTS:
        key = f"i_write_input_{m}_circuit_A"
        a, b = (np.array([s[key] for s in r.samples]) for r in (full, chunked))
        span = np.ptp([s[f"i_write_input_{m}_analytic_A"] for s in full.samples])
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-3 * span)


def test_the_command_line_runs_gated_cells_and_says_how(tmp_path, ngspice_available, capsys):
    """`dwcosim cosim --set-feedback standby_gate=1` with inputs: Gear's integration recorded, the switch drives named
    among what the energy leaves out, the look-ahead reaching the circuit (at 3 uA and 1 ns, with 2 % of the standby
    kept, one sample of it is nearly as good as two: 0.162 against 0.160); on the golden stream (no inputs) the gating
    changes nothing and is refused, writing nothing."""
    from cosim.cli import main

    base = ["cosim", "--neuron", "current_opfree", "--t-pulse", "0.5ns", "--t-sample", "1n", "--set-feedback",
            "input_stage=1", "--set-feedback", "standby_gate=1"]
    assert main(base + ["--out", str(tmp_path / "golden")]) == 2
    assert "standby_gate = 1 does not change the co-simulated circuit" in capsys.readouterr().err
    assert not (tmp_path / "golden").exists()
    inputs = ["--input", "300", "--mnist", str(mnist_dir()), "--set-feedback", "c_dw_line=6.81p"]
    runs = {}
    for la in (1, 2):
        out = tmp_path / f"la{la}"
        assert main(base + inputs + ["--set-feedback", f"standby_lookahead={la}", "--out", str(out)]) == 0
        runs[la] = json.loads((out / "results.json").read_text())
    capsys.readouterr()
    for r in runs.values():
        assert r["solver"]["method"] == "gear" and "switched steering cells" in r["solver"]["note"]
        assert any("switch drives" in w for w in r["energy"]["leaves_out"])
    nrmse = {la: r["metrics"]["i_write_input_300"]["nrmse"] for la, r in runs.items()}
    assert nrmse[1] != nrmse[2] and max(nrmse.values()) < 0.17


@pytest.mark.parametrize("extra, words", [
    ([], "software training simulates no circuit; --set-feedback"),
    (["--hardware", "devices"], "overrides the extracted feedback: give --hardware circuits"),
    (["--hardware", "circuits", "--chips", "2"], "without --chips"),
])
def test_train_refuses_a_feedback_override_it_would_not_model(tmp_path, capsys, extra, words):
    from cosim.cli import main

    out = tmp_path / "out"
    assert main(["train", "--neuron", "current_opfree", "--set-feedback", "input_stage=1", *extra, "--epochs", "1",
                 "--n-train", "100", "--mnist", str(mnist_dir()), "--out", str(out)]) == 2
    assert words in capsys.readouterr().err and not out.exists()


def test_train_with_steering_cells_extracts_them_and_says_so(tmp_path, capsys):
    """A short run extracts the steering cells (their x = 0 offset, 0.04 % FS, is not the as-designed stage's) and
    records the override; the energy breakdown, which counts the feedback as designed, is not computed."""
    from cosim.cli import main

    out = tmp_path / "st"
    assert main(["train", "--hardware", "circuits", "--neuron", "current_opfree", "--set-feedback", "input_stage=1",
                 "--epochs", "1", "--n-train", "200", "--w-max", "21.5415", "--no-table", "--mnist", str(mnist_dir()),
                 "--out", str(out)]) == 0
    capsys.readouterr()
    hw = json.loads((out / "train.json").read_text())["hardware"]
    assert hw["feedback_overrides"] == {"input_stage": "1"}
    assert hw["circuit_model"]["fit"]["input_offset_x0_max_pct_fs"] > 0.01
    assert hw["energy_breakdown"]["total_J"] is None and "--set-feedback input_stage=1" in hw["energy_breakdown"]["lines"][0]


GATED = {"input_stage": "1", "standby_gate": "1"}
WIDE = {**GATED, "w_st_p": "4u", "i_standby": "8u", "k_steer": "0.09951519690709948",
        "v_trim_steer": "0.0004118613825763447", "i_trim_steer": "-8.442850862446236e-08"}
#: The complementary tails' design point (docs/results/complementary_tails, its calibrated Monte-Carlo yields 100 %).
COMPLEMENTARY = {**GATED, "complementary_tails": "1", "i_standby": "1u", "k_steer": "0.10827077411894105",
                 "v_trim_steer": "9.214201573748536e-06", "i_trim_steer": "-4.20494805800791e-08"}
#: Its least-energy lever (docs/results/complementary_tails: 4.93 pJ per node and sample with the read side at 0.5 ns).
LEAN = {**GATED, "complementary_tails": "1", "i_standby": "250n", "i_dw_buf": "250u", "w_st_sw": "250n",
        "v_st_cas": "0.35", "k_steer": "0.11467533477253328", "v_trim_steer": "1.6735752749684694e-06",
        "i_trim_steer": "-5.29684090032972e-08"}
#: The input-NRMSE study's last step (docs/results/input_nrmse: both inputs within 0.10 at 1 ns), its feedback.
FAST = {**GATED, "complementary_tails": "1", "i_standby": "1u", "w_st": "1u", "i_dw_buf": "500u",
        "k_steer": "0.0999566086704468", "v_trim_steer": "1.8142862028855657e-07",
        "i_trim_steer": "-4.119321921834665e-08"}
STEERING_TRAININGS = {("train.json",): {"input_stage": "1"}, ("gated", "train.json"): GATED,
                      ("gated_read_noise", "train.json"): GATED, ("gated_wide", "train.json"): WIDE,
                      ("gated_wide_read_noise", "train.json"): WIDE, ("complementary", "train.json"): COMPLEMENTARY,
                      ("complementary_read_noise", "train.json"): COMPLEMENTARY,
                      ("complementary_lean", "train.json"): LEAN, ("complementary_lean_read_noise", "train.json"): LEAN,
                      ("fast", "train.json"): FAST, ("fast_read_noise", "train.json"): FAST,
                      ("fast_read_noise_57mV", "train.json"): FAST}
#: The read the gated_read_noise run trains through: the node budget's learning point (sigma_z 31.5 at 0.5 ns).
LEARNING_READ = ("--read-noise", "--front-end", "ideal_virtual_ground", "--front-end-noise", "0.6927n", "--v-source",
                 "0.06292", "--t-sample", "0.5n")
#: The same learning noise at 1 ns (the node budget's 1 ns learning row: its V_source and e_n), which the 1 ns point
#: trains through.
LEARNING_READ_1NS = ("--read-noise", "--front-end", "ideal_virtual_ground", "--front-end-noise", "0.7956n",
                     "--v-source", "0.05107", "--t-sample", "1n")
#: The 1 ns point's read at 57.5 mV with the same e_n (sigma_z 28.0): the cells' read energy 1.27x.
QUIETER_READ_1NS = (*LEARNING_READ_1NS[:6], "0.0575", *LEARNING_READ_1NS[7:])
#: Each noisy run's read, and its sigma_z at zero weights where it is not the learning point's 31.5.
NOISY_READS = {"fast_read_noise": LEARNING_READ_1NS, "fast_read_noise_57mV": QUIETER_READ_1NS}
SIGMA_Z = {"fast_read_noise_57mV": 27.96}


@pytest.mark.parametrize("where, overrides", STEERING_TRAININGS.items())
def test_the_committed_steering_training_learns_within_three_points(where, overrides):
    """docs/results/steering_training: 200 epochs of the paper setup with the steering cells' extracted behaviour,
    ungated and gated, within 3 points of the ideal reference (issue 19's learning target; 89.55 % and 88.71 %
    against 88.89 %)."""
    from cosim.paths import committed_path

    s = json.loads(committed_path("docs", "results", "steering_training", *where).read_text())
    hw = s["hardware"]
    assert hw["feedback_overrides"] == overrides and hw["neuron"] == "current_opfree"
    assert len(s["test_accuracy"]) == 200 and (s["n_train"], s["n_test"]) == (5000, 10000)
    assert abs(s["test_accuracy"][-1] - hw["ideal_test_accuracy"][-1]) < 0.03
    if "read_noise" in where[0]:  # the learning point's read (sigma_z 31.5), or a quieter one
        noisy = hw["ideal_test_accuracy"][-1] - hw["read_noise"]["test_accuracy_noisy_read"]
        assert hw["read_noise"]["sigma_z_at_zero_weights"] == pytest.approx(SIGMA_Z.get(where[0], 31.5), abs=0.1)
        # read once through the noise: 1.39 points below the ideal with the default mirror, 3.05 with the wide one
        # (docs/results/steering_training/README.md: it misses the 3 points by 0.05 there), 2.73 with the
        # complementary tails, 1.90 with them at their least-energy lever (both within the 3), and 3.16 at the
        # input-NRMSE study's 1 ns point through the 1 ns learning noise (it misses the 3 points by 0.16), 2.58 at
        # 57.5 mV (within)
        assert noisy == pytest.approx({"gated_read_noise": 0.0139, "gated_wide_read_noise": 0.0305,
                                       "complementary_read_noise": 0.0273,
                                       "complementary_lean_read_noise": 0.0190,
                                       "fast_read_noise": 0.0316, "fast_read_noise_57mV": 0.0258}[where[0]],
                                      abs=1e-4)
        read = NOISY_READS.get(where[0], LEARNING_READ)
        assert (hw["read_noise"]["v_source_V"], hw["read_noise"]["t_sample_s"]) == (float(read[6]),
                                                                                    parse_number(read[8], "t"))


def test_a_gated_extraction_has_no_offset_at_x0(shared_engine):
    """A gated cell writes nothing at x = 0 (its output grounded): its model is c1 x + c2 x^2 over the lit levels,
    within 0.2 % FS of every level, so the loop writes a zero input nothing."""
    from cosim.cosimulation.behavioural import ExtractionSpec, extract

    m = extract(ExtractionSpec(w_max=21.5415, neuron="current_opfree", pulse="0.5ns",
                               feedback_overrides=(("input_stage", "1"), ("standby_gate", "1"))), shared_engine)
    assert np.all(m.coef_A[..., 0] == 0.0) and "x > 0" in m.meta["x_model"]
    fit = m.meta["fit"]
    assert fit["quadratic_fit_max_residual_pct_fs"] < 0.2 and fit["input_offset_x0_max_pct_fs"] < 0.05


@pytest.mark.parametrize("where, overrides", STEERING_TRAININGS.items())
def test_the_committed_steering_training_is_this_checkouts(tmp_path, capsys, where, overrides):
    """Its first two epochs, trained again at its w_max: the same accuracies (the loop is deterministic)."""
    from cosim.cli import main
    from cosim.paths import committed_path

    committed = json.loads(committed_path("docs", "results", "steering_training", *where).read_text())
    out = tmp_path / "again"
    sets = [a for k, v in overrides.items() for a in ("--set-feedback", f"{k}={v}")]
    sets += list(NOISY_READS.get(where[0], LEARNING_READ)) if "read_noise" in where[0] else []
    assert main(["train", "--hardware", "circuits", "--neuron", "current_opfree", *sets,
                 "--epochs", "2", "--w-max", f"{committed['w_max']!r}", "--no-table", "--mnist", str(mnist_dir()),
                 "--out", str(out)]) == 0
    capsys.readouterr()
    again = json.loads((out / "train.json").read_text())
    for key in ("train_accuracy", "test_accuracy"):
        assert again[key] == committed[key][:2]
