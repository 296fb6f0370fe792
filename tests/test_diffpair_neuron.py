"""Characterization of the differential-pair tanh stage against paper eq. 9.

Tolerances: deviation from the fitted A tanh(lambda V/2) at most 3 % of the
swing; the default sizing's lambda_circuit within 10 % of the paper's 6.
"""

import json

import numpy as np
import pytest

from cosim.characterize import characterize
from cosim.characterize.diffpair_neuron import fit_tan_sigmoid, tan_sigmoid
from _cli import characterize_cli


def test_fit_recovers_known_curve():
    v = np.linspace(-1, 1, 201)
    a, lam, dev = fit_tan_sigmoid(v, tan_sigmoid(v, 0.3, 5.0))
    assert a == pytest.approx(0.3, rel=1e-6) and lam == pytest.approx(5.0, rel=1e-6) and dev < 1e-6


@pytest.mark.parametrize("a_true, lam_true, noise", [(0.25, 6.0, 1e-3), (-0.2, 12.0, 5e-3),
                                                     (0.1, 2.0, 1e-4), (0.25, 40.0, 1e-3)])
def test_fit_equals_scipy_curve_fit(a_true, lam_true, noise):
    """The numpy-only fit finds the least-squares optimum scipy's curve_fit finds (at least as low
    a residual; parameters within curve_fit's own stopping tolerance)."""
    from scipy.optimize import curve_fit

    v = np.linspace(-0.6, 0.6, 481)
    rng = np.random.default_rng(7)
    y = tan_sigmoid(v, a_true, lam_true) + noise * (rng.standard_normal(v.size) + 20 * v ** 3)
    a, lam, dev = fit_tan_sigmoid(v, y)
    (a_ref, lam_ref), _ = curve_fit(tan_sigmoid, v, y, p0=[np.sign(a_true) * 0.3, 3.0], maxfev=10000)
    if lam_ref < 0:
        a_ref, lam_ref = -a_ref, -lam_ref
    def ssr(a_, lam_):
        return float(np.sum((y - tan_sigmoid(v, a_, lam_)) ** 2))

    assert lam > 0
    assert ssr(a, lam) <= ssr(a_ref, lam_ref) * (1 + 1e-9)
    assert a == pytest.approx(a_ref, rel=1e-5) and lam == pytest.approx(lam_ref, rel=1e-5)
    assert dev == pytest.approx(np.max(np.abs(y - tan_sigmoid(v, a_ref, lam_ref))) / np.ptp(y) * 100, rel=1e-5)


def test_fit_of_a_flat_output_is_not_finite():
    v = np.linspace(-1, 1, 11)
    a, lam, dev = fit_tan_sigmoid(v, np.zeros_like(v))
    assert a == 0.0 and np.isnan(lam) and np.isnan(dev)


def test_default_sizing_meets_paper(engine):
    result = characterize("diffpair_neuron", engine)
    m = result.metrics
    assert m["max_deviation_pct"] <= 3.0
    assert abs(m["lambda_circuit"] - 6.0) / 6.0 <= 0.10
    assert 0.2 < m["A_V"] < 0.3  # I_tail R_load = 5 uA * 50 kohm = 0.25 V
    assert 5e-6 < m["supply_current_A"] < 15e-6  # tail 5 uA plus bias reference 5 uA
    assert result.ok and all(c.ok for c in result.checks)


def test_lambda_follows_the_attenuator(shared_engine):
    """lambda_circuit = k * gm/Id of the pair: without the attenuator (k ~ 1) lambda is 1/0.455 larger."""
    base = characterize("diffpair_neuron", shared_engine).metrics["lambda_circuit"]
    bare = characterize("diffpair_neuron", shared_engine,
                        {"r_att_series": "1", "r_att_shunt": "100meg", "v_sweep": "0.6"}).metrics
    assert base / bare["lambda_circuit"] == pytest.approx(45.5 / 100, rel=0.03)
    assert bare["max_deviation_pct"] <= 3.0


def test_characterize_cli_json_and_png(tmp_path, capsys):
    data = characterize_cli(capsys, tmp_path, "diffpair_neuron", keys=(
        "A_V", "lambda_circuit", "max_deviation_pct", "supply_current_A", "checks"))
    for check in data["checks"]:
        assert set(check) >= {"name", "value", "limit", "unit", "ok"}
    assert json.loads((tmp_path / "diffpair_neuron_characterization.json").read_text())["ok"] is True
