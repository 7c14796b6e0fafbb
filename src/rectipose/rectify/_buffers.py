"""Memory for large result arrays, reused once a result is gone.

A fresh array of hundreds of megabytes is memory the operating system has
never given this process: the first write to each page faults, and the
kernel zeroes the page before handing it over. For the fast path that costs
as much as a third of the rectification itself (writing the results of a
million postures touches 200 MB). So the result arrays of a large batch are
views of buffers leased from this pool; when the last view of a buffer dies,
its lease returns the buffer here, and the next batch of about the same size
writes into memory that is already mapped.

What the pool keeps is bounded: ``RECTIPOSE_KEEP_MIB`` mebibytes (read at
import; default 1024; 0 keeps nothing) in at most ``MAX_KEPT`` buffers, the oldest dropped
first; :func:`release_memory` empties it. Each result array has a buffer of
its own, so keeping one field of a result keeps only that field's memory. A
buffer serves requests from 80 % of its size up. Arrays from the pool are
ordinary writeable NumPy arrays, 64-byte aligned, that do not own their data
(``arr.base`` holds the lease). Each process has its own pool (a child made
by ``fork`` starts with an empty one).
"""

from __future__ import annotations

import math
import os
import threading
from collections import OrderedDict

import numpy as np

#: Smaller arrays come from NumPy directly (the C allocator reuses small blocks itself).
MIN_BYTES = 4 << 20
#: At most this many free buffers are kept.
MAX_KEPT = 16
#: Alignment of the arrays handed out, bytes (a cache line; one 512-bit vector).
ALIGN = 64


def _keep_limit() -> int:
    """Bytes of free memory the pool may keep: ``RECTIPOSE_KEEP_MIB`` (default 1024) MiB."""
    value = os.environ.get("RECTIPOSE_KEEP_MIB", "1024")
    try:
        return max(0, int(float(value) * (1 << 20)))
    except ValueError:
        return 1 << 30


MAX_KEPT_BYTES = _keep_limit()

_lock = threading.Lock()
_free: OrderedDict[int, np.ndarray] = OrderedDict()  # id -> buffer, oldest first
_kept = 0


class _Lease:
    """Shows ``nbytes`` of a pooled buffer to NumPy (``__array_interface__``); returns it when collected."""

    __slots__ = ("buffer", "__array_interface__", "__weakref__")

    def __init__(self, buffer: np.ndarray, nbytes: int) -> None:
        self.buffer = buffer
        start = buffer.ctypes.data
        self.__array_interface__ = {
            "data": (start + (-start) % ALIGN, False),
            "shape": (nbytes,),
            "typestr": "|u1",
            "version": 3,
        }

    def __del__(self) -> None:
        try:
            _give_back(self.buffer)
        except Exception:  # pragma: no cover - interpreter shutdown: the memory is freed anyway
            pass


def _capacity(buffer: np.ndarray) -> int:
    return buffer.nbytes - ALIGN


def _take(nbytes: int) -> np.ndarray | None:
    """The smallest free buffer that holds ``nbytes`` and is at most 1.25 times that."""
    global _kept
    with _lock:
        best = None
        for key, buf in _free.items():
            room = _capacity(buf)
            if nbytes <= room <= 1.25 * nbytes and (best is None or room < _capacity(_free[best])):
                best = key
        if best is None:
            return None
        buf = _free.pop(best)
        _kept -= buf.nbytes
        return buf


def _give_back(buffer: np.ndarray) -> None:
    """Keep ``buffer`` for reuse if there is room (never waits: this runs from ``__del__``)."""
    global _kept
    if buffer.nbytes > MAX_KEPT_BYTES or not _lock.acquire(blocking=False):
        return
    try:
        while _free and (_kept + buffer.nbytes > MAX_KEPT_BYTES or len(_free) >= MAX_KEPT):
            _, old = _free.popitem(last=False)
            _kept -= old.nbytes
        _free[id(buffer)] = buffer
        _kept += buffer.nbytes
    finally:
        _lock.release()


def empty(shape: tuple[int, ...], dtype: type | np.dtype = float) -> np.ndarray:
    """An uninitialised C-contiguous array, from the pool when it is large.

    Parameters
    ----------
    shape : tuple of int
        Shape of the array.
    dtype : data-type, default float
        Its element type.

    Returns
    -------
    ndarray, shape ``shape``
        Owns its data if smaller than ``MIN_BYTES``, else a view of a pooled buffer.
    """
    dtype = np.dtype(dtype)
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes < MIN_BYTES:
        return np.empty(shape, dtype)
    buffer = _take(nbytes)
    if buffer is None:
        buffer = np.empty(nbytes + ALIGN, dtype=np.uint8)
    return np.asarray(_Lease(buffer, nbytes)).view(dtype).reshape(shape)


def kept_bytes() -> int:
    """Bytes of free memory the pool holds now."""
    return _kept


def release_memory() -> None:
    """Drop the memory kept for reuse by large results.

    rectipose keeps the buffers of large result arrays (4 MiB and more) once
    nothing refers to them any more, up to ``RECTIPOSE_KEEP_MIB`` (default
    1024) MiB in all, so that the next batch of about the same size does not
    pay for fresh memory; this drops them (the C allocator returns large
    blocks to the operating system). Memory still in use by results is not
    affected.
    """
    global _kept
    with _lock:
        _free.clear()
        _kept = 0


def _after_fork() -> None:
    """A forked child starts with an empty pool and a free lock (another thread may have held it)."""
    global _lock, _kept
    _lock = threading.Lock()
    _free.clear()
    _kept = 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork)
