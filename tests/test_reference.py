"""The SGD reference: gradient (eq. 11), exactness vs the numpy loop, determinism, MNIST run."""

from __future__ import annotations

import numpy as np
import pytest

from _mnist import mnist_dir, synthetic_images
from circuits.errors import InputError
from cosim.training.reference import TrainConfig, train, train_numpy_baseline


def _data(n_per_digit=6, seed=0):
    rng = np.random.default_rng(seed)
    labels = rng.permutation(np.repeat(np.arange(10), n_per_digit))
    x = synthetic_images(labels, seed + 1).reshape(labels.size, -1) / 255.0
    return x, labels


def _f(z, lam):
    return 2.0 / (1.0 + np.exp(-lam * z)) - 1.0


def test_update_is_minus_eta_times_the_finite_difference_gradient():
    """dw_nm of eqs 11-12 equals -eta d(eps_n)/d(w_nm) (the update descends the error)."""
    x, labels = _data(1)
    x1, lab = x[:1], labels[:1]
    for lam in (1.0, 2.5):
        config = TrainConfig(epochs=1, lam=lam, eta=0.1, init="normal", init_std=0.05, seed=3)
        W0 = config.initial_weights()
        dW = train(x1, lab, config=config, evaluate=False).weights - W0
        xa = np.concatenate([[1.0], x1[0]])
        Y = np.where(np.arange(10) == lab[0], 1.0, -1.0)

        def eps(W):
            return 0.5 * (Y - _f(W @ xa, lam)) ** 2  # eq. 10, one value per output

        h = 1e-6
        for m in [0] + list(np.flatnonzero(xa)[1:6]) + [int(np.flatnonzero(xa == 0)[0])]:
            E = np.zeros_like(W0)
            E[:, m] = h
            grad = (eps(W0 + E) - eps(W0 - E)) / (2 * h)  # d eps_n / d w_nm, n = 0..9
            np.testing.assert_allclose(dW[:, m], -config.eta * grad, rtol=1e-6, atol=1e-12)
        # and the error goes down for a small step
        small = TrainConfig(epochs=1, lam=lam, eta=1e-3, init="normal", init_std=0.05, seed=3)
        W1 = train(x1, lab, config=small, evaluate=False).weights
        assert np.all(eps(W1) < eps(W0))


@pytest.mark.parametrize("config", [
    TrainConfig(epochs=3),
    TrainConfig(epochs=2, init="normal", seed=5, shuffle=True, lam=1.7, eta=0.3),
])
def test_kernel_equals_the_numpy_loop(config):
    x, labels = _data()
    result = train(x, labels, config=config, evaluate=False)
    W, w_max, sumsq = train_numpy_baseline(x, labels, config)
    np.testing.assert_array_equal(result.weights, W)  # same rounding, bit for bit
    assert result.w_max == w_max
    np.testing.assert_allclose(result.sumsq_dw_per_epoch, sumsq, rtol=1e-12)
    # energy identity: per-synapse sums add up to the per-epoch sums
    assert result.sumsq_dw_per_synapse.shape == (10, 785)
    np.testing.assert_allclose(result.sumsq_dw_per_synapse.sum(), sumsq.sum(), rtol=1e-12)


def test_w_max_is_the_largest_weight_at_any_iteration():
    x, labels = _data()
    config = TrainConfig(epochs=2)
    W = config.initial_weights()
    xa = np.concatenate([np.ones((len(x), 1)), x], axis=1)
    seen = 0.0
    result = train(x, labels, config=config, record_epochs=(1, 2), evaluate=False)
    for epoch in (1, 2):
        rec = result.records[epoch]
        for k, i in enumerate(rec.order):
            np.testing.assert_allclose(rec.z[k], W @ xa[i], rtol=1e-12, atol=1e-14)
            W = W + np.outer(rec.dw0[k], xa[i])
            seen = max(seen, np.abs(W).max())
    np.testing.assert_allclose(result.weights, W, rtol=1e-12, atol=1e-14)
    assert result.w_max == pytest.approx(seen, rel=1e-12)
    assert result.w_max > np.abs(result.weights).max() * 0.999


def test_records_follow_eqs_2_and_11():
    x, labels = _data()
    config = TrainConfig(epochs=1, lam=1.3, eta=0.2)
    rec = train(x, labels, config=config, record_epochs=(1,), evaluate=False).records[1]
    np.testing.assert_allclose(rec.y, _f(rec.z, 1.3), rtol=1e-13, atol=1e-15)
    assert set(np.unique(rec.Y)) == {-1.0, 1.0} and np.all(rec.Y.sum(axis=1) == -8)
    np.testing.assert_allclose(rec.dw0, 0.5 * 0.2 * 1.3 * (rec.Y - rec.y) * (1 - rec.y ** 2),
                               rtol=1e-13, atol=1e-16)


def test_deterministic_and_seeded():
    x, labels = _data()
    a = train(x, labels, x, labels, TrainConfig(epochs=3))
    b = train(x, labels, x, labels, TrainConfig(epochs=3))
    np.testing.assert_array_equal(a.weights, b.weights)
    assert a.train_accuracy == b.train_accuracy and a.w_max == b.w_max
    s1 = train(x, labels, config=TrainConfig(epochs=2, shuffle=True, init="normal", seed=1),
               evaluate=False)
    s2 = train(x, labels, config=TrainConfig(epochs=2, shuffle=True, init="normal", seed=1),
               evaluate=False)
    s3 = train(x, labels, config=TrainConfig(epochs=2, shuffle=True, init="normal", seed=2),
               evaluate=False)
    np.testing.assert_array_equal(s1.weights, s2.weights)
    assert not np.array_equal(s1.weights, s3.weights)


def test_learns_the_synthetic_digits():
    x, labels = _data(10)
    result = train(x, labels, x, labels, TrainConfig(epochs=5))
    assert len(result.train_accuracy) == 5 and result.train_accuracy[-1] > 0.9


def test_bad_configuration_is_an_input_error():
    x, labels = _data(1)
    for bad in (dict(epochs=0), dict(eta=-1.0), dict(lam=0.0), dict(init="ones"),
                dict(seed=-1), dict(init_std=0.0), dict(eta=float("nan")), dict(epochs=2.0)):
        with pytest.raises(InputError) as exc:
            TrainConfig(**bad)
        assert exc.value.field == next(iter(bad))  # the message names the field, the CLI its flag
    with pytest.raises(InputError, match="^record_epochs: "):
        train(x, labels, config=TrainConfig(epochs=2), record_epochs=(3,))
    with pytest.raises(InputError):
        train(x, labels[:-1])


def test_mnist_two_epochs_paper_setup():
    from cosim.training.mnist import load_dataset

    data = load_dataset(mnist_dir())
    assert data.n_train == 5000 and data.n_test == 10000
    assert np.array_equal(np.bincount(data.y_train), np.full(10, 500))
    config = TrainConfig(epochs=2)
    result = train(data.x_train, data.y_train, data.x_test, data.y_test, config)
    assert result.n_train == 5000 and result.n_test == 10000
    assert 0.6 < result.train_accuracy[0] < 0.8 and 0.7 < result.train_accuracy[1] < 0.9
    assert 0.55 < result.test_accuracy[1] < 0.9
    W, w_max, sumsq = train_numpy_baseline(data.x_train, data.y_train, config)
    np.testing.assert_array_equal(result.weights, W)
    assert result.w_max == w_max
