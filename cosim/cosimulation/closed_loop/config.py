"""Closed-loop configuration, its inputs (MNIST downsampled or built-in images) and the
block values of its neurons and feedback circuits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from circuits.device import PULSE_WIDTHS_S, W_MAX_GOLDEN, pulse_key
from circuits.errors import InputError
from circuits.params import parse_number
from circuits.validate import check_choice, check_int, check_real
from cosim.presets import CLOSED_LOOP_NEURON, CLOSED_LOOP_NEURONS, FEEDBACKS

#: Allowed sides of the downsampled image (must divide 28).
SIDES = (1, 2, 4, 7, 14, 28)
#: Synapse models of the closed loop: the dw_synapse block, or the behavioural cl_synapse.
SYNAPSES = ("dw_synapse", "behavioural")
#: Input stages per sgd_feedback instance (its n_inputs limit, and the extraction's): an output
#: with K inputs gets ceil(K/4) instances sharing its y and Y.
FEEDBACK_STAGES = 4
#: Track-and-hold: volts per ampere of the held row current (1 V per uA), and its time constant.
R_TRACK_OHM = 1e6
TAU_TRACK_S = 20e-12
#: Write switches (ngspice ``sw``): on/off resistance; the control clocks swing 0..1 V.
R_SWITCH_ON_OHM = 1.0
R_SWITCH_OFF_OHM = 1e12
#: How the network is split into netlists: one per output column (the columns do not interact:
#: ideal input drivers, no line resistance), or all outputs in one netlist.
SHARDS = ("column", "none")
#: ngspice ``.options`` the closed loop accepts (docs/closed_loop.md measures them at 7 x 7):
#: name -> (low, high) for numbers, or the allowed words. KLU is not among them: Debian's
#: ngspice 39 is built without it (the option would be accepted and ignored).
SPICE_OPTIONS: dict[str, tuple] = {
    "reltol": (1e-6, 0.1), "abstol": (1e-18, 1e-6), "vntol": (1e-9, 1e-3), "chgtol": (1e-20, 1e-10),
    "trtol": (1.0, 20.0), "gmin": (1e-18, 1e-6), "maxord": (1, 6), "itl4": (10, 1000),
    "method": ("trap", "gear"),
}


def check_spice_options(options) -> tuple[tuple[str, object], ...]:
    """``(name, value)`` pairs (or a mapping) of :data:`SPICE_OPTIONS`, each checked; sorted.
    A value given as text (the CLI's ``NAME=VALUE``) is read as the option's type: an integer,
    a number with SPICE suffixes, or a word."""
    items = options.items() if isinstance(options, dict) else options
    checked = {}
    for item in items:
        if not (isinstance(item, (tuple, list)) and len(item) == 2):
            raise InputError(f"expected NAME=VALUE pairs, got {item!r}", "spice_options")
        name, value = item
        name = str(name).lower()
        if name == "klu":
            raise InputError("this ngspice (Debian's 39 build) has no KLU solver; its sparse 1.3 LU is the one used",
                             "spice_options")
        if name not in SPICE_OPTIONS:
            raise InputError(f"{name!r}: allowed options are {', '.join(SPICE_OPTIONS)}", "spice_options")
        allowed = SPICE_OPTIONS[name]
        if isinstance(value, str) and not isinstance(allowed[0], str):
            value = _option_number(name, value.strip(), integer=isinstance(allowed[0], int))
        try:
            if isinstance(allowed[0], str):
                checked[name] = check_choice(name, value, allowed)
            elif isinstance(allowed[0], int):
                checked[name] = check_int(name, value, *allowed)
            else:
                checked[name] = check_real(name, value, *allowed)
        except InputError as exc:  # shown under the options' own name (the CLI's --spice-option)
            raise InputError(str(exc), "spice_options") from None
    return tuple(sorted(checked.items()))


def _option_number(name: str, text: str, integer: bool):
    if integer:
        try:
            return int(text)
        except ValueError:
            raise InputError(f"{name + '=' + text!r}: {name} must be an integer", "spice_options") from None
    try:
        return parse_number(text, name)
    except InputError as exc:  # shown under the options' own name (the CLI's --spice-option)
        raise InputError(exc.detail, "spice_options") from None


@dataclass(frozen=True)
class ClosedLoopConfig:
    """One closed-loop run: network size, samples, timing, scales, initial weights."""

    inputs_side: int = 2
    outputs: int = 2
    samples: int = 20
    pulse: str = "5ns"
    t_read_s: float = 10e-9
    t_edge_s: float = 0.1e-9
    w_max: float | None = None  # eq. 3 scale; None: the paper setup's (golden stream) w_max
    init_scale: float = 1.0  # initial weights uniform in +-init_scale (weight units)
    seed: int = 0
    opamp_macro: bool = False  # feedback op-amps: transistor level (False) or opamp_macro
    start: int = 0  # first sample of the selection
    synapse: str = "dw_synapse"  # dw_synapse (part A's block) or behavioural (cl_synapse, this module)
    y_buffer: bool = False  # a unity-gain follower per neuron output drives the feedback copies
    shard: str = "column"  # SHARDS: one netlist per output column, or one for all outputs
    chunk_samples: int = 1  # samples per ngspice transient (a checkpoint after each); 0: all in one
    spice_options: tuple = ()  # (name, value) pairs of SPICE_OPTIONS for the .options card
    max_step_s: float | None = None  # transient step limit; None: min(2 t_edge, T / 40)
    power_up_s: float = 10e-9  # > 0: each transient starts unpowered (uic) and settles this long first; 0: from the OP
    neuron: str = CLOSED_LOOP_NEURON  # CLOSED_LOOP_NEURONS: the neuron kind, and with it the feedback block
    # ((name, value), ...) opfree_feedback's parameters (the current_opfree kind only; e.g. input_stage 1 for steering
    # input cells): the SPICE run's feedback and its twin's extraction are both that circuit
    feedback_overrides: tuple = ()

    def __post_init__(self) -> None:
        if self.inputs_side not in SIDES:
            raise InputError(f"must divide 28 (one of {SIDES}), got {self.inputs_side!r}", "inputs_side")
        check_int("outputs", self.outputs, 1, 10)
        check_int("samples", self.samples, 1, 100000)
        object.__setattr__(self, "pulse", pulse_key(self.pulse))
        check_real("t_read_s", self.t_read_s, 1e-9, 1e-6, unit="s")
        check_real("t_edge_s", self.t_edge_s, 1e-12, 0.2 * min(self.t_read_s, self.t_write_s), unit="s")
        if self.w_max is not None:
            check_real("w_max", self.w_max, 0.0, 100.0, lo_open=True, hi_open=True)
        check_real("init_scale", self.init_scale, 0.0, self.w_max_value, hi_open=True)
        check_choice("synapse", self.synapse, SYNAPSES)
        check_int("seed", self.seed, 0)
        check_int("start", self.start, 0)
        if not isinstance(self.y_buffer, bool):
            raise InputError(f"must be True or False, got {self.y_buffer!r}", "y_buffer")
        check_choice("shard", self.shard, SHARDS)
        check_int("chunk_samples", self.chunk_samples, 0, 100000)
        object.__setattr__(self, "spice_options", check_spice_options(self.spice_options))
        if self.max_step_s is not None:
            check_real("max_step_s", self.max_step_s, 1e-13, self.t_sample_s / 4, unit="s")
        if self.power_up_s != 0.0:
            check_real("power_up_s", self.power_up_s, 1e-9, 1e-6, unit="s")
        check_choice("neuron", self.neuron, CLOSED_LOOP_NEURONS)
        if self.opamp_macro and FEEDBACKS[self.neuron] != "sgd_feedback":
            raise InputError(f"replaces sgd_feedback's op-amps; the {self.neuron} kind's {FEEDBACKS[self.neuron]} "
                             "has none", "opamp_macro")
        object.__setattr__(self, "feedback_overrides", check_feedback_overrides(self.feedback_overrides, self.neuron))
        if self.feedback_overrides:  # the extraction's own checks: unknown names, testbench settings, ranges
            extraction_spec(self).block_values()

    @property
    def feedback_block(self) -> str:
        """The feedback block of every output node: the neuron kind's (cosim.presets.FEEDBACKS)."""
        return FEEDBACKS[self.neuron]

    @property
    def n_inputs(self) -> int:
        return self.inputs_side ** 2

    @property
    def t_write_s(self) -> float:
        return PULSE_WIDTHS_S[self.pulse]

    @property
    def t_sample_s(self) -> float:
        return self.t_read_s + self.t_write_s

    @property
    def w_max_value(self) -> float:
        if self.w_max is not None:
            return float(self.w_max)
        return W_MAX_GOLDEN

    @property
    def feedback_copies(self) -> int:
        """Feedback instances per output: ceil(K / FEEDBACK_STAGES), all driven by its neuron's y."""
        return -(-self.n_inputs // FEEDBACK_STAGES)

    @property
    def n_synapses(self) -> int:
        return self.outputs * (self.n_inputs + 1)

    @property
    def max_step_value_s(self) -> float:
        """The transient's step limit: ``max_step_s``, or min(2 t_edge, T / 40)."""
        if self.max_step_s is not None:
            return float(self.max_step_s)
        return min(2 * self.t_edge_s, self.t_sample_s / 40)

    def shard_outputs(self) -> list[tuple[int, ...]]:
        """The outputs of each netlist: one column each, or all in one."""
        if self.shard == "column":
            return [(o,) for o in range(self.outputs)]
        return [tuple(range(self.outputs))]

    def windows(self, first: int = 0) -> list[tuple[int, int]]:
        """The sample windows [a, b) of the transients from sample ``first`` on."""
        step = self.chunk_samples or self.samples
        return [(a, min(a + step, self.samples)) for a in range(first, self.samples, step)]


# ------------------------------------------------------------------------------ inputs

def downsample(x: np.ndarray, side: int) -> np.ndarray:
    """(n, 784) images -> (n, side^2): the mean of each (28/side) x (28/side) block, row major."""
    x = np.asarray(x, dtype=float)
    if side not in SIDES:
        raise InputError(f"must divide 28 (one of {SIDES}), got {side}", "side")
    f = 28 // side
    return x.reshape(-1, side, f, side, f).mean(axis=(2, 4)).reshape(-1, side * side)


def builtin_images(n: int, classes: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A small deterministic stand-in for MNIST when none is available: 28 x 28 images in
    [0, 1], class c lights a horizontal bar (rows 2c+2..2c+5) and a vertical bar
    (columns 2c+4..2c+7), plus sparse noise. Labels: consecutive blocks of ``classes``
    samples, each a seeded permutation of 0..classes-1. Sample k depends only on (seed, k):
    the first n samples are the same whatever n is."""
    blocks = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    labels = np.concatenate([blocks.permutation(classes) for _ in range(-(-n // classes))])[:n]
    img = np.zeros((n, 28, 28))
    for k, c in enumerate(labels):
        rng = np.random.default_rng(np.random.SeedSequence([seed, 2, k]))
        img[k, 2 * c + 2: 2 * c + 6, 3:25] = rng.uniform(0.6, 1.0, (4, 22))
        img[k, 3:25, 2 * c + 4: 2 * c + 8] = np.maximum(img[k, 3:25, 2 * c + 4: 2 * c + 8],
                                                        rng.uniform(0.6, 1.0, (22, 4)))
        noise = rng.random((28, 28)) < 0.05
        img[k][noise] = rng.uniform(0.0, 1.0, int(noise.sum()))
    return img.reshape(n, 784), labels.astype(np.int64)


@dataclass
class Inputs:
    x: np.ndarray  # (samples, n_inputs) in [0, 1]
    labels: np.ndarray  # (samples,)
    source: str

    @property
    def x_aug(self) -> np.ndarray:
        """(samples, n_inputs + 1): column 0 is the bias input x_0 = 1."""
        return np.column_stack([np.ones(len(self.x)), self.x])

    def targets(self, outputs: int) -> np.ndarray:
        """Y (samples, outputs): +1 for the sample's class, -1 for the others."""
        return np.where(self.labels[:, None] == np.arange(outputs)[None, :], 1.0, -1.0)


def load_inputs(config: ClosedLoopConfig, mnist=None, builtin: bool = False) -> Inputs:
    """The training samples: MNIST (``mnist``, $MNIST_DIR or the cache) downsampled, restricted
    to the classes 0..outputs-1 (one output per class, so every sample has one Y = +1), in
    the file's order from ``config.start``; without MNIST (or with ``builtin``) the built-in
    bar patterns, and the source says so."""
    from cosim.training import mnist as mnist_mod

    files = None
    if not builtin:
        files = mnist_mod.locate_if_any(mnist)
    need = config.start + config.samples
    if files is None:
        x, labels = builtin_images(need, config.outputs, seed=config.seed)
        source = ("built-in bar patterns (no MNIST found: give an MNIST directory, set MNIST_DIR or run "
                  "`dwcosim fetch-mnist`)" if not builtin else "built-in bar patterns (asked for)")
    else:
        images, labels = mnist_mod.load_pair(files.train_images, files.train_labels)
        keep = np.nonzero(labels < config.outputs)[0][:need]
        if keep.size < need:
            raise InputError(f"MNIST has only {keep.size} training samples of classes 0..{config.outputs - 1}")
        x = mnist_mod.scale_pixels(images[keep], 255.0)
        labels = labels[keep].astype(np.int64)
        source = (f"MNIST {files.train_images.name} in {files.directory}: the first {need} samples of "
                  f"classes 0..{config.outputs - 1}")
    x = downsample(x, config.inputs_side)[config.start:need]
    return Inputs(x=x, labels=np.asarray(labels)[config.start:need], source=source)


def initial_weights(config: ClosedLoopConfig) -> np.ndarray:
    """(outputs, n_inputs + 1) uniform in +-init_scale (column 0: bias), seeded."""
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 71]))
    return rng.uniform(-config.init_scale, config.init_scale, (config.outputs, config.n_inputs + 1))


# ------------------------------------------------------------------------------ blocks

def check_feedback_overrides(overrides, neuron: str) -> tuple:
    """``feedback_overrides`` as sorted (name, float) pairs: only with the current_opfree kind (the paper's feedback
    has its op-amp switch, opamp_macro), and not n_inputs (the extraction's 4 stages per copy). The rest (unknown
    names, testbench settings, ranges) is the extraction's own check, which the config runs on them."""
    from circuits.params import parse_number

    pairs = tuple(sorted((str(k), parse_number(v, str(k)) if isinstance(v, str) else float(v))
                         for k, v in dict(overrides).items()))
    if not pairs:
        return ()
    if FEEDBACKS[neuron] != "opfree_feedback":
        raise InputError(f"sets opfree_feedback's parameters: give neuron current_opfree (the {neuron} kind's "
                         f"{FEEDBACKS[neuron]} takes opamp_macro)", "feedback_overrides")
    if "n_inputs" in dict(pairs):
        raise InputError("the loop sets n_inputs: each feedback copy has the extraction's 4 input stages",
                         "feedback_overrides")
    return pairs


def extraction_spec(config: ClosedLoopConfig):
    """The behavioural extraction (cosim.cosimulation.behavioural) of exactly the SPICE run's neuron + feedback."""
    from cosim.cosimulation.behavioural import ExtractionSpec

    fo = (("opamp_macro", 1.0),) if config.opamp_macro else config.feedback_overrides
    return ExtractionSpec(w_max=config.w_max_value, neuron=config.neuron, pulse=config.pulse, feedback_overrides=fo,
                          y_buffer=config.y_buffer)


def block_values(config: ClosedLoopConfig) -> tuple[dict, dict]:
    """Neuron and feedback parameters: exactly those of the extraction (4 input stages per
    feedback instance, every stage loading its dw as in the extraction)."""
    nv, fv = extraction_spec(config).block_values()
    if int(fv["n_inputs"]) != FEEDBACK_STAGES:
        raise RuntimeError(f"the extraction's feedback has {fv['n_inputs']} input stages, expected {FEEDBACK_STAGES}")
    return nv, fv
