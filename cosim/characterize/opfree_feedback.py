"""Characterization of ``opfree_feedback`` against the analytic SGD update (paper eqs 11-14).

One testbench run (circuits/templates/opfree_feedback_tb.cir.j2), the same grid as sgd_feedback's:
- DC: y swept over [-1, 1] (41 points, differential on yp/yn at tb_y_cm through tb_r_y_src),
  Y in {-1, +1} (two copies), x_k in {0, 0.5, 1, 0.25} for inputs k = 1..n_inputs (3 by default).
  Analytic: i_bias = i_write_per_dw_a eta_lambda_half (Y - y)(1 - y^2), i_k = i_bias x_k. Full scale
  FS = |i_write_per_dw_a| eta_lambda_half 32/27; errors in % of FS.
- tran: y step -0.5 -> +0.5 -> -0.5 at Y = +1, Y step -1 -> +1 -> -1 at y = 0 (tb_t_hold each):
  settling of the bias write (and the last input's) to 1 % and 10 % of FS of its final value.
Before it, two operating points (y = 0, Y = 0, x = 0) give the offset trims that null the writes
(:func:`solve_offset_trims`), and the DC slopes give the transconductors' gains
(:func:`stage_gains`): what the block's K_WRITE_* and I_TRIM_* defaults were set from.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.feedback_contract import T_STEP_S
from cosim.characterize import Characterization
from cosim.characterize.feedback_writes import (metric_units, offset_circuit, plot_transfer,
                                              run_write_testbench, write_checks, write_metrics)

MAX_ERROR_PCT_FS = 5.0   # the same DC limit as sgd_feedback (issue 4)
MAX_SETTLING_S = 2.5e-9  # 1 % of FS within 2.5 ns (measured 1.69 ns); the 1 ns target of issue 19 is not met: reported
TARGET_SAMPLE_S = 1e-9   # issue 19: nanosecond samples
SETTLE_BAND = 0.01
TRIM_PROBE_A = 1e-6      # the trim current of the second operating point of solve_offset_trims
TRIM_PROBE_V = 1e-3      # its port trim for a steering cell


def solve_offset_trims(engine, overrides: Mapping[str, object] | None = None) -> tuple[float, float]:
    """(i_trim_bias, i_trim_x) that null the bias write and an input's write at y = 0, Y = 0, x = 0.
    The writes are linear in the trim currents (each divides between the transconductor's output
    resistance, r_sh and the path to R_write), so two operating points give both: without trims and
    with TRIM_PROBE_A in each."""
    from circuits.netlist import Op
    from circuits.registry import get_block

    block = get_block("opfree_feedback")
    base = {**(overrides or {}), "n_inputs": 1, "di_trim_x1": 0.0}

    def writes(trim: float) -> np.ndarray:
        v = block.resolve({**base, "i_trim_bias": trim, "i_trim_x": trim})
        op = engine.run(offset_circuit("opfree_feedback", v), [Op()])
        return np.array([float(op["i(vmb)"][0]), float(op["i(vm1)"][0])])

    at_zero = writes(0.0)
    slope = (writes(TRIM_PROBE_A) - at_zero) / TRIM_PROBE_A
    bias, x = -at_zero / slope
    return float(bias), float(x)


def solve_steering_trims(engine, overrides: Mapping[str, object] | None = None) -> dict[str, float]:
    """With steering cells (input_stage 1), the three shared offset trims, at y = 0 and Y = 0: i_trim_bias and
    i_trim_steer (a cell's output trim) null the bias write and a cell's write at x = 0, where a cell's dw-port
    trim has no effect (its two pairs carry the same standby); then v_trim_steer nulls the cell's write at x = 1.
    Each write is linear in its trim, so two operating points give each. Gated cells (standby_gate) are solved
    ungated: at x = 0 a gated cell's output is grounded, and the cell is the same devices up to its output switch."""
    from circuits.blocks.opfree_feedback import ungated
    from circuits.netlist import Op
    from circuits.registry import get_block

    block = get_block("opfree_feedback")
    trims = {"i_trim_bias": 0.0, "i_trim_steer": 0.0, "v_trim_steer": 0.0}
    base = {**ungated(dict(overrides or {})), "n_inputs": 1, "di_trim_steer1": 0.0, "v_trim_p1": 0.0}

    def writes(x1: float, **given) -> np.ndarray:
        v = block.resolve({**base, **trims, **given})
        op = engine.run(offset_circuit("opfree_feedback", v, (x1,)), [Op()])
        return np.array([float(op["i(vmb)"][0]), float(op["i(vm1)"][0])])

    at_zero = writes(0.0)
    slope = (writes(0.0, i_trim_bias=TRIM_PROBE_A, i_trim_steer=TRIM_PROBE_A) - at_zero) / TRIM_PROBE_A
    trims["i_trim_bias"], trims["i_trim_steer"] = (float(t) for t in -at_zero / slope)
    at_one = writes(1.0)[1]
    trims["v_trim_steer"] = float(-at_one * TRIM_PROBE_V / (writes(1.0, v_trim_steer=TRIM_PROBE_V)[1] - at_one))
    return trims


#: The shared offset trims the power-up offset calibration solves, per input stage (input_stage 0, 1).
SHARED_OFFSET_TRIMS = {0: ("i_trim_bias", "i_trim_x"), 1: ("i_trim_bias", "i_trim_steer", "v_trim_steer")}


def solve_shared_offset_trims(engine, overrides: Mapping[str, object] | None = None) -> dict[str, float]:
    """The block's shared offset trims solved on the nominal circuit wherever ``engine`` runs it (at its temperature
    and corner: :class:`cosim.engines.conditions.AtConditions`), as a chip's power-up offset calibration at its
    operating conditions does: :data:`SHARED_OFFSET_TRIMS` of its input stage (solve_offset_trims or
    solve_steering_trims). No gain is trimmed: the stage gains stay as given."""
    from circuits.registry import get_block

    if get_block("opfree_feedback").resolve(dict(overrides or {}))["input_stage"]:
        return solve_steering_trims(engine, overrides)
    return dict(zip(SHARED_OFFSET_TRIMS[0], solve_offset_trims(engine, overrides)))


#: The write stages' gains a gain calibration measures, per input stage, and the characterization's metric of each.
SHARED_GAINS = {0: ("k_write_bias", "k_write_x"), 1: ("k_write_bias", "k_steer")}
GAIN_METRICS = {"k_write_bias": "k_write_bias_measured_A", "k_write_x": "k_write_x_measured_A",
                "k_steer": "k_steer_measured"}
#: Measurements per gain calibration: each pass measures through the dividers the last one set (two agree to < 0.05 %).
GAIN_CAL_PASSES = 2
#: How far inside the divider's reach a clamped gain is set (its r_ser then a little above 0).
DIVIDER_MARGIN = 1e-3


def solve_shared_gains(engine, overrides: Mapping[str, object] | None = None) -> tuple[dict[str, float], list[str]]:
    """The write stages' gains measured wherever ``engine`` runs the block (at its temperature and corner), as a chip's
    gain calibration where it operates: :data:`SHARED_GAINS` of its input stage, from which the block sets its
    dividers' r_ser (a resistor bank) and the steering DACs' full scale. A transconductor gain too low for its divider
    (the write would need more than the divider passes at r_ser = 0) is set to the least it can make up, and named:
    its write then stays short by that much. Returns (gains, the names clamped)."""
    from circuits.blocks.opfree_feedback import divider
    from circuits.feedback_contract import write_per_unit_A
    from circuits.registry import get_block
    from cosim.characterize import characterize

    block = get_block("opfree_feedback")
    values = dict(overrides or {})
    names = SHARED_GAINS[int(block.resolve(values)["input_stage"])]
    for _ in range(GAIN_CAL_PASSES):
        clamped: list[str] = []  # the last pass's
        current = block.resolve(values)
        metrics = characterize("opfree_feedback", engine, values).metrics
        for name in names:
            k = float(metrics[GAIN_METRICS[name]])
            reach = divider(current, k) if name != "k_steer" else None
            if reach is not None and reach["r_ser"] < 0:
                k = write_per_unit_A(current) / (reach["max_fraction"] * (1 - DIVIDER_MARGIN))
                clamped.append(name)
            values[name] = k
    return {name: float(values[name]) for name in names}, clamped


def calibrate_at_conditions(engine, overrides: Mapping[str, object], gains: bool, offsets: bool) -> tuple[dict, dict]:
    """A chip's power-up calibration wherever ``engine`` runs the block: its write-stage gains first (``gains``:
    :func:`solve_shared_gains`), then its shared offset trims through the dividers they set (``offsets``:
    :func:`solve_shared_offset_trims`). Returns ``overrides`` with what was solved, and the record (gains, the gains
    clamped, offsets; None where not asked)."""
    values = dict(overrides)
    record: dict = {"gains": None, "gains_clamped": [], "offsets": None}
    if gains:
        record["gains"], record["gains_clamped"] = solve_shared_gains(engine, values)
        values.update(record["gains"])
    if offsets:
        record["offsets"] = solve_shared_offset_trims(engine, values)
        values.update(record["offsets"])
    return values, record


def stage_gains(v: Mapping[str, float], curves: Mapping) -> dict[str, float]:
    """Each transconductor's current per unit (Y - y)(1 - y^2) (x = 1 for an input), as the block's
    k_write_bias / k_write_x would have to be for the write scale to be exact: the DC slope of
    circuit against analytic times the k the divider was computed for. With steering cells, their k_steer
    (write per unit per ampere of tail) likewise."""
    def slope(names):
        a = np.concatenate([curves[n][0] for n in names])
        c = np.concatenate([curves[n][1] for n in names])
        A = np.vstack([a, np.ones_like(a)]).T
        return float(np.linalg.lstsq(A, c, rcond=None)[0][0])

    bias = [n for n in curves if n.startswith("bias")]
    inputs = [n for n in curves if n.startswith("w") and " x=0 " not in n]
    gains = {"k_write_bias_measured_A": slope(bias) * v["k_write_bias"]}
    if inputs and v["input_stage"]:
        gains["k_steer_measured"] = slope(inputs) * v["k_steer"]
    elif inputs:
        gains["k_write_x_measured_A"] = slope(inputs) * v["k_write_x"]
    return gains


def transfer_title(k_i: float, max_error_pct_fs: float, conditions, trims: str) -> str:
    """The transfer plot's title: the write scale, the largest error, and what it was run at (the engine's conditions,
    the block's trim wording)."""
    return (f"opfree_feedback, i_write_per_dw = {k_i:.4g} A: max error {max_error_pct_fs:.2f} % FS "
            f"({conditions.label()}; {trims})")


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    from circuits.blocks.opfree_feedback import ungated
    from circuits.registry import get_block
    from cosim.characterize.opfree_calibration import calibrate, trim_metric

    from circuits.conditions import NOMINAL

    overrides = dict(overrides or {})
    conditions = getattr(engine, "conditions", NOMINAL)  # the plot says what it was run at (AtConditions)
    block = get_block("opfree_feedback")
    v0 = block.resolve({**block.testbench_overrides, **overrides})
    nominal_solve, calibration = {}, {}
    if v0["tb_calibrate"]:
        # the chip's calibration on this very instance (under a sweep's mismatch, the same draws); the output
        # trims i_trim_* stay at their defaults, so no nominal solve is reported
        # a gated instance is calibrated with its cells held biased and connected (ungated: the same draws)
        trims, report = calibrate(engine, ungated(v0) if v0["standby_gate"] else v0, bits=int(v0["tb_trim_bits"]))
        overrides.update(trims)
        calibration = {"calibration_residual_max_pct_fs": report["residual_max_pct_fs"],
                       "calibration_decks": float(report["decks_run"]),
                       "calibration_trims_at_limit": float(len(report["at_range_limit"])),
                       **{trim_metric(name): value for name, value in trims.items()}}
    else:
        nominal_solve = (
            {f"offset_{name}_solved_{get_block('opfree_feedback').schema[name].unit}": value
             for name, value in solve_steering_trims(engine, overrides).items()} if v0["input_stage"] else
            dict(zip(("offset_trim_bias_solved_A", "offset_trim_x_solved_A"), solve_offset_trims(engine, overrides))))
    bench = run_write_testbench("opfree_feedback", overrides, engine)
    v, n, fs, y, dc, tr, curves = bench.values, bench.n, bench.fs, bench.y, bench.dc, bench.tr, bench.curves
    k_i = v["i_write_per_dw_a"]
    zero_x = [c for name, (a, c) in curves.items() if " x=0 " in name]
    write_x0 = max((float(np.max(np.abs(c))) for c in zero_x), default=0.0) / fs * 100
    t = np.asarray(tr["time"])
    settle = bench.settling(SETTLE_BAND)
    settle10 = bench.settling(0.1)
    metrics = {
        **write_metrics(v, curves, fs, settle, dc, y, n),
        "write_at_x0_pct_fs": write_x0,
        **stage_gains(v, curves),
        **nominal_solve,
        "offset_trim_bias_used_A": v["i_trim_bias"],
        **({"offset_v_trim_steer_used_V": v["v_trim_steer"], "offset_i_trim_steer_used_A": v["i_trim_steer"]}
           if v["input_stage"] else {"offset_trim_x_used_A": v["i_trim_x"]}),
        "settling_10pct_fs_s": max(settle10.values()),
        **calibration,
    }
    metrics["energy_per_1ns_sample_J"] = metrics["power_W"] * TARGET_SAMPLE_S
    worst_settle = metrics["settling_1pct_fs_s"]
    units = metric_units(metrics)
    checks = write_checks(metrics, MAX_ERROR_PCT_FS, MAX_SETTLING_S)

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(1, 3, size=(15.0, 4.5))
        ax, ax_e, ax_t = axes
        plot_transfer(ax, ax_e, curves, y, fs, MAX_ERROR_PCT_FS)
        ax.set_title(transfer_title(k_i, metrics["max_error_pct_fs"], conditions,
                                    block.trim_wording({k: v[k] for k in overrides})), fontsize=8)
        for tag, label in (("ty", "y step (Y = +1)"), ("tt", "Y step (y = 0)")):
            ax_t.plot(t * 1e9, np.asarray(tr[f"i(vm_b_{tag})"]) * 1e6, label=f"bias, {label}")
        ax_t.axvline((T_STEP_S + TARGET_SAMPLE_S) * 1e9, color="r", lw=0.8, ls=":")
        ax_t.set_xlabel("time (ns); dotted: 1 ns after the first step")
        ax_t.set_ylabel("i_write (uA)")
        ax_t.set_title(f"settling to 1 % FS: {worst_settle * 1e9:.2f} ns (ideal source, 50 kOhm, no parasitics "
                       "but tb_c_load)", fontsize=8)
        ax_t.legend(fontsize=7)
        return save_figure(fig, out_dir / "opfree_feedback_transfer.png", curves_csv=True)

    return Characterization(block="opfree_feedback", parameters=dict(v), metrics=metrics, units=units,
                            checks=checks, engine=bench.engine, plot=plot)
