"""The numpy tan-sigmoid fit shared by the neuron characterizers (cosim.characterize.fitting)."""

import numpy as np
import pytest

from cosim.characterize.fitting import fit_tan_sigmoid, tan_sigmoid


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
