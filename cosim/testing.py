"""dwcosim's pytest plugin: circuit-vs-analytic checks in your own test suite (docs/testing.md).

Registered on install (entry point ``pytest11``, plugin name ``dwcosim``); with plugin autoloading
off (``PYTEST_DISABLE_PLUGIN_AUTOLOAD=1``) load it with ``-p cosim.testing``.

Fixtures:

- ``dwcosim_block(block, params=None, kind="testbench", **params)``: renders a registered block at
  the given parameters (validated like ``dwcosim netlist --set``), simulates it and returns a
  :class:`BlockRun`: named vectors (``run["v(outp)"]``), ``run.x`` (the sweep or time axis),
  ``run.characterize()`` (the block's characterization at the same parameters). When the test
  fails, every run's vectors (CSV), deck and ngspice raw file are kept under the test's
  ``tmp_path`` and the failure report says where.
- ``dwcosim_engine`` (one shared-library ngspice for the session), ``dwcosim_batch_engine``.

Assertions: :func:`assert_waveform_close` (NRMSE, max |error|, ``rtol``/``atol`` per sample,
Pearson r; the worst samples with their x values) and :func:`assert_checks_pass` (a
characterization's checks, each with its value and limit).

When ngspice is absent: ``--dwcosim-simulator=required`` fails the tests that need it,
``if_available`` (the default) skips them, ``disabled`` skips them even when it is installed. Tests
that need ngspice are those using the fixtures above or marked ``@pytest.mark.dwcosim_simulator``.
"""

from __future__ import annotations

import csv
import difflib
import io
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pytest

from cosim.cosimulation.waveform import compare

SIMULATOR_MODES = ("required", "if_available", "disabled")
_RUNS = pytest.StashKey[list]()


# ------------------------------------------------------------------ assertions

def assert_waveform_close(circuit, analytic, *, nrmse: float | None = None, max_abs: float | None = None,
                          rtol: float | None = None, atol: float | None = None,
                          min_pearson_r: float | None = None, x=None, x_label: str = "x",
                          label: str = "waveform", unit: str = "", n_worst: int = 5) -> None:
    """Assert that circuit samples match analytic samples within the given bounds.

    ``nrmse``: RMS error over the analytic range; ``max_abs``: largest absolute error; ``rtol`` /
    ``atol``: every sample within ``atol + rtol * |analytic|`` (as :func:`numpy.isclose`; either
    alone is allowed); ``min_pearson_r``: smallest allowed correlation. ``x``: the samples' inputs
    (sweep values, times), shown beside the worst samples as ``x_label``. The failure message
    lists the metrics and the ``n_worst`` samples (index, x, circuit, analytic, error).
    """
    if nrmse is None and max_abs is None and min_pearson_r is None and rtol is None and atol is None:
        raise ValueError("give at least one of nrmse, max_abs, rtol, atol, min_pearson_r")
    c = np.asarray(circuit, dtype=float)
    a = np.asarray(analytic, dtype=float)
    result = compare(c, a, n_worst=n_worst)
    xs = None if x is None else np.asarray(x, dtype=float)
    if xs is not None and xs.shape != a.shape:
        raise ValueError(f"x has shape {xs.shape}, the samples {a.shape}")
    u = f" {unit}" if unit else ""
    failures = []
    if nrmse is not None and not result.nrmse <= nrmse:
        failures.append(f"NRMSE {result.nrmse:.4g} > {nrmse:.4g}")
    if max_abs is not None and not result.max_abs_error <= max_abs:
        failures.append(f"max |error| {result.max_abs_error:.4g}{u} > {max_abs:.4g}{u}")
    worst = result.worst
    if rtol is not None or atol is not None:
        allowed = (atol or 0.0) + (rtol or 0.0) * np.abs(a)
        excess = np.abs(c - a) - allowed
        outside = np.flatnonzero(~(excess <= 0))
        if outside.size:
            failures.append(f"{outside.size} of {a.size} samples outside atol {atol or 0:g}{u} + "
                            f"rtol {rtol or 0:g} x |analytic|")
            order = outside[np.argsort(-excess[outside])][:n_worst]  # furthest beyond the tolerance
            worst = [(int(k), float(c[k]), float(a[k])) for k in order]
    if min_pearson_r is not None and not result.pearson_r >= min_pearson_r:
        failures.append(f"Pearson r {result.pearson_r:.5f} < {min_pearson_r:.5f}")
    if failures:
        def where(k: int) -> str:
            return f"{x_label} {xs[k]:+.5g}  " if xs is not None else ""

        rows = "\n".join(f"    sample {k:5d}: {where(k)}circuit {cv:+.5g}  analytic {av:+.5g}  error {cv - av:+.4g}{u}"
                         for k, cv, av in worst)
        raise AssertionError(
            f"{label}: " + "; ".join(failures) +
            f"\n  (NRMSE {result.nrmse:.4g}, max |error| {result.max_abs_error:.4g}{u}, "
            f"r {result.pearson_r:.5f}, {a.size} samples)\n  worst samples:\n{rows}"
        )


def assert_checks_pass(characterization, only: Sequence[str] | None = None) -> None:
    """Assert that a :class:`cosim.characterize.Characterization`'s checks pass (``only``: these,
    by name); the message lists every failing check with its value and limit, and the passing
    ones after them."""
    checks = list(characterization.checks)
    if only is not None:
        known = {c.name for c in checks}
        unknown = [n for n in only if n not in known]
        if unknown:
            raise ValueError(f"{characterization.block} has no checks {unknown}; its checks: {sorted(known)}")
        checks = [c for c in checks if c.name in only]

    def line(c) -> str:
        op = ">=" if c.at_least else "<="
        return f"    {'ok  ' if c.ok else 'FAIL'} {c.name}: {c.value:.5g} {c.unit} (limit {op} {c.limit:.5g} {c.unit})"

    failing = [c for c in checks if not c.ok]
    if failing:
        raise AssertionError(f"{characterization.block}: {len(failing)} of {len(checks)} checks fail at "
                             f"{_changed(characterization)}\n" + "\n".join(map(line, failing + [c for c in checks if c.ok])))


def _changed(characterization) -> str:
    from circuits.params import spice_number
    from circuits.registry import get_block

    defaults = get_block(characterization.block).resolve(None)
    changed = {k: v for k, v in characterization.parameters.items() if defaults.get(k) != v}
    return ", ".join(f"{k}={spice_number(v)}" for k, v in changed.items()) or "its defaults"


# ------------------------------------------------------------------ block runs

class VectorNotFound(KeyError):
    """A vector name the run does not have; the message lists the block's ports first."""

    def __str__(self) -> str:  # KeyError would print the message with quotes around it
        return str(self.args[0])


@dataclass
class BlockRun:
    """One simulation of a registered block: its netlist, parameter values and named vectors."""

    block: str
    kind: str
    values: dict[str, float]
    netlist: object  # circuits.render.Netlist
    result: object  # cosim.engines.SimulationResult
    raw_path: Path | None = None
    _engine: object = field(default=None, repr=False)

    @property
    def vectors(self) -> dict[str, np.ndarray]:
        """Every vector of the last analysis, by the project's names (``v(node)``, ``i(source)``)."""
        return self.result.vectors

    @property
    def ports(self) -> list[str]:
        """The vectors of the block's ports and the testbench's named nodes (no device internals)."""
        from cosim.engines.result import is_device_internal

        return sorted(n for n in self.vectors if not is_device_internal(n))

    @property
    def x(self) -> np.ndarray:
        """The analysis' own axis: ``sweep`` (DC), ``time`` (transient) or ``frequency`` (AC)."""
        for name in ("sweep", "time", "frequency"):
            if name in self.vectors:
                return self.vectors[name]
        raise VectorNotFound(f"{self.block}: the {self.result.plots[-1].kind} analysis has no sweep axis")

    def __getitem__(self, name: str) -> np.ndarray:
        from cosim.engines import normalise_name

        key = normalise_name(name)
        if key in self.vectors:
            return self.vectors[key]
        public = self.ports
        internal = sorted(set(self.vectors) - set(public))
        guess = difflib.get_close_matches(key, list(self.vectors), n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(map(repr, guess))}?" if guess else ""
        raise VectorNotFound(
            f"{self.block} ({self.kind}, {self.result.plots[-1].kind}) has no vector {name!r}{hint}\n"
            f"  ports and named nodes: {', '.join(public)}\n"
            f"  and {len(internal)} device-internal vectors (e.g. {', '.join(internal[:2]) or '-'})")

    def characterize(self):
        """The block's characterization at this run's parameters, on the same engine."""
        from circuits.registry import get_block
        from cosim.characterize import characterize

        defaults = get_block(self.block).resolve(None)
        return characterize(self.block, self._engine, {k: v for k, v in self.values.items() if defaults.get(k) != v})

    def save(self, directory: Path) -> list[Path]:
        """Write the deck, every vector (CSV, one column each) and the raw file into ``directory``."""
        directory.mkdir(parents=True, exist_ok=True)
        deck = directory / f"{self.block}_{self.kind}.cir"
        deck.write_text(self.netlist.text())
        columns = {}
        for name in sorted(self.vectors):  # complex (AC) vectors as real and imaginary parts
            v = self.vectors[name]
            if np.iscomplexobj(v):
                columns[f"{name}.re"], columns[f"{name}.im"] = np.real(v), np.imag(v)
            else:
                columns[name] = v
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(list(columns))
        writer.writerows(zip(*columns.values()))
        table = directory / f"{self.block}_{self.kind}.csv"
        table.write_text(buf.getvalue())
        files = [deck, table]
        if self.raw_path is not None and self.raw_path.is_file():
            files.append(directory / self.raw_path.name)
            if self.raw_path.parent != directory:
                shutil.copyfile(self.raw_path, files[-1])
        return files


def simulate_block(engine, block: str, params: Mapping[str, object] | None = None, kind: str = "testbench",
                   raw_path: Path | None = None) -> BlockRun:
    """Render ``block`` at ``params`` (checked against its ranges) and simulate it on ``engine``."""
    from circuits.render import render

    netlist = render(block, dict(params or {}), kind)
    kwargs = {"raw_path": raw_path} if raw_path is not None else {}
    result = engine.run(netlist.circuit, netlist.analyses, **kwargs)
    return BlockRun(block, kind, dict(netlist.values), netlist, result, raw_path, engine)


# ------------------------------------------------------------------ ngspice present or not

def ngspice_missing() -> str | None:
    """Why ngspice cannot run here, or None."""
    return None if shutil.which("ngspice") else "ngspice is not installed (no `ngspice` on PATH)"


def _need_simulator(config) -> None:
    mode = config.getoption("dwcosim_simulator")
    if mode == "disabled":
        pytest.skip("needs ngspice; --dwcosim-simulator=disabled")
    reason = ngspice_missing()
    if reason:
        if mode == "required":
            pytest.fail(f"--dwcosim-simulator=required: {reason}", pytrace=False)
        pytest.skip(reason)


def pytest_addoption(parser) -> None:
    group = parser.getgroup("dwcosim")
    group.addoption("--dwcosim-simulator", dest="dwcosim_simulator", choices=SIMULATOR_MODES,
                    default=None, help="tests that need ngspice when it is absent: required (fail), "
                                       "if_available (skip; the default), disabled (always skip)")
    parser.addini("dwcosim_simulator", "default of --dwcosim-simulator", default="if_available")


def pytest_configure(config) -> None:
    if config.getoption("dwcosim_simulator") is None:
        mode = config.getini("dwcosim_simulator")
        if mode not in SIMULATOR_MODES:
            raise pytest.UsageError(f"dwcosim_simulator = {mode!r}: use one of {', '.join(SIMULATOR_MODES)}")
        config.option.dwcosim_simulator = mode
    config.addinivalue_line("markers", "dwcosim_simulator: the test needs ngspice (see --dwcosim-simulator)")


def pytest_runtest_setup(item) -> None:
    if item.get_closest_marker("dwcosim_simulator") is not None:
        _need_simulator(item.config)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    runs = item.stash.get(_RUNS, None)
    if report.when == "call" and report.failed and runs:
        where = []
        for k, (run, directory) in enumerate(runs, start=1):
            target = directory / f"{k:02d}_{run.block}"
            run.save(target)
            where.append(str(target))
        report.sections.append(("dwcosim waveforms", "kept (deck, vectors as CSV, raw file):\n  "
                                + "\n  ".join(where)))


# ------------------------------------------------------------------ fixtures

@pytest.fixture(scope="session")
def dwcosim_engine(request):
    """A shared-library ngspice engine (one worker process) for the whole session."""
    _need_simulator(request.config)
    from cosim.engines import SharedEngine

    with SharedEngine() as engine:
        yield engine


@pytest.fixture(scope="session")
def dwcosim_batch_engine(request):
    """An ``ngspice -b`` engine."""
    _need_simulator(request.config)
    from cosim.engines import BatchEngine

    with BatchEngine() as engine:
        yield engine


@pytest.fixture
def dwcosim_block(request, dwcosim_engine, tmp_path):
    """``dwcosim_block(block, params=None, kind="testbench", **params) -> BlockRun``: render and
    simulate a registered block; its waveforms are kept under ``tmp_path`` when the test fails."""
    runs = request.node.stash.setdefault(_RUNS, [])
    directory = tmp_path / "dwcosim_waveforms"

    def run(block: str, params: Mapping[str, object] | None = None, kind: str = "testbench", **more) -> BlockRun:
        directory.mkdir(parents=True, exist_ok=True)
        raw = directory / f"{len(runs) + 1:02d}_{block}.raw"
        result = simulate_block(dwcosim_engine, block, {**(params or {}), **more}, kind, raw_path=raw)
        runs.append((result, directory))
        return result

    return run
