"""numba kernels of circuit-in-the-loop training (:mod:`cosim.circuit_training.loop`).

One epoch of the 784 x 10 network with the extracted circuit behaviour and the device law,
dense (:func:`hw_epoch`) or lazy (:func:`hw_epoch_lazy`: a zero input's constant write is
caught up only when the synapse is read), and the per-device write (:func:`device_write_many`).
Weight units throughout: w = (C - C_parallel)/scale(w_max).
"""

from __future__ import annotations

import numpy as np

from cosim.training.reference import njit_cached

#: Gaps (samples since a synapse was last written explicitly) up to this are replayed pulse by pulse.
REPLAY_MAX = 8


@njit_cached(nogil=True, inline="always")
def _device_step(w, d, lo, hi, lvl, n_states, asym, nu, s_c):
    """One pulse on one device (weight units), the law of cosim.devices.synapse, in its order."""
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


@njit_cached(nogil=True, inline="always")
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


@njit_cached(nogil=True, inline="always")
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


@njit_cached(nogil=True, inline="always")
def _add_z_noise(z, s_z):
    """The column's read noise in units of z: z_n += s_z[n] xi (no draw where s_z[n] is 0, so a
    noiseless run's generator sequence, and result, is unchanged)."""
    for n in range(z.shape[0]):
        if s_z[n] != 0.0:
            z[n] += s_z[n] * np.random.standard_normal()


@njit_cached(nogil=True, inline="always")
def _grid_index(zn, z0, inv_dz, nz):
    """(cell j, fraction f) of zn on the uniform z grid of the extracted tables, clamped."""
    q = (zn - z0) * inv_dz
    if q <= 0.0:
        return 0, 0.0
    if q >= nz - 1:
        return nz - 2, 1.0
    j = int(q)
    return j, q - j


@njit_cached(nogil=True, inline="always")
def _lerp(T, n, j, f, yt, col):
    """Output node n's table T[n] (n_z, 2, 4) at cell j, fraction f, target yt, column col."""
    return T[n, j, yt, col] + f * (T[n, j + 1, yt, col] - T[n, j, yt, col])


@njit_cached(nogil=True)
def seed_kernel_rng(seed):
    np.random.seed(seed)


@njit_cached(nogil=True)
def hw_epoch(W, LO, HI, LVL, GAIN, indptr, indices, values, sumsq_x, labels, order, lam, eta,
              circ, z0, inv_dz, T, dev_ideal, n_states, asym, nu, s_c, s_r, cpw, s_z, xbuf, ESYN):
    """One epoch (arrays updated in place). W, LO, HI, LVL, GAIN are (785, 10), W[m, n].
    s_z (n_samples, 10): the column read noise per sample and node in units of z (:func:`_add_z_noise`,
    row i for sample i; zeros: none).

    ESYN (785, 10) accumulates dw^2 per synapse. Returns (sum of dw^2 written this epoch,
    number of pulses clipped at an edge)."""
    n_in = W.shape[0]
    n_out = W.shape[1]
    nz = T.shape[1]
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
        _add_z_noise(z, s_z[i])
        lab = labels[i]
        s = 0.0
        for n in range(n_out):
            yt = 1 if n == lab else 0
            if circ:
                j, f = _grid_index(z[n], z0, inv_dz, nz)
                dwb[n] = _lerp(T, n, j, f, yt, 0)
                c0[n] = _lerp(T, n, j, f, yt, 1)
                c1[n] = _lerp(T, n, j, f, yt, 2)
                c2[n] = _lerp(T, n, j, f, yt, 3)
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


@njit_cached(nogil=True, inline="always")
def _range_max(MX, lg, L, R, n):
    l = lg[R - L + 1]
    return max(MX[l, R, n], MX[l, L + (1 << l) - 1, n])


@njit_cached(nogil=True, inline="always")
def _range_min(MN, lg, L, R, n):
    l = lg[R - L + 1]
    return min(MN[l, R, n], MN[l, L + (1 << l) - 1, n])


@njit_cached(nogil=True, inline="always")
def _catch_up(W, LO, HI, ESYN, m, a, b, C0, P, Q, MX, MN, lg, RMX, RMN, CLIP):
    """Apply the zero-input offset writes of samples a..b-1 to synapses (m, all n).

    Each is w <- clip(w + c0_n(k), lo, hi). Their composition is the clamp-shift map
    w -> min(max(w + S, A), B), S = P[b] - P[a], A = P[b] + lo - min P[a+1..b],
    B = P[b] + hi - max P[a+1..b], valid while the partial sums' range is below hi - lo
    (then only one bound can act); otherwise the pulses are replayed one by one.
    Adds to CLIP[n] the number of (synapse, interval) pairs where a bound acted."""
    if b <= a:
        return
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
                    CLIP[n] += 1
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
                CLIP[n] += 1
            elif v > B:
                v = B
                CLIP[n] += 1
            row[n] = v
        else:
            for k in range(a, b):
                w = min(max(w + C0[k, n], lo), hi)
            row[n] = w
            CLIP[n] += 1


@njit_cached(nogil=True)
def hw_epoch_lazy(W, LO, HI, indptr, indices, values, labels, order, z0, inv_dz, T, s_r, cpw, s_z,
                   ESYN, C0, P, Q, MX, MN, lg, last, n_cls, sums, clips):
    """Circuits with hard-bound devices: as :func:`hw_epoch` (circ, dev_ideal) but the
    offset writes on zero inputs (the same c0_n(k) on every such synapse of output n) are
    applied lazily, when the synapse is next read or at the end of the epoch. Same result
    up to rounding (the offset sum is added at once); tests check against the dense kernel.

    Several networks at once: the columns are groups of ``n_cls`` output nodes (one network,
    e.g. one chip, each; column n is class n % n_cls of group n // n_cls), trained on the same
    samples in the same order. Nothing in a column's arithmetic depends on another column, so
    each group's weights are bit for bit those of training it alone (without read noise: with
    s_r > 0 or s_z non-zero the groups would share one generator's draws). s_z (n_samples, n_out): the
    column read noise per sample and column in units of z, as :func:`hw_epoch`'s. Fills sums[g], the sum of dw^2
    written this epoch (from ESYN's growth), and clips[g], the pulses that hit an edge."""
    n_in = W.shape[0]
    n_out = W.shape[1]
    nz = T.shape[1]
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
    CLIP = np.zeros(n_out, dtype=np.int64)  # pulses clipped, per column (a branch-free count: vectorises)
    ESYN0 = ESYN.copy()
    cls = np.arange(n_out) % n_cls
    n_groups = n_out // n_cls
    for g in range(n_groups):
        clips[g] = 0
    for k in range(N):
        i = order[k]
        a = indptr[i]
        b = indptr[i + 1]
        for p in range(a, b):
            m = indices[p]
            _catch_up(W, LO, HI, ESYN, m, last[m], k, C0, P, Q, MX, MN, lg, RMX, RMN, CLIP)
            last[m] = k
        _read_z(W, indices, values, a, b, z, s_r, cpw)
        _add_z_noise(z, s_z[i])
        lab = labels[i]
        for n in range(n_out):
            yt = 1 if cls[n] == lab else 0
            j, f = _grid_index(z[n], z0, inv_dz, nz)
            dwb[n] = _lerp(T, n, j, f, yt, 0)
            c = _lerp(T, n, j, f, yt, 1)
            c1[n] = _lerp(T, n, j, f, yt, 2)
            c2[n] = _lerp(T, n, j, f, yt, 3)
            C0[k, n] = c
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
                ESYN[m, n] += dw * dw
                w = row[n] + dw
                wc = min(max(w, LO[m, n]), HI[m, n])
                CLIP[n] += wc != w
                row[n] = wc
            last[m] = k + 1
        # every other synapse gets c0_n(k): recorded in the prefix sums and range tables;
        # the explicitly written ones skip sample k because last[m] = k + 1.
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
        _catch_up(W, LO, HI, ESYN, m, last[m], N, C0, P, Q, MX, MN, lg, RMX, RMN, CLIP)
    for g in range(n_groups):
        sums[g] = 0.0
    for m in range(n_in):  # every synapse is caught up: ESYN's growth is this epoch's dw^2
        for n in range(n_out):
            sums[n // n_cls] += ESYN[m, n] - ESYN0[m, n]
    for n in range(n_out):
        clips[n // n_cls] += CLIP[n]


@njit_cached(nogil=True)
def device_write_many(W, D, LO, HI, LVL, GAIN, n_states, asym, nu, s_c):
    """Apply one pulse of weight change D to every device (tests: against cosim.devices.synapse)."""
    for m in range(W.shape[0]):
        for n in range(W.shape[1]):
            W[m, n] = _device_step(W[m, n], D[m, n] * GAIN[m, n], LO[m, n], HI[m, n], LVL[m, n],
                                   n_states, asym, nu, s_c)
