"""Energy of a co-simulation, per sample and per block, from its transient (issue 14; docs/energy.md).

Analysis only: the harness saves what this needs (every supply's current, the stimulus sources'
voltages and currents, the column node) and calls :func:`cosim_energy` on the vectors.

Terms (:data:`TERMS`, in the order they are reported; they add up to ``total``):

- ``neuron``: the integral of v*i of the neuron block's supplies (on the R_load path the
  rload_front_end block, which contains the voltage neuron);
- ``front_end``: the same for a front end between the column and the neuron (the vg_front_end block);
  0 where there is none (the ideal virtual ground is an ideal mirror: no supply);
- ``feedback``: the sgd_feedback block's supplies, less the write energy it delivers into R_write;
- ``write``: the integral of i^2 R_write of every simulated synapse (bias, and inputs given with
  ``inputs``): the write current the circuit drives for the whole sample (the harness has no pulse
  switch; eq. 15's i^2 R_write t_pulse is reported beside it);
- ``read``: what the row drivers deliver into the column, from the read-path model: every row at
  V_source x_m into its weight cell and every inverted row at -V_source x_m into its C_parallel cell,
  V_source^2 sum x^2 (C_nm + C_parallel) - V_col I_read (:meth:`circuits.hardware.HardwareModel.
  column_read_power_W`) with the simulated column voltage; on the ideal read path (no column in the
  circuit) the column is taken at 0 V and the energy the ideal source pushes into the neuron's input
  (v(iin) i) is added;
- ``stimulus``: what the sources of the target Y and of the inputs x deliver (they stand for the
  chip's label and input drivers, which are not designed here).

Power delivered by a source is -v i(source) (ngspice's branch current flows from the + node through
the source); per sample it is integrated over [k T, (k + 1) T) by the trapezoidal rule on the
transient's own time points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from circuits.hardware import CROSSBAR_ROWS

#: The parts of the total, in reporting order.
TERMS = ("neuron", "front_end", "feedback", "write", "read", "stimulus")
#: What each term covers (results.json ``energy.terms``, docs/energy.md).
TERM_DESCRIPTIONS = {
    "neuron": "supplies of the neuron block (integral of v*i per sample)",
    "front_end": "supplies of the front end between the column and the neuron (vg_front_end); 0 without one",
    "feedback": "supplies of the feedback block (sgd_feedback, or opfree_feedback for current_opfree), less the "
                "write energy it delivers into R_write",
    "write": "i_write^2 R_write of every simulated synapse, integrated over the whole sample (the circuit "
             "drives its write current continuously; no pulse switch)",
    "read": "row drivers into the column: V_source^2 sum_m x_m^2 (C_nm + C_parallel) - V_col I_read, with the "
            "simulated column voltage (ideal read path: the column at 0 V, plus what the ideal source pushes "
            "into the neuron's input)",
    "stimulus": "the target Y and input x sources (standing for the chip's label and input drivers)",
}
#: samples.csv column of each term, and of the total.
COLUMNS = {**{t: f"e_{t}_J" for t in TERMS}, "total": "e_total_J"}


@dataclass(frozen=True)
class Source:
    """An independent voltage source whose delivered energy is counted in ``term``: the element's name
    (its branch current ``i(element)``), the node it drives, and its voltage (None: read ``v(node)``)."""

    term: str
    element: str
    node: str
    dc_V: float | None = None

    def saves(self) -> list[str]:
        return [f"i({self.element})"] + ([] if self.dc_V is not None else [f"v({self.node})"])

    def power_W(self, vectors: Mapping[str, np.ndarray]) -> np.ndarray:
        v = self.dc_V if self.dc_V is not None else np.asarray(vectors[f"v({self.node})"], float)
        return -v * np.asarray(vectors[f"i({self.element})"], float)


def cumulative_J(time_s: np.ndarray, power_W: np.ndarray) -> np.ndarray:
    """The running integral of ``power_W`` over ``time_s`` (trapezoidal rule), from 0 at time_s[0]."""
    t = np.asarray(time_s, float)
    p = np.asarray(power_W, float)
    return np.concatenate(([0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))))


def per_sample_J(time_s: np.ndarray, power_W: np.ndarray, t_sample_s: float, n_samples: int) -> np.ndarray:
    """Energy of each sample period [k T, (k + 1) T) (J): the trapezoidal integral of the power on the
    transient's time points, its running sum read at the sample edges (linear between time points)."""
    edges = np.arange(n_samples + 1) * float(t_sample_s)
    return np.diff(np.interp(edges, np.asarray(time_s, float), cumulative_J(time_s, power_W)))


def read_power_waveform_W(time_s, static_W: np.ndarray, i_sc_A: np.ndarray, t_sample_s: float, t_edge_s: float,
                          v_node_V) -> np.ndarray:
    """The read power on the transient's time points: the per-sample row power ``static_W`` (column at
    0 V) and current ``i_sc_A`` held like the stream (linear edges), minus v_node i_sc: ``v_node_V`` is
    the column voltage on a loaded path, or minus the neuron input's voltage on the ideal path (the
    ideal source delivers +v i)."""
    from cosim.cosimulation.stimulus import HeldStream

    t = np.asarray(time_s, float)
    p_static = np.interp(t, *HeldStream(np.asarray(static_W, float), t_sample_s, t_edge_s).corners())
    i_sc = np.interp(t, *HeldStream(np.asarray(i_sc_A, float), t_sample_s, t_edge_s).corners())
    return p_static - np.asarray(v_node_V, float) * i_sc


def read_static_power_W(stream: Mapping, v_source_V: float) -> np.ndarray | None:
    """Per sample, the power the rows deliver into the node's column held at 0 V (W), from each
    sample's inputs and weights (None: the stream carries no inputs)."""
    from circuits.hardware import HardwareModel
    from cosim.training.streams import weights_per_sample

    if "x_pixels" not in stream or "w_start" not in stream:
        return None
    x = np.asarray(stream["x_pixels"], float) / float(stream["pixel_scale"])
    return HardwareModel(float(stream["w_max"])).column_read_power_W(weights_per_sample(stream), x, v_source_V)


def leaves_out(config, stream_has_inputs: bool = True) -> list[str]:
    """What the co-simulation's energy leaves out, in words (results.json, the CLI, the report)."""
    k = len(config.inputs)
    steering = float(config.feedback_overrides.get("input_stage", 0) or 0) != 0
    others = (f"the node's other {CROSSBAR_ROWS - 1 - k} input stages: steering cells (input_stage 1), whose energy "
              "goes as each sample's x (a standby plus x-coded tails), their dw line's load beyond c_dw_line, and the "
              "other nodes: per node, cosim.circuit_training.steering_feedback adds them up (`dwcosim train` counts "
              "the feedback as designed)" if steering else
              f"the node's other {CROSSBAR_ROWS - 1 - k} input stages of the feedback (a feedback instance drives "
              "at most 4) and the other nodes: per node and per chip, `dwcosim train` adds them up")
    left = ["clocking, control and sequencing logic",
            "wires: row and column line resistance and capacitance (C V^2 per sample), and the row drivers' "
            "own losses (the read term is what the cells take)",
            others,
            "power gating: every circuit is on for the whole sample (write currents flow for the whole sample, "
            "not only for t_pulse)",
            "ideal bias and trim sources inside the blocks (the op-amps' bias references, the chain's and the "
            "feedback's trims) count only through the supplies they draw from"]
    if steering:
        left.append("the steering cells' tails are ideal x-controlled sources (an x-coded current DAC: its mismatch, "
                    "settling and switching are not simulated; its current is counted)")
    if steering and config.feedback_overrides.get("standby_gate"):
        left.append("the gated steering cells' switch drives are ideal sources drawing from ground, not from the "
                    "supplies: their toggles' energy is not in the feedback term (cosim.circuit_training.standby_gating "
                    "counts it per node); the look-ahead reads the stream's next samples, whose controller is not "
                    "counted")
    if not config.read.loaded:
        left.append("ideal read path: the read energy assumes the column held at 0 V (there is no column in "
                    "the circuit)")
    if config.read.front_end_for(config.neuron) == "ideal_virtual_ground":
        left.append("the ideal virtual ground draws no power (a bound, not a design)"
                    + ("; a front end of the input noise it is given needs some: docs/results/front_end_floor bounds it"
                       if config.read.front_end_e_n_V_per_rtHz is not None else ""))
    if not stream_has_inputs:
        left.append("read energy not computed: the stream carries no inputs (x_pixels)")
    return left


def cosim_energy(config, stream: Mapping, vectors: Mapping[str, np.ndarray], sources: list[Source],
                 write_elements: list[str], r_write_ohm: float, read_node: str) -> tuple[dict, dict]:
    """(per-sample energies {term: (n,) J, "total": ...}, notes {supplies' mean currents, ...}) of one
    co-simulation run from its transient ``vectors``. ``read_node``: the column node on a loaded path,
    the neuron's input on the ideal one."""
    t = np.asarray(vectors["time"], float)
    T = config.t_sample_s
    n = len(stream["I_read_A"])
    edge = config.edge_fraction * T
    per: dict[str, np.ndarray] = {term: np.zeros(n) for term in TERMS}
    supplies = {}
    duration = t[-1] - t[0]
    for src in sources:
        e = per_sample_J(t, src.power_W(vectors), T, n)
        per[src.term] = per[src.term] + e
        current = np.asarray(vectors[f"i({src.element})"], float)
        supplies[src.element] = {"term": src.term, "V": src.dc_V,
                                 "mean_current_A": float(cumulative_J(t, current)[-1] / duration)}
    for w in write_elements:
        i = np.asarray(vectors[f"i({w})"], float)
        per["write"] = per["write"] + per_sample_J(t, i * i * r_write_ohm, T, n)
    per["feedback"] = per["feedback"] - per["write"]
    static = read_static_power_W(stream, config.read.v_source_V)
    if static is None:
        per["read"] = np.full(n, np.nan)
    else:
        i_sc = np.asarray(stream["I_read_A"], float) * config.read.v_scale
        v = np.asarray(vectors[f"v({read_node})"], float)
        sign = 1.0 if config.read.loaded else -1.0  # loaded: rows lose V_col I_sc; ideal: the source adds v i
        per["read"] = per_sample_J(t, read_power_waveform_W(t, static, i_sc, T, edge, sign * v), T, n)
    # a term that could not be computed (NaN: the read without the stream's inputs) is left out of the
    # total, and leaves_out says so
    per["total"] = np.nansum([per[term] for term in TERMS], axis=0)
    return per, {"supplies": supplies, "stream_has_inputs": static is not None}


def summary(config, per_sample: Mapping[str, np.ndarray], notes: Mapping | None = None,
            blocks: Mapping[str, str | None] | None = None, write_eq15_J: Mapping[str, float] | None = None) -> dict:
    """results.json's ``energy``: per-sample means, window totals and mean powers per term, what each
    term covers and what the figures leave out."""
    T = config.t_sample_s
    names = [*TERMS, "total"]
    n = len(per_sample["total"])
    window = {k: float(np.sum(per_sample[k])) for k in names}
    data = {
        "basis": "transient: the integral of v*i of every supply and stimulus source per sample period; read: "
                 "the read-path model with the simulated column voltage",
        "t_sample_s": T, "samples": n, "parts": list(TERMS),
        "per_sample_mean_J": {k: window[k] / n for k in names},
        "window_total_J": window,
        "mean_power_W": {k: window[k] / (n * T) for k in names},
        "terms": dict(TERM_DESCRIPTIONS),
        "blocks": dict(blocks or {}),
        "leaves_out": leaves_out(config, bool((notes or {}).get("stream_has_inputs", True))),
    }
    if write_eq15_J:
        data["write_eq15_J"] = dict(write_eq15_J)
    if notes and notes.get("supplies"):
        data["supplies"] = notes["supplies"]
    return data


def summary_line(energy: Mapping) -> str:
    """The CLI's one line: energy per sample of each term and the total."""
    e = energy["per_sample_mean_J"]
    parts = ", ".join(f"{k.replace('_', ' ')} {e[k]:.3g}" for k in TERMS if e[k] != 0.0)
    return f"energy per sample (J): {parts}; total {e['total']:.4g} ({energy['mean_power_W']['total']:.4g} W)"

