"""Circuit-in-the-loop training: the paper's SGD with the extracted circuit behaviour and
the weights stored in synapse devices.

Per sample (784 x 10 network, same order and hyper-parameters as :mod:`cosim.reference`):

1. read: z_n = sum_m w_read_nm x_m + w_read_n0, w_read from the devices' read
   conductances (eq. 7 divided by V_source scale; read noise C (1 + s_n xi) if enabled);
2. circuits (``circuits=True``): the extracted neuron + feedback tables
   (:mod:`cosim.behavioural`) give the write the circuit produces, in weight units
   dw = i_write / i_write_per_dw:  bias  T_b(z, Y),  input m  c0 + c1 x_m + c2 x_m^2
   with c_p(z, Y). A zero input still receives c0 (the feedback's offset at x = 0),
   so every synapse is written every sample. Without circuits the write is the
   analytic dw_n0 x_m and only the non-zero inputs are written (a zero write changes
   no device state);
3. devices: each write goes through the law of :mod:`cosim.synapse` (asymmetry, edge
   nonlinearity, cycle noise, hard bounds at C_min/C_max, notches; per-device di/dC
   and range spread), implemented here in weight units w = (C - C_parallel)/scale(w_max)
   inside the numba kernel. The per-device draws (di/dC, range) are taken from a
   :class:`cosim.synapse.SynapseArray` built with the same seed, so they are identical;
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

from cosim.device import PAPER, PULSE_WIDTHS_S, DeviceConstants, pulse_key
from cosim.errors import InputError
from cosim.reference import N_OUT, SparseInputs, TrainConfig, _jit, accuracy

#: The device non-idealities that can be switched on one at a time (fields of SynapseDeviceConfig).
#: Gaps (samples since a synapse was last written explicitly) up to this are replayed pulse by pulse.
REPLAY_MAX = 8
NONIDEALITIES = ("n_states", "edge_nonlinearity", "asymmetry", "cycle_noise_rel", "d2d_didc_rel",
                 "d2d_range_rel", "read_noise_rel")


# ------------------------------------------------------------------------------ kernel

@_jit(nogil=True, inline="always")
def _device_step(w, d, lo, hi, lvl, n_states, asym, nu, s_c):
    """One pulse on one device (weight units), the law of cosim.synapse, in its order."""
    if asym != 0.0:
        if d > 0.0:
            d *= 1.0 + 0.5 * asym
        else:
            d *= 1.0 - 0.5 * asym
    if nu != 0.0:
        s = (w - lo) / (hi - lo)
        u = s if d > 0.0 else 1.0 - s
        d *= np.exp(-nu * (u - 0.5))
    if s_c != 0.0:
        d *= 1.0 + s_c * np.random.standard_normal()
    v = min(max(w + d, lo), hi)
    if n_states > 0:
        j = np.rint((v - lo) / lvl)
        j = min(max(j, 0.0), n_states - 1.0)
        v = lo + j * lvl
    return v


@_jit(nogil=True, inline="always")
def _write_weight(row, n, m, dw, LO, HI, GAIN, LVL, dev_ideal, n_states, asym, nu, s_c):
    """Move weight (m, n) by dw: exact and clipped at the edges for ideal devices (returns 1
    when clipped), else through the device law."""
    if dev_ideal:
        w = row[n] + dw
        wc = min(max(w, LO[m, n]), HI[m, n])
        row[n] = wc
        return 1 if wc != w else 0
    row[n] = _device_step(row[n], dw * GAIN[m, n], LO[m, n], HI[m, n], LVL[m, n], n_states, asym, nu, s_c)
    return 0


@_jit(nogil=True, inline="always")
def _read_z(W, indices, values, a, b, z, s_r, cpw):
    """z of one sample from the stored weights, with read noise of relative sigma s_r
    on each synapse's conductance (cpw: C_parallel in weight units)."""
    for n in range(z.shape[0]):
        z[n] = 0.0
    if s_r == 0.0:
        for p in range(a, b):
            row = W[indices[p]]
            v = values[p]
            for n in range(z.shape[0]):
                z[n] += row[n] * v
    else:
        for p in range(a, b):
            row = W[indices[p]]
            v = values[p]
            for n in range(z.shape[0]):
                wr = row[n] + (cpw + row[n]) * (s_r * np.random.standard_normal())
                z[n] += wr * v


@_jit(nogil=True, inline="always")
def _grid_index(zn, z0, inv_dz, nz):
    """(cell j, fraction f) of zn on the uniform z grid of the extracted tables, clamped."""
    q = (zn - z0) * inv_dz
    if q <= 0.0:
        return 0, 0.0
    if q >= nz - 1:
        return nz - 2, 1.0
    j = int(q)
    return j, q - j


@_jit(nogil=True, inline="always")
def _lerp(T, j, f, yt, col):
    return T[j, yt, col] + f * (T[j + 1, yt, col] - T[j, yt, col])


@_jit(nogil=True)
def _seed(seed):
    np.random.seed(seed)


@_jit(nogil=True)
def _hw_epoch(W, LO, HI, LVL, GAIN, indptr, indices, values, sumsq_x, labels, order, lam, eta,
              circ, z0, inv_dz, T, dev_ideal, n_states, asym, nu, s_c, s_r, cpw, xbuf, ESYN):
    """One epoch (arrays updated in place). W, LO, HI, LVL, GAIN are (785, 10), W[m, n].

    ESYN (785, 10) accumulates dw^2 per synapse. Returns (sum of dw^2 written this epoch,
    number of pulses clipped at an edge)."""
    n_in = W.shape[0]
    n_out = W.shape[1]
    nz = T.shape[0]
    z = np.empty(n_out)
    dwb = np.empty(n_out)
    c0 = np.empty(n_out)
    c1 = np.empty(n_out)
    c2 = np.empty(n_out)
    half = 0.5 * eta * lam
    sumsq_epoch = 0.0
    clipped = 0
    for k in range(order.shape[0]):
        i = order[k]
        a = indptr[i]
        b = indptr[i + 1]
        _read_z(W, indices, values, a, b, z, s_r, cpw)
        lab = labels[i]
        s = 0.0
        for n in range(n_out):
            yt = 1 if n == lab else 0
            if circ:
                j, f = _grid_index(z[n], z0, inv_dz, nz)
                dwb[n] = _lerp(T, j, f, yt, 0)
                c0[n] = _lerp(T, j, f, yt, 1)
                c1[n] = _lerp(T, j, f, yt, 2)
                c2[n] = _lerp(T, j, f, yt, 3)
            else:
                y = 2.0 / (1.0 + np.exp(-lam * z[n])) - 1.0
                target = 1.0 if yt == 1 else -1.0
                d = half * (target - y) * (1.0 - y * y)
                dwb[n] = d
                s += d * d
        if not circ:
            # Only the non-zero inputs are written (as the reference); x_0 = 1 is the bias.
            sumsq_epoch += s * sumsq_x[i]
            for p in range(a, b):
                m = indices[p]
                row = W[m]
                v = values[p]
                for n in range(n_out):
                    dw = dwb[n] * v
                    ESYN[m, n] += dw * dw
                    clipped += _write_weight(row, n, m, dw, LO, HI, GAIN, LVL, dev_ideal, n_states, asym, nu, s_c)
        else:
            for p in range(a, b):
                xbuf[indices[p]] = values[p]
            for m in range(n_in):
                row = W[m]
                x = xbuf[m]
                for n in range(n_out):
                    if m == 0:
                        dw = dwb[n]
                    else:
                        dw = c0[n] + (c1[n] + c2[n] * x) * x
                    sumsq_epoch += dw * dw
                    ESYN[m, n] += dw * dw
                    clipped += _write_weight(row, n, m, dw, LO, HI, GAIN, LVL, dev_ideal, n_states, asym, nu, s_c)
            for p in range(a, b):
                xbuf[indices[p]] = 0.0
    return sumsq_epoch, clipped


@_jit(nogil=True, inline="always")
def _range_max(MX, lg, L, R, n):
    l = lg[R - L + 1]
    return max(MX[l, R, n], MX[l, L + (1 << l) - 1, n])


@_jit(nogil=True, inline="always")
def _range_min(MN, lg, L, R, n):
    l = lg[R - L + 1]
    return min(MN[l, R, n], MN[l, L + (1 << l) - 1, n])


@_jit(nogil=True, inline="always")
def _catch_up(W, LO, HI, ESYN, m, a, b, C0, P, Q, MX, MN, lg, RMX, RMN):
    """Apply the zero-input offset writes of samples a..b-1 to synapses (m, all n).

    Each is w <- clip(w + c0_n(k), lo, hi). Their composition is the clamp-shift map
    w -> min(max(w + S, A), B), S = P[b] - P[a], A = P[b] + lo - min P[a+1..b],
    B = P[b] + hi - max P[a+1..b], valid while the partial sums' range is below hi - lo
    (then only one bound can act); otherwise the pulses are replayed one by one.
    Returns the number of (synapse, interval) pairs where a bound acted."""
    if b <= a:
        return 0
    clipped = 0
    row = W[m]
    for n in range(W.shape[1]):
        lo = LO[m, n]
        hi = HI[m, n]
        ESYN[m, n] += Q[b, n] - Q[a, n]
        w = row[n]
        if b - a <= REPLAY_MAX:  # short gap: replaying is cheaper than the range queries
            for k in range(a, b):
                v = w + C0[k, n]
                wc = min(max(v, lo), hi)
                if wc != v:
                    clipped += 1
                w = wc
            row[n] = w
            continue
        S = P[b, n] - P[a, n]
        # conservative O(1) test with the epoch's running range of P: no bound can act
        if w + (RMX[n] - P[a, n]) <= hi and w + (RMN[n] - P[a, n]) >= lo:
            row[n] = w + S
            continue
        pmax = _range_max(MX, lg, a + 1, b, n)
        pmin = _range_min(MN, lg, a + 1, b, n)
        if pmax - pmin < hi - lo:
            v = w + S
            A = P[b, n] + lo - pmin
            B = P[b, n] + hi - pmax
            if v < A:
                v = A
                clipped += 1
            elif v > B:
                v = B
                clipped += 1
            row[n] = v
        else:
            for k in range(a, b):
                w = min(max(w + C0[k, n], lo), hi)
            row[n] = w
            clipped += 1
    return clipped


@_jit(nogil=True)
def _hw_epoch_lazy(W, LO, HI, indptr, indices, values, labels, order, z0, inv_dz, T, s_r, cpw,
                   ESYN, C0, P, Q, MX, MN, lg, last):
    """Circuits with hard-bound devices: as :func:`_hw_epoch` (circ, dev_ideal) but the
    offset writes on zero inputs (the same c0_n(k) on every such synapse of output n) are
    applied lazily, when the synapse is next read or at the end of the epoch. Same result
    up to rounding (the offset sum is added at once); tests check against the dense kernel."""
    n_in = W.shape[0]
    n_out = W.shape[1]
    nz = T.shape[0]
    N = order.shape[0]
    z = np.empty(n_out)
    dwb = np.empty(n_out)
    c1 = np.empty(n_out)
    c2 = np.empty(n_out)
    for n in range(n_out):
        P[0, n] = 0.0
        Q[0, n] = 0.0
    for m in range(n_in):
        last[m] = 0
    RMX = np.zeros(n_out)  # running max / min of P[0..k] (P[0] = 0)
    RMN = np.zeros(n_out)
    sumsq_epoch = 0.0
    clipped = 0
    for k in range(N):
        i = order[k]
        a = indptr[i]
        b = indptr[i + 1]
        for p in range(a, b):
            m = indices[p]
            clipped += _catch_up(W, LO, HI, ESYN, m, last[m], k, C0, P, Q, MX, MN, lg, RMX, RMN)
            last[m] = k
        _read_z(W, indices, values, a, b, z, s_r, cpw)
        lab = labels[i]
        s0 = 0.0
        for n in range(n_out):
            yt = 1 if n == lab else 0
            j, f = _grid_index(z[n], z0, inv_dz, nz)
            dwb[n] = _lerp(T, j, f, yt, 0)
            c = _lerp(T, j, f, yt, 1)
            c1[n] = _lerp(T, j, f, yt, 2)
            c2[n] = _lerp(T, j, f, yt, 3)
            C0[k, n] = c
            s0 += c * c
        # synapses written explicitly at sample k (the non-zero inputs and the bias)
        for p in range(a, b):
            m = indices[p]
            row = W[m]
            x = values[p]
            for n in range(n_out):
                if m == 0:
                    dw = dwb[n]
                else:
                    dw = C0[k, n] + (c1[n] + c2[n] * x) * x
                sumsq_epoch += dw * dw
                ESYN[m, n] += dw * dw
                w = row[n] + dw
                wc = min(max(w, LO[m, n]), HI[m, n])
                if wc != w:
                    clipped += 1
                row[n] = wc
            last[m] = k + 1
        # every other synapse gets c0_n(k): recorded in the prefix sums and range tables;
        # the explicitly written ones skip sample k because last[m] = k + 1.
        sumsq_epoch += (n_in - (b - a)) * s0
        j1 = k + 1
        for n in range(n_out):
            P[j1, n] = P[k, n] + C0[k, n]
            Q[j1, n] = Q[k, n] + C0[k, n] * C0[k, n]
            MX[0, j1, n] = P[j1, n]
            MN[0, j1, n] = P[j1, n]
            RMX[n] = max(RMX[n], P[j1, n])
            RMN[n] = min(RMN[n], P[j1, n])
        l = 1
        while (1 << l) <= j1 + 1:
            h = 1 << (l - 1)
            for n in range(n_out):
                MX[l, j1, n] = max(MX[l - 1, j1, n], MX[l - 1, j1 - h, n])
                MN[l, j1, n] = min(MN[l - 1, j1, n], MN[l - 1, j1 - h, n])
            l += 1
    for m in range(n_in):
        clipped += _catch_up(W, LO, HI, ESYN, m, last[m], N, C0, P, Q, MX, MN, lg, RMX, RMN)
    return sumsq_epoch, clipped


@_jit(nogil=True)
def _device_write_many(W, D, LO, HI, LVL, GAIN, n_states, asym, nu, s_c):
    """Apply one pulse of weight change D to every device (tests: against cosim.synapse)."""
    for m in range(W.shape[0]):
        for n in range(W.shape[1]):
            W[m, n] = _device_step(W[m, n], D[m, n] * GAIN[m, n], LO[m, n], HI[m, n], LVL[m, n],
                                   n_states, asym, nu, s_c)


# ------------------------------------------------------------------------------ devices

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
        ``cosim.synapse.SynapseArray(shape, config, pulse, device, seed)``."""
        from cosim.synapse import SynapseArray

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
        ideal = (n == 0 and config.asymmetry == 0 and config.edge_nonlinearity == 0
                 and config.cycle_noise_rel == 0 and config.d2d_didc_rel == 0)
        return cls(lo, hi, np.ascontiguousarray(level), gain, int(n), float(config.asymmetry),
                   float(config.edge_nonlinearity), float(config.cycle_noise_rel),
                   float(config.read_noise_rel), Cp / scale, bool(ideal))

    def initial(self, W0: np.ndarray) -> np.ndarray:
        """Kernel-layout state for initial weights W0 (10, 785): clipped and snapped as the device does."""
        W = np.clip(np.ascontiguousarray(W0.T, dtype=float), self.lo, self.hi)
        if self.n_states:
            j = np.clip(np.rint((W - self.lo) / self.level), 0, self.n_states - 1)
            W = self.lo + j * self.level
        return np.ascontiguousarray(W)

    def write(self, W: np.ndarray, D: np.ndarray) -> None:
        """One pulse of nominal weight change D (kernel layout) on every device, in place."""
        _device_write_many(W, np.ascontiguousarray(D, float), self.lo, self.hi, self.level, self.gain,
                           self.n_states, self.asymmetry, self.edge_nonlinearity, self.cycle_noise_rel)


# ------------------------------------------------------------------------------ training

@dataclass(frozen=True)
class HardwareSpec:
    """What is non-ideal: the circuits (an extracted CircuitModel or None) and the device config."""

    label: str
    circuits: object | None  # cosim.behavioural.CircuitModel
    device_config: object  # cosim.synapse.SynapseDeviceConfig
    pulse: str = "0.5ns"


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

    def energy_per_epoch_J(self, pulse: str | None = None, device: DeviceConstants = PAPER) -> np.ndarray:
        p = pulse or self.pulse
        k = device.di_dC_A_per_S(p) * device.conductance_scale_S(self.w_max)
        return k * k * device.R_write_ohm * device.t_pulse_s(p) * self.sumsq_dw_per_epoch


def train_hardware(x_train, y_train, x_test, y_test, config: TrainConfig, spec: HardwareSpec,
                   w_max: float, *, device: DeviceConstants = PAPER, device_seed: int = 0,
                   progress: Callable[[int, int, float, float], None] | None = None,
                   evaluate: bool = True, inputs=None, lazy: bool = True) -> HardwareResult:
    """Train with the circuits/devices of ``spec``; ``w_max`` sets the eq. 3 scale (the ideal run's).

    ``inputs`` = (SparseInputs train, SparseInputs test) to reuse a conversion. ``lazy``: with
    circuits and hard-bound devices, apply the zero-input offset writes lazily
    (:func:`_hw_epoch_lazy`, same result up to rounding); False forces the dense kernel."""
    config.validate()
    pulse = pulse_key(spec.pulse)
    start = time.perf_counter()
    y_train = np.asarray(y_train, dtype=np.int64)
    if inputs is None:
        tr = SparseInputs.from_dense(x_train)
        te = SparseInputs.from_dense(x_test) if x_test is not None else None
    else:
        tr, te = inputs
    if tr.n_samples != y_train.shape[0] or tr.n_samples == 0:
        raise InputError(f"{tr.n_samples} training samples but {y_train.shape[0]} labels")
    y_test = None if te is None else np.asarray(y_test, dtype=np.int64)
    dev = DeviceArrays.build(spec.device_config, w_max, pulse, (N_OUT, tr.n_inputs), device, device_seed)
    W = dev.initial(config.initial_weights(tr.n_inputs))
    circ = spec.circuits is not None
    if circ:
        if spec.circuits.meta.get("spec", {}).get("pulse", pulse) != pulse:
            raise InputError("the circuit model was extracted for another pulse width")
        z0, inv_dz, T = spec.circuits.kernel_tables()
    else:
        z0, inv_dz, T = 0.0, 1.0, np.zeros((2, 2, 4))
    _seed(np.uint32(np.random.SeedSequence([config.seed, device_seed, 7]).generate_state(1)[0]))
    xbuf = np.zeros(tr.n_inputs)
    esyn = np.zeros((tr.n_inputs, N_OUT))
    sumsq = np.zeros(config.epochs)
    clipped = np.zeros(config.epochs, dtype=np.int64)
    train_acc: list[float] = []
    test_acc: list[float] = []
    lo_w, hi_w = float(W.min()), float(W.max())
    use_lazy = lazy and circ and dev.ideal
    if use_lazy:
        N = tr.n_samples
        levels = max(1, int(np.ceil(np.log2(N + 1))) + 1)
        C0 = np.zeros((N, N_OUT))
        P = np.zeros((N + 1, N_OUT))
        Q = np.zeros((N + 1, N_OUT))
        MX = np.zeros((levels, N + 1, N_OUT))
        MN = np.zeros((levels, N + 1, N_OUT))
        lg = np.zeros(N + 2, dtype=np.int64)
        for j in range(2, N + 2):
            lg[j] = lg[j // 2] + 1
        last = np.zeros(tr.n_inputs, dtype=np.int64)
    for epoch in range(1, config.epochs + 1):
        order = config.epoch_order(epoch, tr.n_samples)
        if use_lazy:
            s, c = _hw_epoch_lazy(W, dev.lo, dev.hi, tr.indptr, tr.indices, tr.values, y_train, order, z0,
                                  inv_dz, T, dev.read_noise_rel, dev.c_parallel_w, esyn, C0, P, Q, MX, MN,
                                  lg, last)
        else:
            s, c = _hw_epoch(W, dev.lo, dev.hi, dev.level, dev.gain, tr.indptr, tr.indices, tr.values,
                             tr.sumsq, y_train, order, float(config.lam), float(config.eta), circ, z0, inv_dz,
                             T, dev.ideal, dev.n_states, dev.asymmetry, dev.edge_nonlinearity,
                             dev.cycle_noise_rel, dev.read_noise_rel, dev.c_parallel_w, xbuf, esyn)
        sumsq[epoch - 1] = s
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
                          sumsq_dw_per_synapse=np.ascontiguousarray(esyn.T), clipped_per_epoch=clipped, pulse=pulse, wall_s=time.perf_counter() - start,
                          n_train=tr.n_samples, n_test=0 if te is None else te.n_samples,
                          w_range_run=(lo_w, hi_w))


# ------------------------------------------------------------------------------ the table

def single_effect_configs(config) -> list[tuple[str, object]]:
    """One SynapseDeviceConfig per non-ideality that is on in ``config``, the others off."""
    from cosim.synapse import SynapseDeviceConfig

    out = []
    for name in NONIDEALITIES:
        value = getattr(config, name)
        if value in (None, 0, 0.0):
            continue
        out.append((f"{name}={value:g}", SynapseDeviceConfig(name=f"{config.name}:{name}", **{name: value})))
    return out


def table_specs(circuits, preset, pulse: str) -> list[HardwareSpec]:
    """The rows after 'ideal': circuits only, each device effect alone, devices all, both."""
    from cosim.synapse import get_preset

    paper = get_preset("paper")
    specs = [HardwareSpec("circuits only", circuits, paper, pulse)]
    for label, cfg in single_effect_configs(preset):
        specs.append(HardwareSpec(f"devices only: {label}", None, cfg, pulse))
    specs.append(HardwareSpec(f"devices only: all ({preset.name})", None, preset, pulse))
    specs.append(HardwareSpec(f"circuits and devices ({preset.name})", circuits, preset, pulse))
    return specs


def table_row(label: str, train_acc, test_acc, energy_J: float, weights: np.ndarray, w_max: float,
              wall_s: float, clipped: int | None = None) -> dict:
    w = np.asarray(weights)
    edge = float(np.mean(np.abs(w) >= w_max * (1 - 1e-6)))  # at a nominal edge (to rounding)
    return {"row": label, "final_train_accuracy": float(train_acc[-1]), "final_test_accuracy": float(test_acc[-1]),
            "best_test_accuracy": float(np.nanmax(test_acc)), "best_test_epoch": int(np.nanargmax(test_acc)) + 1,
            "energy_total_J": float(energy_J), "w_min": float(w.min()), "w_max": float(w.max()),
            "fraction_at_edges": edge, "pulses_clipped": clipped, "wall_s": float(wall_s)}


def table_markdown(rows: list[dict], meta: dict) -> str:
    lines = [f"# Circuit-in-the-loop training: {meta['epochs']} epochs, {meta['n_train']} train / "
             f"{meta['n_test']} test, {meta['pulse']} pulses, {meta['neuron']} neuron, device preset "
             f"{meta['device_preset']!r}, w_max {meta['w_max']:.6g}",
             "",
             "| row | final train % | final test % | best test % (epoch) | write energy (J) | w min .. max | at edges % |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['row']} | {100 * r['final_train_accuracy']:.2f} | {100 * r['final_test_accuracy']:.2f} | "
                     f"{100 * r['best_test_accuracy']:.2f} ({r['best_test_epoch']}) | {r['energy_total_J']:.4g} | "
                     f"{r['w_min']:.3g} .. {r['w_max']:.3g} | {100 * r['fraction_at_edges']:.1f} |")
    lines += ["", "Energy: E = i_write^2 R_write t_pulse summed over every pulse, with the current the circuit "
              "drives (rows with circuits include the offset writes on zero inputs). Weights: final device "
              "state in weight units, |w| <= w_max is the conductance range (edges clip).", ""]
    return "\n".join(lines)


def table_png(rows: list[dict], meta: dict) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = [[f"{100 * r['final_train_accuracy']:.2f}", f"{100 * r['final_test_accuracy']:.2f}",
              f"{100 * r['best_test_accuracy']:.2f}", f"{r['energy_total_J']:.3g}",
              f"{r['w_min']:.3g} .. {r['w_max']:.3g}"] for r in rows]
    fig, ax = plt.subplots(figsize=(11, 0.45 * len(rows) + 1.6))
    ax.axis("off")
    t = ax.table(cellText=cells, rowLabels=[r["row"] for r in rows],
                 colLabels=["final train %", "final test %", "best test %", "energy (J)", "w range"],
                 loc="center", cellLoc="center", bbox=[0.32, 0.0, 0.68, 0.9])
    t.auto_set_font_size(False)
    t.set_fontsize(8)
    ax.set_title(f"Circuit-in-the-loop training, {meta['epochs']} epochs, {meta['pulse']}, "
                 f"{meta['neuron']} neuron, preset {meta['device_preset']}", fontsize=9)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()


# ------------------------------------------------------------------------------ the command

HARDWARE_PARTS = ("circuits", "devices")
#: Neuron paired with each pulse width in the paper (Fig. 7(b), 7(c)).
NEURON_FOR_PULSE = {"0.5ns": "voltage", "5ns": "current"}


def parse_hardware(text: str) -> tuple[str, ...]:
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in parts if p not in HARDWARE_PARTS]
    if not parts or bad:
        raise InputError(f"--hardware takes a comma-separated subset of {', '.join(HARDWARE_PARTS)}, got {text!r}")
    return tuple(p for p in HARDWARE_PARTS if p in parts)


def hardware_summary(result: HardwareResult, ideal_summary: dict, device: DeviceConstants = PAPER) -> dict:
    """The reference's train.json keys for a hardware run, plus a ``hardware`` section.

    Energies are given for both pulse keys like the reference; the run's own pulse is what
    flowed (``hardware.pulse``); the other is the same write sequence at that pulse's
    eq. 14 scale (its circuit would be a different feedback sizing)."""
    from cosim.hardware import run_summary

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


def accuracy_png(rows: list[dict], meta: dict) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6), sharey=True)
    for k, r in enumerate(rows):
        e = np.arange(1, len(r["train_accuracy"]) + 1)
        ls = "-" if k < 10 else "--"
        a1.plot(e, 100 * np.asarray(r["train_accuracy"]), ls, lw=1.2, label=r["row"])
        a2.plot(e, 100 * np.asarray(r["test_accuracy"]), ls, lw=1.2, label=r["row"])
    for ax, t in ((a1, "train"), (a2, "test")):
        ax.set(xlabel="epoch", title=f"{t} accuracy")
        ax.grid(True, alpha=0.3)
    a1.set_ylabel("accuracy (%)")
    a2.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Circuit-in-the-loop training ({meta['pulse']}, {meta['neuron']} neuron, "
                 f"preset {meta['device_preset']})", fontsize=10)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def hardware_train_and_write(data, config: TrainConfig, out, hardware: tuple[str, ...], preset_name: str,
                             pulse: str = "0.5ns", neuron: str | None = None, w_max: float | None = None,
                             table: bool = True, progress=None, log=None, device_seed: int = 0,
                             cache=None) -> tuple[dict, list[str]]:
    """The ``train --hardware`` command: ideal reference (in ``out/ideal``), the requested
    hardware run (train.json, PNGs, npz under ``out``) and the table of all rows."""
    import io
    from pathlib import Path

    from cosim.behavioural import ExtractionSpec, load_or_extract
    from cosim.commands._common import atomic_write_bytes, to_json
    from cosim.commands.reference import _figures, comparison_markdown, train_and_write
    from cosim.hardware import HardwareModel
    from cosim.reference import train
    from cosim.synapse import get_preset

    log = log or (lambda msg: None)
    pulse = pulse_key(pulse)
    neuron = neuron or NEURON_FOR_PULSE[pulse]
    preset = get_preset(preset_name)
    paper = get_preset("paper")
    out = Path(out)
    t0 = time.perf_counter()
    ideal = train(data.x_train, data.y_train, data.x_test, data.y_test, config)
    ideal_wall = time.perf_counter() - t0
    ideal_summary, _ = train_and_write(data, config, out / "ideal", result=ideal)
    if w_max is None:
        w_max = float(ideal_summary["w_max"])
    log(f"ideal reference: train {100 * ideal_summary['train_accuracy'][-1]:.2f} %, test "
        f"{100 * ideal_summary['test_accuracy'][-1]:.2f} %, w_max {ideal_summary['w_max']:.6g}; device scale "
        f"from w_max {w_max:.6g}")
    model, cached = None, None
    if "circuits" in hardware or table:
        model, cached = load_or_extract(ExtractionSpec(w_max=w_max, neuron=neuron, pulse=pulse), cache=cache,
                                        progress=log)
        log(f"behavioural model ({'cached' if cached else 'extracted'}): extraction "
            f"{model.meta['extraction_wall_s']:.1f} s; quadratic-in-x fit residual "
            f"{model.meta['fit']['quadratic_fit_max_residual_pct_fs']:.3f} % FS")
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    main_spec = HardwareSpec(
        {("circuits",): "circuits only", ("devices",): f"devices only: all ({preset.name})",
         ("circuits", "devices"): f"circuits and devices ({preset.name})"}[hardware],
        model if "circuits" in hardware else None, preset if "devices" in hardware else paper, pulse)

    def run(spec, prog=None):
        return train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config, spec, w_max,
                              device_seed=device_seed, progress=prog, inputs=inputs)

    main = run(main_spec, progress)
    summary = hardware_summary(main, ideal_summary)
    summary["hardware"].update({"parts": list(hardware), "device_preset": preset.name, "neuron": neuron,
                                "circuit_model": None if "circuits" not in hardware else {
                                    "key": model.meta["key"], "fit": model.meta["fit"],
                                    "extraction_wall_s": model.meta["extraction_wall_s"], "cached": cached}})
    files = {"train.json": (to_json(summary) + "\n").encode()}
    files.update(_figures(summary))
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
        for spec in table_specs(model, preset, pulse):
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
    return summary, sorted(files) + ["ideal/"]
