"""What row gating's switches cost (the idealisation behind ``--row-gating``, measured on PTM 65 nm).

Row gating takes an undriven row's cells off the column. A row line cannot be simply left floating: its cells
would still join the column, through the other columns' virtual grounds. With K cells on the line, column n
still sees (K - 1)/K of its cell: 0.9 of it for the 10 output nodes (measured below, as the conductance a
column sees into a floating row; by Nyquist its thermal noise follows that conductance). So each cell needs
its own switch. The study puts it on the column side, an NMOS whose source sits at the virtual ground
(0 V). On the row side it would have to pass V_source x, and a 0.6 V gate cuts it off there (measured below).
Its gate swings between the blocks' supplies (vss -0.6 V, vdd +0.6 V).

Measured with ngspice (PTM 65 nm NMOS, L = 60 nm, 27 C):

- its on-resistance times width at the column side, R_on W (ohm um): drain 10 mV above the 0 V source;
- its gate charge per um when the gate goes from vss to vdd, Q_g (C/um): the charge the gate driver draws
  from vdd each time the switch closes, so E_cycle = Q_g W (vdd - vss) per on-off cycle.

A switch in series adds R_on to its cell, and the cell's conductance becomes G / (1 + R_on G). So the design
choice is the fraction r = R_on C_max that the largest cell may lose. Then W = R_on W / (r / C_max). Per output
node and sample, every row whose driven state changes between consecutive samples toggles its node's two
switches (the weight cell and the C_parallel cell), each toggle half a cycle. That gives

    E_switch = toggles x 2 x E_cycle / 2 = toggles x E_cycle,

with the toggles counted on the data (the training subset in file order, the golden stream).

    python -m cosim.circuit_training.row_switches --out docs/results/row_switches [--mnist DIR]

writes row_switches.json and row_switches.md.
"""

from __future__ import annotations

import sys

import numpy as np

from circuits.device import PAPER
from circuits.hardware import CROSSBAR_ROWS
from cosim.training.reference import N_OUT

#: Channel length of the switch (m): the card's shortest.
SWITCH_L_M = 60e-9
#: Drain-source voltage the on-resistance is measured at (V): a switch in the linear region.
V_DS_ON_V = 10e-3
#: The fractions of the largest cell's conductance the switch may take (R_on C_max), for the table.
R_ON_FRACTIONS = (0.1, 0.03, 0.01)
#: The row voltage at which the row side of the cell is probed, to show why the switch sits on the column side (V).
ROW_SIDE_PROBE_V = 0.3

LEAVES_OUT = (
    "the switch's R_on in series with its cell (the weights lose up to R_on C_max of their conductance, "
    "and the loss varies with the switch's mismatch)",
    "its off-state leakage and its own thermal noise (4kT R_on, small against the cell's)",
    "the gate lines' wire capacitance and their drivers' own losses (only the gate charge is counted)",
    "the logic that decides which rows are driven",
    "nominal devices at 27 C",
)


def block_supplies_V() -> tuple[float, float]:
    """(vss, vdd) of the blocks (the current neuron's defaults, V)."""
    from circuits.registry import get_block

    block = get_block("current_neuron")
    defaults = {p.name: p.default for p in block.params}
    return float(defaults["vss"]), float(defaults["vdd"])


def _deck(lines: list[str]) -> str:
    from circuits.render import model_include

    return "\n".join(["* row switch (PTM 65 nm NMOS)", f".include {model_include()}", *lines]) + "\n"


def measure(engine) -> dict:
    """R_on W at the column side and at the row side, and the gate charge per um, from ngspice."""
    from circuits.netlist import Op, Tran
    from circuits.params import spice_number

    vss, vdd = block_supplies_V()
    length = spice_number(SWITCH_L_M)

    def r_on_w(source_V: float) -> float:
        text = _deck([f"vg g 0 dc {spice_number(vdd)}", f"vs s 0 dc {spice_number(source_V)}",
                      f"vd d s dc {spice_number(V_DS_ON_V)}", f"m1 d g s 0 ptm65n w=1u l={length}"])
        current = -float(np.ravel(engine.run(text, [Op()])["i(vd)"])[0])
        return V_DS_ON_V / current  # ohm at W = 1 um: ohm um

    # a floating row line with one cell to each output node's column, the columns at their virtual grounds
    cells = N_OUT
    r_cell = spice_number(1.0 / PAPER.C_parallel_S)
    probe_V = 1e-3
    floating = [f"vcol0 col0 0 dc {spice_number(probe_V)}"] + [f"vcol{n} col{n} 0 dc 0" for n in range(1, cells)]
    floating += [f"rcell{n} row col{n} {r_cell}" for n in range(cells)]
    seen = -float(np.ravel(engine.run(_deck(floating), [Op()])["i(vcol0)"])[0]) / (probe_V * PAPER.C_parallel_S)

    width_um = 10.0
    text = _deck([f"vg g 0 pulse({spice_number(vss)} {spice_number(vdd)} 100p 20p 20p 2n 5n)",
                  "vd d 0 dc 0", f"m1 d g 0 0 ptm65n w={width_um:g}u l={length}"])
    result = engine.run(text, [Tran(1e-12, 1.5e-9, max_step_s=2e-12)])
    t, i_gate = np.asarray(result["time"]), np.asarray(result["i(vg)"])
    charge = float(np.trapezoid(-i_gate, t))  # the rise: the charge vg delivers until the gate has settled
    return {"vss_V": vss, "vdd_V": vdd, "l_m": SWITCH_L_M, "v_ds_V": V_DS_ON_V,
            "r_on_w_column_side_ohm_um": r_on_w(0.0), "r_on_w_row_side_ohm_um": r_on_w(ROW_SIDE_PROBE_V),
            "row_side_probe_V": ROW_SIDE_PROBE_V, "gate_charge_C_per_um": charge / width_um,
            "floating_row_cells": cells, "floating_row_share_seen": seen,
            "energy_per_cycle_J_per_um": charge / width_um * (vdd - vss)}


def toggles_per_sample(x) -> float:
    """Mean over consecutive samples of the rows whose driven state (x != 0) changes (the bias row never does)."""
    driven = np.asarray(x) != 0
    if driven.shape[0] < 2:
        raise ValueError("toggles need at least two samples")
    return float(np.mean(np.count_nonzero(driven[1:] != driven[:-1], axis=1)))


def switch_rows(measured: dict, toggles: float) -> list[dict]:
    """Per R_on fraction: the switch's width, its energy per on-off cycle, and the node's switch energy per sample."""
    rows = []
    for frac in R_ON_FRACTIONS:
        r_on = frac / PAPER.C_max_S
        width_um = measured["r_on_w_column_side_ohm_um"] / r_on
        e_cycle = measured["energy_per_cycle_J_per_um"] * width_um
        rows.append({"r_on_fraction": frac, "r_on_ohm": r_on, "width_um": width_um, "energy_per_cycle_J": e_cycle,
                     "energy_per_node_sample_J": toggles * e_cycle})
    return rows


def row_switches(engine, mnist=None, log=None) -> dict:
    """The study (golden stream; with MNIST also the training subset), as a dict for JSON."""
    import json

    from cosim.circuit_training.read_floor import cheapest_learning_read
    from cosim.paths import gated_read_noise_table_path, golden_path, read_floor_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    measured = measure(engine)
    log(f"R_on W {measured['r_on_w_column_side_ohm_um']:.4g} ohm um at the column side, "
        f"{measured['r_on_w_row_side_ohm_um']:.4g} at {ROW_SIDE_PROBE_V:g} V; gate charge "
        f"{measured['gate_charge_C_per_um'] * 1e15:.4g} fC per um")
    stream = json.loads(golden_path().read_text())
    sets = {"golden": np.asarray(stream["x_pixels"], float)}
    if locate_if_any(mnist) is not None:
        from cosim.training.mnist import load_dataset

        sets["train"] = load_dataset(mnist).x_train
    # what the switches are set against: the cheapest read among the gated table's cells that learned
    floor, gated = read_floor_path(), gated_read_noise_table_path("current_opfree")
    cheapest = (cheapest_learning_read(json.loads(floor.read_text()), json.loads(gated.read_text()))
                if floor and gated else None)
    cell, read_J = cheapest if cheapest else ({"v_source_V": None, "t_sample_s": None}, None)
    data = {}
    for name, x in sets.items():
        toggles = toggles_per_sample(x)
        data[name] = {"samples": int(x.shape[0]), "toggles_per_sample": toggles,
                      "driven_rows_per_sample": float(np.mean(np.count_nonzero(x, axis=1))) + 1,
                      "rows": switch_rows(measured, toggles)}
    return {"meta": {"command": "python -m cosim.circuit_training.row_switches --out docs/results/row_switches "
                                "--mnist ../shared/data/mnist",
                     "rows_per_column": CROSSBAR_ROWS, "c_max_S": PAPER.C_max_S,
                     "cheapest_gated_read": {"v_source_V": cell["v_source_V"], "t_sample_s": cell["t_sample_s"],
                                             "read_energy_J": read_J},
                     "leaves_out": list(LEAVES_OUT)},
            "measured": measured, "data": data}


def table_markdown(table: dict) -> str:
    m, meas = table["meta"], table["measured"]
    read = m["cheapest_gated_read"]
    lines = ["# What row gating's switches cost (PTM 65 nm NMOS, one per cell, on the column side)", "",
             f"Measured with ngspice: R_on W = {meas['r_on_w_column_side_ohm_um']:.4g} ohm um with its source at the "
             f"0 V column and its gate at vdd {meas['vdd_V']:g} V ({meas['r_on_w_row_side_ohm_um']:.4g} ohm um on the "
             f"row side at {meas['row_side_probe_V']:g} V: cut off there); gate charge "
             f"{meas['gate_charge_C_per_um'] * 1e15:.4g} fC per um from vss {meas['vss_V']:g} V to vdd, so "
             f"{meas['energy_per_cycle_J_per_um'] * 1e15:.4g} fJ per um and on-off cycle. Per node and sample: the rows "
             "that change state between samples x 2 switches x half a cycle. A floating row instead of switches: each "
             f"column still sees {meas['floating_row_share_seen']:.3g} of its cell through the other "
             f"{meas['floating_row_cells'] - 1} columns' virtual grounds.", "",
             f"Regenerate: `{m['command']}`", ""]
    if read["read_energy_J"] is not None:
        lines += [f"Against: the cheapest gated read that learned, {read['v_source_V']:g} V and "
                  f"{read['t_sample_s'] * 1e9:g} ns: {read['read_energy_J'] * 1e12:.3g} pJ per node and sample.", ""]
    for name, d in table["data"].items():
        lines += [f"## {name}: {d['samples']} samples, {d['driven_rows_per_sample']:.1f} rows driven and "
                  f"{d['toggles_per_sample']:.1f} toggling per sample", "",
                  "| R_on / (1 / C_max) | R_on ohm | width um | fJ per cycle | pJ per node and sample |",
                  "|---|---|---|---|---|"]
        for r in d["rows"]:
            lines.append(f"| {r['r_on_fraction']:g} | {r['r_on_ohm']:.3g} | {r['width_um']:.3g} | "
                         f"{r['energy_per_cycle_J'] * 1e15:.3g} | {r['energy_per_node_sample_J'] * 1e12:.3g} |")
        lines.append("")
    lines += ["Leaves out: " + "; ".join(m["leaves_out"]) + ".", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The result files of a table: ``{name: text}``."""
    from cosim.output.files import to_json

    return {"row_switches.json": to_json(table) + "\n", "row_switches.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, "cosim.circuit_training.row_switches", __doc__, "row_switches.json and .md",
                             row_switches, files)


if __name__ == "__main__":
    sys.exit(main())
