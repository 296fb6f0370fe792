"""Calibration of one ``opfree_feedback`` instance: the per-instance trims a chip sets, found in SPICE.

Why: under 1 x Pelgrom the op-amp-free feedback's port offsets are of the order of its signals (dw is 5.5 mV
at full scale; a write pair's sigma(VT) is about 10 mV), and an offset at one port of a Gilbert cell
multiplies the other port's signal. Output-offset trims alone leave 156 % FS (median; docs/blocks/
opfree_feedback.md). So each instance gets a trim per error term that multiplies a signal, 6 + 4 K in all:

- ``v_trim_e``, ``v_trim_o``: the dw cell's (Y - y) and (1 - y^2) port offsets; ``v_trim_quad_dw``: the offset
  between its two upper pairs (it makes the write lopsided in Y - y);
- ``v_trim_sq``: the squarer's x-port offset (the linear term of its y^2, which makes 1 - y^2 lopsided);
- ``v_trim_wb``, ``g_trim_bias``: the bias transconductor's input offset, and the bias write's gain (its
  divider);
- per input k: ``v_trim_w{k}`` (its transconductor's input offset), ``v_trim_p{k}`` (the cell's dw-port
  offset, which multiplies x_k), ``v_trim_q{k}`` (its x-port offset, which multiplies dw), ``g_trim_x{k}``.

The calibration drives the instance through :data:`STATES` (y, Y, x), where the analytic write is zero or a
reference current, all in one DC sweep of a state index (B-sources ``pwl`` of the swept source), and fits the
trims so that the sensed writes equal their targets: Gauss-Newton by least squares (more writes than trims),
a finite-difference Jacobian (one deck per trim), damped chord steps. A solve left above RESTART_PCT_FS is
tried again from a start where the output-side offsets are nulled one by one (:func:`null_offsets`).

The instance is named ``xd0``, like the testbench's first copy, so that it has the same mismatch draws
(circuits.mismatch keys them by instance path; the calibrated testbench makes all its copies share xd0's).

Idealisations (named in docs/blocks/opfree_feedback.md beside the yield): every trim is an ideal source at its
value (a DAC's output resistance, noise and bit mismatch are not simulated; ``tb_trim_bits`` rounds to its LSB
after the solve); the sensing is ideal (a chip compares the write against zero or a reference current with a
comparator of its own offset); the calibration runs at the same temperature and supplies as the measurement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from circuits.errors import InputError
from circuits.feedback_contract import write_full_scale_A
from cosim.characterize.measures import sampled_root

#: The instance under calibration: the testbench's copy ``xd0`` (same mismatch draws).
CAL_INSTANCE = "d0"
#: Finite-difference probe of each kind of trim (V, A, relative).
PROBES = {"V": 2e-3, "A": 0.2e-6, "1": 0.02}
#: Gauss-Newton stops when every residual is within this fraction of the write full scale, when a fresh
#: Jacobian's steps lower the residual's norm by less than STALL, or after MAX_JACOBIANS Jacobians.
TOLERANCE_FS = 1e-3
#: A first solve that ends with a residual above this (% of full scale) is tried again from a second start.
RESTART_PCT_FS = 5.0
STALL = 0.02
MAX_CHORD_STEPS = 8
MAX_JACOBIANS = 5
#: Step fractions tried in turn until the residual's norm falls.
DAMPING = (1.0, 0.5, 0.25, 0.125, 0.0625)
#: A chord step must at least halve the residual's norm, or the next step takes a fresh Jacobian.
CHORD_RATE = 0.5
#: An ngspice DC sweep needs at least a step: the state index runs 0, 1, ..., S - 1.
STATE_SOURCE = "vst"


@dataclass(frozen=True)
class CalState:
    """One calibration condition: y, Y, every x, and the writes sensed there (``bias`` and/or ``inputs``)."""

    name: str
    y: float
    Y: float
    x: float
    sensed: tuple[str, ...]


STATES = (
    CalState("zero", 0.0, 0.0, 0.0, ("bias", "inputs")),         # E = 0: output offsets
    CalState("zero_x1", 0.0, 0.0, 1.0, ("inputs",)),             # E = 0 at x = 1: each cell's dw-port offset
    CalState("tracking", 0.5, 0.5, 0.0, ("bias",)),              # E = 0 at another 1 - y^2: the (Y - y) offset
    CalState("saturated_plus", 1.0, 0.0, 0.0, ("bias",)),        # 1 - y^2 = 0 at y = +1: the "1"
    CalState("saturated_minus", -1.0, 0.0, 0.0, ("bias",)),      # ... and at y = -1: the squarer's linear term
    CalState("full_x0", 0.0, 1.0, 0.0, ("inputs",)),             # x = 0 with dw large: each cell's x-port offset
    CalState("gain", 0.0, 1.0, 1.0, ("bias", "inputs")),         # the reference write: each stage's gain
    CalState("gain_minus", 0.0, -1.0, 1.0, ("bias", "inputs")),  # ... of the other sign
    CalState("half_plus", -0.5, 1.0, 1.0, ("bias", "inputs")),   # on the way to saturation, both signs
    CalState("half_minus", 0.5, -1.0, 1.0, ("bias", "inputs")),
    CalState("half_plus_small", 0.5, 1.0, 1.0, ("bias", "inputs")),     # where (Y - y) is small, both signs
    CalState("half_minus_small", -0.5, -1.0, 1.0, ("bias", "inputs")),
    CalState("near_plus", -0.8, 1.0, 1.0, ("bias", "inputs")),          # near saturation, both signs
    CalState("near_minus", 0.8, -1.0, 1.0, ("bias", "inputs")),
)


#: Each input's trims, by input stage (opfree_feedback input_stage): the Gilbert cell and transconductor's four;
#: a steering cell's output offset (its mirror's error on the standby), dw-port offset, gain (its tail DAC's full
#: scale) and its cancelling pair's standby (the two pairs' mismatch writes at x = 0): its x is exact.
INPUT_TRIMS = {0: ("v_trim_w", "v_trim_p", "v_trim_q", "g_trim_x"), 1: ("di_trim_steer", "v_trim_p", "g_trim_x", "g_trim_sb")}


def trim_names(n_inputs: int, input_stage: int = 0) -> tuple[str, ...]:
    """The trims solved for an instance with ``n_inputs`` input stages (6 + 4 n_inputs; 6 + 4 n_inputs with
    steering cells)."""
    per_input = tuple(f"{t}{k}" for k in range(1, n_inputs + 1) for t in INPUT_TRIMS[int(input_stage)])
    return ("v_trim_e", "v_trim_o", "v_trim_quad_dw", "v_trim_sq", "v_trim_wb", "g_trim_bias") + per_input


def trim_metric(name: str) -> str:
    """The characterization's metric for trim ``name``: ``trim_<name>`` with its unit as the suffix (V, A)."""
    from circuits.registry import get_block

    unit = get_block("opfree_feedback").schema[name].unit
    return f"trim_{name}" + ("" if unit == "1" else f"_{unit}")


def calibration_circuit(v: Mapping[str, float], state: int = 0) -> str:
    """The feedback alone (instance ``xd0``), its sources stepping through :data:`STATES` as the DC sweep of
    ``vst`` goes 0, 1, ... (or held at ``state`` while another source is swept): the bias write metered by
    ``vmb``, input k's by ``vm<k>`` (each into 100 Ohm)."""
    from circuits.params import spice_number as sn
    from circuits.registry import get_block
    from circuits.render import instance_card, model_include, render_subckt

    block = get_block("opfree_feedback")
    n = int(v["n_inputs"])

    def pwl(level) -> str:
        pts = ", ".join(f"{i}, {sn(level(s))}" for i, s in enumerate(STATES))
        return f"pwl(v(st), {pts})"

    cm, ys = v["tb_y_cm"], v["y_scale_v"]
    lines = ["* opfree_feedback calibration: one instance through the calibration states",
             f".include {model_include()}", render_subckt(block, v, "fb")]
    lines += [f"v{p.name} {p.name} 0 dc {sn(v[p.bias_param])}" for p in block.port_list(v) if p.kind == "supply"]
    lines += [f"{STATE_SOURCE} st 0 dc {int(state)}",
              f"byp yp 0 v={pwl(lambda s: cm + 0.5 * ys * s.y)}",
              f"byn yn 0 v={pwl(lambda s: cm - 0.5 * ys * s.y)}",
              f"bytgt ytgt 0 v={pwl(lambda s: v['ytgt_scale_v'] * s.Y)}",
              "vmb wbias wbh 0", "rwb wbh 0 100"]
    for k in range(1, n + 1):
        lines += [f"bx{k} x{k} 0 v={pwl(lambda s: v['x_scale_v'] * s.x)}", f"vm{k} w{k} w{k}h 0", f"rw{k} w{k}h 0 100"]
    lines.append(instance_card(CAL_INSTANCE, block, v, "fb", {}))
    return "\n".join(lines) + "\n"


def targets(v: Mapping[str, float]) -> np.ndarray:
    """The analytic writes (A) at every state: rows states, columns bias then inputs 1..n."""
    n = int(v["n_inputs"])
    k = v["i_write_per_dw_a"] * v["eta_lambda_half"]
    bias = np.array([k * (s.Y - s.y) * (1 - s.y ** 2) for s in STATES])
    return np.column_stack([bias] + [bias * np.array([s.x for s in STATES])] * n)


def sensed_mask(n_inputs: int) -> np.ndarray:
    """Which (state, write) entries the calibration senses: the bias write at 4 zero-write states and each input
    at 3, and every write at the 8 reference states; more entries than trims (a least-squares fit)."""
    mask = np.zeros((len(STATES), n_inputs + 1), dtype=bool)
    for i, s in enumerate(STATES):
        mask[i, 0] = "bias" in s.sensed
        mask[i, 1:] = "inputs" in s.sensed
    return mask


def measure_writes(engine, v: Mapping[str, float]) -> np.ndarray:
    """The instance's writes (A) at every state, shaped like :func:`targets`."""
    from circuits.netlist import DC

    n = int(v["n_inputs"])
    meters = ("i(vmb)",) + tuple(f"i(vm{k})" for k in range(1, n + 1))
    result = engine.run(calibration_circuit(v), [DC(STATE_SOURCE, 0, len(STATES) - 1, 1, printable=meters)])
    dc = result.plot("dc").vectors
    return np.column_stack([np.asarray(dc[m], dtype=float)[: len(STATES)] for m in meters])


#: The output-side offset trims and their sources in the template (nulled one by one before the joint solve).
NULL_SOURCES = {"v_trim_wb": "v_tw_b", **{f"v_trim_{t}{k}": source
                                          for k in range(1, 5)
                                          for t, source in (("w", f"v_tw_x{k}"), ("p", f"v_tp{k}"), ("q", f"v_tq{k}"))},
                **{f"di_trim_steer{k}": f"i_otsx{k}" for k in range(1, 5)}}
NULL_POINTS = 241


def null_sequence(n_inputs: int, input_stage: int = 0) -> tuple[tuple[str, str, int], ...]:
    """(trim, state, write column) in the order a chip's SAR would null them: the bias transconductor's
    input offset at E = 0; per input, its transconductor at x = 0, its cell's dw port at x = 1, the
    transconductor again, then the cell's x port at x = 0 with dw at full scale (a steering cell: its output
    at x = 0, then its dw port at x = 1)."""
    seq = [("v_trim_wb", "zero", 0)]
    if input_stage:
        return tuple(seq + [step for k in range(1, n_inputs + 1)
                            for step in ((f"di_trim_steer{k}", "zero", k), (f"v_trim_p{k}", "zero_x1", k))])
    for k in range(1, n_inputs + 1):
        seq += [(f"v_trim_w{k}", "zero", k), (f"v_trim_p{k}", "zero_x1", k), (f"v_trim_w{k}", "zero", k),
                (f"v_trim_q{k}", "full_x0", k)]
    return tuple(seq)


def null_offsets(engine, v: dict, schema) -> tuple[dict, int]:
    """The output-side offset trims of :func:`null_sequence`, each the zero of its write found by a DC sweep of
    its source over the trim's whole range (robust where a pair starts out saturated: no Jacobian needed).
    Returns (v with those trims set, decks run)."""
    from circuits.netlist import DC

    v = dict(v)
    names = [s.name for s in STATES]
    sequence = null_sequence(int(v["n_inputs"]), int(v["input_stage"]))
    for trim, state, column in sequence:
        p = schema[trim]
        meter = "i(vmb)" if column == 0 else f"i(vm{column})"
        step = (p.max - p.min) / (NULL_POINTS - 1)
        result = engine.run(calibration_circuit(v, names.index(state)),
                            [DC(f"{NULL_SOURCES[trim][0]}.x{CAL_INSTANCE}.{NULL_SOURCES[trim]}", p.min, p.max, step,
                                printable=(meter,))])
        dc = result.plot("dc").vectors
        f = np.asarray(dc[meter], dtype=float)
        # of several crossings (a pair saturating far out), the one nearest the trim's present value
        root = sampled_root(np.asarray(dc["sweep"], dtype=float)[: f.size], f, near=v[trim])[0]
        v[trim] = float(np.clip(root, p.min, p.max))
    return v, len(sequence)


def quantize(value: float, lo: float, hi: float, bits: int) -> float:
    """``value`` rounded to the nearest code of a ``bits``-bit DAC spanning [lo, hi] (clipped to it)."""
    lsb = (hi - lo) / (2 ** bits - 1)
    return float(lo + np.round((np.clip(value, lo, hi) - lo) / lsb) * lsb)


def _gauss_newton(residual, t: np.ndarray, lo, hi, probes, tolerance: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Damped Gauss-Newton with a finite-difference Jacobian and chord steps, from ``t`` within [lo, hi], until
    every residual is within ``tolerance``, the residual stalls, or MAX_JACOBIANS. Returns (t, residual, decks)."""
    r = residual(t)
    runs = 1
    for _ in range(MAX_JACOBIANS):
        if np.max(np.abs(r)) <= tolerance:
            break
        jac = np.empty((r.size, t.size))
        for j in range(t.size):
            tp = t.copy()
            tp[j] += probes[j] if tp[j] + probes[j] <= hi[j] else -probes[j]
            jac[:, j] = (residual(tp) - r) / (tp[j] - t[j])
        runs += t.size
        norm_at_jacobian = np.linalg.norm(r)
        for _ in range(MAX_CHORD_STEPS):
            step = np.linalg.lstsq(jac, -r, rcond=None)[0]
            # damped: halve the step until the residual's norm falls (far from the solution the writes are
            # not linear in the trims: a pair leaves its linear range)
            norm, accepted = np.linalg.norm(r), False
            for alpha in DAMPING:
                t_new = np.clip(t + alpha * step, lo, hi)
                r_new = residual(t_new)
                runs += 1
                if np.linalg.norm(r_new) < norm:
                    accepted = True
                    break
            if not accepted:
                break
            t, r = t_new, r_new
            if np.max(np.abs(r)) <= tolerance or np.linalg.norm(r) > CHORD_RATE * norm:
                break  # converged, or the chord converges too slowly: a fresh Jacobian
        if np.linalg.norm(r) > (1 - STALL) * norm_at_jacobian:
            break  # a least-squares minimum (more writes than trims), or stuck
    return t, r, runs


def calibrate(engine, values: Mapping[str, float], bits: int = 0) -> tuple[dict[str, float], dict]:
    """Solve this instance's trims (``values``: the block's resolved parameters, its trims as the start).

    Returns (trims, report). ``bits`` > 0 rounds each trim to its DAC's LSB over the trim parameter's range
    after the solve (0: ideal, continuous trims). Raises InputError if the instance has fewer than one input."""
    from circuits.registry import get_block

    schema = get_block("opfree_feedback").schema
    v = dict(values)
    n = int(v["n_inputs"])
    if n < 1:
        raise InputError("the calibration needs at least one input stage (it solves the inputs' trims too)",
                         "n_inputs")
    names = trim_names(n, int(v["input_stage"]))
    lo = np.array([schema[t].min for t in names])
    hi = np.array([schema[t].max for t in names])
    probes = np.array([PROBES[schema[t].unit] for t in names])
    mask = sensed_mask(n)
    target = targets(v)[mask]
    fs = write_full_scale_A(v)

    def residual(t: np.ndarray) -> np.ndarray:
        return measure_writes(engine, {**v, **dict(zip(names, t.tolist()))})[mask] - target

    def solve(start: Mapping[str, float]):
        return _gauss_newton(residual, np.array([start[name] for name in names], dtype=float), lo, hi, probes,
                             TOLERANCE_FS * fs)

    t, r, runs = solve(v)
    if np.max(np.abs(r)) / fs * 100 > RESTART_PCT_FS:
        # a second start, where the output-side offsets are nulled one by one first (each pair back in its
        # range): keep whichever ends with the smaller residual
        nulled, nulls = null_offsets(engine, v, schema)
        t2, r2, runs2 = solve(nulled)
        runs += nulls + runs2
        if np.linalg.norm(r2) < np.linalg.norm(r):
            t, r = t2, r2
    solved = dict(zip(names, t.tolist()))
    trims = ({name: quantize(val, schema[name].min, schema[name].max, bits) for name, val in solved.items()}
             if bits else solved)
    at_limit = [name for name, val in solved.items()
                if np.isclose(val, schema[name].min) or np.isclose(val, schema[name].max)]
    report = {"residual_max_pct_fs": float(np.max(np.abs(r)) / fs * 100), "decks_run": runs,
              "at_range_limit": at_limit}
    return trims, report
