"""Issue 16: two-sided yield specs on the command line, a note where a one-sided spec lets samples
far out on the other side pass, spec lines on Monte-Carlo histograms, engineering-prefix axes, units
in results.csv headers, and the plots' own time in the summary."""

import csv
import json

import numpy as np
import pytest

from circuits.errors import InputError
from cosim.commands.sweep import _parse_yield
from cosim.sweep.analysis import _one_sided_passes
from cosim.sweep.spec import YieldSpec


@pytest.mark.parametrize("text, expected", [
    ("output_offset_V<=20m", ("output_offset_V", {"max": 0.02})),
    ("gain>=1.5", ("gain", {"min": 1.5})),
    ("-20m<=output_offset_V<=20m", ("output_offset_V", {"min": -0.02, "max": 0.02})),
    ("1u <= i_out <= 2.5u", ("i_out", {"min": 1e-6, "max": 2.5e-6})),
    ("|output_offset_V|<=20m", ("output_offset_V", {"min": -0.02, "max": 0.02})),
])
def test_yield_forms(text, expected):
    name, bounds = _parse_yield(text)
    assert name == expected[0]
    assert bounds == pytest.approx(expected[1])


@pytest.mark.parametrize("text, message", [
    ("20m<=output_offset_V<=-20m", "lower bound 0.02 is above the upper bound -0.02"),
    ("|output_offset_V|<=-1m", "can never hold"),
    ("output_offset_V<20m", "use METRIC<=X, METRIC>=X, LO<=METRIC<=HI or |METRIC|<=X"),
    ("-20m<=output_offset_V<=nan", "'nan' is not a number"),
])
def test_bad_yield_forms_name_the_setting(text, message):
    with pytest.raises(InputError, match=message) as info:
        _parse_yield(text)
    assert info.value.field == "yield_spec"


def test_one_sided_spec_on_a_signed_metric_is_flagged():
    values = np.array([-0.07, -0.01, 0.0, 0.015, 0.03])
    note = _one_sided_passes(YieldSpec("output_offset_V", max=0.02), values)
    assert note.startswith("one-sided: 1 sample(s) below -0.02 pass") and "'|output_offset_V|<=0.02'" in note
    assert _one_sided_passes(YieldSpec("output_offset_V", min=-0.02, max=0.02), values) == ""
    assert _one_sided_passes(YieldSpec("gain", min=1.0), np.array([1.2, 0.9])) == ""  # positive bound: no mirror


def test_engineering_prefix_axes():
    from cosim.output.plotting import axis_label, new_figure

    fig, ax = new_figure()
    assert axis_label("w_in", "m", ax.xaxis) == "w_in"
    assert ax.xaxis.get_major_formatter()(1e-7) == "100 nm"
    assert axis_label("r_load", "ohm", ax.yaxis) == "r_load"
    assert ax.yaxis.get_major_formatter()(13.3e3) == "13.3 k\u03a9"
    assert axis_label("max_deviation_pct", "%", ax.yaxis) == "max_deviation_pct [%]"
    assert axis_label("n", "", ax.yaxis) == "n"


def test_cli_two_sided_yield_histogram_spec_lines_and_csv_units(tmp_path, ngspice_available, capsys):
    from cosim.cli import main

    out = tmp_path / "mc"
    assert main(["sweep", "--block", "diffpair_neuron", "--set", "v_step=20m", "--set", "w_in=240n",
                 "--set", "l_in=160n", "--metric", "output_offset_V,lambda_circuit", "--mc", "8",
                 "--mc-seed", "3", "--yield", "|output_offset_V|<=20m", "--workers", "2", "--quiet",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / "results.json").read_text())
    offsets = [p["metrics"]["output_offset_V"] for p in doc["points"]]
    (stats,) = doc["montecarlo"]
    assert stats["yield"]["per_metric"]["output_offset_V"]["spec"] == \
        "output_offset_V >= -0.02 and output_offset_V <= 0.02"
    assert stats["yield"]["overall"] == pytest.approx(sum(-0.02 <= o <= 0.02 for o in offsets) / 8)
    # the histogram marks both limits; its data sits beside the PNG
    rows = list(csv.DictReader((out / "plots" / "output_offset_V_hist.csv").open()))
    spec_x = {r["series"]: float(r["x"]) for r in rows if r["series"].startswith("spec")}
    assert spec_x == {"spec min -0.02": -0.02, "spec max 0.02": 0.02}
    assert sum(r["series"] != "spec min -0.02" and not r["series"].startswith("spec") for r in rows) > 0
    # units in the headers; the summary says what the plots cost
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert "output_offset_V [V]" in header and "lambda_circuit [1/V]" in header and "wall_s [s]" in header
    assert doc["plots_wall_s"] > 0 and f"({doc['plots_wall_s']:.1f} s)" in printed
