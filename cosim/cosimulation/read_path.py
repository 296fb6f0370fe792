"""The read path in front of the neuron: what one output node's crossbar column presents to it.

The paper (and dwcosim until now) drives the neuron with the analytic I_read as an ideal
current source. A real column is 785 rows x 2 cells (eq. 3: the weight cell; eq. 4: the
C_parallel cell driven by -V) of about 4.5 mS each: about 7 S, 0.14 Ohm. Read-path models
(:attr:`ReadPath.model`):

- ``ideal``: the analytic I_read (x V_source / 1 mV) as an ideal current source, as before;
- ``norton``: per sample, the column's short-circuit current I_sc = V_source scale z (eq. 7)
  in parallel with its output conductance G_col(k) = 2 N C_parallel + scale sum_m w_m(k)
  (:meth:`circuits.hardware.HardwareModel.column_conductance_S`, per sample from the weights)
  and the column's capacitance C_col = 2 N c_cell (cell, via and wire per cell; an assumption,
  stated with the result);
- ``column``: the node's real column: the bias row at V_source, 784 rows at V_source x_m(k) and
  their inverted copies, one weight cell per row whose conductance follows that sample's weight
  (eq. 3), one C_parallel cell per row (eq. 4). For validation windows: ``norton`` equals it.

Front ends between the column node and the neuron (:data:`FRONT_ENDS`):

- ``direct``: the neuron's input on the column node as it is (what the paper's schematic does);
- ``recalibrated`` (voltage neuron): the paper's R_load path as the ``rload_front_end`` block, the
  voltage neuron with eq. 8's gain multiplied by (1 + G_col R_load), since the column takes the rest
  of I_sc, for the window's G_col and V_source, and the chain's offset trim and gain correction
  solved for that gain on the loaded input by the block's search (:func:`calibrate_rload_front_end`);
- ``virtual_ground`` (current neuron): the ``vg_front_end`` block, a regulated common gate that
  holds the column node at 0 V (G_in about 16 S) and mirrors its current, scaled to the paper's
  current per unit z, into the neuron (docs/blocks/vg_front_end.md); it works for V_source in
  0.082..0.6 V and refuses the paper's 1 mV (its output resistance would fall below the neuron's
  input resistor);
- ``ideal_virtual_ground`` (current neuron): a bound, not a design: the column node held at
  exactly 0 V and its whole current, scaled by 1 mV / V_source, delivered to the neuron by a
  noiseless, offset-free, infinitely fast current mirror (only the column's own noise remains).

Row gating (``row_gating``): a row whose input is 0 in a sample has both its cells switched off the
column (ideal row switches), so G_col(k) is that of the driven rows and the bias row alone
(:meth:`circuits.hardware.HardwareModel.gated_column_conductance_S`): the read energy is the same (an
undriven row takes none), the column's thermal noise and the front end's e_n G_col fall with the share
of rows driven (docs/results/read_floor/), and G_col now changes from sample to sample, so the noise
density follows each sample's G_col and the front ends are set for the window's mean.

Parasitics (``parasitics``): the neuron's input capacitance ``c_in`` (current neuron) and output
loads ``c_load`` (both neurons) in the circuit. Noise (``noise``): the column's thermal noise
4kT G_col, R_load's 4kT/R_load, and the front end's input voltage noise e_n times the conductance
it sees, as one seeded current source on the column node (numpy Gaussian samples every T/25,
linearly interpolated, through the XSPICE filesource: ngspice 39's ``trnoise`` cannot be seeded,
docs/read_path.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.conditions import TEMP_DEFAULT_C, TEMP_RANGE_C, ZERO_C_K
from circuits.device import BOLTZMANN_J_PER_K, ELEMENTARY_CHARGE_C, PAPER, SIMULATION_TEMPERATURE_K, four_kt_J
from circuits.errors import InputError
from circuits.hardware import CROSSBAR_ROWS, HardwareModel
from circuits.blocks.vg_front_end import NEURON_GAIN_RANGE
from circuits.params import spice_number
from circuits.validate import check_choice, check_int, check_real
from cosim.cosimulation.stimulus import HeldStream, SampledWaveform, filesource_vector_card, source_card

READ_MODELS = ("ideal", "norton", "column")
#: Front ends per neuron kind; the first is the default for a loaded column.
FRONT_ENDS = {"voltage": ("recalibrated", "direct"), "current": ("direct", "virtual_ground", "ideal_virtual_ground")}
FRONT_ENDS["current_opfree"] = FRONT_ENDS["current"]  # the same current neuron, another feedback


def shot_noise_crossover_V(temp_K: float = SIMULATION_TEMPERATURE_K) -> float:
    """The read voltage above which a biased tunnel junction's shot noise 2qGV exceeds its thermal noise 4kTG (V):
    2kT/q at ``temp_K``. The co-simulation's noise is the thermal part only."""
    return 2 * BOLTZMANN_J_PER_K * temp_K / ELEMENTARY_CHARGE_C


#: 2kT/q at 27 C: 51.7 mV.
SHOT_NOISE_CROSSOVER_V = shot_noise_crossover_V()
#: Rows of one column: the bias row and the 784 inputs.
N_ROWS = CROSSBAR_ROWS
#: Capacitance per cell on the column line (F): MgO junction 0.25-2.2 fF, column wire 0.1-0.4 fF,
#: via 0.02-0.1 fF: 1.25 fF is the middle of 0.37..2.7 fF (hand estimate, docs/read_path.md).
C_CELL_F = 1.25e-15
#: Noise samples per sample period (the source's bandwidth is about 1/(3 T/25)).
NOISE_POINTS_PER_SAMPLE = 25
#: Input voltage noise density of each front end (V/sqrt(Hz)) at 10 MHz (the white part), measured with
#: ngspice ``.noise`` by the front end block's characterization (noise_equivalent_voltage_10MHz_V_per_rtHz;
#: tests/test_read_path.py keeps each equal to the stored reference):
#: - the R_load path (rload_front_end, the gain chain's first stage: op-amp plus its ~10 kOhm gain
#:   resistors), 15.30 nV/sqrt(Hz) referred to its input, its 1/f part (38 nV/sqrt(Hz) at 0.1 MHz) not
#:   in the transient;
#: - the virtual-ground block's booster, 3.31 nV/sqrt(Hz).
#: The direct current-neuron input adds none here: its pair's own noise is not modelled (stated with
#: the result).
FRONT_END_NOISE_V_PER_RTHZ = {"recalibrated": 15.30e-9, "direct": 0.0, "ideal_virtual_ground": 0.0,
                              "virtual_ground": 3.31e-9}


#: Input voltage noise the ideal virtual ground may be given (V/sqrt(Hz)): none to 10x vg_front_end's.
FRONT_END_E_N_RANGE_V_PER_RTHZ = (0.0, 33e-9)


def front_end_e_n(front_end: str, given: float | None = None) -> float:
    """A front end's white input voltage noise (V/sqrt(Hz)): ``given`` (the ideal virtual ground's, set by the
    user), else the front end's measured one (:data:`FRONT_END_NOISE_V_PER_RTHZ`)."""
    return FRONT_END_NOISE_V_PER_RTHZ[front_end] if given is None else given


def check_front_end_e_n(given: float, front_end: str | None, field: str) -> None:
    """A given input noise (V/sqrt(Hz)) must be in range and the ideal virtual ground's: the other front ends
    have their measured noise. Refused naming ``field``."""
    check_real(field, given, *FRONT_END_E_N_RANGE_V_PER_RTHZ, unit="V/rtHz")
    if front_end != "ideal_virtual_ground":
        raise InputError("applies only with front_end = ideal_virtual_ground (vg_front_end and the R_load "
                         "path have their own measured noise)", field)


#: Read voltages per unit input the read path accepts (V): a tenth of the paper's 1 mV to 0.5 V, below
#: the 0.6 V supply; which part of it a neuron can be sized for: harness.v_source_range.
V_SOURCE_RANGE_V = (1e-4, 0.5)
#: The ideal virtual ground's current gains into the neuron (times eq. 7's current per unit z at 1 mV): beyond
#: vg_front_end's NEURON_GAIN_RANGE (what its designed output side serves) up to 32, where the current neuron, sized
#: for w_max / neuron_gain, stays within its w_max range (>= 0.5) at the golden stream's w_max of 21.54 (up to a gain
#: of 43; the paper gives no w_max).
IDEAL_NEURON_GAIN_RANGE = (1.0, 32.0)
#: Capacitances per column cell the read path accepts (F).
C_CELL_RANGE_F = (0.0, 20e-15)


@dataclass(frozen=True)
class ReadPath:
    """How the neuron is fed: read-path model, read voltage, front end, parasitics, noise."""

    model: str = "ideal"
    v_source_V: float = PAPER.V_source_V
    front_end: str | None = None  # None: the neuron's default (FRONT_ENDS[neuron][0]) for norton/column
    c_cell_F: float | None = None  # None: C_CELL_F for norton/column
    parasitics: bool = False
    noise: bool = False
    noise_seed: int = 0
    row_gating: bool = False  # undriven rows (x_m = 0) switched off the column, per sample
    # the ideal virtual ground given a white input voltage noise (V/sqrt(Hz)): what e_n a design needs; it acts
    # with noise only (the command line and sweeps refuse it without; the read ladder carries it to its noise step)
    front_end_e_n_V_per_rtHz: float | None = None
    # the (ideal or vg_front_end) virtual ground delivers neuron_gain x eq. 7's current per unit z at 1 mV, and the
    # neuron's r_in is sized for it (r_in / neuron_gain): the same input swing, a neuron_gain times faster input pole
    neuron_gain: float = 1.0
    # the temperature (C) of the column's thermal noise: the harness sets it to its engine's, the circuits' own
    # (:func:`cosim.cosimulation.harness.run`); the cells' conductances do not depend on it
    temp_C: float = TEMP_DEFAULT_C

    def __post_init__(self) -> None:
        check_choice("read", self.model, READ_MODELS)
        check_real("temp_C", self.temp_C, *TEMP_RANGE_C, unit="C")
        check_real("v_source_V", self.v_source_V, *V_SOURCE_RANGE_V, unit="V")
        check_int("noise_seed", self.noise_seed, 0, 2 ** 32 - 1)
        if self.model == "ideal":
            for name, value in (("front_end", self.front_end), ("c_cell_F", self.c_cell_F)):
                if value is not None:
                    raise InputError("needs a column: give read = norton or column (the ideal read path "
                                     "is a current source with no column and no front end)", name)
            if self.noise:
                raise InputError("needs a column: give read = norton or column (an ideal current source "
                                 "has no thermal noise to model)", "noise")
            if self.row_gating:
                raise InputError("needs a column: give read = norton or column (an ideal current source has "
                                 "no rows to switch off)", "row_gating")
        if self.c_cell_F is not None:
            check_real("c_cell_F", self.c_cell_F, *C_CELL_RANGE_F, unit="F")
        check_real("neuron_gain", self.neuron_gain,
                   *(IDEAL_NEURON_GAIN_RANGE if self.front_end == "ideal_virtual_ground" else NEURON_GAIN_RANGE))
        if self.neuron_gain != 1.0 and self.front_end not in ("virtual_ground", "ideal_virtual_ground"):
            raise InputError("applies only with front_end = virtual_ground or ideal_virtual_ground (a front end that "
                             "scales the column's current into the neuron)", "neuron_gain")
        if self.front_end_e_n_V_per_rtHz is not None:
            check_front_end_e_n(self.front_end_e_n_V_per_rtHz, self.front_end, "front_end_e_n")

    @property
    def loaded(self) -> bool:
        return self.model != "ideal"

    @property
    def v_scale(self) -> float:
        """Read current per unit z relative to the paper's 1 mV."""
        return self.v_source_V / PAPER.V_source_V

    def front_end_current_gain(self, neuron: str) -> float:
        """Neuron input current per ampere of the column's short-circuit current (the front end's
        scaling; the R_load path's loss is recalibrated in its gain instead)."""
        if self.front_end_for(neuron) in ("virtual_ground", "ideal_virtual_ground"):
            return self.neuron_gain / self.v_scale
        return 1.0

    @property
    def c_col_F(self) -> float:
        return 2 * N_ROWS * (C_CELL_F if self.c_cell_F is None else self.c_cell_F)

    def e_n_V_per_rtHz(self, front_end: str) -> float:
        """The front end's white input voltage noise (V/sqrt(Hz)): the one given, else its measured value."""
        return front_end_e_n(front_end, self.front_end_e_n_V_per_rtHz)

    def front_end_for(self, neuron: str) -> str | None:
        """The front end of this read path for a neuron kind (None: the ideal source, none)."""
        if not self.loaded:
            return None
        allowed = FRONT_ENDS[neuron]
        if self.front_end is None:
            return allowed[0]
        if self.front_end not in allowed:
            raise InputError(f"{self.front_end!r} is not a front end of the {neuron} neuron; allowed: "
                             f"{', '.join(allowed)}", "front_end")
        return self.front_end

    def label(self) -> str:
        """Short name of the variant, e.g. ``norton + parasitics + noise``."""
        parts = ([self.model] + (["row gating"] if self.row_gating else []) + (["parasitics"] if self.parasitics else [])
                 + (["noise"] if self.noise else []))
        return " + ".join(parts)

    def idealisations(self, neuron: str) -> list[str]:
        """What this read path leaves out, in words (printed beside the figures)."""
        left = []
        front_end = self.front_end_for(neuron)
        if not self.loaded:
            left.append("crossbar as an ideal current source (no column conductance, no front end)")
        if not self.parasitics:
            left.append("no neuron input/output capacitance")
        if not self.noise:
            left.append("no noise")
        else:
            if front_end in ("direct", "ideal_virtual_ground") and neuron != "voltage":
                left.append("the neuron pair's own device noise is not modelled")
            if front_end in ("recalibrated", "virtual_ground"):
                left.append("the front end's 1/f noise (below about 1 MHz) is not in the transient: optimistic")
            shot = "no tunnel shot noise"
            crossover = shot_noise_crossover_V(self.temp_K)
            if self.v_source_V > crossover:
                shot += (f" (at V_source {self.v_source_V * 1e3:.3g} mV above 2kT/q = "
                         f"{crossover * 1e3:.3g} mV it exceeds the cells' thermal noise: optimistic)")
            left.append(shot)
            if note := e_n_temperature_note(self.temp_C, front_end, self.front_end_e_n_V_per_rtHz):
                left.append(note)
        if front_end == "ideal_virtual_ground" and self.loaded:
            if self.front_end_e_n_V_per_rtHz is None:
                left.append("an ideal virtual-ground front end (no offset, no noise, no delay: a bound)")
            else:
                left.append(f"an ideal virtual-ground front end given a white input noise of "
                            f"{self.front_end_e_n_V_per_rtHz * 1e9:.4g} nV/rtHz (no offset, no delay, no 1/f noise, no "
                            "power: what a front end of that noise costs at least is in docs/results/front_end_floor)")
        if self.row_gating:
            left.append("row gating with ideal switches (no on-resistance, charge injection or leakage; their "
                        "gate energy, measured in docs/results/row_switches as more than the read they gate, and the "
                        "row drivers are not counted)")
        left.append("no read disturb of the domain walls by the read current")
        left.append("the cells without mismatch and as at 27 C (their conductances and TMR do not depend on the "
                    "temperature here); no wire resistance")
        return left

    @property
    def temp_K(self) -> float:
        return self.temp_C + ZERO_C_K


def e_n_temperature_note(temp_C: float, front_end: str, e_n_given_V_per_rtHz: float | None) -> str | None:
    """Off 27 C, where the noise has a front end's e_n (measured, or given to the ideal virtual ground), the words
    that it stays the 27 C one while the thermal noise is at ``temp_C``; else None."""
    if temp_C == TEMP_DEFAULT_C or (front_end not in ("recalibrated", "virtual_ground") and e_n_given_V_per_rtHz is None):
        return None
    return f"the thermal noise at {temp_C:g} C, but the front end's e_n as measured or given for 27 C"


@dataclass
class ReadPathCircuit:
    """The cards of a read path and what the harness connects to them."""

    lines: list[str]
    input_node: str  # the node the neuron's input port connects to
    saves: list[str] = field(default_factory=list)
    notes: dict = field(default_factory=dict)  # numbers reported with the result (G_col, C_col, ...)
    #: the front end's supply sources: (element, node, volts), counted by the co-simulation's energy
    supplies: list[tuple[str, str, float]] = field(default_factory=list)
    #: the column node (loaded paths; the read energy takes its voltage), or None on the ideal path
    column_node: str | None = None


def column_conductance_per_sample(stream: Mapping, row_gating: bool = False) -> np.ndarray:
    """G_col (S) of every sample, from the weight sum the stream carries; with ``row_gating``, of the rows
    each sample drives (from the stream's inputs and its weights at each read)."""
    if "sum_w" not in stream:
        raise InputError("this stream has no weights (sum_w): the column models need streams computed by "
                         "this version (regenerate them, or use read = ideal)", "read")
    hw = HardwareModel(float(stream["w_max"]))
    if not row_gating:
        return hw.column_conductance_S(np.asarray(stream["sum_w"], float))
    from cosim.training.streams import weights_per_sample

    if "x_pixels" not in stream or "w_start" not in stream:
        raise InputError("this stream has no inputs (x_pixels, w_start): row gating needs streams computed by "
                         "this version", "row_gating")
    x = np.asarray(stream["x_pixels"], float) / float(stream["pixel_scale"])
    return hw.gated_column_conductance_S(weights_per_sample(stream), x)


def front_end_g_col_S(read: ReadPath, stream: Mapping) -> float | None:
    """The G_col a front end is set for on this window: None, the mean weight sum's (the front ends take the
    weight sum; G_col is linear in it), or with row gating the mean over the samples of the driven rows'."""
    return float(np.mean(column_conductance_per_sample(stream, True))) if read.row_gating else None


def noise_density_A2_per_Hz(g_col_S, front_end: str, r_load_ohm: float | None, e_n_V_per_rtHz: float | None = None,
                            temp_K: float = SIMULATION_TEMPERATURE_K):
    """One-sided current noise density on the column node (A^2/Hz): the column's 4kT G_col, the
    front end's 4kT/R_load (R_load path), and its input voltage noise e_n times the conductance it
    sees (G_col, plus 1/R_load on the R_load path). ``g_col_S``: a conductance (S) or an array of them;
    ``e_n_V_per_rtHz``: the front end's e_n when not its measured one (:attr:`ReadPath.front_end_e_n_V_per_rtHz`);
    ``temp_K``: the resistors' temperature (K; the e_n stays the one given or measured)."""
    kt4 = four_kt_J(temp_K)
    g_load = 1.0 / r_load_ohm if r_load_ohm else 0.0
    e_n = front_end_e_n(front_end, e_n_V_per_rtHz)
    return kt4 * (g_col_S + g_load) + (e_n * (g_col_S + g_load)) ** 2


def noise_waveform(n_samples: int, t_sample_s: float, density_A2_per_Hz, seed: int) -> SampledWaveform:
    """Gaussian current samples every T/25 with variance S/(2 dt) (linear interpolation between
    them, as trnoise does): white noise of one-sided density S up to about 1/(3 dt). ``density_A2_per_Hz``:
    one S, or one per sample (each sample's points take its own; the last point the last sample's)."""
    dt = t_sample_s / NOISE_POINTS_PER_SAMPLE
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x6E6F6973]))
    density = np.asarray(density_A2_per_Hz, float)
    if density.ndim:
        if density.shape != (n_samples,):
            raise ValueError(f"one density per sample: {n_samples} expected, got {density.shape}")
        density = np.append(np.repeat(density, NOISE_POINTS_PER_SAMPLE), density[-1])
        return SampledWaveform(rng.standard_normal(density.size) * np.sqrt(density / (2 * dt)), dt)
    values = rng.standard_normal(n_samples * NOISE_POINTS_PER_SAMPLE + 1) * math.sqrt(float(density) / (2 * dt))
    return SampledWaveform(values, dt)


def build_read_path(read: ReadPath, neuron: str, stream: Mapping, t_sample_s: float, t_edge_s: float,
                    data_dir: Path | None, r_load_ohm: float | None = None) -> ReadPathCircuit:
    """The read-path cards for ``stream`` (per-sample arrays), the node the neuron connects to, and
    the numbers it was built with. ``r_load_ohm``: the neuron's input load on the R_load path."""
    i_read = np.asarray(stream["I_read_A"], float) * read.v_scale

    def held(values) -> HeldStream:
        return HeldStream(np.asarray(values, dtype=float), t_sample_s, t_edge_s)

    if not read.loaded:
        return ReadPathCircuit([source_card("iread", "0", "iin", held(i_read), "i", data_dir)], "iin",
                               notes={"read": "ideal", "v_source_V": read.v_source_V})
    front_end = read.front_end_for(neuron)
    g_col = column_conductance_per_sample(stream, read.row_gating)
    lines = [f"* read path: {read.model} column of {N_ROWS} rows x 2 cells, V_source {spice_number(read.v_source_V)} V, "
             f"front end {front_end}"]
    if read.model == "norton":
        lines += [source_card("iread", "0", "col", held(i_read), "i", data_dir),
                  source_card("vgcol", "gcol", "0", held(g_col), "v", data_dir),
                  "* the column's output conductance G_col(k): v(gcol) volts = G_col siemens",
                  "bgcol col 0 i=v(col)*v(gcol)"]
    else:
        lines += column_cards(read, stream, held, data_dir)
    lines.append(f"ccol col 0 {spice_number(read.c_col_F)}")
    input_node = "col"
    supplies = []
    if front_end == "ideal_virtual_ground":
        input_node = "fe_out"
        lines += ["* ideal virtual ground: the column held at 0 V, its current mirrored into the neuron",
                  "vvg col 0 dc 0", f"fvg 0 fe_out vvg {spice_number(read.front_end_current_gain(neuron))}"]
    elif front_end == "virtual_ground":
        input_node = "fe_out"
        fe_lines, fe_values, supplies = virtual_ground_cards(read, stream)
        lines += fe_lines
    saves = ["v(col)"]
    notes = {"read": read.model, "front_end": front_end, "v_source_V": read.v_source_V,
             **({"front_end_mirror_ratio": fe_values["mirror_ratio"]} if front_end == "virtual_ground" else {}),
             "g_col_S": {"min": float(g_col.min()), "max": float(g_col.max()), "mean": float(g_col.mean())},
             "row_gating": read.row_gating, "neuron_gain": read.neuron_gain,
             "c_col_F": read.c_col_F, "c_cell_F": read.c_col_F / (2 * N_ROWS), "c_cell_assumed": True}
    if read.noise:
        # without gating G_col moves by < 0.1 % over a window: its mean stands for all samples; with gating it
        # moves up to several times, and each sample's noise takes its own
        r_load = r_load_ohm if front_end == "recalibrated" else None
        e_n = read.e_n_V_per_rtHz(front_end)
        if read.row_gating:
            per_sample = noise_density_A2_per_Hz(g_col, front_end, r_load, e_n, read.temp_K)
            density = float(np.mean(per_sample))
        else:
            per_sample = density = noise_density_A2_per_Hz(float(g_col.mean()), front_end, r_load, e_n, read.temp_K)
        wave = noise_waveform(len(i_read), t_sample_s, per_sample, read.noise_seed)
        if data_dir is None:
            raise ValueError("noise needs a data_dir for its filesource")
        lines.append(wave.filesource_card("inoise", "0", "col", "i", Path(data_dir) / "inoise.txt"))
        notes["noise_model"] = {"seed": read.noise_seed, "density_A2_per_Hz": density, "temp_C": read.temp_C,
                          "front_end_e_n_V_per_rtHz": e_n,
                          "rms_per_sample_A": math.sqrt(density / (2 * t_sample_s)),
                          "points_per_sample": NOISE_POINTS_PER_SAMPLE}
    return ReadPathCircuit(lines, input_node, saves, notes, supplies, "col")


def virtual_ground_values(read: ReadPath, stream: Mapping) -> dict:
    """vg_front_end's parameters for this V_source and the window's mean weight sum (refused, naming
    v_source, where the block cannot serve it)."""
    from circuits.blocks.vg_front_end import cosim_overrides
    from circuits.registry import get_block

    return get_block("vg_front_end").resolve(cosim_overrides(read.v_source_V, float(stream["w_max"]),
                                                             float(np.mean(np.asarray(stream["sum_w"], float))),
                                                             front_end_g_col_S(read, stream), read.neuron_gain))


def virtual_ground_cards(read: ReadPath, stream: Mapping) -> tuple[list[str], dict, list]:
    """The vg_front_end block between ``col`` and ``fe_out``, with its supplies; its mirror set for
    this V_source and this window's mean G_col (:func:`virtual_ground_values`; the block refuses V_source
    it cannot serve).
    Returns the cards, the block's values and its supply sources (element, node, volts)."""
    from circuits.registry import get_block
    from circuits.render import instance_card, port_nets, render_subckt

    block = get_block("vg_front_end")
    values = virtual_ground_values(read, stream)
    lines = ["* virtual-ground front end (vg_front_end): holds col at 0 V, mirrors its current into fe_out",
             render_subckt(block, values, "frontend").rstrip("\n")]
    nets = port_nets(block, values, "fe", {"col": "col", "out": "fe_out"})
    supplies = [(f"v{p.name}_fe", f"{p.name}_fe", float(values[p.bias_param]))
                for p in block.port_list(values) if p.kind == "supply"]
    lines += [f"{element} {node} 0 dc {spice_number(volts)}" for element, node, volts in supplies]
    lines.append(instance_card("frontend", block, values, "frontend", nets))
    return lines, values, supplies


def column_cards(read: ReadPath, stream: Mapping, held, data_dir: Path | None) -> list[str]:
    """The node's 785-row column: rows at V_source x_m(k) (bias row x_0 = 1), inverted rows at
    -V_source x_m(k) through C_parallel (eq. 4), weight cells of conductance scale w_m(k) + C_parallel
    (eq. 3) following each sample's weights (B sources controlled by filesource nodes)."""
    from cosim.training.streams import weights_per_sample

    if data_dir is None:
        raise ValueError("the column model needs a data_dir for its filesources")
    hw = HardwareModel(float(stream["w_max"]))
    x = np.asarray(stream["x_pixels"], float) / float(stream["pixel_scale"])
    cells = hw.conductance_S(weights_per_sample(stream))  # (n, 785), eq. 3
    rows = [f"row{m}" for m in range(1, N_ROWS)]
    gates = [f"g{m}" for m in range(N_ROWS)]
    if read.row_gating:  # an undriven row's two cells off the column: conductance 0 in that sample
        driven = np.concatenate([np.ones((x.shape[0], 1), bool), x != 0.0], axis=1)
        cells = cells * driven
    lines = [f"vrow0 row0 0 dc {spice_number(read.v_source_V)}",
             filesource_vector_card("arows", rows, [held(read.v_source_V * x[:, m]) for m in range(N_ROWS - 1)],
                                    Path(data_dir) / "rows.txt"),
             filesource_vector_card("acells", gates, [held(cells[:, m]) for m in range(N_ROWS)],
                                    Path(data_dir) / "cells.txt")]
    if read.row_gating:
        pars = [f"p{m}" for m in range(N_ROWS)]
        lines.append(filesource_vector_card("apars", pars, [held(PAPER.C_parallel_S * driven[:, m])
                                                            for m in range(N_ROWS)], Path(data_dir) / "pars.txt"))
    r_par = spice_number(1.0 / PAPER.C_parallel_S)
    for m in range(N_ROWS):
        lines += [f"erowneg{m} rowneg{m} 0 row{m} 0 -1",
                  f"bpar{m} rowneg{m} col i=(v(rowneg{m})-v(col))*v(p{m})" if read.row_gating
                  else f"rpar{m} rowneg{m} col {r_par}",
                  f"bcell{m} row{m} col i=(v(row{m})-v(col))*v(g{m})"]
    return lines


# ----------------------------------------------------------------- the loaded R_load path

#: Front ends that are a block containing the neuron (rather than a circuit in front of its input):
#: the recalibrated R_load path is the ``rload_front_end`` block, the voltage neuron with eq. 8's gain
#: set for the column (docs/blocks/rload_front_end.md).
NEURON_FRONT_END_BLOCKS = {"recalibrated": "rload_front_end"}
#: rload_front_end parameters the read path sets (the window's G_col, the read voltage): not neuron overrides.
READ_PATH_SET = ("g_col", "v_source")


def neuron_block_for(read: ReadPath, neuron: str) -> str | None:
    """The block that stands for the neuron with this read path's front end, or None: the neuron's own."""
    return NEURON_FRONT_END_BLOCKS.get(read.front_end_for(neuron))


def recalibrated_overrides(read: ReadPath, stream: Mapping) -> dict:
    """rload_front_end's parameters for this window: eq. 8's gain set for V_source and the window's mean
    G_col (its mean weight sum; G_col is linear in it), the block's calibrated trims as the start."""
    from circuits.blocks.rload_front_end import cosim_overrides

    return cosim_overrides(read.v_source_V, float(stream["w_max"]), float(np.mean(np.asarray(stream["sum_w"], float))),
                           front_end_g_col_S(read, stream))


_CALIBRATIONS: dict = {}


def calibrate_rload_front_end(engine, values: Mapping[str, float]) -> dict:
    """The chain's trim and ratio correction for this window's G_col and V_source, solved on the block's
    testbench by its operating-point search (:func:`circuits.blocks.rload_front_end.solve_trims`, from the
    values given: the block's calibrated defaults unless overridden). Cached per process: the windows of
    one long co-simulation share it. Returns the solved values (named as the parameters), what was
    measured with them (``residual_offset_V`` at the chain output and in units of z, ``gain_error_pct``),
    the passes, and the starting values (``start``)."""
    from circuits.blocks.rload_front_end import calibration_names, solve_trims

    key = tuple(sorted(values.items()))
    if key not in _CALIBRATIONS:
        names = calibration_names(values)
        solved = solve_trims(lambda text, analyses: engine.run(text, analyses, timeout_s=120), values)
        _CALIBRATIONS[key] = {**solved, "g_col_S": values["g_col"], "v_source_V": values["v_source"],
                              "start": {k: values[k] for k in names}}
    return dict(_CALIBRATIONS[key])
