"""What a read's energy buys in noise, per read architecture (issue 19: "weigh the read architecture too").

For one output node, read once per sample of T seconds, with the noise averaged over the sample
(bandwidth 1/(2T), as :mod:`cosim.circuit_training.read_noise` does), the read energy E and the noise in
units of z, sigma_z, trade as V^2 against 1/V^2 and as T against 1/T. Their product does not depend on
the read voltage or the sample time; it is the figure of merit of a read architecture:

- **current summation** (the paper's crossbar; rows at V_source x_m, the column held at 0 V):
  E = V^2 T sum_m x_m^2 G_m (what the cells take, :meth:`circuits.hardware.HardwareModel.
  read_power_from_sums_W`) and sigma_z^2 = S(G_col) / (2 T V^2 scale^2), S the co-simulation's noise
  density (:func:`cosim.cosimulation.read_path.noise_density_A2_per_Hz`: 4kT G_col + (e_n G_col)^2), so

      E sigma_z^2 = (sum_m x_m^2 G_m) S(G_col) / (2 scale^2)
                  = 2kT (sum_m x_m^2 G_m) G_col / scale^2 + e_n^2 G_col^2 (sum_m x_m^2 G_m) / (2 scale^2).

  A row at x_m = 0 takes no energy but its two cells still add their thermal noise to the column.
- **current summation with row gating**: the same, with only the driven rows (x_m != 0, and the bias
  row) connected, so G_col is theirs (:meth:`~circuits.hardware.HardwareModel.gated_column_conductance_S`).
  The energy is unchanged; the noise falls with the share of the rows that are driven.
- **resistance summation** (Jung et al., Nature 601, 211, 2022): the column's 2 x 785 cells in series,
  read with a current I by a voltage amplifier of input noise e_n. Every cell stays in the string whatever
  its input (the input selects which cell of a pair is in the path), so E = I^2 R_tot T and
  sigma_z^2 = (4kT R_tot + e_n^2) / (2 T I^2 dR^2), dR the string's resistance change per unit z at the
  cells' operating point (small signal, scale / G_m^2 averaged over the cells):

      E sigma_z^2 = (4kT R_tot + e_n^2) R_tot / (2 dR^2).

  For cells all at one conductance this is 2kT (G_col / scale)^2 + e_n^2 G_col G_m^2 / (2 scale^2): the
  thermal floor of current summation with every input at 1, and a front-end term smaller by about
  G_m^2 / (G_col sum x^2 G), because the amplifier now sees the string's large resistance.

A **cell resistance factor** k divides every cell conductance (and the conductance per unit weight) by k.
The thermal floor of every architecture does not change with k (it goes as conductance ratios); the
current-summation front-end term falls as 1/k.

What this leaves out (:data:`LEAVES_OUT`, written with every table): the read averaged over the whole
sample; tunnel shot noise; the front ends' current noise, 1/f noise and offsets; the row switches of row
gating (their charge and resistance) and the row drivers; wires; for resistance summation, that grayscale
inputs need several binary cycles (counted as one: optimistic for it) and the nonlinearity of a resistance
sum in the weights.

    python -m cosim.circuit_training.read_floor --out docs/results/read_floor [--mnist DIR]

writes read_floor.json, read_floor.csv and read_floor.md: the golden stream (node 1, 50 samples, its
weights at each read), and with MNIST the training subset on all 10 nodes with the ideal reference's
weights after 200 epochs, and at zero weights.
"""

from __future__ import annotations

import io
import sys

import numpy as np

from circuits.blocks.vg_front_end import SUPPLY_POWER_W
from circuits.device import FOUR_KT_J
from circuits.errors import InputError
from circuits.hardware import HardwareModel
from circuits.validate import check_choice, check_real
from cosim.cosimulation.read_path import FRONT_END_NOISE_V_PER_RTHZ, noise_density_A2_per_Hz

ARCHITECTURES = ("current_sum", "current_sum_gated", "resistance_sum")
#: Front ends the table compares: the column's own noise only (a bound), and the vg_front_end block's
#: measured booster noise (for resistance summation: a voltage amplifier with that input noise).
FRONT_ENDS = ("ideal_virtual_ground", "virtual_ground")
FRONT_END_WORDS = {"ideal_virtual_ground": "none (column noise only)",
                   "virtual_ground": f"e_n {FRONT_END_NOISE_V_PER_RTHZ['virtual_ground'] * 1e9:.3g} nV/rtHz "
                                     "(vg_front_end's booster)"}
#: Cell resistance factors the table lists (every cell conductance divided by it).
RESISTANCE_FACTORS = (1.0, 10.0, 100.0)
#: Issue 19's energy target per output node and sample (J).
ENERGY_TARGET_J = 5e-12
#: Issue 19's i_write NRMSE target.
NRMSE_TARGET = 0.10
#: The circuits' own write NRMSE the allowed read noise is computed against (added in quadrature): ideal
#: circuits, and the op-amp-free path's bias write at 1 ns on the ideal read path (docs/blocks/opfree_feedback.md).
CIRCUIT_NRMSES = (0.0, 0.093)

LEAVES_OUT = (
    "the noise averaged over the whole sample, bandwidth 1/(2T) (a read that settles to 1 % sees about 1.5x the sigma)",
    "no tunnel shot noise (above 2kT/q it exceeds the cells' thermal noise: optimistic)",
    "front ends: white input voltage noise only (no current noise, 1/f noise, offset or gain error)",
    "row gating: its row switches' charge, resistance and leakage are not counted, nor the row drivers",
    "no wire resistance or capacitance",
    "resistance summation: one binary read cycle (grayscale inputs need several: optimistic for it); "
    "small-signal sensitivity at the cells' operating point (a resistance sum is not linear in the weights)",
)


def energy_noise_product_J(architecture: str, w, x, w_max: float, front_end: str,
                           resistance_factor: float = 1.0) -> float:
    """E_read x sigma_z^2 (J) of one node's reads, averaged over the samples as the co-simulation's NRMSE
    sees them (mean energy times mean noise power): ``w`` (785,) or (n, 785) weights (column 0 the bias),
    ``x`` (n, 784) inputs in [0, 1], ``front_end`` one of :data:`FRONT_ENDS`, every cell conductance
    divided by ``resistance_factor``. Independent of V_source and of the time per sample."""
    check_choice("architecture", architecture, ARCHITECTURES)
    check_choice("front_end", front_end, FRONT_ENDS)
    check_real("resistance_factor", resistance_factor, 1e-3, 1e6)
    hw = HardwareModel(float(w_max))
    x = np.asarray(x, float)
    w = np.broadcast_to(np.asarray(w, float), x.shape[:-1] + (x.shape[-1] + 1,))
    k = float(resistance_factor)
    scale = hw.scale_S / k
    if architecture == "resistance_sum":
        cells = np.concatenate([hw.conductance_S(w), np.full(w.shape, hw.device.C_parallel_S)], axis=-1) / k
        r_tot = (1.0 / cells).sum(axis=-1)
        d_r = scale * np.mean(1.0 / cells[..., :w.shape[-1]] ** 2, axis=-1)  # per unit weight on a weight cell
        e_n = FRONT_END_NOISE_V_PER_RTHZ[front_end]
        # per sample at the same read current I: E = I^2 R T, sigma^2 = v_n^2 / (2 T I^2 dR^2)
        return float(np.mean(r_tot) * np.mean((FOUR_KT_J * r_tot + e_n ** 2) / d_r ** 2) / 2)
    p_per_v2 = hw.column_read_power_W(w, x, 1.0) / k  # the column at 0 V
    g_col = (hw.gated_column_conductance_S(w, x) if architecture == "current_sum_gated"
             else hw.column_conductance_S(w.sum(axis=-1))) / k
    return float(np.mean(p_per_v2) * np.mean(noise_density_A2_per_Hz(g_col, front_end, None)) / (2 * scale ** 2))


def read_conductance_S(w, x, w_max: float) -> float:
    """Mean over the samples of sum_m x_m^2 G_m (S), the read power per V_source^2 of current summation with the
    column at 0 V (:meth:`~circuits.hardware.HardwareModel.column_read_power_W`): E_read = V_source^2 T times it."""
    return float(np.mean(HardwareModel(float(w_max)).column_read_power_W(w, x, 1.0)))


def allowed_sigma_z(z, Y, circuit_nrmse: float, target: float = NRMSE_TARGET) -> float:
    """The largest read noise sigma_z for which the write NRMSE on a stream (z, Y), with the circuits' own
    ``circuit_nrmse`` added in quadrature, stays within ``target``: the root of
    :func:`~cosim.circuit_training.read_noise.noise_only_write_nrmse` (seeded draws, so it is smooth)."""
    from scipy.optimize import brentq

    from cosim.circuit_training.read_noise import noise_only_write_nrmse

    check_real("circuit_nrmse", circuit_nrmse, 0.0, target, hi_open=True)
    budget = float(np.sqrt(target ** 2 - circuit_nrmse ** 2))
    return float(brentq(lambda s: noise_only_write_nrmse(s, z, Y, draws=200) - budget, 1e-4, 50.0, xtol=1e-5))


def learning_sigma_z(table: dict) -> tuple[float, dict]:
    """The largest read noise the loop learned through: of a read-noise table's cells within its target points
    of the ideal, the one with the largest sigma_z (at zero weights); that sigma_z and the cell."""
    learned = learned_cells(table)
    if not learned:
        raise InputError("no cell of the read-noise table learned within its target", "read_noise_table")
    cell = max(learned, key=lambda c: c["sigma_z_at_zero_weights"])
    return float(cell["sigma_z_at_zero_weights"]), cell


def floor_rows(name: str, w, x, w_max: float, sigmas: dict, learning_sigma: float | None = None) -> list[dict]:
    """The table rows of one data set: every architecture x front end x resistance factor, with the least
    read energy for each allowed sigma_z (``sigmas``: {circuit NRMSE: sigma_z}) and, given the largest sigma_z
    the loop learned through (``learning_sigma``), the least read energy to learn."""
    rows = []
    for arch in ARCHITECTURES:
        for fe in FRONT_ENDS:
            for k in RESISTANCE_FACTORS:
                product = energy_noise_product_J(arch, w, x, w_max, fe, k)
                row = {"data": name, "architecture": arch, "front_end": fe, "resistance_factor": k,
                       "e_sigma2_pJ": product * 1e12}
                for c, s in sigmas.items():
                    row[f"e_min_pJ_circuit_{c:g}"] = product / s ** 2 * 1e12
                if learning_sigma is not None:
                    row["e_min_pJ_learning"] = product / learning_sigma ** 2 * 1e12
                rows.append(row)
    return rows


def read_floor(mnist=None, log=None) -> dict:
    """The table (golden stream; with MNIST also the training subset), as a dict for JSON."""
    import json

    from cosim.paths import golden_path, read_noise_table_path
    from cosim.training.mnist import locate_if_any
    from cosim.training.streams import weights_per_sample

    log = log or (lambda msg: None)
    stream = json.loads(golden_path().read_text())
    z, Y = np.asarray(stream["z"], float), np.asarray(stream["Y"], float)
    sigmas = {c: allowed_sigma_z(z, Y, c) for c in CIRCUIT_NRMSES}
    path = read_noise_table_path("current_opfree")
    plain = json.loads(path.read_text()) if path else None
    learning = learning_sigma_z(plain) if plain else None
    learning_sigma = learning[0] if learning else None
    log("allowed sigma_z for i_write NRMSE <= 0.10: " + ", ".join(f"circuits {c:g}: {s:.4g}" for c, s in sigmas.items()))
    w_max = float(stream["w_max"])
    x = np.asarray(stream["x_pixels"], float) / float(stream["pixel_scale"])
    w_golden = weights_per_sample(stream)
    data = {"golden": {"what": "golden stream: node 1, iterations 0-50 of epoch 1, its weights at each read",
                       "samples": int(x.shape[0]), "driven_row_share": _driven_share(x), "w_max": w_max,
                       "read_conductance_S": read_conductance_S(w_golden, x, w_max)}}
    rows = floor_rows("golden", w_golden, x, w_max, sigmas, learning_sigma)
    if locate_if_any(mnist) is not None:
        from cosim.training.mnist import load_dataset
        from cosim.training.reference import TrainConfig, train

        log("MNIST: training the ideal reference (200 epochs) for its weights")
        ds = load_dataset(mnist)
        ideal = train(ds.x_train, ds.y_train, None, None, TrainConfig())
        w_ideal = np.asarray(ideal.weights, float)
        share = _driven_share(ds.x_train)
        for name, weights, what in (("train_trained", w_ideal, "training subset, 10 nodes, the ideal reference's "
                                     "weights after 200 epochs"),
                                    ("train_zero", np.zeros_like(w_ideal), "training subset, zero weights")):
            data[name] = {"what": what, "samples": int(ds.x_train.shape[0]), "nodes": int(weights.shape[0]),
                          "driven_row_share": share, "w_max": float(ideal.w_max),
                          "read_conductance_S": float(np.mean([read_conductance_S(weights[n], ds.x_train,
                                                                                  float(ideal.w_max))
                                                               for n in range(weights.shape[0])]))}
            per_node = [floor_rows(name, weights[n], ds.x_train, float(ideal.w_max), sigmas, learning_sigma)
                        for n in range(weights.shape[0])]
            for i, row in enumerate(per_node[0]):  # mean over the nodes, row by row
                rows.append({**row, **{key: float(np.mean([p[i][key] for p in per_node]))
                                       for key in row if key.startswith("e_")}})
    return {"meta": {"command": "python -m cosim.circuit_training.read_floor --out docs/results/read_floor "
                                "--mnist ../shared/data/mnist",
                     "energy_target_pJ": ENERGY_TARGET_J * 1e12, "nrmse_target": NRMSE_TARGET,
                     "allowed_sigma_z": {f"{c:g}": s for c, s in sigmas.items()},
                     "learning_sigma_z": None if learning is None else {
                         "value": learning_sigma, "from": "docs/results/read_noise_table/current_opfree: the noisiest "
                         f"cell within {plain['meta']['target_points']:g} points of the ideal ({learning[1]['front_end']}, "
                         f"{learning[1]['v_source_V']:g} V, {learning[1]['t_sample_s'] * 1e9:g} ns)"},
                     "front_end_e_n_V_per_rtHz": {fe: FRONT_END_NOISE_V_PER_RTHZ[fe] for fe in FRONT_ENDS},
                     "leaves_out": list(LEAVES_OUT)},
            "data": data, "rows": rows}


def learned_cells(table: dict) -> list[dict]:
    """A read-noise table's cells within its target points of the ideal, read through the noise."""
    return [c for c in table["cells"] if c["points_below_ideal_noisy_read"] <= table["meta"]["target_points"]]


def cheapest_learning_read(floor: dict, gated_table: dict) -> tuple[dict, float] | None:
    """Of the gated table's cells that learned, the one with the cheapest read (of two at one cost, the realisable
    front end), and that read's energy per node and sample (J): V_source^2 T times the floor's read conductance
    (the training subset's with the ideal weights, else the golden stream's); None if no cell learned."""
    learned = learned_cells(gated_table)
    if not learned:
        return None
    g_read = floor["data"].get("train_trained", floor["data"]["golden"])["read_conductance_S"]
    cheap = min(learned, key=lambda c: (c["v_source_V"] ** 2 * c["t_sample_s"], c["front_end"] != "virtual_ground"))
    return cheap, g_read * cheap["v_source_V"] ** 2 * cheap["t_sample_s"]


def summary_line(floor: dict | None, gated_table: dict | None, switches: dict | None = None) -> str:
    """One sentence for the report: the read architectures' energy-noise products (golden stream), what row
    gating does to learning (the committed gated read-noise table: its cheapest read within the target), and,
    given the committed row-switch study, what its switches add."""
    if floor is None:
        return "no committed read-floor table (python -m cosim.circuit_training.read_floor)"
    by = {(r["architecture"], r["front_end"]): r["e_sigma2_pJ"] for r in floor["rows"]
          if r["data"] == "golden" and r["resistance_factor"] == 1.0}
    def pj(arch, fe):
        value = by[(arch, fe)]
        return f"{value:,.0f}" if value >= 100 else f"{value:.3g}"

    words = ("Read energy x sigma_z^2 per node and sample (golden stream; independent of V_source and the sample "
             f"time): {pj('current_sum', 'ideal_virtual_ground')} pJ for current summation with the column's own "
             f"noise alone, {pj('current_sum_gated', 'ideal_virtual_ground')} pJ with row gating, "
             f"{pj('resistance_sum', 'ideal_virtual_ground')} pJ for resistance summation; with vg_front_end's noise "
             f"{pj('current_sum', 'virtual_ground')}, {pj('current_sum_gated', 'virtual_ground')} and "
             f"{pj('resistance_sum', 'virtual_ground')} pJ.")
    if gated_table is None:
        return words + " No committed row-gated read-noise table."
    m = gated_table["meta"]
    words += (f" With row gating, {len(learned_cells(gated_table))} of {len(gated_table['cells'])} cells of the "
              f"accuracy table learn within {m['target_points']:g} points of the ideal")
    if (found := cheapest_learning_read(floor, gated_table)) is not None:
        cheap, read_pj = found[0], found[1] * 1e12
        # the front end's own supply for the sample (vg_front_end's; the ideal virtual ground draws none)
        front_pj = (SUPPLY_POWER_W * cheap["t_sample_s"] * 1e12 if cheap["front_end"] == "virtual_ground" else 0.0)
        words += (f"; the cheapest read among them, {cheap['front_end']} at {cheap['v_source_V']:g} V and "
                  f"{cheap['t_sample_s'] * 1e9:g} ns, costs {read_pj:.3g} pJ per node and sample in the cells"
                  + (f" and {front_pj:.3g} pJ in vg_front_end's supplies ({SUPPLY_POWER_W * 1e3:.3g} mW at its defaults)"
                     if front_pj else "")
                  + f" ({100 * cheap['test_accuracy_noisy_read']:.2f} % test)")
        if switches is not None:
            rows = switches["data"].get("train", switches["data"]["golden"])["rows"]
            best = min(rows, key=lambda r: r["energy_per_node_sample_J"])
            words += (f", and the switches gating needs (one per cell, measured on PTM 65 nm) add at least "
                      f"{best['energy_per_node_sample_J'] * 1e12:.3g} pJ (R_on {100 * best['r_on_fraction']:g} % of the "
                      f"largest cell's resistance): at least "
                      f"{read_pj + front_pj + best['energy_per_node_sample_J'] * 1e12:.3g} pJ on the read side")
    return words + ". Leaves out: " + "; ".join(floor["meta"]["leaves_out"]) + "."


def _driven_share(x) -> float:
    """Mean share of the 785 rows driven (x != 0, the bias row included)."""
    x = np.asarray(x)
    return float(np.mean((np.count_nonzero(x, axis=-1) + 1) / (x.shape[-1] + 1)))


CSV_FIELDS = ("data", "architecture", "front_end", "resistance_factor", "e_sigma2_pJ",
              *(f"e_min_pJ_circuit_{c:g}" for c in CIRCUIT_NRMSES), "e_min_pJ_learning")


def table_csv(table: dict) -> str:
    import csv

    buf = io.StringIO()
    writer = csv.DictWriter(buf, CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in table["rows"]:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def table_markdown(table: dict) -> str:
    meta = table["meta"]
    s = meta["allowed_sigma_z"]
    lines = ["# Read energy against read noise, per read architecture", "",
             f"E_read x sigma_z^2 per output node and sample (pJ; independent of V_source and the time per sample), "
             f"and the least read energy for i_write NRMSE <= {meta['nrmse_target']:g} on the golden stream: "
             f"sigma_z <= {s['0']:.3g} with ideal circuits, <= {s['0.093']:.3g} with the bias write's own 0.093 "
             f"added in quadrature. Target: {meta['energy_target_pJ']:g} pJ per node and sample."
             + (f" To learn: the largest sigma_z the loop learned through, {meta['learning_sigma_z']['value']:.3g} "
                f"({meta['learning_sigma_z']['from']})." if meta.get("learning_sigma_z") else ""), "",
             f"Regenerate: `{meta['command']}`", ""]
    for name, d in table["data"].items():
        learn = meta.get("learning_sigma_z")
        lines += [f"## {d['what']} ({d['samples']} samples; {100 * d['driven_row_share']:.1f} % of rows driven)", "",
                  "| architecture | front end | cell R x | E sigma_z^2 pJ | E min pJ, ideal circuits | "
                  "E min pJ, circuits 0.093 |" + (f" E min pJ, to learn (sigma_z <= {learn['value']:.3g}) |" if learn
                                                   else ""), "|---|---|---|---|---|---|" + ("---|" if learn else "")]
        for r in (r for r in table["rows"] if r["data"] == name):
            lines.append(f"| {r['architecture']} | {FRONT_END_WORDS[r['front_end']]} | {r['resistance_factor']:g} | "
                         f"{r['e_sigma2_pJ']:.4g} | "
                         f"{r['e_min_pJ_circuit_0']:.4g} | {r['e_min_pJ_circuit_0.093']:.4g} |"
                         + (f" {r['e_min_pJ_learning']:.4g} |" if learn else ""))
        lines.append("")
    lines += ["Leaves out: " + "; ".join(meta["leaves_out"]) + ".", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The result files of a table: ``{name: text}``."""
    from cosim.output.files import to_json

    return {"read_floor.json": to_json(table) + "\n", "read_floor.csv": table_csv(table),
            "read_floor.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import MNIST_HELP
    from cosim.output.files import study_main

    return study_main(argv, "python -m cosim.circuit_training.read_floor", __doc__.split("\n\n")[0],
                      "read_floor.json, .csv and .md", MNIST_HELP, read_floor, files)


if __name__ == "__main__":
    sys.exit(main())
