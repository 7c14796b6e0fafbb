"""Large result arrays reuse the memory of results that are gone, within stated bounds."""

import gc

import numpy as np
import pytest

import rectipose
from rectipose import models
from rectipose.rectify import _buffers

MIB = 1 << 20


@pytest.fixture(autouse=True)
def empty_pool():
    rectipose.release_memory()
    yield
    rectipose.release_memory()


def test_arrays_are_ordinary_writeable_arrays():
    a = _buffers.empty((1000, 700))  # 5.6 MB: pooled
    assert a.shape == (1000, 700) and a.dtype == np.float64
    assert a.flags.c_contiguous and a.flags.writeable and not a.flags.owndata
    a[:] = 1.5
    assert a.sum() == 1.5 * a.size
    small = _buffers.empty((10, 3), np.int64)
    assert small.flags.owndata and small.dtype == np.int64


def test_memory_comes_back_when_the_last_view_is_gone():
    a = _buffers.empty((4 * MIB // 8,))
    address = a.ctypes.data
    view = a[10:20]
    del a
    gc.collect()
    assert _buffers.kept_bytes() == 0  # a view still holds it
    del view
    assert _buffers.kept_bytes() == 4 * MIB
    b = _buffers.empty((MIB // 2, 2), np.int32)  # same size, other shape and type
    assert b.ctypes.data == address
    assert _buffers.kept_bytes() == 0
    c = _buffers.empty((4 * MIB // 8,))  # the buffer is leased: a new one
    assert c.ctypes.data != address


def test_what_is_kept_is_bounded(monkeypatch):
    monkeypatch.setattr(_buffers, "MAX_KEPT_BYTES", 10 * MIB)
    monkeypatch.setattr(_buffers, "MAX_KEPT", 3)
    arrays = [_buffers.empty((4 * MIB,), np.uint8) for _ in range(4)]
    del arrays
    assert _buffers.kept_bytes() == 8 * MIB  # two of 4 MiB fit under 10 MiB
    arrays = [_buffers.empty((MIB * 4 + 8 * k,), np.uint8) for k in range(1, 4)]
    big = _buffers.empty((11 * MIB,), np.uint8)
    del arrays, big
    assert _buffers.kept_bytes() <= 10 * MIB and len(_buffers._free) <= 3
    rectipose.release_memory()
    assert _buffers.kept_bytes() == 0


def test_a_result_kept_in_part_keeps_only_that_part():
    linkage = models.seated_reach()
    rng = np.random.default_rng(0)
    n = 200_000  # theta 11 MB, points 24 MB: pooled
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + 0.1 * rng.normal(size=(n, 7))
    pred = true + np.deg2rad(2.0) * rng.standard_normal((n, 7))
    target = linkage.forward(true)[:, -1]
    first = rectipose.rectify(linkage, pred, target)
    expected = {name: getattr(first, name).copy() for name in ("theta", "points", "residual", "iterations")}
    theta = first.theta
    del first
    gc.collect()
    assert _buffers.kept_bytes() >= n * linkage.n_points * 3 * 8  # the points' buffer came back
    assert _buffers.kept_bytes() < n * (linkage.n_points * 3 + 7) * 8  # the angles' did not
    # a second batch writes into the reused memory: its answers are its own, not the first batch's
    second = rectipose.rectify(linkage, pred[::-1].copy(), target[::-1].copy())
    for name, value in expected.items():
        np.testing.assert_array_equal(getattr(second, name), value[::-1], err_msg=name)
    np.testing.assert_array_equal(theta, expected["theta"])
