"""BufferedFunction: a CasADi function evaluated through bound NumPy buffers, bit for bit the
plain call."""

from __future__ import annotations

import pickle

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.nmpc.buffered import BufferedFunction


def _fn() -> ca.Function:
    """A vector, a scalar and a matrix in; a vector and a matrix out (the NMPC's step and tray
    path have these shapes)."""
    x, h, X = ca.SX.sym("x", 4), ca.SX.sym("h"), ca.SX.sym("X", 3, 5)
    y = ca.sin(x) * h + ca.vertcat(ca.sum2(X), 0.0) ** 2
    Z = ca.cos(X.T) @ ca.DM([[1.0, 2.0], [0.5, -1.0], [3.0, 0.25]])
    return ca.Function("f", [x, h, X], [y, Z])


def test_the_buffered_call_gives_the_plain_call_s_numbers():
    f = _fn()
    g = BufferedFunction(f)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, h, X = rng.normal(size=4), float(rng.normal()), rng.normal(size=(3, 5))
        y, Z = g(x, h, X.T)  # a matrix input as its transpose, laid out row by row
        y_ref, Z_ref = (np.asarray(v) for v in f(x, h, X))
        np.testing.assert_array_equal(y, y_ref.reshape(-1))
        np.testing.assert_array_equal(Z, Z_ref)
        assert y.shape == (4,) and Z.shape == (5, 2)


def test_each_result_is_its_own_array_and_a_pickled_copy_binds_its_own_buffers():
    g = BufferedFunction(_fn())
    X = np.ones((5, 3))
    y1, _ = g(np.zeros(4), 1.0, X)
    y2, _ = g(np.ones(4), 2.0, X)
    assert not np.array_equal(y1, y2)  # the first result was not overwritten by the second call
    copy = pickle.loads(pickle.dumps(g))
    for a, b in zip(copy(np.ones(4), 2.0, X), g(np.ones(4), 2.0, X), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_sparse_output_is_refused():
    x = ca.SX.sym("x", 2)
    f = ca.Function("sparse", [x], [ca.diag(x)])
    with pytest.raises(ValueError, match="dense"):
        BufferedFunction(f)
