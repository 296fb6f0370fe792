"""Behavioural models of the transistor-level neuron + SGD feedback, extracted by DC simulation.

One ngspice run (:func:`extract`) connects the blocks exactly as the co-simulation
harness does (:func:`cosim.cosimulation.harness.block_values` gives their parameters, the neuron's
input scale follows ``w_max`` through :func:`cosim.cosimulation.harness.neuron_input_overrides`):

    I_read (DC sweep, z grid) -> neuron -> (yp, yn) -> sgd_feedback copies, Y = -1 and +1,
                                                      each with 4 input synapses at fixed x

There is one neuron; its differential output drives all EXTRACTION_FANOUT = 6 feedback
copies (their inputs are source-follower gates, so at DC the extra copies do not load it).
In a transient they do: each copy adds its followers' gate capacitance to the neuron's
50 kOhm output loads, and a neuron driving ceil(K/4) copies of a K-input closed loop
settles with tau ~ 4 ns at K = 196 (50 copies, docs/closed_loop.md). With
``ExtractionSpec.y_buffer`` the copies are driven through the y buffer
(``y_buffer_cards``: a unity-gain follower per output, Y_BUFFER_BLOCK), exactly as the
closed loop's ``y_buffer`` option wires it, so y still is V(yp) - V(yn) at the neuron and
the tables include the buffer's gain and offset.
Three copies per target Y carry the 12 input levels ``X_LEVELS`` (0 .. 1). Every
write pin drives R_write = 100 Ohm to ground through a 0 V meter, as in the harness.

The tables are functions of z (the pre-activation, I_read = V_source scale z, eq. 7):

- ``y``            : y_circuit(z) = (V(yp) - V(yn)) / y_scale_v (what the feedback sees);
- ``i_bias``       : bias-synapse write current, (2, n_z), row 0 for Y = -1, row 1 for Y = +1;
- ``i_input``      : input-synapse write current, (2, n_z, 12) at x = ``x_levels``.

Input synapses: the circuit's i_write is, at every (z, Y), a smooth function of x
with an offset at x = 0 (op-amp offsets through the Gilbert cell and s_x). The
model used in training is a quadratic in x per (z, Y):

    i_input(z, Y, x) = c0(z, Y) + c1(z, Y) x + c2(z, Y) x^2,

fitted by least squares over the 12 levels; its largest residual (and that of a
linear fit) are reported in % of the feedback's full scale
FS = |i_write_per_dw| eta lambda/2 32/27. Between z grid points everything is
linear interpolation on the uniform grid; beyond the grid the end values are held
(the neuron is saturated there: |y| > 0.99999 for |z| > 25).

Models are cached as ``.npz`` under ``<cache>/behavioural/`` keyed by a hash of the
resolved neuron and feedback parameters, the grid and the dwcosim version, so a
training run simulates only once per configuration. The extraction wall time and
ngspice time are stored with the model.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from circuits.feedback_contract import MAX_INPUTS, write_full_scale_A
from circuits.device import pulse_key
from circuits.errors import InputError
from circuits.validate import check_choice, check_int, check_real

#: x levels of the 12 input synapses in the extraction (3 feedback copies x 4 inputs per Y).
X_LEVELS = tuple(float(v) for v in np.linspace(0.0, 1.0, 12))
INPUTS_PER_COPY = MAX_INPUTS  # sgd_feedback's n_inputs limit
CACHE_SUBDIR = "behavioural"
#: The circuits of one output node a mismatched extraction can draw for.
MISMATCH_PARTS = ("neuron", "feedback")
FORMAT_VERSION = 1
#: Feedback copies one neuron output drives in the extraction (3 per target Y).
EXTRACTION_FANOUT = 2 * (len(X_LEVELS) // INPUTS_PER_COPY)

#: The y buffer (``ExtractionSpec.y_buffer``, the closed loop's ``y_buffer``): one unity-gain
#: follower per neuron output (yp, yn) between the neuron and the feedback copies, so the
#: neuron's 50 kOhm loads see no fan-out. Block and overrides: ``opamp_macro`` as a follower
#: with a rail-to-rail output (no output headroom: yp/yn swing up to vdd at y = -+1).
Y_BUFFER_BLOCK = "opamp_macro"
Y_BUFFER_OVERRIDES = (("v_head_hi", 0.0), ("v_head_lo", 0.0))
Y_BUFFER_SUBCKT = "ybuf"
#: Largest |ExtractionSpec.neuron_trim_A| (A): 50 mA (the voltage neuron reads I_read on 1 ohm: 1 mV of offset is 1 mA).
NEURON_TRIM_MAX_A = 50e-3
#: Largest ExtractionSpec.vone_V (V): the feedback's vdd.
VONE_MAX_V = 0.6
#: Allowed range of each ExtractionSpec.label_levels entry (units of Y): within half a unit of its nominal -1 / +1.
LABEL_LEVEL_RANGE = ((-1.5, -0.5), (0.5, 1.5))
#: The feedback's port of the "1" reference (its source is ``v<port>_f``) and the sense node of 1 - y^2.
VONE_PORT = "vone"


@dataclass(frozen=True)
class ExtractionSpec:
    """What to extract: the neuron, the pulse width (sets i_write per dw), w_max and the z grid."""

    w_max: float
    neuron: str = "voltage"
    pulse: str = "0.5ns"
    z_max: float = 30.0
    n_z: int = 601
    neuron_overrides: tuple = ()  # ((name, value), ...) - hashable
    feedback_overrides: tuple = ()
    temp_C: float = 27.0  # operating conditions of the extraction (circuits.conditions)
    corner: str = "TT"
    # Per-instance Pelgrom mismatch (circuits.mismatch): None = the nominal circuit; else the seed of
    # one draw for the neuron and one for the feedback (every feedback copy of the extraction is the
    # same mismatched circuit, so the tables are those of one output node's circuits).
    mismatch_seed: int | None = None
    mismatch: tuple = ()  # ((coefficient, value), ...) overriding circuits.mismatch.MismatchModel's defaults
    mismatch_parts: tuple = MISMATCH_PARTS  # which circuits get the draw; the others stay nominal
    y_buffer: bool = False  # the feedback copies see y through the y buffer (Y_BUFFER_BLOCK)
    # A trim current (A) into the neuron's input node beside I_read: the node's neuron offset trim set by a
    # chip's calibration (cosim.circuit_training.calibration); 0 = none (no source rendered).
    neuron_trim_A: float = 0.0
    # The feedback's "1" reference (the vone supply, V) as a chip's calibration set it; None = the block's
    # v_one. Only the source moves: the subtractors' resistors stay those sized for v_one.
    vone_V: float | None = None
    # The label driver's two levels (Y = -1, Y = +1 in units of Y, times the feedback's ytgt_scale_v) as a chip's
    # calibration set them (cosim.circuit_training.calibration.solve_label_levels); None = the nominal -1, +1.
    label_levels: tuple | None = None

    @property
    def conditions(self):
        from circuits.conditions import Conditions

        return Conditions(self.temp_C, self.corner)

    def __post_init__(self) -> None:
        from cosim.presets import NEURONS

        self.conditions  # validated: InputError naming temp_C or corner

        check_choice("neuron", self.neuron, NEURONS)
        pulse_key(self.pulse)
        check_real("w_max", self.w_max, 0.0, lo_open=True)
        check_real("z_max", self.z_max, 0.0, lo_open=True)
        check_int("n_z", self.n_z, 11, 20001)
        if self.mismatch_seed is not None:
            check_int("mismatch_seed", self.mismatch_seed, 0, 2 ** 63 - 1)
        self.mismatch_model  # validated: ParameterError naming an unknown coefficient
        for part in self.mismatch_parts:
            check_choice("mismatch_parts", part, MISMATCH_PARTS)
        if not self.mismatch_parts:
            raise InputError(f"name at least one of {', '.join(MISMATCH_PARTS)}", "mismatch_parts")
        if not isinstance(self.y_buffer, bool):
            raise InputError(f"must be True or False, got {self.y_buffer!r}", "y_buffer")
        check_real("neuron_trim_A", self.neuron_trim_A, -NEURON_TRIM_MAX_A, NEURON_TRIM_MAX_A)
        if self.vone_V is not None:
            check_real("vone_V", self.vone_V, 0.0, VONE_MAX_V)
        if self.label_levels is not None:
            if not isinstance(self.label_levels, tuple) or len(self.label_levels) != 2:
                raise InputError(f"must be a pair (Y = -1 level, Y = +1 level), got {self.label_levels!r}",
                                 "label_levels")
            for level, (lo, hi) in zip(self.label_levels, LABEL_LEVEL_RANGE):
                check_real("label_levels", level, lo, hi)

    @property
    def targets(self) -> tuple[float, float]:
        """The label driver's levels (units of Y) of the Y = -1 and Y = +1 copies."""
        return (-1.0, 1.0) if self.label_levels is None else tuple(float(v) for v in self.label_levels)

    @property
    def mismatch_model(self):
        from circuits.mismatch import MismatchModel

        return MismatchModel.from_mapping(dict(self.mismatch))

    def cosim_config(self):
        from cosim.cosimulation.harness import CosimConfig

        return CosimConfig(neuron=self.neuron, pulse=self.pulse,
                           inputs=tuple(range(1, INPUTS_PER_COPY + 1)),
                           neuron_overrides=dict(self.neuron_overrides),
                           feedback_overrides=dict(self.feedback_overrides))

    def block_values(self) -> tuple[dict, dict]:
        from cosim.cosimulation.harness import block_values

        return block_values(self.cosim_config(), {"w_max": float(self.w_max)})


@dataclass
class CircuitModel:
    """Extracted DC behaviour of neuron + feedback (tables over a uniform z grid)."""

    z: np.ndarray  # (n_z,) uniform
    y: np.ndarray  # (n_z,) y_circuit
    i_bias_A: np.ndarray  # (2, n_z): Y = -1, +1
    x_levels: np.ndarray  # (12,)
    i_input_A: np.ndarray  # (2, n_z, 12)
    coef_A: np.ndarray  # (2, n_z, 3): c0, c1, c2 of the quadratic in x
    i_write_per_dw_A: float  # the nominal eq. 14 scale the feedback was sized for
    eta_lambda_half: float
    meta: dict = field(default_factory=dict)

    # ---------------------------------------------------------------- analytic
    @property
    def full_scale_A(self) -> float:
        """Largest |analytic bias i_write| (the feedback characterization's FS: one formula for both)."""
        return write_full_scale_A({"i_write_per_dw_a": self.i_write_per_dw_A, "eta_lambda_half": self.eta_lambda_half})

    def analytic_dw(self, z, Y):
        y = np.tanh(np.asarray(z, float) / 2.0)
        return self.eta_lambda_half * (np.asarray(Y, float) - y) * (1.0 - y * y)

    # ---------------------------------------------------------------- evaluation
    def _interp(self, table: np.ndarray, z) -> np.ndarray:
        return np.interp(np.asarray(z, float), self.z, table)

    def y_of_z(self, z) -> np.ndarray:
        return self._interp(self.y, z)

    def i_bias_of(self, z, Y) -> np.ndarray:
        z = np.asarray(z, float)
        Y = np.broadcast_to(np.asarray(Y, float), z.shape)
        return np.where(Y > 0, self._interp(self.i_bias_A[1], z), self._interp(self.i_bias_A[0], z))

    def i_input_of(self, z, Y, x) -> np.ndarray:
        """The quadratic model c0 + c1 x + c2 x^2 (interpolated in z)."""
        z = np.asarray(z, float)
        Y = np.broadcast_to(np.asarray(Y, float), z.shape)
        x = np.asarray(x, float)
        out = 0.0
        for p in range(3):
            c = np.where(Y > 0, self._interp(self.coef_A[1, :, p], z), self._interp(self.coef_A[0, :, p], z))
            out = out + c * x ** p
        return out

    # ---------------------------------------------------------------- fit quality
    def fit_report(self) -> dict:
        """Residuals of the x models and the circuit-vs-analytic errors, % of FS."""
        fs = self.full_scale_A
        X = self.x_levels
        lin = np.polynomial.polynomial.polyfit(X, self.i_input_A.reshape(-1, X.size).T, 1)
        lin_res = self.i_input_A.reshape(-1, X.size) - (lin[0][:, None] + lin[1][:, None] * X)
        quad_res = self.i_input_A - sum(self.coef_A[..., p][..., None] * X ** p for p in range(3))
        mask = np.abs(self.z) <= 12.0  # where the training's z lives (see docs/hardware_loop.md)
        Ys = np.array([-1.0, 1.0])
        dw_a = self.analytic_dw(self.z[None, :], Ys[:, None])  # (2, n_z)
        i_a_bias = self.i_write_per_dw_A * dw_a
        i_a_in = i_a_bias[..., None] * X
        y_a = np.tanh(self.z / 2.0)
        return {
            "linear_fit_max_residual_pct_fs": float(np.max(np.abs(lin_res)) / fs * 100),
            "quadratic_fit_max_residual_pct_fs": float(np.max(np.abs(quad_res)) / fs * 100),
            "quadratic_fit_rms_residual_pct_fs": float(np.sqrt(np.mean(quad_res ** 2)) / fs * 100),
            "y_max_error_vs_eq9": float(np.max(np.abs(self.y - y_a))),
            "y_max_error_vs_eq9_abs_z_le_12": float(np.max(np.abs(self.y - y_a)[mask])),
            "y_at_z0": float(np.interp(0.0, self.z, self.y)),
            "bias_max_error_pct_fs": float(np.max(np.abs(self.i_bias_A - i_a_bias)) / fs * 100),
            "input_max_error_pct_fs": float(np.max(np.abs(self.i_input_A - i_a_in)) / fs * 100),
            "input_offset_x0_max_pct_fs": float(np.max(np.abs(self.i_input_A[..., 0])) / fs * 100),
            "input_offset_x0_mean_A": {"Y=-1": float(np.mean(self.i_input_A[0, mask, 0])),
                                       "Y=+1": float(np.mean(self.i_input_A[1, mask, 0]))},
            "full_scale_A": fs,
        }

    # ---------------------------------------------------------------- tables for the kernel
    def kernel_tables(self) -> tuple[float, float, np.ndarray]:
        """(z0, 1/dz, T) with T (n_z, 2, 4) float64: per Y, [bias, c0, c1, c2] in weight units
        (A / i_write_per_dw), i.e. the dw the circuit writes."""
        k = self.i_write_per_dw_A
        T = np.empty((self.z.size, 2, 4))
        for j in range(2):
            T[:, j, 0] = self.i_bias_A[j] / k
            T[:, j, 1:] = self.coef_A[j] / k
        dz = (self.z[-1] - self.z[0]) / (self.z.size - 1)
        return float(self.z[0]), float(1.0 / dz), np.ascontiguousarray(T)

    # ---------------------------------------------------------------- storage
    def save(self, path: Path) -> Path:
        from cosim.output.files import atomic_write_bytes
        import io

        buf = io.BytesIO()
        np.savez_compressed(buf, z=self.z, y=self.y, i_bias_A=self.i_bias_A, x_levels=self.x_levels,
                            i_input_A=self.i_input_A, coef_A=self.coef_A,
                            scalars=np.array([self.i_write_per_dw_A, self.eta_lambda_half]),
                            meta=np.array(json.dumps(self.meta)))
        atomic_write_bytes(Path(path), buf.getvalue())
        return Path(path)

    @classmethod
    def load(cls, path: Path) -> "CircuitModel":
        with np.load(path) as d:
            return cls(z=d["z"], y=d["y"], i_bias_A=d["i_bias_A"], x_levels=d["x_levels"],
                       i_input_A=d["i_input_A"], coef_A=d["coef_A"],
                       i_write_per_dw_A=float(d["scalars"][0]), eta_lambda_half=float(d["scalars"][1]),
                       meta=json.loads(str(d["meta"])))


def fit_quadratic(x_levels: np.ndarray, i_input: np.ndarray, through_origin: bool = False) -> np.ndarray:
    """Least-squares c0 + c1 x + c2 x^2 for every (Y, z): (2, n_z, 3). ``through_origin``: c0 = 0 and c1, c2 fitted
    over the levels x > 0 alone, for an input stage that writes nothing at x = 0 (gated steering cells: the loop
    then writes a zero input c0 = 0, as the cell does)."""
    if not through_origin:
        flat = i_input.reshape(-1, x_levels.size).T
        c = np.polynomial.polynomial.polyfit(x_levels, flat, 2)  # (3, 2*n_z)
        return np.ascontiguousarray(c.T.reshape(i_input.shape[0], i_input.shape[1], 3))
    lit = x_levels > 0
    A = np.vstack([x_levels[lit], x_levels[lit] ** 2]).T
    flat = i_input[..., lit].reshape(-1, int(lit.sum())).T
    c12 = np.linalg.lstsq(A, flat, rcond=None)[0]  # (2, 2*n_z)
    c = np.vstack([np.zeros((1, c12.shape[1])), c12])
    return np.ascontiguousarray(c.T.reshape(i_input.shape[0], i_input.shape[1], 3))


# -------------------------------------------------------------------- y buffer

def y_buffer_values() -> dict:
    """Resolved parameters of the y buffer's op-amp (Y_BUFFER_BLOCK with Y_BUFFER_OVERRIDES)."""
    from circuits.registry import get_block

    return get_block(Y_BUFFER_BLOCK).resolve(dict(Y_BUFFER_OVERRIDES))


def y_buffer_header() -> list[str]:
    """The y buffer's subcircuit and its supplies (nets vdd_yb, vss_yb), once per netlist."""
    from circuits.params import spice_number
    from circuits.registry import get_block
    from circuits.render import render_subckt

    values = y_buffer_values()
    return [render_subckt(get_block(Y_BUFFER_BLOCK), values, Y_BUFFER_SUBCKT),
            f"vvdd_yb vdd_yb 0 dc {spice_number(values['vdd'])}",
            f"vvss_yb vss_yb 0 dc {spice_number(values['vss'])}"]


def y_buffer_cards(tag: str, yp: str, yn: str, ypb: str, ynb: str) -> list[str]:
    """Two unity-gain followers: neuron outputs yp, yn -> buffered ypb, ynb (ports inp inn out vdd vss)."""
    return [f"xyb{tag}p {yp} {ypb} {ypb} vdd_yb vss_yb {Y_BUFFER_SUBCKT}",
            f"xyb{tag}n {yn} {ynb} {ynb} vdd_yb vss_yb {Y_BUFFER_SUBCKT}"]


# -------------------------------------------------------------------- extraction

#: Calibration layout (build_netlist(calibration=True)): the names of the trim sources a chip's
#: calibration sweeps and the nodes its comparator senses (cosim.circuit_training.calibration).
CAL_NEURON_TRIM = "itrim"
CAL_COPY = "xfb_0_0"


def build_netlist(spec: ExtractionSpec, calibration: bool = False) -> tuple[str, list, dict, dict, float]:
    """(circuit text, [DC analysis], neuron values, feedback values, I_read per unit z).

    ``calibration``: the power-up calibration circuit of the same node instead (the same neuron and
    feedback copy ``CAL_COPY``, so the same mismatch draws): I_read = 0 (the column disconnected), target
    Y = 0, every input x = 0, the neuron trim source ``CAL_NEURON_TRIM`` always present; no analysis (the
    calibration adds its sweeps)."""
    from circuits.netlist import DC
    from circuits.params import spice_number
    from circuits.registry import get_block
    from circuits.render import instance_card, model_include, render_subckt
    from circuits.render import port_nets
    from cosim.cosimulation.harness import R_WRITE_OHM
    from circuits.hardware import HardwareModel

    cfg = spec.cosim_config()
    nv, fv = spec.block_values()
    neuron = get_block(cfg.neuron_block)
    feedback = get_block(cfg.feedback_block)
    i_per_z = float(HardwareModel(float(spec.w_max)).read_current_A(1.0))
    what = "power-up calibration circuit (I_read = 0, Y = 0, x = 0)" if calibration else "DC sweep of I_read"
    lines = [f"* dwcosim behavioural extraction: {neuron.name} + {feedback.name} copies, {what}",
             f".include {model_include()}",
             render_subckt(neuron, nv, "neuron"),
             render_subckt(feedback, fv, "feedback")]
    for block, values, tag in ((neuron, nv, "n"), (feedback, fv, "f")):
        for port in block.port_list(values):
            if port.kind == "supply":
                value = values[port.bias_param]
                if tag == "f" and port.name == VONE_PORT and spec.vone_V is not None:
                    value = spec.vone_V  # the node's calibrated "1"
                lines.append(f"v{port.name}_{tag} {port.name}_{tag} 0 dc {spice_number(value)}")
    lines.append("iread 0 iin dc 0")
    if calibration or spec.neuron_trim_A:
        lines.append("* the node's neuron offset trim: a current into the neuron input beside I_read")
        lines.append(f"{CAL_NEURON_TRIM} 0 iin dc {spice_number(spec.neuron_trim_A)}")
    nets_n = port_nets(neuron, nv, "n", {"outp": "yp", "outn": "yn"})
    nets_n[next(p.name for p in neuron.port_list(nv) if p.kind == "input")] = "iin"
    lines.append(instance_card("neuron", neuron, nv, "neuron", nets_n))
    y_nets = {"yp": "yp", "yn": "yn"}
    if spec.y_buffer:
        lines += y_buffer_header() + y_buffer_cards("", "yp", "yn", "ypb", "ynb")
        y_nets = {"yp": "ypb", "yn": "ynb"}
    n_copies = 1 if calibration else len(X_LEVELS) // INPUTS_PER_COPY
    for j in range(n_copies):
        for k in range(INPUTS_PER_COPY):
            x = 0.0 if calibration else X_LEVELS[j * INPUTS_PER_COPY + k]
            lines.append(f"vx_{j}_{k + 1} x_{j}_{k + 1} 0 dc {spice_number(x * fv['x_scale_v'])}")
    loads = []
    for t, Y in ((0, 0.0),) if calibration else enumerate(spec.targets):
        lines.append(f"vytgt_{t} ytgt_{t} 0 dc {spice_number(Y * fv['ytgt_scale_v'])}")
        for j in range(n_copies):
            rename = {**y_nets, "ytgt": f"ytgt_{t}", "dw": f"dw_{t}_{j}", "dwn": f"dwn_{t}_{j}",
                      "wbias": f"wb_{t}_{j}"}
            for k in range(1, INPUTS_PER_COPY + 1):
                rename[f"x{k}"] = f"x_{j}_{k}"
                rename[f"w{k}"] = f"w_{t}_{j}_{k}"
            nets = port_nets(feedback, fv, "f", rename)
            lines.append(instance_card(f"fb_{t}_{j}", feedback, fv, "feedback", nets))
            loads += [f"wb_{t}_{j}"] + [f"w_{t}_{j}_{k}" for k in range(1, INPUTS_PER_COPY + 1)]
    for w in loads:
        lines.append(f"vm_{w} {w} {w}_hm 0")
        lines.append(f"rw_{w} {w}_hm 0 {spice_number(R_WRITE_OHM)}")
    text = "\n".join(lines) + "\n"
    if spec.mismatch_seed is not None:
        text = mismatch_one_node(text, spec.mismatch_model, spec.mismatch_seed, spec.mismatch_parts)
    if calibration:
        return text, [], nv, fv, i_per_z
    i_max = spec.z_max * i_per_z
    step = 2 * i_max / (spec.n_z - 1)
    dc = DC("iread", -i_max, i_max + 0.25 * step, step)
    return text, [dc], nv, fv, i_per_z


#: The feedback copy whose mismatched circuit every copy of a mismatched extraction uses.
_DRAWN_COPY = CAL_COPY


def mismatch_one_node(text: str, model, seed: int, parts: tuple = MISMATCH_PARTS) -> str:
    """The extraction netlist with Pelgrom draws (circuits.mismatch) for one output node: the neuron
    gets its own draw and every feedback copy the one of ``xfb_0_0`` (the copies stand for one
    circuit seen at other targets Y and input levels x). A circuit not in ``parts`` stays nominal."""
    import re

    from circuits.mismatch import apply_mismatch

    mism = apply_mismatch(text, model, int(seed)).text
    drawn = f"feedback__mc_{_DRAWN_COPY}" if "feedback" in parts else "feedback"
    out = []
    for line in mism.splitlines():
        low = line.lower()
        if low.startswith("xfb_"):
            line = re.sub(r"\bfeedback__mc_xfb_\d+_\d+\b", drawn, line)
        elif low.startswith("xneuron ") and "neuron" not in parts:
            line = re.sub(r"\bneuron__mc_xneuron\b", "neuron", line)
        out.append(line)
    return "\n".join(out) + "\n"


def cache_key(spec: ExtractionSpec) -> str:
    import circuits

    nv, fv = spec.block_values()
    fields = asdict(spec)
    if spec.conditions.nominal:  # the keys of caches made before conditions existed stay valid
        fields.pop("temp_C"), fields.pop("corner")
    if spec.mismatch_seed is None:  # so do those of nominal extractions made before mismatch existed
        fields.pop("mismatch_seed"), fields.pop("mismatch"), fields.pop("mismatch_parts")
    if not spec.neuron_trim_A:  # and those made before neuron trims existed
        fields.pop("neuron_trim_A")
    if spec.vone_V is None:
        fields.pop("vone_V")
    if spec.label_levels is None:  # and those made before label levels existed
        fields.pop("label_levels")
    if not spec.y_buffer:  # and those made before the y buffer existed
        fields.pop("y_buffer")
    else:
        fields["y_buffer_values"] = y_buffer_values()
    payload = json.dumps({"spec": fields, "neuron": nv, "feedback": fv, "x": X_LEVELS,
                          "version": circuits.__version__, "format": FORMAT_VERSION},
                         sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def cache_path(spec: ExtractionSpec, cache: Path | None = None) -> Path:
    from cosim.paths import cache_dir

    base = Path(cache) if cache is not None else cache_dir() / CACHE_SUBDIR
    tag = "" if spec.mismatch_seed is None else f"_mc{spec.mismatch_seed}"
    return base / f"{spec.neuron}_{spec.pulse}{tag}_{cache_key(spec)}.npz"


def extract(spec: ExtractionSpec, engine=None, timeout_s: float = 900.0) -> CircuitModel:
    """Run the DC extraction in ngspice and build the model (no cache)."""
    start = time.perf_counter()
    circuit, analyses, nv, fv, i_per_z = build_netlist(spec)
    own = engine is None
    if own:
        from cosim.engines import SharedEngine

        engine = SharedEngine()
    from cosim.engines.conditions import AtConditions

    try:
        result = AtConditions(engine, spec.conditions).run(circuit, analyses, timeout_s=timeout_s)
    finally:
        if own:
            engine.close()
    dc = result.plot("dc").vectors
    i_read = np.asarray(dc["sweep"], float)
    n = min(spec.n_z, i_read.size)
    z = np.linspace(-spec.z_max, spec.z_max, spec.n_z)[:n]
    if np.max(np.abs(i_read[:n] / i_per_z - z)) > 1e-6 * spec.z_max:
        raise RuntimeError("the DC sweep points are not the uniform z grid")
    y = (np.asarray(dc["v(yp)"]) - np.asarray(dc["v(yn)"]))[:n] / fv["y_scale_v"]
    n_copies = len(X_LEVELS) // INPUTS_PER_COPY
    i_bias = np.empty((2, n))
    i_in = np.empty((2, n, len(X_LEVELS)))
    for t in (0, 1):
        # The bias write of copy 0 (all copies are identical circuits; their bias currents agree).
        i_bias[t] = np.asarray(dc[f"i(vm_wb_{t}_0)"])[:n]
        for j in range(n_copies):
            for k in range(INPUTS_PER_COPY):
                i_in[t, :, j * INPUTS_PER_COPY + k] = np.asarray(dc[f"i(vm_w_{t}_{j}_{k + 1})"])[:n]
    spread = max(float(np.max(np.abs(np.asarray(dc[f"i(vm_wb_{t}_{j})"])[:n] - i_bias[t])))
                 for t in (0, 1) for j in range(n_copies))
    X = np.asarray(X_LEVELS)
    gated = bool(fv.get("standby_gate"))  # gated steering cells write nothing at x = 0: no offset term
    model = CircuitModel(z=z, y=y, i_bias_A=i_bias, x_levels=X, i_input_A=i_in,
                         coef_A=fit_quadratic(X, i_in, through_origin=gated),
                         i_write_per_dw_A=float(fv["i_write_per_dw_a"]), eta_lambda_half=float(fv["eta_lambda_half"]))
    model.meta = {"spec": asdict(spec), "neuron_block": spec.cosim_config().neuron_block,
                  "y_scale_v": float(fv["y_scale_v"]), "i_read_per_z_A": i_per_z,
                  "extraction_wall_s": time.perf_counter() - start, "ngspice_s": result.elapsed_s,
                  "engine": result.engine, "bias_copy_spread_A": spread, "key": cache_key(spec),
                  "x_model": ("c1 x + c2 x^2 fitted over x > 0 (gated steering cells write nothing at x = 0)" if gated
                              else "c0 + c1 x + c2 x^2 fitted over every level")}
    model.meta["fit"] = model.fit_report()
    return model


def load_or_extract(spec: ExtractionSpec, cache: Path | None = None, engine=None,
                    progress=None) -> tuple[CircuitModel, bool]:
    """The cached model for ``spec`` or a fresh extraction (then cached). Returns (model, cached)."""
    path = cache_path(spec, cache)
    if path.is_file():
        try:
            return CircuitModel.load(path), True
        except Exception:  # corrupt cache entry: extract again
            pass
    if progress:
        progress(f"extracting behavioural models ({spec.neuron} neuron, {spec.pulse}, w_max {spec.w_max:.6g}) "
                 "with ngspice; cached for later runs")
    model = extract(spec, engine)
    model.save(path)
    return model, False
