"""Commands of the software reference: ``train``, ``streams``, ``fetch-mnist``."""

from __future__ import annotations

from cosim.output.messages import get_logger

import argparse
import sys
from pathlib import Path


from circuits.device import PULSE_WIDTHS_S
from circuits.errors import InputError
from cosim.commands._common import add_conditions_options, add_front_end_noise_option, conditions_from_args
from cosim.output.files import to_json

_MNIST_HELP = ("directory with MNIST IDX files (.gz or raw: train-images-idx3-ubyte etc. or the "
               "paper's train5k-*); default $MNIST_DIR, else the per-user cache filled by "
               "`dwcosim fetch-mnist`")


# ------------------------------------------------------------------ arguments

def _add_training_options(p: argparse.ArgumentParser, epochs_default: int = 200) -> None:
    g = p.add_argument_group("data (default: the paper's setup)")
    g.add_argument("--mnist", metavar="DIR", default=None, help=_MNIST_HELP)
    sel = g.add_mutually_exclusive_group()
    sel.add_argument("--per-digit", type=int, default=None, metavar="K",
                     help="train on the first K images of each digit, in file order "
                          "(default 500: the paper's 5,000 images)")
    sel.add_argument("--n-train", type=int, default=None, metavar="N",
                     help="train on the first N images of the training file instead")
    g.add_argument("--n-test", type=int, default=None, metavar="N",
                   help="test on the first N test images (default all 10,000)")
    g.add_argument("--pixel-scale", type=float, default=255.0,
                   metavar="D", help="input x = pixel intensity / D (dimensionless; default 255, "
                                     "so x in [0, 1]; the paper does not say)")
    t = p.add_argument_group("training (eqs 2, 10-12; defaults are the paper's)")
    t.add_argument("--epochs", type=int, default=epochs_default,
                   metavar="N", help=f"epochs, 1..100000 (default {epochs_default})")
    t.add_argument("--eta", type=float, default=0.1, metavar="ETA",
                   help="learning rate (dimensionless, default 0.1)")
    t.add_argument("--lambda", dest="lam", type=float, default=1.0,
                   metavar="L", help="slope lambda of y = 2/(1+exp(-lambda z)) - 1 "
                                     "(dimensionless, default 1)")
    t.add_argument("--init", choices=("zeros", "normal"), default="zeros",
                   help="initial weights: zeros (default) or normal(0, --init-std) from --seed")
    t.add_argument("--init-std", type=float, default=0.01, metavar="S",
                   help="standard deviation of --init normal (weight units, default 0.01)")
    t.add_argument("--shuffle", action="store_true",
                   help="shuffle the samples every epoch from --seed (default: file order)")
    t.add_argument("--seed", type=int, default=0, metavar="S",
                   help="integer >= 0 seeding --init normal, --shuffle and the chips' mismatch draws of "
                        "--chips (default 0)")


def _config(args):
    from cosim.training.reference import TrainConfig

    return TrainConfig(epochs=args.epochs, lam=args.lam, eta=args.eta, init=args.init,
                       init_std=args.init_std, shuffle=args.shuffle, seed=args.seed)


def _dataset(args):
    from cosim.training.mnist import load_dataset

    per_digit = args.per_digit if args.per_digit is not None else (
        None if args.n_train is not None else 500)
    return load_dataset(args.mnist, n_train=args.n_train, per_digit=per_digit,
                        n_test=args.n_test, pixel_scale=args.pixel_scale)


def _log(args, msg: str) -> None:
    get_logger("training").info(msg)


def _check_requirements(args) -> None:
    from circuits.validate import check_real

    for name in ("require_train_accuracy", "require_test_accuracy"):
        if getattr(args, name) is not None:
            check_real(name, getattr(args, name), 0.0, 100.0, lo_open=True)


def _verdict(args, summary: dict) -> int:
    """PASS / FAIL of each --require-*-accuracy (stdout, after the summary); 1 when one is missed."""
    code = 0
    for which in ("train", "test"):
        need = getattr(args, f"require_{which}_accuracy")
        if need is None:
            continue
        got = 100 * summary[f"{which}_accuracy"][-1]
        ok = got >= need
        code |= not ok
        print(f"{'PASS' if ok else 'FAIL'}: {which} accuracy {got:.2f} % {'>=' if ok else '<'} {need:g} % "
              f"(--require-{which}-accuracy)", file=sys.stderr if args.json else sys.stdout)
    return int(code)


def _chips_options(args) -> dict:
    """``--chips``, ``--mismatch-scale``, ``--mismatch-parts``, checked (each refused, naming it, without
    what it needs) as keyword arguments of hardware_train_and_write."""
    if args.chips is not None:
        from cosim.circuit_training.chips import check_chips
        from cosim.circuit_training.loop import parse_hardware

        if not args.hardware or "circuits" not in parse_hardware(args.hardware):
            raise InputError("simulated chips differ in their circuits' mismatch: give --hardware circuits "
                             "(or circuits,devices)", "chips")
        check_chips(args.chips)
    if args.mismatch_scale is not None:
        from cosim.circuit_training.chips import mismatch_coefficients

        if args.chips is None:
            raise InputError("scales the chips' mismatch draws: give --chips N", "mismatch_scale")
        mismatch_coefficients(args.mismatch_scale)
    parts = ("neuron", "feedback")
    if args.mismatch_parts is not None:
        from cosim.circuit_training.chips import parse_mismatch_parts

        if args.chips is None:
            raise InputError("chooses which circuits of the chips get mismatch draws: give --chips N",
                             "mismatch_parts")
        parts = parse_mismatch_parts(args.mismatch_parts)
    from circuits.validate import check_int, check_real
    from cosim.circuit_training.calibration import CALIBRATED_MODES, MAX_BITS, check_trims
    from cosim.presets import PAPER_NEURONS

    trims = "nominal" if args.trims is None else check_trims(args.trims)
    if trims != "nominal" and args.neuron is not None and args.neuron not in PAPER_NEURONS:
        raise InputError(f"{trims}: the trims other than nominal are the paper feedback's (sgd_feedback); the "
                         f"{args.neuron} path has its block's nominal trims only", "trims")
    if args.trims is not None and args.chips is None:
        raise InputError("sets the simulated chips' offset trims: give --chips N", "trims")
    if args.cal_temp is not None:
        from circuits.conditions import TEMP_RANGE_C

        if trims not in CALIBRATED_MODES:
            raise InputError("is the temperature of the chips' power-up calibration: give --trims ideal or dac",
                             "cal_temp")
        check_real("cal_temp", args.cal_temp, *TEMP_RANGE_C, unit="C")
    if args.x_trim_bits is not None:
        if trims != "dac":
            raise InputError("sets the input stages' trim DAC resolution: give --trims dac", "x_trim_bits")
        check_int("x_trim_bits", args.x_trim_bits, 1, MAX_BITS)
    workers = 1
    if args.workers is not None and args.chips is None:
        raise InputError("sets how many simulated chips run at once: give --chips N", "workers")
    if args.chips is not None:
        from cosim.circuit_training.chips import check_workers

        workers = check_workers(args.workers, args.chips)  # None: the cores
    return {"chips": args.chips, "mismatch_scale": 1.0 if args.mismatch_scale is None else args.mismatch_scale,
            "mismatch_parts": parts, "trims": trims, "cal_temp_C": args.cal_temp, "x_trim_bits": args.x_trim_bits,
            "chip_workers": workers}


def _read_noise_option(args):
    """``--read-noise`` with ``--v-source``, ``--t-sample``, ``--front-end``, checked before any work
    (each of the three refused without it), as a TrainingReadNoise for the run's neuron, or None."""
    given = [name for name in ("v_source", "t_sample", "front_end", "front_end_noise")
             if getattr(args, name, None) is not None]
    given += ["row_gating"] if getattr(args, "row_gating", False) else []
    if not getattr(args, "read_noise", False):
        if given:
            raise InputError("sets the column's read noise in training: give --read-noise", given[0])
        return None
    if not args.hardware:
        raise InputError("the software reference reads ideal weights; the column's read noise applies with "
                         "--hardware (circuits and/or devices)", "read_noise")
    from circuits.params import parse_number
    from cosim.circuit_training.read_noise import TrainingReadNoise
    from cosim.presets import NEURON_FOR_PULSE

    return TrainingReadNoise(
        v_source_V=0.3 if args.v_source is None else parse_number(args.v_source, "--v-source"),
        t_sample_s=1e-9 if args.t_sample is None else parse_number(args.t_sample, "--t-sample"),
        neuron=args.neuron or NEURON_FOR_PULSE[args.pulse], front_end=args.front_end,
        row_gating=getattr(args, "row_gating", False),
        front_end_e_n_V_per_rtHz=(None if getattr(args, "front_end_noise", None) is None
                                  else parse_number(args.front_end_noise, "--front-end-noise")),
        temp_C=conditions_from_args(args).temp_C)  # the column at the circuits' temperature


def _cmd_train(args) -> int:
    from cosim.cosimulation import training_energy as energy
    from cosim.presets import NEURON_FOR_PULSE
    from cosim.training.outputs import train_and_write
    from cosim.training.reference import console_progress, train
    from cosim.training.summary import PAPER_NUMBERS

    _check_requirements(args)
    config = _config(args)
    chips = _chips_options(args)
    read_noise = _read_noise_option(args)
    if getattr(args, "inference_v_source", None) is not None:
        from circuits.params import parse_number
        from cosim.circuit_training.loop import check_inference_read

        args.inference_v_source = parse_number(args.inference_v_source, "--inference-v-source")
        check_inference_read(read_noise, args.inference_v_source, chips.get("chips"))
    if getattr(args, "hardware", None):
        return _cmd_train_hardware(args, config, chips, read_noise)
    if args.temp_C is not None or args.corner is not None:
        raise InputError("software training simulates no circuit; --temp/--corner apply with --hardware (the "
                         "extracted circuit behaviour)", "temp_C" if args.temp_C is not None else "corner")
    if args.y_buffer:
        raise InputError("software training simulates no circuit; --y-buffer applies with --hardware circuits",
                         "y_buffer")
    if args.set_feedback:
        raise InputError("software training simulates no circuit; --set-feedback applies with --hardware circuits",
                         "set_feedback")
    opfree = "--hardware circuits --neuron current_opfree"
    for flag, applies in (("gain_cal", opfree), ("offset_cal", opfree), ("label_cal", "--hardware circuits"),
                          ("one_cal", opfree)):
        if getattr(args, flag):
            raise InputError(f"software training simulates no circuit; --{flag.replace('_', '-')} applies with "
                             f"{applies}", flag)
    data = _dataset(args)
    _log(args, f"train: {data.n_train} training / {data.n_test} test images from {data.source}; "
               f"{config.epochs} epochs")
    out = Path(args.out)
    result = train(data.x_train, data.y_train, data.x_test, data.y_test, config, progress=console_progress())
    # energy by term for the paper's two configurations (voltage neuron at 0.5 ns, current neuron at 5 ns)
    breakdowns, skipped = energy.training_breakdowns(result, [(p, NEURON_FOR_PULSE[p]) for p in PULSE_WIDTHS_S],
                                                     progress=lambda m: _log(args, m))
    summary, files = train_and_write(data, config, out, result=result)
    files = sorted(files + energy.write_training_energy(out, breakdowns, skipped, summary["train_accuracy"],
                                                        summary["test_accuracy"], PAPER_NUMBERS["energy_total_J"]))
    if args.json:
        print(to_json(summary))
    else:
        print(f"train accuracy {100 * summary['train_accuracy'][-1]:.2f} %, test accuracy "
              f"{100 * summary['test_accuracy'][-1]:.2f} % after {config.epochs} epochs")
        print(f"w_max {summary['w_max']:.6g}; C_max {summary['C_max_S']:.6g} S, C_min "
              f"{summary['C_min_S']:.6g} S; gain (eq. 8) {summary['gain_eq8']:.6g}")
        for p in PULSE_WIDTHS_S:
            print(f"write energy {p}: total {summary['energy_total_J'][p]:.4g} J, per synapse "
                  f"{summary['energy_per_synapse_J'][p]:.4g} J")
        print("\n".join(energy.breakdown_lines(breakdowns, skipped)))
        print(f"wrote {', '.join(sorted(files))} in {out}")
    return _verdict(args, summary)


def _cmd_chip_table(args) -> int:
    from circuits.validate import check_real
    from cosim.circuit_training.calibration import check_trims
    from cosim.circuit_training.chips import MISMATCH_SCALE_RANGE, check_chips, check_workers
    from cosim.circuit_training.designer import parse_list
    from circuits.conditions import TEMP_RANGE_C

    config = _config(args)
    check_chips(args.chips)
    scales = parse_list(args.scales, "scales", *MISMATCH_SCALE_RANGE)
    temps = parse_list(args.temps, "temps", *TEMP_RANGE_C)
    if args.temp_scale is not None and all(t == 27.0 for t in temps):
        raise InputError("is the Pelgrom scale of the temperature sweep: give --temps with a temperature other "
                         "than 27", "temp_scale")
    temp_scale = check_real("temp_scale", 0.1 if args.temp_scale is None else args.temp_scale,
                            *MISMATCH_SCALE_RANGE)
    trims = tuple(check_trims(t.strip()) for t in args.trims.split(",") if t.strip())
    if not trims:
        raise InputError("needs at least one of nominal, none, ideal, dac", "trims")
    if args.w_max is not None:
        check_real("w_max", args.w_max, 0.0, lo_open=True)
    workers = check_workers(args.workers, args.chips)  # None: the cores
    data = _dataset(args)
    _log(args, f"chip-table: {data.n_train} training / {data.n_test} test images from {data.source}; "
               f"{config.epochs} epochs; {args.chips} chips per row")
    from cosim.circuit_training.designer import designer_table

    table = designer_table(data, config, Path(args.out), n_chips=args.chips, scales=scales, temps=temps,
                           trims=trims, temp_scale=temp_scale, pulse=args.pulse, w_max=args.w_max,
                           log=lambda m: _log(args, m), workers=workers, command=args.command_line)
    print((Path(args.out) / "designer_table.md").read_text())
    print(f"wrote designer_table.json, designer_table.csv, designer_table.md in {args.out} "
          f"({table['meta']['wall_s']:.0f} s)")
    return 0


def _cmd_read_noise_table(args) -> int:
    from cosim.circuit_training.chips import check_workers
    from cosim.circuit_training.noise_table import grid, parse_values, read_noise_table
    from cosim.circuit_training.read_noise import TRAINING_FRONT_ENDS
    from circuits.validate import check_real

    config = _config(args)
    v_sources = parse_values(args.v_sources, "v_sources")
    t_samples = parse_values(args.t_samples, "t_samples")
    front_ends = tuple(f.strip() for f in (args.front_ends or ",".join(TRAINING_FRONT_ENDS[args.neuron])).split(",")
                       if f.strip())
    grid(args.neuron, v_sources, t_samples, front_ends, args.row_gating)  # every cell checked before any work
    if args.w_max is not None:
        check_real("w_max", args.w_max, 0.0, lo_open=True)
    overrides = _table_feedback_overrides(args)
    n_cells = len(v_sources) * len(t_samples) * len(front_ends) + 1
    workers = check_workers(args.workers, n_cells)
    data = _dataset(args)
    _log(args, f"read-noise-table: {data.n_train} training / {data.n_test} test images from {data.source}; "
               f"{config.epochs} epochs; {n_cells} runs on {workers} threads")
    table = read_noise_table(data, config, Path(args.out), neuron=args.neuron, pulse=args.pulse, v_sources=v_sources,
                             t_samples=t_samples, front_ends=front_ends, w_max=args.w_max, workers=workers,
                             row_gating=args.row_gating, log=lambda m: _log(args, m), command=getattr(args, "command_line", ""),
                             feedback_overrides=overrides)
    print((Path(args.out) / "read_noise_table.md").read_text())
    print(f"wrote read_noise_table.json, read_noise_table.csv, read_noise_table.md, read_noise_table.png in "
          f"{args.out} ({table['meta']['wall_s']:.0f} s)")
    return 0


def _table_feedback_overrides(args) -> dict[str, str]:
    """read-noise-table's ``--set-feedback``: the learning path's feedback block's parameters, checked against its
    schema and constraints before any training (names, ranges)."""
    from circuits.params import parse_assignments
    from circuits.registry import get_block
    from cosim.presets import FEEDBACKS

    overrides = parse_assignments(args.set_feedback)
    if overrides:
        get_block(FEEDBACKS[args.neuron]).resolve(overrides)
    return overrides


def _feedback_overrides(args, hardware, chips: dict) -> dict[str, str]:
    """``--set-feedback`` of train --hardware, checked: only with the circuits, and not with --chips (their draws and
    trims are those of the feedback as designed). Gated steering cells (standby_gate=1) are extracted with no offset
    at x = 0 (cosim.cosimulation.behavioural.fit_quadratic), so the loop writes their zero inputs nothing."""
    from circuits.params import parse_assignments

    overrides = parse_assignments(args.set_feedback)
    if not overrides:
        return {}
    if "circuits" not in hardware:
        raise InputError("overrides the extracted feedback: give --hardware circuits (or circuits,devices)",
                         "set_feedback")
    if chips.get("chips") is not None:
        raise InputError("the chips' mismatch draws and trims are those of the feedback as designed; give "
                         "--set-feedback without --chips", "set_feedback")
    return overrides


def _require_opfree_circuits(args, hardware, does: str, flag: str) -> None:
    """A calibration of opfree_feedback's extracted circuits: refused (naming ``flag``) without them."""
    if args.neuron != "current_opfree" or "circuits" not in hardware:
        raise InputError(f"{does}: give --hardware circuits --neuron current_opfree", flag)


def _calibration_at_conditions(args, hardware, chips: dict, conditions, overrides: dict) -> tuple[dict, dict | None]:
    """``--gain-cal`` / ``--offset-cal``: the overrides with opfree_feedback's write-stage gains, then its shared offset
    trims, solved at the run's conditions (a chip's power-up calibration where it operates), and what was solved;
    refused where there is no such block, where --set-feedback gives what it would solve, and with --chips (their
    draws keep the nominal trims)."""
    asked = [flag for flag, on in (("gain_cal", args.gain_cal), ("offset_cal", args.offset_cal)) if on]
    if not asked:
        return overrides, None
    from circuits.registry import get_block
    from cosim.characterize.opfree_feedback import SHARED_GAINS, SHARED_OFFSET_TRIMS, calibrate_at_conditions
    from cosim.engines import get_engine
    from cosim.engines.conditions import AtConditions

    _require_opfree_circuits(args, hardware, "calibrates opfree_feedback at the run's conditions", asked[0])
    if chips.get("chips") is not None:
        raise InputError("the chips keep the nominal trims (each chip's own calibration is not modelled for "
                         "current_opfree); give it without --chips", asked[0])
    stage = int(get_block("opfree_feedback").resolve(dict(overrides))["input_stage"])
    for flag, names in (("gain_cal", SHARED_GAINS[stage]), ("offset_cal", SHARED_OFFSET_TRIMS[stage])):
        if flag in asked and (given := sorted(set(overrides) & set(names))):
            raise InputError(f"solves {', '.join(names)} itself; --set-feedback gives {', '.join(given)}: give one "
                             "or the other", flag)
    # the block's own ranges hold: a trim or gain the calibration needs beyond them is refused, not clamped
    try:
        with get_engine("shared") as engine:
            values, record = calibrate_at_conditions(AtConditions(engine, conditions), overrides, args.gain_cal,
                                                     args.offset_cal)
        get_block("opfree_feedback").resolve(values)
    except InputError as exc:
        raise InputError(f"at {conditions.label()} the calibration needs what the block cannot give: {exc}",
                         asked[0]) from None
    record = {"conditions": conditions.describe(), **record}
    solved = {**(record["gains"] or {}), **(record["offsets"] or {})}
    values = {**overrides, **{k: repr(v) for k, v in solved.items()}}  # as --set-feedback gives them
    _log(args, f"calibration at {conditions.label()}: " + ", ".join(f"{k} {v:.6g}" for k, v in solved.items())
         + (f" ({', '.join(record['gains_clamped'])} beyond the divider's reach: set to the least it makes up)"
            if record["gains_clamped"] else ""))
    return values, record


def _check_one_cal(args, hardware, overrides: dict) -> None:
    """``--one-cal`` sets k_one, the weight of opfree_feedback's replica "1": refused where there is none, and where
    --set-feedback gives k_one."""
    if not args.one_cal:
        return
    from circuits.registry import get_block

    _require_opfree_circuits(args, hardware, "sets the weight of opfree_feedback's replica \"1\"", "one_cal")
    if int(get_block("opfree_feedback").resolve(dict(overrides))["one_replica"]) != 1:
        raise InputError("sets the weight k_one of the replica \"1\": give --set-feedback one_replica=1 (with vone "
                         "the \"1\" is a fixed reference)", "one_cal")
    if "k_one" in overrides:
        raise InputError("solves k_one itself; --set-feedback gives k_one: give one or the other", "one_cal")


def _cmd_train_hardware(args, config, chips: dict, read_noise=None) -> int:
    from cosim.circuit_training.loop import check_saturation_cal, hardware_train_and_write, parse_hardware
    from cosim.training.reference import console_progress
    from cosim.devices.synapse import get_preset

    hardware = parse_hardware(args.hardware)
    preset = args.device_preset or ("paper" if "devices" not in hardware else "all_effects")
    get_preset(preset)  # unknown name: InputError before any work
    conditions = conditions_from_args(args)
    if not conditions.nominal and "circuits" not in hardware and args.no_table:
        raise InputError("the circuits are simulated (extracted) only with --hardware circuits or the hardware "
                         "table; --temp/--corner would change nothing here", "temp_C" if conditions.temp_C != 27
                         else "corner")
    if args.y_buffer and "circuits" not in hardware and args.no_table:
        raise InputError("the y buffer is part of the circuits: give --hardware circuits or the hardware table",
                         "y_buffer")
    # before --set-feedback's own refusal with --chips, so that the flag is named
    check_saturation_cal(hardware, chips.get("chips"), args.one_cal, args.label_cal)
    given = _feedback_overrides(args, hardware, chips)
    _check_one_cal(args, hardware, given)
    feedback_overrides, calibration = _calibration_at_conditions(args, hardware, chips, conditions, given)
    data = _dataset(args)
    _log(args, f"train --hardware {','.join(hardware)}: {data.n_train} training / {data.n_test} test images "
               f"from {data.source}; {config.epochs} epochs; {args.pulse} pulses; device preset {preset}")
    out = Path(args.out)
    summary, files = hardware_train_and_write(
        data, config, out, hardware, preset, pulse=args.pulse, neuron=args.neuron, w_max=args.w_max,
        table=not args.no_table, progress=console_progress(), log=lambda m: _log(args, m), conditions=conditions,
        y_buffer=args.y_buffer, command=getattr(args, "command_line", ""), read_noise=read_noise,
        feedback_overrides=feedback_overrides, calibration=calibration, one_cal=args.one_cal, label_cal=args.label_cal,
        inference_v_source_V=getattr(args, "inference_v_source", None), **chips)
    if args.json:
        print(to_json(summary))
    else:
        hw = summary["hardware"]
        if "read_noise" in hw:
            from cosim.circuit_training.read_noise import read_noise_lines

            print("\n".join(read_noise_lines(hw["read_noise"])))
        print(f"{hw['row']}: train accuracy {100 * summary['train_accuracy'][-1]:.2f} %, test accuracy "
              f"{100 * summary['test_accuracy'][-1]:.2f} % after {config.epochs} epochs (ideal "
              f"{100 * hw['ideal_train_accuracy'][-1]:.2f} / {100 * hw['ideal_test_accuracy'][-1]:.2f} %)")
        print(f"write energy {args.pulse}: total {summary['energy_total_J'][args.pulse]:.4g} J")
        print("\n".join(hw["energy_breakdown"]["lines"]))
        if "table" in hw:
            print((out / "hardware_table.md").read_text())
        if "chips" in hw:
            from cosim.circuit_training.chips import distribution_lines

            print("\n".join(distribution_lines(hw["chips"])))
        print(f"wrote {', '.join(files)} in {out}")
    return _verdict(args, summary)


# -------------------------------------------------------------------- streams

def _cmd_streams(args) -> int:
    from cosim.training.mnist import locate_if_any
    from cosim.training.reference import TrainConfig, console_progress
    from cosim.output.files import atomic_write_text
    from cosim.training.streams import check_node, compute, golden_stream_for, parse_iterations, stream_json

    check_node(args.node)
    start, stop = parse_iterations(args.iterations)
    config = _config(args)
    paper_setup = (config == TrainConfig() and args.per_digit in (None, 500) and args.n_train is None
                   and args.n_test is None and args.pixel_scale == 255.0)
    if paper_setup and locate_if_any(args.mnist) is None:  # no MNIST anywhere: the golden stream, if it covers
        stream, source = golden_stream_for(args.node, args.epoch, start, stop, tuple(args.input))
    else:
        data = _dataset(args)
        _log(args, f"streams: training {config.epochs} epochs on {data.n_train} images for w_max")
        stream = compute(data, config, node=args.node, epoch=args.epoch, start=start, stop=stop,
                         inputs=tuple(args.input), progress=console_progress())
        source = f"reference training on {data.source}"
    _log(args, f"streams: {source}")
    out = Path(args.out)
    text = stream_json(stream)
    atomic_write_text(out / "streams.json", text)
    if args.json:
        print(text, end="")
    else:
        print(f"node {args.node} (digit {args.node - 1}), epoch {args.epoch}, iterations "
              f"{start}:{stop}; w_max {stream['w_max']:.6g}; wrote {out / 'streams.json'}")
    return 0


# ---------------------------------------------------------------- fetch-mnist

def _cmd_fetch(args) -> int:
    from cosim.paths import cache_dir
    from cosim.training.mnist import fetch_mnist

    dest = Path(args.dest).resolve() if args.dest else cache_dir() / "mnist"
    status = fetch_mnist(dest, mirrors=args.mirror or None, force=args.force, timeout_s=args.timeout)
    if args.json:
        print(to_json({"directory": str(dest), "files": status}))
    else:
        for name, state in status.items():
            print(f"{name}: {state}")
        print(f"MNIST in {dest}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help="train the software SGD reference and map it to the hardware (eqs 1-15)",
        description=(
            "Per-sample SGD of the paper's 784-10 network (eqs 2, 10-12; the update adds "
            "dw = (eta lambda/2)(Y-y)(1-y^2) x), fully deterministic, with train/test "
            "accuracy after every epoch, w_max (largest |w| at any iteration), the device "
            "scale factors and the write energy of eq. 15 for 0.5 ns and 5 ns pulses. "
            "Writes train.json (accuracies as fractions 0..1, conductances in S, energies in "
            "J), epochs.csv (accuracy and write energy per epoch), fig6_accuracy.png, fig8_energy.png, "
            "paper_comparison.png/.md and "
            "energy_per_synapse_J.npz (10 x 785 arrays, column 0 = bias) under --out."),
    )
    _add_training_options(p)
    h = p.add_argument_group("circuit-in-the-loop (docs/hardware_loop.md)")
    h.add_argument("--hardware", default=None, metavar="PARTS",
                   help="train with the extracted circuit behaviour and/or the synapse device model: "
                        "'circuits', 'devices' or 'circuits,devices'; writes the same outputs for that run, "
                        "the ideal reference in OUT/ideal and hardware_table.md/.json/.png with every row")
    h.add_argument("--device-preset", default=None, metavar="NAME",
                   help="synapse preset of models/dw_synapse_presets.toml (default all_effects with "
                        "'devices', else paper)")
    h.add_argument("--pulse", choices=tuple(PULSE_WIDTHS_S), default="0.5ns",
                   help="write pulse width: sets di/dC and the feedback's write-current scale (default 0.5ns)")
    add_conditions_options(h)
    h.add_argument("--neuron", choices=("voltage", "current", "current_opfree"), default=None,
                   help="neuron circuit (default: the paper's pairing, voltage for 0.5ns, current for 5ns); "
                        "current_opfree: the current neuron with the op-amp-free feedback (issue 19; its chips "
                        "have nominal trims only)")
    h.add_argument("--w-max", type=float, default=None, metavar="W",
                   help="w_max of the eq. 3 device scale (default: the ideal run's largest |w|)")
    h.add_argument("--chips", type=int, default=None, metavar="N",
                   help="also train N simulated chips (1 .. 200), each output node's neuron and feedback with "
                        "its own Pelgrom mismatch draw seeded by --seed; writes chips.csv and reports the "
                        "accuracy distribution (needs --hardware circuits)")
    h.add_argument("--mismatch-scale", type=float, default=None, metavar="K",
                   help="with --chips: every Pelgrom sigma times K, 0 .. 3 (default 1: the sweep's coefficients, "
                        "docs/sweeps.md; 0: every chip is the nominal circuit)")
    h.add_argument("--mismatch-parts", default=None, metavar="PARTS",
                   help="with --chips: which circuits of each output node get their draw, 'neuron', 'feedback' "
                        "or 'neuron,feedback' (default); the others stay nominal")
    h.add_argument("--trims", default=None, metavar="MODE",
                   help="with --chips: the offset trims, 'nominal' (default: the block defaults, solved once on the "
                        "nominal circuit at 27 C), 'none', 'ideal' (per instance, solved exactly on each chip by its "
                        "power-up calibration) or 'dac' (per-instance trim DACs set by a SAR routine simulated in "
                        "ngspice; docs/hardware_loop.md)")
    h.add_argument("--cal-temp", type=float, default=None, metavar="C",
                   help="with --trims ideal|dac: the temperature the chips are calibrated at, -40 .. 125 C (default: "
                        "the operating --temp)")
    h.add_argument("--x-trim-bits", type=int, default=None, metavar="B",
                   help="with --trims dac: bits of each input stage's trim DAC (default 12)")
    h.add_argument("--workers", type=int, default=None, metavar="N",
                   help="with --chips: threads, 1 .. 64 (default: cores, at most the number of chips): each "
                        "simulates chips with its own ngspice, then trains a batch of them side by side in one pass "
                        "over the samples; the results do not depend on it")
    h.add_argument("--y-buffer", action="store_true",
                   help="extract the circuits with a unity-gain follower after each neuron output (the buffer "
                        "a 784-input node needs to drive its 196 feedback copies; docs/closed_loop.md)")
    h.add_argument("--no-table", action="store_true",
                   help="only the requested run, not the other rows of the table")
    h.add_argument("--set-feedback", action="append", default=[], metavar="NAME=VALUE",
                   help="with --hardware circuits: override a parameter of the feedback the circuits are extracted "
                        "with (opfree_feedback's with --neuron current_opfree, e.g. input_stage=1 for steering input "
                        "cells, with standby_gate=1 gated; sgd_feedback's otherwise); not with --chips")
    h.add_argument("--offset-cal", action="store_true",
                   help="with --hardware circuits --neuron current_opfree: solve the feedback's shared offset trims "
                        "(i_trim_bias with i_trim_steer and v_trim_steer, or i_trim_x) on the nominal circuit at "
                        "--temp/--corner before the extraction, as a chip's power-up offset calibration where it "
                        "operates (default: the trims as given, solved at 27 C, TT); not with --chips")
    h.add_argument("--gain-cal", action="store_true",
                   help="with --hardware circuits --neuron current_opfree: measure the feedback's write-stage gains "
                        "(k_write_bias with k_steer, or k_write_x) at --temp/--corner before the extraction, so that "
                        "its dividers and the steering DACs' full scale restore the write scale there (a gain beyond "
                        "a divider's reach is set to the least it makes up, and said); before --offset-cal's trims; "
                        "not with --chips")
    h.add_argument("--one-cal", action="store_true",
                   help="with --hardware circuits --neuron current_opfree --set-feedback one_replica=1: set the "
                        "replica \"1\" of 1 - y^2 (k_one) where the write of a wrongly saturated neuron (y near +1, "
                        "Y = -1) vanishes, on the extracted circuits at --temp/--corner (cold and at the fast NMOS "
                        "corners 1 - y^2 turns negative before y saturates, and the write pushes a wrong output "
                        "further out); --gain-cal/--offset-cal are solved again with it; not with --chips")
    h.add_argument("--label-cal", action="store_true",
                   help="with --hardware circuits: set the label driver's two levels (Y = -1, +1) where the write of "
                        "a saturated neuron vanishes, on the extracted circuits at --temp/--corner (the neuron does "
                        "not saturate at exactly y = -+1, and with the labels there the feedback keeps writing "
                        "correctly saturated outputs further out); after --gain-cal/--offset-cal; studied on the "
                        "op-amp-free path (docs/results/label_calibration), not on sgd_feedback's (docs/hardware_loop.md);"
                        " not with --chips")
    n = p.add_argument_group("read noise in training (issue 19; docs/hardware_loop.md)")
    n.add_argument("--read-noise", action="store_true",
                   help="with --hardware: every z the circuits see carries the column's read noise, its rms per "
                        "sample sqrt(S/(2T)) over the read current per unit z, S the co-simulation's noise density "
                        "(4kT G_col and the front end's input noise across G_col); also reports the test accuracy "
                        "when each test image is read once through that noise")
    n.add_argument("--v-source", default=None, metavar="VOLTS",
                   help="with --read-noise: read voltage per unit x, 0.0001 .. 0.5 V (default 0.3)")
    n.add_argument("--t-sample", default=None, metavar="SECONDS",
                   help="with --read-noise: time per sample, 0.1 ns .. 1 us (default 1n)")
    n.add_argument("--front-end", default=None, metavar="NAME",
                   help="with --read-noise: virtual_ground (default; the vg_front_end block's measured input noise) "
                        "or ideal_virtual_ground (the column's thermal noise only: a bound) for the current "
                        "neurons; recalibrated for the voltage neuron")
    add_front_end_noise_option(n, "--read-noise and --front-end ideal_virtual_ground")
    n.add_argument("--inference-v-source", default=None, metavar="VOLTS",
                   help="with --read-noise: also classify the test images through the same read at this V_source, "
                        "0.0001 .. 0.5 V (the mean of several draws, train.json says how many; the learning read stays --v-source): learn through a "
                        "cheap read, classify through a quiet one (docs/results/learning_read); not with --chips")
    n.add_argument("--row-gating", action="store_true",
                   help="with --read-noise: each sample's undriven rows (x = 0) are off the column, so G_col, and "
                        "the noise, are those of the rows it drives (cosim --row-gating; docs/results/read_floor)")
    r = p.add_argument_group("targets (each prints PASS or FAIL; a miss exits 1)")
    r.add_argument("--require-train-accuracy", type=float, default=None, metavar="PCT",
                   help="the final train accuracy must reach PCT %% (0 < PCT <= 100)")
    r.add_argument("--require-test-accuracy", type=float, default=None, metavar="PCT",
                   help="the final test accuracy must reach PCT %% (0 < PCT <= 100)")
    p.add_argument("--out", default="dwcosim-out/train", metavar="DIR",
                   help="output directory (default dwcosim-out/train)")
    p.add_argument("--json", action="store_true",
                   help="print train.json on stdout (progress stays on stderr)")
    p.set_defaults(func=_cmd_train)

    p = subparsers.add_parser(
        "chip-table", help="simulated chips' accuracy against mismatch, temperature and trims (the designer's table)",
        description=(
            "Trains the ideal reference, then --chips simulated chips (train --hardware circuits --chips) for "
            "every Pelgrom scale in --scales x every trim mode in --trims at 27 C, and at --temp-scale for "
            "every temperature in --temps with per-instance trims calibrated at 27 C and at the operating "
            "temperature. Writes designer_table.json, .csv and .md (with the calibration's transistors and "
            "static power) in --out. docs/hardware_loop.md."),
    )
    _add_training_options(p, epochs_default=5)
    p.add_argument("--chips", type=int, default=2, metavar="N", help="chips per row, 1 .. 200 (default 2)")
    p.add_argument("--scales", default=",".join(f"{v:g}" for v in (0.0, 0.1, 0.3, 1.0, 3.0)), metavar="K,K,...",
                   help="Pelgrom scales of the mismatch sweep, each 0 .. 3 (default 0,0.1,0.3,1,3)")
    p.add_argument("--temps", default="-40,27,85,125", metavar="C,C,...",
                   help="temperatures of the temperature sweep, each -40 .. 125 C (default -40,27,85,125)")
    p.add_argument("--temp-scale", type=float, default=None, metavar="K",
                   help="Pelgrom scale of the temperature sweep, 0 .. 3 (default 0.1)")
    p.add_argument("--trims", default="nominal,none,ideal,dac", metavar="MODES",
                   help="trim modes, a comma-separated subset of nominal, none, ideal, dac (default all)")
    p.add_argument("--pulse", choices=tuple(PULSE_WIDTHS_S), default="0.5ns",
                   help="write pulse width (default 0.5ns; the neuron follows it: voltage at 0.5 ns, current at 5 ns)")
    p.add_argument("--w-max", type=float, default=None, metavar="W",
                   help="device scale (default: the ideal run's w_max)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="threads (default: cores, at most --chips): each simulates chips with its own ngspice, "
                        "then trains a batch of them side by side")
    p.add_argument("--out", default="dwcosim-out/chip-table", metavar="DIR",
                   help="output directory (default dwcosim-out/chip-table)")
    p.set_defaults(func=_cmd_chip_table)

    p = subparsers.add_parser(
        "read-noise-table", help="accuracy against read voltage x time per sample, with the read noise they imply",
        description=(
            "Trains the ideal reference, then train --hardware circuits --read-noise for every front end in "
            "--front-ends x time per sample in --t-samples x read voltage in --v-sources (and once without "
            "noise), on the same extracted circuits. Each cell: the test accuracy when every test image is read "
            "once through the noise, and the stored weights' (read noiselessly). Writes read_noise_table.json, "
            ".csv, .md and .png in --out. docs/hardware_loop.md."),
    )
    _add_training_options(p)
    p.add_argument("--neuron", choices=("voltage", "current", "current_opfree"), default="current_opfree",
                   help="the learning path's neuron (default current_opfree: the current neuron and the op-amp-free "
                        "feedback)")
    p.add_argument("--pulse", choices=tuple(PULSE_WIDTHS_S), default="0.5ns",
                   help="write pulse width (default 0.5ns)")
    p.add_argument("--v-sources", default="0.1,0.3,0.5", metavar="V,V,...",
                   help="read voltages per unit x, each 0.0001 .. 0.5 V and within the front end's range "
                        "(default 0.1,0.3,0.5)")
    p.add_argument("--t-samples", default="0.5n,1n,5n,25n,200n", metavar="T,T,...",
                   help="times per sample, each 0.1 ns .. 1 us (default 0.5n,1n,5n,25n,200n)")
    p.add_argument("--front-ends", default=None, metavar="NAMES",
                   help="front ends (default: every one modelled for the neuron: virtual_ground,ideal_virtual_ground "
                        "for the current neurons, recalibrated for the voltage neuron)")
    p.add_argument("--w-max", type=float, default=None, metavar="W",
                   help="device scale (default: the ideal run's w_max)")
    p.add_argument("--row-gating", action="store_true",
                   help="every cell with each sample's undriven rows off the column (train --row-gating)")
    p.add_argument("--set-feedback", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of the extracted feedback (as train --hardware circuits --set-feedback); "
                        "repeatable")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="threads, 1 .. 64 (default: cores); the results do not depend on it")
    p.add_argument("--out", default="dwcosim-out/read-noise-table", metavar="DIR",
                   help="output directory (default dwcosim-out/read-noise-table)")
    p.set_defaults(func=_cmd_read_noise_table, field_flags={"v_source": "--v-sources", "t_sample": "--t-samples",
                                                            "front_end": "--front-ends",
                                                            "set_feedback": "--set-feedback"})

    p = subparsers.add_parser(
        "streams", help="analytic I_read, V_read, y, Y, dw and write currents of one node",
        description=(
            "Trains the reference (for w_max) and writes streams.json: for output --node, "
            "epoch --epoch and iterations A:B, one sample per write pulse: I_read_A (A, eq. 7), "
            "V_read_V (V, eq. 8), y, Y, dw_bias (weight units), i_write_bias_A (A, eq. 14, "
            "keyed by pulse width), time_s and t_pulse_s (s, keyed \"0.5ns\"/\"5ns\")."),
    )
    p.add_argument("--node", type=int, default=1, metavar="N",
                   help="output node 1..10 as in the paper (node 1 = digit 0; default 1)")
    p.add_argument("--epoch", type=int, default=1, metavar="E",
                   help="epoch, from 1 (default 1); must be <= --epochs")
    p.add_argument("--iterations", default="0:50", metavar="A:B",
                   help="half-open range of iterations within the epoch, from 0 (default 0:50)")
    p.add_argument("--input", type=int, action="append", default=[],
                   metavar="M", help="also give x, dw and i_write of input synapse M (1..784, "
                                     "pixel M-1 in row-major order); repeatable")
    _add_training_options(p)
    p.add_argument("--out", default="dwcosim-out/streams", metavar="DIR",
                   help="output directory for streams.json (default dwcosim-out/streams)")
    p.add_argument("--json", action="store_true", help="print streams.json on stdout")
    p.set_defaults(func=_cmd_streams, field_flags={"inputs": "--input"})

    p = subparsers.add_parser(
        "fetch-mnist", help="download the standard MNIST files into the per-user cache",
        description=(
            "Downloads train/t10k images and labels (gzip) from the usual public mirrors "
            "(or --mirror / $DWCOSIM_MNIST_MIRROR), checks the SHA-256 of the uncompressed "
            "data and writes the uncompressed IDX files atomically. Exit code 1 if a file "
            "cannot be fetched or its checksum is wrong."),
    )
    p.add_argument("--dest", default=None, metavar="DIR",
                   help="target directory (default: the per-user cache, $DWCOSIM_CACHE/mnist or "
                        "$XDG_CACHE_HOME/dwcosim/mnist)")
    p.add_argument("--mirror", action="append", default=[], metavar="URL",
                   help="base URL serving <name>.gz, tried in order; repeatable")
    p.add_argument("--force", action="store_true", help="download even if a file is present")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S",
                   help="network timeout per request in seconds (default 60)")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=_cmd_fetch, field_flags={"mirrors": "--mirror"})
