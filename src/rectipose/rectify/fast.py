"""Accelerated rectification: compiled kernels for the paper iteration and the exact method.

``rectify_fast`` returns a :class:`Rectification` when it can handle the call
with the compiled backend, or ``None`` to let :func:`rectipose.rectify` use
the NumPy reference path (the backend is ``"numpy"``, Numba is not
installed, the call has keywords this module does not know, or its input
is unusual: every input error is left to the reference to report).

The answers are the reference's. Every :class:`~rectipose.Linkage` is served:
serial chains and trees, angles and slides, fixed frames, a placed root, one
or several target points, whole or partial (``{point: {"z": v}}``: one
constraint row per given axis). Three tiers, each handing on what it cannot
decide safely to the next:

1. a kernel generated for the linkage (:mod:`._codegen`: straight-line code
   with the linkage's constants folded in), for batches of at least
   ``SERIAL_BELOW`` postures once it is compiled: it takes the common path
   of the iteration. Generated only for serial chains of rotations rooted at
   the origin with whole-point targets (``_generated_key``): there it is
   worth its compile (seated reach: 1.4-3x the generic kernel's speed,
   measured). For trees the generic kernel serves alone: a generated
   kernel's compile grows with the linkage (measured: 18 minutes for the
   paper kernel of a 56-coordinate chain with 12 constraint rows) and the
   generic kernel's time there is in the dense linear algebra a generated
   kernel would do the same way (the decision and its numbers: the README's
   design notes);
2. the generic kernels (:mod:`._kernels`), driven by the linkage
   description (a tree; a serial chain is the tree whose parent of segment
   ``i`` is point ``i`` and goes through the same floating-point operations
   as before trees existed), which follow ``paper.py`` and ``exact.py`` step
   by step and give the generated kernels' answers bit for bit;
3. the NumPy reference, for every posture that fails in any way (missing
   values, out of reach, singular, not converged), whose path meets a
   decision too close to call at rounding level, or whose iteration wanders
   (the reference solves every posture independently of the others).

A generated kernel compiles once per machine (Numba caches it on disk with
its source). Once a process has rectified ``SPECIALISE_MIN_ROWS`` postures
for a kernel that is not compiled yet (in batches of at least
``SERIAL_BELOW``: one large batch, or a table streamed in chunks), it starts
compiling it in a child process (out of the way of this process's Numba
calls), and runs on the generic kernel meanwhile; :func:`precompile`
compiles it now, in this process.
``RECTIPOSE_SPECIALISE=0`` turns the generated kernels off, ``=1`` compiles
them for any batch of ``SERIAL_BELOW`` postures or more.

The generic kernels compile once per machine too (Numba's disk cache).
Where they are not compiled yet, a ``backend="auto"`` batch of fewer than
``NUMPY_BELOW`` postures runs on the NumPy reference while a child process
compiles them; other calls wait for that compile (or compile here), logging
"compiling fast kernels (once per machine)" once per process.
A covariance whose condition number exceeds ``COND_LIMIT[method]`` is left
to the reference (the kernels' rounding would show beyond 1e-10 rad).

Batches are cut into chunks of ``CHUNK`` postures that run on a pool of
threads (the kernels release the GIL); inside a chunk a kernel works through
blocks of postures, so the memory beyond the inputs and outputs stays under
a megabyte per thread. The outputs of a large batch come from
:mod:`._buffers`, which reuses the memory of results that are gone. A child
made by ``fork`` starts a pool of its own.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import warnings
import weakref
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import numpy as np

from .._validation import as_real_array
from ..kinematics import point_jacobians_of
from . import _buffers
from .problem import RELATIVE_TOL, Problem
from .result import OK, Rectification, raise_if_failed

BACKENDS = ("auto", "numpy", "numba")
#: The exact method's stationarity tolerance for linkage problems (``Problem.kkt_tol``).
KKT_TOL = Problem.__dataclass_fields__["kkt_tol"].default
_NO_ROWS = np.zeros(0, dtype=np.intp)
_OK_ONE = np.full(1, OK, dtype="<U2")

#: Postures per thread task.
CHUNK = 16384
#: Batches smaller than twice this run in the calling thread (and never in a generated kernel).
SERIAL_BELOW = 2048
#: After this many postures (in batches of ``SERIAL_BELOW`` or more) a kernel generated for their
#: linkage, if not compiled yet, starts compiling in a child process.
SPECIALISE_MIN_ROWS = 100_000

#: While the generic kernels are not compiled on this machine (a cold Numba cache), ``backend="auto"``
#: batches smaller than this run on the NumPy reference and a child process compiles the kernels
#: into the cache meanwhile; larger batches wait for the compile. Measured on the 2-core machine
#: (benchmarks/bench_cold_start.py): a cold compile takes 32 s (paper) and 77 s (exact) there,
#: 10-25 s on a quiet machine; the reference solves 100,000 seated-reach postures in 2.8 s (paper)
#: and 11 s (exact), so below this it answers sooner than a compile would. Above it, the
#: reference's memory (about 6 KB a posture for the exact method) and the calls to come make the
#: compile worth the wait. (The CLI's chunks, 50,000 rows by default, never wait.)
NUMPY_BELOW = 100_000

#: The fast path takes a covariance only up to this condition number (of its nonzero-variance part,
#: ``(s_max / s_min)^2`` over the singular values of its factor); above it the call runs on the
#: NumPy reference, so its answers are the reference's exactly. The kernels' rounding differs from
#: the reference's by about ``eps * cond`` relative to the update (measured: the paper method's
#: angles differ by up to 0.006 eps cond rad, 1.4e-10 rad at cond 1e8, 4.5e-10 at 1e12; the exact
#: method, which works in whitened coordinates, by 1e-14 rad up to 1e12), so these limits keep
#: the promised 1e-10 rad with a margin of a hundred (tests/test_conditioning.py).
COND_LIMIT = {"paper": 1e6, "exact": 1e12}

#: Seconds a call that needs a kernel waits for a compile in another process before compiling it
#: itself (a compile takes well under a minute; a stopped or stuck one must not stall the caller).
COMPILE_WAIT = 600.0

_UNSET = object()
_kernels: Any = _UNSET
_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_compiling: dict[Any, Any] = {}  # source, or ("generic", method) -> the process compiling it
_generic_ready: dict[str, bool] = {}  # method -> its generic kernel is compiled (here or on disk)
_noted = False  # "compiling fast kernels" said in this process
_n_threads: int | None = None
_descriptions: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_covariances: dict[Any, _Covariance] = {}
_MAX_COVARIANCES = 32


def _load_kernels() -> Any:
    """The compiled kernels module, or ``None`` where Numba is not installed (import guard)."""
    global _kernels
    if _kernels is _UNSET:
        try:
            from . import _kernels as module
        except ImportError:
            module = None
        _kernels = module
    return _kernels


def numba_available() -> bool:
    """Whether the compiled backend can be used (Numba is importable)."""
    return _load_kernels() is not None


def _threads() -> int:
    global _n_threads
    if _n_threads is None:
        _n_threads = _count_threads()
    return _n_threads


def _count_threads() -> int:
    """Threads for large batches: ``NUMBA_NUM_THREADS`` if set, else the CPUs this process may use."""
    env = os.environ.get("NUMBA_NUM_THREADS")
    if env and env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _get_pool() -> ThreadPoolExecutor:
    global _pool
    with _lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=_threads(), thread_name_prefix="rectipose")
        return _pool


class _Elsewhere:
    """A compile started by the parent of a forked child (``poll`` and ``wait`` as a ``Popen``).

    The child cannot wait for a process that is not its own: it sees the
    compile as running while that process exists (and is not a zombie), and
    as done, successfully if its kernel is then on disk, once it has gone.
    """

    def __init__(self, pid: int, done: Any) -> None:
        self.pid = pid
        self._done = done  # () -> bool: whether the kernel is compiled (on disk)
        self.returncode: int | None = None

    def poll(self) -> int | None:
        from . import _codegen

        if self.returncode is None and not _codegen.alive(self.pid):
            self.returncode = 0 if self._done() else 1
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        import time

        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                return 1
            time.sleep(0.05)
        return self.returncode  # type: ignore[return-value]


def _after_fork_in_child() -> None:
    """Fork safety: the child gets a free lock, no pool, and the parent's compiles as ``_Elsewhere``.

    The pool's threads did not survive the fork (a task submitted to it would
    wait forever), a parent thread may have held the lock, and the parent's
    compile processes are not the child's to wait for.
    """
    global _lock, _pool
    _lock = threading.Lock()
    _pool = None
    compiler = sys.modules.get("numba.core.compiler_lock")
    held = getattr(getattr(compiler, "global_compiler_lock", None), "_lock", None)
    if held is not None:  # Numba's compiler lock, held by a thread that compiled as the parent forked
        if held.acquire(blocking=False):
            held.release()
        else:
            compiler.global_compiler_lock._lock = threading.RLock()
    for source, child in list(_compiling.items()):
        if isinstance(child, _Elsewhere) or child is _FAILED:
            continue
        if getattr(child, "returncode", None) is not None:  # finished before the fork
            continue
        _compiling[source] = _Elsewhere(child.pid, _done_check(source))


def _done_check(source: Any) -> Any:
    """``() -> bool``: whether the kernel being compiled for ``source`` is on disk now."""
    from . import _codegen

    if isinstance(source, tuple):  # a generic kernel: the next call looks at Numba's cache itself
        return lambda: True
    return lambda: _codegen.compiled(source)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


# ---------------------------------------------------------------------------- cached descriptions


class _Description(NamedTuple):
    axis_code: np.ndarray
    axes: np.ndarray
    seg_start: np.ndarray
    lever: np.ndarray
    has_offset: np.ndarray
    offsets: np.ndarray
    directions: np.ndarray
    tree: np.ndarray
    slide: np.ndarray
    moves: np.ndarray
    root: np.ndarray
    dim: int
    point_index: dict[str, int]
    default_lengths: np.ndarray
    point_arrays: dict[tuple[int, ...], np.ndarray]
    row_arrays: dict[tuple, np.ndarray]
    generated: dict[tuple, Any]
    loaded: dict[tuple, Any]
    setups: dict[tuple, Any]  # the generic kernels' arguments made once per covariance and targets
    limits: tuple[np.ndarray, np.ndarray] | None  # the range of motion reported against (None: none)
    serial: bool  # a serial chain of rotations: kernels may be generated for it


def _describe(linkage: Any) -> _Description:
    """The linkage's description arrays in the kernels' layout (cached per linkage object)."""
    desc = _descriptions.get(linkage)
    if desc is not None:
        return desc
    axes = np.ascontiguousarray(linkage.axes_local, dtype=np.float64).reshape(-1, 3)
    code = np.full(linkage.dof, 6, dtype=np.int64)
    for k, axis in enumerate(axes):
        for i in range(3):
            unit = np.zeros(3)
            unit[i] = 1.0
            if np.array_equal(axis, unit):
                code[k] = i
            elif np.array_equal(axis, -unit):
                code[k] = 3 + i
    seg_of = np.ascontiguousarray(linkage.dof_segment, dtype=np.int64)
    seg_start = np.searchsorted(seg_of, np.arange(linkage.n_segments + 1)).astype(np.int64)
    tree = _tree_table(linkage)
    root = np.empty((4, 3))
    root[:3] = linkage.root_rotation
    root[3] = linkage.root_position
    desc = _Description(
        axis_code=code,
        axes=axes,
        seg_start=seg_start,
        lever=np.ascontiguousarray(tree[seg_of, 3]),
        has_offset=np.ascontiguousarray(linkage.has_offset, dtype=np.int64),
        offsets=np.ascontiguousarray(linkage.offsets, dtype=np.float64),
        directions=np.ascontiguousarray(linkage.directions, dtype=np.float64),
        tree=tree,
        slide=np.ascontiguousarray(linkage.is_slide, dtype=np.int64),
        moves=np.ascontiguousarray(linkage.moves, dtype=np.int64),
        root=root,
        dim=int(linkage.dim),
        point_index={name: i for i, name in enumerate(linkage.point_names)},
        default_lengths=np.ascontiguousarray(linkage.lengths, dtype=np.float64).reshape(1, -1),
        point_arrays={},
        row_arrays={},
        generated={},
        loaded={},
        setups={},
        limits=(linkage.limits[:, 0], linkage.limits[:, 1]) if linkage.has_limits else None,
        serial=bool(linkage.is_serial_rotational),
    )
    _descriptions[linkage] = desc
    return desc


def _tree_table(linkage: Any) -> np.ndarray:
    """Per segment ``[parent, load, save, origin]`` (int64, shape (n_segments, 4)): the kernels' tree.

    ``parent``: the segment's parent point. ``load``: ``-1`` where the parent
    is the previous segment's distal point (the frame being built goes on),
    ``-2`` where it is the root, else the slot of the parent's saved frame.
    ``save``: the slot the frame of the segment's distal point is saved in
    (``-1``: no later segment branches from it). ``origin``: the row of the
    kernels' point array holding the segment's joint origin: the parent
    point, or for a segment with slides a row after the points. A serial
    chain is ``[i, -1, -1, i]``.
    """
    parents = np.asarray(linkage.parents, dtype=np.int64)
    n = parents.shape[0]
    branched = sorted({int(p) for i, p in enumerate(parents) if p != i and p != 0})
    slot = {p: s for s, p in enumerate(branched)}
    table = np.empty((n, 4), dtype=np.int64)
    extra = linkage.n_points
    for i, seg in enumerate(linkage.segments):
        p = int(parents[i])
        table[i, 0] = p
        table[i, 1] = -1 if p == i else (-2 if p == 0 else slot[p])
        table[i, 2] = slot.get(i + 1, -1)
        if seg._slides:
            table[i, 3] = extra
            extra += 1
        else:
            table[i, 3] = p
    return table


class _Covariance(NamedTuple):
    cond: float  # condition number of the nonzero-variance part (see COND_LIMIT)
    cov: np.ndarray
    factor: np.ndarray
    white: np.ndarray
    diagonal: bool
    factor_diagonal: bool
    factor_nonzeros: tuple[np.ndarray, np.ndarray, np.ndarray]
    white_nonzeros: tuple[np.ndarray, np.ndarray, np.ndarray]
    inv_sd: float  # 1 / sqrt(scale): the kernels' distance back on the covariance's own scale
    marginal: dict  # the exact kernel's factor for each set of coordinates that move constrained points


def _nonzeros(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and values of the nonzero entries of a matrix, sorted by row."""
    rows, cols = np.nonzero(a)
    return rows.astype(np.int64), cols.astype(np.int64), np.ascontiguousarray(a[rows, cols], dtype=np.float64)


def _covariance(cov: Any, dof: int) -> _Covariance:
    """Validated covariance, its factor and the factor's pseudo-inverse (cached by value)."""
    if cov is None:
        key: Any = ("eye", dof)
    else:
        arr = as_real_array(cov, "cov")
        key = (arr.shape, arr.tobytes())
    entry = _covariances.get(key)
    if entry is not None:
        return entry
    from .problem import unit_covariance

    full, fac, scale = unit_covariance(cov, dof)  # the kernels see the covariance normalised
    white = np.linalg.pinv(fac)
    entry = _Covariance(
        cond=_condition(fac),
        cov=np.ascontiguousarray(full),
        factor=np.ascontiguousarray(fac),
        white=np.ascontiguousarray(white),
        diagonal=bool(np.count_nonzero(full - np.diag(np.diag(full))) == 0),
        factor_diagonal=_one_per_column_in_row_order(fac),
        factor_nonzeros=_nonzeros(fac),
        white_nonzeros=_nonzeros(white),
        inv_sd=1.0 / math.sqrt(scale),
        marginal={},
    )
    if len(_covariances) >= _MAX_COVARIANCES:
        _covariances.pop(next(iter(_covariances)))
    _covariances[key] = entry
    return entry


def _one_per_column_in_row_order(fac: np.ndarray) -> bool:
    """Whether the kernels may read ``fac`` as diagonal: one nonzero a column, at rising rows."""
    if not np.all(np.count_nonzero(fac, axis=0) == 1):
        return False
    return bool(np.all(np.diff(np.argmax(fac != 0.0, axis=0)) > 0))


def _condition(fac: np.ndarray) -> float:
    """Condition number of ``fac @ fac.T`` over its range: ``(s_max / s_min)^2`` (``inf`` if singular)."""
    if fac.size == 0:
        return 1.0
    s = np.linalg.svd(fac, compute_uv=False)
    return float((s[0] / s[-1]) ** 2) if s[-1] > 0 else math.inf


# ---------------------------------------------------------------------------- the call


def _as_float(value: Any) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value
    return as_real_array(value, "input")  # (a ValueError hands the call to the reference, which names it)


def _rows(arr: np.ndarray, batch: tuple[int, ...], n: int) -> np.ndarray:
    """``arr (..., k)`` as ``(n, k)`` rows over the batch, or one row if it does not vary."""
    k = arr.shape[-1]
    if arr.shape[:-1] == batch:
        out = arr.reshape(n, k)
    elif arr.size == k:
        out = arr.reshape(1, k)
    else:
        return np.ascontiguousarray(np.broadcast_to(arr, batch + (k,)).reshape(n, k))
    return out if out.flags.c_contiguous else np.ascontiguousarray(out)


def _point_array(desc: _Description, idx: tuple[int, ...]) -> np.ndarray:
    arr = desc.point_arrays.get(idx)
    if arr is None:
        arr = desc.point_arrays[idx] = np.array(idx, dtype=np.int64)
    return arr


class _Prepared(NamedTuple):
    desc: _Description
    cov: _Covariance
    theta0: np.ndarray
    targets: np.ndarray
    lens: np.ndarray
    point_idx: np.ndarray
    rows: np.ndarray  # (m, 2): constrained point (index into point_idx) and axis of each row
    names: tuple[str, ...] | None
    point_axes: tuple[tuple[int, ...], ...] | None  # axes of each point where some are partial
    batch: tuple[int, ...]


def _prepare(linkage: Any, theta: Any, target: Any, cov: Any, point: Any, lengths: Any, tol: Any):
    """Flatten a call the kernels handle, or return ``None`` (the reference validates and reports)."""
    desc = _descriptions.get(linkage)
    if desc is None:
        desc = _describe(linkage)
    dof = linkage.dof
    dim = linkage.dim
    theta = _as_float(theta)
    if theta.ndim == 0 or theta.shape[-1] != dof:
        return None
    own = theta.shape[:-1]
    point_axes: tuple[tuple[int, ...], ...] | None = None  # None: whole points
    if isinstance(target, np.ndarray) or not isinstance(target, Mapping):
        names = None
        j = desc.point_index.get(point) if point is not None else linkage.n_points - 1
        if not j:  # unknown point or the root
            return None
        idx: tuple[int, ...] = (j,)
        arrays = [_as_float(target)]
    else:
        if point is not None or not target:
            return None
        names = tuple(target)
        idx = tuple(desc.point_index.get(name) for name in names)
        if any(not j for j in idx):
            return None
        arrays = []
        axes_of = []
        full = _FULL[dim]
        for val in target.values():
            if isinstance(val, Mapping):  # a partial target {"x": v, ...}: those rows, axes ascending
                part = _partial(val, dim)
                if part is None:
                    return None
                axes_of.append(part[0])
                arrays.append(part[1])
            else:
                axes_of.append(full)
                arrays.append(_as_float(val))
        if any(ax != full for ax in axes_of):
            point_axes = tuple(axes_of)
    shapes: list[tuple[int, ...]] = []
    for q, a in enumerate(arrays):
        if a.ndim == 0 or a.shape[-1] != (dim if point_axes is None else len(point_axes[q])):
            return None
        shapes.append(a.shape[:-1])
    if lengths is None:
        lens = desc.default_lengths
    else:
        lens = linkage.resolve_lengths(lengths, own)
        shapes.append(lens.shape[:-1])
    batch = own
    for shape in shapes:
        if shape != own and shape != ():
            batch = np.broadcast_shapes(own, *shapes)
            break
    n = 1
    for size in batch:
        n *= size
    if n == 0:
        return None
    if tol is not None and not (
        isinstance(tol, (int, float, np.floating, np.integer)) and 0 < tol < math.inf
    ):
        return None
    covariance = _covariance(cov, dof)
    rows = _row_array(desc, idx, point_axes)
    if rows.shape[0] > covariance.factor.shape[1]:
        return None
    if own == batch:
        theta0 = theta.reshape(n, dof)
        if not theta0.flags.c_contiguous:
            theta0 = np.ascontiguousarray(theta0)
    else:
        theta0 = np.ascontiguousarray(np.broadcast_to(theta, batch + (dof,)).reshape(n, dof))
    if names is None:
        targets = _rows(arrays[0], batch, n)
    else:
        parts = [_rows(a, batch, n) for a in arrays]
        if any(p.shape[0] != 1 for p in parts):
            parts = [np.broadcast_to(p, (n, p.shape[1])) for p in parts]
        targets = np.ascontiguousarray(np.concatenate(parts, axis=1))
    if lengths is not None:
        lens = _rows(lens, batch, n)
    return _Prepared(
        desc, covariance, theta0, targets, lens, _point_array(desc, idx), rows, names, point_axes, batch
    )


_FULL = {2: (0, 1), 3: (0, 1, 2)}
_LETTERS = {"x": 0, "y": 1, "z": 2, "X": 0, "Y": 1, "Z": 2}


def _partial(value: Mapping, dim: int) -> tuple[tuple[int, ...], np.ndarray] | None:
    """Axes (ascending) and target ``(..., k)`` of a partial target; ``None``: the reference reports it."""
    axes: list[int] = []
    arrays: list[np.ndarray] = []
    for key, val in value.items():
        k = _LETTERS.get(key) if isinstance(key, str) else None
        if k is None or k >= dim or k in axes:
            return None
        axes.append(k)
        arrays.append(_as_float(val))
    if not axes:
        return None
    shape = np.broadcast_shapes(*[a.shape for a in arrays])
    order = sorted(range(len(axes)), key=axes.__getitem__)
    stacked = np.stack([np.broadcast_to(arrays[i], shape) for i in order], axis=-1)
    return tuple(axes[i] for i in order), stacked


def _row_array(
    desc: _Description, idx: tuple[int, ...], point_axes: tuple[tuple[int, ...], ...] | None
) -> Any:
    """Constraint rows ``[q, axis]`` (int64, (m, 2)): row ``r`` is ``axis`` of constrained point ``q``.

    ``point_axes`` ``None``: every axis of every point.
    """
    key = (len(idx), point_axes)
    arr = desc.row_arrays.get(key)
    if arr is None:
        axes = point_axes if point_axes is not None else (_FULL[desc.dim],) * len(idx)
        table = [(q, x) for q, ax in enumerate(axes) for x in ax]
        arr = desc.row_arrays[key] = np.array(table, dtype=np.int64).reshape(-1, 2)
    return arr


def _readonly(a: np.ndarray) -> np.ndarray:
    """``a`` as a read-only view (or ``a``, if read-only already).

    Generated kernels take read-only inputs only: Numba types a read-only
    array apart, so this is one compiled signature whatever the caller passes.
    """
    if not a.flags.writeable:
        return a
    view = a.view()
    view.flags.writeable = False
    return view


def _run(kernel: Any, inputs: tuple, middle: tuple, outs: tuple) -> None:
    """Run ``kernel(theta0, targets, lens, *middle, *outs)`` over all rows, chunked on threads."""
    theta0, targets, lens = inputs
    n = theta0.shape[0]
    threads = _threads()
    if n < 2 * SERIAL_BELOW or threads == 1:
        kernel(theta0, targets, lens, *middle, *outs)
        return
    chunk = min(CHUNK, -(-n // threads))

    def task(start: int) -> None:
        stop = min(n, start + chunk)
        kernel(
            theta0[start:stop],
            targets[start:stop] if targets.shape[0] > 1 else targets,
            lens[start:stop] if lens.shape[0] > 1 else lens,
            *middle,
            *(out[start:stop] for out in outs),
        )

    pool = _get_pool()
    futures = [pool.submit(task, start) for start in range(0, n, chunk)]
    for future in futures:
        future.result()


def _reference_rows(linkage: Any, prep: _Prepared, rows: np.ndarray, cov: Any, options: dict) -> Any:
    """The NumPy reference on a subset of the rows (each posture is solved independently there)."""
    from . import rectify

    theta = prep.theta0[rows]
    targets = prep.targets[rows] if prep.targets.shape[0] > 1 else prep.targets[0]
    lens = (
        None
        if prep.lens is prep.desc.default_lengths
        else (prep.lens[rows] if prep.lens.shape[0] > 1 else prep.lens[0])
    )
    dim = linkage.dim
    if prep.names is None:
        target: Any = targets
    elif prep.point_axes is None:
        target = {name: targets[..., q * dim : (q + 1) * dim] for q, name in enumerate(prep.names)}
    else:
        target = {}
        start = 0
        for name, ax in zip(prep.names, prep.point_axes):
            target[name] = {"xyz"[x]: targets[..., start + i] for i, x in enumerate(ax)}
            start += len(ax)
    return rectify(linkage, theta, target, cov, lengths=lens, backend="numpy", **options)


def unserved(linkage: Any) -> str:
    """Why the compiled kernels do not serve ``linkage`` (``""``: they do).

    The kernels serve every :class:`~rectipose.Linkage`: trees, slides, fixed
    frames and a placed root (:func:`_describe`); only an object that is not
    one is left to the reference (which reports it).
    """
    if isinstance(getattr(linkage, "parents", None), np.ndarray):
        return ""
    return f"{type(linkage).__name__} is not a Linkage"


def rectify_fast(
    linkage: Any,
    theta: Any,
    target: Any,
    cov: Any = None,
    *,
    point: str | None = None,
    lengths: Any = None,
    method: str = "paper",
    max_iter: int | None = None,
    tol: float | None = None,
    strict: bool = False,
    backend: str = "auto",
    **unknown: Any,
) -> Rectification | None:
    """Rectify with the compiled backend, or return ``None`` (not available / not applicable).

    Parameters and result are those of :func:`rectipose.rectify` (``max_iter``
    already validated); any other keyword makes it return ``None``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"Expected backend in {BACKENDS}, got {backend!r}")
    if backend == "numpy" or unknown:
        return None
    if unserved(linkage):
        return None  # the reference reports it
    kernels = _kernels if _kernels is not _UNSET else _load_kernels()
    if kernels is None:
        if backend == "numba":
            raise ValueError(
                "Expected backend 'auto' or 'numpy' where Numba is not installed "
                "(pip install 'rectipose[fast]'), got backend='numba'"
            )
        return None
    if method != "paper" and method != "exact":
        return None
    if type(max_iter) is not int:
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)):
            return None
        max_iter = int(max_iter)
    if max_iter < 1:
        return None
    try:
        prep = _prepare(linkage, theta, target, cov, point, lengths, tol)
    except (ValueError, TypeError):
        return None
    if prep is None or prep.cov.cond > COND_LIMIT[method]:
        return None  # (an ill-conditioned covariance: the reference alone answers)
    if not _generic_ready.get(method) and not _kernels_ready(kernels, prep, method, backend):
        return None  # the reference takes this small batch while the kernels compile elsewhere
    return _solve(
        kernels, linkage, prep, theta, target, cov, point, lengths, method, max_iter, tol, bool(strict)
    )


def _kernel_args(
    kernels: Any, prep: _Prepared, method: str, dim: int, max_iter: int, tol: Any, typed_only: bool = False
) -> tuple:
    """The kernel for ``method`` and its arguments between ``lens`` and the outputs.

    What depends only on the linkage, the covariance and the constrained rows
    (the factor the exact kernel works in, its plan, the lists of products that
    may be nonzero) is made once and kept with the linkage's description, so a
    call of one posture does not pay for it again. ``typed_only``: arguments
    for a call with no rows (their types), the lists left empty and not kept.
    """
    tol_user = -1.0 if tol is None else float(tol)
    if typed_only:
        fixed = _generic_setup(kernels, prep, method, dim, typed_only)
    else:
        key = (method, id(prep.point_idx), id(prep.rows), id(prep.cov))
        setups = prep.desc.setups
        hit = setups.get(key)
        if hit is None or hit[0] is not prep.cov:  # (the arrays behind the ids live as long as desc)
            # bounded as the covariances' cache (an entry keeps its covariance and lists alive: about
            # 0.7 MB of arrays on a 56-coordinate body with a full covariance, some shared with others)
            if len(setups) >= _MAX_COVARIANCES:
                setups.clear()
            hit = setups[key] = (prep.cov, _generic_setup(kernels, prep, method, dim))
        fixed = hit[1]
    if method == "paper":
        return kernels.paper_rows, (tol_user, RELATIVE_TOL, *fixed, max_iter)
    return kernels.exact_rows, (tol_user, RELATIVE_TOL, KKT_TOL, *fixed, max_iter)


def _generic_setup(kernels: Any, prep: _Prepared, method: str, dim: int, typed_only: bool = False) -> tuple:
    """The generic kernel's arguments that :func:`_kernel_args` keeps (all but tolerances and ``max_iter``).

    ``typed_only``: the lists of products empty (a call with no rows), so that
    a check of the kernel's types compiles nothing.
    """
    desc = prep.desc
    cov = prep.cov
    shared = (
        desc.axis_code,
        desc.axes,
        desc.seg_start,
        desc.lever,
        desc.has_offset,
        desc.offsets,
        desc.directions,
        desc.tree,
        desc.slide,
        desc.moves,
        desc.root,
        prep.point_idx,
        prep.rows,
        dim,
    )
    factor = () if method == "paper" else _exact_factor(prep)
    if typed_only:
        products: tuple = (_NO_PLAN, _NO_PLAN, np.zeros(0)) if method == "paper" else (_NO_PLAN,) * 13
    else:
        make, args = _products_call(kernels, prep, method, factor)
        products = make(*args)
    return (*factor, cov.cov, cov.diagonal, *cov.white_nonzeros, *shared, *products)


def _exact_factor(prep: _Prepared) -> tuple:
    """The exact kernel's factor: ``rank, l_row, l_col, l_val, l_diag, certify, plan``.

    Where a kernel may be generated for the linkage, the generic kernel computes what the
    generated one does, bit for bit: the full factor, and the range-space step where Gershgorin
    certifies convexity. Elsewhere the marginal factor, and the sparse step of the augmented
    Hessian (``_elimination``), with the null-space step where it proves nothing.
    """
    desc, cov = prep.desc, prep.cov
    certify = desc.serial and prep.point_axes is None
    if certify:
        return (cov.factor.shape[1], *cov.factor_nonzeros, cov.factor_diagonal, certify, _NO_PLAN)
    moving = desc.moves[prep.point_idx].any(axis=0)
    rank, nonzeros, diagonal = _marginal_factor(cov, moving, len(prep.rows))
    plan = _plan(desc.moves, prep.point_idx, prep.rows, rank, nonzeros)
    return (rank, *nonzeros, diagonal, certify, plan)


def _products_call(kernels: Any, prep: _Prepared, method: str, factor: tuple = ()) -> tuple[Any, tuple]:
    """The compiled function making the lists of products for the generic kernel, and its arguments.

    :func:`._kernels.paper_products` or :func:`._kernels.exact_products`;
    ``factor``: :func:`_exact_factor`'s, where the caller has it.
    """
    desc = prep.desc
    dof = desc.moves.shape[1]
    if method == "paper":
        return kernels.paper_products, (
            len(prep.rows),
            dof,
            prep.rows,
            prep.point_idx,
            desc.moves,
            prep.cov.cov,
        )
    rank, l_row, l_col, _, _, _, plan = factor or _exact_factor(prep)
    return kernels.exact_products, (dof, rank, prep.point_idx, desc.slide, desc.moves, l_row, l_col, plan)


_NO_PLAN = np.zeros(0, dtype=np.int64)
_plans: dict[bytes, np.ndarray] = {}


def _plan(
    moves: np.ndarray, point_idx: np.ndarray, rows: np.ndarray, rank: int, nonzeros: tuple
) -> np.ndarray:
    """The elimination plan of the exact kernel's sparse step (``_elimination``), cached.

    Its pattern: ``HZ = I + L^T H L`` couples two whitened coordinates where
    some constrained point is moved by a coordinate of each column of ``L``;
    ``G = J L`` is nonzero where a row's point is moved by one of a column's.
    An empty plan where there is no null space (``rank`` at most the rows).
    """
    from ._elimination import elimination_plan

    l_row, l_col, _ = nonzeros
    m = len(rows)
    if rank <= m:
        return _NO_PLAN
    arrays = [np.ascontiguousarray(a, dtype=np.int64) for a in (moves, point_idx, rows, l_row, l_col)]
    key = np.array([rank, *(d for a in arrays for d in (a.ndim, *a.shape))], dtype=np.int64).tobytes()
    key += b"".join(a.tobytes() for a in arrays)
    hit = _plans.get(key)
    if hit is None:
        moved = np.asarray(moves)[np.asarray(point_idx)] != 0  # (points, dof)
        used = np.zeros((moved.shape[1], rank), dtype=np.int64)
        used[l_row, l_col] = 1
        coupled = (moved.T.astype(np.int64) @ moved.astype(np.int64)) > 0
        hz = (used.T @ coupled.astype(np.int64) @ used) > 0
        g = (moved[np.asarray(rows)[:, 0]].astype(np.int64) @ used) > 0
        hit = elimination_plan(hz, g)
        if len(_plans) >= _MAX_COVARIANCES:
            _plans.clear()
        _plans[key] = hit
    return hit


def _column_groups(fac: np.ndarray) -> list[np.ndarray]:
    """The factor's columns grouped by the coordinates they share (connected through rows).

    A block-diagonal covariance (correlations within each limb) has a factor whose
    columns fall into one group per block; the marginal's basis is then taken per
    group, so it keeps the blocks' zeros (one SVD over all columns would mix
    blocks with equal singular values, left and right limbs, into a dense factor).
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    used = csr_matrix(fac != 0.0)
    _, label = connected_components(used.T @ used, directed=False)
    return [np.flatnonzero(label == g) for g in range(label.max() + 1)] if label.size else []


def _row_space_basis(fac: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """``fac @ V``: ``V`` an orthonormal basis (SVD) of the row space of ``fac[moving]``."""
    _, sv, vt = np.linalg.svd(fac[moving], full_matrices=False)
    if not sv.size:
        return fac[:, :0]
    return fac @ vt[sv > sv[0] * max(fac.shape) * np.finfo(float).eps].T


def _marginal_factor(cov: _Covariance, moving: np.ndarray, m: int) -> tuple[int, tuple, bool]:
    """The exact kernel's covariance factor: rank, nonzeros (sorted by row), one nonzero per column.

    The coordinates that move no constrained point (``moving`` False: a head,
    toes, fingers beyond the targets) do not enter the constraints, so at the
    optimum they sit at their conditional mean given the others and the
    distance is the marginal one of the others. In the whitened coordinates
    ``z`` of the factor ``L`` (``theta = theta~ + L z``) the optimum lies in the
    row space of ``L[A]`` (``A``: the moving coordinates): the minimum-norm ``z``
    for its ``theta_A``, whose ``L[F] z`` is that conditional mean. The kernel
    works in that subspace, with the factor ``L V`` (``V``: an orthonormal
    basis of the row space, the right singular vectors of ``L[A]``): ``z = V w``
    and ``|w| = |z|``, so the same optimum and the same iterates (the
    reference's Newton steps never leave the subspace) in fewer coordinates,
    and no inversion of the marginal covariance (its condition number may be
    the limit's, 1e12). With one nonzero per column of ``L`` (a diagonal
    covariance), ``L V`` is the columns of the moving coordinates. Kept only
    where the subspace has more dimensions than rows.
    """
    full = (cov.factor.shape[1], cov.factor_nonzeros, cov.factor_diagonal)
    if moving.all():
        return full
    key = moving.tobytes()
    hit = cov.marginal.get(key)
    if hit is None:
        fac = cov.factor
        if cov.factor_diagonal:
            fac = fac[:, np.flatnonzero(np.any(fac[moving] != 0.0, axis=0))]
        else:
            fac = np.hstack([_row_space_basis(fac[:, cols], moving) for cols in _column_groups(fac)])
        one = bool(np.all(np.count_nonzero(fac, axis=0) == 1))
        if one:
            # the kernels read a factor with one nonzero per column as a diagonal one: column s at
            # row l_row[s], its nonzeros sorted by row. The groups' bases may come in another order
            # (a correlated group beyond the targets drops out between two that move them), so the
            # columns are put in the order of their rows (the same L L^T: z permuted)
            fac = fac[:, np.argsort(np.argmax(fac != 0.0, axis=0), kind="stable")]
        hit = (fac.shape[1], _nonzeros(fac), one)
        if len(cov.marginal) >= _MAX_COVARIANCES:
            cov.marginal.clear()
        cov.marginal[key] = hit
    return hit if hit[0] > m else full


# ---------------------------------------------------------------------------- compiling the generic kernels


def _generic_call(kernels: Any, prep: _Prepared, method: str) -> tuple[Any, tuple]:
    """The generic kernel of ``method`` and the arguments of a call with no rows, typed as ``prep``'s.

    The types do not depend on the linkage, so one compile serves every call.
    """
    dim = prep.desc.dim
    kernel, middle = _kernel_args(kernels, prep, method, dim, 1, None, typed_only=True)
    theta0, targets, lens = _inputs(prep)
    n_points = prep.desc.seg_start.shape[0]
    outs = (
        np.empty((0, theta0.shape[1])),
        np.empty((0, n_points, dim)),
        np.empty(0, dtype=np.int64),
        np.empty(0),
        np.empty(0),
        np.empty(0, dtype=np.int8),
    )
    return kernel, (theta0[:0], targets, lens, *middle, *outs)


def _generic_state(kernel: Any, args: tuple) -> str:
    """``"ready"`` (compiled here, or in Numba's disk cache), ``"cold"`` (not yet), ``"nocache"``.

    ``"nocache"``: Numba caches nothing for it (``RECTIPOSE_NUMBA_CACHE=0``, an
    untrusted cache directory), so compiling in another process is no use.
    """
    try:
        sig = tuple(kernel.typeof_pyval(a) for a in args)
        if sig in kernel.overloads:
            return "ready"
        cache = kernel._cache
        if not hasattr(cache, "_cache_file"):  # NullCache: the kernels are not cached on disk
            return "nocache"
        key = cache._index_key(sig, kernel.targetctx.codegen())
        return "ready" if key in cache._cache_file._load_index() else "cold"
    except Exception:  # noqa: BLE001 - Numba's internals changed: compile on first use, as before
        return "ready"


def _kernels_ready(kernels: Any, prep: _Prepared, method: str, backend: str) -> bool:
    """Whether the compiled kernels take this batch now; ``False`` hands it to NumPy.

    Where the generic kernel is not compiled on this machine, a small batch
    (``backend="auto"``, fewer than ``NUMPY_BELOW`` postures) goes to the
    reference and a child process compiles the kernel into Numba's cache;
    other calls wait for that compile (or compile here), saying so once.
    """
    key = ("generic", method)
    child = _compiling.get(key)
    small = backend == "auto" and prep.theta0.shape[0] < NUMPY_BELOW
    if small and child is not None and child.poll() is None:
        return False  # still compiling elsewhere
    kernel, args = _generic_call(kernels, prep, method)
    state = _generic_state(kernel, args)
    if state == "ready":  # and the function that makes the lists the kernel takes
        state = _generic_state(*_products_call(kernels, prep, method))
    if state == "ready":
        _generic_ready[method] = True
        return True
    if small:
        if state == "cold" and child is None:
            _compile_generic_later(method)
        return False
    _note_compiling()
    if child is not None and child.poll() is None:
        try:
            child.wait(timeout=COMPILE_WAIT)  # then the call below loads what it compiled
        except Exception:  # noqa: BLE001 - subprocess.TimeoutExpired: a stuck compile; compile here
            pass
    kernel(*args)  # compiles here if the child failed (or was never started)
    make, args = _products_call(kernels, prep, method)
    make(*args)
    _generic_ready[method] = True
    return True


def _compile_generic_later(method: str) -> None:
    """Compile ``method``'s generic kernel in a child process into Numba's cache (once per process)."""
    from . import _codegen

    key = ("generic", method)
    with _lock:
        if key in _compiling:
            return
        try:
            _compiling[key] = _codegen.spawn(["--generic", method])
        except OSError:  # no process to spare: the calls that need the kernel compile it here
            _compiling[key] = _FAILED


def _compile_generic(method: str) -> None:
    """Compile ``method``'s generic kernel here (the child process of ``_compile_generic_later``)."""
    from ..models import planar_arm

    kernels = _load_kernels()
    arm = planar_arm([1.0, 1.0])
    prep = _prepare(arm, np.zeros(2), np.zeros(2), None, None, None, None)
    kernel, args = _generic_call(kernels, prep, method)
    kernel(*args)
    make, args = _products_call(kernels, prep, method)
    make(*args)  # and the function that makes the lists it takes (into the cache too)


def _note_compiling() -> None:
    """Say once per process that a call waits for kernels to compile (a ``rectipose`` log warning).

    Logged at WARNING level on the ``rectipose`` logger: without logging
    configured, Python prints it on stderr as a bare line.
    """
    global _noted
    if not _noted:
        _noted = True
        import logging

        logging.getLogger("rectipose").warning(
            "rectipose: compiling fast kernels (once per machine; about a minute)"
        )


class _Pending:
    """A generated kernel not loaded yet: its source, whether Numba's disk cache has it, rows seen."""

    __slots__ = ("source", "compiled", "rows")

    def __init__(self, source: str, compiled: bool) -> None:
        self.source = source
        self.compiled = compiled
        self.rows = 0


_ENV_DATA = getattr(os.environ, "_data", None)
try:
    _ENV_KEY: Any = os.environ.encodekey("RECTIPOSE_SPECIALISE")  # type: ignore[attr-defined]
except AttributeError:  # pragma: no cover - not CPython's os.environ
    _ENV_DATA = None


def _specialise_mode() -> str:
    """``RECTIPOSE_SPECIALISE`` now (``"auto"`` unset), read without ``os.environ.get``'s microsecond."""
    if isinstance(_ENV_DATA, dict):
        value = _ENV_DATA.get(_ENV_KEY)
        return "auto" if value is None else os.environ.decodevalue(value)  # type: ignore[attr-defined]
    return os.environ.get("RECTIPOSE_SPECIALISE", "auto")  # pragma: no cover


def _generated_key(linkage: Any, prep: _Prepared, method: str) -> tuple | None:
    """``(method, points, dim, diagonal)`` of the generated kernel for the call, or ``None`` (none fits)."""
    cov = prep.cov
    dof = linkage.dof
    if prep.point_axes is not None or not linkage.is_serial_rotational:
        return None  # generated kernels are written for serial chains of rotations and whole points
    if method == "paper":
        diagonal = cov.diagonal
    else:
        rank = cov.factor.shape[1]
        rows = cov.factor_nonzeros[0]
        diagonal = cov.factor_diagonal and rank == dof and np.array_equal(rows, np.arange(dof))
        if rank != dof or linkage.dim * prep.point_idx.shape[0] >= rank:
            return None
    return (method, tuple(int(j) for j in prep.point_idx), linkage.dim, bool(diagonal))


def _loaded_args(linkage: Any, prep: _Prepared, method: str, max_iter: int, tol: Any) -> tuple | None:
    """A generated kernel already loaded in this process, and its arguments (small batches)."""
    fast_key = (method, id(prep.point_idx), id(prep.rows), id(prep.cov))
    hit = prep.desc.loaded.get(fast_key)
    if hit is None or hit[0] is not prep.cov:
        key = _generated_key(linkage, prep, method)
        kernel = None if key is None else prep.desc.generated.get(key)
        if not callable(kernel):
            return None
        loaded = prep.desc.loaded
        if len(loaded) >= 4 * _MAX_COVARIANCES:  # one entry per covariance seen: bounded as their cache
            loaded.clear()
        hit = loaded[fast_key] = (prep.cov, kernel)
    return hit[1], _generated_middle(prep, method, max_iter, tol)


def _generated_middle(prep: _Prepared, method: str, max_iter: int, tol: Any) -> tuple:
    cov = prep.cov
    tol_user = -1.0 if tol is None else float(tol)
    mat = cov.cov if method == "paper" else cov.factor
    return (tol_user, RELATIVE_TOL, KKT_TOL, mat, *cov.white_nonzeros, max_iter)


def _specialised_args(
    linkage: Any, prep: _Prepared, method: str, max_iter: int, tol: Any, mode: str = "auto"
) -> tuple | None:
    """The kernel generated for this linkage and its arguments, or ``None`` (the generic kernel runs).

    Used where the batch is large (``SPECIALISE_MIN_ROWS``) or the kernel is
    already compiled (in this process or in the on-disk cache);
    ``mode`` is ``RECTIPOSE_SPECIALISE``'s value: ``"0"`` never, ``"1"`` compiles now.
    """
    if mode == "0":
        return None
    key = _generated_key(linkage, prep, method)
    if key is None:
        return None
    points, diagonal = key[1], key[3]
    gen = prep.desc.generated
    entry = gen.get(key)
    if not callable(entry):
        if entry is None and key in gen:  # its kernel could not be written before
            return None
        from . import _codegen

        if entry is None:
            write = _codegen.paper_source if method == "paper" else _codegen.exact_source
            source = write(linkage, points, linkage.dim, bool(diagonal))
            entry = gen[key] = _Pending(source, _codegen.compiled(source))
        if not entry.compiled and mode != "1":
            child = _compiling.get(entry.source)
            if child is not None and child.poll() is not None:  # compiled elsewhere (or failed there)
                entry.compiled = _codegen.compiled(entry.source)
            if not entry.compiled:
                # rows seen by this process: a table streamed in chunks counts as one large batch
                entry.rows += prep.theta0.shape[0]
                if entry.rows >= SPECIALISE_MIN_ROWS and child is None:
                    _compile_later(entry.source, prep, method)
                return None
        entry = _ready(gen, key, entry.source, _empty_call(prep, method))
        if entry is None:
            return None
    return entry, _generated_middle(prep, method, max_iter, tol)


def _compile_later(source: str, prep: _Prepared, method: str) -> None:
    """Compile a generated kernel in another process (once); calls after it is done use it.

    Numba's compiler holds a process-wide lock and mostly the GIL for the tens
    of seconds it takes, so compiling here would stall this process's other
    Numba calls; a child process keeps it out of the way (and finishes even
    if this program ends first).
    """
    from . import _codegen

    shapes = {
        "dof": prep.theta0.shape[1],
        "m": prep.targets.shape[1],
        "nseg": prep.lens.shape[1],
        "dim": prep.targets.shape[1] // prep.point_idx.shape[0],
    }
    with _lock:
        if source in _compiling:
            return
        try:
            _compiling[source] = _codegen.compile_elsewhere(source, shapes)
        except _codegen.UntrustedCache:  # warned about once already: no cache, the generic kernel runs
            _compiling[source] = _FAILED
        except OSError as exc:  # no writable cache directory, or no process to spare
            warnings.warn(
                f"rectipose: cannot compile generated kernels ({exc}); using the generic kernel", stacklevel=4
            )
            _compiling[source] = _FAILED


class _Failed:
    """A compile that could not start (``poll`` and ``wait`` as a finished process that failed)."""

    returncode = 1

    def poll(self) -> int:
        return 1

    def wait(self, timeout: float | None = None) -> int:
        return 1


_FAILED = _Failed()


def _ready(gen: dict, key: tuple, source: str, empty: tuple) -> Any:
    """Load (compiling if need be) a generated kernel; ``None``, with a warning, where that fails.

    The call with no rows compiles the kernel for the types of the real calls,
    so these never compile (nor fail) halfway through a batch.
    """
    from . import _codegen

    try:
        module = _codegen.load(source)
        if not _codegen.compiled(source):
            _note_compiling()
        module.rows(*empty)
    except _codegen.UntrustedCache:  # warned about once already: no cache, the generic kernel runs
        gen[key] = None
        return None
    except OSError as exc:  # no writable cache directory: the generic kernel does the work
        warnings.warn(
            f"rectipose: cannot write generated kernels ({exc}); using the generic kernel", stacklevel=2
        )
        gen[key] = None
        return None
    except Exception as exc:  # noqa: BLE001 - a kernel that does not compile must not stop rectify
        warnings.warn(
            f"rectipose: a generated kernel failed to compile ({type(exc).__name__}: {exc}); "
            "using the generic kernel (please report this)",
            stacklevel=2,
        )
        gen[key] = None
        return None
    gen[key] = module.rows
    return module.rows


def _empty_call(prep: _Prepared, method: str) -> tuple:
    """Arguments of a generated kernel's call with no rows, typed as the calls of ``prep``."""
    from . import _codegen

    cov = prep.cov
    dim = prep.targets.shape[1] // prep.point_idx.shape[0]
    mat = cov.cov if method == "paper" else cov.factor
    m, nseg = prep.targets.shape[1], prep.lens.shape[1]
    return _codegen.empty_call(prep.theta0.shape[1], m, nseg, dim, mat, cov.white_nonzeros)


def precompile(
    linkage: Any, target: Any, cov: Any = None, *, point: str | None = None, method: str = "paper"
) -> bool:
    """Compile now the kernels that calls ``rectify(linkage, theta, target, cov, ...)`` will use.

    Large batches compile a kernel generated for their linkage in the
    background, the first time on a machine (see the README's section on
    speed); this pays that one-time cost now instead, and loads what an
    earlier process compiled. Returns whether a generated kernel is ready
    (``False`` where Numba is missing or the call is one the compiled path
    does not take; such calls still work, on the generic kernel or NumPy).

    Parameters
    ----------
    linkage : Linkage
    target : array_like, shape (..., dim), or mapping of point name to such
        Targets as in the calls (only their shape and the points matter); a
        partial target ``{point: {"x": v}}`` runs on the generic kernel (no
        kernel is generated for it: ``False``).
    cov : array_like, shape (dof, dof), optional
    point : str, optional
    method : {"paper", "exact"}
    """
    from . import rectify

    if method not in ("paper", "exact"):
        raise ValueError(f"Expected method 'paper' or 'exact', got {method!r}")
    kernels = _load_kernels()
    theta = np.zeros(linkage.dof)
    if isinstance(target, Mapping):
        first = {
            name: {a: _first_row(v, 0) for a, v in val.items()}
            if isinstance(val, Mapping)
            else _first_row(val, linkage.dim)
            for name, val in target.items()
        }
    else:
        first = _first_row(target, linkage.dim)
    # the reference validates the arguments (and raises for bad ones)
    rectify(linkage, theta, first, cov, point=point, method=method, backend="numpy")
    if kernels is None:
        return False
    prep = _prepare(linkage, theta, first, cov, point, None, None)
    if prep is None:
        return False
    # the generic kernel (for the rows the generated one hands on), with inputs typed as the calls'
    kernel, args = _generic_call(kernels, prep, method)
    make, make_args = _products_call(kernels, prep, method)
    if _generic_state(kernel, args) != "ready" or _generic_state(make, make_args) != "ready":
        _note_compiling()
    kernel(*args)
    make(*make_args)
    _generic_ready[method] = True
    return _specialised_args(linkage, prep, method, 1, None, mode="1") is not None


def _first_row(target: Any, dim: int) -> Any:
    """The first row ``(dim,)`` of a target, or for ``dim`` 0 its first value (a partial target's)."""
    try:
        arr = as_real_array(target, "target")
    except ValueError:
        return target if dim == 0 else np.asarray(0.0)  # the reference reports it
    if dim == 0:
        return arr.reshape(-1)[0] if arr.size else arr
    if arr.ndim == 0 or arr.shape[-1] != dim or arr.size == 0:
        return arr  # the reference reports it
    return arr.reshape(-1, dim)[0]


def wait_for_compiles(timeout: float | None = None) -> bool:
    """Wait for the kernels being compiled in other processes; whether all of them compiled.

    ``timeout`` (seconds) bounds the whole wait: ``False`` if some compile is
    still running then.
    """
    import subprocess
    import time

    with _lock:
        children = list(_compiling.values())
    deadline = None if timeout is None else time.monotonic() + timeout
    for child in children:
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        try:
            if child.wait(timeout=left) != 0:
                return False
        except subprocess.TimeoutExpired:
            return False
    return True


def _inputs(prep: _Prepared) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The per-posture inputs a kernel takes first: ``theta0``, ``targets``, ``lens`` (read-only views).

    Read-only always, so each kernel has one compiled signature (the one a
    background compile makes) whatever the caller passes.
    """
    return _readonly(prep.theta0), _readonly(prep.targets), _readonly(prep.lens)


def _subset(prep: _Prepared, rows: np.ndarray) -> _Prepared:
    """The prepared call restricted to ``rows``."""
    return prep._replace(
        theta0=prep.theta0[rows],
        targets=prep.targets[rows] if prep.targets.shape[0] > 1 else prep.targets,
        lens=prep.lens[rows] if prep.lens.shape[0] > 1 else prep.lens,
    )


def _flagged(state: np.ndarray) -> np.ndarray:
    """Rows whose state is not 0 (``nonzero`` of a boolean array: ten times faster than of int8)."""
    return np.flatnonzero(state != 0)


def _solve(kernels, linkage, prep, theta, target, cov, point, lengths, method, max_iter, tol, strict):
    n = prep.theta0.shape[0]
    dof, dim = linkage.dof, linkage.dim
    empty = _buffers.empty if n >= SERIAL_BELOW else np.empty  # (small arrays are never pooled)
    th_out = empty((n, dof))
    pts_out = empty((n, linkage.n_points, dim))
    it_out = empty((n,), np.int64)
    res_out = empty((n,))
    dist_out = empty((n,))
    state = np.empty(n, dtype=np.int8)
    outs = (th_out, pts_out, it_out, res_out, dist_out, state)
    if n < SERIAL_BELOW:  # small batches take a generated kernel only if it is loaded already
        loaded = prep.desc.generated and _specialise_mode() != "0"
        special = _loaded_args(linkage, prep, method, max_iter, tol) if loaded else None
    else:
        special = _specialised_args(linkage, prep, method, max_iter, tol, _specialise_mode())
    generic_rows = n
    if special is None:
        kernel, middle = _kernel_args(kernels, prep, method, dim, max_iter, tol)
        _run(kernel, _inputs(prep), middle, outs)
    else:
        # the generated kernel takes the common path; the generic one finishes the rest
        _run(special[0], _inputs(prep), special[1], outs)  # (read-only views already)
        generic_rows = 0
        if state[0] if n == 1 else state.any():
            rest = _flagged(state)
            generic_rows = rest.size
            kernel, middle = _kernel_args(kernels, prep, method, dim, max_iter, tol)
            sub = tuple(out[rest] for out in outs)
            _run(kernel, _inputs(_subset(prep, rest)), middle, sub)
            for out, part in zip(outs, sub):
                out[rest] = part
    converged = state == 0
    if prep.cov.inv_sd != 1.0:
        if n == 1:
            dist_out[0] *= prep.cov.inv_sd  # (a scalar: 0.1 us, where the array operation takes 0.7)
        else:
            dist_out *= prep.cov.inv_sd
    if special is not None:  # only the rows the generic kernel took can be left for NumPy
        hard = rest[state[rest] != 0] if generic_rows else _NO_ROWS
    else:
        hard = _flagged(state) if (state[0] if n == 1 else state.any()) else _NO_ROWS
    if prep.lens is not prep.desc.default_lengths:
        # a negative length is no posture: the reference flags it "invalid length" (kernels would solve it)
        negative = np.any(prep.lens < 0, axis=1)
        if negative.any():
            rows = np.flatnonzero(negative) if negative.size > 1 else np.arange(n)
            hard = np.union1d(hard, rows)
    width = 2
    sub = None
    if hard.size:
        options = {"point": point, "method": method, "max_iter": max_iter, "tol": tol}
        sub = _reference_rows(linkage, prep, hard, cov, options)
        th_out[hard] = sub.theta
        pts_out[hard] = sub.points
        it_out[hard] = sub.iterations
        res_out[hard] = sub.residual
        dist_out[hard] = sub.distance
        converged[hard] = sub.converged
        width = max(width, sub.status.dtype.itemsize // 4)
    if sub is None:
        status = _OK_ONE.copy() if n == 1 else np.full(n, OK, dtype="<U2")
    else:
        status = np.full(n, OK, dtype=f"<U{width}")
        status[hard] = sub.status
    batch = prep.batch

    def build() -> dict:
        from .problem import linkage_problem

        problem, _, lens = linkage_problem(linkage, theta, target, cov, point=point, lengths=lengths, tol=tol)
        return {"problem": problem, "point_jacobians": point_jacobians_of(linkage, lens)}

    res = Rectification._of(
        theta=th_out.reshape(batch + (dof,)),
        points=pts_out.reshape(batch + (linkage.n_points, dim)),
        converged=converged.reshape(batch),
        iterations=it_out.reshape(batch),
        residual=res_out.reshape(batch),
        distance=dist_out.reshape(batch),
        status=status.reshape(batch),
        method=method,
        prediction=prep.theta0.reshape(batch + (dof,)),
        at_limit=None,
        _extra=_LazyExtra(
            build,
            backend="numba",
            kernel="generic" if special is None else "generated",
            generic_rows=int(generic_rows),
            fallback_rows=int(hard.size),
            range_of_motion=prep.desc.limits,
            linkage=linkage,
        ),
    )
    if strict:
        raise_if_failed(res)
    return res


class _LazyExtra(dict):
    """``Rectification._extra`` whose problem and point Jacobians are built on first use."""

    _LAZY = ("problem", "point_jacobians")

    def __init__(self, build: Any, **known: Any) -> None:
        super().__init__(known)
        self._build = build

    def __missing__(self, key: str) -> Any:
        if key in self._LAZY and self._build is not None:
            build, self._build = self._build, None
            self.update(build())
            return dict.__getitem__(self, key)
        raise KeyError(key)

    def get(self, key: str, default: Any = None) -> Any:
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key: object) -> bool:
        return (key in self._LAZY and self._build is not None) or dict.__contains__(self, key)
