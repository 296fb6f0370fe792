"""``opfree_feedback`` (issue 19): the SGD feedback without op-amps, and the co-simulation's
``current_opfree`` neuron kind that puts it behind the current neuron.

Tolerance: as sgd_feedback's, write currents within 5 % of full scale at DC over the (y, Y, x)
grid (measured 1.46 % at both write scales, nominal, 27 C, trims at their defaults); a zero input
writes nothing once trimmed (measured 0.0001 % FS; 28 % untrimmed); 1 % settling within 2.5 ns
(measured 1.69 ns: the 1 ns target of issue 19 is not met at 1 %, 1.14 ns at 10 %).
"""

import json

import pytest

from circuits.blocks.opfree_feedback import I_TRIM_BIAS_A, I_TRIM_X_A, K_WRITE_BIAS_A, K_WRITE_X_A
from circuits.errors import ParameterError
from circuits.mosfet_lines import count_mosfets
from circuits.registry import get_block
from circuits.render import render_subckt
from cosim.characterize import characterize


def test_default_writes_within_five_percent_of_full_scale(default_characterization):
    result = default_characterization("opfree_feedback")
    m = result.metrics
    assert m["bias_max_error_pct_fs"] <= 5.0
    assert m["inputs_max_error_pct_fs"] <= 5.0
    assert m["write_at_x0_pct_fs"] <= 0.05
    assert m["settling_1pct_fs_s"] <= 2.5e-9
    assert result.ok


def test_block_constants_are_what_the_characterization_measures(default_characterization):
    """The write gains and offset trims written in the block are the ones its characterization finds
    at the defaults (to 0.5 % and 1 nA): re-measure them after changing a size."""
    m = default_characterization("opfree_feedback").metrics
    assert m["k_write_bias_measured_A"] == pytest.approx(K_WRITE_BIAS_A, rel=5e-3)
    assert m["k_write_x_measured_A"] == pytest.approx(K_WRITE_X_A, rel=5e-3)
    assert m["offset_trim_bias_solved_A"] == pytest.approx(I_TRIM_BIAS_A, abs=1e-9)
    assert m["offset_trim_x_solved_A"] == pytest.approx(I_TRIM_X_A, abs=1e-9)


def _writes_at_rest(engine, overrides, extra_inputs=0, ytgt_V=0.0):
    """Bias and input-1 write currents (A) of the feedback alone at y = 0, x = 0, V(ytgt) = ``ytgt_V``:
    one operating point of the characterization's offset circuit."""
    from circuits.netlist import Op
    from cosim.characterize.feedback_writes import offset_circuit

    v = get_block("opfree_feedback").resolve({"n_inputs": 1 + extra_inputs, **overrides})
    text = offset_circuit("opfree_feedback", v, (0.0,) * (1 + extra_inputs))
    op = engine.run(text.replace("vytgt ytgt 0 dc 0", f"vytgt ytgt 0 dc {ytgt_V}"), [Op()])
    return float(op["i(vmb)"][0]), float(op["i(vm1)"][0])


@pytest.mark.slow
def test_five_ns_scale_and_the_trims_matter(shared_engine):
    """The 5 ns write scale (+0.47 uA per unit dw: the pairs turn round, the dividers pass 2 %) is as
    accurate; without the offset trims a zero input writes a quarter of full scale (27.7 % measured)."""
    five = characterize("opfree_feedback", shared_engine, {"i_write_per_dw_a": 4.70e-7}).metrics
    assert five["full_scale_A"] == pytest.approx(4.70e-7 * 0.05 * 32 / 27)
    assert five["bias_max_error_pct_fs"] <= 5.0 and five["inputs_max_error_pct_fs"] <= 5.0
    fs = abs(get_block("opfree_feedback").resolve({})["i_write_per_dw_a"]) * 0.05 * 32 / 27
    untrimmed = _writes_at_rest(shared_engine, {"i_trim_bias": 0.0, "i_trim_x": 0.0})
    trimmed = _writes_at_rest(shared_engine, {})
    assert abs(untrimmed[1]) > 0.1 * fs and abs(trimmed[1]) < 1e-4 * fs


def test_bias_write_does_not_depend_on_the_number_of_inputs(shared_engine):
    """dw drives the input cells' gates directly (no resistor network), so one input or four load it
    alike (a first version, through the cells' 82 kOhm networks, wrote 1,082 nA with one and 839 nA with
    three)."""
    one = _writes_at_rest(shared_engine, {}, 0, ytgt_V=0.25)[0]
    four = _writes_at_rest(shared_engine, {}, 3, ytgt_V=0.25)[0]
    assert one == pytest.approx(four, rel=2e-3)


def test_no_op_amps_and_fewer_transistors_than_the_papers():
    ours, papers = get_block("opfree_feedback"), get_block("sgd_feedback")
    for n in (0, 1, 4):
        text = render_subckt(ours, ours.resolve({"n_inputs": n}), "fb")
        assert "opamp" not in text.lower() and "subtractor" not in text.lower()
        paper_text = render_subckt(papers, papers.resolve({"n_inputs": n}), "fb")
        assert count_mosfets(text + "\nx1 fb\n") < count_mosfets(paper_text + "\nx1 fb\n")


def test_n_dw_loads_hangs_input_cells_without_write_stages_on_dw():
    block = get_block("opfree_feedback")
    base = render_subckt(block, block.resolve({"n_inputs": 1}), "fb")
    loaded = render_subckt(block, block.resolve({"n_inputs": 1, "n_dw_loads": 5}), "fb")
    cells = [line for line in loaded.splitlines() if line.startswith("x_m_ld")]
    assert len(cells) == 5 and all(line.split()[1:5] == ["dw", "dwn", "0", "0"] for line in cells)
    # each is one more input cell (its Gilbert cell's transistors), and no write stage comes with it
    per_cell = count_mosfets(render_subckt(get_block("gilbert_multiplier"), get_block("gilbert_multiplier").resolve(),
                                           "g") + "\nx1 g\n")
    assert count_mosfets(loaded + "\nx1 fb\n") - count_mosfets(base + "\nx1 fb\n") == 5 * per_cell
    assert loaded.count("m_gm1_") == base.count("m_gm1_")
    with pytest.raises(ParameterError, match="n_dw_loads must be an integer"):
        block.resolve({"n_dw_loads": 1.5})
    with pytest.raises(ParameterError, match="n_dw_loads"):
        block.resolve({"n_dw_loads": 253})


def test_sq_net_scale_scales_both_squarers_input_networks_only():
    """At 1 the squarers are gilbert_multiplier at its defaults (the same netlist as before the parameter); at 0.5
    every resistor of their input networks is halved, their loads, devices and tail are not, and the dw cell is
    untouched. The y^2 squarer and the replica's share the one subcircuit, so the "1" still tracks it."""
    from circuits.blocks.opfree_feedback import SQUARER_NETS

    block = get_block("opfree_feedback")
    cell = get_block("gilbert_multiplier").schema

    def subckts(overrides):
        text = render_subckt(block, block.resolve({"one_replica": 1, **overrides}), "fb")
        out, name = {}, None
        for line in text.splitlines():
            if line.startswith(".subckt"):
                name = line.split()[1]
                out[name] = []
            elif line.startswith(".ends"):
                name = None
            elif name is not None and line and not line.startswith("*"):
                out[name].append(line.split())
        return text, out

    text, base = subckts({})
    assert subckts({"sq_net_scale": 1.0})[0] == text
    assert "x_m_sqr rfp rfn rfp rfn rqp rqn vdd vss fb__sq" in text and "fb__sq" in text.split("x_m_sq ")[1]
    _, half = subckts({"sq_net_scale": 0.5})
    assert half["fb__mult"] == base["fb__mult"]
    nets = {f"r{arm[2]}_{arm[4:]}_{side}" for arm in SQUARER_NETS for side in "pn"}  # rx_in_p, ry_dn_n, ...
    changed = 0
    for a, b in zip(base["fb__sq"], half["fb__sq"]):
        if a[0] in nets:
            assert float(b[-1].rstrip("k")) == pytest.approx(float(a[-1].rstrip("k")) / 2, rel=1e-3)
            changed += 1
        else:
            assert a == b
    assert changed == 12 and float(base["fb__sq"][0][-1].rstrip("k")) * 1e3 == cell["r_x_in"].default
    with pytest.raises(ParameterError, match="sq_net_scale"):
        block.resolve({"sq_net_scale": 0.2})


@pytest.mark.parametrize("override, name", [({"y_scale_v": 0.3}, "y_scale_v"), ({"x_scale_v": 0.2}, "x_scale_v")])
def test_untuned_signal_scales_are_refused(override, name):
    with pytest.raises(ParameterError, match=name):
        get_block("opfree_feedback").resolve(override)


def test_a_write_scale_beyond_the_transconductor_is_refused():
    with pytest.raises(ParameterError, match="i_write_per_dw_a"):
        get_block("opfree_feedback").resolve({"i_write_per_dw_a": -1e-4})


def test_pairs_turn_round_with_the_sign_of_the_write_scale():
    block = get_block("opfree_feedback")
    neg = render_subckt(block, block.resolve({"n_inputs": 1}), "fb")
    pos = render_subckt(block, block.resolve({"n_inputs": 1, "i_write_per_dw_a": 4.7e-7}), "fb")
    # the pair's first gate is its input, through the stage's offset trim (v_tw_*, 0 V by default)
    assert "m_gm1_b d1_b gw_b s_b" in neg and "m_gm1_b d1_b gw_b s_b" in pos
    assert "v_tw_b dwn gw_b dc 0" in neg and "v_tw_b dw gw_b dc 0" in pos
    assert "v_tw_x1 gxn1 gw_x1 dc 0" in neg and "v_tw_x1 gxp1 gw_x1 dc 0" in pos
    assert "m_gm2_x1 d2_x1 gxp1 s_x1" in neg and "m_gm2_x1 d2_x1 gxn1 s_x1" in pos


def test_current_opfree_puts_the_block_behind_the_current_neuron():
    from cosim.cosimulation.harness import CosimConfig, build_circuit
    from cosim.training.streams import golden_stream_for

    config = CosimConfig(neuron="current_opfree", stop=5)
    assert (config.neuron_block, config.feedback_block, config.pulse) == ("current_neuron", "opfree_feedback", "0.5ns")
    stream, _ = golden_stream_for(config.node, config.epoch, config.start, config.stop, config.inputs)
    circuit, _ = build_circuit(config, stream)
    assert ".subckt feedback yp yn ytgt dw dwn wbias" in circuit and "sgd_feedback" not in circuit
    assert CosimConfig(neuron="current").feedback_block == "sgd_feedback"


def test_the_extraction_simulates_the_fast_path_and_calibrated_trims_are_refused(capsys):
    """train --hardware extracts current_opfree's own circuits; the calibrated and zeroed trims are
    sgd_feedback's, so they are refused for it (exit 2, naming --trims)."""
    from cosim.cli import main
    from cosim.cosimulation.behavioural import ExtractionSpec, build_netlist

    text = build_netlist(ExtractionSpec(neuron="current_opfree", pulse="0.5ns", w_max=21.5))[0]
    assert ".subckt feedback yp yn ytgt dw dwn wbias" in text and "sgd_feedback" not in text
    assert "dwn_1_2" in text  # every copy has its own dw pair
    for mode in ("none", "ideal", "dac"):
        assert main(["train", "--hardware", "circuits", "--neuron", "current_opfree", "--chips", "2",
                     "--trims", mode]) == 2
        assert "trims" in capsys.readouterr().err


@pytest.mark.slow
def test_cosim_of_the_fast_path_at_one_ns_per_sample(tmp_path, ngspice_available):
    """On the golden stream, ideal read path, 1 ns per sample: i_write NRMSE 0.092 measured (the
    paper's current neuron and feedback: 0.204); issue 19's target is 0.10."""
    from cosim.cli import main

    assert main(["cosim", "--neuron", "current_opfree", "--t-sample", "1n", "--iterations", "0:50",
                 "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["feedback_block"] == "opfree_feedback"
    assert results["metrics"]["i_write"]["nrmse"] <= 0.10
    assert (tmp_path / "fig7c_iwrite.png").exists()


def test_the_fast_path_clamps_its_neuron_input_and_the_papers_does_not():
    from cosim.cosimulation.harness import CosimConfig, block_values
    from cosim.training.streams import golden_stream_for

    stream, _ = golden_stream_for(1, 1, 0, 5, ())
    fast, _ = block_values(CosimConfig(neuron="current_opfree", stop=5), stream)
    paper, _ = block_values(CosimConfig(neuron="current", stop=5), stream)
    assert fast["clamp"] == 1.0 and paper["clamp"] == 0.0
    block = get_block("current_neuron")
    assert "m_clp inp inp ref" in render_subckt(block, fast, "n")
    assert "m_clp" not in render_subckt(block, paper, "n")
    # the user's --set-neuron still wins over the kind's default
    off, _ = block_values(CosimConfig(neuron="current_opfree", stop=5, neuron_overrides={"clamp": 0}), stream)
    assert off["clamp"] == 0.0


@pytest.mark.slow
def test_the_clamp_keeps_y_monotonic_beyond_the_pairs_input_range(shared_engine):
    """At w_max 21.54 the current neuron's input node leaves its range at |z| = 10.8. Unclamped, y then turns
    back on the negative side (-0.986 at z = -10, -0.975 at -20: measured), which costs 26 points of
    accuracy in 200 epochs (61.6 % against 84.8 % clamped, docs/blocks/opfree_feedback.md)."""
    import numpy as np

    from cosim.cosimulation.behavioural import ExtractionSpec, extract

    def y_of_z(overrides):
        m = extract(ExtractionSpec(neuron="current_opfree", pulse="0.5ns", w_max=21.5415,
                                   neuron_overrides=tuple(overrides.items())), shared_engine)
        return m.y

    clamped, unclamped = y_of_z({}), y_of_z({"clamp": 0.0})
    assert np.all(np.diff(clamped) > 0)
    assert np.any(np.diff(unclamped) < 0)


def test_the_committed_monte_carlo_summaries_and_the_reports_yield_line():
    """docs/results/feedback_mc/BLOCK/: both feedbacks' 100-sample Monte-Carlo at 1 x Pelgrom, summarised as the
    sweep wrote them; the report quotes their yield (0 % for both: docs/blocks/opfree_feedback.md)."""
    from cosim.commands.demo import _committed_yield
    from cosim.paths import FEEDBACK_MC_VARIANTS, feedback_mc_path
    from cosim.sweep.analysis import mc_yield_line

    for block, median_bias in (("opfree_feedback", 609.0), ("sgd_feedback", 111.0)):
        path = feedback_mc_path(block)
        assert path is not None, block
        doc = json.loads(path.read_text())
        assert doc["spec"]["name"] == block and doc["spec"]["montecarlo"]["samples"] == 100
        entry = doc["montecarlo"][0]
        assert entry["metrics"]["bias_max_error_pct_fs"]["p50"] == pytest.approx(median_bias, rel=0.01)
        assert doc["units"]["settling_1pct_fs_s"] == "s"
        line = mc_yield_line(doc)
        assert line.startswith("yield 0 % of 100 samples") and "settling_1pct_fs_s" in line and "nominal trims" in line
        calibrated = [feedback_mc_path(block, variant) for variant in FEEDBACK_MC_VARIANTS if variant != "nominal"]
        assert all((p is not None) == (block == "opfree_feedback") for p in calibrated)
        expected = " | ".join([line] + [mc_yield_line(json.loads(p.read_text())) for p in calibrated if p])
        assert _committed_yield(block) == "committed, not rerun: " + expected
        assert (path.parent / "results.csv").is_file()


def test_the_yield_line_words_the_trims_as_the_block_says():
    """mc_yield_line asks the block (Block.trim_wording) how the run's fixed values set its trims: trims set by
    hand are named, not called nominal; a block without trims gets no trims phrase."""
    import copy

    from cosim.paths import feedback_mc_path
    from cosim.sweep.analysis import mc_yield_line

    doc = json.loads(feedback_mc_path("sgd_feedback").read_text())
    by_hand = copy.deepcopy(doc)
    by_hand["spec"]["fixed"]["v_trim_dw"] = 0.012
    assert "um, trims as set: v_trim_dw = 0.012 V: " in mc_yield_line(by_hand)
    opfree = copy.deepcopy(doc)
    opfree["spec"]["name"] = "opfree_feedback"
    opfree["spec"]["fixed"].update(g_trim_bias=0.1, tb_calibrate=0.0)
    assert "trims as set: g_trim_bias = 0.1: " in mc_yield_line(opfree)
    other = copy.deepcopy(doc)
    other["spec"]["name"] = "gilbert_multiplier"
    assert "trims" not in mc_yield_line(other) and "% um: " in mc_yield_line(other)


WIDE_MIRROR_FIXED = {"w_st_p": 4e-6, "i_standby": 8e-6, "k_steer": 0.09951519690709948,
                     "v_trim_steer": 0.0004118613825763447, "i_trim_steer": -8.442850862446236e-08}


@pytest.mark.parametrize("variant, fixed, median_bias_pct, trims, yield_pct", [
    ("calibrated", {"tb_calibrate": 1.0}, 1.294, "each instance calibrated (ideal trims)", 100),
    ("calibrated_12bit", {"tb_calibrate": 1.0, "tb_trim_bits": 12.0}, 1.726,
     "each instance calibrated (12-bit trim DACs)", 100),
    ("steering_calibrated", {"tb_calibrate": 1.0, "input_stage": 1.0}, 1.326,
     "steering input cells, each instance calibrated (ideal trims)", 65),
    ("steering_gated_calibrated", {"tb_calibrate": 1.0, "input_stage": 1.0, "standby_gate": 1.0}, 1.326,
     "gated steering input cells, each instance calibrated (ideal trims)", 65),
    ("steering_wide_calibrated", {"tb_calibrate": 1.0, "input_stage": 1.0, **WIDE_MIRROR_FIXED}, 1.377,
     "steering input cells (w_st_p 4u, i_standby 8u), each instance calibrated (ideal trims)", 91),
    ("steering_wide_gated_calibrated", {"tb_calibrate": 1.0, "input_stage": 1.0, **WIDE_MIRROR_FIXED,
                                        "standby_gate": 1.0}, 1.377,
     "gated steering input cells (w_st_p 4u, i_standby 8u), each instance calibrated (ideal trims)", 98),
])
def test_the_committed_calibrated_monte_carlo(variant, fixed, median_bias_pct, trims, yield_pct):
    """docs/results/feedback_mc/opfree_feedback_<variant>/: the same 100 draws with every instance calibrated
    first; each sample is one instance (the testbench's copies share its draws). Yield 100 % with the input stage as
    designed (issue 19: >= 90), 65 % with steering input cells, gated or not (the x = 0.5 cell's mirror), 91 % with
    the mirror four times as wide and 98 % with it gated (a gated cell grounds its output at x = 0)."""
    from cosim.paths import feedback_mc_path
    from cosim.sweep.analysis import mc_yield_line

    path = feedback_mc_path("opfree_feedback", variant)
    doc = json.loads(path.read_text())
    assert doc["spec"]["fixed"] == {"n_inputs": 3.0, **fixed}
    assert doc["spec"]["montecarlo"]["samples"] == 100 and doc["spec"]["montecarlo"]["seed"] == 1
    entry = doc["montecarlo"][0]
    # the default steering cells' inputs miss 5 % FS on 35 of 100 draws (docs/blocks/opfree_feedback.md): issue 19's
    # 90 % is met as designed and with the wide mirror, not with the default cells
    assert entry["failed"] == 0 and round(100 * entry["yield"]["overall"]) == yield_pct
    assert entry["metrics"]["bias_max_error_pct_fs"]["p50"] == pytest.approx(median_bias_pct, rel=0.01)
    assert trims in mc_yield_line(doc)
    assert len((path.parent / "results.csv").read_text().splitlines()) == 101


def test_the_transfer_plots_title_says_what_it_was_run_at():
    """Not a fixed "27 C, nominal trims": the engine's conditions and the run's trims (calibrated or as set)."""
    from circuits.conditions import NOMINAL, Conditions
    from circuits.registry import get_block
    from cosim.characterize.opfree_feedback import transfer_title

    block = get_block("opfree_feedback")
    hot = transfer_title(-1.6e-5, 44.3, Conditions(60.0, "SS"), block.trim_wording({"tb_calibrate": 1.0}))
    assert hot.endswith("44.30 % FS (60 C, SS; each instance calibrated (ideal trims))")
    plain = transfer_title(-1.6e-5, 1.46, NOMINAL, block.trim_wording({"v_trim_e": 1e-3}))
    assert plain.endswith("(27 C, TT; trims as set: v_trim_e = 0.001 V)")


def test_gilbert_bias_ratio_saves_the_diodes_current_and_keeps_the_writes(shared_engine):
    """The three Gilbert cells' bias diodes at 1/8: the supplies draw 7/8 of their 68 uA less each, the DC writes
    within 0.05 % FS of the 1:1 mirrors' (the same tail currents)."""
    from cosim.circuit_training.steering_feedback import _power_W
    from cosim.paths import conditions_learning_path

    values = json.loads(conditions_learning_path().read_text())["designs"]["replica"]["values"]
    lean = {**values, "gilbert_bias_ratio": 8.0}
    i_tail = get_block("gilbert_multiplier").schema["i_bias"].default
    resolved = get_block("opfree_feedback").resolve(values)
    span = resolved["vdd"] - resolved["vss"]
    saved = _power_W(shared_engine, values, (0.0,)) - _power_W(shared_engine, lean, (0.0,))
    assert saved == pytest.approx(3 * i_tail * (1 - 1 / 8) * span, rel=0.02)
    a, b = (characterize("opfree_feedback", shared_engine, v).metrics for v in (values, lean))
    for key in ("bias_max_error_pct_fs", "inputs_max_error_pct_fs"):
        assert b[key] == pytest.approx(a[key], abs=0.05)
