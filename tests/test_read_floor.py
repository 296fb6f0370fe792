"""The read architectures' energy-noise product (cosim.circuit_training.read_floor) and row gating's column
conductance (HardwareModel.gated_column_conductance_S): each against the formula it states, and the committed
table (docs/results/read_floor/) against a fresh run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from circuits.device import BOLTZMANN_J_PER_K, SIMULATION_TEMPERATURE_K, W_MAX_GOLDEN
from circuits.errors import InputError
from circuits.hardware import CROSSBAR_ROWS, HardwareModel
from cosim.circuit_training import read_floor as rf
from cosim.circuit_training.read_noise import TrainingReadNoise
from cosim.paths import (committed_path, gated_read_noise_table_path, golden_path, read_floor_path,
                         read_noise_table_path)
from tests._mnist import mnist_dir
from _committed import assert_files_are

KT2 = 2 * BOLTZMANN_J_PER_K * SIMULATION_TEMPERATURE_K
HW = HardwareModel(W_MAX_GOLDEN)


def _inputs(n=40, seed=3, share=0.2):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, (n, CROSSBAR_ROWS - 1))
    x[rng.uniform(size=x.shape) > share] = 0.0
    w = rng.normal(0, 3, CROSSBAR_ROWS)
    return w, x


def test_gated_conductance_counts_only_the_driven_rows_and_the_bias_row():
    w, x = _inputs()
    g = HW.gated_column_conductance_S(w, x)
    c_par = HW.device.C_parallel_S
    for k in (0, 7):
        on = np.flatnonzero(x[k]) + 1
        expected = 2 * c_par + HW.scale_S * w[0] + sum(2 * c_par + HW.scale_S * w[m] for m in on)
        assert g[k] == pytest.approx(expected, rel=1e-12)
    # every row driven: the ungated column; none: the bias row alone
    assert HW.gated_column_conductance_S(w, np.ones((1, 784)))[0] == pytest.approx(float(HW.column_conductance_S(w.sum())),
                                                                                  rel=1e-12)
    assert HW.gated_column_conductance_S(w, np.zeros(784)) == pytest.approx(2 * c_par + HW.scale_S * w[0], rel=1e-12)


@pytest.mark.parametrize("front_end", rf.FRONT_ENDS)
def test_current_sum_product_is_the_read_energy_times_the_trainings_sigma_z_squared(front_end):
    """E_read (the read power the energy accounting uses, times T) x sigma_z^2 (the training's noise, from the
    co-simulation's density) at two read voltages and sample times: the same number, the module's."""
    w, x = _inputs()
    xa = np.concatenate([np.ones((x.shape[0], 1)), x], axis=1)
    product = rf.energy_noise_product_J("current_sum", w, x, W_MAX_GOLDEN, front_end)
    for v, t in ((0.1, 1e-9), (0.5, 25e-9)):
        energy = np.mean(HW.read_power_from_sums_W((xa ** 2).sum(1), (xa ** 2 * w).sum(1), v)) * t
        sigma = TrainingReadNoise(v, t, "current_opfree", front_end).sigma_z(w.sum(), W_MAX_GOLDEN)[0]
        assert energy * sigma ** 2 == pytest.approx(product, rel=1e-12)


def test_the_thermal_floor_does_not_move_with_the_cell_resistance_and_the_front_end_term_falls_as_1_over_k():
    w, x = _inputs()
    for arch in rf.ARCHITECTURES:
        floors = [rf.energy_noise_product_J(arch, w, x, W_MAX_GOLDEN, "ideal_virtual_ground", k) for k in (1, 10, 300)]
        assert floors == pytest.approx([floors[0]] * 3, rel=1e-9)
    for arch in ("current_sum", "current_sum_gated"):
        floor = rf.energy_noise_product_J(arch, w, x, W_MAX_GOLDEN, "ideal_virtual_ground")
        term = [rf.energy_noise_product_J(arch, w, x, W_MAX_GOLDEN, "virtual_ground", k) - floor for k in (1, 10)]
        assert term[0] / term[1] == pytest.approx(10.0, rel=1e-9)


def test_resistance_and_current_summation_have_one_thermal_floor_with_every_input_at_one():
    """Cells all at C_parallel (zero weights): resistance summation's floor is 2kT (G_col / scale)^2 exactly, and so
    is current summation's with every input at 1. Sparse inputs lower only current summation's; gating lowers it
    by the share of rows connected."""
    w = np.zeros(CROSSBAR_ROWS)
    g_col = float(HW.column_conductance_S(0.0))
    dual = KT2 * (g_col / HW.scale_S) ** 2
    ones = np.ones((3, CROSSBAR_ROWS - 1))
    assert rf.energy_noise_product_J("resistance_sum", w, ones, W_MAX_GOLDEN, "ideal_virtual_ground") == \
        pytest.approx(dual, rel=1e-9)
    assert rf.energy_noise_product_J("current_sum", w, ones, W_MAX_GOLDEN, "ideal_virtual_ground") == \
        pytest.approx(dual, rel=1e-12)
    _, x = _inputs(share=0.25)
    full = rf.energy_noise_product_J("current_sum", w, x, W_MAX_GOLDEN, "ideal_virtual_ground")
    gated = rf.energy_noise_product_J("current_sum_gated", w, x, W_MAX_GOLDEN, "ideal_virtual_ground")
    rows = np.mean(np.count_nonzero(x, axis=1) + 1) / CROSSBAR_ROWS
    assert gated / full == pytest.approx(rows, rel=1e-9)
    assert rf.energy_noise_product_J("resistance_sum", w, x, W_MAX_GOLDEN, "ideal_virtual_ground") == \
        pytest.approx(dual, rel=1e-9)  # every cell stays in the string


def test_bad_arguments_are_refused_by_name():
    w, x = _inputs(n=2)
    for kwargs, name in (({"architecture": "voltage_sum"}, "architecture"), ({"front_end": "direct"}, "front_end"),
                         ({"resistance_factor": 0.0}, "resistance_factor")):
        args = {"architecture": "current_sum", "front_end": "ideal_virtual_ground", "resistance_factor": 1.0, **kwargs}
        with pytest.raises(InputError) as err:
            rf.energy_noise_product_J(args["architecture"], w, x, W_MAX_GOLDEN, args["front_end"],
                                      args["resistance_factor"])
        assert err.value.field == name
    with pytest.raises(InputError, match="circuit_nrmse"):
        rf.allowed_sigma_z(np.zeros(3), np.ones(3), 0.1)


def _committed():
    return json.loads(read_floor_path().read_text())


def test_committed_golden_rows_are_what_the_module_computes():
    from cosim.training.streams import weights_per_sample

    table = _committed()
    stream = json.loads(golden_path().read_text())
    z, Y = np.asarray(stream["z"]), np.asarray(stream["Y"])
    sigmas = {c: rf.allowed_sigma_z(z, Y, c) for c in rf.CIRCUIT_NRMSES}
    assert [sigmas[c] for c in rf.CIRCUIT_NRMSES] == pytest.approx(
        [table["meta"]["allowed_sigma_z"][f"{c:g}"] for c in rf.CIRCUIT_NRMSES], rel=1e-9)
    x = np.asarray(stream["x_pixels"], float) / float(stream["pixel_scale"])
    learn = table["meta"]["learning_sigma_z"]
    plain = json.loads(read_noise_table_path("current_opfree").read_text())
    assert rf.learning_sigma_z(plain)[0] == learn["value"] == pytest.approx(31.47, abs=0.01)
    assert "virtual_ground, 0.3 V, 0.5 ns" in learn["from"]
    fresh = rf.floor_rows("golden", weights_per_sample(stream), x, float(stream["w_max"]), sigmas, learn["value"])
    stored = [r for r in table["rows"] if r["data"] == "golden"]
    assert len(stored) == len(fresh) == len(rf.ARCHITECTURES) * len(rf.FRONT_ENDS) * len(rf.RESISTANCE_FACTORS)
    for a, b in zip(fresh, stored):
        assert {k: v for k, v in a.items() if not k.startswith("e_")} == {k: v for k, v in b.items()
                                                                          if not k.startswith("e_")}
        for key in a:
            if key.startswith("e_"):
                assert a[key] == pytest.approx(b[key], rel=1e-9), (a["architecture"], key)
    # the numbers the docs quote (docs/read_path.md, docs/blocks/opfree_feedback.md)
    by = {(r["architecture"], r["front_end"], r["resistance_factor"]): r for r in stored}
    assert by[("current_sum", "ideal_virtual_ground", 1.0)]["e_sigma2_pJ"] == pytest.approx(7.07, abs=0.01)
    assert by[("resistance_sum", "ideal_virtual_ground", 1.0)]["e_sigma2_pJ"] == pytest.approx(67.4, abs=0.1)
    assert by[("current_sum_gated", "ideal_virtual_ground", 1.0)]["e_sigma2_pJ"] == pytest.approx(1.29, abs=0.01)
    # the least read the loop learns through, with vg_front_end: 33 pJ on all rows, 1.2 pJ gated
    assert by[("current_sum", "virtual_ground", 1.0)]["e_min_pJ_learning"] == pytest.approx(33.3, abs=0.1)
    assert by[("current_sum_gated", "virtual_ground", 1.0)]["e_min_pJ_learning"] == pytest.approx(1.21, abs=0.01)
    with pytest.raises(InputError, match="no cell"):
        rf.learning_sigma_z({"meta": {"target_points": 3.0}, "cells": [{"points_below_ideal_noisy_read": 80.0,
                                                                        "sigma_z_at_zero_weights": 94.0}]})


def test_committed_training_subset_rows_at_zero_weights_are_what_the_module_computes():
    from cosim.training.mnist import load_dataset

    table = _committed()
    ds = load_dataset(mnist_dir())
    sigmas = {c: table["meta"]["allowed_sigma_z"][f"{c:g}"] for c in rf.CIRCUIT_NRMSES}
    fresh = rf.floor_rows("train_zero", np.zeros(CROSSBAR_ROWS), ds.x_train, table["data"]["train_zero"]["w_max"], sigmas,
                          table["meta"]["learning_sigma_z"]["value"])
    stored = [r for r in table["rows"] if r["data"] == "train_zero"]
    for key in ("e_sigma2_pJ", "e_min_pJ_learning"):
        assert [r[key] for r in fresh] == pytest.approx([r[key] for r in stored], rel=1e-9)
    assert table["data"]["train_zero"]["driven_row_share"] == pytest.approx(
        float(np.mean((np.count_nonzero(ds.x_train, axis=1) + 1) / CROSSBAR_ROWS)), rel=1e-12)
    assert math.isclose(table["data"]["train_trained"]["samples"], 5000)


def test_the_markdown_names_what_the_table_leaves_out():
    text = read_floor_path().with_suffix(".md").read_text()
    assert text == rf.table_markdown(_committed())
    assert "Leaves out:" in text and "row switches" in text and "binary read cycle" in text


def test_the_report_quotes_the_floor_and_the_gated_tables_cheapest_learning_read():
    """The report's fast-path section reads the committed floor and the row-gated accuracy table: the products,
    the cells that learn, and the cheapest read among them (E = V^2 T x the training set's sum x^2 G)."""
    from cosim.commands.demo import _committed_read_floor

    line = _committed_read_floor()
    assert line.startswith("Committed, not rerun: Read energy x sigma_z^2")
    assert "7.07 pJ for current summation" in line and "1.29 pJ with row gating" in line
    assert "67.4 pJ for resistance summation" in line and "33,003" in line
    assert "30 of 30 cells" in line and "virtual_ground at 0.1 V and 0.5 ns, costs 4 pJ" in line
    # the front end's own supply counts on the read side: vg_front_end's 2.76 mW for 0.5 ns
    assert "costs 4 pJ per node and sample in the cells and 1.38 pJ in vg_front_end's supplies (2.76 mW" in line
    assert "add at least 5.28 pJ (R_on 10 % of the largest cell's resistance): at least 10.7 pJ on the read side" in line
    assert "Leaves out:" in line and "row switches" in line
    table = _committed()
    gated = json.loads(gated_read_noise_table_path("current_opfree").read_text())
    assert table["data"]["train_trained"]["read_conductance_S"] * 0.1 ** 2 * 0.5e-9 == pytest.approx(4.0e-12, rel=0.01)
    assert rf.summary_line(None, gated).startswith("no committed read-floor table")
    assert rf.summary_line(table, None).endswith("No committed row-gated read-noise table.")
    x = np.asarray([[0.5] * 784])
    assert rf.read_conductance_S(np.zeros(CROSSBAR_ROWS), x, W_MAX_GOLDEN) == pytest.approx(
        2 * HW.device.C_parallel_S * (1 + 784 * 0.25), rel=1e-12)


def test_the_committed_files_are_the_tables_files_and_a_bad_out_is_refused(tmp_path, capsys):
    """The committed json, csv and md are what files() writes for the committed table (so regenerating changes
    them only where a number moves); study_main refuses an --out it cannot write in, exit 2, nothing written."""
    from cosim.circuit_training import energy_levers

    for module, name in ((rf, "read_floor"), (energy_levers, "energy_levers")):
        where = committed_path("docs", "results", name, f"{name}.json").parent
        assert_files_are(where, module.files(json.loads((where / f"{name}.json").read_text())))
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    assert rf.main(["--out", str(not_a_dir / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("read_floor: error: out:") and not_a_dir.read_text() == "x"
