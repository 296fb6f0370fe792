"""Issue 11, item 7: non-finite yield bounds (and other spec numbers) are refused."""

import math

import pytest

from cosim.cli import main
from circuits.errors import InputError
from cosim.sweep.spec import spec_from_mapping

BASE = {"block": "diffpair_neuron", "params": {"w_in": ["60n"]}}


@pytest.mark.parametrize("bound", ["min", "max"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_toml_yield_bound_must_be_finite(bound, value):
    data = {**BASE, "montecarlo": {"samples": 3, "yield": {"output_offset_V": {bound: value}}}}
    with pytest.raises(InputError, match=rf"yield output_offset_V\.{bound}: -?(nan|inf) is not a finite number"):
        spec_from_mapping(data)


def test_toml_yield_spec_file_with_nan_exits_2(tmp_path, capsys):
    spec = tmp_path / "mc.toml"
    spec.write_text('block = "diffpair_neuron"\n[params]\nw_in = ["60n"]\n'
                    "[montecarlo]\nsamples = 3\nyield.output_offset_V = { max = nan }\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == ("dwcosim sweep: error: yield output_offset_V.max: nan is not "
                                       "a finite number\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("key, value", [("timeout_s", math.nan), ("fixed", {"v_step": math.inf}),
                                        ("params", {"w_in": [math.nan]})])
def test_other_spec_numbers_must_be_finite(key, value):
    with pytest.raises(InputError, match="is not a finite number"):
        spec_from_mapping({**BASE, key: value})


@pytest.mark.parametrize("option, text", [
    ("--yield", "output_offset_V<=nan"), ("--yield", "output_offset_V>=inf"),
    ("--yield", "output_offset_V<=1e999"), ("--best", "output_offset_V<=nan"),
    ("--best", "output_offset_V>-1e400"),
])
def test_command_line_bounds_must_be_finite(tmp_path, capsys, option, text):
    extra = ["--mc", "3"] if option == "--yield" else ["--minimize", "output_offset_V"]
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=60n", option, text, *extra,
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "output_offset_V" in err and "number" in err
    assert not (tmp_path / "out").exists()
