"""The least read-side energy any front end allows, bounded by one PTM 65 nm transistor (issue 19's realistic read).

The read floor (:mod:`cosim.circuit_training.read_floor`, docs/results/read_floor/) gives E_read x sigma_z^2 per
read architecture twice: with the column's own noise alone (A0) and with vg_front_end's input voltage noise
e_1 = 3.31 nV/rtHz (A0 + B1). The front end's part is proportional to e_n^2 in every architecture (e_n G_col on a
virtual ground, e_n across the string for resistance summation), so with input noise e_n it is B1 (e_n / e_1)^2.

A front end's input voltage noise is at least the channel noise of the one transistor that senses the node:
e_n^2 >= 4kT gamma / gm. That transistor's bias current I_D = gm / (gm/I_D) flows between the blocks' supplies
(V_span = vdd - vss) for the whole sample T, so a front end of noise e_n costs at least

    E_fe = I_D V_span T = c / e_n^2,    c = 4kT gamma V_span T / (gm/I_D).

At a target sigma_z the read then costs E_read = (A0 + B1 e_n^2 / e_1^2) / sigma_z^2, and the sum is least at
e_n^2 = e_1 sigma_z sqrt(c / B1):

    E_min = A0 / sigma_z^2 + 2 sqrt(B1 c) / (e_1 sigma_z),

half of the second term in the front end, half in the extra read energy its noise asks. Nothing else a real
front end has (a differential pair's second device, the loads, the bias path that sets G_in, 1/f noise) is in
it, so every real design is above it. The transistor is measured (:func:`measure`): a PTM 65 nm NMOS, W = 1 um,
at V_ds = vdd over V_gs, with ngspice: I_D / W (.op), gm (AC at 1 kHz), f_T (where the AC |i_d / i_g| = 1) and
gamma = S_white / (4kT gm), S_white the white part of the drain current noise (S = S_white + A / f fitted at
f_T / 20 and f_T / 2). The bound takes the bias point with the least gamma / (gm/I_D)
whose f_T reaches F_T_PER_RATE / T: a virtual-ground loop that settles to 1 % in half the sample needs about
ln(100) / (pi T) = 1.47 / T of closed-loop bandwidth, and a decade of loop gain there.

Targets (:func:`targets_sigma_z`): the read floor's (ideal circuits; the bias write's own 0.093), the largest
sigma_z the loop learned through, and the realistic one (:data:`REALISTIC`), measured here: the op-amp-free path's
own i_write NRMSE with parasitics and row gating behind the noiseless ideal virtual ground, at the neuron gain of
:data:`NEURON_GAINS` that errs least (:func:`circuits_nrmse`), and the read noise that leaves to 0.10. The gated
golden optima are then co-simulated (:func:`check_row`): the ideal virtual ground given the bound's e_n, at its
V_source, with noise over :data:`CHECK_SEEDS` seeds.

What this leaves out (:data:`LEAVES_OUT`, written with every table): the read floor's own omissions, the
front end's every noise source but one channel, 1/f noise, its gain, offset and settling, and any power but that
transistor's bias.

    python -m cosim.circuit_training.front_end_floor --out docs/results/front_end_floor

writes front_end_floor.json, .csv and .md from the committed read floor, a fresh device measurement and the
co-simulations (about 35 s).
"""

from __future__ import annotations

import io
import math
import sys

import numpy as np

from circuits.blocks.vg_front_end import SUPPLY_POWER_W
from circuits.device import FOUR_KT_J
from circuits.errors import InputError
from circuits.validate import check_real
from cosim.circuit_training.read_floor import allowed_sigma_z
from cosim.cosimulation.read_path import V_SOURCE_RANGE_V

#: Channel lengths the transistor is measured at (m).
LENGTHS_M = (60e-9, 100e-9, 150e-9, 250e-9)
#: Gate-source voltages of the bias points (V).
V_GS_V = tuple(round(0.15 + 0.05 * i, 2) for i in range(10))
#: The drain noise is analysed over this band (Hz) and its white part fitted at f_T / 20 and f_T / 2 (within the
#: band): above the card's flicker corner and below f_T, where the analysis's drain noise rises again.
NOISE_RANGE_HZ = (1e6, 1e11)
NOISE_FIT_PER_F_T = (0.05, 0.5)
#: The bias point must reach f_T >= F_T_PER_RATE / T (see the module's docs).
F_T_PER_RATE = 14.7
#: Sample times the bound is given at (s): issue 19's 1 ns and its stretch, 0.5 ns.
T_SAMPLES_S = (1e-9, 0.5e-9)
#: The learning path the realistic target is measured and the bound checked on: the op-amp-free path, issue 19's
#: 0.5 ns write pulses, on the golden stream with row gating (the cheapest read architecture).
COSIM_NEURON, COSIM_PULSE = "current_opfree", "0.5ns"
#: Noise seeds of each check of the bound in the co-simulation.
CHECK_SEEDS = 10
#: The target of the realistic read path: the circuits' own write NRMSE with parasitics, measured here per T.
REALISTIC = "circuits with parasitics"
#: The virtual ground's current gains into the neuron tried for the realistic target (ReadPath.neuron_gain: r_in
#: sized for it, so its r_in c_in pole is that much faster); the study takes the one with the least NRMSE.
NEURON_GAINS = (1.0, 2.0, 4.0, 8.0)
#: Cell resistance factors of the read floor the markdown lists (the JSON and CSV hold all).
MARKDOWN_RESISTANCE_FACTORS = (1.0, 100.0)

LEAVES_OUT = (
    "everything the read floor leaves out (its table's line)",
    "the front end as one transistor: its channel noise is its only noise and its bias current its only power "
    "(a differential pair doubles the noise power; loads, mirrors and the bias path that sets G_in add more)",
    "white noise only (1/f noise, offsets and their trims not counted)",
    f"the front end's gain error, nonlinearity and settling (its f_T is only held above {F_T_PER_RATE:g} / T)",
    "nominal devices at 27 C",
)


def _deck(lines: list[str]) -> str:
    from circuits.render import model_include

    return "\n".join(["* front-end transistor (PTM 65 nm NMOS, W = 1 um)", f".include {model_include()}", *lines]) + "\n"


def measure_point(engine, l_m: float, v_gs: float, v_ds: float) -> dict:
    """One bias point of a W = 1 um NMOS (source and bulk at 0 V): I_D/W, gm/I_D, f_T, gamma."""
    from circuits.netlist import AC, Noise, Op
    from circuits.params import spice_number

    device = [f"vg g 0 dc {spice_number(v_gs)} ac 1", f"vd d 0 dc {spice_number(v_ds)}",
              f"m1 d g 0 0 ptm65n w=1u l={spice_number(l_m)}"]
    i_d = -float(np.ravel(engine.run(_deck(device), [Op()])["i(vd)"])[0])
    ac = engine.run(_deck(device), [AC(20, 1e3, 1e12)])
    f = np.real(np.asarray(ac["frequency"]))
    i_drain, i_gate = np.abs(np.asarray(ac["i(vd)"])), np.abs(np.asarray(ac["i(vg)"]))
    gm = float(i_drain[0])
    ratio = i_drain / i_gate
    below = np.nonzero(ratio < 1.0)[0]
    if not below.size or below[0] == 0:
        raise RuntimeError(f"f_T not bracketed in 1 kHz..1 THz at L = {l_m:g} m, V_gs = {v_gs:g} V")
    k = below[0]
    # |i_d / i_g| falls as 1/f near f_T: interpolate log ratio against log f
    f_t = float(np.exp(np.interp(0.0, [-math.log(ratio[k - 1]), -math.log(ratio[k])], np.log(f[k - 1:k + 1]))))
    # drain noise into a noiseless 1 ohm transimpedance (h1): onoise is the drain current noise in A/rtHz
    nz = engine.run(_deck(device + ["h1 out 0 vd 1"]), [Noise("out", "vg", 10, *NOISE_RANGE_HZ)])
    vectors = nz.plot("noise").vectors
    f_n, s = np.real(np.asarray(vectors["frequency"])), np.real(np.asarray(vectors["onoise_spectrum"])) ** 2
    f1, f2 = (float(np.clip(f_t * x, *NOISE_RANGE_HZ)) for x in NOISE_FIT_PER_F_T)
    s1, s2 = (float(np.exp(np.interp(np.log(fx), np.log(f_n), np.log(s)))) for fx in (f1, f2))
    s_white = (s2 * f2 - s1 * f1) / (f2 - f1)  # S = S_white + A / f through both points
    return {"l_m": l_m, "v_gs_V": v_gs, "i_d_A_per_um": i_d, "gm_S_per_um": gm, "gm_per_id_per_V": gm / i_d,
            "f_t_Hz": f_t, "gamma": s_white / (FOUR_KT_J * gm), "noise_fit_Hz": [f1, f2],
            "flicker_share_at_f1": 1.0 - s_white / s1}


def measure(engine) -> dict:
    """Every bias point (:data:`LENGTHS_M` x :data:`V_GS_V`) at V_ds = vdd, and the supplies."""
    from cosim.circuit_training.row_switches import block_supplies_V

    vss, vdd = block_supplies_V()
    points = [measure_point(engine, l_m, v_gs, vdd) for l_m in LENGTHS_M for v_gs in V_GS_V]
    return {"vss_V": vss, "vdd_V": vdd, "v_ds_V": vdd, "w_um": 1.0, "points": points}


def best_point(points: list[dict], t_sample_s: float) -> dict:
    """The bias point with the least gamma / (gm/I_D) among those with f_T >= F_T_PER_RATE / T."""
    check_real("t_sample_s", t_sample_s, 1e-12, 1e-3, unit="s")
    fast = [p for p in points if p["f_t_Hz"] >= F_T_PER_RATE / t_sample_s]
    if not fast:
        raise InputError(f"no measured bias point reaches f_T >= {F_T_PER_RATE / t_sample_s / 1e9:.3g} GHz",
                         "t_sample_s")
    return min(fast, key=_noise_per_efficiency)


def _noise_per_efficiency(point: dict) -> float:
    """gamma / (gm/I_D) (V): what the front end's energy per noise goes as."""
    return point["gamma"] / point["gm_per_id_per_V"]


def _point_words(point: dict) -> dict:
    return {"l_m": point["l_m"], "v_gs_V": point["v_gs_V"], "gamma_per_gm_id_V": _noise_per_efficiency(point),
            "f_t_Hz": point["f_t_Hz"]}


def least_energy(a0_J: float, b1_J: float, e_1: float, sigma_z: float, t_sample_s: float, point: dict,
                 v_span_V: float) -> dict:
    """The least read-side energy per node and sample (J) at noise ``sigma_z``, with the front end as the one
    transistor at ``point``: E_read x sigma_z^2 = a0_J + b1_J (e_n / e_1)^2 and E_fe = c / e_n^2 (module docs)."""
    check_real("sigma_z", sigma_z, 0.0, lo_open=True)
    check_real("a0_J", a0_J, 0.0, lo_open=True, unit="J")
    check_real("b1_J", b1_J, 0.0, lo_open=True, unit="J")
    c = FOUR_KT_J * point["gamma"] * v_span_V * t_sample_s / point["gm_per_id_per_V"]
    u = e_1 * sigma_z * math.sqrt(c / b1_J)  # e_n^2 at the optimum (V^2/Hz)
    e_front = c / u
    e_read = (a0_J + b1_J * u / e_1 ** 2) / sigma_z ** 2
    gm = FOUR_KT_J * point["gamma"] / u
    i_d = gm / point["gm_per_id_per_V"]
    return {"e_min_J": e_read + e_front, "e_read_J": e_read, "e_front_end_J": e_front,
            "e_n_V_per_rtHz": math.sqrt(u), "gm_S": gm, "i_d_A": i_d, "width_um": i_d / point["i_d_A_per_um"]}


def targets_sigma_z(floor: dict, realistic: dict) -> dict:
    """{sample time (s): {target name: sigma_z}}: the read floor's allowed sigma_z (ideal circuits, the bias write's
    0.093), the largest sigma_z the loop learned through, and the realistic target (``realistic``: {T: its allowed
    sigma_z, None where the circuits with parasitics leave no noise budget})."""
    base = {f"circuits {c}": s for c, s in floor["meta"]["allowed_sigma_z"].items()}
    if floor["meta"].get("learning_sigma_z"):
        base["to learn"] = floor["meta"]["learning_sigma_z"]["value"]
    return {t: {**base, **({REALISTIC: realistic[t]} if realistic.get(t) is not None else {})} for t in T_SAMPLES_S}


def bound_rows(floor: dict, measured: dict, vg_power_W: float, targets: dict, neuron_gains: dict) -> list[dict]:
    """Per read-floor data set x architecture x cell resistance factor x sample time x target sigma_z (``targets``,
    from :func:`targets_sigma_z`): the bound, and vg_front_end as it is (its e_n, its supply power for the whole
    sample) beside it. ``neuron_gains``: {T: the neuron gain the realistic target was measured with}."""
    rows = []
    for (data, arch, k), fe in _read_energies(floor).items():
        for t in T_SAMPLES_S:
            for target, sigma in targets[t].items():
                bound, point = bound_at(floor, measured, data, arch, k, sigma, t)
                rows.append({"data": data, "architecture": arch, "resistance_factor": k, "target": target,
                             "sigma_z": sigma, "t_sample_s": t,
                             "neuron_gain": neuron_gains[t] if target == REALISTIC else 1.0, **bound,
                             "v_source_in_range": None if bound["v_source_V"] is None
                             else bool(bound["v_source_V"] <= V_SOURCE_RANGE_V[1]),
                             "bias_point": {"l_m": point["l_m"], "v_gs_V": point["v_gs_V"]},
                             "e_vg_front_end_J": fe["virtual_ground"] * 1e-12 / sigma ** 2 + vg_power_W * t})
    return rows


def _read_energies(floor: dict) -> dict:
    """{(data, architecture, resistance factor): {front end: the read floor's E x sigma_z^2 (pJ)}}."""
    by = {}
    for r in floor["rows"]:
        by.setdefault((r["data"], r["architecture"], r["resistance_factor"]), {})[r["front_end"]] = r["e_sigma2_pJ"]
    return by


def bound_at(floor: dict, measured: dict, data: str, architecture: str, resistance_factor: float, sigma_z: float,
             t_sample_s: float) -> tuple[dict, dict]:
    """The read side's least energy (:func:`least_energy`, the one-transistor front end at the best bias point for
    ``t_sample_s``) at read noise ``sigma_z`` on one of the read floor's data sets and architectures, with the read
    voltage it asks of current summation (None for resistance summation, which reads with a current); and the point."""
    fe = _read_energies(floor)[(data, architecture, resistance_factor)]
    a0, a1 = fe["ideal_virtual_ground"] * 1e-12, fe["virtual_ground"] * 1e-12
    point = best_point(measured["points"], t_sample_s)
    bound = least_energy(a0, a1 - a0, floor["meta"]["front_end_e_n_V_per_rtHz"]["virtual_ground"], sigma_z,
                         t_sample_s, point, measured["vdd_V"] - measured["vss_V"])
    g_read = floor["data"][data]["read_conductance_S"] / resistance_factor
    bound["v_source_V"] = (math.sqrt(bound["e_read_J"] / (t_sample_s * g_read)) if architecture != "resistance_sum"
                           else None)
    return bound, point


def _cosim_config(t_sample_s: float, read):
    from cosim.cosimulation.harness import CosimConfig

    return CosimConfig(neuron=COSIM_NEURON, pulse=COSIM_PULSE, t_sample=t_sample_s, read=read)


def golden_stream() -> dict:
    """The committed golden stream (never MNIST: the read floor's golden rows are on it)."""
    from cosim.cosimulation.harness import CosimConfig
    from cosim.training.streams import golden_stream_for

    c = CosimConfig(neuron=COSIM_NEURON)
    return golden_stream_for(c.node, c.epoch, c.start, c.stop)[0]


def realistic_read(neuron_gain: float = 1.0, parasitics: bool = True, **noise):
    """Issue 19's realistic read path as the op-amp-free studies co-simulate it: the norton column with row gating
    and (``parasitics``) the neuron's parasitics, behind the ideal virtual ground at ``neuron_gain``; ``noise``:
    ReadPath's read voltage and noise fields (without noise, V_source does not matter: it scales the current the
    virtual ground undoes)."""
    from cosim.cosimulation.read_path import ReadPath

    return ReadPath("norton", **{"v_source_V": 0.3, **noise}, front_end="ideal_virtual_ground", row_gating=True,
                    parasitics=parasitics, neuron_gain=neuron_gain)


def circuits_nrmse(engine, stream: dict, t_sample_s: float, neuron_gain: float = 1.0) -> float:
    """The path's own i_write NRMSE with parasitics and no noise at ``t_sample_s``: norton column with row gating,
    the noiseless ideal virtual ground at ``neuron_gain`` (V_source does not matter then: it scales the current
    it undoes)."""
    from cosim.cosimulation.harness import run

    return float(run(_cosim_config(t_sample_s, realistic_read(neuron_gain)), engine,
                     stream=stream).metrics["i_write"]["nrmse"])


def check_row(engine, stream: dict, row: dict, parasitics: bool, seeds: int = CHECK_SEEDS) -> dict:
    """Co-simulate a gated golden row's optimum: the ideal virtual ground given the bound's e_n, read at its
    V_source, with noise (and ``parasitics``) over ``seeds`` seeds: i_write NRMSE per seed and the read energy."""
    from cosim.cosimulation.harness import run_seeds

    if row["architecture"] != "current_sum_gated" or row["data"] != "golden" or row["resistance_factor"] != 1.0:
        raise InputError("the co-simulation checks gated golden rows with the cells as they are", "row")
    read = realistic_read(row["neuron_gain"], parasitics, v_source_V=row["v_source_V"], noise=True,
                          front_end_e_n_V_per_rtHz=row["e_n_V_per_rtHz"])
    runs, spread = run_seeds(_cosim_config(row["t_sample_s"], read), engine, stream, seeds)
    return {"target": row["target"], "t_sample_s": row["t_sample_s"], "parasitics": parasitics, "seeds": seeds,
            "neuron_gain": row["neuron_gain"],
            "v_source_V": row["v_source_V"], "e_n_V_per_rtHz": row["e_n_V_per_rtHz"],
            "i_write_nrmse_per_seed": [float(r.metrics["i_write"]["nrmse"]) for r in runs],
            "i_write_nrmse_mean": spread["i_write.nrmse"]["mean"], "i_write_nrmse_std": spread["i_write.nrmse"]["std"],
            "read_energy_J": float(runs[0].energy["per_sample_mean_J"]["read"]), "bound_read_energy_J": row["e_read_J"],
            "neuron_energy_J": float(runs[0].energy["per_sample_mean_J"]["neuron"])}


def front_end_floor(engine, mnist=None, log=None) -> dict:
    """The study, as a dict for JSON (``mnist`` unused: the read floor it builds on already holds the data)."""
    import json

    from cosim.paths import read_floor_path

    log = log or (lambda msg: None)
    path = read_floor_path()  # the study builds on the committed table, as the report reads it
    if path is None:
        raise InputError("needs the committed read floor (python -m cosim.circuit_training.read_floor)", "read_floor")
    floor = json.loads(path.read_text())
    measured = measure(engine)
    stream = golden_stream()
    z, Y = np.asarray(stream["z"], float), np.asarray(stream["Y"], float)
    by_gain = {t: {g: circuits_nrmse(engine, stream, t, g) for g in NEURON_GAINS} for t in T_SAMPLES_S}
    gains = {t: min(NEURON_GAINS, key=lambda g, t=t: by_gain[t][g]) for t in T_SAMPLES_S}
    circuits = {t: by_gain[t][gains[t]] for t in T_SAMPLES_S}
    realistic = {t: (allowed_sigma_z(z, Y, c) if c < floor["meta"]["nrmse_target"] else None) for t, c in circuits.items()}
    for t, c in circuits.items():
        log(f"T {t * 1e9:g} ns: the circuits with parasitics give i_write NRMSE "
            + ", ".join(f"{v:.4f} at neuron gain {g:g}" for g, v in by_gain[t].items())
            + (f": sigma_z <= {realistic[t]:.4g} at gain {gains[t]:g}" if realistic[t] else ": no noise budget left"))
    for t in T_SAMPLES_S:
        p = best_point(measured["points"], t)
        log(f"T {t * 1e9:g} ns: bias point L {p['l_m'] * 1e9:g} nm, V_gs {p['v_gs_V']:g} V: gm/I_D "
            f"{p['gm_per_id_per_V']:.3g} /V, gamma {p['gamma']:.3g}, f_T {p['f_t_Hz'] / 1e9:.3g} GHz")
    vg_power = SUPPLY_POWER_W
    rows = bound_rows(floor, measured, vg_power, targets_sigma_z(floor, realistic), gains)
    checks = []
    for target, parasitics in (("circuits 0.093", False), (REALISTIC, True)):
        for t in T_SAMPLES_S:
            found = golden_rows(rows, t, target, architecture="current_sum_gated")
            if found:
                row = found[0]
                log(f"co-simulating the bound's optimum: {target}, {t * 1e9:g} ns, {CHECK_SEEDS} seeds")
                checks.append(check_row(engine, stream, row, parasitics))
    return {"meta": {"command": "python -m cosim.circuit_training.front_end_floor --out docs/results/front_end_floor",
                     "read_floor": "docs/results/read_floor/read_floor.json",
                     "e_1_V_per_rtHz": floor["meta"]["front_end_e_n_V_per_rtHz"]["virtual_ground"],
                     "nrmse_target": floor["meta"]["nrmse_target"], "energy_target_pJ": floor["meta"]["energy_target_pJ"],
                     "f_t_per_rate": F_T_PER_RATE, "vg_front_end_power_W": vg_power,
                     "cosim": {"neuron": COSIM_NEURON, "pulse": COSIM_PULSE, "stream": "golden",
                               "circuits_nrmse_by_neuron_gain": {f"{t:g}": {f"{g:g}": v for g, v in by_gain[t].items()}
                                                                 for t in T_SAMPLES_S},
                               "neuron_gain": {f"{t:g}": g for t, g in gains.items()},
                               "circuits_nrmse_with_parasitics": {f"{t:g}": c for t, c in circuits.items()},
                               "realistic_sigma_z": {f"{t:g}": s for t, s in realistic.items()}},
                     "bias_point": {f"{t:g}": _point_words(best_point(measured["points"], t)) for t in T_SAMPLES_S},
                     "bias_point_without_f_t": _point_words(min(measured["points"], key=_noise_per_efficiency)),
                     "leaves_out": list(LEAVES_OUT) + [f"read floor: {x}" for x in floor["meta"]["leaves_out"]]},
            "measured": measured, "rows": rows, "checks": checks}


def golden_rows(rows: list[dict], t_sample_s: float, target: str, resistance_factor: float = 1.0,
                architecture: str | None = None) -> list[dict]:
    """The bound's golden-stream rows at one sample time, target and cell factor (of one architecture, if given)."""
    return [r for r in rows if r["data"] == "golden" and r["t_sample_s"] == t_sample_s and r["target"] == target
            and r["resistance_factor"] == resistance_factor and architecture in (None, r["architecture"])]


def headline(table: dict, t_sample_s: float, resistance_factor: float = 1.0, target: str = REALISTIC) -> dict | None:
    """The least bound over the architectures (golden stream) at one sample time, cell factor and target; None
    where that target has no row (the realistic target at a T where the circuits leave no noise budget)."""
    rows = golden_rows(table["rows"], t_sample_s, target, resistance_factor)
    return min(rows, key=lambda r: r["e_min_J"]) if rows else None


def check_for(table: dict, target: str, t_sample_s: float) -> dict | None:
    """The co-simulation check of the bound's optimum at a target and T, if it was run."""
    return next((c for c in table["checks"] if c["target"] == target and c["t_sample_s"] == t_sample_s), None)


def summary_line(table: dict | None) -> str:
    """One sentence for the report: the least read-side energy a realistic read allows at NRMSE <= 0.10, and what
    the co-simulation gives at that optimum."""
    if table is None:
        return "no committed front-end floor (python -m cosim.circuit_training.front_end_floor)"
    m, cos = table["meta"], table["meta"]["cosim"]
    words = (f"With the realistic read path (norton column, row gating, parasitics, noise) and the front end bounded by "
             f"one PTM 65 nm transistor's channel noise and bias current (docs/results/front_end_floor), i_write NRMSE "
             f"<= {m['nrmse_target']:g} on the golden stream costs at least")
    parts = []
    for t in T_SAMPLES_S:
        circuits = cos["circuits_nrmse_with_parasitics"][f"{t:g}"]
        gain = cos["neuron_gain"][f"{t:g}"]
        best = headline(table, t)
        if best is None:
            parts.append(f"at {t * 1e9:g} ns nothing: the circuits with parasitics alone give {circuits:.3g} "
                         f"(at their best neuron gain, {gain:g})")
            continue
        text = (f" {best['e_min_J'] * 1e12:.3g} pJ per node and sample on the read side at {t * 1e9:g} ns "
                f"({best['architecture']}: {best['e_read_J'] * 1e12:.3g} pJ in the cells at {best['v_source_V']:.3g} V, "
                f"{best['e_front_end_J'] * 1e12:.3g} pJ for a front end of {best['e_n_V_per_rtHz'] * 1e9:.3g} nV/rtHz; "
                f"the circuits alone give {circuits:.3g} with the neuron gain {gain:g})")
        check = check_for(table, REALISTIC, t)
        if check is not None:
            text += (f", and co-simulated at that optimum it gives {check['i_write_nrmse_mean']:.4f} +- "
                     f"{check['i_write_nrmse_std']:.4f} ({check['seeds']} seeds)")
        parts.append(text)
    ideal = headline(table, T_SAMPLES_S[0], target="circuits 0")
    k100 = headline(table, T_SAMPLES_S[0], 100.0)
    return (words + " " + "; ".join(p.strip() for p in parts) + f". With ideal circuits it would be {ideal['e_min_J'] * 1e12:.3g} pJ at 1 ns; "
            f"with cells 100x more resistive {k100['e_min_J'] * 1e12:.3g} pJ, but read at {k100['v_source_V']:.3g} V, "
            f"above the supplies. vg_front_end's e_n is {m['e_1_V_per_rtHz'] * 1e9:.3g} nV/rtHz. Target "
            f"{m['energy_target_pJ']:g} pJ for the whole node. Leaves out: row gating's switches; "
            + "; ".join(m["leaves_out"][1:5]) + ".")


CSV_FIELDS = ("data", "architecture", "resistance_factor", "target", "sigma_z", "t_sample_s", "neuron_gain", "e_min_J",
              "e_read_J",
              "e_front_end_J", "e_n_V_per_rtHz", "gm_S", "i_d_A", "width_um", "v_source_V", "v_source_in_range",
              "e_vg_front_end_J")


def table_csv(table: dict) -> str:
    import csv

    buf = io.StringIO()
    writer = csv.DictWriter(buf, CSV_FIELDS, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in table["rows"]:
        writer.writerow({k: ("" if v is None else f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def table_markdown(table: dict) -> str:
    m, meas = table["meta"], table["measured"]
    lines = ["# The least read-side energy a realistic front end allows (one PTM 65 nm transistor as the bound)", "",
             f"Per output node and sample: the column read plus the front end's bias, at the read noise sigma_z that "
             f"i_write NRMSE <= {m['nrmse_target']:g} allows, with the front end's input noise bounded by one "
             "transistor's channel noise 4kT gamma / gm and its power by that transistor's bias current across the "
             f"supplies ({meas['vdd_V'] - meas['vss_V']:g} V). Built on the committed read floor ({m['read_floor']}); "
             f"vg_front_end as it is ({m['e_1_V_per_rtHz'] * 1e9:.3g} nV/rtHz, {m['vg_front_end_power_W'] * 1e3:.3g} "
             f"mW) beside it. Target: {m['energy_target_pJ']:g} pJ for the whole node.", "",
             f"Regenerate: `{m['command']}`", "",
             f"## The transistor (NMOS, W = 1 um, V_ds = {meas['v_ds_V']:g} V; ngspice)", "",
             "| L nm | V_gs V | I_D uA/um | gm/I_D 1/V | f_T GHz | gamma (white) | 1/f share at f_T / 20 |",
             "|---|---|---|---|---|---|---|"]
    for p in meas["points"]:
        lines.append(f"| {p['l_m'] * 1e9:g} | {p['v_gs_V']:g} | {p['i_d_A_per_um'] * 1e6:.3g} | "
                     f"{p['gm_per_id_per_V']:.3g} | {p['f_t_Hz'] / 1e9:.3g} | {p['gamma']:.3g} | {p['flicker_share_at_f1']:.2f} |")
    free = m["bias_point_without_f_t"]
    cos = m["cosim"]
    lines += ["", f"The realistic target: {COSIM_NEURON} with {cos['pulse']} pulses on the golden stream, norton column "
              "with row gating, the noiseless ideal virtual ground and parasitics, gives i_write NRMSE "
              + "; ".join(f"at {float(t) * 1e9:g} ns " + ", ".join(f"{v:.4g} (neuron gain {g})" for g, v in gv.items())
                          for t, gv in cos["circuits_nrmse_by_neuron_gain"].items())
              + "; the study takes the least: " + ", ".join(
                  f"{cos['circuits_nrmse_with_parasitics'][t]:.4g} at gain {g:g} at {float(t) * 1e9:g} ns"
                  for t, g in cos["neuron_gain"].items())
              + "; the read noise allowed on top (in quadrature, to 0.10): "
              + ", ".join((f"sigma_z <= {sz:.4g}" if sz else "none") + f" at {float(t) * 1e9:g} ns"
                          for t, sz in cos["realistic_sigma_z"].items()) + "."]
    lines += ["", f"The bound takes the bias point with the least gamma / (gm/I_D) whose f_T >= {m['f_t_per_rate']:g} / T: "
              + "; ".join(f"at {float(t) * 1e9:g} ns L {p['l_m'] * 1e9:g} nm, V_gs {p['v_gs_V']:g} V "
                          f"({p['gamma_per_gm_id_V'] * 1e3:.3g} mV, f_T {p['f_t_Hz'] / 1e9:.3g} GHz)"
                          for t, p in m["bias_point"].items())
              + f". Without the f_T condition the best point is L {free['l_m'] * 1e9:g} nm, V_gs {free['v_gs_V']:g} V "
              f"({free['gamma_per_gm_id_V'] * 1e3:.3g} mV, f_T {free['f_t_Hz'] / 1e9:.3g} GHz): the front end's part "
              "of the bound goes as the square root of this figure.", ""]
    for data in dict.fromkeys(r["data"] for r in table["rows"]):
        if data == "train_zero":
            continue
        lines += [f"## {data}", "",
                  "| architecture | cell R x | sigma_z (for) | T ns | E_min pJ | column read pJ | front end pJ | "
                  "e_n nV/rtHz | I_D mA | V_source V | vg_front_end as is pJ |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in table["rows"]:
            if r["data"] != data or r["resistance_factor"] not in MARKDOWN_RESISTANCE_FACTORS:
                continue
            v = ("-" if r["v_source_V"] is None else f"{r['v_source_V']:.3g}" + ("" if r["v_source_in_range"] else
                                                                                 " (over range)"))
            lines.append(f"| {r['architecture']} | {r['resistance_factor']:g} | {r['sigma_z']:.3g} ({r['target']}) | "
                         f"{r['t_sample_s'] * 1e9:g} | **{r['e_min_J'] * 1e12:.4g}** | {r['e_read_J'] * 1e12:.4g} | "
                         f"{r['e_front_end_J'] * 1e12:.4g} | {r['e_n_V_per_rtHz'] * 1e9:.3g} | {r['i_d_A'] * 1e3:.3g} | "
                         f"{v} | {r['e_vg_front_end_J'] * 1e12:.4g} |")
        lines.append("")
    lines += ["## The bound's optimum, co-simulated", "",
              "The gated golden rows with the cells as they are: the ideal virtual ground given the bound's e_n, read at "
              "its V_source, with noise, over the seeds.", "",
              "| target | T ns | parasitics | neuron gain | V_source V | e_n nV/rtHz | i_write NRMSE mean +- std | seeds | "
              "read pJ (co-simulated / bound) |", "|---|---|---|---|---|---|---|---|---|"]
    for c in table["checks"]:
        lines.append(f"| {c['target']} | {c['t_sample_s'] * 1e9:g} | {'yes' if c['parasitics'] else 'no'} | "
                     f"{c['neuron_gain']:g} | "
                     f"{c['v_source_V']:.4g} | {c['e_n_V_per_rtHz'] * 1e9:.4g} | {c['i_write_nrmse_mean']:.4f} +- "
                     f"{c['i_write_nrmse_std']:.4f} | {c['seeds']} | {c['read_energy_J'] * 1e12:.4g} / "
                     f"{c['bound_read_energy_J'] * 1e12:.4g} |")
    lines += ["", f"V_source (over range): above the {V_SOURCE_RANGE_V[1]:g} V the read path allows (the blocks run on "
              f"+-{meas['vdd_V']:g} V): the bound stands, as a bound, but that read cannot be built at these supplies.",
              "", "Leaves out: " + "; ".join(m["leaves_out"]) + ".", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The result files of a table: ``{name: text}``."""
    from cosim.output.files import to_json

    return {"front_end_floor.json": to_json(table) + "\n", "front_end_floor.csv": table_csv(table),
            "front_end_floor.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, "cosim.circuit_training.front_end_floor", __doc__,
                             "front_end_floor.json, .csv and .md", front_end_floor, files, mnist_help=None)


if __name__ == "__main__":
    sys.exit(main())
