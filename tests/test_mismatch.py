"""Monte-Carlo mismatch: Pelgrom sigmas, reproducible draws, subcircuit copies, ngspice effect."""

import math

import numpy as np
import pytest

from circuits.netlist import Op
from circuits.errors import ParameterError
from circuits.render import model_include, render
from circuits.mismatch import MismatchModel, apply_mismatch, draw_device, one_instance_directive

TWO_INSTANCES = """* two instances of one subcircuit
.include {models}
.subckt pair a b s
m1 a a s s ptm65n w=1u l=100n
m2 b a s s ptm65p w=2u l=100n m=2
.ends pair
.subckt outer a b s
x1 a b s pair
.ends outer
x1 n1 n2 0 pair
x2 n3 n4 0 outer
m9 n5 n5 0 0 ptm65n w=500n
+ l=200n
"""


def test_every_mosfet_gets_delvto_and_mulu0_and_draws_are_reproducible():
    circuit = render("diffpair_neuron", {"v_step": "20m"}).circuit
    a = apply_mismatch(circuit, MismatchModel(), seed=3)
    b = apply_mismatch(circuit, MismatchModel(), seed=3)
    c = apply_mismatch(circuit, MismatchModel(), seed=4)
    assert a.text == b.text and a.text != c.text
    assert [d.device for d in a.draws] == ["xdut.m_in1", "xdut.m_in2", "xdut.m_tail", "xdut.m_bias"]
    mos = [line for line in a.text.splitlines() if line.startswith("m_") and "delvto=" in line]
    assert len(mos) == 4 and all("mulu0=" in line for line in mos)
    assert "xdut inp 0 outp outn vdd vss diffpair_neuron__mc_xdut" in a.text


def test_each_subcircuit_instance_mismatches_independently():
    text = TWO_INSTANCES.format(models=model_include())
    out = apply_mismatch(text, MismatchModel(), seed=1)
    devices = {d.device: d for d in out.draws}
    assert set(devices) == {"x1.m1", "x1.m2", "x2.x1.m1", "x2.x1.m2", "m9"}
    assert devices["x1.m1"].delvto != devices["x2.x1.m1"].delvto
    assert devices["x1.m2"].kind == "p" and devices["x1.m2"].mult == 2
    assert devices["m9"].l == pytest.approx(200e-9)  # continuation line joined
    assert ".subckt pair__mc_x1 a b s" in out.text and ".subckt pair__mc_x2_x1 a b s" in out.text
    assert "x1 a b s pair__mc_x2_x1" in out.text


def test_copies_named_one_instance_share_the_first_ones_draws():
    """A testbench whose copies stand for one instance (the calibrated opfree_feedback's) gives them the first
    copy's draws, each in its own subcircuit copy; instances not named keep their own; draws listed once."""
    text = TWO_INSTANCES.format(models=model_include()).replace("x2 n3 n4 0 outer", "x2 n3 n4 0 outer\nx3 n6 n7 0 pair")
    shared = apply_mismatch(one_instance_directive(["x1", "x3"]) + "\n" + text, MismatchModel(), seed=1)
    alone = apply_mismatch(text, MismatchModel(), seed=1)
    delvto = {line.split()[0] + "@" + name: line.split("delvto=")[1].split()[0]
              for name, body in _subckt_bodies(shared.text).items() for line in body if "delvto=" in line}
    assert delvto["m1@pair__mc_x1"] == delvto["m1@pair__mc_x3"] and delvto["m2@pair__mc_x1"] == delvto["m2@pair__mc_x3"]
    assert delvto["m1@pair__mc_x1"] != delvto["m1@pair__mc_x2_x1"]
    assert [d.device for d in shared.draws] == ["x1.m1", "x1.m2", "x2.x1.m1", "x2.x1.m2", "m9"]
    assert {d.device: d for d in alone.draws}["x1.m1"] == {d.device: d for d in shared.draws}["x1.m1"]
    assert "x3.m1" in {d.device for d in apply_mismatch(text, MismatchModel(), seed=1).draws}
    with pytest.raises(ParameterError, match="X instance names"):
        one_instance_directive(["m1"])


def _subckt_bodies(text: str) -> dict[str, list[str]]:
    bodies, name = {}, None
    for line in text.splitlines():
        if line.lower().startswith(".subckt"):
            name = line.split()[1]
            bodies[name] = []
        elif line.lower().startswith(".ends"):
            name = None
        elif name:
            bodies[name].append(line)
    return bodies


def test_draw_depends_only_on_seed_and_device_name():
    m = MismatchModel()
    assert draw_device(m, 5, "xdut.m1", "n", 1e-6, 1e-7) == draw_device(m, 5, "xdut.m1", "n", 1e-6, 1e-7)
    assert draw_device(m, 5, "xdut.m1", "n", 1e-6, 1e-7) != draw_device(m, 5, "xdut.m2", "n", 1e-6, 1e-7)


def test_pelgrom_pair_difference_sigma():
    """sigma(VT1 - VT2) = A_VT / sqrt(WL), sigma(dbeta/beta) = A_beta / sqrt(WL) for a pair."""
    model = MismatchModel(avt_n=3.5, abeta_n=1.0)
    w, l = 0.5e-6, 0.2e-6  # WL = 0.1 um^2
    n = 4000
    d1 = [draw_device(model, s, "m1", "n", w, l) for s in range(n)]
    d2 = [draw_device(model, s, "m2", "n", w, l) for s in range(n)]
    dvt = np.array([a.delvto - b.delvto for a, b in zip(d1, d2)])
    dbeta = np.array([a.mulu0 - b.mulu0 for a, b in zip(d1, d2)])
    expected_vt = 3.5e-3 / math.sqrt(0.1)  # 11.07 mV
    assert dvt.std() == pytest.approx(expected_vt, rel=0.05)
    assert abs(dvt.mean()) < 4 * expected_vt / math.sqrt(n)
    assert dbeta.std() == pytest.approx(1e-2 / math.sqrt(0.1), rel=0.05)
    # four times the area halves sigma
    big = np.array([draw_device(model, s, "m1", "n", 2 * w, 2 * l).delvto for s in range(n)])
    assert big.std() == pytest.approx(np.array([d.delvto for d in d1]).std() / 2, rel=0.08)


def test_zero_coefficients_change_nothing_numerically():
    out = apply_mismatch(render("diffpair_neuron").circuit, MismatchModel(0, 0, 0, 0), seed=1)
    assert all(d.delvto == 0 and d.mulu0 == 1 for d in out.draws)


@pytest.mark.parametrize("line, message", [
    ("m1 d g 0 0 ptm65n w={wn} l=100n", "must be plain numbers"),
    ("m1 d g 0 0 ptm65n l=100n", "has no w="),
    ("m1 d g 0 0 nosuch w=1u l=100n", "not a known NMOS/PMOS model"),
    ("m1 d g 0 0 ptm65n w=1u l=100n delvto=0.1", "already sets delvto"),
])
def test_unusable_mosfet_lines_are_refused(line, message):
    with pytest.raises(ParameterError, match=message):
        apply_mismatch(f"* t\n{line}\n", MismatchModel(), seed=1)


def test_ngspice_applies_delvto_and_mulu0_inside_subckt(shared_engine):
    """delvto = d acts like a gate shift of -d (to mobility-degradation terms); mulu0 scales I_D."""
    circuit = f"""* delvto / mulu0 check
.include {model_include()}
.subckt dev d g s
m1 d g s s ptm65n w=1u l=200n delvto=50m
.ends dev
.subckt devu d g s
m1 d g s s ptm65n w=1u l=200n mulu0=1.1
.ends devu
vg g 0 dc 0.7
vg2 g2 0 dc 0.65
va a 0 dc 0.05
vb b 0 dc 0.05
vc c 0 dc 0.05
vn n 0 dc 0.05
x1 a g 0 dev
mb b g2 0 0 ptm65n w=1u l=200n
x3 c g 0 devu
mn n g 0 0 ptm65n w=1u l=200n
"""
    v = shared_engine.run(circuit, [Op()]).vectors
    i_shift, i_gate, i_mu, i_nom = (-float(v[f"i(v{k})"][0]) for k in "abcn")
    assert i_shift < 0.8 * i_nom  # 50 mV more threshold: clearly less current
    assert i_shift == pytest.approx(i_gate, rel=0.08)  # like 50 mV less gate drive
    assert 1.03 < i_mu / i_nom < 1.1  # 10 % more mobility: up to 10 % more current


def test_mismatch_gives_diffpair_an_offset(shared_engine):
    """Nominal offset is ~0; with mismatch it is random, of the size Pelgrom predicts."""
    from cosim.characterize import characterize
    from cosim.sweep.worker import PointEngine

    values = {"v_step": "20m", "w_in": "240n", "l_in": "160n"}
    nominal = characterize("diffpair_neuron", shared_engine, values).metrics["output_offset_V"]
    assert abs(nominal) < 1e-4
    offsets = []
    for seed in range(12):
        eng = PointEngine(shared_engine, {"model": MismatchModel().as_dict(), "seed": seed}, 60)
        offsets.append(characterize("diffpair_neuron", eng, values).metrics["output_offset_V"])
        assert eng.runs == 1 and len(eng.draws) == 4
    offsets = np.array(offsets)
    assert len(set(np.round(offsets, 9))) == 12
    # input-pair sigma(dVT) = 3.5 mV*um / sqrt(0.0384 um^2) = 17.9 mV at the pair, times the
    # small-signal gain at the input (A lambda k / 2 ~ 0.25*... ): just check the order of magnitude
    assert 1e-3 < offsets.std() < 0.2
