"""Memory for large result arrays, reused once a result is gone.

A fresh array of hundreds of megabytes is memory the operating system has
never given this process: the first write to each page faults, and the
kernel zeroes the page before handing it over. For the fast path that costs
about as much as a third of the rectification itself (writing the results of
a million postures touches 200 MB). So the result arrays of a large batch are
views of buffers leased from this pool; when the last view of a buffer dies,
its lease returns the buffer here, and the next batch of the same size writes
into memory that is already mapped.

What the pool keeps is bounded (``MAX_KEPT_BYTES``, ``MAX_KEPT`` buffers,
the oldest dropped first) and :func:`release_memory` empties it. Each result array
has a buffer of its own, so keeping one field of a result keeps only that
field's memory. Arrays from the pool are ordinary writeable NumPy arrays
that do not own their data (``arr.base`` holds the lease).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numpy as np

#: Smaller arrays come from NumPy directly (the C allocator reuses small blocks itself).
MIN_BYTES = 4 << 20
#: At most this much free memory is kept, in at most this many buffers.
MAX_KEPT_BYTES = 1 << 30
MAX_KEPT = 16

_lock = threading.Lock()
_free: OrderedDict[int, np.ndarray] = OrderedDict()  # id -> buffer, oldest first
_kept = 0


class _Lease:
    """Exposes a pooled buffer to NumPy (``__array_interface__``); gives it back when collected."""

    __slots__ = ("buffer", "__array_interface__", "__weakref__")

    def __init__(self, buffer: np.ndarray) -> None:
        self.buffer = buffer
        self.__array_interface__ = {
            "data": (buffer.ctypes.data, False),
            "shape": (buffer.nbytes,),
            "typestr": "|u1",
            "version": 3,
        }

    def __del__(self) -> None:
        try:
            _give_back(self.buffer)
        except Exception:  # pragma: no cover - interpreter shutdown: the memory is freed anyway
            pass


def _take(nbytes: int) -> np.ndarray | None:
    global _kept
    with _lock:
        for key, buf in _free.items():
            if buf.nbytes == nbytes:
                del _free[key]
                _kept -= nbytes
                return buf
    return None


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
    dtype : data-type, default float

    Returns
    -------
    ndarray, shape ``shape``
    """
    dtype = np.dtype(dtype)
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes < MIN_BYTES:
        return np.empty(shape, dtype)
    buffer = _take(nbytes)
    if buffer is None:
        buffer = np.empty(nbytes, dtype=np.uint8)
    return np.asarray(_Lease(buffer)).view(dtype).reshape(shape)


def kept_bytes() -> int:
    """Bytes of free memory the pool holds now."""
    return _kept


def release_memory() -> None:
    """Return the memory kept for reuse by large results to the operating system.

    rectipose keeps the buffers of large result arrays (4 MiB and more) once
    nothing refers to them any more, up to 1 GiB in all, so that the next
    batch of the same size does not pay for fresh memory; this drops them.
    Memory still in use by results is not affected.
    """
    global _kept
    with _lock:
        _free.clear()
        _kept = 0
