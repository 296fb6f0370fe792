"""Circuit-in-the-loop training: the paper's SGD with the extracted circuit behaviour and
the weights stored in synapse devices.

Per sample (784 x 10 network, same order and hyper-parameters as :mod:`cosim.training.reference`):

1. read: z_n = sum_m w_read_nm x_m + w_read_n0, w_read from the devices' read
   conductances (eq. 7 divided by V_source scale; read noise C (1 + s_n xi) if enabled);
2. circuits (``circuits=True``): the extracted neuron + feedback tables
   (:mod:`cosim.cosimulation.behavioural`) give the write the circuit produces, in weight units
   dw = i_write / i_write_per_dw:  bias  T_b(z, Y),  input m  c0 + c1 x_m + c2 x_m^2
   with c_p(z, Y). A zero input still receives c0 (the feedback's offset at x = 0),
   so every synapse is written every sample (c0 = 0 for gated steering cells, which write nothing
   there: cosim.cosimulation.behavioural.fit_quadratic). Without circuits the write is the
   analytic dw_n0 x_m and only the non-zero inputs are written (a zero write changes
   no device state);
3. devices: each write goes through the law of :mod:`cosim.devices.synapse` (asymmetry, edge
   nonlinearity, cycle noise, hard bounds at C_min/C_max, notches; per-device di/dC
   and range spread), implemented here in weight units w = (C - C_parallel)/scale(w_max)
   inside the numba kernel. The per-device draws (di/dC, range) are taken from a
   :class:`cosim.devices.synapse.SynapseArray` built with the same seed, so they are identical;
   the per-pulse draws (cycle, read noise) use numba's generator seeded from ``seed``
   and agree with the numpy model statistically (tests/test_hardware_loop.py).

With every non-ideality off (ideal circuits, ``paper`` device, the bounds at the ideal
run's w_max) the kernel does the reference's arithmetic in the same order, and the
bounds are never reached (|w| <= w_max by definition of w_max): the trajectory is
the reference's bit for bit.

Energy: E = i_write^2 R_write t_pulse with the circuit's current (what flows), i.e.
(i_write_per_dw)^2 R_write t_pulse sum dw^2 over every written synapse.
Accuracy is evaluated after every epoch from the stored (noise-free) device state,
argmax of z, like the reference.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from circuits.conditions import NOMINAL
from circuits.device import PAPER, PULSE_WIDTHS_S, DeviceConstants, pulse_key
from circuits.errors import InputError
from cosim.circuit_training.kernels import device_write_many, hw_epoch, hw_epoch_lazy, seed_kernel_rng
from cosim.circuit_training.tables import accuracy_png, table_markdown, table_png, table_row
from cosim.presets import NEURON_FOR_PULSE
from cosim.training.reference import N_OUT, SparseInputs, TrainConfig, accuracy, predict_groups, read_x2_per_input

#: The device non-idealities that can be switched on one at a time (fields of SynapseDeviceConfig).
NONIDEALITIES = ("n_states", "edge_nonlinearity", "asymmetry", "cycle_noise_rel", "d2d_didc_rel",
                 "d2d_range_rel", "read_noise_rel")


# ------------------------------------------------------------------------------ devices

def devices_ideal(config) -> bool:
    """Whether a SynapseDeviceConfig's devices are ideal but for their hard bounds."""
    return bool((config.n_states or 0) == 0 and config.asymmetry == 0 and config.edge_nonlinearity == 0
                and config.cycle_noise_rel == 0 and config.d2d_didc_rel == 0)


@dataclass(frozen=True)
class DeviceArrays:
    """Per-device parameters in weight units, kernel layout (785, 10) = transposed (10, 785)."""

    lo: np.ndarray
    hi: np.ndarray
    level: np.ndarray
    gain: np.ndarray  # di/dC / (di/dC)_k: the weight step per nominal dw
    n_states: int  # 0 = continuous
    asymmetry: float
    edge_nonlinearity: float
    cycle_noise_rel: float
    read_noise_rel: float
    c_parallel_w: float  # C_parallel / scale: read noise in weight units is (this + w) s_n xi
    ideal: bool  # only the hard bounds act

    @classmethod
    def build(cls, config, w_max: float, pulse: str, shape=(N_OUT, 785), device: DeviceConstants = PAPER,
              seed: int = 0) -> "DeviceArrays":
        """From a SynapseDeviceConfig: the frozen per-device draws are those of a
        ``cosim.devices.synapse.SynapseArray(shape, config, pulse, device, seed)``."""
        from cosim.devices.synapse import SynapseArray

        arr = SynapseArray(shape, config, pulse, device=device, seed=seed)
        scale = device.conductance_scale_S(w_max)
        Cp = device.C_parallel_S

        def full(v):
            return np.ascontiguousarray(np.broadcast_to(np.asarray(v, float), shape).T)

        lo = full((np.asarray(arr.C_min_S) - Cp) / scale)
        hi = full((np.asarray(arr.C_max_S) - Cp) / scale)
        didc = device.di_dC_A_per_S(pulse)
        gain = full(didc * (1.0 / np.asarray(arr.di_dC_A_per_S)))
        n = config.n_states or 0
        level = (hi - lo) / (n - 1) if n else np.ones_like(lo)
        return cls(lo, hi, np.ascontiguousarray(level), gain, int(n), float(config.asymmetry),
                   float(config.edge_nonlinearity), float(config.cycle_noise_rel),
                   float(config.read_noise_rel), Cp / scale, devices_ideal(config))

    def initial(self, W0: np.ndarray) -> np.ndarray:
        """Kernel-layout state for initial weights W0 (10, 785): clipped and snapped as the device does."""
        W = np.clip(np.ascontiguousarray(W0.T, dtype=float), self.lo, self.hi)
        if self.n_states:
            j = np.clip(np.rint((W - self.lo) / self.level), 0, self.n_states - 1)
            W = self.lo + j * self.level
        return np.ascontiguousarray(W)

    def write(self, W: np.ndarray, D: np.ndarray) -> None:
        """One pulse of nominal weight change D (kernel layout) on every device, in place."""
        device_write_many(W, np.ascontiguousarray(D, float), self.lo, self.hi, self.level, self.gain,
                           self.n_states, self.asymmetry, self.edge_nonlinearity, self.cycle_noise_rel)


# ------------------------------------------------------------------------------ training

def node_tables(circuits, pulse: str) -> tuple[float, float, np.ndarray]:
    """The kernel's (z0, 1/dz, T) with T (10, n_z, 2, 4): output node n's tables T[n]. ``circuits`` is
    one CircuitModel (every node the nominal circuit) or one per output node (a chip's instances)."""
    models = list(circuits) if isinstance(circuits, (list, tuple)) else [circuits] * N_OUT
    if len(models) != N_OUT:
        raise InputError(f"one circuit model per output node ({N_OUT}) or one for all, got {len(models)}")
    if any(m.meta.get("spec", {}).get("pulse", pulse) != pulse for m in models):
        raise InputError("the circuit model was extracted for another pulse width")
    tables = [m.kernel_tables() for m in models]
    z0, inv_dz = tables[0][0], tables[0][1]
    if any((t[0], t[1], t[2].shape) != (z0, inv_dz, tables[0][2].shape) for t in tables):
        raise InputError("the output nodes' circuit models were extracted on different z grids")
    return z0, inv_dz, np.ascontiguousarray(np.stack([t[2] for t in tables]))


@dataclass(frozen=True)
class HardwareSpec:
    """What is non-ideal: the circuits (an extracted CircuitModel or None) and the device config."""

    label: str
    circuits: object | None  # a cosim.cosimulation.behavioural.CircuitModel, or a tuple of one per output node
    device_config: object  # cosim.devices.synapse.SynapseDeviceConfig
    pulse: str = "0.5ns"
    #: the column's read noise on every z (cosim.circuit_training.read_noise.TrainingReadNoise), or None
    read_noise: object | None = None


@dataclass
class HardwareResult:
    label: str
    config: TrainConfig
    weights: np.ndarray  # final w[n, m] from the device state (10, 785)
    w_max: float  # the eq. 3 scale used (the ideal run's)
    train_accuracy: list[float]
    test_accuracy: list[float]
    sumsq_dw_per_epoch: np.ndarray
    sumsq_dw_per_synapse: np.ndarray  # (10, 785) over the run
    clipped_per_epoch: np.ndarray  # pulses that hit an edge (ideal-bound devices only; else -1)
    pulse: str
    wall_s: float
    n_train: int = 0
    n_test: int = 0
    w_range_run: tuple[float, float] = (0.0, 0.0)  # min, max weight over the epochs' ends
    read_sum_x2: float = 0.0  # as cosim.training.reference.TrainResult's
    read_sum_x2_w_per_epoch: np.ndarray | None = None
    #: with read noise: the mean sigma_z over the nodes in each epoch, and the final weights' test accuracy
    #: when every test image is read once through the same noise (the stored weights' is test_accuracy)
    sigma_z_per_epoch: np.ndarray | None = None
    test_accuracy_noisy_read: float | None = None

    def energy_per_epoch_J(self, pulse: str | None = None, device: DeviceConstants = PAPER) -> np.ndarray:
        p = pulse or self.pulse
        k = device.di_dC_A_per_S(p) * device.conductance_scale_S(self.w_max)
        return k * k * device.R_write_ohm * device.t_pulse_s(p) * self.sumsq_dw_per_epoch


def _inputs(x_train, y_train, x_test, y_test, inputs):
    y_train = np.asarray(y_train, dtype=np.int64)
    if inputs is None:
        tr = SparseInputs.from_dense(x_train)
        te = SparseInputs.from_dense(x_test) if x_test is not None else None
    else:
        tr, te = inputs
    if tr.n_samples != y_train.shape[0] or tr.n_samples == 0:
        raise InputError(f"{tr.n_samples} training samples but {y_train.shape[0]} labels")
    y_test = None if te is None else np.asarray(y_test, dtype=np.int64)
    return tr, te, y_train, y_test


def _seed_rng(config: TrainConfig, device_seed: int) -> None:
    seed_kernel_rng(np.uint32(np.random.SeedSequence([config.seed, device_seed, 7]).generate_state(1)[0]))


def train_hardware(x_train, y_train, x_test, y_test, config: TrainConfig, spec: HardwareSpec,
                   w_max: float, *, device: DeviceConstants = PAPER, device_seed: int = 0,
                   progress: Callable[[int, int, float, float], None] | None = None,
                   evaluate: bool = True, inputs=None, lazy: bool = True) -> HardwareResult:
    """Train with the circuits/devices of ``spec``; ``w_max`` sets the eq. 3 scale (the ideal run's).

    ``inputs`` = (SparseInputs train, SparseInputs test) to reuse a conversion. ``lazy``: with
    circuits and hard-bound devices, apply the zero-input offset writes lazily
    (:func:`hw_epoch_lazy`, same result up to rounding); False forces the dense kernel."""
    pulse = pulse_key(spec.pulse)
    if lazy and spec.circuits is not None and devices_ideal(spec.device_config):
        return _train_lazy(x_train, y_train, x_test, y_test, config, [spec], w_max, device=device,
                           device_seed=device_seed, progress=progress, evaluate=evaluate, inputs=inputs)[0]
    start = time.perf_counter()
    tr, te, y_train, y_test = _inputs(x_train, y_train, x_test, y_test, inputs)
    dev = DeviceArrays.build(spec.device_config, w_max, pulse, (N_OUT, tr.n_inputs), device, device_seed)
    W = dev.initial(config.initial_weights(tr.n_inputs))
    circ = spec.circuits is not None
    if circ:
        z0, inv_dz, T = node_tables(spec.circuits, pulse)
    else:
        z0, inv_dz, T = 0.0, 1.0, np.zeros((N_OUT, 2, 2, 4))
    _seed_rng(config, device_seed)
    xbuf = np.zeros(tr.n_inputs)
    esyn = np.zeros((tr.n_inputs, N_OUT))
    sumsq = np.zeros(config.epochs)
    clipped = np.zeros(config.epochs, dtype=np.int64)
    train_acc: list[float] = []
    test_acc: list[float] = []
    lo_w, hi_w = float(W.min()), float(W.max())
    x2 = read_x2_per_input(tr)
    x2w = np.zeros(config.epochs)
    sigmas = np.zeros(config.epochs)
    quiet = np.zeros((tr.n_samples, N_OUT))
    for epoch in range(1, config.epochs + 1):
        order = config.epoch_order(epoch, tr.n_samples)
        x2w_start = float(np.sum(W.T @ x2))
        s_z, sigmas[epoch - 1] = _column_noise(spec.read_noise, W, w_max, tr, quiet)
        s, c = hw_epoch(W, dev.lo, dev.hi, dev.level, dev.gain, tr.indptr, tr.indices, tr.values,
                         tr.sumsq, y_train, order, float(config.lam), float(config.eta), circ, z0, inv_dz,
                         T, dev.ideal, dev.n_states, dev.asymmetry, dev.edge_nonlinearity,
                         dev.cycle_noise_rel, dev.read_noise_rel, dev.c_parallel_w, s_z, xbuf, esyn)
        sumsq[epoch - 1] = s
        x2w[epoch - 1] = 0.5 * (x2w_start + float(np.sum(W.T @ x2)))
        clipped[epoch - 1] = c if dev.ideal else -1
        lo_w, hi_w = min(lo_w, float(W.min())), max(hi_w, float(W.max()))
        if evaluate:
            train_acc.append(accuracy(W.T, tr, y_train))
            test_acc.append(accuracy(W.T, te, y_test) if te is not None else float("nan"))
        if progress is not None:
            progress(epoch, config.epochs, train_acc[-1] if evaluate else float("nan"),
                     test_acc[-1] if evaluate else float("nan"))
    return HardwareResult(label=spec.label, config=config, weights=np.ascontiguousarray(W.T), w_max=float(w_max),
                          train_accuracy=train_acc, test_accuracy=test_acc, sumsq_dw_per_epoch=sumsq,
                          sumsq_dw_per_synapse=np.ascontiguousarray(esyn.T), clipped_per_epoch=clipped, pulse=pulse,
                          wall_s=time.perf_counter() - start,
                          n_train=tr.n_samples, n_test=0 if te is None else te.n_samples,
                          w_range_run=(lo_w, hi_w), read_sum_x2=N_OUT * float(x2.sum()), read_sum_x2_w_per_epoch=x2w,
                          **_noisy_read(spec.read_noise, W, w_max, te, y_test, config, sigmas, evaluate))


def _column_noise(read_noise, W: np.ndarray, w_max: float, inputs, quiet: np.ndarray) -> tuple[np.ndarray, float]:
    """sigma_z per sample of ``inputs`` and column of W (kernel layout (785, columns)) for this epoch's weights,
    (n_samples, columns), and its mean; ``quiet`` (zeros of that shape) without noise."""
    if read_noise is None:
        return quiet, 0.0
    return read_noise.sigma_z_per_sample(W, inputs, w_max)


def _noisy_read(read_noise, W: np.ndarray, w_max: float, te, y_test, config: TrainConfig, sigmas, evaluate: bool) -> dict:
    """HardwareResult's read-noise fields for one network's final weights W (kernel layout (785, 10))."""
    if read_noise is None:
        return {}
    from cosim.circuit_training.read_noise import noisy_read_accuracy

    acc = None
    if evaluate and te is not None:
        acc = noisy_read_accuracy(W.T, te, y_test, read_noise.sigma_z_per_sample(W, te, w_max)[0], config.seed)
    return {"sigma_z_per_epoch": np.asarray(sigmas, float).copy(), "test_accuracy_noisy_read": acc}


def batchable(spec: HardwareSpec) -> bool:
    """Whether networks of this kind train together in one pass over the samples
    (:func:`train_hardware_batch`): circuits, hard-bound devices, no read noise."""
    return (spec.circuits is not None and devices_ideal(spec.device_config)
            and float(spec.device_config.read_noise_rel) == 0.0 and spec.read_noise is None)


def train_hardware_batch(x_train, y_train, x_test, y_test, config: TrainConfig, specs: list[HardwareSpec],
                         w_max: float, *, device: DeviceConstants = PAPER, device_seed: int = 0,
                         evaluate: bool = True, inputs=None) -> list[HardwareResult]:
    """:func:`train_hardware` of each spec, the networks trained side by side in one pass over each
    sample (:func:`hw_epoch_lazy` over groups of columns) when they can be (:func:`batchable`: no read
    noise, which would share one generator's draws; the same devices and pulse): each result equals its
    lone run's exactly, and ``wall_s`` is the batch's wall time shared equally. Otherwise one after the
    other."""
    specs = list(specs)
    same = all((s.device_config, s.pulse) == (specs[0].device_config, specs[0].pulse) for s in specs)
    if len(specs) > 1 and same and batchable(specs[0]):
        return _train_lazy(x_train, y_train, x_test, y_test, config, specs, w_max, device=device,
                           device_seed=device_seed, evaluate=evaluate, inputs=inputs)
    return [train_hardware(x_train, y_train, x_test, y_test, config, s, w_max, device=device,
                           device_seed=device_seed, evaluate=evaluate, inputs=inputs) for s in specs]


def _train_lazy(x_train, y_train, x_test, y_test, config: TrainConfig, specs: list[HardwareSpec], w_max: float,
                *, device: DeviceConstants, device_seed: int, progress=None, evaluate: bool = True,
                inputs=None) -> list[HardwareResult]:
    """The lazy kernel on the networks of ``specs`` side by side: network g is columns
    g*10 .. g*10+9 of one weight array (the same devices for each: the device draws are one
    seed's, as each lone run's)."""
    K = len(specs)
    pulse = pulse_key(specs[0].pulse)
    start = time.perf_counter()
    tr, te, y_train, y_test = _inputs(x_train, y_train, x_test, y_test, inputs)
    dev = DeviceArrays.build(specs[0].device_config, w_max, pulse, (N_OUT, tr.n_inputs), device, device_seed)
    W1 = dev.initial(config.initial_weights(tr.n_inputs))
    W = np.ascontiguousarray(np.tile(W1, (1, K)))
    lo, hi = (np.ascontiguousarray(np.tile(a, (1, K))) for a in (dev.lo, dev.hi))
    grids = [node_tables(s.circuits, pulse) for s in specs]
    z0, inv_dz = grids[0][0], grids[0][1]
    if any((g[0], g[1], g[2].shape) != (z0, inv_dz, grids[0][2].shape) for g in grids):
        raise InputError("the networks' circuit models were extracted on different z grids")
    T = np.ascontiguousarray(np.concatenate([g[2] for g in grids]))
    _seed_rng(config, device_seed)
    cols = K * N_OUT
    esyn = np.zeros((tr.n_inputs, cols))
    sumsq = np.zeros((config.epochs, K))
    clipped = np.zeros((config.epochs, K), dtype=np.int64)
    sums, clips = np.zeros(K), np.zeros(K, dtype=np.int64)
    train_acc = np.full((config.epochs, K), np.nan)
    test_acc = np.full((config.epochs, K), np.nan)
    lo_w = np.full(K, float(W1.min()))
    hi_w = np.full(K, float(W1.max()))
    N = tr.n_samples
    levels = max(1, int(np.ceil(np.log2(N + 1))) + 1)
    C0 = np.zeros((N, cols))
    P = np.zeros((N + 1, cols))
    Q = np.zeros((N + 1, cols))
    MX = np.zeros((levels, N + 1, cols))
    MN = np.zeros((levels, N + 1, cols))
    lg = np.zeros(N + 2, dtype=np.int64)
    for j in range(2, N + 2):
        lg[j] = lg[j // 2] + 1
    last = np.zeros(tr.n_inputs, dtype=np.int64)
    x2 = read_x2_per_input(tr)
    x2w = np.zeros((config.epochs, K))

    def per_network_x2w():  # sum over each network's columns of W^T x2, summed in the lone run's order
        return np.array([float(np.sum(np.ascontiguousarray(W[:, g * N_OUT:(g + 1) * N_OUT]).T @ x2))
                         for g in range(K)])

    def accuracies(inp, labels):
        pred = predict_groups(W, inp.indptr, inp.indices, inp.values, N_OUT)
        return np.mean(pred == labels[:, None], axis=0)

    read_noise = specs[0].read_noise
    if K > 1 and read_noise is not None:
        raise InputError("networks with read noise train one at a time (they would share one generator's draws)",
                         "read_noise")
    sigmas = np.zeros(config.epochs)
    quiet = np.zeros((tr.n_samples, cols))
    for epoch in range(1, config.epochs + 1):
        order = config.epoch_order(epoch, tr.n_samples)
        x2w_start = per_network_x2w()
        s_z, sigmas[epoch - 1] = _column_noise(read_noise, W, w_max, tr, quiet)
        hw_epoch_lazy(W, lo, hi, tr.indptr, tr.indices, tr.values, y_train, order, z0, inv_dz, T,
                      dev.read_noise_rel, dev.c_parallel_w, s_z, esyn, C0, P, Q, MX, MN, lg, last, N_OUT, sums, clips)
        sumsq[epoch - 1] = sums
        clipped[epoch - 1] = clips
        x2w[epoch - 1] = 0.5 * (x2w_start + per_network_x2w())
        blocks = W.reshape(tr.n_inputs, K, N_OUT)
        lo_w = np.minimum(lo_w, blocks.min(axis=(0, 2)))
        hi_w = np.maximum(hi_w, blocks.max(axis=(0, 2)))
        if evaluate:
            train_acc[epoch - 1] = accuracies(tr, y_train)
            if te is not None:
                test_acc[epoch - 1] = accuracies(te, y_test)
        if progress is not None:
            progress(epoch, config.epochs, float(train_acc[epoch - 1, 0]), float(test_acc[epoch - 1, 0]))
    wall = (time.perf_counter() - start) / K
    results = []
    for g, spec in enumerate(specs):
        block = slice(g * N_OUT, (g + 1) * N_OUT)
        results.append(HardwareResult(
            label=spec.label, config=config, weights=np.ascontiguousarray(W[:, block].T), w_max=float(w_max),
            train_accuracy=[float(a) for a in train_acc[:, g]] if evaluate else [],
            test_accuracy=[float(a) for a in test_acc[:, g]] if evaluate else [],
            sumsq_dw_per_epoch=sumsq[:, g].copy(), sumsq_dw_per_synapse=np.ascontiguousarray(esyn[:, block].T),
            clipped_per_epoch=clipped[:, g].copy(), pulse=pulse, wall_s=wall, n_train=tr.n_samples,
            n_test=0 if te is None else te.n_samples, w_range_run=(float(lo_w[g]), float(hi_w[g])),
            read_sum_x2=N_OUT * float(x2.sum()), read_sum_x2_w_per_epoch=x2w[:, g].copy(),
            **_noisy_read(spec.read_noise, np.ascontiguousarray(W[:, block]), w_max, te, y_test, config, sigmas,
                          evaluate)))
    return results


# ------------------------------------------------------------------------------ the table

def single_effect_configs(config) -> list[tuple[str, object]]:
    """One SynapseDeviceConfig per non-ideality that is on in ``config``, the others off."""
    from cosim.devices.synapse import SynapseDeviceConfig

    out = []
    for name in NONIDEALITIES:
        value = getattr(config, name)
        if value in (None, 0, 0.0):
            continue
        out.append((f"{name}={value:g}", SynapseDeviceConfig(name=f"{config.name}:{name}", **{name: value})))
    return out


def table_specs(circuits, preset, pulse: str) -> list[HardwareSpec]:
    """The rows after 'ideal': circuits only, each device effect alone, devices all, both."""
    from cosim.devices.synapse import get_preset

    paper = get_preset("paper")
    specs = [HardwareSpec("circuits only", circuits, paper, pulse)]
    for label, cfg in single_effect_configs(preset):
        specs.append(HardwareSpec(f"devices only: {label}", None, cfg, pulse))
    specs.append(HardwareSpec(f"devices only: all ({preset.name})", None, preset, pulse))
    specs.append(HardwareSpec(f"circuits and devices ({preset.name})", circuits, preset, pulse))
    return specs


# ------------------------------------------------------------------------------ the command

HARDWARE_PARTS = ("circuits", "devices")


def parse_hardware(text: str) -> tuple[str, ...]:
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in parts if p not in HARDWARE_PARTS]
    if not parts or bad:
        raise InputError(f"takes a comma-separated subset of {', '.join(HARDWARE_PARTS)}, got {text!r}", "hardware")
    return tuple(p for p in HARDWARE_PARTS if p in parts)


def hardware_summary(result: HardwareResult, ideal_summary: dict, device: DeviceConstants = PAPER) -> dict:
    """The reference's train.json keys for a hardware run, plus a ``hardware`` section.

    Energies are given for both pulse keys like the reference; the run's own pulse is what
    flowed (``hardware.pulse``); the other is the same write sequence at that pulse's
    eq. 14 scale (its circuit would be a different feedback sizing)."""
    from cosim.training.summary import run_summary

    per_epoch = {p: result.energy_per_epoch_J(p, device) for p in PULSE_WIDTHS_S}
    n_syn = result.sumsq_dw_per_synapse.size
    summary = run_summary(result, device, per_epoch, {p: per_epoch[p].sum() for p in PULSE_WIDTHS_S},
                          {p: per_epoch[p].sum() / n_syn for p in PULSE_WIDTHS_S})
    return {
        **summary,
        "hardware": {"row": result.label, "pulse": result.pulse, "wall_s": result.wall_s,
                     "w_range_run": list(result.w_range_run),
                     "pulses_clipped_per_epoch": result.clipped_per_epoch.tolist(),
                     "ideal_train_accuracy": ideal_summary["train_accuracy"],
                     "ideal_test_accuracy": ideal_summary["test_accuracy"]},
    }


def check_saturation_cal(hardware: tuple[str, ...], chips: int | None, one_cal: bool, label_cal: bool) -> None:
    """``--one-cal`` / ``--label-cal`` calibrate the extracted circuits of the nominal node: refused without them and
    with simulated chips (each chip's own calibration would be needed)."""
    for flag, on in (("one_cal", one_cal), ("label_cal", label_cal)):
        if on and chips is not None:
            raise InputError("the chips' calibration does not set it (each chip's own would be needed); give it "
                             "without --chips", flag)
        if on and "circuits" not in hardware:
            raise InputError("calibrates the extracted circuits: give --hardware circuits", flag)


def check_inference_read(read_noise, inference_v_source_V: float | None, chips: int | None = None):
    """``train --inference-v-source``: the learning read ``read_noise`` at that V_source (a TrainingReadNoise), or
    None; refused without a learning read or with chips (theirs is not evaluated), before any work."""
    if inference_v_source_V is None:
        return None
    if read_noise is None:
        raise InputError("classifies the test images through the learning read at another V_source: give "
                         "--read-noise", "inference_v_source")
    if chips is not None:
        raise InputError("the simulated chips are not classified through an inference read: give it without "
                         "--chips", "inference_v_source")
    from cosim.circuit_training.read_noise import inference_read

    return inference_read(read_noise, inference_v_source_V)


def hardware_train_and_write(data, config: TrainConfig, out, hardware: tuple[str, ...], preset_name: str,
                             pulse: str = "0.5ns", neuron: str | None = None, w_max: float | None = None,
                             table: bool = True, progress=None, log=None, device_seed: int = 0,
                             cache=None, conditions=None, chips: int | None = None,
                             mismatch_scale: float = 1.0,
                             mismatch_parts: tuple = ("neuron", "feedback"),
                             y_buffer: bool = False, trims: str = "nominal", cal_temp_C: float | None = None,
                             x_trim_bits: int | None = None, command: str = "",
                             chip_workers: int = 1, read_noise=None,
                             feedback_overrides: dict | None = None,
                             calibration: dict | None = None, one_cal: bool = False,
                             label_cal: bool = False,
                             inference_v_source_V: float | None = None) -> tuple[dict, list[str]]:
    """The ``train --hardware`` command: ideal reference (in ``out/ideal``), the requested
    hardware run (train.json, PNGs, npz under ``out``) and the table of all rows. ``conditions``
    (circuits.conditions.Conditions): the temperature and corner the circuits are extracted at.
    ``chips``: also train that many simulated chips, each output node's circuits with their own
    Pelgrom draws (cosim.circuit_training.chips; seeded by ``config.seed``, sigmas times
    ``mismatch_scale``, drawn for the circuits in ``mismatch_parts``): chips.csv and train.json's
    ``hardware.chips``. ``y_buffer``: the circuits are extracted with a unity-gain follower after
    each neuron output (the buffer the full-size closed loop needs, docs/closed_loop.md). ``trims``
    (cosim.circuit_training.calibration.TRIM_MODES), ``cal_temp_C`` (ideal/dac: the calibration's
    temperature; default the operating one) and ``x_trim_bits`` (dac: the input stages' DAC bits): the
    chips' offset trims; ``chip_workers``: chips at a time (threads). ``read_noise``
    (cosim.circuit_training.read_noise.TrainingReadNoise, for this neuron kind): the requested run (and
    the chips) read every z through the column's noise; the table's other rows stay noiseless and the
    run is added to it as its own row. ``calibration``: what ``train --gain-cal`` / ``--offset-cal`` solved at the conditions (its
    values are in ``feedback_overrides``), recorded in train.json. ``one_cal`` (``train --one-cal``): the replica "1"
    set where the write of a wrongly saturated neuron vanishes, then the gains and offsets ``calibration`` solved
    again with it; ``label_cal`` (``train --label-cal``): the label driver's two levels set where the write of a
    correctly saturated neuron vanishes; both on the extraction's own circuits at its conditions, before anything is
    written (cosim.circuit_training.calibration.calibrate_at_saturation), recorded in train.json.
    ``inference_v_source_V`` (``train --inference-v-source``): the run's test images also classified through the
    learning read at that V_source (cosim.circuit_training.read_noise.inference_read, the mean of INFERENCE_DRAWS
    draws), in train.json's ``hardware.read_noise.inference_read``."""
    check_saturation_cal(hardware, chips, one_cal, label_cal)
    inference = check_inference_read(read_noise, inference_v_source_V, chips)
    if chips is not None:
        from cosim.circuit_training.chips import check_chips, mismatch_coefficients

        check_chips(chips)
        mismatch_coefficients(mismatch_scale)
        if "circuits" not in hardware:
            raise InputError("simulated chips differ in their circuits' mismatch: give --hardware circuits "
                             "(or circuits,devices)", "chips")
    import io
    from pathlib import Path

    from cosim.cosimulation.behavioural import ExtractionSpec, load_or_extract
    from cosim.output.files import atomic_write_bytes, to_json
    from cosim.training.outputs import epochs_csv, reference_figures, train_and_write
    from cosim.training.summary import comparison_markdown
    from circuits.hardware import HardwareModel
    from cosim.training.reference import train
    from cosim.devices.synapse import get_preset

    log = log or (lambda msg: None)
    pulse = pulse_key(pulse)
    neuron = neuron or NEURON_FOR_PULSE[pulse]
    if read_noise is not None and read_noise.neuron != neuron:
        raise InputError(f"the read noise was set up for the {read_noise.neuron} neuron, the run has {neuron}",
                         "read_noise")
    preset = get_preset(preset_name)
    paper = get_preset("paper")
    out = Path(out)
    t0 = time.perf_counter()
    ideal = train(data.x_train, data.y_train, data.x_test, data.y_test, config)
    ideal_wall = time.perf_counter() - t0
    if w_max is None:
        w_max = float(ideal.w_max)
    spec, saturation = None, None
    if "circuits" in hardware or table:
        at = {} if conditions is None else conditions.as_dict()  # the extraction's temperature and corner
        spec = ExtractionSpec(w_max=w_max, neuron=neuron, pulse=pulse, y_buffer=y_buffer,
                              feedback_overrides=tuple(sorted((feedback_overrides or {}).items())), **at)
        if one_cal or label_cal:  # refused before anything is written
            from cosim.circuit_training.calibration import calibrate_at_saturation
            from cosim.engines import get_engine

            with get_engine("shared") as engine:
                spec, saturation = calibrate_at_saturation(spec, engine, one_cal, label_cal, calibration, log)
            feedback_overrides, calibration = dict(spec.feedback_overrides), saturation["at_conditions"]
    ideal_summary, _ = train_and_write(data, config, out / "ideal", result=ideal)
    log(f"ideal reference: train {100 * ideal_summary['train_accuracy'][-1]:.2f} %, test "
        f"{100 * ideal_summary['test_accuracy'][-1]:.2f} %, w_max {ideal_summary['w_max']:.6g}; device scale "
        f"from w_max {w_max:.6g}")
    model, cached = None, None
    if spec is not None:
        model, cached = load_or_extract(spec, cache=cache, progress=log)
        log(f"behavioural model ({'cached' if cached else 'extracted'}): extraction "
            f"{model.meta['extraction_wall_s']:.1f} s; quadratic-in-x fit residual "
            f"{model.meta['fit']['quadratic_fit_max_residual_pct_fs']:.3f} % FS")
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    label = {("circuits",): "circuits only", ("devices",): f"devices only: all ({preset.name})",
             ("circuits", "devices"): f"circuits and devices ({preset.name})"}[hardware]
    if read_noise is not None:
        label += (f" + read noise ({read_noise.v_source_V:g} V, {read_noise.t_sample_s * 1e9:g} ns, "
                  f"{read_noise.front_end})")
    main_spec = HardwareSpec(label, model if "circuits" in hardware else None, preset if "devices" in hardware else paper,
                             pulse, read_noise)

    def run(spec, prog=None):
        return train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config, spec, w_max,
                              device_seed=device_seed, progress=prog, inputs=inputs)

    main = run(main_spec, progress)
    chips_section = None
    if chips is not None:
        from dataclasses import replace

        from cosim.circuit_training.chips import chips_csv, train_chips

        from circuits.conditions import Conditions
        from cosim.circuit_training.calibration import CALIBRATED_MODES, CALIBRATION_DECKS, design_for

        base = ExtractionSpec(w_max=w_max, neuron=neuron, pulse=pulse, mismatch_parts=tuple(mismatch_parts),
                              y_buffer=y_buffer, **at)
        cal_conditions = None if cal_temp_C is None else Conditions(cal_temp_C, base.corner)
        design = design_for(neuron, x_trim_bits) if trims in CALIBRATED_MODES else None
        chips_section = train_chips(
            chips, config.seed, base,
            lambda batch: train_hardware_batch(data.x_train, data.y_train, data.x_test, data.y_test, config,
                                               [replace(main_spec, circuits=models) for models in batch], w_max,
                                               device_seed=device_seed, inputs=inputs),
            float(ideal_summary["test_accuracy"][-1]), cache=cache, log=log, mismatch_scale=mismatch_scale,
            trims=trims, design=design, cal_conditions=cal_conditions,
            deck_dir=out / CALIBRATION_DECKS if trims in CALIBRATED_MODES else None, command=command,
            workers=chip_workers)
    from cosim.cosimulation import training_energy as energy

    # with read noise the run reads at its V_source for its time per sample: the energy counts the same
    if feedback_overrides:  # the breakdown's blocks are the feedback as designed: not this run's
        breakdowns, skipped = [], {pulse: "not computed: the breakdown counts the feedback as designed, and this run's "
                                          "feedback has --set-feedback " + ", ".join(
                                              f"{k}={v}" for k, v in sorted(feedback_overrides.items()))}
    else:
        breakdowns, skipped = energy.training_breakdowns(
            main, [(pulse, neuron)], w_max, progress=log,
            **({} if read_noise is None else {"v_source_V": read_noise.v_source_V,
                                              "t_sample_s": read_noise.t_sample_s}))
    summary = hardware_summary(main, ideal_summary)
    summary["hardware"]["energy_breakdown"] = {"lines": energy.breakdown_lines(breakdowns, skipped),
                                               "total_J": breakdowns[0]["total_J"] if breakdowns else None}
    summary["hardware"].update({"parts": list(hardware), "device_preset": preset.name, "neuron": neuron,
                                "y_buffer": y_buffer, "feedback_overrides": dict(feedback_overrides or {}),
                                "circuit_model": None if "circuits" not in hardware else {
                                    "key": model.meta["key"], "fit": model.meta["fit"],
                                    "extraction_wall_s": model.meta["extraction_wall_s"], "cached": cached},
                                "conditions": None if model is None else (conditions or NOMINAL).describe()})
    if chips_section is not None:
        summary["hardware"]["chips"] = chips_section
    if calibration is not None:
        summary["hardware"]["calibration_at_conditions"] = calibration
    for key, name in (("one", "one_calibration"), ("label_levels", "label_levels")):
        if saturation is not None and saturation[key] is not None:
            summary["hardware"][name] = saturation[key]
    if read_noise is not None:
        summary["hardware"]["read_noise"] = {
            **read_noise.describe(w_max, inputs[0]), "sigma_z_per_epoch": main.sigma_z_per_epoch.tolist(),
            "test_accuracy_noisy_read": main.test_accuracy_noisy_read}
    if inference is not None:
        from cosim.circuit_training.read_noise import INFERENCE_DRAWS, inference_accuracy

        summary["hardware"]["read_noise"]["inference_read"] = {
            "v_source_V": inference.v_source_V,
            "sigma_z_at_zero_weights": inference.describe(w_max, inputs[0])["sigma_z_at_zero_weights"],
            **inference_accuracy(main.weights, inputs[1], data.y_test, inference, w_max, config.seed),
            "draws": INFERENCE_DRAWS}
    files = {"train.json": (to_json(summary) + "\n").encode(), "epochs.csv": epochs_csv(summary).encode()}
    if chips_section is not None:
        files["chips.csv"] = chips_csv(chips_section).encode()
    files.update(reference_figures(summary))
    files["paper_comparison.md"] = comparison_markdown(summary, config.epochs).encode()
    buf = io.BytesIO()
    k = {p: (PAPER.di_dC_A_per_S(p) * PAPER.conductance_scale_S(w_max)) ** 2 * PAPER.R_write_ohm * PAPER.t_pulse_s(p)
         for p in PULSE_WIDTHS_S}
    np.savez_compressed(buf, **{p: k[p] * main.sumsq_dw_per_synapse for p in PULSE_WIDTHS_S})
    files["energy_per_synapse_J.npz"] = buf.getvalue()
    if table:
        meta = {"epochs": config.epochs, "n_train": data.n_train, "n_test": data.n_test, "pulse": pulse,
                "neuron": neuron, "device_preset": preset.name, "w_max": w_max,
                "ideal_w_max": ideal_summary["w_max"], "device_seed": device_seed,
                "circuit_model": {"key": model.meta["key"], "fit": model.meta["fit"],
                                  "extraction_wall_s": model.meta["extraction_wall_s"], "cached": cached}}
        rows = []
        ideal_row = table_row("ideal", ideal_summary["train_accuracy"], ideal_summary["test_accuracy"],
                              float(HardwareModel(w_max, PAPER, config.lam).energy_from_sumsq_dw_J(
                                  ideal.sumsq_dw_per_epoch, pulse).sum()), ideal.weights, w_max, ideal_wall)
        # energies of every row at the device scale of w_max (the ideal's own train.json uses its w_max)
        ideal_row.update({"train_accuracy": ideal_summary["train_accuracy"],
                          "test_accuracy": ideal_summary["test_accuracy"],
                          "energy_per_epoch_J": HardwareModel(w_max, PAPER, config.lam).energy_from_sumsq_dw_J(
                              ideal.sumsq_dw_per_epoch, pulse).tolist()})
        rows.append(ideal_row)
        specs = table_specs(model, preset, pulse)
        if main_spec.label not in [sp.label for sp in specs]:
            specs.append(main_spec)  # a run with read noise: its own row after the noiseless ones
        for spec in specs:
            res = main if spec.label == main_spec.label else run(spec)
            log(f"row {spec.label}: train {100 * res.train_accuracy[-1]:.2f} %, test "
                f"{100 * res.test_accuracy[-1]:.2f} % ({res.wall_s:.1f} s)")
            r = table_row(spec.label, res.train_accuracy, res.test_accuracy, float(res.energy_per_epoch_J().sum()),
                          res.weights, w_max, res.wall_s,
                          int(res.clipped_per_epoch.sum()) if res.clipped_per_epoch[0] >= 0 else None)
            r.update({"train_accuracy": [float(a) for a in res.train_accuracy],
                      "test_accuracy": [float(a) for a in res.test_accuracy],
                      "energy_per_epoch_J": res.energy_per_epoch_J().tolist()})
            rows.append(r)
        files["hardware_table.json"] = (to_json({"meta": meta, "rows": rows}) + "\n").encode()
        files["hardware_table.md"] = table_markdown(rows, meta).encode()
        files["hardware_table.png"] = table_png(rows, meta)
        files["hardware_accuracy.png"] = accuracy_png(rows, meta)
        summary["hardware"]["table"] = [{k2: v for k2, v in r.items() if not isinstance(v, list)} for r in rows]
    for name, payload in files.items():
        atomic_write_bytes(out / name, payload)
    from cosim.training.summary import PAPER_NUMBERS

    names = energy.write_training_energy(out, breakdowns, skipped, summary["train_accuracy"], summary["test_accuracy"],
                                         PAPER_NUMBERS["energy_total_J"])
    from cosim.circuit_training.calibration import CALIBRATED_MODES, CALIBRATION_DECKS

    decks = [f"{CALIBRATION_DECKS}/"] if chips is not None and trims in CALIBRATED_MODES else []
    return summary, sorted(list(files) + names) + ["ideal/"] + decks
