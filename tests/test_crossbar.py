"""Crossbar read path: eq. 7 without wire resistance (0.1 %), a nodal solve with it, 785 x 10.

Tolerances: 0.1 % for eq. 7 (the brief; measured ~1e-8, rendering keeps 10 digits);
1e-6 relative against an independent numpy nodal solve with wire resistance (the
circuit is linear, ngspice solves it exactly up to rounding).
"""

from __future__ import annotations

import numpy as np
import pytest

from circuits.render import render
from circuits.blocks.crossbar import pattern
from cosim.devices.crossbar_array import render_crossbar_circuit, simulate
from circuits.device import PAPER
from circuits.errors import InputError
from circuits.hardware import HardwareModel


def nodal_solve(W, x, w_max, r):
    """I_read of the crossbar with wire resistance r per cell, by dense nodal analysis."""
    N, R = W.shape
    C = HardwareModel(w_max).conductance_S(W)
    V = PAPER.V_source_V * np.concatenate([[1.0], x])
    idx = {}
    for m in range(R):
        for n in range(N):
            for kind in ("p", "q", "c"):
                idx[(kind, m, n)] = len(idx)
    G = np.zeros((len(idx), len(idx)))
    b = np.zeros(len(idx))

    def conductance(a, bnode, g):  # a: index or ("fixed", volts)
        for u, w in ((a, bnode), (bnode, a)):
            if isinstance(u, tuple):
                continue
            G[u, u] += g
            if isinstance(w, tuple):
                b[u] += g * w[1]
            else:
                G[u, w] -= g

    for m in range(R):
        for n in range(N):
            p, q, c = idx[("p", m, n)], idx[("q", m, n)], idx[("c", m, n)]
            conductance(("fixed", V[m]) if n == 0 else idx[("p", m, n - 1)], p, 1 / r)
            conductance(("fixed", -V[m]) if n == 0 else idx[("q", m, n - 1)], q, 1 / r)
            conductance(p, c, C[n, m])
            conductance(q, c, PAPER.C_parallel_S)
            conductance(c, ("fixed", 0.0) if m == R - 1 else idx[("c", m + 1, n)], 1 / r)
    v = np.linalg.solve(G, b)
    return np.array([v[idx[("c", R - 1, n)]] / r for n in range(N)])


def test_small_block_matches_eq7(default_characterization):
    result = default_characterization("crossbar")
    assert result.metrics["max_error_pct"] < 0.1
    assert result.ok
    # wire resistance only ever adds error, more with more resistance
    errs = [result.metrics[k] for k in sorted(
        (k for k in result.metrics if k.startswith("wire_error")),
        key=lambda k: float(k.split("_at_")[1].split("_ohm")[0].replace("p", ".")))]
    assert errs == sorted(errs) and errs[-1] > 1.0


@pytest.mark.parametrize("r_wire", [0.01, 1.0])
def test_wire_resistance_against_nodal_solve(shared_engine, r_wire):
    W, x = pattern(3, 5, 2.0)
    out = simulate(shared_engine, W, x, 2.0, r_wire)
    np.testing.assert_allclose(out["I_spice_A"], nodal_solve(W, x, 2.0, r_wire), rtol=1e-6)


def test_full_785_by_10_matches_eq7(shared_engine):
    rng = np.random.default_rng(0)
    w_max = 21.5415
    W = rng.uniform(-w_max, w_max, (10, 785))
    x = rng.random(784)
    out = simulate(shared_engine, W, x, w_max, 0.0)
    assert out["n_elements"] >= 2 * 7850  # every synapse and its parallel conductance
    assert np.max(out["rel_error"]) < 1e-3  # eq. 7 within 0.1 % on every output
    assert out["render_s"] < 5 and out["run_s"] < 30  # measured 0.05 s and 0.3 s


def test_weights_are_checked():
    W, x = pattern(2, 3, 1.0)
    with pytest.raises(InputError, match="w_max"):
        render_crossbar_circuit(W * 2, x, 1.0)
    with pytest.raises(InputError, match="x must"):
        render_crossbar_circuit(W, x[:2], 1.0)
    with pytest.raises(InputError, match="finite"):
        render_crossbar_circuit(np.where(W > 0, np.nan, W), x, 1.0)


def test_block_sizes():
    text = render("crossbar", {"n_inputs": 784, "n_outputs": 10}, kind="block").circuit
    assert text.count("\nrs") == 7850 and text.count("\nrq") == 7850
    with pytest.raises(Exception, match="integer"):
        render("crossbar", {"n_inputs": 2.5})
