"""The fast path's promise under ill-conditioned covariances (condition numbers 1 .. 1e12).

Up to ``fast.COND_LIMIT[method]`` the compiled kernels agree with the NumPy
reference to 1e-10 rad (``test_fast.assert_same``); above it the call runs on
the reference itself, so the answers are identical.
"""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_fast import assert_same

from rectipose import models, rectify
from rectipose.rectify import fast

pytest.importorskip("numba")

REACH = models.seated_reach()
N = 60


def covariance_with(cond, seed, pattern):
    """A 7x7 covariance with condition number ``cond``: eigenvalues spread evenly, one small, or diagonal."""
    rng = np.random.default_rng(seed)
    if pattern == "spread":
        ev = np.geomspace(1.0, 1.0 / cond, 7)
    elif pattern == "one small":
        ev = np.r_[np.ones(6), 1.0 / cond]
    else:
        ev = np.r_[1.0, 1.0 / cond, 10.0 ** rng.uniform(-np.log10(cond), 0.0, 5)]
    scale = np.deg2rad(rng.uniform(0.5, 5.0)) ** 2
    if pattern == "diagonal":
        return np.diag(rng.permutation(ev)) * scale
    q, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    return (q * ev) @ q.T * scale


def predictions(seed):
    rng = np.random.default_rng(seed + 1)
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + 0.1 * rng.normal(size=(N, 7))
    return true + np.deg2rad(2.0) * rng.normal(size=(N, 7)), REACH.forward(true)[:, -1]


@given(
    log_cond=st.floats(0.0, 12.0),
    seed=st.integers(0, 2**31),
    pattern=st.sampled_from(["spread", "one small", "diagonal"]),
    method=st.sampled_from(["paper", "exact"]),
)
def test_fast_path_agrees_to_1e10_or_hands_the_covariance_to_the_reference(log_cond, seed, pattern, method):
    cov = covariance_with(10.0**log_cond, seed, pattern)
    pred, target = predictions(seed)
    got = rectify(REACH, pred, target, cov, method=method, backend="numba")
    ref = rectify(REACH, pred, target, cov, method=method, backend="numpy")
    entry = fast._covariance(cov, 7)
    cond = entry.cond
    # over the directions the factor keeps: those with a variance above 1e-12 of the largest (at a
    # condition number of 1e12 rounding decides whether the smallest is kept)
    ev = np.linalg.eigvalsh(cov)
    rank = entry.factor.shape[1]
    assert rank == 7 or (rank == 6 and ev[0] < 1.001e-12 * ev[-1])
    assert cond == pytest.approx(ev[-1] / ev[7 - rank], rel=1e-3)
    if cond <= fast.COND_LIMIT[method]:
        assert_same(got, ref, REACH.scale)
    else:
        assert got._extra.get("backend") is None
        for name in ("theta", "points", "converged", "iterations", "residual", "distance", "status"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)


def test_the_reported_case_condition_1e12_full_covariance(monkeypatch):
    """The issue's case: a full covariance with condition number 1e12, answered by the reference alone.

    Forced through the kernels (no limit), the same call differs from the
    reference by more than the promised 1e-10 rad: that is what the limit is for.
    """
    cov = covariance_with(1e12, 0, "spread")
    rng = np.random.default_rng(1)
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + 0.1 * rng.normal(size=(300, 7))
    pred, target = true + np.deg2rad(2.0) * rng.normal(size=(300, 7)), REACH.forward(true)[:, -1]
    got = rectify(REACH, pred, target, cov, backend="numba")
    ref = rectify(REACH, pred, target, cov, backend="numpy")
    np.testing.assert_array_equal(got.theta, ref.theta)
    np.testing.assert_array_equal(got.status, ref.status)
    monkeypatch.setitem(fast.COND_LIMIT, "paper", np.inf)
    forced = rectify(REACH, pred, target, cov, backend="numba")
    assert forced._extra["backend"] == "numba"
    assert np.abs(forced.theta - ref.theta)[ref.converged].max() > 1e-10


def test_locked_angles_do_not_count_as_ill_conditioned():
    """Zero variances (locked angles) are left out of the condition number."""
    sd = np.deg2rad([1.0, 0.0, 2.0, 2.0, 0.0, 3.0, 3.0])
    entry = fast._covariance(np.diag(sd**2), 7)
    assert entry.cond == pytest.approx(9.0)
    pred, target = predictions(0)
    assert rectify(REACH, pred, target, np.diag(sd**2), backend="numba")._extra["backend"] == "numba"
