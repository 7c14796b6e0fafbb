"""Large result arrays reuse the memory of results that are gone, within stated bounds."""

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


def test_arrays_are_ordinary_aligned_writeable_arrays():
    a = _buffers.empty((1000, 700))  # 5.6 MB: pooled
    assert a.shape == (1000, 700) and a.dtype == np.float64
    assert a.flags.c_contiguous and a.flags.writeable and a.flags.aligned and not a.flags.owndata
    assert a.ctypes.data % _buffers.ALIGN == 0
    a[:] = 1.5
    assert a.sum() == 1.5 * a.size
    small = _buffers.empty((10, 3), np.int64)
    assert small.flags.owndata and small.dtype == np.int64


def test_memory_comes_back_when_the_last_view_is_gone():
    a = _buffers.empty((8 * MIB // 8,))
    address = a.ctypes.data
    view = a[10:20]
    del a
    assert _buffers.kept_bytes() == 0  # a view still holds it
    del view
    assert _buffers.kept_bytes() == 8 * MIB + _buffers.ALIGN
    b = _buffers.empty((MIB, 2), np.int32)  # same size, other shape and type
    assert b.ctypes.data == address
    assert _buffers.kept_bytes() == 0
    c = _buffers.empty((8 * MIB // 8,))  # the buffer is leased: a new one
    assert c.ctypes.data != address
    del c
    d = _buffers.empty((int(0.9 * 8 * MIB),), np.uint8)  # a little smaller: served by it
    assert _buffers.kept_bytes() == 0
    del d
    e = _buffers.empty((int(0.7 * 8 * MIB),), np.uint8)  # much smaller: a buffer of its own
    assert _buffers.kept_bytes() == 8 * MIB + _buffers.ALIGN
    del e, b


def test_what_is_kept_is_bounded_and_the_oldest_goes_first(monkeypatch):
    monkeypatch.setattr(_buffers, "MAX_KEPT_BYTES", 10 * MIB + 4 * _buffers.ALIGN)
    monkeypatch.setattr(_buffers, "MAX_KEPT", 3)
    arrays = [_buffers.empty((4 * MIB + k * 4096,), np.uint8) for k in range(4)]
    ids = [id(a.base.base.buffer) for a in arrays]
    while arrays:  # freed in order: two of about 4 MiB fit, the first two are dropped
        arrays.pop(0)
    assert list(_buffers._free) == ids[2:]
    assert _buffers.kept_bytes() == 8 * MIB + 5 * 4096 + 2 * _buffers.ALIGN
    small = [_buffers.empty((5 * MIB + k,), np.uint8) for k in range(3)]
    big = _buffers.empty((11 * MIB,), np.uint8)  # larger than what may be kept
    del small, big
    assert _buffers.kept_bytes() <= 10 * MIB + 4 * _buffers.ALIGN and len(_buffers._free) <= 3
    rectipose.release_memory()
    assert _buffers.kept_bytes() == 0 and not _buffers._free


def test_nothing_is_kept_where_the_limit_is_zero(monkeypatch):
    monkeypatch.setattr(_buffers, "MAX_KEPT_BYTES", 0)
    a = _buffers.empty((MIB,))
    del a
    assert _buffers.kept_bytes() == 0


def test_a_buffer_given_back_while_the_pool_is_busy_is_dropped_without_waiting():
    a = _buffers.empty((MIB,))
    with _buffers._lock:  # as when collection runs inside a pool operation
        del a
    assert _buffers.kept_bytes() == 0


def test_a_forked_child_starts_with_an_empty_pool_and_a_free_lock():
    a = _buffers.empty((MIB,))
    del a
    assert _buffers.kept_bytes() > 0
    lock = _buffers._lock
    lock.acquire()  # held by "another thread" at the fork
    try:
        _buffers._after_fork()
        assert _buffers.kept_bytes() == 0 and not _buffers._free
        assert _buffers._lock.acquire(blocking=False)
        _buffers._lock.release()
    finally:
        lock.release()


def test_a_result_kept_in_part_keeps_only_that_part(monkeypatch):
    # the generic kernel (a generated one, compiled or not, would be another test's subject)
    monkeypatch.setenv("RECTIPOSE_SPECIALISE", "0")
    linkage = models.seated_reach()
    rng = np.random.default_rng(0)
    n = 80_003  # theta 4.5 MB, points 15 MB: pooled, the 1-D fields not; not a whole number of kernel blocks
    assert n * 7 * 8 >= _buffers.MIN_BYTES > n * 8
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + 0.1 * rng.normal(size=(n, 7))
    pred = true + np.deg2rad(2.0) * rng.standard_normal((n, 7))
    target = linkage.forward(true)[:, -1]
    first = rectipose.rectify(linkage, pred, target, backend="numba")
    expected = {name: getattr(first, name).copy() for name in ("theta", "points", "residual", "iterations")}
    theta, points_address = first.theta, first.points.ctypes.data
    del first
    points_bytes = n * linkage.n_points * 3 * 8
    assert points_bytes <= _buffers.kept_bytes() < points_bytes + 2 * _buffers.ALIGN  # the angles' stays
    # a second batch writes into the reused memory: its answers are its own, not the first batch's
    second = rectipose.rectify(linkage, pred[::-1].copy(), target[::-1].copy(), backend="numba")
    assert second.points.ctypes.data == points_address
    assert _buffers.kept_bytes() == 0
    for name, value in expected.items():
        np.testing.assert_array_equal(getattr(second, name), value[::-1], err_msg=name)
    np.testing.assert_array_equal(theta, expected["theta"])


@pytest.mark.parametrize(
    ("value", "limit"), [("0", 0), ("512", 512 * MIB), ("0.5", MIB // 2), ("many", 1 << 30)]
)
def test_the_limit_comes_from_the_environment(monkeypatch, value, limit):
    monkeypatch.setenv("RECTIPOSE_KEEP_MIB", value)
    assert _buffers._keep_limit() == limit
