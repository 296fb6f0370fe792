"""The software SGD reference of the paper (eqs 2, 10-12): exact, deterministic, fast.

Network: 784 inputs, 10 outputs, one bias per output, no hidden layer.

    z_n = sum_m w_nm x_m + w_n0                     (eq. 2)
    y_n = 2 / (1 + exp(-lambda z_n)) - 1
    Y_n = +1 for the sample's digit, -1 otherwise
    eps_n = (Y_n - y_n)^2 / 2                        (eq. 10)
    dw_n0 = (eta lambda / 2) (Y_n - y_n) (1 - y_n^2) (eqs 11-12)
    dw_nm = dw_n0 x_m
    w <- w + dw

Sign: the paper prints ``w^{i+1} = w^i - dw``, but with dw defined as above that
would climb the error; ``-eta d(eps)/dw = +dw`` (see ``tests/test_reference.py``,
a finite-difference check), so the update *adds* dw.

Weights are stored as ``W[n, m]`` with column m = 0 the bias (the paper's w_n0)
and columns 1..784 the pixel synapses; the bias input is x_0 = 1.

The kernel works on the non-zero pixels of each sample only (MNIST is ~81 % zeros;
a zero pixel neither contributes to z nor receives an update, so this is exact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from circuits.errors import InputError
from circuits.validate import check_choice, check_int, check_real

N_OUT = 10


def njit_cached(*args, **kwargs):
    """numba.njit with an on-disk cache; a read-only install just recompiles."""
    import numba

    def wrap(fn):
        try:
            return numba.njit(*args, cache=True, **kwargs)(fn)
        except Exception:  # pragma: no cover - cache locator unusable: no cache
            return numba.njit(*args, **kwargs)(fn)
    return wrap


@njit_cached(nogil=True)
def _sgd_epoch(W, indptr, indices, values, sumsq_x, labels, order, lam, eta, w_max,
               track_energy, dw0_sq_acc, record, rec_z, rec_y, rec_dw0):
    """One epoch of per-sample SGD over ``order`` (kernel; arrays are updated in place).

    W is stored transposed here, ``W[m, n]`` (785, 10), so the 10 outputs of one
    input are contiguous and their 10 independent sums interleave. z_n is summed
    sequentially in ascending input index (bias first): the rounding is therefore
    the same as :func:`train_numpy_baseline`'s. Returns (w_max, sum over the epoch's
    iterations, n and m of dw_nm^2).
    """
    n_out = W.shape[1]
    z = np.empty(n_out)
    dw0 = np.empty(n_out)
    wm = np.full(n_out, w_max)  # running max |w| per output (branch-free update)
    half = 0.5 * eta * lam
    sumsq_epoch = 0.0
    for k in range(order.shape[0]):
        i = order[k]
        a = indptr[i]
        b = indptr[i + 1]
        for n in range(n_out):
            z[n] = 0.0
        for p in range(a, b):
            row = W[indices[p]]
            v = values[p]
            for n in range(n_out):
                z[n] += row[n] * v
        lab = labels[i]
        s = 0.0
        for n in range(n_out):
            y = 2.0 / (1.0 + np.exp(-lam * z[n])) - 1.0
            target = 1.0 if n == lab else -1.0
            d = half * (target - y) * (1.0 - y * y)
            dw0[n] = d
            if track_energy:
                s += d * d
                dw0_sq_acc[i, n] += d * d
            if record:
                rec_z[k, n] = z[n]
                rec_y[k, n] = y
                rec_dw0[k, n] = d
        if track_energy:
            # sum_m dw_nm^2 = dw_n0^2 * sum_m x_m^2 (x_0 = 1 for the bias): one product
            # per sample and output instead of one per synapse.
            sumsq_epoch += s * sumsq_x[i]
        for p in range(a, b):
            row = W[indices[p]]
            v = values[p]
            for n in range(n_out):
                w = row[n] + dw0[n] * v
                row[n] = w
                wm[n] = max(wm[n], abs(w))
    return wm.max(), sumsq_epoch


@njit_cached(nogil=True)
def predict_groups(W, indptr, indices, values, n_cls):
    """argmax over each group of ``n_cls`` columns of z = W^T x, for every sample: (samples, groups).
    Per column the sum runs in input order; ties go to the first column. W is stored as W[m, n];
    one network is one group (n_cls = its outputs), several side by side are groups of columns."""
    n_samples = indptr.shape[0] - 1
    n_out = W.shape[1]
    n_groups = n_out // n_cls
    out = np.empty((n_samples, n_groups), dtype=np.int64)
    z = np.empty(n_out)
    for i in range(n_samples):
        for n in range(n_out):
            z[n] = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            m = indices[p]
            v = values[p]
            for n in range(n_out):
                z[n] += W[m, n] * v
        for g in range(n_groups):
            base = g * n_cls
            best = 0
            for c in range(1, n_cls):
                if z[base + c] > z[base + best]:
                    best = c
            out[i, g] = best
    return out


@dataclass(frozen=True)
class SparseInputs:
    """Samples with the bias input prepended (x_0 = 1), as CSR over the 785 inputs."""

    indptr: np.ndarray  # (n+1,) int64
    indices: np.ndarray  # int32, input index 0..784 (0 = bias)
    values: np.ndarray  # float64
    sumsq: np.ndarray  # (n,) sum_m x_m^2 including x_0^2 = 1
    n_inputs: int  # 785

    @classmethod
    def from_dense(cls, x: np.ndarray) -> "SparseInputs":
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2:
            raise InputError(f"inputs must be a 2-D array (samples, pixels), got shape {x.shape}")
        xa = np.concatenate([np.ones((x.shape[0], 1)), x], axis=1)
        mask = xa != 0.0
        counts = mask.sum(axis=1)
        indptr = np.zeros(x.shape[0] + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        rows, cols = np.nonzero(mask)  # row-major order: per sample, ascending input index
        return cls(indptr, cols.astype(np.int32), xa[rows, cols].copy(),
                   (xa * xa).sum(axis=1), xa.shape[1])

    @property
    def n_samples(self) -> int:
        return int(self.indptr.shape[0] - 1)


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters (paper defaults) and the deterministic choices."""

    epochs: int = 200
    lam: float = 1.0
    eta: float = 0.1
    init: str = "zeros"  # "zeros" or "normal"
    init_std: float = 0.01  # std of the normal initial weights
    shuffle: bool = False  # False: file order every epoch (the paper)
    seed: int = 0  # seeds the normal init and the shuffling

    def __post_init__(self) -> None:
        check_int("epochs", self.epochs, 1, 100000)
        check_real("lam", self.lam, 0.0, lo_open=True)
        check_real("eta", self.eta, 0.0, lo_open=True)
        check_choice("init", self.init, ("zeros", "normal"))
        check_real("init_std", self.init_std, 0.0, lo_open=True)
        check_int("seed", self.seed, 0)

    def initial_weights(self, n_inputs: int = 785) -> np.ndarray:
        """W0[n, m] (10, n_inputs): zeros, or normal(0, init_std) from ``seed``."""
        if self.init == "zeros":
            return np.zeros((N_OUT, n_inputs))
        rng = np.random.default_rng([self.seed, 0])
        return rng.normal(0.0, self.init_std, size=(N_OUT, n_inputs))

    def epoch_order(self, epoch: int, n_samples: int) -> np.ndarray:
        """Sample order of epoch ``epoch`` (1-based): file order, or a seeded permutation."""
        if not self.shuffle:
            return np.arange(n_samples, dtype=np.int64)
        rng = np.random.default_rng([self.seed, 1, epoch])
        return rng.permutation(n_samples).astype(np.int64)


@dataclass
class EpochRecord:
    """Per-iteration values of one epoch, all 10 outputs: arrays (n_samples, 10)."""

    epoch: int
    order: np.ndarray  # sample index at each iteration
    labels: np.ndarray  # digit of the sample at each iteration
    z: np.ndarray
    y: np.ndarray
    dw0: np.ndarray
    w_start: np.ndarray | None = None  # W[n, m] (10, 785) before the epoch's first update

    @property
    def Y(self) -> np.ndarray:
        return np.where(self.labels[:, None] == np.arange(N_OUT)[None, :], 1.0, -1.0)


@dataclass
class TrainResult:
    config: TrainConfig
    weights: np.ndarray  # final W[n, m] (10, 785); m = 0 is the bias
    w_max: float  # largest |w| over all iterations (and the initial weights)
    train_accuracy: list[float]  # after each epoch, fraction in [0, 1]
    test_accuracy: list[float]
    sumsq_dw_per_epoch: np.ndarray  # (epochs,) sum over iterations, n, m of dw_nm^2
    sumsq_dw_per_synapse: np.ndarray | None  # (10, 785) over the whole run
    records: dict[int, EpochRecord] = field(default_factory=dict)
    n_train: int = 0
    n_test: int = 0
    #: what the read energy needs (cosim.cosimulation.energy.training_energy): per epoch, sum over the
    #: samples and the 10 nodes of sum_m x_m^2 (the bias x_0 = 1 included) and of sum_m x_m^2 w_nm, the
    #: weights taken as the mean of the epoch's first and last (trapezoid: they move during the epoch)
    read_sum_x2: float = 0.0
    read_sum_x2_w_per_epoch: np.ndarray | None = None


def accuracy(weights: np.ndarray, inputs: SparseInputs, labels: np.ndarray) -> float:
    """Fraction of samples whose largest output is their digit."""
    if inputs.n_samples == 0:
        return float("nan")
    W = np.ascontiguousarray(weights.T)
    pred = predict_groups(W, inputs.indptr, inputs.indices, inputs.values, W.shape[1])[:, 0]
    return float(np.mean(pred == labels))


def train(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray | None = None,
          y_test: np.ndarray | None = None, config: TrainConfig = TrainConfig(), *,
          record_epochs: tuple[int, ...] = (), track_energy: bool = True,
          evaluate: bool = True,
          progress: Callable[[int, int, float, float], None] | None = None) -> TrainResult:
    """Train the reference network. ``x`` rows are samples (n, 784) in the scaling used.

    ``record_epochs`` (1-based) keeps z, y and dw_n0 of every iteration of those epochs.
    ``evaluate`` computes train/test accuracy after every epoch.
    """
    y_train = np.asarray(y_train, dtype=np.int64)
    tr = SparseInputs.from_dense(x_train)
    if tr.n_samples != y_train.shape[0] or tr.n_samples == 0:
        raise InputError(f"{tr.n_samples} training samples but {y_train.shape[0]} labels")
    te = None
    if x_test is not None:
        te = SparseInputs.from_dense(x_test)
        y_test = np.asarray(y_test, dtype=np.int64)
        if te.n_inputs != tr.n_inputs or te.n_samples != y_test.shape[0]:
            raise InputError("test inputs/labels do not match the training data")
    for e in record_epochs:
        if not 1 <= e <= config.epochs:
            raise InputError(f"must be in 1..{config.epochs} (the epochs run), got {e}", "record_epochs")

    n = tr.n_samples
    W0 = config.initial_weights(tr.n_inputs)
    Wt = np.ascontiguousarray(W0.T)  # kernel layout W[m, n]
    w_max = float(np.max(np.abs(W0)))
    dw0_sq_acc = np.zeros((n, N_OUT)) if track_energy else np.zeros((1, N_OUT))
    empty = np.zeros((1, N_OUT))
    sumsq = np.zeros(config.epochs)
    train_acc: list[float] = []
    test_acc: list[float] = []
    records: dict[int, EpochRecord] = {}
    x2 = read_x2_per_input(tr)
    x2w = np.zeros(config.epochs)
    for epoch in range(1, config.epochs + 1):
        order = config.epoch_order(epoch, n)
        rec = epoch in record_epochs
        x2w_start = float(np.sum(Wt.T @ x2)) if track_energy else 0.0
        rz, ry, rd = ((np.empty((n, N_OUT)), np.empty((n, N_OUT)), np.empty((n, N_OUT)))
                      if rec else (empty, empty, empty))
        w_start = Wt.T.copy() if rec else None
        w_max, s = _sgd_epoch(Wt, tr.indptr, tr.indices, tr.values, tr.sumsq, y_train, order,
                              float(config.lam), float(config.eta), w_max, track_energy,
                              dw0_sq_acc, rec, rz, ry, rd)
        sumsq[epoch - 1] = s
        if track_energy:
            x2w[epoch - 1] = 0.5 * (x2w_start + float(np.sum(Wt.T @ x2)))
        if rec:
            records[epoch] = EpochRecord(epoch, order, y_train[order], rz, ry, rd, w_start)
        if evaluate:
            train_acc.append(accuracy(Wt.T, tr, y_train))
            test_acc.append(accuracy(Wt.T, te, y_test) if te is not None else float("nan"))
        if progress is not None:
            progress(epoch, config.epochs, train_acc[-1] if evaluate else float("nan"),
                     test_acc[-1] if evaluate else float("nan"))
    per_synapse = None
    if track_energy:
        # sum over iterations of dw_nm^2 = sum_i (sum_epochs dw_n0(i)^2) x_m(i)^2
        xa2 = np.concatenate([np.ones((n, 1)), np.asarray(x_train, dtype=np.float64)], axis=1) ** 2
        per_synapse = dw0_sq_acc.T @ xa2
    return TrainResult(config=config, weights=np.ascontiguousarray(Wt.T), w_max=float(w_max),
                       train_accuracy=train_acc, test_accuracy=test_acc,
                       sumsq_dw_per_epoch=sumsq, sumsq_dw_per_synapse=per_synapse,
                       records=records, n_train=n,
                       n_test=0 if te is None else te.n_samples,
                       read_sum_x2=N_OUT * float(x2.sum()), read_sum_x2_w_per_epoch=x2w if track_energy else None)


def read_x2_per_input(inputs: SparseInputs) -> np.ndarray:
    """(785,) sum over the samples of x_m^2 (m = 0 the bias, x_0 = 1): with a node's weights w,
    w . this is the sum over an epoch of sum_m x_m^2 w_m the read power needs."""
    return np.bincount(inputs.indices, weights=inputs.values * inputs.values, minlength=inputs.n_inputs)


def train_numpy_baseline(x_train: np.ndarray, y_train: np.ndarray,
                         config: TrainConfig = TrainConfig(), *, blas: bool = False
                         ) -> tuple[np.ndarray, float, np.ndarray]:
    """The same equations as a straightforward dense per-sample numpy loop.

    Used by the benchmark (speed baseline) and the tests (agreement). Returns
    (W[n, m], w_max, sumsq_dw_per_epoch).

    Rounding is made identical to the kernel's on purpose: z is summed in input
    order (``np.cumsum`` is sequential; adding the zero products changes nothing)
    and exp is the C library's (``math.exp``, what numba calls; numpy's own SIMD exp
    differs in the last bit for ~5 % of arguments). This matters: at eta = 0.1 the
    paper's SGD is chaotic, a 1e-16 difference grows ~1e4 times per epoch (1e-9
    after 2 epochs, percent level after 4), so ``W @ x`` (BLAS order) or ``np.exp``
    would make the two runs disagree after a few epochs although both are correct.
    With ``blas=True`` the loop uses ``W @ x`` and ``np.exp`` (for timing only).
    """
    xa = np.concatenate([np.ones((len(x_train), 1)), np.asarray(x_train, float)], axis=1)
    Y = np.where(np.asarray(y_train)[:, None] == np.arange(N_OUT)[None, :], 1.0, -1.0)
    W = config.initial_weights(xa.shape[1])
    w_max = float(np.abs(W).max())
    sumsq = np.zeros(config.epochs)
    for epoch in range(1, config.epochs + 1):
        for i in config.epoch_order(epoch, len(xa)):
            x = xa[i]
            if blas:
                z = W @ x
                e = np.exp(-config.lam * z)
            else:
                z = np.cumsum(W * x, axis=1)[:, -1]
                e = np.array([math.exp(-config.lam * zn) for zn in z])
            y = 2.0 / (1.0 + e) - 1.0
            dw0 = 0.5 * config.eta * config.lam * (Y[i] - y) * (1.0 - y * y)
            dw = np.outer(dw0, x)
            W += dw
            w_max = max(w_max, float(np.abs(W).max()))
            sumsq[epoch - 1] += float((dw * dw).sum())
    return W, w_max, sumsq


def console_progress(stream=None, every: int | None = None):
    """A ``progress`` callback reporting "epoch k/N train .. test ..": to ``stream`` when given, else
    to the ``dwcosim.training`` logger (INFO)."""
    from cosim.output.messages import get_logger

    log = get_logger("training")

    def report(epoch: int, total: int, train_acc: float, test_acc: float) -> None:
        step = every or max(1, total // 20)
        if epoch == 1 or epoch == total or epoch % step == 0:
            text = f"epoch {epoch}/{total}"
            if train_acc == train_acc:  # not NaN: accuracies were evaluated
                text += f": train {100 * train_acc:.2f} %"
            if test_acc == test_acc:
                text += f"  test {100 * test_acc:.2f} %"
            if stream is None:
                log.info(text)
            else:
                print(text, file=stream, flush=True)
    return report

