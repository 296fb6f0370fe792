"""Issue 11: property-based tests of the input boundary.

``dwcosim netlist BLOCK --set NAME=VALUE`` for every registered block and parameter, and the
sweep spec loader, with generated input: exit 0 or 2 (a clean one-line message), never a
traceback, nothing written on 2.
"""

import contextlib
import io
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from circuits.errors import ParameterError
from circuits.params import spice_number
from circuits.registry import all_blocks
from cosim.cli import main
from circuits.errors import InputError
from circuits.mismatch import MISMATCH_PARAMS
from cosim.sweep.spec import parse_axis_text, spec_from_mapping
from cosim.sweep.target_cosim import READ_PARAMS, RUN_PARAMS
from cosim.cosimulation.read_path import FRONT_ENDS

REPO = Path(__file__).resolve().parents[1]
BLOCKS = all_blocks()
PARAMS = [(b.name, p) for b in BLOCKS for p in b.params]
SUFFIXES = ["", "t", "g", "meg", "MEG", "k", "m", "M", "u", "n", "p", "f", "x", "mil", "e", "e-"]
# bounded and quick: the whole file runs in well under a minute on 2 cores
FAST = settings(max_examples=300, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])


def _near(limit: float) -> st.SearchStrategy[str]:
    """Texts at and around a limit: as printed, and shifted in its last digits."""
    printed = spice_number(limit)
    return st.sampled_from([printed, printed + "0", "-" + printed, f"{limit!r}",
                            f"{limit * (1 + 1e-12)!r}", f"{limit * (1 - 1e-12)!r}"])


def number_texts() -> st.SearchStrategy[str]:
    """Strings a user might type for a number, well-formed or not."""
    mantissa = st.one_of(st.integers(-10**6, 10**6).map(str),
                         st.floats(allow_nan=True, allow_infinity=True).map(repr),
                         st.decimals(allow_nan=False, allow_infinity=False).map(str))
    exponent = st.one_of(st.just(""), st.integers(-400, 400).map(lambda e: f"e{e}"),
                         st.integers(-10**30, 10**30).map(lambda e: f"e{e}"))
    return st.one_of(
        st.builds(lambda m, e, s: f"{m}{e}{s}", mantissa, exponent, st.sampled_from(SUFFIXES)),
        st.text(max_size=20),
        st.text(alphabet="0123456789.eE+-munpfkgt \t\n\u2028\x00\u0663", max_size=16),
    )


@st.composite
def assignments(draw) -> tuple[str, str, str]:
    block, param = draw(st.sampled_from(PARAMS))
    value = draw(st.one_of(number_texts(), _near(param.min), _near(param.max), _near(param.default)))
    return block, param.name, value


def _run_cli(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse's own usage errors
            rc = exc.code
    return rc, err.getvalue()


@FAST
@given(assignments())
def test_netlist_set_exits_0_or_2_cleanly_and_writes_nothing_on_2(case):
    block, name, value = case
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        rc, err = _run_cli(["netlist", block, "--set", f"{name}={value}", "--out", str(out)])
        assert rc in (0, 2), (rc, err)
        assert "Traceback" not in err
        if rc == 2:
            assert err.startswith("dwcosim netlist: error: ") and err.count("\n") == 1, err
            assert not out.exists(), f"written on exit 2: {list(out.iterdir())}"
            param = next(p for b, p in PARAMS if b == block and p.name == name)
            if value in {spice_number(x) for x in (param.min, param.max, param.default)}:
                # what `dwcosim params` prints is accepted (a constraint may still refuse it)
                assert f"{name} = {value}: outside the allowed range" not in err, err
        else:
            assert err == "" and (out / f"{block}.cir").is_file()


def test_netlist_refusal_through_a_real_process_prints_one_line():
    """The same boundary once through a real process: no traceback reaches stderr."""
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "netlist", "diffpair_neuron", "--set",
                           "v_step=-1e99999999999999999999999999u", "--out", "/nonexistent/never"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr == ("dwcosim netlist: error: v_step: '-1e99999999999999999999999999u': "
                           "exponent out of range\n")
    assert not Path("/nonexistent/never").exists()


# ------------------------------------------------------------------ the sweep spec loader

NAMES = st.one_of(st.sampled_from(sorted({p.name for b in BLOCKS for p in b.params})),
                  st.sampled_from(["neuron__w_in", "feedback__k_mult", "zz", "W_IN", ""]))
SCALARS = st.one_of(number_texts(), st.integers(-10**20, 10**20),
                    st.floats(allow_nan=True, allow_infinity=True), st.booleans())
NUMBERS = st.one_of(SCALARS, st.floats(1e-9, 1e3).map(repr))
TOML_VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=8)
# Small counts (the points are built and validated) and counts past the limit (refused first).
SMALL = st.integers(1, 3)
COUNTS = st.one_of(SMALL, SMALL, SMALL, st.integers(-2, 0), st.integers(10**6 + 1, 10**15), SCALARS)
FEEDBACK = next(b for b in BLOCKS if b.name == "sgd_feedback")
NEURONS = {"current": "current_neuron", "voltage": "voltage_neuron"}


def _value(p) -> st.SearchStrategy:
    """A value for parameter ``p``: mostly inside its range (as text or float), sometimes not."""
    inside = st.floats(p.min, p.max)
    return st.one_of(_near(p.min), _near(p.max), _near(p.default), inside, inside,
                     inside.map(spice_number), inside.map(spice_number), number_texts(), SCALARS)


def _axis(draw, p):
    form = draw(st.sampled_from(["list", "lin", "log", "junk"]))
    if form == "list":
        return draw(st.lists(_value(p), min_size=1, max_size=3))
    if form == "junk":
        return draw(TOML_VALUES)
    axis = {form: draw(st.lists(_value(p), min_size=2, max_size=2))}
    if draw(st.booleans()):
        axis["num"] = draw(COUNTS)
    return axis


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@st.composite
def specs(draw):
    """A sweep spec that is valid but for what the generator breaks: a target, swept and fixed
    parameters with values near and inside their ranges, a method, Monte-Carlo with yields;
    then, mostly, one part replaced by junk or an unknown key added."""
    if draw(st.integers(0, 4)) == 0:  # the co-simulation target: prefixed parameters
        neuron = draw(st.sampled_from(sorted(NEURONS)))
        blocks = {"neuron__": next(b for b in BLOCKS if b.name == NEURONS[neuron]), "feedback__": FEEDBACK}
        data = {"target": "cosim", "name": neuron}
        choices = [(prefix + p.name, p) for prefix, b in blocks.items() for p in b.params]
        choices += [("read__" + n, p) for n, p in READ_PARAMS.items()]
        choices += [("run__" + n, p) for n, p in RUN_PARAMS.items()]
        if draw(st.booleans()):
            data["target_options"] = draw(st.fixed_dictionaries({}, optional={
                "pulse": st.one_of(st.sampled_from(["5ns", "0.5ns"]), TOML_VALUES),
                "iterations": st.one_of(st.sampled_from(["0:50", "0:10", "5:1"]), TOML_VALUES),
                "t_sample": st.one_of(st.sampled_from(["20n", "50n"]), NUMBERS),
                "sample_fraction": st.one_of(st.floats(0.05, 1.0), NUMBERS, TOML_VALUES),
                "t_edge_fraction": NUMBERS,
                "mnist": TOML_VALUES,
                # the read path (issue 13): models, front ends, parasitics, noise and its seeds
                "read": st.one_of(st.sampled_from(["ideal", "norton", "column", "wire"]), TOML_VALUES),
                "front_end": st.one_of(st.sampled_from(sorted({f for fs in FRONT_ENDS.values() for f in fs})
                                                      + ["bogus"]), TOML_VALUES),
                "parasitics": st.one_of(st.booleans(), TOML_VALUES),
                "noise": st.one_of(st.booleans(), TOML_VALUES),
                "noise_seed": st.one_of(st.integers(-1, 2 ** 33), TOML_VALUES),
                "noise_seeds": st.one_of(st.integers(-1, 1001), TOML_VALUES)}))
    else:
        block = draw(st.sampled_from(BLOCKS))
        data = {"block": block.name}
        choices = [(p.name, p) for p in block.params]
    method = draw(st.sampled_from(["grid", "lhs"]))
    data["method"] = method
    if method == "lhs":
        data["samples"] = draw(COUNTS)
    swept = draw(st.lists(st.sampled_from(choices), max_size=2, unique_by=lambda c: c[0]))
    data["params"] = {name: _axis(draw, p) for name, p in swept}
    if method == "lhs":
        for axis in data["params"].values():
            if isinstance(axis, dict) and draw(st.booleans()):
                axis.pop("num", None)
    fixed = draw(st.lists(st.sampled_from(choices), max_size=2, unique_by=lambda c: c[0]))
    data["fixed"] = {name: draw(_value(p)) for name, p in fixed if name not in data["params"]}
    if draw(st.booleans()):
        data["montecarlo"] = {"samples": draw(COUNTS), "seed": draw(st.integers(0, 5)),
                              "avt_n": draw(_value(MISMATCH_PARAMS[0])),
                              "yield": {draw(st.text(min_size=1, max_size=6)): draw(
                                  st.fixed_dictionaries({"max": NUMBERS}, optional={"min": NUMBERS}))}}
    if draw(st.booleans()):
        data["timeout_s"] = draw(st.one_of(st.floats(1, 100), NUMBERS))
    for _ in range(draw(st.sampled_from([0, 0, 1, 2]))):  # break something
        paths = list(_paths(data))[1:]
        path = draw(st.sampled_from(paths))
        node = data
        for key in path[:-1]:
            node = node[key]
        if draw(st.booleans()):
            node[path[-1]] = draw(st.one_of(TOML_VALUES, number_texts()))
        elif isinstance(node, dict):
            node[draw(st.text(max_size=6))] = draw(TOML_VALUES)
    return data


@pytest.fixture(scope="module")
def quick_stream():
    """The cosim target loads the training stream (MNIST, or the golden stream) for every
    target made; once here, then reused, so that each example takes milliseconds."""
    from cosim.cosimulation import harness

    cache = {}
    real = harness.load_stream

    def load_stream(config, mnist=None):
        key = (config.neuron, config.start, config.stop, config.pulse)
        if key not in cache:
            cache[key] = real(config, mnist)
        return cache[key]

    return load_stream


def test_spec_loader_gives_a_clean_error_or_valid_points(quick_stream):
    from cosim.cosimulation import harness

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(harness, "load_stream", quick_stream)
        _check_specs()


@FAST
@given(specs())
@example({"target": "cosim", "name": "current", "target_options": {"sample_fraction": "abc"}})
# an unknown key with a line break: named quoted, on one line (hypothesis found it in CI)
@example({"target": "cosim", "name": "current", "method": "grid", "params": {}, "fixed": {}, "\n": []})
@example({"block": "diffpair_neuron", "params": {"w_in": ["60n"]}, "montecarlo": {"samples": 2, " \t": 1}})
@example({"target": "cosim", "name": "current", "target_options": {"pulse": {"": ""}}})
@example({"block": "diffpair_neuron", "params": {"w_in": ["60n"]},
          "montecarlo": {"samples": 2, "yield": {"output_offset_V": {"max": math.nan}}}})
@example({"block": "diffpair_neuron", "params": {"w_in": {"lin": ["60n", "1u"], "num": 10**15}}})
def _check_specs(data):
    try:
        spec = spec_from_mapping(data)
        points = spec.points()
    except (InputError, ParameterError) as exc:
        assert str(exc) and "\n" not in str(exc).strip(), str(exc)
        return
    assert len(points) == spec.count() <= 10**6
    assert all(all(math.isfinite(v) for v in p.values.values()) for p in points)


def _toml(value) -> str:
    """``value`` as a TOML expression (basic strings are JSON's; tables inline): the spec files
    a user might write, junk included (integers past 64 bits are TOML the loader must refuse)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"


def test_sweep_dry_run_through_the_cli_exits_0_or_2_and_writes_nothing(quick_stream):
    """The same specs as files through ``dwcosim sweep SPEC --dry-run --out DIR``: exit 0 or 2,
    one line on 2, no traceback, and nothing under DIR either way (a dry run writes nothing)."""
    from cosim.cosimulation import harness

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(harness, "load_stream", quick_stream)
        _check_specs_through_cli()


@settings(max_examples=120, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(specs())
@example({"target": "cosim", "name": "voltage", "params": {"read__v_source": ["1m", "0.3"]},
          "target_options": {"read": "norton", "noise_seed": 3}})
@example({"target": "cosim", "name": "current", "target_options": {"front_end": "recalibrated"}})
def _check_specs_through_cli(data):
    with tempfile.TemporaryDirectory() as tmp:
        spec_file, out = Path(tmp) / "spec.toml", Path(tmp) / "out"
        spec_file.write_text("".join(f"{json.dumps(k)} = {_toml(v)}\n" for k, v in data.items()))
        rc, err = _run_cli(["sweep", str(spec_file), "--dry-run", "--out", str(out)])
        assert rc in (0, 2), (rc, err)
        assert "Traceback" not in err
        if rc == 2:
            assert err.startswith("dwcosim sweep: error: ") and err.count("\n") == 1, err
        assert not out.exists(), f"written by a dry run (exit {rc}): {list(out.iterdir())}"


AXIS_TEXTS = st.one_of(
    st.text(max_size=30),
    st.builds(lambda name, kind, parts: f"{name}={kind}:{':'.join(parts)}",
              NAMES, st.sampled_from(["lin", "log", "LOG", "grid", ""]),
              st.lists(st.one_of(number_texts(), st.integers(-5, 10**12).map(str)), max_size=4)),
    st.builds(lambda name, values: f"{name}={','.join(values)}", NAMES,
              st.lists(number_texts(), max_size=4)),
)


@FAST
@given(AXIS_TEXTS, st.sampled_from([b.name for b in BLOCKS]), st.sampled_from(["grid", "lhs"]))
def test_axis_texts_give_a_clean_error_or_valid_points(text, block, method):
    try:
        axis = parse_axis_text(text)
        data = {"block": block, "method": method, "params": {axis.name: axis}}
        if method == "lhs":
            data["samples"] = 3
        points = spec_from_mapping(data).points()
    except (InputError, ParameterError):
        return
    assert points and all(math.isfinite(v) for p in points for v in p.swept.values())
