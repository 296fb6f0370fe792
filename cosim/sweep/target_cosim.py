"""Sweep target ``cosim``: the co-simulation harness, with the i_write error as a metric.

Spec::

    target = "cosim"
    name = "current"                 # the neuron: "voltage", "current" or "current_opfree"
    metrics = ["i_write_nrmse", "y_nrmse", "energy_per_sample_J"]   # energy: also a Pareto plot
    [target_options]
    pulse = "5ns"                    # default: the paper's pairing for the neuron
    iterations = "0:50"              # default: the golden stream's window
    t_sample = "20n"                 # optional: time per sample (s)
    read = "norton"                  # read-path model (docs/read_path.md); default "ideal"
    front_end = "recalibrated"       # default: the neuron's default for a loaded column
    parasitics = true                # the neuron's c_in / c_load in the circuit
    row_gating = true                # undriven rows switched off the column (needs a loaded read)
    noise = true                     # seeded noise; metrics are means over noise_seeds (default 5)
    [params]
    neuron__w_in = ["1u", "2u"]      # neuron block parameters: "neuron__" + name
    feedback__k_mult = [1.55, 1.6]   # sgd_feedback parameters: "feedback__" + name
    read__v_source = { log = ["1m", "300m"], num = 6 }   # read voltage per unit input (V)
    read__c_cell = ["0.5f", "2f"]    # capacitance per column cell (F)
    read__front_end_noise = ["0.1n", "1n"]  # e_n of front_end = "ideal_virtual_ground" (V/rtHz; noise = true)
    read__neuron_gain = [1, 4]       # the virtual ground's current gain into the neuron (r_in sized for it)
    run__t_sample = ["5n", "200n"]   # time per sample (s)

Parameters are the neuron's and the feedback block's own (validated by their
schemas), prefixed, and the read path's and the run's (:data:`READ_PARAMS`,
:data:`RUN_PARAMS`). The stream comes from :func:`cosim.cosimulation.harness.load_stream`
(MNIST when available, else the golden stream) and is part of the cache key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import shlex
from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.errors import ParameterError

from circuits.device import PAPER
from circuits.params import Param, parse_number, spice_number
from circuits.errors import InputError
from cosim.cosimulation.energy import TERMS
from circuits.blocks.vg_front_end import NEURON_GAIN_RANGE
from cosim.cosimulation.read_path import (C_CELL_F, C_CELL_RANGE_F, FRONT_END_E_N_RANGE_V_PER_RTHZ, IDEAL_NEURON_GAIN_RANGE,
                                         V_SOURCE_RANGE_V)

PREFIXES = {"neuron": "neuron__", "feedback": "feedback__", "read": "read__", "run": "run__"}
_OPTIONS = {"pulse", "iterations", "t_sample", "sample_fraction", "mnist", "read", "front_end", "parasitics",
            "noise", "noise_seed", "noise_seeds", "row_gating"}
#: Library field names as the spec's parameters (for error messages).
_SPEC_NAMES = {"v_source_V": "read__v_source", "c_cell_F": "read__c_cell", "t_sample": "run__t_sample"}
#: Sweepable read-path quantities (ReadPath fields) and run quantities (CosimConfig fields).
READ_PARAMS = {"v_source": Param("v_source", "V", PAPER.V_source_V, *V_SOURCE_RANGE_V,
                                  "read voltage per unit input (V_source)"),
               "c_cell": Param("c_cell", "F", C_CELL_F, *C_CELL_RANGE_F, "capacitance per column cell"),
               "front_end_noise": Param("front_end_noise", "V/rtHz", 0.0, *FRONT_END_E_N_RANGE_V_PER_RTHZ,
                                        "white input noise of the ideal virtual ground (front_end = "
                                        "ideal_virtual_ground, noise = true)"),
               "neuron_gain": Param("neuron_gain", "1", 1.0, *IDEAL_NEURON_GAIN_RANGE,
                                    "current gain of the virtual ground into the neuron, r_in sized for it "
                                    f"(front_end = ideal_virtual_ground; virtual_ground up to "
                                    f"{NEURON_GAIN_RANGE[1]:g})")}
RUN_PARAMS = {"t_sample": Param("t_sample", "s", 5e-9, 0.1e-9, 1e-6, "time each sample is held")}
#: The energy metrics: the total and every term of cosim.cosimulation.energy, per sample (J).
ENERGY_TERMS = ("total", *TERMS)


def energy_metric(term: str) -> str:
    """The sweep metric of an energy term: "energy_per_sample_J" (the total), "energy_read_per_sample_J", ..."""
    return "energy_per_sample_J" if term == "total" else f"energy_{term}_per_sample_J"


_STREAMS: dict = {}


def _integer(raw: object, field: str, lo: int, hi: int) -> int:
    """A whole number in lo..hi from a spec value (2.7 is refused, not truncated)."""
    from circuits.validate import check_int
    from cosim.sweep.spec import spec_number

    value = spec_number(raw, field)
    if value != int(value):
        raise InputError(f"must be an integer in {lo}..{hi}, got {raw!r}", field)
    return check_int(field, int(value), lo, hi)


def _stream(config, mnist) -> tuple[dict, str]:
    """The target's stream, once per process: a spec makes its target more than once, and a stream
    from MNIST trains the 200-epoch reference."""
    import os

    from cosim.cosimulation import harness

    key = (config.node, config.epoch, config.start, config.stop, config.inputs, mnist, os.environ.get("MNIST_DIR"))
    if key not in _STREAMS:
        _STREAMS[key] = harness.load_stream(config, mnist)
    return _STREAMS[key]


class CosimTarget:
    kind = "cosim"

    def __init__(self, name: str | None, options: Mapping[str, object]):
        from cosim.cosimulation import harness
        from cosim.training.streams import parse_iterations

        unknown = set(options) - _OPTIONS
        if unknown:
            raise InputError(f"cosim target options: unknown {sorted(unknown)}; allowed: {sorted(_OPTIONS)}")
        from cosim.sweep.spec import spec_number

        self.name = name or "current"
        self.options = dict(options)
        start, stop = parse_iterations(str(options.get("iterations", "0:50")))
        t_sample = options.get("t_sample")
        for key, what in (("mnist", "a directory"), ("pulse", "a pulse width such as \"5ns\"")):
            if options.get(key) is not None and not isinstance(options[key], str):
                raise InputError(f"target_options.{key}: expected {what}, got {options[key]!r}")
        mnist = options.get("mnist")
        for key in ("read", "front_end"):
            if options.get(key) is not None and not isinstance(options[key], str):
                raise InputError(f"target_options.{key}: expected a name, got {options[key]!r}")
        for key in ("parasitics", "noise", "row_gating"):
            if not isinstance(options.get(key, False), bool):
                raise InputError(f"target_options.{key}: expected true or false, got {options[key]!r}")
        from cosim.cosimulation.read_path import ReadPath

        for key in ("noise_seeds", "noise_seed"):
            if key in options and not options.get("noise", False):
                raise InputError("applies only with noise = true", f"target_options.{key}")
        self.noise_seeds = _integer(options.get("noise_seeds", harness.NOISE_SEEDS), "target_options.noise_seeds",
                                    1, 1000)
        read = ReadPath(model=options.get("read", "ideal"), front_end=options.get("front_end"),
                        parasitics=options.get("parasitics", False), noise=options.get("noise", False),
                        row_gating=options.get("row_gating", False),
                        noise_seed=_integer(options.get("noise_seed", 0), "target_options.noise_seed", 0, 2 ** 32 - 1))
        self.config = harness.CosimConfig(
            neuron=self.name, pulse=options.get("pulse"), start=start, stop=stop,
            t_sample=None if t_sample is None else spec_number(t_sample, "target_options.t_sample"),
            sample_fraction=spec_number(options.get("sample_fraction", 0.9),
                                        "target_options.sample_fraction"), read=read)
        self.stream, self.source = _stream(self.config, mnist)
        from circuits.registry import get_block

        self.blocks = {"neuron": get_block(self.config.neuron_block), "feedback": get_block(self.config.feedback_block)}

    def _split(self, values: Mapping[str, object]) -> dict[str, dict]:
        parts = {"neuron": {}, "feedback": {}, "read": {}, "run": {}}
        for key, value in values.items():
            for part, prefix in PREFIXES.items():
                if key.startswith(prefix):
                    parts[part][key[len(prefix):]] = value
                    break
            else:
                raise ParameterError(f"{key!r}: cosim parameters are neuron__NAME, feedback__NAME, read__NAME "
                                     "or run__NAME")
        return parts

    def param(self, name: str) -> Param:
        for part, table in (("read", READ_PARAMS), ("run", RUN_PARAMS)):
            if name.startswith(PREFIXES[part]):
                inner = name[len(PREFIXES[part]):]
                if inner not in table:
                    raise ParameterError(f"{inner!r} is not a {part} parameter; known: {', '.join(table)}")
                return dataclasses.replace(table[inner], name=name)
        for part, prefix in PREFIXES.items():
            if name.startswith(prefix):
                block = self.blocks[part]
                inner = name[len(prefix):]
                if inner not in block.schema:
                    raise ParameterError(f"{inner!r} is not a parameter of {block.name}; known: "
                                         f"{', '.join(block.schema.names())}")
                return dataclasses.replace(block.schema[inner], name=name)
        raise ParameterError(f"{name!r}: cosim parameters are neuron__NAME ({self.blocks['neuron'].name}), "
                             f"feedback__NAME (sgd_feedback), read__NAME ({', '.join(READ_PARAMS)}) or run__NAME "
                             f"({', '.join(RUN_PARAMS)})")

    def _config(self, values: Mapping[str, object]):
        parts = self._split(values)
        read = self.config.read
        if "v_source" in parts["read"]:
            read = dataclasses.replace(read, v_source_V=READ_PARAMS["v_source"].check(parts["read"]["v_source"]))
        if "c_cell" in parts["read"]:
            read = dataclasses.replace(read, c_cell_F=READ_PARAMS["c_cell"].check(parts["read"]["c_cell"]))
        if "neuron_gain" in parts["read"]:
            read = dataclasses.replace(read, neuron_gain=READ_PARAMS["neuron_gain"].check(parts["read"]["neuron_gain"]))
        if "front_end_noise" in parts["read"]:
            if not read.noise:
                raise InputError("applies only with noise = true (it is the front end's noise)", "read__front_end_noise")
            read = dataclasses.replace(read, front_end_e_n_V_per_rtHz=READ_PARAMS["front_end_noise"].check(
                parts["read"]["front_end_noise"]))
        changes = {}
        if "t_sample" in parts["run"]:
            changes["t_sample"] = RUN_PARAMS["t_sample"].check(parts["run"]["t_sample"])
        return dataclasses.replace(self.config, neuron_overrides=parts["neuron"], feedback_overrides=parts["feedback"],
                                   read=read, **changes)

    def resolve(self, overrides: Mapping[str, object]) -> dict[str, float]:
        from cosim.cosimulation import harness

        parts = self._split(overrides)
        try:
            harness.refuse_ineffective_overrides(self._config(overrides), self.stream)  # validates both blocks
        except InputError as exc:  # the library's read-path names as this target's parameters
            if exc.field in _SPEC_NAMES:
                raise InputError(exc.detail, _SPEC_NAMES[exc.field]) from None
            raise
        return {f"{PREFIXES[p]}{k}": parse_number(v, k) if isinstance(v, str) else float(v)
                for p, d in parts.items() for k, v in d.items()}

    def cache_material(self, values: Mapping[str, float], mismatch: dict | None) -> str:
        from circuits.netlist import compose
        from circuits.render import TEMPLATE_DIR
        from circuits import __version__
        from cosim.cosimulation import harness
        from circuits.mismatch import MismatchModel, apply_mismatch

        import tempfile

        with tempfile.TemporaryDirectory(prefix="dwcosim-key-") as tmp:
            circuit, analyses = harness.build_circuit(self._config(values), self.stream, Path(tmp))
            # data files (noise, the column's rows) by content, not by their temporary path
            data = [hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(Path(tmp).iterdir())]
            circuit = circuit.replace(str(Path(tmp).resolve()), "<data>") + "\n* data " + " ".join(data)
        if mismatch:
            circuit = apply_mismatch(circuit, MismatchModel.from_mapping(mismatch["model"]), mismatch["seed"]).text
        import circuits.blocks as blocks_pkg
        from cosim.sweep.fingerprint import code_fingerprint

        # The import closure of the harness and of every block module (children included), and
        # every template.
        blocks = [f"circuits.blocks.{p.stem}" for p in sorted(Path(blocks_pkg.__file__).parent.glob("*.py"))]
        code = [code_fingerprint("cosim.cosimulation.harness", "cosim.sweep.target_cosim", "cosim.sweep.worker",
                                 "cosim.engines", *blocks)]
        for template in sorted(TEMPLATE_DIR.glob("*.j2")):
            code.append(hashlib.sha256(template.read_bytes()).hexdigest())
        stream_hash = hashlib.sha256(np.ascontiguousarray(self.stream["I_read_A"]).tobytes()
                                     + np.ascontiguousarray(self.stream["Y"]).tobytes()).hexdigest()
        return "\n".join(["target=cosim", f"neuron={self.name}", f"dwcosim={__version__}",
                          f"options={sorted(self.options.items())}", f"stream={stream_hash}",
                          compose(circuit, analyses), hashlib.sha256("\n".join(code).encode()).hexdigest()])

    def evaluate(self, engine, values: Mapping[str, float]) -> dict:
        from cosim.cosimulation import harness

        runs, spread = harness.run_seeds(self._config(values), engine, self.stream, self.noise_seeds)
        m = runs[0].metrics
        metrics = {"samples_unsettled": float(m["settling_margin_s"]["samples_unsettled"]),
                   "settling_margin_min_s": m["settling_margin_s"]["min"]}
        # the comparison metrics: with noise, each is the mean over the seeds, with its spread
        for group, name in harness.SEED_METRICS:
            key = f"{group}_{name}"
            metrics[key] = spread[f"{group}.{name}"]["mean"]
            if self.config.read.noise:
                metrics[f"{key}_std"] = spread[f"{group}.{name}"]["std"]
        if self.config.read.noise:  # the figures of one seed are not the result: only the spread says it
            metrics["samples_unsettled"] = float(np.mean([r.metrics["settling_margin_s"]["samples_unsettled"]
                                                          for r in runs]))
            metrics["settling_margin_min_s"] = float(np.min([r.metrics["settling_margin_s"]["min"] for r in runs]))
        # energy per sample from the transient (cosim.cosimulation.energy); with noise, the mean over seeds
        for term in ENERGY_TERMS:
            metrics[energy_metric(term)] = float(np.mean([r.energy["per_sample_mean_J"][term] for r in runs]))
        assert set(metrics) == set(self.metric_names())
        units = {"i_write_max_abs_error_A": "A", "settling_margin_min_s": "s",
                 **{energy_metric(term): "J" for term in ENERGY_TERMS}}
        return {"metrics": metrics, "units": units, "checks": {}, "checks_ok": True}

    def metric_names(self) -> list[str]:
        """Every metric a point of this target reports (known before anything runs)."""
        from cosim.cosimulation import harness

        names = ["samples_unsettled", "settling_margin_min_s"]
        for group, name in harness.SEED_METRICS:
            key = f"{group}_{name}"
            names += [key] + ([f"{key}_std"] if self.config.read.noise else [])
        return names + [energy_metric(term) for term in ENERGY_TERMS]

    def render_command(self, values: Mapping[str, float]) -> str:
        parts = self._split(values)
        args = [f"--neuron {shlex.quote(self.name)}", f"--t-pulse {self.config.pulse}",
                f"--iterations {self.config.start}:{self.config.stop}"]
        config = self._config(values)
        if config.t_sample is not None:
            args.append(f"--t-sample {spice_number(config.t_sample)}")
        read = config.read
        if read.model != "ideal":
            args.append(f"--read {read.model}")
        if read.v_source_V != READ_PARAMS["v_source"].default:
            args.append(f"--v-source {spice_number(read.v_source_V)}")
        if read.front_end:
            args.append(f"--front-end {read.front_end}")
        if read.c_cell_F is not None:
            args.append(f"--c-cell {spice_number(read.c_cell_F)}")
        if read.neuron_gain != 1.0:
            args.append(f"--neuron-gain {spice_number(read.neuron_gain)}")
        if read.front_end_e_n_V_per_rtHz is not None:
            args.append(f"--front-end-noise {spice_number(read.front_end_e_n_V_per_rtHz)}")
        args += ["--row-gating"] if read.row_gating else []
        args += (["--parasitics"] if read.parasitics else []) + (["--noise", f"--noise-seed {read.noise_seed}",
                                                                   f"--noise-seeds {self.noise_seeds}"]
                                                                  if read.noise else [])
        args += [f"--set-neuron {k}={spice_number(v)}" for k, v in parts["neuron"].items()]
        args += [f"--set-feedback {k}={spice_number(v)}" for k, v in parts["feedback"].items()]
        return "dwcosim cosim " + " ".join(args)


def make_target(name, options):
    return CosimTarget(name, options)
