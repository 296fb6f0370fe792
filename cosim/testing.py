"""Testing helpers for circuit-vs-analytic checks (a pytest plugin, ``-p cosim.testing``
or automatic once dwcosim is installed).

Fixtures: ``dwcosim_engine`` (a session-wide shared-library engine) and
``dwcosim_batch_engine``. Helper: :func:`assert_waveform_close`.

    from cosim.testing import assert_waveform_close

    def test_my_block(dwcosim_engine):
        result = dwcosim_engine.run(circuit, [Tran(...)])
        assert_waveform_close(sampled, analytic, nrmse=0.05, max_abs=2e-6, label="i_write")
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.cosimulation.waveform import compare


def assert_waveform_close(circuit, analytic, *, nrmse: float | None = None, max_abs: float | None = None,
                          min_pearson_r: float | None = None, label: str = "waveform", unit: str = "",
                          n_worst: int = 5) -> None:
    """Assert that circuit samples match analytic samples within the given bounds.

    ``nrmse``: RMS error over the analytic range; ``max_abs``: largest absolute error;
    ``min_pearson_r``: smallest allowed correlation. The failure message lists the
    metrics and the ``n_worst`` samples (index, circuit, analytic, error).
    """
    if nrmse is None and max_abs is None and min_pearson_r is None:
        raise ValueError("give at least one of nrmse, max_abs, min_pearson_r")
    result = compare(circuit, analytic, n_worst=n_worst)
    failures = []
    if nrmse is not None and not result.nrmse <= nrmse:
        failures.append(f"NRMSE {result.nrmse:.4g} > {nrmse:.4g}")
    if max_abs is not None and not result.max_abs_error <= max_abs:
        failures.append(f"max |error| {result.max_abs_error:.4g} {unit} > {max_abs:.4g} {unit}")
    if min_pearson_r is not None and not result.pearson_r >= min_pearson_r:
        failures.append(f"Pearson r {result.pearson_r:.5f} < {min_pearson_r:.5f}")
    if failures:
        rows = "\n".join(f"    sample {k:5d}: circuit {c:+.5g}  analytic {a:+.5g}  error {c - a:+.4g} {unit}"
                         for k, c, a in result.worst)
        raise AssertionError(
            f"{label}: " + "; ".join(failures) +
            f"\n  (NRMSE {result.nrmse:.4g}, max |error| {result.max_abs_error:.4g} {unit}, "
            f"r {result.pearson_r:.5f}, {len(np.asarray(analytic))} samples)\n  worst samples:\n{rows}"
        )


@pytest.fixture(scope="session")
def dwcosim_engine():
    """A shared-library ngspice engine (one worker process) for the whole session."""
    from cosim.engines import SharedEngine

    with SharedEngine() as engine:
        yield engine


@pytest.fixture(scope="session")
def dwcosim_batch_engine():
    """An ``ngspice -b`` engine."""
    from cosim.engines import BatchEngine

    with BatchEngine() as engine:
        yield engine
