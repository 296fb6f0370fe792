"""The closed loop in SPICE (crossbar, neurons, feedback, synapse states) against the Python model.

Tolerances (ngspice 39, PTM 65 nm, transistor-level op-amps; docs/closed_loop.md):
- 2 x 2 inputs + bias, 2 outputs, 20 samples of 10 ns read + 5 ns write, built-in inputs:
  weight-trajectory NRMSE measured 0.074 % overall, 1.25 % worst weight (dw_synapse block). The issue's target
  is 5 %; asserted: overall <= 0.5 % and worst <= 5 % (about 10x and 5x margin for other
  ngspice builds / machines, still far below what a wrong model gives: the same SPICE
  trajectories against ideal SGD (analytic circuits) are asserted to be > 2x further off).
"""

import json

import numpy as np
import pytest

from cosim.cosimulation import closed_loop as cl
from cosim.cli import main
from circuits.errors import InputError

from _mnist import mnist_dir

# The SPICE runs are marked slow (CI runs them: `make test`); the pure-Python pieces are not.
slow = pytest.mark.slow

SMALL = dict(inputs_side=2, outputs=2, samples=20)


# ---------------------------------------------------------------- pure Python pieces

def test_downsample_is_the_block_mean():
    img = np.arange(784, dtype=float).reshape(1, 784)
    d = cl.downsample(img, 7)
    assert d.shape == (1, 49)
    block = img.reshape(28, 28)[4:8, 8:12]  # row 1, column 2 of the 7 x 7 grid
    assert d[0, 7 + 2] == pytest.approx(block.mean())
    assert cl.downsample(img, 28)[0] == pytest.approx(img[0])
    with pytest.raises(InputError):
        cl.downsample(img, 5)


@pytest.mark.parametrize("kwargs", [dict(inputs_side=3), dict(outputs=0), dict(outputs=11), dict(samples=0),
                                    dict(pulse="1ns"), dict(t_read_s=1e-12), dict(init_scale=30.0),
                                    dict(w_max=-1.0)])
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(InputError):
        cl.ClosedLoopConfig(**kwargs)


def test_inputs_builtin_targets_and_initial_weights():
    cfg = cl.ClosedLoopConfig(inputs_side=4, outputs=3, samples=12)
    a = cl.load_inputs(cfg, builtin=True)
    b = cl.load_inputs(cfg, builtin=True)
    assert a.x.shape == (12, 16) and np.array_equal(a.x, b.x)  # deterministic
    short = cl.load_inputs(cl.ClosedLoopConfig(inputs_side=4, outputs=3, samples=5), builtin=True)
    assert np.array_equal(short.x, a.x[:5]) and np.array_equal(short.labels, a.labels[:5])  # prefix-stable
    assert "built-in" in a.source
    assert set(a.labels) == {0, 1, 2}
    Y = a.targets(3)
    assert np.all(Y.sum(axis=1) == -1.0)  # one +1, two -1 per sample
    assert np.all(Y[np.arange(12), a.labels] == 1.0)
    assert np.all(a.x_aug[:, 0] == 1.0)
    w0 = cl.initial_weights(cfg)
    assert w0.shape == (3, 17) and np.max(np.abs(w0)) <= cfg.init_scale
    assert np.array_equal(w0, cl.initial_weights(cfg))


def test_compare_trajectories_known_values():
    wp = np.zeros((5, 1, 2))
    wp[:, 0, 0] = [0, 1, 2, 3, 4]  # range 4
    wp[:, 0, 1] = [0, -1, -2, -3, -4]
    ws = wp.copy()
    ws[1:, 0, 0] += 0.2  # RMS error 0.2 over samples 1..4 -> 5 %
    c = cl.compare_trajectories(ws, wp)
    assert c["nrmse_per_weight"][0, 0] == pytest.approx(0.05)
    assert c["nrmse_per_weight"][0, 1] == 0.0
    assert c["nrmse_worst_weight"] == [0, 0]
    assert c["nrmse_overall"] == pytest.approx(np.sqrt(0.2 ** 2 / 2) / 4)
    assert c["weights_unmoved"] == 0 and c["unmoved_max_abs_error"] == 0.0


def test_a_weight_the_model_never_moves_is_counted_not_divided_by_zero():
    """A gated cell whose pixel stays dark: the Python model writes it exactly 0, so its trajectory has no range;
    it is left out of the per-weight NRMSE (NaN), and SPICE's drift on it is reported."""
    wp = np.zeros((5, 1, 3))
    wp[:, 0, 0] = [0, 1, 2, 3, 4]
    ws = wp.copy()
    ws[1:, 0, 0] += 0.2
    ws[1:, 0, 2] = 1e-3  # SPICE drifts where the model does not move
    c = cl.compare_trajectories(ws, wp)
    assert np.isnan(c["nrmse_per_weight"][0, 2]) and np.isnan(c["nrmse_per_weight"][0, 1])
    assert c["nrmse_worst"] == pytest.approx(0.05) and c["nrmse_worst_weight"] == [0, 0]
    assert c["weights_unmoved"] == 2 and c["unmoved_max_abs_error"] == pytest.approx(1e-3)
    with pytest.raises(InputError, match="moves no weight"):
        cl.compare_trajectories(np.zeros((3, 1, 2)), np.zeros((3, 1, 2)))


def test_python_model_with_analytic_circuits_is_sgd():
    """run_python with ideal circuits is the paper's SGD (eqs 11-12) on the reduced network."""
    cfg = cl.ClosedLoopConfig(inputs_side=2, outputs=2, samples=6)
    inp = cl.load_inputs(cfg, builtin=True)
    w0 = cl.initial_weights(cfg)
    from circuits.hardware import HardwareModel

    k = float(HardwareModel(cfg.w_max_value).i_write_A(1.0, cfg.pulse))
    run = cl.run_python(cfg, inp, w0, cl.AnalyticCircuits(k))
    w = w0.copy()
    for x, Y in zip(inp.x_aug, inp.targets(2)):
        y = np.tanh((w @ x) / 2)
        w = w + (0.05 * (Y - y) * (1 - y * y))[:, None] * x[None, :]
    np.testing.assert_allclose(run.weights[-1], w, rtol=0, atol=1e-12)


def test_netlist_structure():
    cfg = cl.ClosedLoopConfig(inputs_side=4, outputs=3, samples=2)
    inp = cl.load_inputs(cfg, builtin=True)
    text, analyses, info = cl.build_circuit(cfg, inp, cl.initial_weights(cfg))
    lines = text.splitlines()
    assert sum(1 for l in lines if l.startswith("xsyn")) == 3 * 17
    assert sum(1 for l in lines if l.startswith("xfb")) == 3 * 4  # ceil(16 / 4) per output
    assert info["feedback_instances_per_output"] == 4 and info["unused_write_stages_per_output"] == 0
    assert sum(1 for l in lines if l.startswith("s_w")) == 3 * 17  # one write switch per synapse
    assert analyses[0].stop_s == pytest.approx(10e-9 + 2 * 15e-9)  # the power-up, then 2 samples


# ---------------------------------------------------------------- SPICE closed loop

@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    """A fresh cache: the behavioural model is extracted once (about 5 s) for this module."""
    return tmp_path_factory.mktemp("dwcosim_cache")


@pytest.fixture(scope="module")
def small_run(shared_engine, cache_root):
    return cl.run(cl.ClosedLoopConfig(**SMALL), shared_engine, builtin=True, cache=cache_root / "behavioural")


@slow
def test_closed_loop_matches_python_model(small_run):
    c = small_run.comparison
    assert small_run.spice.weights.shape == (21, 2, 5)
    assert small_run.spice.info["synapse"].startswith("dw_synapse")
    # the operating point keeps w0 (the .ic is written with 6 significant digits of s_init)
    np.testing.assert_allclose(small_run.spice.weights[0], small_run.w0, rtol=0, atol=1e-4)
    # the weights really move (mean |change| measured 0.049)
    assert c["mean_abs_change"] > 0.02
    assert c["nrmse_overall"] <= 0.005, c
    assert c["nrmse_worst"] <= 0.05, c
    # the read path: z from the held crossbar currents equals the Python z (measured 2.4e-4)
    assert c["z_read_max_abs_diff"] < 5e-3
    # the comparison can fail: ideal SGD is further from the SPICE trajectories
    assert c["nrmse_overall_vs_analytic"] > 2 * max(c["nrmse_overall"], 0.005), c


@slow
def test_write_does_not_disturb_the_read(small_run):
    """Every sample's z (held at the end of the read) is the one of the state before its write:
    z_spice(k) = w_spice(k) . x(k) from the recorded trajectory."""
    ws, x = small_run.spice.weights, small_run.inputs.x_aug[:20]
    z_from_states = np.einsum("kom,km->ko", ws[:-1], x)
    np.testing.assert_allclose(small_run.spice.z_read, z_from_states, rtol=0, atol=2e-3)


@slow
def test_both_synapse_subcircuits_give_the_same_loop(shared_engine, small_run, cache_root):
    """dw_synapse (the block, state = wall position) and cl_synapse (state = weight change):
    same trajectories (measured identical to 1e-6 of the range), 8 samples."""
    cfg = cl.ClosedLoopConfig(**{**SMALL, "samples": 8}, synapse="behavioural")
    inp = cl.load_inputs(cfg, builtin=True)
    other = cl.run_spice(cfg, inp, cl.initial_weights(cfg), shared_engine)
    ref = small_run.spice.weights[:9]
    np.testing.assert_allclose(other.weights, ref, rtol=0, atol=1e-3 * np.ptp(ref, axis=0).max())


@slow
def test_outputs_written(small_run, tmp_path):
    paths = cl.write_outputs(small_run, tmp_path)
    names = {p.name for p in paths}
    assert names == {"closed_loop.json", "trajectories.csv", "trajectories.npz", "trajectories.png",
                     "nrmse_hist.png"}
    data = json.loads((tmp_path / "closed_loop.json").read_text())
    assert data["meets_target"] is True
    assert len(data["nrmse_per_weight"]) == 2 and len(data["nrmse_per_weight"][0]) == 5
    assert (tmp_path / "trajectories.csv").read_text().count("\n") == 1 + 21 * 10
    with np.load(tmp_path / "trajectories.npz") as d:
        np.testing.assert_array_equal(d["w_spice"], small_run.spice.weights)


@slow
def test_cli_closed_loop(shared_engine, cache_root, small_run, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DWCOSIM_CACHE", str(cache_root))
    rc = main(["closed-loop", "--builtin", "--inputs-side", "1", "--outputs", "2", "--samples", "3",
               "--json", "--out", str(tmp_path / "out")])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["network"] == {"inputs_side": 1, "inputs": 1, "outputs": 2, "synapses": 4, "samples": 3,
                               "neuron": "current", "feedback_block": "sgd_feedback",
                               "feedback_overrides": {}}
    assert data["spice"]["unused_write_stages_per_output"] == 3
    assert (tmp_path / "out" / "trajectories.png").is_file()
    assert data["comparison"]["nrmse_overall"] <= 0.05


@pytest.mark.parametrize("argv", [["--inputs-side", "5"], ["--outputs", "12"], ["--t-read", "abc"],
                                  ["--t-pulse", "2ns"], ["--builtin", "--mnist", "x"]])
def test_cli_bad_input_exit_2(argv, tmp_path):
    assert main(["closed-loop", *argv, "--out", str(tmp_path)]) == 2


@slow
def test_closed_loop_on_mnist(shared_engine, cache_root, small_run):
    """The reduced network on real MNIST digits 0 and 1 (2 x 2 block means), 20 samples."""
    directory = mnist_dir()
    res = cl.run(cl.ClosedLoopConfig(**SMALL), shared_engine, mnist=directory, cache=cache_root / "behavioural")
    assert "MNIST" in res.inputs.source
    assert set(res.inputs.labels[:20]) <= {0, 1}
    assert res.comparison["nrmse_overall"] <= 0.005, res.comparison
    assert res.comparison["nrmse_worst"] <= 0.05, res.comparison


# ---------------------------------------------------------------- issue 19: the op-amp-free path in the loop

def test_the_fast_path_kind_selects_its_feedback_and_refuses_op_amp_macros():
    cfg = cl.ClosedLoopConfig(**SMALL, neuron="current_opfree", pulse="0.5ns")
    assert cfg.feedback_block == "opfree_feedback" and cl.ClosedLoopConfig().feedback_block == "sgd_feedback"
    assert cl.extraction_spec(cfg).neuron == "current_opfree"
    nv, fv = cl.block_values(cfg)
    assert nv["clamp"] == 1.0 and "v_one" in fv  # the kind's clamped neuron and its feedback's values
    with pytest.raises(InputError, match="opamp_macro"):
        cl.ClosedLoopConfig(neuron="current_opfree", opamp_macro=True)
    with pytest.raises(InputError, match="neuron"):
        cl.ClosedLoopConfig(neuron="voltage")


@slow
def test_the_fast_path_follows_its_twin_at_nanosecond_samples(shared_engine, cache_root):
    """1 ns read + 0.5 ns write per sample, 20 samples in one transient, 2 x 2 inputs, 2 outputs: the
    op-amp-free path's SPICE trajectories follow its DC twin (measured 2.00 % overall, 4.74 % worst weight);
    the paper's feedback at the same timing does not settle (measured 17.6 % overall). Against ideal SGD
    (analytic circuits) the fast path's trajectories are 1.62 % off."""
    timing = dict(pulse="0.5ns", t_read_s=1e-9, chunk_samples=0)
    fast = cl.run(cl.ClosedLoopConfig(**SMALL, neuron="current_opfree", **timing),
                  shared_engine, builtin=True, cache=cache_root / "behavioural")
    paper = cl.run(cl.ClosedLoopConfig(**SMALL, **timing), shared_engine, builtin=True,
                   cache=cache_root / "behavioural")
    assert fast.comparison["mean_abs_change"] > 0.02
    assert fast.comparison["nrmse_overall"] <= 0.03, fast.comparison
    assert fast.comparison["nrmse_worst"] <= 0.08, fast.comparison
    assert paper.comparison["nrmse_overall"] > 0.10, paper.comparison
    # and it is near ideal SGD itself (analytic circuits, measured 1.62 %); the paper's path is not (17.6 % off its twin)
    assert fast.comparison["nrmse_overall_vs_analytic"] <= 0.03, fast.comparison
    assert cl.summary(fast)["network"]["feedback_block"] == "opfree_feedback"


# ---------------------------------------------------------------- issue 19: steering input cells in the loop

STEERING = (("input_stage", 1), ("standby_gate", 1), ("complementary_tails", 1), ("i_standby", 1e-6),
            ("k_steer", 0.10827077411894105), ("v_trim_steer", 9.214201573748536e-06),
            ("i_trim_steer", -4.20494805800791e-08))


@pytest.mark.parametrize("kwargs, words", [
    ({"feedback_overrides": (("input_stage", 1),)}, "give neuron current_opfree"),  # the paper's kind
    ({"neuron": "current_opfree", "feedback_overrides": (("n_inputs", 2),)}, "the loop sets n_inputs"),
    ({"neuron": "current_opfree", "feedback_overrides": (("w_nope", 1),)}, "not a parameter of opfree_feedback"),
    ({"neuron": "current_opfree", "feedback_overrides": (("input_stage", 3),)}, "input_stage"),
    ({"neuron": "current_opfree", "feedback_overrides": (("tb_c_load", 1e-15),)}, "testbench setting"),
    ({"neuron": "current_opfree", "feedback_overrides": (("y_scale_v", 0.2),)}, "set by the co-simulation"),
])
def test_the_loop_refuses_feedback_overrides_it_would_not_simulate(kwargs, words):
    from circuits.errors import ParameterError

    with pytest.raises((InputError, ParameterError), match=words):
        cl.ClosedLoopConfig(**SMALL, pulse="0.5ns", **kwargs)


def test_gated_steering_cells_get_their_off_codes_in_the_loops_netlist():
    """The feedback copies' x pins carry x_pin_codes of the whole stream: the off code where a cell is dark now and
    for its look-ahead, x elsewhere (ungated cells: x itself); the twin's extraction is the same circuit."""
    from circuits.feedback_contract import X_OFF_CODE, x_pin_codes
    from circuits.params import spice_number as sn

    cfg = cl.ClosedLoopConfig(inputs_side=4, outputs=1, samples=12, neuron="current_opfree", pulse="0.5ns",
                              t_read_s=1e-9, chunk_samples=0, feedback_overrides=STEERING)
    assert dict(cl.extraction_spec(cfg).feedback_overrides) == dict(cfg.feedback_overrides)
    inputs = cl.load_inputs(cfg, mnist_dir())
    _, fv = cl.block_values(cfg)
    off = sn(X_OFF_CODE * fv["x_scale_v"])
    codes = {m: x_pin_codes(fv, inputs.x_aug[:, m])[:12] for m in range(1, cfg.n_inputs + 1)}
    dark = [m for m, c in codes.items() if np.all(c == X_OFF_CODE)]
    mixed = [m for m, c in codes.items() if np.any(c == X_OFF_CODE) and np.any(c != X_OFF_CODE)]
    assert dark and mixed  # 4 x 4 MNIST: corner pixels stay dark, some others are off for a few samples
    circuit, _, _ = cl.build_circuit(cfg, inputs, np.zeros((1, cfg.n_inputs + 1)))
    cards = {}
    for line in circuit.splitlines():  # each x-pin source with its "+" continuation lines
        if line.startswith("vxf"):
            name = line.split()[0]
            cards[name] = line
        elif line.startswith("+") and cards and name in cards:
            cards[name] += " " + line[1:].strip()
        else:
            name = None
    assert cards[f"vxf{dark[0]}"] == f"vxf{dark[0]} xf{dark[0]} 0 dc {off}"
    assert "pwl(" in cards[f"vxf{mixed[0]}"] and f" {off}" in cards[f"vxf{mixed[0]}"]
    ungated = cl.ClosedLoopConfig(inputs_side=4, outputs=1, samples=12, neuron="current_opfree", pulse="0.5ns",
                                  t_read_s=1e-9, chunk_samples=0, feedback_overrides=(("input_stage", 1),))
    plain, _, _ = cl.build_circuit(ungated, inputs, np.zeros((1, cfg.n_inputs + 1)))
    assert f"vxf{dark[0]} xf{dark[0]} 0 dc 0" in plain.splitlines()


@slow
def test_gated_steering_cells_follow_their_twin_in_the_loop(shared_engine, cache_root):
    """4 x 4 MNIST inputs, 2 outputs, 20 samples of 1 ns read + 0.5 ns write in one transient: the loop with gated
    complementary steering cells follows its DC twin as closely as the input stage as designed does there (measured
    8.95 % overall against 9.43 %); the weights whose pixels stay dark, which the twin never moves, are left out of
    the per-weight NRMSE and counted."""
    timing = dict(inputs_side=4, outputs=2, samples=20, neuron="current_opfree", pulse="0.5ns", t_read_s=1e-9,
                  chunk_samples=0)
    steering = cl.run(cl.ClosedLoopConfig(**timing, feedback_overrides=STEERING), shared_engine, mnist=mnist_dir(),
                      cache=cache_root / "behavioural")
    designed = cl.run(cl.ClosedLoopConfig(**timing), shared_engine, mnist=mnist_dir(),
                      cache=cache_root / "behavioural")
    c = steering.comparison
    assert c["mean_abs_change"] > 0.02 and c["nrmse_overall"] <= designed.comparison["nrmse_overall"] * 1.05
    assert np.isfinite(c["nrmse_worst"]) and c["weights_unmoved"] >= 1
    assert c["unmoved_max_abs_error"] < 0.1 * c["mean_abs_change"]
    s = cl.summary(steering)
    assert s["network"]["feedback_overrides"] == {k: float(v) for k, v in STEERING}


def test_the_command_line_takes_set_feedback_for_the_fast_kind_only(tmp_path, capsys):
    out = tmp_path / "cl"
    assert main(["closed-loop", "--set-feedback", "input_stage=1", "--samples", "2", "--builtin",
                 "--out", str(out)]) == 2
    assert "give neuron current_opfree" in capsys.readouterr().err and not out.exists()
    assert main(["closed-loop", "--neuron", "current_opfree", "--set-feedback", "input_stage=2", "--samples", "2",
                 "--builtin", "--out", str(out)]) == 2
    assert "input_stage" in capsys.readouterr().err and not out.exists()
