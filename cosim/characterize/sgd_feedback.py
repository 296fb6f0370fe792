"""Characterization of ``sgd_feedback`` against the analytic SGD update (paper eqs 11-14).

One testbench run (circuits/templates/sgd_feedback_tb.cir.j2):
- DC grid: y swept over [-1, 1] (41 points, differential on yp/yn at tb_y_cm through
  tb_r_y_src), Y in {-1, +1} (two DUT copies), x_k in {0, 0.5, 1, 0.25} for inputs
  k = 1..n_inputs (n_inputs = TB_INPUTS = 3 unless overridden: the block's testbench_overrides,
  so `dwcosim netlist sgd_feedback --testbench` renders this same deck). Analytic:
  dw = eta_lambda_half (Y - y)(1 - y^2), i_bias = i_write_per_dw_a dw, i_k = i_bias x_k.
  Full scale FS = the largest |analytic bias i_write| over the grid
  (|i_write_per_dw_a| eta_lambda_half 32/27); errors in % of FS.
- tran: y step -0.5 -> +0.5 -> -0.5 at Y = +1, and Y step -1 -> +1 -> -1 at y = 0; settling
  of the bias write current (and of the last input's) to within 1 % of FS of its final value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.feedback_contract import PEAK_PRODUCT, analytic_dw
from cosim.characterize import Characterization
from cosim.characterize.feedback_writes import (metric_units, offset_circuit, plot_transfer,
                                              run_write_testbench, write_checks, write_metrics)

MAX_ERROR_PCT_FS = 5.0  # issue 4: i_write within 5 % of full scale at DC over the (y, Y, x) grid
MAX_SETTLING_S = 5e-9   # the paper's 5 ns sample (Fig. 7(c)); the 0.5 ns budget is reported, not met
SETTLE_BAND = 0.01      # settling band: 1 % of full scale (the harness's settling margin uses the same)


def analytic(v: Mapping[str, float], y: np.ndarray, Y: float) -> np.ndarray:
    """dw_n0 = (eta lambda/2)(Y - y)(1 - y^2)."""
    return analytic_dw(v["eta_lambda_half"], y, Y)


def solve_offset_trims(engine, overrides: Mapping[str, object] | None = None) -> tuple[float, float, float]:
    """(v_trim_ys, v_trim_dw, v_trim_x) that zero ys, dw and an input stage's drive at y = 0,
    Y = 0, x = 0: three operating points in chain order (each with the earlier trims applied)."""
    from circuits.netlist import Op
    from circuits.registry import get_block

    block = get_block("sgd_feedback")
    base = {**(overrides or {}), "n_inputs": 1, "v_trim_ys": 0.0, "v_trim_dw": 0.0, "v_trim_x": 0.0}

    def op(**trims):
        return engine.run(offset_circuit("sgd_feedback", block.resolve({**base, **trims})), [Op()])

    trim_ys = -float(op()["v(xfb.ys)"][0])
    trim_dw = -float(op(v_trim_ys=trim_ys)["v(dw)"][0])
    trim_x = -float(op(v_trim_ys=trim_ys, v_trim_dw=trim_dw)["v(xfb.wdrv_1)"][0])
    return trim_ys, trim_dw, trim_x


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    overrides = dict(overrides or {})  # the testbench's n_inputs default: circuits' testbench_overrides
    solved_ys, solved_dw, solved_x = solve_offset_trims(engine, overrides)
    if float(overrides.get("auto_trim", 0)) >= 0.5:
        overrides = {**overrides, "v_trim_ys": solved_ys, "v_trim_dw": solved_dw, "v_trim_x": solved_x}
    bench = run_write_testbench("sgd_feedback", overrides, engine)
    v, n, fs, y, dc, tr, curves = bench.values, bench.n, bench.fs, bench.y, bench.dc, bench.tr, bench.curves
    k_i = v["i_write_per_dw_a"]
    dw_fs = v["eta_lambda_half"] * PEAK_PRODUCT

    dw_err = 0.0
    for tag, Y in (("0", -1.0), ("1", 1.0)):
        dw_c = np.asarray(dc[f"v(dw_{tag})"]) / v["dw_scale_v"]
        dw_err = max(dw_err, float(np.max(np.abs(dw_c - analytic(v, y, Y)))))

    t = np.asarray(tr["time"])
    settle = bench.settling(SETTLE_BAND)

    metrics = {
        **write_metrics(v, curves, fs, settle, dc, y, n),
        "dw_max_error_pct_fs": dw_err / dw_fs * 100,
        "dw_offset_at_y_minus1_Y_minus1": float(dc["v(dw_0)"][0] / v["dw_scale_v"]),
        "offset_trim_ys_solved_V": solved_ys,
        "offset_trim_dw_solved_V": solved_dw,
        "offset_trim_x_solved_V": solved_x,
        "offset_trim_ys_used_V": v["v_trim_ys"],
        "offset_trim_dw_used_V": v["v_trim_dw"],
        "offset_trim_x_used_V": v["v_trim_x"],
    }
    units = metric_units(metrics)
    checks = write_checks(metrics, MAX_ERROR_PCT_FS, MAX_SETTLING_S)
    model = "opamp_macro" if v["opamp_macro"] >= 0.5 else "opamp"

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(2, 2, size=(11.0, 7.5))
        (ax, ax_e), (ax_t, ax_t2) = axes
        plot_transfer(ax, ax_e, curves, y, fs, MAX_ERROR_PCT_FS)
        ax.set_title(f"sgd_feedback ({model}), i_write_per_dw = {k_i:.4g} A: "
                     f"max error {metrics['max_error_pct_fs']:.2f} % FS", fontsize=9)
        for tag, axis, title in (("ty", ax_t, "y step -0.5 -> +0.5 -> -0.5 (Y = +1)"),
                                 ("tt", ax_t2, "Y step -1 -> +1 -> -1 (y = 0)")):
            axis.plot(t * 1e9, np.asarray(tr[f"i(vm_b_{tag})"]) * 1e6, label="bias i_write")
            if n:
                axis.plot(t * 1e9, np.asarray(tr[f"i(vm_w{n}_{tag})"]) * 1e6, label=f"w{n} i_write")
            axis.set_xlabel("time (ns)")
            axis.set_ylabel("i_write (uA)")
            axis.set_title(title, fontsize=9)
            axis.legend(fontsize=7)
        return save_figure(fig, out_dir / "sgd_feedback_transfer.png", curves_csv=True)

    return Characterization(block="sgd_feedback", parameters=dict(v), metrics=metrics, units=units,
                            checks=checks, engine=bench.engine, plot=plot)
