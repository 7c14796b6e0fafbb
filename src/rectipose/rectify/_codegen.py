"""Straight-line kernels generated for one linkage: the fast path's fast path.

The generic kernels of :mod:`._kernels` read the linkage description at run
time, so every intermediate quantity of a posture (rotation, points, axes,
Jacobian, Gram matrix) goes through memory between loops. For a linkage
seen in a call, this module writes the same computation out as Python
source: forward kinematics, Jacobian and update unrolled over the angles,
with the linkage's constant offsets, directions and axes folded in (terms
that are exactly zero dropped, factors that are exactly one elided). One
posture's computation is then straight-line code on local variables, and the
loop over the postures of a block (:func:`lanes` at a time) is one loop that
LLVM turns into SIMD code with the intermediates in registers.

The generated module is written to a cache directory (``RECTIPOSE_CACHE_DIR``,
else ``$XDG_CACHE_HOME/rectipose`` or ``~/.cache/rectipose``, else a
temporary directory), named by the hash of its source, and imported from
there, so Numba caches its machine code next to it: a linkage's kernels
compile once per machine, not once per process. The cache is used only
where no other user can write to it (see "the cache's trust model" below).

A generated kernel follows the generic kernel's decisions exactly (same
margins, same hand-over rules). It handles the common path only; a posture
it cannot finish there (any decision too close to call, a failure, an
exact-method step that needs the line search to backtrack) gets state 1 and
is passed on to the generic kernel, which finishes it or hands it to NumPy.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import re
import stat
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

#: Postures per block of a generated kernel, by the widest vectors of the CPU Numba compiles
#: for: one vector of doubles with AVX-512 or AVX2 (elsewhere 4, two or more vectors). With
#: 512-bit vectors LLVM is told to use them in the
#: kernel (its X86 tuning prefers 256 bits otherwise), which took 14-15% off both kernels on
#: the machine of the README. On AVX2, eight lanes (two vectors) were 5-10% slower than four:
#: more intermediates than registers, and more lanes idle while the slowest posture of the
#: block converges. Every lane loop that computes runs over all lanes (unused lanes of the last
#: block compute on stale inputs and are not stored), so every posture takes the same vector
#: code wherever it sits in a batch; vector width never changes IEEE results.
WIDE_LANES, NARROW_LANES = 8, 4

_lock = threading.Lock()
_modules: dict[str, Any] = {}


def _after_fork_in_child() -> None:
    """A forked child gets a free lock (a thread of the parent may have held it while loading)."""
    global _lock
    _lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


class _Emitter:
    """Writes assignments of simplified scalar expressions (constants folded, zero terms dropped)."""

    def __init__(self, prefix: str) -> None:
        self.lines: list[str] = []
        self.prefix = prefix
        self.count = 0

    def let(self, expr: str) -> str:
        name = f"{self.prefix}{self.count}"
        self.count += 1
        self.lines.append(f"{name} = {expr}")
        return name

    def mul(self, a: Any, b: Any) -> Any:
        if isinstance(a, float) and isinstance(b, float):
            return a * b
        if isinstance(b, float):
            a, b = b, a
        if isinstance(a, float):
            if a == 0.0:
                return 0.0
            if a == 1.0:
                return b
            if a == -1.0:
                return self.let(f"-{b}")
        return self.let(f"{_lit(a)} * {_lit(b)}")

    def add(self, a: Any, b: Any) -> Any:
        if isinstance(a, float) and isinstance(b, float):
            return a + b
        if isinstance(a, float) and a == 0.0:
            return b
        if isinstance(b, float) and b == 0.0:
            return a
        return self.let(f"{_lit(a)} + {_lit(b)}")

    def sub(self, a: Any, b: Any) -> Any:
        if isinstance(a, float) and isinstance(b, float):
            return a - b
        if isinstance(b, float) and b == 0.0:
            return a
        if isinstance(a, float) and a == 0.0:
            return self.let(f"-{_lit(b)}")
        return self.let(f"{_lit(a)} - {_lit(b)}")

    def dot(self, xs: list[Any], ys: list[Any], start: Any = 0.0) -> Any:
        """``start + sum x_i y_i``, added left to right (zero terms dropped)."""
        total = start
        for x, y in zip(xs, ys):
            total = self.add(total, self.mul(x, y))
        return total

    def minus_dot(self, start: Any, xs: list[Any], ys: list[Any]) -> Any:
        """``start - sum x_i y_i``, each product subtracted in turn, left to right."""
        total = start
        for x, y in zip(xs, ys):
            total = self.sub(total, self.mul(x, y))
        return total


def _lit(value: Any) -> str:
    if isinstance(value, float):
        return f"({value!r})"
    return value


# ---------------------------------------------------------------------------- kinematics


def _chain(em: _Emitter, linkage: Any, tag: str = "") -> tuple[list, list]:
    """Emit forward kinematics: points ``P[i]`` (3 values each) and world axes ``W[k]``.

    The angle ``k``'s sine and cosine are the variables ``s{tag}{k}``,
    ``c{tag}{k}`` (bound by the caller); segment ``i``'s length is ``ln{i}``.
    """
    R: list[list[Any]] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    P: list[list[Any]] = [[0.0, 0.0, 0.0]]
    W: list[list[Any]] = []
    axes = np.asarray(linkage.axes_local, dtype=float).reshape(-1, 3)
    seg_of = np.asarray(linkage.dof_segment)
    for i in range(linkage.n_segments):
        if linkage.has_offset[i]:
            off = np.asarray(linkage.offsets[i], dtype=float)
            R = [[em.dot(R[r], [float(off[t, col]) for t in range(3)]) for col in range(3)] for r in range(3)]
        for k in np.flatnonzero(seg_of == i):
            a = [float(v) for v in axes[k]]
            W.append([em.dot(R[r], a) for r in range(3)])
            s, c = f"s{tag}{k}", f"c{tag}{k}"
            code = _axis_code(a)
            if code is not None:
                ax, sign = code
                u, v = [(1, 2), (2, 0), (0, 1)][ax]
                sg = s if sign > 0 else em.let(f"-{s}")
                for r in range(3):
                    x, y = R[r][u], R[r][v]
                    R[r][u] = em.add(em.mul(c, x), em.mul(sg, y))
                    R[r][v] = em.sub(em.mul(c, y), em.mul(sg, x))
            else:
                x, y, z = a
                t = em.let(f"1.0 - {c}")
                u = (x, y, z)

                def ttt(i: int, j: int, t=t, u=u) -> Any:  # (1 - c) u_i u_j, rounded as the generic kernel
                    return em.mul(em.mul(t, u[i]), u[j])

                rot = [
                    [em.add(c, ttt(0, 0)), em.add(em.mul(s, -z), ttt(0, 1)), em.add(em.mul(s, y), ttt(0, 2))],
                    [em.add(em.mul(s, z), ttt(1, 0)), em.add(c, ttt(1, 1)), em.add(em.mul(s, -x), ttt(1, 2))],
                    [em.add(em.mul(s, -y), ttt(2, 0)), em.add(em.mul(s, x), ttt(2, 1)), em.add(c, ttt(2, 2))],
                ]
                R = [[em.dot(R[r], [rot[q][col] for q in range(3)]) for col in range(3)] for r in range(3)]
        d = [float(v) for v in linkage.directions[i]]
        ln = f"ln{i}"
        P.append([em.add(P[i][r], em.mul(ln, em.dot(R[r], d))) for r in range(3)])
    return P, W


def _evaluate(em: _Emitter, linkage: Any, theta: list[str], points: tuple[int, ...], dim: int, tag: str):
    """Emit the sines and cosines of ``theta``, the chain, the constraint rows and the miss.

    Returns ``(P, W, c, miss, big)``: points, world axes, constraint values
    ``c[r]`` (``r = q * dim + x``), the name of ``|c|`` and a condition that
    every angle is small enough for the polynomial sine.
    """
    for k, t in enumerate(theta):
        em.lines.append(f"s{tag}{k}, c{tag}{k} = _sincos({t})")
    P, W = _chain(em, linkage, tag)
    c = [em.sub(P[j][x], f"TG[{q * dim + x}, b]") for q, j in enumerate(points) for x in range(dim)]
    miss = _norm(em, c)
    big = " and ".join(f"abs({t}) < _BIG_ANGLE" for t in theta)
    return P, W, c, miss, big


def _axis_code(axis: list[float]) -> tuple[int, int] | None:
    for i in range(3):
        unit = [0.0, 0.0, 0.0]
        unit[i] = 1.0
        if axis == unit:
            return i, 1
        unit[i] = -1.0
        if axis == unit:
            return i, -1
    return None


def _cross(em: _Emitter, w: list, d: list) -> list:
    return [
        em.sub(em.mul(w[1], d[2]), em.mul(w[2], d[1])),
        em.sub(em.mul(w[2], d[0]), em.mul(w[0], d[2])),
        em.sub(em.mul(w[0], d[1]), em.mul(w[1], d[0])),
    ]


def _jacobian(em: _Emitter, linkage: Any, P: list, W: list, points: tuple[int, ...], dim: int):
    """Constraint rows' Jacobian ``J[r][k]`` (``r = q * dim + x``) and the points' 3-D columns.

    Returns ``(J, cols)`` with ``cols[q][k]`` the 3 values of ``d P_j / d theta_k``
    for constrained point ``q`` (zero where angle ``k`` does not move it).
    """
    seg_of = np.asarray(linkage.dof_segment)
    rows: list[list[Any]] = []
    columns = []
    for j in points:
        cols = []
        for k in range(linkage.dof):
            i = int(seg_of[k])
            if i >= j:
                cols.append([0.0, 0.0, 0.0])
            else:
                lever = [em.sub(P[j][x], P[i][x]) for x in range(3)]
                cols.append(_cross(em, W[k], lever))
        columns.append(cols)
        for x in range(dim):
            rows.append([cols[k][x] for k in range(linkage.dof)])
    return rows, columns


# ---------------------------------------------------------------------------- small linear algebra


def _norm(em: _Emitter, xs: list) -> str:
    """``|x|``: the squares summed left to right, then the square root (``_kernels._norm``)."""
    return em.let(f"math.sqrt({_lit(em.dot(xs, xs))})")


def _cholesky(em: _Emitter, A: list, m: int) -> tuple[list, list, list]:
    """Cholesky of the lower triangle ``A[i][j]`` (``_kernels._cholesky``).

    Returns ``L`` (reciprocals on the diagonal), the pivots and the names of
    the pivot-positive flags.
    """
    L: list[list[Any]] = [[0.0] * m for _ in range(m)]
    pivots, flags = [], []
    for j in range(m):
        acc = em.minus_dot(A[j][j], L[j][:j], L[j][:j])
        piv = em.let(_lit(acc)) if isinstance(acc, float) else acc
        pivots.append(piv)
        flags.append(em.let(f"{piv} > 0.0"))
        L[j][j] = em.let(f"1.0 / math.sqrt({piv} if {piv} > 0.0 else 1.0)")
        for i in range(j + 1, m):
            L[i][j] = em.mul(em.minus_dot(A[i][j], L[i][:j], L[j][:j]), L[j][j])
    return L, pivots, flags


def _rcond_bound(em: _Emitter, A: list, L: list, pivots: list, m: int) -> str:
    """Lower bound on the reciprocal condition number of ``A``, as ``_kernels._rcond_bound`` computes it.

    (From the reciprocal pivots ``L[i][i]``.)
    """
    tr: Any = 0.0
    for i in range(m):
        tr = em.add(tr, A[i][i])
    inv = em.let(f"1.0 / {_lit(tr)} if {_lit(tr)} > 0.0 else 0.0")
    prod: Any = 1.0
    for i in range(m):
        r = L[i][i]
        prod = em.let(f"{_lit(prod)} * ({inv} / ({r} * {r}))")
    for _ in range(m - 1):
        prod = em.let(f"{prod} * {float(m - 1)!r}")
    return prod


def _small_solve(em: _Emitter, A: list, c: list, m: int) -> tuple[list, str]:
    """``y = -A^-1 c`` for 2 or 3 rows by the adjugate, as ``_kernels._solve2`` / ``_solve3``.

    Returns ``y`` and the name of the flag that ``A`` is safely positive definite.
    """
    if m == 2:
        a00, a10, a11 = A[0][0], A[1][0], A[1][1]
        det = em.sub(em.mul(a00, a11), em.mul(a10, a10))
        tr = em.add(a00, a11)
        square = em.mul(tr, tr)
        ok = em.let(
            f"({_lit(a00)} > 0.0) and ({_lit(det)} > 0.0) and ({_lit(det)} > _SAFE_RCOND * {_lit(square)})"
        )
        inv = em.let(f"-1.0 / ({_lit(det)} if {ok} else 1.0)")
        y0 = em.mul(em.sub(em.mul(a11, c[0]), em.mul(a10, c[1])), inv)
        y1 = em.mul(em.sub(em.mul(a00, c[1]), em.mul(a10, c[0])), inv)
        return [y0, y1], ok
    a00, a10, a11, a20, a21, a22 = A[0][0], A[1][0], A[1][1], A[2][0], A[2][1], A[2][2]
    k00 = em.sub(em.mul(a11, a22), em.mul(a21, a21))
    k10 = em.sub(em.mul(a21, a20), em.mul(a10, a22))
    k20 = em.sub(em.mul(a10, a21), em.mul(a11, a20))
    k11 = em.sub(em.mul(a00, a22), em.mul(a20, a20))
    k21 = em.sub(em.mul(a10, a20), em.mul(a00, a21))
    k22 = em.sub(em.mul(a00, a11), em.mul(a10, a10))
    det = em.add(em.add(em.mul(a00, k00), em.mul(a10, k10)), em.mul(a20, k20))
    tr = em.add(em.add(a00, a11), a22)
    cube = em.mul(em.mul(tr, tr), tr)
    ok = em.let(
        f"({_lit(a00)} > 0.0) and ({_lit(k22)} > 0.0) and ({_lit(det)} > 0.0) "
        f"and (4.0 * {_lit(det)} > _SAFE_RCOND * {_lit(cube)})"
    )
    inv = em.let(f"-1.0 / ({_lit(det)} if {ok} else 1.0)")
    adj = [[k00, k10, k20], [k10, k11, k21], [k20, k21, k22]]
    y = []
    for row in adj:
        acc = em.add(em.add(em.mul(row[0], c[0]), em.mul(row[1], c[1])), em.mul(row[2], c[2]))
        y.append(em.mul(acc, inv))
    return y, ok


def _forward_subst(em: _Emitter, L: list, rhs: list, m: int) -> list:
    u: list[Any] = []
    for i in range(m):
        u.append(em.mul(em.minus_dot(rhs[i], L[i][:i], u), L[i][i]))
    return u


def _back_subst(em: _Emitter, L: list, rhs: list, m: int) -> list:
    y: list[Any] = [0.0] * m
    for i in range(m - 1, -1, -1):
        y[i] = em.mul(em.minus_dot(rhs[i], [L[k][i] for k in range(i + 1, m)], y[i + 1 :]), L[i][i])
    return y


def _chol_solve(em: _Emitter, L: list, rhs: list, m: int) -> list:
    """Solve ``L L^T y = rhs`` (``L`` with reciprocals on its diagonal, as ``_kernels._chol_solve``)."""
    return _back_subst(em, L, _forward_subst(em, L, rhs, m), m)


# ---------------------------------------------------------------------------- the kernels' frame

_TEMPLATE = '''\
"""Generated by rectipose.rectify._codegen ({method} method; do not edit)."""
# the helpers and constants imported below come from _kernels.py {kernels}: Numba's cache does not see
# a change there, so its hash is part of this source (and of the module's name)
import math
import numpy as np
from numba import njit
from rectipose.rectify._kernels import (
    _sincos, ACTIVE, DONE, HARD, _BIG_ANGLE, _TOL_MARGIN, _ABS_MARGIN, _SAFE_RCOND, _KKT_MARGIN,
    _MERIT_MARGIN, _SLOPE_MARGIN, _CONVEX_MARGIN, _FAST_MAX_ITER, _CONTRACTION, _ARMIJO, _CONVEX_EIG,
    _wide_vectors,
)

L = {lanes}


@njit(nogil=True, cache=True, fastmath=False, error_model="numpy", boundscheck=False)
def rows(theta0, targets, lens, tol_user, rel_tol, kkt_tol, mat, w_row, w_col, w_val, max_iter,
         th_out, pts_out, it_out, res_out, dist_out, state_out):
{wide}    n = theta0.shape[0]
    per_t = targets.shape[0] > 1
    per_l = lens.shape[0] > 1
{mat_loads}
    # every quantity of the block's lanes in one array, at offsets known when compiling (row * L + lane),
    # so that LLVM sees every dependence between the loop's loads and stores and vectorises the lanes
    S = np.zeros({n_rows} * L)
    # inputs shared by every posture are laid out once
    if not per_t:
        for k in range({m}):
            v = targets[0, k]
            for b in range(L):
                S[({TG} + k) * L + b] = v
    if not per_l:
        for k in range({nseg}):
            v = lens[0, k]
            for b in range(L):
                S[({LN} + k) * L + b] = v
    for start in range(0, n, L):
        nb = min(L, n - start)
        for k in range({dof}):
            for b in range(nb):
                S[({TH0} + k) * L + b] = theta0[start + b, k]
        if per_t:
            for k in range({m}):
                for b in range(nb):
                    S[({TG} + k) * L + b] = targets[start + b, k]
        if per_l:
            for k in range({nseg}):
                for b in range(nb):
                    S[({LN} + k) * L + b] = lens[start + b, k]
        for b in range(L):
{first}
        for _pass in range(_FAST_MAX_ITER + 1):
            count = 0
            for b in range(nb):
                count += 1 if S[{ST} * L + b] == ACTIVE else 0
            if count == 0:
                break
            for b in range(L):
{body}
        for k in range({dof}):
            for b in range(nb):
                th_out[start + b, k] = S[({TH} + k) * L + b]
        for p in range({npts}):
            for x in range({dim}):
                for b in range(nb):
                    pts_out[start + b, p, x] = S[({PT} + p * {dim} + x) * L + b]
        for b in range(nb):
            it_out[start + b] = np.int64(S[{IT} * L + b])
            res_out[start + b] = S[{MS} * L + b]
            state_out[start + b] = 0 if S[{ST} * L + b] == DONE else 1
        for b in range(L):
            S[{DS} * L + b] = 0.0
            S[{DA} * L + b] = 0.0
        cur = -1
        for e in range(w_row.shape[0]):
            if w_row[e] != cur:
                for b in range(L):
                    S[{DS} * L + b] += S[{DA} * L + b] * S[{DA} * L + b]
                    S[{DA} * L + b] = 0.0
                cur = w_row[e]
            w = w_val[e]
            kk = w_col[e]
            for b in range(L):
                S[{DA} * L + b] += w * (S[({TH} + kk) * L + b] - S[({TH0} + kk) * L + b])
        for b in range(L):
            S[{DS} * L + b] = math.sqrt(S[{DS} * L + b] + S[{DA} * L + b] * S[{DA} * L + b])
        for b in range(nb):
            dist_out[start + b] = S[{DS} * L + b]
'''

_VECTORS = ("TH0", "TH", "Z", "TG", "LN", "PT", "EV")
_SCALARS = ("TOL", "SC", "ST", "IT", "MU", "MP", "MS", "DS", "DA")
_VECTOR_REF = re.compile(r"\b(" + "|".join(_VECTORS) + r")\[(\d+), b\]")
_SCALAR_REF = re.compile(r"\b(" + "|".join(_SCALARS) + r")\[b\]")


def _layout(dof: int, rank: int, m: int, nseg: int, n_points: int, n_spill: int) -> dict[str, int]:
    """Rows of the lane workspace ``S``."""
    sizes = {"TH0": dof, "TH": dof, "Z": rank, "TG": m, "LN": nseg, "PT": n_points, "EV": n_spill}
    sizes.update({name: 1 for name in _SCALARS})
    rows, at = {}, 0
    for name, size in sizes.items():
        rows[name] = at
        at += size
    rows["n_rows"] = at
    return rows


def _locate(lines: list[str], rows: dict[str, int], width: int) -> list[str]:
    """``TH[3, b]``, ``ST[b]``, ... as elements of the workspace ``S`` (``width`` lanes)."""
    out = []
    for line in lines:
        line = _VECTOR_REF.sub(lambda mt: f"S[{(rows[mt.group(1)] + int(mt.group(2))) * width} + b]", line)
        line = _SCALAR_REF.sub(lambda mt: f"S[{rows[mt.group(1)] * width} + b]", line)
        out.append(line)
    return out


def _indent(lines: list[str], depth: int) -> str:
    pad = "    " * depth
    return "\n".join(pad + line for line in lines)


class _Spill:
    """Values carried from one pass to the next through the ``EV`` array (constants stay constants)."""

    def __init__(self) -> None:
        self.layout: list[list[Any]] = []

    def store(self, em: _Emitter, groups: list[list[Any]]) -> None:
        """Emit the stores of ``groups`` (lists of values); the layout must be the same every time."""
        slot = 0
        layout = []
        for group in groups:
            shape = []
            for value in group:
                if isinstance(value, str):
                    em.lines.append(f"EV[{slot}, b] = {value}")
                    shape.append(slot)
                    slot += 1
                else:
                    shape.append(value)
            layout.append(shape)
        if self.layout and self.layout != layout:
            raise AssertionError("spilled values differ between evaluations")
        self.layout = layout

    def load(self, em: _Emitter) -> list[list[Any]]:
        return [[em.let(f"EV[{v}, b]") if isinstance(v, int) else v for v in group] for group in self.layout]

    @property
    def size(self) -> int:
        return max(1, sum(isinstance(v, int) for group in self.layout for v in group))


@functools.lru_cache(maxsize=1)
def lanes() -> int:
    """Postures per block: ``WIDE_LANES`` where Numba compiles for AVX-512, else ``NARROW_LANES``.

    Read from the CPU features Numba compiles for: ``NUMBA_CPU_FEATURES``
    where set (``NUMBA_CPU_NAME=generic`` sets none), else the host's as
    Numba sees them (``NUMBA_ENABLE_AVX=0`` removes AVX-512 too).
    """
    from numba.core import config
    from numba.core.codegen import get_host_cpu_features

    features = config.CPU_FEATURES if config.CPU_FEATURES is not None else get_host_cpu_features()
    return WIDE_LANES if "+avx512f" in features.split(",") else NARROW_LANES


@functools.lru_cache(maxsize=1)
def _kernels_hash() -> str:
    """Hash of ``_kernels.py``, whose helpers (``_sincos``) and constants a generated kernel imports."""
    try:
        text = Path(__file__).with_name("_kernels.py").read_bytes()
    except OSError:  # pragma: no cover - a package without its sources: its version stands in
        from rectipose import __version__

        text = __version__.encode()
    return hashlib.sha256(text).hexdigest()[:16]


def _source(method: str, linkage: Any, dim: int, m: int, rank: int, mat_loads: list[str], first, body) -> str:
    nseg = linkage.n_segments
    lines, n_spill = body
    rows = _layout(linkage.dof, rank, m, nseg, (nseg + 1) * dim, n_spill)
    width = lanes()
    return _TEMPLATE.format(
        method=method,
        kernels=_kernels_hash(),
        lanes=width,
        wide="    _wide_vectors()\n" if width == WIDE_LANES else "",
        dof=linkage.dof,
        rank=rank,
        m=m,
        nseg=nseg,
        npts=nseg + 1,
        dim=dim,
        mat_loads=_indent(mat_loads, 1),
        first=_indent(_locate(first, rows, width), 3),
        body=_indent(_locate(lines, rows, width), 4),
        **rows,
    )


def _lane_start(em: _Emitter, linkage: Any, m: int, rank: int) -> None:
    """A lane's first state from its inputs (``_kernels._load_block``): missing values make it ``HARD``."""
    checks = [f"TH0[{k}, b]" for k in range(linkage.dof)] + [f"TG[{r}, b]" for r in range(m)]
    checks += [f"LN[{i}, b]" for i in range(linkage.n_segments)]
    em.lines.append("st = ACTIVE")
    for v in checks:
        em.lines.append(f"st = st if {v} - {v} == 0.0 else HARD")
    sc: Any = 0.0
    for i in range(linkage.n_segments):
        sc = em.add(sc, f"LN[{i}, b]") if i else em.let(f"0.0 + LN[{i}, b]")
    em.lines += [
        f"sc = {_lit(sc)} if {_lit(sc)} > 0.0 else 1.0",
        "SC[b] = sc",
        "TOL[b] = tol_user if tol_user > 0.0 else rel_tol * sc",
        "ST[b] = st",
        "IT[b] = 0.0",
        "MU[b] = 0.0",
        "MP[b] = 0.0",
    ]
    em.lines += [f"TH[{k}, b] = TH0[{k}, b]" for k in range(linkage.dof)]
    em.lines += [f"Z[{s}, b] = 0.0" for s in range(rank)]


def _lane_inputs(em: _Emitter, linkage: Any) -> None:
    for i in range(linkage.n_segments):
        em.lines.append(f"ln{i} = LN[{i}, b]")
    em.lines += ["st = ST[b]", "it = IT[b]", "mu = MU[b]", "tol = TOL[b]", "sc = SC[b]"]


def _write_point_outputs(em: _Emitter, P: list, dim: int, cond: str | None) -> None:
    for p, point in enumerate(P):
        for x in range(dim):
            v = _lit(point[x])
            row = p * dim + x
            em.lines.append(
                f"PT[{row}, b] = {v}" if cond is None else f"PT[{row}, b] = {v} if {cond} else PT[{row}, b]"
            )


# ---------------------------------------------------------------------------- the paper kernel


def _paper_evaluation(
    em: _Emitter, linkage: Any, theta: list[str], points, dim: int, tag: str, spill: _Spill
):
    """Evaluate, decide (``_kernels._decide_miss``) and spill ``J``, ``c``.

    Reads ``st``, ``it`` and ``MP[b]`` (the previous miss); writes the lane's
    outputs (angles, points, miss) and state.
    """
    P, W, c, miss, big = _evaluate(em, linkage, theta, points, dim, tag)
    J, _ = _jacobian(em, linkage, P, W, points, dim)
    em.lines += [
        f"miss = {miss}",
        "near = abs(miss - tol) <= _TOL_MARGIN * tol + _ABS_MARGIN * sc",
        "done = miss <= tol",
        f"bad = not (miss <= 1.7976931348623157e308) or not ({big})",
        "last = (it >= max_iter) or (it >= _FAST_MAX_ITER)",
        "wander = (it > 0.0) and not (miss <= _CONTRACTION * MP[b])",
        # angles too large for the polynomial sine are the generic kernel's (libm), whatever the miss
        f"near = near or not ({big})",
        "new = HARD if near else (DONE if done else (HARD if (bad or last or wander) else ACTIVE))",
        "st = new if st == ACTIVE else st",
        "MP[b] = miss",
        "MS[b] = miss",
        "ST[b] = st",
        "IT[b] = it",
    ]
    for k, t in enumerate(theta):
        em.lines.append(f"TH[{k}, b] = {t}")
    _write_point_outputs(em, P, dim, None)
    spill.store(em, [[v for row in J for v in row], list(c)])


def paper_source(linkage: Any, points: tuple[int, ...], dim: int, diagonal: bool) -> str:
    """Source of the generated paper kernel for ``linkage`` (constrained ``points``, ``dim``).

    A pass of a lane is one update of the generic kernel followed by the
    evaluation at the new angles (forward kinematics, Jacobian, the decision);
    the Jacobian and constraint values are carried to the next pass, so the
    pass that finds the last lane of a block converged does no update.
    """
    dof = linkage.dof
    m = len(points) * dim
    spill = _Spill()
    first = _Emitter("f")
    _lane_start(first, linkage, m, dof)
    _lane_inputs(first, linkage)
    _paper_evaluation(first, linkage, [first.let(f"TH[{k}, b]") for k in range(dof)], points, dim, "", spill)

    em = _Emitter("v")
    _lane_inputs(em, linkage)
    flat, c = spill.load(em)
    J = [flat[r * dof : (r + 1) * dof] for r in range(m)]
    if diagonal:
        JS = [[em.mul(J[r][k], f"cv{k}_{k}") for k in range(dof)] for r in range(m)]
    else:
        col = [[f"cv{ll}_{k}" for ll in range(dof)] for k in range(dof)]
        JS = [[em.dot(J[r], col[k]) for k in range(dof)] for r in range(m)]
    A = [[em.dot(JS[r], J[s]) if s <= r else 0.0 for s in range(m)] for r in range(m)]
    if m in (2, 3):
        y, ok = _small_solve(em, A, c, m)
    else:
        Lc, pivots, flags = _cholesky(em, A, m)
        bound = _rcond_bound(em, A, Lc, pivots, m)
        y = _chol_solve(em, Lc, [em.sub(0.0, v) if isinstance(v, str) else -v for v in c], m)
        ok = f"({' and '.join(flags)}) and ({bound} > _SAFE_RCOND)"
    em.lines += [
        "act = st == ACTIVE",
        f"go = act and ({ok})",
        "st = HARD if act and not go else st",
        "it = it + (1.0 if go else 0.0)",
    ]
    theta = []
    for k in range(dof):
        d = em.dot([JS[r][k] for r in range(m)], y)
        theta.append(em.let(f"TH[{k}, b] + {_lit(d)} if go else TH[{k}, b]"))
    _paper_evaluation(em, linkage, theta, points, dim, "", spill)
    if diagonal:
        cov_loads = [f"cv{k}_{k} = mat[{k}, {k}]" for k in range(dof)]
    else:
        cov_loads = [f"cv{ll}_{k} = mat[{ll}, {k}]" for ll in range(dof) for k in range(dof)]
    return _source("paper", linkage, dim, m, dof, cov_loads, first.lines, (em.lines, spill.size))


# ---------------------------------------------------------------------------- the exact kernel


def _theta(em: _Emitter, dof: int, z: list, diagonal: bool) -> list[str]:
    """``theta~ + L z`` (``L`` diagonal: ``lf{k}``; dense: ``lf{k}_{s}``), as ``_kernels._theta_of``."""
    out = []
    for k in range(dof):
        if diagonal:
            lz = em.mul(f"lf{k}", z[k])
        else:
            lz = em.dot([f"lf{k}_{s}" for s in range(len(z))], z)
        out.append(em.let(f"TH0[{k}, b] + {_lit(lz)}"))
    return out


def _whitened(em: _Emitter, J: list, dof: int, diagonal: bool) -> list:
    """``G = J L`` (``_kernels._whiten``)."""
    if diagonal:
        return [[em.mul(row[s], f"lf{s}") for s in range(dof)] for row in J]
    return [[em.dot(row, [f"lf{k}_{s}" for k in range(dof)]) for s in range(dof)] for row in J]


def _exact_values(em: _Emitter, linkage: Any, z: list, points, dim: int, diagonal: bool) -> dict:
    """Emit the evaluation at ``z``: angles, chain, Jacobian, ``G``, Gram factor, multiplier, stationarity."""
    dof = linkage.dof
    m = len(points) * dim
    th = _theta(em, dof, z, diagonal)
    P, W, c, miss, big = _evaluate(em, linkage, th, points, dim, "e")
    J, cols = _jacobian(em, linkage, P, W, points, dim)
    G = _whitened(em, J, dof, diagonal)
    A = [[em.dot(G[r], G[s]) if s <= r else 0.0 for s in range(m)] for r in range(m)]
    GL, pivots, flags = _cholesky(em, A, m)
    bound = _rcond_bound(em, A, GL, pivots, m)
    lam = [em.sub(0.0, v) for v in _chol_solve(em, GL, [em.dot(G[r], z) for r in range(m)], m)]
    V = [em.add(z[t], em.dot([G[r][t] for r in range(m)], lam)) for t in range(dof)]
    finite_g: Any = 0.0
    for r in range(m):
        for t in range(dof):
            if isinstance(G[r][t], str):
                finite_g = em.add(finite_g, em.sub(G[r][t], G[r][t]))
    return {
        "z": z, "theta": th, "P": P, "W": W, "cols": cols, "c": c, "miss": miss, "big": big,
        "GL": GL, "flags": flags, "bound": bound, "lam": lam, "stat": _norm(em, V), "zn": _norm(em, z),
        "finite_g": finite_g,
    }  # fmt: skip


def _exact_decision(em: _Emitter, ev: dict, dim: int, m: int, spill: _Spill, cond: str | None) -> None:
    """The reference's decision at an evaluation (``_kernels._exact_decide``); outputs, state and spill.

    Spilled for Newton's step: world axes, the points' Jacobian columns, the
    multiplier, the Gram factor, the constraint values and the miss. With
    ``cond``, only lanes where it holds take the evaluation (the others keep
    their outputs and state).
    """
    miss, zn, stat = ev["miss"], ev["zn"], ev["stat"]
    em.lines += [
        f"broken = not ({miss} - {miss} == 0.0) or not ({_lit(ev['finite_g'])} == 0.0) or not ({ev['big']})",
        f"sing = not (({' and '.join(ev['flags'])}) and {ev['bound']} > _SAFE_RCOND)",
        f"miss_near = abs({miss} - tol) <= _TOL_MARGIN * tol + _ABS_MARGIN * sc",
        f"kkt = kkt_tol * {zn}",
        f"kkt_near = ({zn} > 0.0) and (abs({stat} - kkt) <= _KKT_MARGIN * kkt)",
        f"hit = {miss} <= tol",
        f"done = hit and ({stat} <= kkt)",
        "last = (it >= max_iter) or (it >= _FAST_MAX_ITER)",
        "new = HARD if (broken or sing or miss_near or (hit and kkt_near)) else "
        "(DONE if done else (HARD if last else ACTIVE))",
        "st = new if st == ACTIVE else st" if cond is None else f"st = new if {cond} else st",
        "ST[b] = st",
        "IT[b] = it",
        "MU[b] = mu",
    ]
    outputs = [("MS[b]", miss)] + [(f"TH[{k}, b]", t) for k, t in enumerate(ev["theta"])]
    outputs += [(f"Z[{s}, b]", v) for s, v in enumerate(ev["z"])]
    for target, value in outputs:
        em.lines.append(
            f"{target} = {_lit(value)}"
            if cond is None
            else f"{target} = {_lit(value)} if {cond} else {target}"
        )
    _write_point_outputs(em, ev["P"], dim, cond)
    GL = ev["GL"]
    flat_cols = [v for q in ev["cols"] for col in q for v in col]
    flat_w = [v for w in ev["W"] for v in w]
    flat_gl = [GL[i][j] for i in range(m) for j in range(i + 1)]
    spill.store(em, [flat_w, flat_cols, ev["lam"], flat_gl, list(ev["c"]), [miss]])


def exact_source(linkage: Any, points: tuple[int, ...], dim: int, diagonal: bool) -> str:
    """Source of the generated exact-method kernel (factor square: diagonal, or dense).

    A pass of a lane is one SQP iteration of the generic kernel on its
    common path: Newton's step by the range-space method where Gershgorin
    certifies the Lagrangian's Hessian positive definite, the Gauss-Newton
    fallback, the full step, and the evaluation there (which is the next
    iteration's: the accepted trial point is the new iterate). A lane that
    would need the null-space method, a second-order correction or a
    backtrack is handed on (state 1).
    """
    dof = linkage.dof
    rank = dof
    m = len(points) * dim
    if m >= rank:
        raise ValueError("the generated exact kernel needs fewer constraint rows than angles")
    spill = _Spill()
    first = _Emitter("f")
    _lane_start(first, linkage, m, rank)
    _lane_inputs(first, linkage)
    z0 = [first.let(f"Z[{s}, b]") for s in range(rank)]
    _exact_decision(first, _exact_values(first, linkage, z0, points, dim, diagonal), dim, m, spill, None)

    em = _Emitter("v")
    _lane_inputs(em, linkage)
    z = [em.let(f"Z[{s}, b]") for s in range(rank)]
    flat_w, flat_cols, lam, flat_gl, c, (miss,) = spill.load(em)
    W = [flat_w[3 * k : 3 * k + 3] for k in range(dof)]
    cols = [
        [flat_cols[(q * dof + k) * 3 : (q * dof + k) * 3 + 3] for k in range(dof)] for q in range(len(points))
    ]
    J = [[cols[q][k][x] for k in range(dof)] for q in range(len(points)) for x in range(dim)]
    G = _whitened(em, J, dof, diagonal)
    GL: list[list[Any]] = [[0.0] * m for _ in range(m)]
    it_gl = iter(flat_gl)
    for i in range(m):
        for j in range(i + 1):
            GL[i][j] = next(it_gl)
    # Hessian of the Lagrangian: H[k][l] = sum_q (lam_q x w_k) . dP_q / d theta_l
    seg_of = np.asarray(linkage.dof_segment)
    H: list[list[Any]] = [[0.0] * dof for _ in range(dof)]
    for q, j in enumerate(points):
        lx, ly = lam[q * dim], lam[q * dim + 1]
        for k in range(dof):
            if not seg_of[k] < j:
                continue
            w = W[k]
            if dim == 3:
                lz = lam[q * dim + 2]
                ax = [em.sub(em.mul(ly, w[2]), em.mul(lz, w[1])),
                      em.sub(em.mul(lz, w[0]), em.mul(lx, w[2])),
                      em.sub(em.mul(lx, w[1]), em.mul(ly, w[0]))]  # fmt: skip
            else:
                ax = [
                    em.mul(ly, w[2]),
                    em.sub(0.0, em.mul(lx, w[2])),
                    em.sub(em.mul(lx, w[1]), em.mul(ly, w[0])),
                ]
            for ll in range(k, dof):
                H[k][ll] = em.add(H[k][ll], em.dot(ax, cols[q][ll]))
    for k in range(dof):
        for ll in range(k):
            H[k][ll] = H[ll][k]
    if diagonal:
        HZ = [[em.mul(em.mul(f"lf{r}", f"lf{s}"), H[r][s]) if s <= r else 0.0 for s in range(rank)]
              for r in range(rank)]  # fmt: skip
        for r in range(rank):
            HZ[r][r] = em.add(1.0, HZ[r][r])
        for r in range(rank):
            for s in range(r):
                HZ[s][r] = HZ[r][s]
    else:
        T = [[em.dot(H[k], [f"lf{kk}_{s}" for kk in range(dof)]) for s in range(rank)] for k in range(dof)]
        # the lower triangle, mirrored (``_kernels._lagrangian_hessian``)
        HZ = [[em.dot([f"lf{k}_{r}" for k in range(dof)], [T[k][s] for k in range(dof)]) if s <= r else 0.0
               for s in range(rank)] for r in range(rank)]  # fmt: skip
        for r in range(rank):
            HZ[r][r] = em.add(1.0, HZ[r][r])
        for r in range(rank):
            for s in range(r):
                HZ[s][r] = HZ[r][s]
    # Gershgorin's certificate that HZ is positive definite (``_kernels._convexity_certificate``)
    gc: Any = None
    top: Any = 0.0
    for i in range(rank):
        off: Any = 0.0
        for jj in range(rank):
            if jj != i:
                off = em.add(off, em.let(f"abs({_lit(HZ[i][jj])})"))
        g = em.sub(HZ[i][i], off)
        gc = g if gc is None else em.let(f"{_lit(g)} if {_lit(g)} < {_lit(gc)} else {_lit(gc)}")
        a = em.let(f"abs({_lit(HZ[i][i])})")
        top = em.let(f"{a} if {a} > {_lit(top)} else {_lit(top)}")
    em.lines.append(f"sure = {_lit(gc)} > _CONVEX_EIG + _CONVEX_MARGIN * (1.0 + {_lit(top)})")
    # range-space step: (G HZ^-1 G^T) lam = c - G HZ^-1 z, dz = -HZ^-1 (z + G^T lam)
    HL, _, hflags = _cholesky(
        em, [[HZ[r][s] if s <= r else 0.0 for s in range(rank)] for r in range(rank)], rank
    )
    XG = [_forward_subst(em, HL, G[r], rank) for r in range(m)]
    SG = [[em.dot(XG[r1], XG[r2]) if r2 <= r1 else 0.0 for r2 in range(m)] for r1 in range(m)]
    SGL, _, sflags = _cholesky(em, SG, m)
    YV = _forward_subst(em, HL, z, rank)
    lamr = _chol_solve(em, SGL, [em.minus_dot(c[r], XG[r], YV) for r in range(m)], m)
    V2 = [em.dot([XG[r][i] for r in range(m)], lamr, YV[i]) for i in range(rank)]
    dz = [em.sub(0.0, v) for v in _back_subst(em, HL, V2, rank)]
    em.lines += [
        "act = st == ACTIVE",
        # no certificate, or a failed factorisation: the generic kernel's null-space path
        f"st = HARD if act and not (sure and ({' and '.join(hflags + sflags)})) else st",
        "act = st == ACTIVE",
    ]
    # merit slope and the penalty parameter (``_kernels._merit_slope``)
    mur = em.let(f"max(mu, 2.0 * {_norm(em, lamr)})")
    slope: Any = 0.0
    dsum: Any = 0.0
    for r in range(rank):
        t = em.mul(z[r], dz[r])
        slope = em.add(slope, t)
        dsum = em.add(dsum, em.let(f"abs({_lit(t)})"))
    slope = em.sub(slope, em.mul(mur, miss))
    em.lines += [
        f"slope = {_lit(slope)}",
        f"scale = {_lit(dsum)} + {mur} * {miss}",
        "near = not (slope - slope == 0.0) or (abs(slope) <= _SLOPE_MARGIN * scale)",
        "st = HARD if act and near else st",
        "gn = act and not near and (slope >= 0.0)",
    ]
    # Gauss-Newton where Newton's step is no descent direction (``_kernels._gauss_newton``)
    u = _chol_solve(em, GL, [em.sub(c[r], em.dot(G[r], z)) for r in range(m)], m)
    dzg = [em.sub(em.sub(0.0, z[t]), em.dot([G[r][t] for r in range(m)], u)) for t in range(rank)]
    mug = em.let(f"max(mu, 2.0 * {_norm(em, u)})")
    slg = em.sub(em.dot(z, dzg), em.mul(mug, miss))
    em.lines += [
        f"mur = {mug} if gn else {mur}",
        f"slope = {_lit(slg)} if gn else slope",
        f"st = HARD if gn and not ({_lit(slg)} - {_lit(slg)} == 0.0) else st",
        "act = st == ACTIVE",
        "mu = mur if act else mu",
    ]
    step = [em.let(f"{_lit(dzg[r])} if gn else {_lit(dz[r])}") for r in range(rank)]
    em.lines += [f"phi0 = 0.5 * {_lit(em.dot(z, z))} + mur * {miss}", "slack = 1e-14 * (1.0 + abs(phi0))"]
    # the full step, tried first (``_kernels._merit_test``); its evaluation is the next iterate's
    zt = [em.add(z[r], em.mul(1.0, step[r])) for r in range(rank)]
    trial = _exact_values(em, linkage, zt, points, dim, diagonal)
    zt2 = em.dot(zt, zt)
    em.lines += [
        "armijo = _ARMIJO * 1.0 * slope",
        f"merit = 0.5 * {_lit(zt2)} + mu * {trial['miss']}",
        "rhs = phi0 + armijo + slack",
        "band = _MERIT_MARGIN * (abs(merit) + abs(phi0) + abs(armijo)) + 1e-12 * mu * sc",
        "close = (abs(merit - rhs) <= band) or not (merit - merit == 0.0)",
        # a close call, or a rejected full step (second-order correction, backtracking): hand on
        "st = HARD if act and (close or not (merit <= rhs)) else st",
        "act = st == ACTIVE",
        "it = it + 1.0 if act else it",
    ]
    _exact_decision(em, trial, dim, m, spill, "act")
    if diagonal:
        fac_loads = [f"lf{k} = mat[{k}, {k}]" for k in range(dof)]
    else:
        fac_loads = [f"lf{k}_{s} = mat[{k}, {s}]" for k in range(dof) for s in range(rank)]
    return _source("exact", linkage, dim, m, rank, fac_loads, first.lines, (em.lines, spill.size))


# ---------------------------------------------------------------------------- loading


def cache_dir() -> Path:
    """Where generated kernels (and Numba's cache of them) are kept."""
    env = os.environ.get("RECTIPOSE_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rectipose"


def _module_name(source: str) -> str:
    """The generated module's name: its source's hash (so a changed kernel is a new file and cache)."""
    return "rectipose_kernel_" + hashlib.sha256(source.encode()).hexdigest()[:20]


# ---------------------------------------------------------------------------- the cache's trust model
#
# What is in the cache runs as this user: Python source we import and Numba's index, which it
# unpickles. So a cache directory is used only if nobody else can write to it: each level of it
# (the cache directory, ``kernels``, ``kernels/__pycache__``) is a real directory (no symbolic
# link) owned by this user and not writable by group or others (levels we create are made 0700),
# and each directory above it is owned by this user or root and, if writable by others, sticky
# (as /tmp). A directory that fails is never read nor written; the first failure in a process is
# reported by one warning, and without a trusted directory the generic kernels do the work.
# Files are created with O_EXCL under random names and renamed into place (never written through
# a link), a kernel source that is a symbolic link or another user's is refused, and the module
# that runs is the source generated in this process, never the file's contents (nor a .pyc).


class UntrustedCache(OSError):
    """No cache directory this process may trust (reported once per process by a warning)."""


_warned_untrusted = False
_UID = os.geteuid() if hasattr(os, "geteuid") else None


def _distrust(path: str, *, own: bool) -> str | None:
    """Why directory ``path`` may not be trusted, or ``None``.

    ``own``: a level of the cache (no link, owned by this user, writable by it
    alone); otherwise a directory above it (owned by this user or root; if
    writable by others, sticky).
    """
    try:
        st = os.lstat(path) if own else os.stat(path)
    except OSError as exc:
        return f"{path}: {exc.strerror}"
    if stat.S_ISLNK(st.st_mode):
        return f"{path} is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return f"{path} is not a directory"
    if st.st_uid != _UID and (own or st.st_uid != 0):
        return f"{path} is owned by uid {st.st_uid}, not by this user (uid {_UID})"
    if st.st_mode & 0o022 and (own or not st.st_mode & stat.S_ISVTX):
        return f"{path} is writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _secure_dirs(root: Path, levels: tuple[str, ...], create: bool = True) -> Path:
    """``root / levels...``, created 0700 where missing, if every level and parent is trusted.

    Raises ``UntrustedCache`` naming the first directory that is not
    (``FileNotFoundError`` for a missing one, with ``create=False``).
    """
    if _UID is None:  # pragma: no cover - not POSIX: no owners to check
        path = root.joinpath(*levels)
        path.mkdir(parents=True, exist_ok=True)
        return path
    root = Path(os.path.abspath(root))
    above = Path(os.path.realpath(root.parent))
    for parent in (*reversed(above.parents), above):  # from "/" down; create the missing ones 0700
        if create and not parent.exists():
            try:
                os.mkdir(parent, 0o700)
            except FileExistsError:
                pass
        reason = _distrust(str(parent), own=False)
        if reason:
            raise UntrustedCache(reason)
    path = root
    for level in ("", *levels):
        path = path / level if level else path
        if not create and not os.path.lexists(path):
            raise FileNotFoundError(path)
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:
            pass
        reason = _distrust(str(path), own=True)
        if reason:
            raise UntrustedCache(reason)
    return path


def _warn_untrusted(reason: str) -> None:
    global _warned_untrusted
    if not _warned_untrusted:
        _warned_untrusted = True
        import warnings

        warnings.warn(
            f"rectipose: not using the kernel cache ({reason}); compiled kernels are not cached there",
            stacklevel=4,
        )


def _kernel_dir(create: bool = True) -> Path:
    """The trusted directory of generated modules.

    ``RECTIPOSE_CACHE_DIR`` (only it, where set), else the user's cache
    directory, else a per-user temporary one.

    Raises ``UntrustedCache`` (having warned once per process) where none is
    usable, ``OSError`` where none is writable.
    """
    if os.environ.get("RECTIPOSE_CACHE_DIR"):
        roots = [cache_dir()]
    else:
        user = getattr(os, "getuid", lambda: "user")()
        roots = [cache_dir(), Path(tempfile.gettempdir()) / f"rectipose-{user}"]
    untrusted = None
    for root in roots:
        try:
            folder = _secure_dirs(root, ("kernels", "__pycache__"), create).parent
            _check_numba_dir(create)
            return folder
        except UntrustedCache as exc:
            untrusted = untrusted or str(exc)
            _warn_untrusted(untrusted)
        except OSError:
            continue
    if untrusted:
        raise UntrustedCache(untrusted)
    raise OSError("no writable directory for generated kernels (set RECTIPOSE_CACHE_DIR)")


def _check_numba_dir(create: bool = True) -> None:
    """``NUMBA_CACHE_DIR``, where set, holds Numba's index of our kernels: it must be trusted too."""
    if "numba" not in sys.modules and not os.environ.get("NUMBA_CACHE_DIR"):
        return
    from numba.core import config

    if config.CACHE_DIR:
        _secure_dirs(Path(config.CACHE_DIR), (), create)


def numba_cache_trusted(py_func: Any) -> bool:
    """Whether the directory where Numba caches the functions of ``py_func``'s file may be trusted.

    That is the directory Numba picks (``NUMBA_CACHE_DIR``, else the
    ``__pycache__`` next to the file where writable, else Numba's user-wide
    cache directory): it and the directories above it must be owned by this
    user or root and writable by nobody else (above it, sticky directories
    such as /tmp excepted). Where not (warned once per process), the caller
    compiles without a disk cache. ``True`` where Numba finds no directory (it
    then caches nothing).
    """
    if _UID is None:  # pragma: no cover - not POSIX
        return True
    try:
        from numba.core.caching import CacheImpl

        file = py_func.__code__.co_filename
        for locator in CacheImpl._locator_classes:
            found = locator.from_function(py_func, file)
            if found is not None:
                break
        else:
            return True
        path = Path(os.path.realpath(found.get_cache_path()))
    except Exception:  # noqa: BLE001 - Numba's internals changed: trust the package's directory as before
        return True
    for folder in (*reversed(path.parents), path):
        reason = _distrust(str(folder), own=False)
        if reason is None and folder == path:
            st = os.stat(folder)
            if st.st_mode & 0o022:  # the cache directory itself: no sticky exception
                reason = f"{folder} is writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
        if reason:
            _warn_untrusted(f"{reason}; the generic kernels compile in memory in each process")
            return False
    return True


def _read_own(path: Path) -> str | None:
    """The text of regular file ``path`` if this user's (``None`` if missing); never follows a link."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        return None
    except OSError as exc:
        if os.path.islink(path):
            raise UntrustedCache(f"{path} is a symbolic link") from exc
        raise
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise UntrustedCache(f"{path} is not a regular file")
        if _UID is not None and st.st_uid != _UID:
            raise UntrustedCache(f"{path} is owned by uid {st.st_uid}, not by this user (uid {_UID})")
        return f.read().decode("utf-8", errors="replace")


def write_atomic(folder: Path, name: str, data: bytes) -> Path:
    """Write ``folder / name`` at once: a new file (``O_EXCL``, mode 0600, random name) renamed into place.

    A reader sees the old file or the whole new one, never part of it; a link
    at the destination is replaced, never written through.
    """
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, folder / name)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return folder / name


def load(source: str) -> Any:
    """Import the generated module with this source (written to the cache directory once).

    The module runs ``source`` itself, compiled under the file's name (so
    Numba caches its machine code next to the file): what is on disk is never
    executed.
    """
    name = _module_name(source)
    module = _modules.get(name)
    if module is not None:
        return module
    with _lock:
        module = _modules.get(name)
        if module is not None:
            return module
        path = _write(name, source)
        module = _exec_module(name, path, source)
        _modules[name] = module
        return module


def _exec_module(name: str, path: Path, source: str) -> Any:
    """A module ``name`` running ``source`` as if it were imported from ``path`` (no .pyc)."""
    import types

    module = types.ModuleType(name)
    module.__file__ = str(path)
    code = compile(source, str(path), "exec", dont_inherit=True)
    sys.modules[name] = module
    try:
        exec(code, module.__dict__)  # noqa: S102 - our own generated source
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def _write(name: str, source: str) -> Path:
    """The file of module ``name`` in the trusted kernel directory, holding ``source``."""
    folder = _kernel_dir()
    path = folder / f"{name}.py"
    try:
        existing = _read_own(path)
    except UntrustedCache as exc:
        _warn_untrusted(str(exc))
        raise
    if existing != source:
        _remove_stale_temporaries(folder)
        write_atomic(folder, path.name, source.encode())
    return path


def _remove_stale_temporaries(folder: Path, age: float = 3600.0) -> None:
    """Remove our temporary files older than ``age`` seconds (left by a process killed while writing)."""
    import time

    now = time.time()
    for tmp in folder.glob(".rectipose_kernel_*.tmp"):
        with contextlib.suppress(OSError):
            st = os.lstat(tmp)
            if stat.S_ISREG(st.st_mode) and st.st_uid == _UID and now - st.st_mtime > age:
                os.unlink(tmp)


def _numba_index_dir(py_file: Path) -> Path | None:
    """Where Numba keeps the cache index of functions defined in ``py_file`` (its first locator)."""
    from numba.core import config
    from numba.core.caching import _CacheLocator

    if config.CACHE_DIR:
        return Path(config.CACHE_DIR) / _CacheLocator.get_suitable_cache_subpath(str(py_file))
    return py_file.parent / "__pycache__"


def compiled(source: str) -> bool:
    """Whether the kernel with this source is loaded in this process or in Numba's on-disk cache."""
    name = _module_name(source)
    if name in _modules:
        return True
    try:
        folder = _kernel_dir(create=False)
        index = _numba_index_dir(folder / f"{name}.py")
        return index is not None and any(index.glob(f"{name}.*.nbi"))
    except (OSError, ImportError):
        return False


# ---------------------------------------------------------------------------- compiling in another process


def compile_elsewhere(source: str, shapes: dict[str, int]) -> subprocess.Popen:
    """Start a Python process that compiles the kernel with this source into Numba's disk cache.

    Compiling a generated kernel takes tens of seconds and Numba's compiler
    holds a lock (and mostly the GIL) in the process that runs it, so it runs
    elsewhere: the calling process keeps rectifying (and loading other
    kernels), and takes the compiled kernel from the cache once it is there.
    The child outlives a parent that ends first, so the next process finds it.
    ``shapes`` gives ``dof``, ``m`` (constraint rows), ``nseg`` and ``dim``.
    """
    path = _write(_module_name(source), source)
    return spawn([str(path)] + [str(shapes[k]) for k in ("dof", "m", "nseg", "dim")])


def spawn(args: list[str]) -> subprocess.Popen:
    """``python -m rectipose.rectify._codegen ARGS`` in a new session, importing this rectipose.

    The child finds the package where this process found it (its directory
    goes first on ``PYTHONPATH``), so it compiles the same kernels.
    """
    package_root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    return subprocess.Popen(
        [sys.executable, "-m", "rectipose.rectify._codegen", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        env=env,
    )


def empty_call(dof: int, m: int, nseg: int, dim: int, mat: np.ndarray, white: tuple) -> tuple:
    """Arguments of a generated kernel's call with no rows (compiles it for the real calls' types).

    The inputs are read-only, as ``rectify.fast`` passes them.
    """
    inputs = [np.empty((0, dof)), np.zeros((1, m)), np.ones((1, nseg))]
    for a in inputs:
        a.flags.writeable = False
    return (
        *inputs,
        -1.0,
        1e-9,
        1e-9,
        mat,
        *white,
        1,
        np.empty((0, dof)),
        np.empty((0, nseg + 1, dim)),
        np.empty(0, dtype=np.int64),
        np.empty(0),
        np.empty(0),
        np.empty(0, dtype=np.int8),
    )


@contextlib.contextmanager
def _one_compile(tag: str, poll: float = 0.5, stale: float = 600.0) -> Any:
    """One compile of ``tag`` at a time on this machine: wait while another live process holds it.

    The claim is a file ``.compiling-<tag>-<hash>`` in the kernel directory
    (``O_EXCL``, holding the pid; the hash names Numba's cache directory and
    the kernels' source), removed when done; the claim of a dead holder, or
    one older than ``stale`` seconds (a stopped process, a reused pid), is
    taken over. Without a trusted kernel directory there is no claim
    (compiles may then run side by side: slower, not wrong).
    """
    import time

    from numba.core import config

    what = f"{config.CACHE_DIR}|{Path(__file__).resolve()}|{_kernels_hash()}|{sys.version}"
    try:
        path = _kernel_dir() / f".compiling-{tag}-{hashlib.sha256(what.encode()).hexdigest()[:12]}"
    except OSError:
        yield
        return
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    while True:
        try:
            fd = os.open(path, flags, 0o600)
        except FileExistsError:
            try:
                holder = int((_read_own(path) or "0").strip() or 0)
            except (OSError, ValueError):
                holder = 0
            try:
                young = time.time() - os.lstat(path).st_mtime < stale
            except OSError:
                young = False
            if holder and holder != os.getpid() and alive(holder) and young:
                time.sleep(poll)  # another process compiles it: when it is done, the cache has it
                continue
            with contextlib.suppress(OSError):
                os.unlink(path)  # a dead process's claim
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        break
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (exists and, where ``/proc`` says, is not a zombie)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - a pid reused by another user's process
        return False
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[-1].split()[0] != b"Z"
    except (OSError, IndexError):  # pragma: no cover - not Linux
        return True


def _main(argv: list[str]) -> int:
    """``python -m rectipose.rectify._codegen PATH DOF M NSEG DIM``: compile one generated kernel.

    ``--generic METHOD``: compile the generic kernel of ``METHOD`` instead.
    """
    if argv[:1] == ["--generic"]:
        from . import fast

        with _one_compile(f"generic-{argv[1]}"):
            fast._compile_generic(argv[1])
        return 0
    path = Path(argv[0])
    dof, m, nseg, dim = (int(v) for v in argv[1:5])
    for folder in (path.parent, path.parent / "__pycache__"):  # the parent checked them; so does the child
        reason = _distrust(str(folder), own=True)
        if reason:
            raise UntrustedCache(reason)
    source = _read_own(path)
    if source is None or _module_name(source) != path.stem:
        raise UntrustedCache(f"{path} is not the kernel its name says")
    module = _exec_module(path.stem, path, source)
    white = (np.arange(dof, dtype=np.int64), np.arange(dof, dtype=np.int64), np.ones(dof))
    module.rows(*empty_call(dof, m, nseg, dim, np.eye(dof), white))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
