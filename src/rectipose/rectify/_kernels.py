"""Numba kernels of the fast path: the paper iteration and the exact SQP, per posture.

Imported lazily by :mod:`rectipose.rectify.fast` (importing this module imports
Numba; compilation happens on first call and is cached next to this file).

Layout. Postures are processed in blocks of ``BLOCK`` rows in
structure-of-arrays form: quantity ``q`` of posture ``b`` of the block sits at
``X[q * BLOCK + b]``. Every arithmetic loop runs over the postures of a block
and is straight-line code (selects, no branches), so LLVM turns it into SIMD
instructions; the loops over angles, segments and matrix entries sit outside
and are driven by the linkage description arrays, so one compiled kernel
serves every linkage (chains and trees, angles and slides). Sines and cosines are evaluated by a branch-free
polynomial (fdlibm's kernels after a Cody-Waite reduction) that vectorises
too; huge or non-finite angles use ``math.sin``/``math.cos`` instead. After
every update the postures still iterating are moved to the front of the block
(``_compact``), so the loops only run over them.

Rows as views. Where LLVM cannot prove a row's offset non-negative (one
computed from a linkage array, or from a loop variable times a runtime
size), a loop over a block reads row ``q`` through a view,
``Xq = X[q * BLOCK :]`` then ``Xq[b]``, not as ``X[q * BLOCK + b]``. Numba
wraps negative indices around (``i < 0`` means ``i + len``), and LLVM keeps
that test per element where it cannot drop it, which turns the loop's
contiguous loads and stores into gathers and scatters. ``b`` runs from 0,
so ``Xq[b]`` needs no test (offsets such as ``r * BLOCK`` with ``r`` from a
``range`` are proven and stay as they are). The arithmetic is
the same either way, bit for bit; the views made the exact method's dense
steps 3 to 8 times faster (``_reduced``: 105 to 18 us a posture on the
56-coordinate body).

Memory. A kernel call allocates one workspace of a few hundred kilobytes
and carves the block's arrays from it, each starting on a 4 KiB boundary
plus a cache-line offset of its own: arrays whose addresses agree in the
low 12 bits make the CPU's store buffer see false dependencies between
their loads and stores ("4K aliasing"), which costs a third of the speed.
Helpers are compiled without the reference-counting runtime (``_nrt=False``):
with it, every call that passes arrays pays atomic reference counts.

Exactness. The kernels follow the NumPy reference (``paper.py``, ``exact.py``)
step by step. Floating-point rounding differs (different summation order,
Cholesky, range-space and null-space solves instead of LU), so every discrete
decision of the reference (converged, singular, convex, descent, Armijo
acceptance) is taken here only when its margin clearly exceeds that rounding;
a posture whose decision falls inside the margin, that fails in any way
(missing values, singular, not converged, out of reach), or whose path may
amplify rounding (the paper's miss not shrinking by a quarter per update, more than
``_FAST_MAX_ITER`` updates) is marked ``HARD`` and handed back to the NumPy
reference. No fast-math: the arithmetic rounds as IEEE says, identically in
vector and scalar code, and every choice of code path is made per posture,
so a posture's answer does not depend on the batch it comes in.

Linkage description (see :class:`rectipose.Linkage`; ``fast._describe``
writes it): a tree of segments in topological order (a serial chain is the
tree whose parent of segment ``i`` is point ``i``, and runs through the same
operations as a chain-only kernel would). Per coordinate: ``axis_code
(dof,)`` 0/1/2 for +X/+Y/+Z, 3/4/5 for -X/-Y/-Z, 6 for a general axis given
in ``axes (dof, 3)``; ``slide (dof,)`` 1 for a slide (a translation of the
joint origin along its world axis, before the segment's rotations, as
``kinematics.chain``); ``lever (dof,)`` the row of the point array holding
the coordinate's joint origin. Per segment: ``seg_start (n_segments + 1,)``
the first coordinate of each segment; ``has_offset``, ``offsets (n_segments,
3, 3)``, ``directions (n_segments, 3)``; ``tree (n_segments, 4)`` its parent
point, the saved frame it starts from (``-1``: the frame being built goes
on, ``-2``: the root's), the slot its distal point's frame is saved in
(``-1``: none) and its joint origin's row (the parent point, or a row after
the points for a segment with slides). ``moves (n_points, dof)`` 1 where
the coordinate is on the path from the point to the root (elsewhere the
Jacobian column and the second derivatives are zero); ``root (4, 3)`` the
root's rotation and, in row 3, its position. Constrained points
``point_idx (n_targets,)``; constraint rows ``rows (m, 2)``: row ``r`` is
axis ``rows[r, 1]`` of constrained point ``rows[r, 0]`` (an index into
``point_idx``), so a partial target is one row per given axis.
"""

from __future__ import annotations

import math
import os

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ._codegen import numba_cache_trusted

#: Postures per block (structure-of-arrays width). 64 rather than 128: the exact method's
#: dense steps sweep matrices of ``rank**2`` rows, half a megabyte a block on a 47-coordinate
#: problem, which then stays in a 1 MiB level-2 cache (exact 10-15 % faster on the benchmark
#: body, paper unchanged, measured in turns); results are the same bits at any width.
BLOCK = 64

#: Row states inside a block: iterating, solved (its result is final), handed to NumPy, unused.
ACTIVE = 0.0
DONE = 1.0
HARD = 2.0
EMPTY = 4.0

#: Angles beyond this magnitude use libm's sin/cos (the polynomial's reduction is exact below).
_BIG_ANGLE = 1.0e5

# Relative margins around the reference's thresholds (decisions closer than this go to NumPy).
_TOL_MARGIN = 1e-4  # around the miss tolerance, relative
_ABS_MARGIN = 1e-13  # around the miss tolerance, relative to the linkage size
_SAFE_RCOND = 1e-8  # lower bound on rcond(J Sigma J^T) the kernels accept
_KKT_MARGIN = 1e-3  # around the stationarity tolerance, relative
_MERIT_MARGIN = 1e-11  # around the Armijo test, relative to the merit values
_SLOPE_MARGIN = 1e-9  # around slope >= 0, relative to its terms
_CONVEX_MARGIN = 1e-10  # around the reduced-Hessian eigenvalue threshold, relative
_FAST_MAX_ITER = 12  # postures needing more updates go to NumPy
_CONTRACTION = 0.75  # paper: each update must shrink the miss by a quarter at least

# The exact method's constants (exact.py).
_ARMIJO = 1e-4
_MAX_BACKTRACK = 40
_CONVEX_EIG = 1e-8


def _cache_probe() -> None:
    """A function of this file, for asking where Numba would cache this file's kernels."""


#: Compile once and cache next to this file (``RECTIPOSE_NUMBA_CACHE=0`` compiles afresh), or where
#: Numba caches otherwise; not where that directory could be written by another user (see
#: ``_codegen.numba_cache_trusted``).
_CACHE = os.environ.get("RECTIPOSE_NUMBA_CACHE", "1") != "0" and numba_cache_trusted(_cache_probe)
#: No fast-math: every operation rounds as IEEE says, the same in vector and scalar code, so a posture's
#: answer does not depend on where in a block (or in which batch) it is computed.
_FM = False


# ---------------------------------------------------------------------------- elementary


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``llvm.fma``: the CPU's fused multiply-add).

    Exact IEEE semantics whatever the CPU: where it has no FMA instruction,
    LLVM calls the C library's ``fma``, slower but with the same bits. Used
    only by name, never by LLVM's choice (no fast-math contraction), so
    vector and scalar code round the same.
    """
    if not all(isinstance(t, types.Float) for t in (a, b, c)):
        return None
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [double], ir.FunctionType(double, [double] * 3))
        a, b, c = (context.cast(builder, v, t, types.float64) for v, t in zip(args, signature.args))
        return builder.call(fn, [a, b, c])

    return sig, codegen


@intrinsic
def _wide_vectors(typingctx):
    """Let LLVM vectorise the calling function with 512-bit vectors where the CPU has them.

    Sets the function attribute ``"prefer-vector-width"="512"`` (clang's
    ``-mprefer-vector-width``) on the function that calls it: LLVM's X86
    tuning prefers 256 bits for AVX-512 CPUs, and Numba's setting for that is
    process-wide. (``llvmlite`` knows no string attributes, so the set is
    extended directly.) No effect on a CPU without 512-bit vectors.
    """

    def codegen(context, builder, signature, args):
        try:
            set.add(builder.function.attributes, '"prefer-vector-width"="512"')
        except Exception:  # pragma: no cover - llvmlite's attribute set changed: LLVM's default width
            pass
        return context.get_dummy_value()

    return types.none(), codegen


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _sincos(x):
    """``sin(x), cos(x)``: a Cody-Waite reduction by pi/2, fdlibm's polynomials by Horner's rule.

    The three steps of the reduction and the Horner steps of the polynomials
    are fused multiply-adds (the first reduction step is exact either way:
    ``k`` times the first constant is exact); ``r * r``, ``r * z`` and
    ``z * z`` are plain products.
    """
    k = np.rint(x * 0.6366197723675814)
    r = _fma(-k, 1.5707963267341256, x)
    r = _fma(-k, 6.077100506506192e-11, r)
    r = _fma(-k, 2.0222662487959506e-21, r)
    z = r * r
    p = _fma(z, 1.58969099521155010221e-10, -2.50507602534068634195e-08)
    p = _fma(z, p, 2.75573137070700676789e-06)
    p = _fma(z, p, -1.98412698298579493134e-04)
    p = _fma(z, p, 8.33333333332248946124e-03)
    p = _fma(z, p, -1.66666666666666324348e-01)
    s = _fma(r * z, p, r)
    q = _fma(z, -1.13596475577881948265e-11, 2.08757232129817482790e-09)
    q = _fma(z, q, -2.75573143513906633035e-07)
    q = _fma(z, q, 2.48015872894767294178e-05)
    q = _fma(z, q, -1.38888888888741095749e-03)
    q = _fma(z, q, 4.16666666666666019037e-02)
    c = _fma(z * z, q, _fma(-0.5, z, 1.0))
    quadrant = k - 4.0 * np.floor(k * 0.25)
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if quadrant >= 2.0 else sn
    cs = -cs if (quadrant == 1.0) | (quadrant == 2.0) else cs
    return sn, cs


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _sincos_block(n, dof, TH, S, C):
    """Sines and cosines of the block's angles: the polynomial, and libm for huge or non-finite angles.

    Every angle is treated on its own (never by what else is in the block),
    so a posture's result does not depend on the batch it comes in.
    """
    for k in range(dof):
        o = k * BLOCK
        for b in range(n):
            s, c = _sincos(TH[o + b])
            S[o + b] = s
            C[o + b] = c
    big = 0.0
    for k in range(dof):
        o = k * BLOCK
        for b in range(n):
            a = abs(TH[o + b])
            big = a if a > big else big
    if not big < _BIG_ANGLE:
        for k in range(dof):
            o = k * BLOCK
            for b in range(n):
                x = TH[o + b]
                if not abs(x) < _BIG_ANGLE:
                    S[o + b] = math.sin(x)
                    C[o + b] = math.cos(x)


# ---------------------------------------------------------------------------- kinematics
@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _turn_columns(n, R, S, C, sk, sg, u, v):
    """``R <- R @ rot``: columns ``u' = c u + s v``, ``v' = c v - s u`` (``u``, ``v`` literal)."""
    B = BLOCK
    Sk = S[sk:]
    Ck = C[sk:]
    R0u, R0v = R[u * B :], R[v * B :]
    R1u, R1v = R[(3 + u) * B :], R[(3 + v) * B :]
    R2u, R2v = R[(6 + u) * B :], R[(6 + v) * B :]
    for b in range(n):
        s = sg * Sk[b]
        c = Ck[b]
        x0, y0 = R0u[b], R0v[b]
        x1, y1 = R1u[b], R1v[b]
        x2, y2 = R2u[b], R2v[b]
        R0u[b] = c * x0 + s * y0
        R0v[b] = c * y0 - s * x0
        R1u[b] = c * x1 + s * y1
        R1v[b] = c * y1 - s * x1
        R2u[b] = c * x2 + s * y2
        R2v[b] = c * y2 - s * x2


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _copy_rows(n, rows, SRC, DST):
    """``DST = SRC`` over ``rows`` rows of the block's slots (a frame: 9 rows)."""
    B = BLOCK
    for i in range(rows):
        Si = SRC[i * B :]
        Di = DST[i * B :]
        for b in range(n):
            Di[b] = Si[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _forward(
    n,
    TH,
    LN,
    S,
    C,
    R,
    P,
    W,
    F,
    want_axes,
    n_seg_used,
    axis_code,
    axes,
    seg_start,
    has_offset,
    offsets,
    directions,
    tree,
    slide,
    root,
):
    """Points P (3 per point) and world axes W (3 per coordinate) of the block, as ``kinematics.chain``.

    One pass from the root outwards. ``R`` is the frame being built; a segment
    whose parent is not the previous segment's distal point starts from the
    frame saved for its parent (in ``F``, slot ``tree[i, 1]``, or the root's
    for ``-2``), and a point that later segments branch from has its frame
    saved (slot ``tree[i, 2]``). Slides (``slide[k]``) move the joint origin,
    held at row ``tree[i, 3]`` of ``P`` (the parent point where the segment
    has none), along their world axis before the segment's rotations. The
    world axes of slides are computed whatever ``want_axes`` says.
    """
    dof = axis_code.shape[0]
    _sincos_block(n, dof, TH, S, C)
    B = BLOCK
    R0, R1, R2 = R[0:], R[B:], R[2 * B :]
    R3, R4, R5 = R[3 * B :], R[4 * B :], R[5 * B :]
    R6, R7, R8 = R[6 * B :], R[7 * B :], R[8 * B :]
    for x in range(9):
        v = root[x // 3, x % 3]
        Rx = R[x * B :]
        for b in range(n):
            Rx[b] = v
    for x in range(3):
        v = root[3, x]
        Px = P[x * B :]
        for b in range(n):
            Px[b] = v
    for i in range(n_seg_used):
        load = tree[i, 1]
        if load >= 0:
            _copy_rows(n, 9, F[9 * load * B :], R)
        elif load == -2:
            for x in range(9):
                v = root[x // 3, x % 3]
                Rx = R[x * B :]
                for b in range(n):
                    Rx[b] = v
        if has_offset[i]:
            o00, o01, o02 = offsets[i, 0, 0], offsets[i, 0, 1], offsets[i, 0, 2]
            o10, o11, o12 = offsets[i, 1, 0], offsets[i, 1, 1], offsets[i, 1, 2]
            o20, o21, o22 = offsets[i, 2, 0], offsets[i, 2, 1], offsets[i, 2, 2]
            for b in range(n):
                a0, a1, a2 = R0[b], R1[b], R2[b]
                b0, b1, b2 = R3[b], R4[b], R5[b]
                c0, c1, c2 = R6[b], R7[b], R8[b]
                R0[b] = a0 * o00 + a1 * o10 + a2 * o20
                R1[b] = a0 * o01 + a1 * o11 + a2 * o21
                R2[b] = a0 * o02 + a1 * o12 + a2 * o22
                R3[b] = b0 * o00 + b1 * o10 + b2 * o20
                R4[b] = b0 * o01 + b1 * o11 + b2 * o21
                R5[b] = b0 * o02 + b1 * o12 + b2 * o22
                R6[b] = c0 * o00 + c1 * o10 + c2 * o20
                R7[b] = c0 * o01 + c1 * o11 + c2 * o21
                R8[b] = c0 * o02 + c1 * o12 + c2 * o22
        p0 = 3 * tree[i, 0] * B
        for k in range(seg_start[i], seg_start[i + 1]):
            code = axis_code[k]
            sk = k * B
            Wx = W[3 * k * B :]
            Wy = W[(3 * k + 1) * B :]
            Wz = W[(3 * k + 2) * B :]
            if want_axes or slide[k] != 0:
                if code < 6:
                    col = code % 3
                    sg = 1.0 if code < 3 else -1.0
                    Ra = R[col * B :]
                    Rb = R[(3 + col) * B :]
                    Rc = R[(6 + col) * B :]
                    for b in range(n):
                        Wx[b] = sg * Ra[b]
                        Wy[b] = sg * Rb[b]
                        Wz[b] = sg * Rc[b]
                else:
                    a0, a1, a2 = axes[k, 0], axes[k, 1], axes[k, 2]
                    for x in range(3):
                        Wo = W[(3 * k + x) * B :]
                        Ra = R[3 * x * B :]
                        Rb = R[(3 * x + 1) * B :]
                        Rc = R[(3 * x + 2) * B :]
                        for b in range(n):
                            Wo[b] = Ra[b] * a0 + Rb[b] * a1 + Rc[b] * a2
            if slide[k] != 0:
                # the joint origin moves along the slide's world axis (kinematics.chain's order)
                q = 3 * tree[i, 3] * B
                THk = TH[sk:]
                for x in range(3):
                    Qx = P[q + x * B :]
                    P0x = P[p0 + x * B :]
                    Wo = W[(3 * k + x) * B :]
                    for b in range(n):
                        Qx[b] = P0x[b] + THk[b] * Wo[b]
                p0 = q
            elif code == 6:
                x, y, z = axes[k, 0], axes[k, 1], axes[k, 2]
                Sk = S[sk:]
                Ck = C[sk:]
                for b in range(n):
                    s = Sk[b]
                    c = Ck[b]
                    t = 1.0 - c
                    m00 = c + t * x * x
                    m01 = -s * z + t * x * y
                    m02 = s * y + t * x * z
                    m10 = s * z + t * y * x
                    m11 = c + t * y * y
                    m12 = -s * x + t * y * z
                    m20 = -s * y + t * z * x
                    m21 = s * x + t * z * y
                    m22 = c + t * z * z
                    a0, a1, a2 = R0[b], R1[b], R2[b]
                    b0, b1, b2 = R3[b], R4[b], R5[b]
                    c0, c1, c2 = R6[b], R7[b], R8[b]
                    R0[b] = a0 * m00 + a1 * m10 + a2 * m20
                    R1[b] = a0 * m01 + a1 * m11 + a2 * m21
                    R2[b] = a0 * m02 + a1 * m12 + a2 * m22
                    R3[b] = b0 * m00 + b1 * m10 + b2 * m20
                    R4[b] = b0 * m01 + b1 * m11 + b2 * m21
                    R5[b] = b0 * m02 + b1 * m12 + b2 * m22
                    R6[b] = c0 * m00 + c1 * m10 + c2 * m20
                    R7[b] = c0 * m01 + c1 * m11 + c2 * m21
                    R8[b] = c0 * m02 + c1 * m12 + c2 * m22
            else:
                # rotation about a coordinate axis: two columns of R turn; -axis flips the sine
                sg = 1.0 if code < 3 else -1.0
                ax = code % 3
                if ax == 0:
                    _turn_columns(n, R, S, C, sk, sg, 1, 2)
                elif ax == 1:
                    _turn_columns(n, R, S, C, sk, sg, 2, 0)
                else:
                    _turn_columns(n, R, S, C, sk, sg, 0, 1)
        d0, d1, d2 = directions[i, 0], directions[i, 1], directions[i, 2]
        P0x, P0y, P0z = P[p0:], P[p0 + B :], P[p0 + 2 * B :]
        P1x, P1y, P1z = P[3 * (i + 1) * B :], P[(3 * (i + 1) + 1) * B :], P[(3 * (i + 1) + 2) * B :]
        LNi = LN[i * B :]
        for b in range(n):
            ln = LNi[b]
            P1x[b] = P0x[b] + ln * (R0[b] * d0 + R1[b] * d1 + R2[b] * d2)
            P1y[b] = P0y[b] + ln * (R3[b] * d0 + R4[b] * d1 + R5[b] * d2)
            P1z[b] = P0z[b] + ln * (R6[b] * d0 + R7[b] * d1 + R8[b] * d2)
        save = tree[i, 2]
        if save >= 0:
            _copy_rows(n, 9, R, F[9 * save * B :])


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _point_jacobians(n, P, W, lever, slide, moves, point_idx, J3):
    """3-D Jacobians of the constrained points: ``J3[((q * dof + k) * 3 + x) * BLOCK + b]``.

    Column ``k`` of point ``j``: zero where ``moves[j, k]`` is 0 (the
    coordinate is not on the path to the root), the world axis for a slide,
    ``w_k x (P_j - o_k)`` for an angle, with the joint origin ``o_k`` at row
    ``lever[k]`` of ``P``.
    """
    B = BLOCK
    dof = lever.shape[0]
    for q in range(point_idx.shape[0]):
        j = point_idx[q]
        Px = P[3 * j * B :]
        Py = P[(3 * j + 1) * B :]
        Pz = P[(3 * j + 2) * B :]
        for k in range(dof):
            Jx = J3[(q * dof + k) * 3 * B :]
            Jy = J3[((q * dof + k) * 3 + 1) * B :]
            Jz = J3[((q * dof + k) * 3 + 2) * B :]
            Wx = W[3 * k * B :]
            Wy = W[(3 * k + 1) * B :]
            Wz = W[(3 * k + 2) * B :]
            if moves[j, k] == 0:
                for b in range(n):
                    Jx[b] = 0.0
                    Jy[b] = 0.0
                    Jz[b] = 0.0
            elif slide[k] != 0:
                for b in range(n):
                    Jx[b] = Wx[b]
                    Jy[b] = Wy[b]
                    Jz[b] = Wz[b]
            else:
                Ox = P[3 * lever[k] * B :]
                Oy = P[(3 * lever[k] + 1) * B :]
                Oz = P[(3 * lever[k] + 2) * B :]
                for b in range(n):
                    lx = Px[b] - Ox[b]
                    ly = Py[b] - Oy[b]
                    lz = Pz[b] - Oz[b]
                    wx = Wx[b]
                    wy = Wy[b]
                    wz = Wz[b]
                    Jx[b] = wy * lz - wz * ly
                    Jy[b] = wz * lx - wx * lz
                    Jz[b] = wx * ly - wy * lx


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _constraint(n, P, TG, point_idx, rows, CC, MISS):
    """Constraint rows ``c = f - x_e`` (``CC[r * BLOCK + b]``) and their norm.

    Row ``r`` is coordinate ``rows[r, 1]`` of constrained point ``rows[r, 0]``
    (an index into ``point_idx``).
    """
    B = BLOCK
    for b in range(n):
        MISS[b] = 0.0
    for r in range(rows.shape[0]):
        Pr = P[(3 * point_idx[rows[r, 0]] + rows[r, 1]) * B :]
        Tr = TG[r * B :]
        Cr = CC[r * B :]
        for b in range(n):
            v = Pr[b] - Tr[b]
            Cr[b] = v
            MISS[b] += v * v
    for b in range(n):
        MISS[b] = math.sqrt(MISS[b])


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _row_jac(r, k, rows, dof):
    """Offset of constraint row ``r``, coordinate ``k`` in ``J3``."""
    return ((rows[r, 0] * dof + k) * 3 + rows[r, 1]) * BLOCK


# ---------------------------------------------------------------------------- small linear algebra


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _cholesky(n, m, A, L, OK, shift, ACC):
    """Cholesky of ``A - shift I`` (symmetric, lower part ``A[(i * m + j) * BLOCK + b]``) into ``L``.

    The diagonal of ``L`` holds the reciprocals ``1 / L_ii`` (divisions are
    the slow part of a vectorised factorisation; the solves multiply).
    ``OK[b]`` becomes 0 where a pivot is not positive (the reciprocal is 1 there).
    ``shift`` has one value per posture (``shift[b]``); ``ACC`` is scratch of
    ``BLOCK`` values (sums go through it so that every loop vectorises).
    """
    B = BLOCK
    for j in range(m):
        Ajj = A[(j * m + j) * B :]
        for b in range(n):
            ACC[b] = Ajj[b] - shift[b]
        for k in range(j):
            Ljk = L[(j * m + k) * B :]
            for b in range(n):
                ACC[b] -= Ljk[b] * Ljk[b]
        Ljj = L[(j * m + j) * B :]
        for b in range(n):
            d = ACC[b]
            good = d > 0.0
            OK[b] = OK[b] if good else 0.0
            Ljj[b] = 1.0 / math.sqrt(d if good else 1.0)
        for i in range(j + 1, m):
            Aij = A[(i * m + j) * B :]
            for b in range(n):
                ACC[b] = Aij[b]
            for k in range(j):
                Lik = L[(i * m + k) * B :]
                Ljk = L[(j * m + k) * B :]
                for b in range(n):
                    ACC[b] -= Lik[b] * Ljk[b]
            Lij = L[(i * m + j) * B :]
            for b in range(n):
                Lij[b] = ACC[b] * Ljj[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _rcond_bound(n, m, A, L, OK, RB):
    """``RB[b]``: a lower bound on the reciprocal condition number of PSD ``A`` from its Cholesky ``L``.

    (``L`` as :func:`_cholesky` leaves it, with reciprocals on the diagonal.)

    With ``det = prod L_ii**2`` and every eigenvalue at most ``trace``, the
    smallest eigenvalue is at least ``det * (m - 1)**(m - 1) / trace**(m - 1)``
    and the largest at most ``trace``. Zero where the factorisation failed.
    """
    B = BLOCK
    for b in range(n):
        tr = 0.0
        for i in range(m):
            tr += A[(i * m + i) * B + b]
        inv = 1.0 / tr if tr > 0.0 else 0.0
        prod = 1.0
        for i in range(m):
            r = L[(i * m + i) * B + b]
            prod *= inv / (r * r)
        for _ in range(m - 1):
            prod *= m - 1.0
        RB[b] = prod if OK[b] > 0.5 else 0.0


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _forward_subst(n, m, L, Y, off, ACC):
    """Solve ``L y = Y`` in place (``Y[off + i * BLOCK + b]``, ``L`` lower; ``ACC`` scratch)."""
    B = BLOCK
    for i in range(m):
        Yi = Y[off + i * B :]
        for b in range(n):
            ACC[b] = Yi[b]
        for k in range(i):
            Lik = L[(i * m + k) * B :]
            Yk = Y[off + k * B :]
            for b in range(n):
                ACC[b] -= Lik[b] * Yk[b]
        Lii = L[(i * m + i) * B :]
        for b in range(n):
            Yi[b] = ACC[b] * Lii[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _back_subst(n, m, L, Y, off, ACC):
    """Solve ``L^T y = Y`` in place (``ACC`` scratch)."""
    B = BLOCK
    for i in range(m - 1, -1, -1):
        Yi = Y[off + i * B :]
        for b in range(n):
            ACC[b] = Yi[b]
        for k in range(i + 1, m):
            Lki = L[(k * m + i) * B :]
            Yk = Y[off + k * B :]
            for b in range(n):
                ACC[b] -= Lki[b] * Yk[b]
        Lii = L[(i * m + i) * B :]
        for b in range(n):
            Yi[b] = ACC[b] * Lii[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _chol_solve(n, m, L, Y, ACC):
    """Solve ``L L^T y = Y`` in place (``Y[i * BLOCK + b]``; ``ACC`` scratch)."""
    _forward_subst(n, m, L, Y, 0, ACC)
    _back_subst(n, m, L, Y, 0, ACC)


# ---------------------------------------------------------------------------- block bookkeeping


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _carve(ws, o, size, k):
    """The workspace's array ``k`` (``ws[o : o + size]``) and where array ``k + 1`` starts.

    Array ``k + 1`` starts on the next 4 KiB boundary (512 doubles) plus
    ``56 k`` doubles modulo 512: a cache-line offset of its own, so no two
    arrays alias in the low 12 bits of their addresses (see the module docstring).
    """
    return ws[o : o + size], ((o + size + 511) // 512) * 512 + (56 * k) % 512


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _chain_workspace(ws, dof, npts, nq, m, nseg):
    """The arrays both kernels carve first from ``ws`` (angles, sines, chain, targets, states).

    Returns them and where the kernel's next array (its 15th) starts;
    :func:`_chain_workspace_size` is what they take.
    """
    B = BLOCK
    o = 0
    TH, o = _carve(ws, o, dof * B, 1)
    TH[:] = 0.0
    TH0, o = _carve(ws, o, dof * B, 2)
    TH0[:] = 0.0
    S, o = _carve(ws, o, dof * B, 3)
    C, o = _carve(ws, o, dof * B, 4)
    R, o = _carve(ws, o, 9 * B, 5)
    P, o = _carve(ws, o, 3 * npts * B, 6)
    P[:] = 0.0
    W, o = _carve(ws, o, 3 * dof * B, 7)
    J3, o = _carve(ws, o, 3 * nq * dof * B, 8)
    TG, o = _carve(ws, o, m * B, 9)
    TG[:] = 0.0
    LN, o = _carve(ws, o, nseg * B, 10)
    LN[:] = 0.0
    SC, o = _carve(ws, o, B, 11)
    SC[:] = 1.0
    TOL, o = _carve(ws, o, B, 12)
    TOL[:] = 1.0
    ST, o = _carve(ws, o, B, 13)
    ST[:] = EMPTY
    IT, o = _carve(ws, o, B, 14)
    IT[:] = 0.0
    return TH, TH0, S, C, R, P, W, J3, TG, LN, SC, TOL, ST, IT, o


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _chain_workspace_size(dof, npts, nq, m, nseg):
    """Doubles taken by :func:`_chain_workspace`'s arrays (their 4 KiB padding not included)."""
    return (4 * dof + 9 + 3 * npts + 3 * dof + 3 * nq * dof + m + nseg + 4) * BLOCK


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _load_block(start, n, theta0, targets, lens, tol_user, rel_tol, TH, TH0, TG, LN, SC, TOL, ST, IT, ROW):
    """Copy rows ``start .. start + n`` into the block; rows with missing values become ``HARD``."""
    B = BLOCK
    dof = theta0.shape[1]
    m = targets.shape[1]
    nseg = lens.shape[1]
    per_t = targets.shape[0] > 1
    per_l = lens.shape[0] > 1
    for b in range(n):
        ST[b] = ACTIVE
        IT[b] = 0.0
        SC[b] = 0.0
        ROW[b] = start + b
    for k in range(dof):
        o = k * B
        for b in range(n):
            v = theta0[start + b, k]
            TH[o + b] = v
            TH0[o + b] = v
            ST[b] = ST[b] if v - v == 0.0 else HARD
    for r in range(m):
        o = r * B
        for b in range(n):
            v = targets[start + b if per_t else 0, r]
            TG[o + b] = v
            ST[b] = ST[b] if v - v == 0.0 else HARD
    for i in range(nseg):
        o = i * B
        for b in range(n):
            v = lens[start + b if per_l else 0, i]
            LN[o + b] = v
            SC[b] += v
            ST[b] = ST[b] if v - v == 0.0 else HARD
    for b in range(n):
        s = SC[b]
        s = s if s > 0.0 else 1.0
        SC[b] = s
        TOL[b] = tol_user if tol_user > 0.0 else rel_tol * s


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _swap(X, rows, i, j):
    B = BLOCK
    for q in range(rows):
        a = X[q * B + i]
        X[q * B + i] = X[q * B + j]
        X[q * B + j] = a


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _compact(
    n,
    ST,
    ROW,
    X1,
    r1,
    X2,
    r2,
    X3,
    r3,
    X4,
    r4,
    X5,
    r5,
    X6,
    r6,
    X7,
    r7,
    X8,
    r8,
    X9,
    r9,
    X10,
    r10,
    X11,
    r11,
    X12,
    r12,
):
    """Move the active slots of ``0 .. n`` to the front (swapping every per-slot array); return their number.

    Each ``X`` holds ``r`` rows of ``BLOCK`` values; finished slots keep their
    data (moved behind the active ones) until the block is stored.
    """
    i = 0
    j = n - 1
    while True:
        while i < n and ST[i] == ACTIVE:
            i += 1
        while j > i and ST[j] != ACTIVE:
            j -= 1
        if j <= i:
            break
        a = ST[i]
        ST[i] = ST[j]
        ST[j] = a
        t = ROW[i]
        ROW[i] = ROW[j]
        ROW[j] = t
        _swap(X1, r1, i, j)
        _swap(X2, r2, i, j)
        _swap(X3, r3, i, j)
        _swap(X4, r4, i, j)
        _swap(X5, r5, i, j)
        _swap(X6, r6, i, j)
        _swap(X7, r7, i, j)
        _swap(X8, r8, i, j)
        _swap(X9, r9, i, j)
        _swap(X10, r10, i, j)
        _swap(X11, r11, i, j)
        _swap(X12, r12, i, j)
    return i


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _certain_first(
    n, GC, ST, ROW, X1, r1, X2, r2, X3, r3, X4, r4, X5, r5, X6, r6, X7, r7, X8, r8, X9, r9, X10, r10,
    X11, r11, X12, r12, X13, r13, X14, r14, X15, r15,
):  # fmt: skip
    """Move the slots of ``0 .. n`` with the convexity certificate (``GC[b]`` 1) to the front; their number.

    Swaps every per-slot array as :func:`_compact` does, so that the range-space
    step runs over those slots only; a slot's arithmetic does not depend on where
    it sits, so every posture keeps its bits.
    """
    i = 0
    j = n - 1
    while True:
        while i < n and GC[i] > 0.5:
            i += 1
        while j > i and not (GC[j] > 0.5):
            j -= 1
        if j <= i:
            break
        a = GC[i]
        GC[i] = GC[j]
        GC[j] = a
        a = ST[i]
        ST[i] = ST[j]
        ST[j] = a
        t = ROW[i]
        ROW[i] = ROW[j]
        ROW[j] = t
        _swap(X1, r1, i, j)
        _swap(X2, r2, i, j)
        _swap(X3, r3, i, j)
        _swap(X4, r4, i, j)
        _swap(X5, r5, i, j)
        _swap(X6, r6, i, j)
        _swap(X7, r7, i, j)
        _swap(X8, r8, i, j)
        _swap(X9, r9, i, j)
        _swap(X10, r10, i, j)
        _swap(X11, r11, i, j)
        _swap(X12, r12, i, j)
        _swap(X13, r13, i, j)
        _swap(X14, r14, i, j)
        _swap(X15, r15, i, j)
    return i


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _store_block(
    n,
    dim,
    TH,
    TH0,
    P,
    MISS,
    IT,
    ST,
    ROW,
    w_row,
    w_col,
    w_val,
    th_out,
    pts_out,
    it_out,
    res_out,
    dist_out,
    state_out,
    D,
):
    """Write the block's results to their rows; the distance is ``|pinv(L) (theta - theta~)|``."""
    B = BLOCK
    dof = th_out.shape[1]
    for k in range(dof):
        o = k * B
        for b in range(n):
            th_out[ROW[b], k] = TH[o + b]
    for p in range(pts_out.shape[1]):
        for x in range(dim):
            o = (3 * p + x) * B
            for b in range(n):
                pts_out[ROW[b], p, x] = P[o + b]
    for b in range(n):
        r = ROW[b]
        it_out[r] = np.int64(IT[b])
        res_out[r] = MISS[b]
        state_out[r] = 0 if ST[b] == DONE else 1
    _squared_distances(n, TH, TH0, w_row, w_col, w_val, D)
    for b in range(n):
        dist_out[ROW[b]] = math.sqrt(D[b])


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _squared_distances(n, TH, TH0, w_row, w_col, w_val, D):
    """``D[b] = |pinv(L) (theta - theta~)|^2`` of the block's slots (``D[BLOCK + b]``: scratch).

    The weights ``w_val`` at ``(w_row, w_col)`` are sorted by row; a row's sum
    is squared and added when the next row starts.
    """
    B = BLOCK
    for b in range(n):
        D[b] = 0.0
        D[B + b] = 0.0
    cur = -1
    for e in range(w_row.shape[0]):
        if w_row[e] != cur:
            for b in range(n):
                D[b] += D[B + b] * D[B + b]
                D[B + b] = 0.0
            cur = w_row[e]
        w = w_val[e]
        THk = TH[w_col[e] * B :]
        TH0k = TH0[w_col[e] * B :]
        for b in range(n):
            D[B + b] += w * (THk[b] - TH0k[b])
    for b in range(n):
        D[b] = D[b] + D[B + b] * D[B + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _decide_miss(n, max_iter, MISS, MPREV, TOL, SC, IT, ST):
    """The reference's decision on ``|c| <= tol`` for active slots; returns how many stay active.

    Besides the reference's own outcomes, a posture goes to NumPy when its
    miss did not shrink by a quarter in the last update or it needs many updates:
    such paths can amplify rounding until the two implementations part.
    """
    count = 0
    for b in range(n):
        st = ST[b]
        miss = MISS[b]
        tol = TOL[b]
        near = abs(miss - tol) <= _TOL_MARGIN * tol + _ABS_MARGIN * SC[b]
        done = miss <= tol
        bad = not (miss <= 1.7976931348623157e308)
        it = IT[b]
        last = (it >= max_iter) | (it >= _FAST_MAX_ITER)
        wander = (it > 0.0) & ~(miss <= _CONTRACTION * MPREV[b])
        new = HARD if near else (DONE if done else (HARD if (bad | last | wander) else ACTIVE))
        st = new if st == ACTIVE else st
        ST[b] = st
        MPREV[b] = miss
        count += 1 if st == ACTIVE else 0
    return count


# ---------------------------------------------------------------------------- the paper's step


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _weighted_rows(n, m, dof, J3, cov, diag, JS):
    """``JS[(k * m + r) * BLOCK + b] = (J Sigma)[r, k]`` for one point (``m = dim`` rows of ``J3``)."""
    B = BLOCK
    for k in range(dof):
        if diag:
            v = cov[k, k]
            for r in range(m):
                JSr = JS[(k * m + r) * B :]
                Jr = J3[(k * 3 + r) * B :]
                for b in range(n):
                    JSr[b] = Jr[b] * v
        else:
            for r in range(m):
                JSr = JS[(k * m + r) * B :]
                for b in range(n):
                    JSr[b] = 0.0
            for ll in range(dof):
                v = cov[ll, k]
                if v != 0.0:
                    for r in range(m):
                        JSr = JS[(k * m + r) * B :]
                        Jr = J3[(ll * 3 + r) * B :]
                        for b in range(n):
                            JSr[b] += Jr[b] * v


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _solve3(a00, a10, a11, a20, a21, a22, c0, c1, c2):
    """``y = -A^-1 c`` for a symmetric 3 x 3 ``A`` (lower triangle) by its adjugate: one division.

    ``ok``: ``A`` is positive definite (Sylvester's leading minors) and its
    reciprocal condition number is at least ``_SAFE_RCOND`` by the bound
    ``4 det / trace^3`` (every eigenvalue is at most the trace), tested
    without dividing.
    """
    k00 = a11 * a22 - a21 * a21
    k10 = a21 * a20 - a10 * a22
    k20 = a10 * a21 - a11 * a20
    k11 = a00 * a22 - a20 * a20
    k21 = a10 * a20 - a00 * a21
    k22 = a00 * a11 - a10 * a10
    det = a00 * k00 + a10 * k10 + a20 * k20
    tr = a00 + a11 + a22
    ok = (a00 > 0.0) & (k22 > 0.0) & (det > 0.0) & (4.0 * det > _SAFE_RCOND * (tr * tr * tr))
    inv = -1.0 / (det if ok else 1.0)
    y0 = (k00 * c0 + k10 * c1 + k20 * c2) * inv
    y1 = (k10 * c0 + k11 * c1 + k21 * c2) * inv
    y2 = (k20 * c0 + k21 * c1 + k22 * c2) * inv
    return y0, y1, y2, ok


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _solve2(a00, a10, a11, c0, c1):
    """``y = -A^-1 c`` for a symmetric 2 x 2 ``A``; ``ok`` as :func:`_solve3` (bound ``det / trace^2``)."""
    det = a00 * a11 - a10 * a10
    tr = a00 + a11
    ok = (a00 > 0.0) & (det > 0.0) & (det > _SAFE_RCOND * (tr * tr))
    inv = -1.0 / (det if ok else 1.0)
    y0 = (a11 * c0 - a10 * c1) * inv
    y1 = (a00 * c1 - a10 * c0) * inv
    return y0, y1, ok


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _paper_step3(n, dof, J3, CC, JS, G, ST, IT, TH, D):
    """One paper update for a single 3-D point: ``theta += (J Sigma)^T (J Sigma J^T)^-1 (-c)``."""
    B = BLOCK
    for b in range(n):
        G[b] = 0.0
        G[B + b] = 0.0
        G[2 * B + b] = 0.0
        G[3 * B + b] = 0.0
        G[4 * B + b] = 0.0
        G[5 * B + b] = 0.0
    for k in range(dof):
        o = k * 3 * B
        for b in range(n):
            s0 = JS[o + b]
            s1 = JS[o + B + b]
            s2 = JS[o + 2 * B + b]
            j0 = J3[o + b]
            j1 = J3[o + B + b]
            j2 = J3[o + 2 * B + b]
            G[b] += s0 * j0
            G[B + b] += s1 * j0
            G[2 * B + b] += s1 * j1
            G[3 * B + b] += s2 * j0
            G[4 * B + b] += s2 * j1
            G[5 * B + b] += s2 * j2
    for b in range(n):
        a00 = G[b]
        a10 = G[B + b]
        a11 = G[2 * B + b]
        a20 = G[3 * B + b]
        a21 = G[4 * B + b]
        a22 = G[5 * B + b]
        y0, y1, y2, ok = _solve3(a00, a10, a11, a20, a21, a22, CC[b], CC[B + b], CC[2 * B + b])
        act = ST[b] == ACTIVE
        go = act & ok
        ST[b] = HARD if act & ~go else ST[b]
        IT[b] += 1.0 if go else 0.0
        D[b] = y0 if go else 0.0
        D[B + b] = y1 if go else 0.0
        D[2 * B + b] = y2 if go else 0.0
    for k in range(dof):
        o = k * 3 * B
        t = k * B
        for b in range(n):
            TH[t + b] += JS[o + b] * D[b] + JS[o + B + b] * D[B + b] + JS[o + 2 * B + b] * D[2 * B + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _paper_step2(n, dof, J3, CC, JS, G, ST, IT, TH, D):
    """One paper update for a single 2-D point."""
    B = BLOCK
    for b in range(n):
        G[b] = 0.0
        G[B + b] = 0.0
        G[2 * B + b] = 0.0
    for k in range(dof):
        o = k * 2 * B
        j = k * 3 * B
        for b in range(n):
            s0 = JS[o + b]
            s1 = JS[o + B + b]
            j0 = J3[j + b]
            j1 = J3[j + B + b]
            G[b] += s0 * j0
            G[B + b] += s1 * j0
            G[2 * B + b] += s1 * j1
    for b in range(n):
        y0, y1, ok = _solve2(G[b], G[B + b], G[2 * B + b], CC[b], CC[B + b])
        act = ST[b] == ACTIVE
        go = act & ok
        ST[b] = HARD if act & ~go else ST[b]
        IT[b] += 1.0 if go else 0.0
        D[b] = y0 if go else 0.0
        D[B + b] = y1 if go else 0.0
    for k in range(dof):
        o = k * 2 * B
        t = k * B
        for b in range(n):
            TH[t + b] += JS[o + b] * D[b] + JS[o + B + b] * D[B + b]


@njit(cache=_CACHE, fastmath=_FM)
def paper_products(m, dof, rows, point_idx, moves, cov):
    """The nonzero products of ``(J Sigma)[r, k] = sum_l J[r, l] Sigma[l, k]`` (fast.py keeps them).

    For row ``r`` and coordinate ``k``, entries ``ptr[r * dof + k]`` to
    ``ptr[r * dof + k + 1]`` of ``idx``, ``val`` are the ``l`` (ascending) with
    ``Sigma[l, k]`` nonzero and ``l`` on the path of the row's point (its
    Jacobian entry is not exactly zero), and ``Sigma[l, k]``.
    """
    ptr = np.zeros(m * dof + 1, dtype=np.int64)
    count = 0
    for r in range(m):
        jr = point_idx[rows[r, 0]]
        for k in range(dof):
            for ll in range(dof):
                if cov[ll, k] != 0.0 and moves[jr, ll] != 0:
                    count += 1
            ptr[r * dof + k + 1] = count
    idx = np.empty(count, dtype=np.int64)
    val = np.empty(count)
    e = 0
    for r in range(m):
        jr = point_idx[rows[r, 0]]
        for k in range(dof):
            for ll in range(dof):
                if cov[ll, k] != 0.0 and moves[jr, ll] != 0:
                    idx[e] = ll
                    val[e] = cov[ll, k]
                    e += 1
    return ptr, idx, val


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _paper_step_general(
    n,
    m,
    dof,
    rows,
    point_idx,
    moves,
    J3,
    CC,
    js_ptr,
    js_idx,
    js_val,
    JS,
    GR,
    GL,
    OK,
    RB,
    Y,
    ST,
    IT,
    TH,
    D,
    ACC,
):
    """One paper update for any number of constraint rows (several points).

    Products with a Jacobian entry of a coordinate that does not move the
    row's point (exactly zero) or with a zero covariance entry are skipped
    (``paper_products`` lists the others): on a tree most of them are.
    """
    B = BLOCK
    for r in range(m):
        for k in range(dof):
            JSo = JS[(r * dof + k) * B :]
            for b in range(n):
                JSo[b] = 0.0
            for e in range(js_ptr[r * dof + k], js_ptr[r * dof + k + 1]):
                v = js_val[e]
                Jl = J3[_row_jac(r, js_idx[e], rows, dof) :]
                for b in range(n):
                    JSo[b] += Jl[b] * v
    for r in range(m):
        for s in range(r + 1):
            js_ = point_idx[rows[s, 0]]
            GRo = GR[(r * m + s) * B :]
            for b in range(n):
                GRo[b] = 0.0
            for k in range(dof):
                if moves[js_, k] == 0:
                    continue
                JSk = JS[(r * dof + k) * B :]
                Jk = J3[_row_jac(s, k, rows, dof) :]
                for b in range(n):
                    GRo[b] += JSk[b] * Jk[b]
    for b in range(n):
        OK[b] = 1.0
        D[b] = 0.0
    _cholesky(n, m, GR, GL, OK, D, ACC)
    _rcond_bound(n, m, GR, GL, OK, RB)
    for r in range(m):
        Yr = Y[r * B :]
        Cr = CC[r * B :]
        for b in range(n):
            Yr[b] = -Cr[b]
    _chol_solve(n, m, GL, Y, ACC)
    for b in range(n):
        act = ST[b] == ACTIVE
        go = act & (RB[b] > _SAFE_RCOND)
        ST[b] = HARD if act & ~go else ST[b]
        OK[b] = 1.0 if go else 0.0
        IT[b] += 1.0 if go else 0.0
    for k in range(dof):
        for b in range(n):
            D[b] = 0.0
        for r in range(m):
            JSk = JS[(r * dof + k) * B :]
            Yr = Y[r * B :]
            for b in range(n):
                D[b] += JSk[b] * Yr[b]
        THk = TH[k * B :]
        for b in range(n):
            THk[b] += D[b] if OK[b] > 0.5 else 0.0


# ---------------------------------------------------------------------------- the paper's iteration


@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def paper_rows(
    theta0,
    targets,
    lens,
    tol_user,
    rel_tol,
    cov,
    diag,
    w_row,
    w_col,
    w_val,
    axis_code,
    axes,
    seg_start,
    lever,
    has_offset,
    offsets,
    directions,
    tree,
    slide,
    moves,
    root,
    point_idx,
    rows,
    dim,
    js_ptr,
    js_idx,
    js_val,
    max_iter,
    th_out,
    pts_out,
    it_out,
    res_out,
    dist_out,
    state_out,
):
    """The paper's iteration on every row, as ``paper.solve_paper``; ``state_out`` 1 marks rows for NumPy.

    Parameters are the flattened problem (``theta0 (n, dof)``, ``targets (1 or n, m)``,
    ``lens (1 or n, n_segments)``), the tolerance (``tol_user``, or ``<= 0`` for
    ``rel_tol`` times the posture's total length), the covariance (and whether
    it is diagonal), the nonzeros of the pseudo-inverse of its factor (rows,
    columns, values; sorted by row), the linkage description (module
    docstring), the constrained points, the products of ``J Sigma`` that may be
    nonzero (``js_*``: :func:`paper_products`, made once per linkage, covariance
    and set of targets) and ``max_iter``; outputs are written in place.

    Rows are taken ``BLOCK`` at a time; after every update the postures still
    iterating are moved to the front of the block, so the last iterations of
    the slowest postures are not paid for by the others.
    """
    n, dof = theta0.shape
    nseg = directions.shape[0]
    npts = nseg + 1
    npx = npts  # rows of P: the points, then the joint origins of segments with slides
    nf = 0  # frames saved for the points that segments branch from
    for i in range(nseg):
        npx = max(npx, tree[i, 3] + 1)
        nf = max(nf, tree[i, 2] + 1)
    nq = point_idx.shape[0]
    m = rows.shape[0]
    B = BLOCK
    # runtime values (not literals) so that every helper is compiled for one signature only
    one = np.int64(1)
    nil = np.int64(0)
    with_axes = n >= 0
    # one workspace allocation, carved into the block's arrays: each starts on a 4 KiB boundary
    # plus a distinct cache-line offset (no 4K aliasing between arrays, see the module docstring)
    total = (
        _chain_workspace_size(dof, npx, nq, m, nseg)
        + (m * B)
        + (B)
        + (B)
        + (m * dof * B)
        + (m * m * B)
        + (m * m * B)
        + (B)
        + (B)
        + (m * B)
        + (3 * B)
        + (max(9 * nf, 1) * B)
    )
    ws = np.empty(total + 1024 * 25)
    TH, TH0, S, C, R, P, W, J3, TG, LN, SC, TOL, ST, IT, o = _chain_workspace(ws, dof, npx, nq, m, nseg)
    CC, o = _carve(ws, o, m * B, 15)
    MISS, o = _carve(ws, o, B, 16)
    MISS[:] = 0.0
    MPREV, o = _carve(ws, o, B, 17)
    MPREV[:] = 0.0
    JS, o = _carve(ws, o, m * dof * B, 18)
    GR, o = _carve(ws, o, m * m * B, 19)
    GL, o = _carve(ws, o, m * m * B, 20)
    OK, o = _carve(ws, o, B, 21)
    RB, o = _carve(ws, o, B, 22)
    Y, o = _carve(ws, o, m * B, 23)
    D, o = _carve(ws, o, 3 * B, 24)
    F, o = _carve(ws, o, max(9 * nf, 1) * B, 25)
    assert o <= ws.shape[0]
    ROW = np.zeros(B, dtype=np.int64)
    ACC = np.empty(B)
    for start in range(0, n, B):
        nb = min(B, n - start)
        _load_block(
            start, nb, theta0, targets, lens, tol_user, rel_tol, TH, TH0, TG, LN, SC, TOL, ST, IT, ROW
        )
        na = _compact(
            nb,
            ST,
            ROW,
            TH,
            dof,
            TH0,
            dof,
            TG,
            m,
            LN,
            nseg,
            SC,
            one,
            TOL,
            one,
            IT,
            one,
            MISS,
            one,
            P,
            3 * npx,
            MPREV,
            one,
            D,
            nil,
            D,
            nil,
        )
        while na > 0:
            _forward(
                na,
                TH,
                LN,
                S,
                C,
                R,
                P,
                W,
                F,
                with_axes,
                nseg,
                axis_code,
                axes,
                seg_start,
                has_offset,
                offsets,
                directions,
                tree,
                slide,
                root,
            )
            _constraint(na, P, TG, point_idx, rows, CC, MISS)
            active = _decide_miss(na, max_iter, MISS, MPREV, TOL, SC, IT, ST)
            if active == 0:
                break
            if active < na:
                # the postures that just finished keep their results behind the active ones
                na = _compact(
                    na, ST, ROW, TH, dof, TH0, dof, TG, m, LN, nseg, SC, one, TOL, one, IT, one, MISS, one,
                    P, 3 * npx, MPREV, one, W, 3 * dof, CC, m,
                )  # fmt: skip
            _point_jacobians(na, P, W, lever, slide, moves, point_idx, J3)
            if nq == 1 and dim == 3 and m == 3:
                _weighted_rows(na, 3, dof, J3, cov, diag, JS)
                _paper_step3(na, dof, J3, CC, JS, GR, ST, IT, TH, D)
            elif nq == 1 and dim == 2 and m == 2:
                _weighted_rows(na, 2, dof, J3, cov, diag, JS)
                _paper_step2(na, dof, J3, CC, JS, GR, ST, IT, TH, D)
            else:
                _paper_step_general(
                    na, m, dof, rows, point_idx, moves, J3, CC, js_ptr, js_idx, js_val, JS, GR, GL, OK, RB,
                    Y, ST, IT, TH, D, ACC,
                )  # fmt: skip
            na = _compact(
                na,
                ST,
                ROW,
                TH,
                dof,
                TH0,
                dof,
                TG,
                m,
                LN,
                nseg,
                SC,
                one,
                TOL,
                one,
                IT,
                one,
                MISS,
                one,
                P,
                3 * npx,
                MPREV,
                one,
                D,
                nil,
                D,
                nil,
            )
        _store_block(
            nb,
            dim,
            TH,
            TH0,
            P,
            MISS,
            IT,
            ST,
            ROW,
            w_row,
            w_col,
            w_val,
            th_out,
            pts_out,
            it_out,
            res_out,
            dist_out,
            state_out,
            D,
        )


# ---------------------------------------------------------------------------- the exact method: pieces


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _theta_of(n, dof, TH0, Z, l_row, l_col, l_val, TH):
    """``theta = theta~ + L z`` over the nonzeros of ``L`` (sorted by row)."""
    B = BLOCK
    e = 0
    ne = l_row.shape[0]
    for k in range(dof):
        THk = TH[k * B :]
        for b in range(n):
            THk[b] = 0.0
        while e < ne and l_row[e] == k:
            v = l_val[e]
            Zs = Z[l_col[e] * B :]
            for b in range(n):
                THk[b] += v * Zs[b]
            e += 1
        TH0k = TH0[k * B :]
        for b in range(n):
            THk[b] = TH0k[b] + THk[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _whiten(n, m, dof, rank, rows, point_idx, moves, J3, l_row, l_col, l_val, l_diag, G):
    """``G = J L`` (``G[(r * rank + s) * BLOCK + b]``)."""
    B = BLOCK
    if l_diag:
        for r in range(m):
            for s in range(rank):
                v = l_val[s]
                Go = G[(r * rank + s) * B :]
                Jj = J3[_row_jac(r, l_row[s], rows, dof) :]
                for b in range(n):
                    Go[b] = Jj[b] * v
        return
    for r in range(m):
        jr = point_idx[rows[r, 0]]
        for s in range(rank):
            Go = G[(r * rank + s) * B :]
            for b in range(n):
                Go[b] = 0.0
        for e in range(l_row.shape[0]):
            if moves[jr, l_row[e]] == 0:
                continue  # a zero Jacobian entry
            v = l_val[e]
            Go = G[(r * rank + l_col[e]) * B :]
            Jj = J3[_row_jac(r, l_row[e], rows, dof) :]
            for b in range(n):
                Go[b] += Jj[b] * v


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _gram(n, m, rank, G, GR):
    """Lower triangle of ``G G^T``."""
    B = BLOCK
    for r in range(m):
        for s in range(r + 1):
            GRo = GR[(r * m + s) * B :]
            for b in range(n):
                GRo[b] = 0.0
            for t in range(rank):
                Gr = G[(r * rank + t) * B :]
                Gs = G[(s * rank + t) * B :]
                for b in range(n):
                    GRo[b] += Gr[b] * Gs[b]


@njit(inline="always", cache=_CACHE, fastmath=_FM)
def _plan_array(plan, k):
    """Array ``k`` of a packed plan (``_elimination.ARRAYS[k]``; the layout in its docstring)."""
    return plan[plan[3 + 2 * k] : plan[3 + 2 * k] + plan[4 + 2 * k]]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _gram_plan(n, m, rank, G, GR, plan):
    """:func:`_gram` over the columns two rows share (``_elimination``'s plan): the same bits.

    The products skipped are exact zeros, which leave a sum unchanged.
    """
    B = BLOCK
    gram_ptr = _plan_array(plan, 13)
    gram_col = _plan_array(plan, 14)
    k = 0
    for r in range(m):
        for s in range(r + 1):
            GRo = GR[(r * m + s) * B :]
            if n == 1:
                acc = 0.0
                for u in range(gram_ptr[k], gram_ptr[k + 1]):
                    t = gram_col[u]
                    acc += G[(r * rank + t) * B] * G[(s * rank + t) * B]
                GRo[0] = acc
                k += 1
                continue
            for b in range(n):
                GRo[b] = 0.0
            for u in range(gram_ptr[k], gram_ptr[k + 1]):
                t = gram_col[u]
                Gr = G[(r * rank + t) * B :]
                Gs = G[(s * rank + t) * B :]
                for b in range(n):
                    GRo[b] += Gr[b] * Gs[b]
            k += 1


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _matvec(n, rows, cols, A, X, OUT):
    """``OUT = A X`` for ``A[(i * cols + j) * BLOCK + b]``."""
    B = BLOCK
    for i in range(rows):
        o = i * B
        for b in range(n):
            OUT[o + b] = 0.0
        for j in range(cols):
            a = (i * cols + j) * B
            x = j * B
            for b in range(n):
                OUT[o + b] += A[a + b] * X[x + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _rmatvec(n, rows, cols, A, Y, OUT):
    """``OUT = A^T Y`` for ``A[(i * cols + j) * BLOCK + b]``."""
    B = BLOCK
    for j in range(cols):
        o = j * B
        for b in range(n):
            OUT[o + b] = 0.0
        for i in range(rows):
            a = (i * cols + j) * B
            y = i * B
            for b in range(n):
                OUT[o + b] += A[a + b] * Y[y + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _norm(n, rows, X, OUT):
    B = BLOCK
    for b in range(n):
        OUT[b] = 0.0
    for i in range(rows):
        for b in range(n):
            OUT[b] += X[i * B + b] * X[i * B + b]
    for b in range(n):
        OUT[b] = math.sqrt(OUT[b])


@njit(cache=_CACHE, fastmath=_FM)
def _hessian_pairs(dof, point_idx, slide, moves):
    """The entries ``(k, l)``, ``k <= l``, of the Lagrangian Hessian that a constrained point feeds.

    For point ``q``, entries ``ptr[q]`` to ``ptr[q + 1]`` of ``pk``, ``pl``, ``how``
    list, ``k`` ascending then ``l``, the pairs where coordinate ``k`` turns (is no
    slide) and moves the point and ``l`` moves it (elsewhere its second
    derivative is zero). ``how`` 0: the first point, which sets the entry; 1: a
    later point that is the entry's first (it adds to zero); 2: adds. Every
    other entry of ``H`` stays zero. ``mirror`` lists each entry set once.
    """
    nq = point_idx.shape[0]
    seen = np.zeros((dof, dof), dtype=np.int64)
    ptr = np.zeros(nq + 1, dtype=np.int64)
    count = 0
    for q in range(nq):
        j = point_idx[q]
        for k in range(dof):
            if moves[j, k] != 0 and slide[k] == 0:
                for ll in range(k, dof):
                    count += 1 if moves[j, ll] != 0 else 0
        ptr[q + 1] = count
    pk = np.empty(count, dtype=np.int64)
    pl = np.empty(count, dtype=np.int64)
    how = np.empty(count, dtype=np.int64)
    e = 0
    for q in range(nq):
        j = point_idx[q]
        for k in range(dof):
            if moves[j, k] != 0 and slide[k] == 0:
                for ll in range(k, dof):
                    if moves[j, ll] != 0:
                        pk[e] = k
                        pl[e] = ll
                        how[e] = 2 if seen[k, ll] else (0 if q == 0 else 1)
                        seen[k, ll] = 1
                        e += 1
    mirror = np.flatnonzero(seen.ravel())
    return ptr, pk, pl, how, mirror


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _hessian(
    n, dof, dim, point_idx, rows, moves, W, J3, LAM, L3, AX, hp_ptr, hp_k, hp_l, hp_how, hp_mirror, H
):
    """``H[k, l] = sum_i lam_i d2 c_i / dq_k dq_l`` (``kinematics.point_hessian_dot``), full matrix.

    For ``k <= l``: ``(lam x w_k) . J_l`` summed over the constrained points,
    over the entries :func:`_hessian_pairs` lists (the others are zero: ``k``
    does not move the point or is a slide, or ``l`` does not move it), then
    mirrored. The rest of ``H`` must hold zeros. A point's multiplier ``lam``
    (3 rows of ``L3``) holds its rows' multipliers and zero for its
    unconstrained axes.
    """
    B = BLOCK
    Lx = L3[0:]
    Ly = L3[B:]
    Lz = L3[2 * B :]
    for q in range(point_idx.shape[0]):
        j = point_idx[q]
        for x in range(3):
            Lq = L3[x * B :]
            for b in range(n):
                Lq[b] = 0.0
        for r in range(rows.shape[0]):
            if rows[r, 0] == q:
                Lq = L3[rows[r, 1] * B :]
                Lr = LAM[r * B :]
                for b in range(n):
                    Lq[b] = Lr[b]
        for k in range(dof):
            if moves[j, k] == 0:
                continue
            Wx = W[3 * k * B :]
            Wy = W[(3 * k + 1) * B :]
            Wz = W[(3 * k + 2) * B :]
            Ax = AX[3 * k * B :]
            Ay = AX[(3 * k + 1) * B :]
            Az = AX[(3 * k + 2) * B :]
            if dim == 3:
                for b in range(n):
                    Ax[b] = Ly[b] * Wz[b] - Lz[b] * Wy[b]
                    Ay[b] = Lz[b] * Wx[b] - Lx[b] * Wz[b]
                    Az[b] = Lx[b] * Wy[b] - Ly[b] * Wx[b]
            else:
                for b in range(n):
                    Ax[b] = Ly[b] * Wz[b]
                    Ay[b] = -Lx[b] * Wz[b]
                    Az[b] = Lx[b] * Wy[b] - Ly[b] * Wx[b]
        for e in range(hp_ptr[q], hp_ptr[q + 1]):
            k = hp_k[e]
            ll = hp_l[e]
            Ax = AX[3 * k * B :]
            Ay = AX[(3 * k + 1) * B :]
            Az = AX[(3 * k + 2) * B :]
            Ho = H[(k * dof + ll) * B :]
            Jx = J3[(q * dof + ll) * 3 * B :]
            Jy = J3[((q * dof + ll) * 3 + 1) * B :]
            Jz = J3[((q * dof + ll) * 3 + 2) * B :]
            how = hp_how[e]
            if how == 0:
                for b in range(n):
                    Ho[b] = Ax[b] * Jx[b] + Ay[b] * Jy[b] + Az[b] * Jz[b]
            elif how == 1:
                for b in range(n):
                    Ho[b] = 0.0 + (Ax[b] * Jx[b] + Ay[b] * Jy[b] + Az[b] * Jz[b])
            else:
                for b in range(n):
                    Ho[b] += Ax[b] * Jx[b] + Ay[b] * Jy[b] + Az[b] * Jz[b]
    for e in range(hp_mirror.shape[0]):
        k = hp_mirror[e] // dof
        ll = hp_mirror[e] % dof
        Ho = H[(ll * dof + k) * B :]
        Ht = H[(k * dof + ll) * B :]
        for b in range(n):
            Ho[b] = Ht[b]


@njit(cache=_CACHE, fastmath=_FM)
def _whitening_products(dof, rank, coupled, t_used, l_row, l_col):
    """The products of ``T = H L`` and ``L^T T`` that may be nonzero, in the order they are summed.

    ``coupled[k, l]`` is 0 where no constrained point is moved by both
    coordinates ``k`` and ``l`` (``H[k, l]`` is zero: e.g. two different limbs);
    ``coupled[k, k]`` is 0 for a coordinate that moves none. ``t_used[k, s]`` is
    0 where ``(H L)[k, s]`` is zero for that reason. Returns ``tz`` (entries of
    ``T`` to zero), ``T[tp_t] += H[tp_h] * l_val[tp_e]`` and
    ``HZ[hp_o] += l_val[hp_e] * T[hp_t]`` (indices of entries, not of lanes):
    a list instead of a test per pair in every iteration.
    """
    ne = l_row.shape[0]
    nz = 0
    nt = 0
    nh = 0
    for k in range(dof):
        if coupled[k, k] == 0:
            continue
        for s in range(rank):
            nz += 1 if t_used[k, s] != 0 else 0
        for e in range(ne):
            nt += 1 if coupled[k, l_row[e]] != 0 else 0
    for e in range(ne):
        k = l_row[e]
        if coupled[k, k] != 0:
            for s in range(l_col[e] + 1):
                nh += 1 if t_used[k, s] != 0 else 0
    tz = np.empty(nz, dtype=np.int64)
    tp_t = np.empty(nt, dtype=np.int64)
    tp_h = np.empty(nt, dtype=np.int64)
    tp_e = np.empty(nt, dtype=np.int64)
    hp_o = np.empty(nh, dtype=np.int64)
    hp_t = np.empty(nh, dtype=np.int64)
    hp_e = np.empty(nh, dtype=np.int64)
    nz = 0
    nt = 0
    for k in range(dof):
        if coupled[k, k] == 0:
            continue
        for s in range(rank):
            if t_used[k, s] != 0:
                tz[nz] = k * rank + s
                nz += 1
        for e in range(ne):
            if coupled[k, l_row[e]] != 0:
                tp_t[nt] = k * rank + l_col[e]
                tp_h[nt] = k * dof + l_row[e]
                tp_e[nt] = e
                nt += 1
    nh = 0
    for e in range(ne):
        k = l_row[e]
        r = l_col[e]
        if coupled[k, k] == 0:
            continue
        for s in range(r + 1):
            if t_used[k, s] != 0:
                hp_o[nh] = r * rank + s
                hp_t[nh] = k * rank + s
                hp_e[nh] = e
                nh += 1
    return tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e


@njit(cache=_CACHE, fastmath=_FM)
def exact_products(dof, rank, point_idx, slide, moves, l_row, l_col, plan):
    """The lists :func:`exact_rows` iterates over, made once per linkage, factor and set of targets.

    ``point_idx`` are the constrained points, ``l_row``, ``l_col`` the nonzeros
    of the kernel's covariance factor ``L (dof, rank)``, ``plan`` the sparse
    step's (or empty). Returns the Hessian's entries (:func:`_hessian_pairs`:
    ``hp_ptr, hp_k, hp_l, hp_how, hp_mirror``), the whitening's products
    (:func:`_whitening_products`: ``tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e``)
    and ``hp_c``, the entry of the plan's factor each ``hp_o`` lands in (empty
    without a plan): thirteen int64 arrays.
    """
    hp_ptr, hp_k, hp_l, hp_how, hp_mirror = _hessian_pairs(dof, point_idx, slide, moves)
    # coupled[k, l] 1 where some constrained point is moved by coordinates k and l both
    coupled = np.zeros((dof, dof), dtype=np.int64)
    for q in range(point_idx.shape[0]):
        j = point_idx[q]
        for k in range(dof):
            if moves[j, k] != 0:
                for ll in range(dof):
                    coupled[k, ll] = 1 if moves[j, ll] != 0 else coupled[k, ll]
    # t_used[k, s] 1 where (H L)[k, s] may be nonzero: some coordinate of column s of L is coupled to k
    t_used = np.zeros((dof, max(rank, 1)), dtype=np.int64)
    for e in range(l_row.shape[0]):
        for k in range(dof):
            t_used[k, l_col[e]] = 1 if coupled[k, l_row[e]] != 0 else t_used[k, l_col[e]]
    tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e = _whitening_products(dof, rank, coupled, t_used, l_row, l_col)
    hp_c = np.empty(hp_o.shape[0] if plan.shape[0] > 0 else 0, dtype=np.int64)
    if plan.shape[0] > 0:
        ent_src = _plan_array(plan, 3)
        pos = np.full(rank * rank, -1, dtype=np.int64)
        for e in range(ent_src.shape[0]):
            ga = ent_src[e] // rank
            gb = ent_src[e] - ga * rank
            pos[ga * rank + gb] = e
            pos[gb * rank + ga] = e
        for i in range(hp_o.shape[0]):
            hp_c[i] = pos[hp_o[i]]
            if hp_c[i] < 0:
                raise ValueError("a product of L^T H L outside the plan's pattern")
    return hp_ptr, hp_k, hp_l, hp_how, hp_mirror, tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e, hp_c


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _hessian_times_factor(n, tz, tp_t, tp_h, tp_e, l_val, H, T):
    """``T = H L`` (``dof x rank``) over the products :func:`_whitening_products` lists, in its order.

    A coordinate that moves no constrained point has a zero row of ``H``; only
    the entries ``tz`` of ``T`` may be nonzero. One posture in statements (the same bits).
    """
    B = BLOCK
    if n == 1:
        for i in range(tz.shape[0]):
            T[tz[i] * B] = 0.0
        for i in range(tp_t.shape[0]):
            T[tp_t[i] * B] += H[tp_h[i] * B] * l_val[tp_e[i]]
        return
    for i in range(tz.shape[0]):
        To = T[tz[i] * B :]
        for b in range(n):
            To[b] = 0.0
    for i in range(tp_t.shape[0]):
        v = l_val[tp_e[i]]
        To = T[tp_t[i] * B :]
        Hk = H[tp_h[i] * B :]
        for b in range(n):
            To[b] += Hk[b] * v


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _add_factor_times(n, out, hp_t, hp_e, l_val, T, OUT):
    """``OUT[out[i]] += l_val[hp_e[i]] * T[hp_t[i]]`` in order: the products of ``L^T T`` into ``OUT``.

    ``out``: entries of the dense ``HZ`` (``hp_o``) or of the plan's factor
    (``hp_c``). One posture in statements (the same bits).
    """
    B = BLOCK
    for i in range(out.shape[0]):
        v = l_val[hp_e[i]]
        if n == 1:
            OUT[out[i] * B] += v * T[hp_t[i] * B]
            continue
        Ho = OUT[out[i] * B :]
        Tk = T[hp_t[i] * B :]
        for b in range(n):
            Ho[b] += v * Tk[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _lagrangian_hessian_one(
    dof, rank, H, tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e, l_row, l_val, l_diag, T, HZ
):
    """:func:`_lagrangian_hessian` of one posture (lane 0) in scalar statements, in its order.

    The same bits; a loop per product would cost its setup each time.
    """
    B = BLOCK
    if l_diag:
        for r in range(rank):
            kr = l_row[r]
            vr = l_val[r]
            for s2 in range(r + 1):
                HZ[(r * rank + s2) * B] = (vr * l_val[s2]) * H[(kr * dof + l_row[s2]) * B]
            HZ[(r * rank + r) * B] = 1.0 + HZ[(r * rank + r) * B]
    else:
        _hessian_times_factor(1, tz, tp_t, tp_h, tp_e, l_val, H, T)
        for r in range(rank):
            for s in range(r + 1):
                HZ[(r * rank + s) * B] = 0.0
        _add_factor_times(1, hp_o, hp_t, hp_e, l_val, T, HZ)
        for r in range(rank):
            HZ[(r * rank + r) * B] = 1.0 + HZ[(r * rank + r) * B]
    for r in range(rank):
        for s2 in range(r):
            HZ[(s2 * rank + r) * B] = HZ[(r * rank + s2) * B]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _lagrangian_hessian(n, dof, rank, H, tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e, l_row, l_val, l_diag, T, HZ):
    """``HZ = I + L^T H L`` (full ``rank x rank``); ``l_diag``: one nonzero per column of ``L``.

    Otherwise over the products :func:`_whitening_products` lists (``tz`` ..
    ``hp_e``): those with an entry of ``H`` that is zero because no constrained
    point is moved by both its coordinates are skipped (a sum from ``+0`` is
    unchanged by adding zeros).
    """
    B = BLOCK
    if n == 1:
        _lagrangian_hessian_one(
            dof, rank, H, tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e, l_row, l_val, l_diag, T, HZ
        )
        return
    if l_diag:
        # column s of L is l_val[s] at row l_row[s]
        for r in range(rank):
            kr = l_row[r]
            vr = l_val[r]
            for s2 in range(r + 1):
                v = vr * l_val[s2]
                Ho = HZ[(r * rank + s2) * B :]
                Hk = H[(kr * dof + l_row[s2]) * B :]
                for b in range(n):
                    Ho[b] = v * Hk[b]
            Ho = HZ[(r * rank + r) * B :]
            for b in range(n):
                Ho[b] = 1.0 + Ho[b]
        for r in range(rank):
            for s2 in range(r):
                Ho = HZ[(s2 * rank + r) * B :]
                Ht = HZ[(r * rank + s2) * B :]
                for b in range(n):
                    Ho[b] = Ht[b]
        return
    _hessian_times_factor(n, tz, tp_t, tp_h, tp_e, l_val, H, T)
    # the lower triangle of L^T T, mirrored (HZ is symmetric: half the products)
    for r in range(rank):
        for s in range(r + 1):
            Ho = HZ[(r * rank + s) * B :]
            for b in range(n):
                Ho[b] = 0.0
    _add_factor_times(n, hp_o, hp_t, hp_e, l_val, T, HZ)
    for r in range(rank):
        Ho = HZ[(r * rank + r) * B :]
        for b in range(n):
            Ho[b] = 1.0 + Ho[b]
        for s2 in range(r):
            Ho = HZ[(s2 * rank + r) * B :]
            Ht = HZ[(r * rank + s2) * B :]
            for b in range(n):
                Ho[b] = Ht[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _packed_hessian(
    n, dof, rank, H, tz, tp_t, tp_h, tp_e, hp_c, hp_t, hp_e, l_row, l_val, l_diag, plan, T, HK
):
    """:func:`_lagrangian_hessian`'s ``HZ`` at the entries of the plan's factor only: ``HK[e]``.

    The same products in the same order, so the same bits as the dense ``HZ``
    at those entries (``HZ``'s pattern is within the factor's); what the dense
    form costs beyond them (the other entries, the mirror, reading them back
    from a matrix larger than the cache) is left out. ``hp_c``: the entry each
    product of ``L^T T`` lands in (:func:`exact_products`).
    """
    B = BLOCK
    col_ptr = _plan_array(plan, 1)
    ent_src = _plan_array(plan, 3)
    nnz = ent_src.shape[0]
    if l_diag:
        # column s of L is l_val[s] at row l_row[s]; entry e is (hi, lo) of HZ's lower triangle
        for e in range(nnz):
            ga = ent_src[e] // rank
            gb = ent_src[e] - ga * rank
            hi = max(ga, gb)
            lo = min(ga, gb)
            v = l_val[hi] * l_val[lo]
            h = (l_row[hi] * dof + l_row[lo]) * B
            if n == 1:  # (one posture: a statement, not a loop; the same bits)
                HK[e * B] = v * H[h]
                continue
            Ho = HK[e * B :]
            Hk = H[h:]
            for b in range(n):
                Ho[b] = v * Hk[b]
    else:
        _hessian_times_factor(n, tz, tp_t, tp_h, tp_e, l_val, H, T)
        _fill_rows(n, nnz, HK, 0.0)
        _add_factor_times(n, hp_c, hp_t, hp_e, l_val, T, HK)
    for p in range(rank):
        Ho = HK[col_ptr[p] * B :]  # the diagonal entry of column p
        for b in range(n):
            Ho[b] = 1.0 + Ho[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _unpack_hessian(n, rank, plan, HK, HZ):
    """The dense ``HZ`` (both triangles, zero off the pattern) from :func:`_packed_hessian`'s ``HK``."""
    B = BLOCK
    ent_src = _plan_array(plan, 3)
    _fill_rows(n, rank * rank, HZ, 0.0)
    for e in range(ent_src.shape[0]):
        ga = ent_src[e] // rank
        gb = ent_src[e] - ga * rank
        He = HK[e * B :]
        Ha = HZ[(ga * rank + gb) * B :]
        Hb = HZ[(gb * rank + ga) * B :]
        for b in range(n):
            Ha[b] = He[b]
            Hb[b] = He[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _null_basis(n, m, rank, G, A, V, HB, Q2):
    """Householder QR of ``G^T``: reflectors ``H_j = I - HB[j] v_j v_j^T`` (``v_j`` in ``V``, 0 above ``j``).

    ``Q = H_0 ... H_{m-1}``; its last ``rank - m`` columns are an orthonormal basis
    of the null space of ``G`` (never formed: :func:`_reduced` and :func:`_reflect`
    apply the reflectors). ``Q2[:BLOCK]`` is scratch.
    """
    B = BLOCK
    for i in range(rank):
        for j in range(m):
            Aij = A[(i * m + j) * B :]
            Gji = G[(j * rank + i) * B :]
            for b in range(n):
                Aij[b] = Gji[b]
    for j in range(m):
        # v = x - alpha e_j with alpha = -sign(x_j) |x|
        HBj = HB[j * B :]
        for b in range(n):
            HBj[b] = 0.0
        for i in range(j, rank):
            Aij = A[(i * m + j) * B :]
            for b in range(n):
                HBj[b] += Aij[b] * Aij[b]
        for i in range(rank):
            Vi = V[(j * rank + i) * B :]
            Aij = A[(i * m + j) * B :]
            if i < j:
                for b in range(n):
                    Vi[b] = 0.0
            elif i == j:
                for b in range(n):
                    sigma = math.sqrt(HBj[b])
                    x = Aij[b]
                    alpha = -sigma if x >= 0.0 else sigma
                    Vi[b] = x - alpha
            else:
                for b in range(n):
                    Vi[b] = Aij[b]
        for b in range(n):
            HBj[b] = 0.0
        for i in range(j, rank):
            Vi = V[(j * rank + i) * B :]
            for b in range(n):
                HBj[b] += Vi[b] * Vi[b]
        for b in range(n):
            vv = HBj[b]
            HBj[b] = 2.0 / vv if vv > 0.0 else 0.0
        # apply to the remaining columns of A
        for c in range(j + 1, m):
            for b in range(n):
                Q2[b] = 0.0
            for i in range(j, rank):
                Vi = V[(j * rank + i) * B :]
                Aic = A[(i * m + c) * B :]
                for b in range(n):
                    Q2[b] += Vi[b] * Aic[b]
            for i in range(j, rank):
                Vi = V[(j * rank + i) * B :]
                Aic = A[(i * m + c) * B :]
                for b in range(n):
                    Aic[b] -= HBj[b] * Q2[b] * Vi[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _reduced(n, m, rank, nn, HZ, V, HB, M, P, PN, RR, ACC):
    """``RR = (Q^T HZ Q)[m:, m:]`` (lower triangle), the reduced Hessian in the basis of :func:`_null_basis`.

    Applies the reflectors to both sides of ``HZ`` (its lower triangle copied into
    ``M``, ``rank x rank``; ``P``, ``PN``: ``rank`` rows of scratch each):
    ``H M H = M - v w^T - w v^T`` with ``p = beta M v`` and
    ``w = p - (beta / 2) (v^T p) v``. Reflector ``j`` acts on indices ``j..rank-1``
    only, and later ones never touch index ``j`` again, so only the trailing block
    ``M[j:, j:]`` is kept up to date, and of it only the lower triangle (``M`` stays
    symmetric): each entry below the diagonal is read once for both products of
    ``M v`` it enters. The product ``M v`` of the next reflector is summed in the
    same pass as this reflector's update, from each entry just updated (``M``, at
    a megabyte or more per block, is read once per reflector, not twice); every
    sum runs in the order of the separate passes, so the bits are theirs.
    """
    B = BLOCK
    # M = lower triangle of HZ, and P = M v_0
    for i in range(rank):
        Pi = P[i * B :]
        for b in range(n):
            Pi[b] = 0.0
    for i in range(rank):
        Pi = P[i * B :]
        Vi = V[i * B :]
        for k in range(i):
            Mik = M[(i * rank + k) * B :]
            Hik = HZ[(i * rank + k) * B :]
            Vk = V[k * B :]
            Pk = P[k * B :]
            for b in range(n):
                mik = Hik[b]
                Mik[b] = mik
                Pi[b] += mik * Vk[b]
                Pk[b] += mik * Vi[b]
        Mii = M[(i * rank + i) * B :]
        Hii = HZ[(i * rank + i) * B :]
        for b in range(n):
            Mii[b] = Hii[b]
            Pi[b] += Hii[b] * Vi[b]
    for j in range(m):
        # w = beta p - (beta^2 / 2) (v . p) v, in P
        for b in range(n):
            ACC[b] = 0.0
        for i in range(j, rank):
            Vi = V[(j * rank + i) * B :]
            Pi = P[i * B :]
            for b in range(n):
                ACC[b] += Vi[b] * Pi[b]
        HBj = HB[j * B :]
        for b in range(n):
            beta = HBj[b]
            ACC[b] = 0.5 * beta * beta * ACC[b]
        for i in range(j, rank):
            Pi = P[i * B :]
            Vi = V[(j * rank + i) * B :]
            for b in range(n):
                Pi[b] = HBj[b] * Pi[b] - ACC[b] * Vi[b]
        # M -= v w^T + w v^T, and PN = M v_{j+1} from the updated entries
        nxt = j + 1 < m
        for i in range(j + 1, rank):
            PNi = PN[i * B :]
            for b in range(n):
                PNi[b] = 0.0
        for i in range(j, rank):
            Vi = V[(j * rank + i) * B :]
            Wi = P[i * B :]
            Mij = M[(i * rank + j) * B :]
            Vj = V[(j * rank + j) * B :]
            Wj = P[j * B :]
            for b in range(n):
                Mij[b] -= Vi[b] * Wj[b] + Wi[b] * Vj[b]
            if i == j:
                continue
            PNi = PN[i * B :]
            Ui = V[((j + 1) * rank + i) * B :] if nxt else V
            for k in range(j + 1, i):
                Mik = M[(i * rank + k) * B :]
                Vk = V[(j * rank + k) * B :]
                Wk = P[k * B :]
                if nxt:
                    Uk = V[((j + 1) * rank + k) * B :]
                    PNk = PN[k * B :]
                    for b in range(n):
                        mik = Mik[b] - (Vi[b] * Wk[b] + Wi[b] * Vk[b])
                        Mik[b] = mik
                        PNi[b] += mik * Uk[b]
                        PNk[b] += mik * Ui[b]
                else:
                    for b in range(n):
                        Mik[b] -= Vi[b] * Wk[b] + Wi[b] * Vk[b]
            Mii = M[(i * rank + i) * B :]
            for b in range(n):
                Mii[b] -= Vi[b] * Wi[b] + Wi[b] * Vi[b]
            if nxt:
                for b in range(n):
                    PNi[b] += Mii[b] * Ui[b]
        if nxt:
            P, PN = PN, P
    for c1 in range(nn):
        for c2 in range(c1 + 1):
            Ro = RR[(c1 * nn + c2) * B :]
            Mo = M[((m + c1) * rank + (m + c2)) * B :]
            for b in range(n):
                Ro[b] = Mo[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _reflect(n, rank, j, V, HB, X, ACC):
    """``X = H_j X`` in place (``X``: ``rank`` rows; the reflector of :func:`_null_basis`)."""
    B = BLOCK
    for b in range(n):
        ACC[b] = 0.0
    for i in range(j, rank):
        Vi = V[(j * rank + i) * B :]
        Xi = X[i * B :]
        for b in range(n):
            ACC[b] += Vi[b] * Xi[b]
    HBj = HB[j * B :]
    for b in range(n):
        ACC[b] = HBj[b] * ACC[b]
    for i in range(j, rank):
        Vi = V[(j * rank + i) * B :]
        Xi = X[i * B :]
        for b in range(n):
            Xi[b] -= ACC[b] * Vi[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _merit_test(n, rank, ZT, MT, MU, PHI0, SLOPE, SLACK, SC, ALPHA, PEND, OKT, ST):
    """Armijo test ``merit(zt) <= phi0 + c1 alpha slope + slack`` on pending slots.

    ``MT[b]`` holds ``|c(zt)|``; ``OKT[b]`` becomes 1 where the test passes;
    slots whose test is too close to call (or not finite) become ``HARD``.
    """
    B = BLOCK
    for b in range(n):
        OKT[b] = 0.0
        MT[B + b] = 0.0
    for r in range(rank):
        for b in range(n):
            MT[B + b] += ZT[r * B + b] * ZT[r * B + b]
    for b in range(n):
        step = _ARMIJO * ALPHA[b] * SLOPE[b]
        merit = 0.5 * MT[B + b] + MU[b] * MT[b]
        rhs = PHI0[b] + step + SLACK[b]
        band = _MERIT_MARGIN * (abs(merit) + abs(PHI0[b]) + abs(step)) + 1e-12 * MU[b] * SC[b]
        pend = (PEND[b] > 0.5) & (ST[b] == ACTIVE)
        finite = merit - merit == 0.0
        near = (abs(merit - rhs) <= band) | ~finite
        ok = merit <= rhs
        ST[b] = HARD if pend & near else ST[b]
        OKT[b] = 1.0 if pend & ~near & ok else 0.0


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _store_rows(
    n,
    dim,
    done_too,
    TH,
    TH0,
    P,
    MISS,
    IT,
    ST,
    ROW,
    w_row,
    w_col,
    w_val,
    th_out,
    pts_out,
    it_out,
    res_out,
    dist_out,
    state_out,
    D,
):
    """Write finished slots out: ``DONE`` ones in full (if ``done_too``), ``HARD`` ones as flags."""
    B = BLOCK
    dof = th_out.shape[1]
    for b in range(n):
        if ST[b] == HARD:
            state_out[ROW[b]] = 1
    if not done_too:
        return
    count = 0
    for b in range(n):
        count += 1 if ST[b] == DONE else 0
    if count == 0:
        return
    _squared_distances(n, TH, TH0, w_row, w_col, w_val, D)
    npts = pts_out.shape[1]
    for b in range(n):
        if ST[b] == DONE:
            r = ROW[b]
            for k in range(dof):
                th_out[r, k] = TH[k * B + b]
            for p in range(npts):
                for x in range(dim):
                    pts_out[r, p, x] = P[(3 * p + x) * B + b]
            it_out[r] = np.int64(IT[b])
            res_out[r] = MISS[b]
            dist_out[r] = math.sqrt(D[b])
            state_out[r] = 0


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _fill_rows(n, rows, X, value):
    B = BLOCK
    for i in range(rows):
        for b in range(n):
            X[i * B + b] = value


# ---------------------------------------------------------------------------- the exact method: steps


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _exact_decide(na, m, rank, kkt_tol, max_iter, G, Z, LAM, V, STAT, ZN, MISS, TOL, SC, RB, IT, ST, D):
    """The least-squares multiplier, stationarity and the reference's decisions; returns the active count."""
    B = BLOCK
    for r in range(m):
        for b in range(na):
            LAM[r * B + b] = -LAM[r * B + b]
    _rmatvec(na, m, rank, G, LAM, V)
    for r in range(rank):
        for b in range(na):
            V[r * B + b] = Z[r * B + b] + V[r * B + b]
    _norm(na, rank, V, STAT)
    _norm(na, rank, Z, ZN)
    for b in range(na):
        D[b] = 0.0
    for i in range(m * rank):
        for b in range(na):
            g = G[i * B + b]
            D[b] += g - g
    active = 0
    for b in range(na):
        miss = MISS[b]
        tol = TOL[b]
        zn = ZN[b]
        stat = STAT[b]
        broken = ~(miss - miss == 0.0) | ~(D[b] == 0.0)
        sing = ~(RB[b] > _SAFE_RCOND)
        miss_near = abs(miss - tol) <= _TOL_MARGIN * tol + _ABS_MARGIN * SC[b]
        kkt = kkt_tol * zn
        kkt_near = (zn > 0.0) & (abs(stat - kkt) <= _KKT_MARGIN * kkt)
        hit = miss <= tol
        done = hit & (stat <= kkt)
        last = (IT[b] >= max_iter) | (IT[b] >= _FAST_MAX_ITER)
        new = (
            HARD
            if (broken | sing | miss_near | (hit & kkt_near))
            else (DONE if done else (HARD if last else ACTIVE))
        )
        st = ST[b]
        st = new if st == ACTIVE else st
        ST[b] = st
        active += 1 if st == ACTIVE else 0
    return active


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _convexity_certificate(na, rank, HZ, GC, D, ST):
    """``GC[b]`` 1 where Gershgorin's bound certifies the reduced Hessian positive definite.

    Returns how many active slots lack the certificate.
    """
    B = BLOCK
    # a cheap certificate that the reduced Hessian is positive definite: Gershgorin's
    # lower bound on the smallest eigenvalue of HZ (which bounds the reduced one's)
    for b in range(na):
        GC[b] = 1.0e300
        D[b] = 0.0
    for i in range(rank):
        for b in range(na):
            D[B + b] = 0.0
        for j in range(rank):
            if j != i:
                o = (i * rank + j) * B
                for b in range(na):
                    D[B + b] += abs(HZ[o + b])
        o = (i * rank + i) * B
        for b in range(na):
            hii = HZ[o + b]
            g = hii - D[B + b]
            GC[b] = g if g < GC[b] else GC[b]
            D[b] = abs(hii) if abs(hii) > D[b] else D[b]
    uncertain = 0
    for b in range(na):
        sure = GC[b] > _CONVEX_EIG + _CONVEX_MARGIN * (1.0 + D[b])
        GC[b] = 1.0 if sure else 0.0
        uncertain += 1 if (ST[b] == ACTIVE) & ~sure else 0
    return uncertain


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _range_space_step(na, m, rank, HZ, HL, G, XG, SG, SGL, Z, YV, CC, LAMR, V, DZR, OKL, ZERO, ACC, GC, ST):
    """Newton's step by the range-space method (``HZ`` positive definite): ``DZR``, multiplier ``LAMR``."""
    B = BLOCK
    # range-space solve of the KKT system with HZ = Lh Lh^T positive definite:
    # (G HZ^-1 G^T) lam = c - G HZ^-1 z,  dz = -HZ^-1 (z + G^T lam)
    _fill_rows(na, 1, OKL, 1.0)
    _cholesky(na, rank, HZ, HL, OKL, ZERO, ACC)
    for r in range(m * rank):
        for b in range(na):
            XG[r * B + b] = G[r * B + b]
    for r in range(m):
        _forward_subst(na, rank, HL, XG, r * rank * B, ACC)
    for r1 in range(m):
        for r2 in range(r1 + 1):
            o = (r1 * m + r2) * B
            for b in range(na):
                SG[o + b] = 0.0
            for i in range(rank):
                x1 = (r1 * rank + i) * B
                x2 = (r2 * rank + i) * B
                for b in range(na):
                    SG[o + b] += XG[x1 + b] * XG[x2 + b]
    _cholesky(na, m, SG, SGL, OKL, ZERO, ACC)
    for b in range(na):
        ST[b] = HARD if (ST[b] == ACTIVE) & (GC[b] > 0.5) & (OKL[b] < 0.5) else ST[b]
    for i in range(rank):
        for b in range(na):
            YV[i * B + b] = Z[i * B + b]
    _forward_subst(na, rank, HL, YV, 0, ACC)
    for r in range(m):
        o = r * B
        for b in range(na):
            LAMR[o + b] = CC[o + b]
        for i in range(rank):
            x = (r * rank + i) * B
            for b in range(na):
                LAMR[o + b] -= XG[x + b] * YV[i * B + b]
    _chol_solve(na, m, SGL, LAMR, ACC)
    for i in range(rank):
        o = i * B
        for b in range(na):
            V[o + b] = YV[o + b]
        for r in range(m):
            x = (r * rank + i) * B
            for b in range(na):
                V[o + b] += XG[x + b] * LAMR[r * B + b]
    _back_subst(na, rank, HL, V, 0, ACC)
    for i in range(rank):
        for b in range(na):
            DZR[i * B + b] = -V[i * B + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _null_space_step(
    na,
    m,
    rank,
    nn,
    G,
    A,
    HV,
    HB,
    Q2,
    HZ,
    RR,
    RL,
    SH,
    SL,
    OKH,
    OKL,
    ZERO,
    ACC,
    CC,
    GL,
    U,
    DZ,
    Z,
    V,
    YR,
    LAMN,
    ST,
):
    """Newton's step by the null-space method, with the reference's convexity test.

    Writes ``DZ`` and the multiplier ``LAMN`` (up to its sign).
    """
    B = BLOCK
    if nn > 0:
        _null_basis(na, m, rank, G, A, HV, HB, Q2)
        _reduced(na, m, rank, nn, HZ, HV, HB, Q2, V, DZ, RR, ACC)
        for b in range(na):
            top = 0.0
            for i in range(nn):
                v = abs(RR[(i * nn + i) * B + b])
                top = v if v > top else top
            delta = _CONVEX_MARGIN * (1.0 + top)
            SH[b] = _CONVEX_EIG + delta
            SL[b] = _CONVEX_EIG - delta
        _fill_rows(na, 1, OKH, 1.0)
        _fill_rows(na, 1, OKL, 1.0)
        _cholesky(na, nn, RR, RL, OKH, SH, ACC)
        flat = 0  # active slots whose reduced Hessian fails the higher margin
        for b in range(na):
            flat += 1 if (ST[b] == ACTIVE) & ~(OKH[b] > 0.5) else 0
        if flat > 0:  # the lower margin only decides for those (too close to call: HARD)
            _cholesky(na, nn, RR, RL, OKL, SL, ACC)
        for b in range(na):
            act = ST[b] == ACTIVE
            convex = OKH[b] > 0.5
            near = ~convex & (OKL[b] > 0.5)
            ST[b] = HARD if act & near else ST[b]
            OKH[b] = 1.0 if convex else 0.0
        # Gauss-Newton Hessian (identity) where the reduced Hessian is not positive definite
        for i in range(rank):
            for j in range(rank):
                o = (i * rank + j) * B
                val = 1.0 if i == j else 0.0
                for b in range(na):
                    HZ[o + b] = HZ[o + b] if OKH[b] > 0.5 else val
        for i in range(nn):
            for j in range(i + 1):
                o = (i * nn + j) * B
                val = 1.0 if i == j else 0.0
                for b in range(na):
                    RR[o + b] = RR[o + b] if OKH[b] > 0.5 else val
        _fill_rows(na, 1, OKL, 1.0)
        _cholesky(na, nn, RR, RL, OKL, ZERO, ACC)
    # range-space step dz_r = -G^T gram^-1 c
    for r in range(m):
        for b in range(na):
            U[r * B + b] = CC[r * B + b]
    _chol_solve(na, m, GL, U, ACC)
    _rmatvec(na, m, rank, G, U, DZ)
    for r in range(rank):
        for b in range(na):
            DZ[r * B + b] = -DZ[r * B + b]
    if nn > 0:
        # null-space step: (Q2^T HZ Q2) y = -Q2^T (z + HZ dz_r); dz = dz_r + Q2 y
        _matvec(na, rank, rank, HZ, DZ, V)
        for r in range(rank):
            for b in range(na):
                V[r * B + b] = Z[r * B + b] + V[r * B + b]
        # Q2^T x = (H_{m-1} ... H_0 x)[m:] and Q2 y = H_0 ... H_{m-1} [0; y]
        for j in range(m):
            _reflect(na, rank, j, HV, HB, V, ACC)
        for r in range(nn):
            for b in range(na):
                YR[r * B + b] = V[(m + r) * B + b]
        _chol_solve(na, nn, RL, YR, ACC)
        for r in range(m):
            for b in range(na):
                V[r * B + b] = 0.0
        for r in range(nn):
            for b in range(na):
                V[(m + r) * B + b] = -YR[r * B + b]
        for j in range(m - 1, -1, -1):
            _reflect(na, rank, j, HV, HB, V, ACC)
        for r in range(rank):
            for b in range(na):
                DZ[r * B + b] = DZ[r * B + b] + V[r * B + b]
    # multiplier lam_new = -gram^-1 G (z + HZ dz)
    _matvec(na, rank, rank, HZ, DZ, V)
    for r in range(rank):
        for b in range(na):
            V[r * B + b] = Z[r * B + b] + V[r * B + b]
    _matvec(na, m, rank, G, V, LAMN)
    _chol_solve(na, m, GL, LAMN, ACC)


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _sparse_cholesky(na, rank, col_ptr, ent_row, upd_ptr, upd_a, upd_b, KX, LX, OK, shift, ACC):
    """The plan's Cholesky of ``K - shift I`` (entries ``KX``) into ``LX``, as :func:`_cholesky`.

    Left-looking, column by column; the diagonal holds reciprocals. ``OK[b]``
    becomes 0 where a pivot is not positive (the reciprocal is 1 there).
    """
    B = BLOCK
    if na == 1:
        _sparse_cholesky_one(rank, col_ptr, upd_ptr, upd_a, upd_b, KX, LX, OK, shift[0])
        return
    for p in range(rank):
        d = col_ptr[p]
        for e in range(d, col_ptr[p + 1]):
            Ke = KX[e * B :]
            for b in range(na):
                ACC[b] = Ke[b]
            if e == d:
                for b in range(na):
                    ACC[b] -= shift[b]
            u0 = upd_ptr[e]
            u1 = upd_ptr[e + 1]
            # four products per pass over ACC (its loads and stores bound the loop)
            for u in range(u0, u1 - 3, 4):
                La = LX[upd_a[u] * B :]
                Lb = LX[upd_b[u] * B :]
                Lc = LX[upd_a[u + 1] * B :]
                Ld = LX[upd_b[u + 1] * B :]
                Lf = LX[upd_a[u + 2] * B :]
                Lg = LX[upd_b[u + 2] * B :]
                Lh = LX[upd_a[u + 3] * B :]
                Li = LX[upd_b[u + 3] * B :]
                for b in range(na):
                    ACC[b] -= (La[b] * Lb[b] + Lc[b] * Ld[b]) + (Lf[b] * Lg[b] + Lh[b] * Li[b])
            for u in range(u1 - (u1 - u0) % 4, u1):
                La = LX[upd_a[u] * B :]
                Lb = LX[upd_b[u] * B :]
                for b in range(na):
                    ACC[b] -= La[b] * Lb[b]
            Le = LX[e * B :]
            if e == d:
                for b in range(na):
                    v = ACC[b]
                    good = v > 0.0
                    OK[b] = OK[b] if good else 0.0
                    Le[b] = 1.0 / math.sqrt(v if good else 1.0)
            else:
                Ld = LX[d * B :]
                for b in range(na):
                    Le[b] = ACC[b] * Ld[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _sparse_cholesky_one(rank, col_ptr, upd_ptr, upd_a, upd_b, KX, LX, OK, shift):
    """:func:`_sparse_cholesky` of one posture (lane 0), in the same order: the same bits.

    A single call's block is one posture, and a loop per multiply-add would
    cost its setup each time (most of a one-posture Newton step).
    """
    B = BLOCK
    for p in range(rank):
        d = col_ptr[p]
        for e in range(d, col_ptr[p + 1]):
            acc = KX[e * B]
            if e == d:
                acc -= shift
            u0 = upd_ptr[e]
            u1 = upd_ptr[e + 1]
            for u in range(u0, u1 - 3, 4):
                acc -= (LX[upd_a[u] * B] * LX[upd_b[u] * B] + LX[upd_a[u + 1] * B] * LX[upd_b[u + 1] * B]) + (
                    LX[upd_a[u + 2] * B] * LX[upd_b[u + 2] * B] + LX[upd_a[u + 3] * B] * LX[upd_b[u + 3] * B]
                )
            for u in range(u1 - (u1 - u0) % 4, u1):
                acc -= LX[upd_a[u] * B] * LX[upd_b[u] * B]
            if e == d:
                good = acc > 0.0
                OK[0] = OK[0] if good else 0.0
                LX[e * B] = 1.0 / math.sqrt(acc if good else 1.0)
            else:
                LX[e * B] = acc * LX[d * B]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _inverse_bound(na, rank, col_ptr, ent_row, LX, Y, X, YMAX, XMAX):
    """``YMAX * XMAX >= |L^-1|_inf |L^-1|_1 >= |L^-1|_2^2`` for the plan's factor ``LX``.

    With the comparison matrix ``M`` (``|L_ii|`` on the diagonal, ``-|L_ij|``
    below it), ``|L^-1| <= M^-1`` entrywise, so ``|L^-1|_inf <= max(M^-1 e)``
    and ``|L^-1|_1 <= max(M^-T e)`` (Higham, *Accuracy and Stability of
    Numerical Algorithms*, section 8.3): two triangular solves, every term
    positive. ``Y``, ``X``: ``rank`` rows each.
    """
    B = BLOCK
    if na == 1:
        for p in range(rank):
            Y[p * B] = 1.0
        ymax = 0.0
        for p in range(rank):
            d = col_ptr[p]
            y = Y[p * B] * LX[d * B]
            ymax = max(ymax, y)
            for e in range(d + 1, col_ptr[p + 1]):
                Y[ent_row[e] * B] += abs(LX[e * B]) * y
        xmax = 0.0
        for p in range(rank - 1, -1, -1):
            d = col_ptr[p]
            acc = 1.0
            for e in range(d + 1, col_ptr[p + 1]):
                acc += abs(LX[e * B]) * X[ent_row[e] * B]
            x = acc * LX[d * B]
            X[p * B] = x
            xmax = max(xmax, x)
        YMAX[0] = ymax
        XMAX[0] = xmax
        return
    for b in range(na):
        YMAX[b] = 0.0
        XMAX[b] = 0.0
    for p in range(rank):
        Yp = Y[p * B :]
        for b in range(na):
            Yp[b] = 1.0
    for p in range(rank):
        d = col_ptr[p]
        Yp = Y[p * B :]
        Ld = LX[d * B :]
        for b in range(na):
            y = Yp[b] * Ld[b]
            Yp[b] = y
            YMAX[b] = max(YMAX[b], y)
        for e in range(d + 1, col_ptr[p + 1]):
            Yi = Y[ent_row[e] * B :]
            Le = LX[e * B :]
            for b in range(na):
                Yi[b] += abs(Le[b]) * Yp[b]
    for p in range(rank - 1, -1, -1):
        d = col_ptr[p]
        Xp = X[p * B :]
        for b in range(na):
            Xp[b] = 1.0
        for e in range(d + 1, col_ptr[p + 1]):
            Xi = X[ent_row[e] * B :]
            Le = LX[e * B :]
            for b in range(na):
                Xp[b] += abs(Le[b]) * Xi[b]
        Ld = LX[d * B :]
        for b in range(na):
            x = Xp[b] * Ld[b]
            Xp[b] = x
            XMAX[b] = max(XMAX[b], x)


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _augmented_step(
    na,
    m,
    rank,
    plan,
    HK,
    G,
    GR,
    GL,
    CC,
    Z,
    KX,
    LX,
    LS,
    XQ,
    YP,
    RHO,
    SHF,
    SG,
    SGL,
    OKA,
    ZERO,
    ACC,
    DZ,
    LAMN,
    ST,
):
    """Newton's step from the sparse factor of ``K = HZ + rho G^T G`` (``_elimination``'s plan).

    ``HK``: ``HZ`` at the factor's entries (:func:`_packed_hessian`).

    ``lambda_min(K) > s``, with ``s`` above the reference's convexity threshold
    and its margin (``s`` bounds ``|RR_ii|`` by ``|HZ|_F``) and the factor's
    rounding (Higham's bound), proves the reduced Hessian convex (Finsler:
    ``Z^T K Z`` is the reduced Hessian). ``K``'s factor ``L`` and a bound on
    ``|L^-1|_2^2`` (:func:`_inverse_bound`) prove it; where that bound is too
    loose, a factor of ``K - s I`` decides. Then the KKT system is solved with
    ``K``'s factor (``K dz + G^T lam = -z - rho G^T c``, ``G dz = -c``: the same
    ``dz`` and ``lam`` as with ``HZ``) through the ``m x m`` Schur complement
    ``G K^-1 G^T``. ``rho = (1 + max |HZ_ii|) / min pivot^2`` of ``G G^T``.
    Writes ``DZ`` and ``LAMN`` for every slot, and ``OKA`` 1 where the step
    stands (proved, and the Schur complement factored); returns the number of
    active slots without it. The caller takes the dense null-space step for
    those slots (:func:`_keep_proved_steps` keeps this step for the others), so
    a slot's step never depends on the other slots of its block.
    """
    B = BLOCK
    perm = _plan_array(plan, 0)
    col_ptr = _plan_array(plan, 1)
    ent_row = _plan_array(plan, 2)
    ent_src = _plan_array(plan, 3)
    upd_ptr = _plan_array(plan, 4)
    upd_a = _plan_array(plan, 5)
    upd_b = _plan_array(plan, 6)
    gg_ptr = _plan_array(plan, 7)
    gg_row = _plan_array(plan, 8)
    reach_ptr = _plan_array(plan, 9)
    reach_col = _plan_array(plan, 10)
    pair_ptr = _plan_array(plan, 11)
    pair_idx = _plan_array(plan, 12)
    nnz = ent_row.shape[0]
    # rho = (1 + max |HZ_ii|) / min pivot^2 of G G^T (GL holds the reciprocal pivots)
    for b in range(na):
        RHO[b] = 0.0
        ACC[b] = 0.0
    for p in range(rank):
        Hr = HK[col_ptr[p] * B :]  # a diagonal entry (the max is the same in any order)
        for b in range(na):
            RHO[b] = max(RHO[b], abs(Hr[b]))
    for q in range(m):
        Lq = GL[(q * m + q) * B :]
        for b in range(na):
            ACC[b] = max(ACC[b], Lq[b] * Lq[b])
    for b in range(na):
        rho = (1.0 + RHO[b]) * ACC[b]
        RHO[b] = rho if (rho > 0.0) & (rho < 1e300) else 1.0
    # the shift: the threshold plus the margin times |HZ|_F (a bound on |RR_ii|), plus the rounding
    # of K's factor, |L L^T - K|_2 <= n gamma_(n+1) |K|_2 (Higham, Accuracy and Stability of Numerical
    # Algorithms, 2nd ed., theorem 10.5 and |L^T||L| <= n |K|_2), four times over, with
    # |K|_2 <= |HZ|_F + rho |G|_F^2 (forming K rounds less: m + 1 terms an entry)
    rounding = 4.0 * rank * (rank + 1) * 1.1102230246251565e-16
    for b in range(na):
        SHF[b] = 0.0  # |HZ|_F^2 over the pattern
        ACC[b] = 0.0  # |G|_F^2, the trace of G G^T
    for q in range(m):
        Gq = GR[(q * m + q) * B :]
        for b in range(na):
            ACC[b] += Gq[b]
    # (the diagonal of each column weight 1, the others 2)
    for p in range(rank):
        for e in range(col_ptr[p], col_ptr[p + 1]):
            w = 1.0 if e == col_ptr[p] else 2.0
            if na == 1:  # (one posture: a statement, not a loop; the same bits)
                SHF[0] += w * (HK[e * B] * HK[e * B])
                continue
            He = HK[e * B :]
            for b in range(na):
                SHF[b] += w * (He[b] * He[b])
    for b in range(na):
        norm = math.sqrt(SHF[b]) + RHO[b] * ACC[b]  # >= |K|_2
        SHF[b] = _CONVEX_EIG + _CONVEX_MARGIN * (1.0 + math.sqrt(SHF[b])) + rounding * norm
    # K's entries
    # (the sum over the rows of G that reach both coordinates, in order from 0.0; three rows a pass,
    # as a whole point's: the same sums, a third of the stores, none where there are just three)
    for e in range(nnz):
        src = ent_src[e]
        ga = src // rank
        gb = src - ga * rank
        Ke = KX[e * B :]
        He = HK[e * B :]
        t0 = gg_ptr[e]
        t1 = gg_ptr[e + 1]
        if na == 1:  # (one posture: statements, not loops; the same bits)
            acc = 0.0
            for t in range(t0, t1):
                q = gg_row[t]
                acc += G[(q * rank + ga) * B] * G[(q * rank + gb) * B]
            KX[e * B] = HK[e * B] + RHO[0] * acc
            continue
        if t1 - t0 == 3:
            A0, B0 = G[(gg_row[t0] * rank + ga) * B :], G[(gg_row[t0] * rank + gb) * B :]
            A1, B1 = G[(gg_row[t0 + 1] * rank + ga) * B :], G[(gg_row[t0 + 1] * rank + gb) * B :]
            A2, B2 = G[(gg_row[t0 + 2] * rank + ga) * B :], G[(gg_row[t0 + 2] * rank + gb) * B :]
            for b in range(na):
                Ke[b] = He[b] + RHO[b] * (((0.0 + A0[b] * B0[b]) + A1[b] * B1[b]) + A2[b] * B2[b])
            continue
        for b in range(na):
            ACC[b] = 0.0
        t = t0
        while t + 3 <= t1:
            A0, B0 = G[(gg_row[t] * rank + ga) * B :], G[(gg_row[t] * rank + gb) * B :]
            A1, B1 = G[(gg_row[t + 1] * rank + ga) * B :], G[(gg_row[t + 1] * rank + gb) * B :]
            A2, B2 = G[(gg_row[t + 2] * rank + ga) * B :], G[(gg_row[t + 2] * rank + gb) * B :]
            for b in range(na):
                ACC[b] = ((ACC[b] + A0[b] * B0[b]) + A1[b] * B1[b]) + A2[b] * B2[b]
            t += 3
        while t < t1:
            Ga = G[(gg_row[t] * rank + ga) * B :]
            Gb = G[(gg_row[t] * rank + gb) * B :]
            for b in range(na):
                ACC[b] += Ga[b] * Gb[b]
            t += 1
        for b in range(na):
            Ke[b] = He[b] + RHO[b] * ACC[b]
    # K's factor, and 1 / lambda_min(K) <= |L^-1|_1 |L^-1|_inf <= the comparison-matrix bound
    _fill_rows(na, 1, OKA, 1.0)
    _sparse_cholesky(na, rank, col_ptr, ent_row, upd_ptr, upd_a, upd_b, KX, LX, OKA, ZERO, ACC)
    _inverse_bound(na, rank, col_ptr, ent_row, LX, YP, XQ, ACC, LAMN)
    # every slot is decided on its own (its proof does not depend on the block's other slots):
    # PROOF 2 where the bound proves it, 1 where K's factor exists but the bound is loose, else 0
    PROOF = XQ[:B]
    loose = 0
    for b in range(na):
        good = OKA[b] > 0.5
        proven = good & (SHF[b] * (ACC[b] * LAMN[b]) * (1.0 + 1e-12) < 1.0)
        PROOF[b] = 2.0 if proven else (1.0 if good else 0.0)
        loose += 1 if (ST[b] == ACTIVE) & good & ~proven else 0
        OKA[b] = 1.0 if proven else 0.0
    if loose > 0:
        # where the bound is loose, a factor of K - s I (into LS) decides
        _fill_rows(na, 1, OKA, 1.0)
        _sparse_cholesky(na, rank, col_ptr, ent_row, upd_ptr, upd_a, upd_b, KX, LS, OKA, SHF, ACC)
        for b in range(na):
            proof = PROOF[b]
            OKA[b] = 1.0 if (proof > 1.5) | ((proof > 0.5) & (OKA[b] > 0.5)) else 0.0
    # the right-hand side -z - rho G^T c, in the order of elimination, and L y = it
    for p in range(rank):
        a = perm[p]
        Yp = YP[p * B :]
        Za = Z[a * B :]
        for b in range(na):
            ACC[b] = 0.0
        for q in range(m):
            Ga = G[(q * rank + a) * B :]
            Cq = CC[q * B :]
            for b in range(na):
                ACC[b] += Ga[b] * Cq[b]
        for b in range(na):
            Yp[b] = -Za[b] - RHO[b] * ACC[b]
    for p in range(rank):
        Yp = YP[p * B :]
        Ld = LX[col_ptr[p] * B :]
        for b in range(na):
            Yp[b] *= Ld[b]
        for e in range(col_ptr[p] + 1, col_ptr[p + 1]):
            Yi = YP[ent_row[e] * B :]
            Le = LX[e * B :]
            for b in range(na):
                Yi[b] -= Le[b] * Yp[b]
    # X = L^-1 P G^T, column q over the rows its solve reaches
    for q in range(m):
        Xq = XQ[q * rank * B :]
        Gq = G[q * rank * B :]
        for t in range(reach_ptr[q], reach_ptr[q + 1]):
            p = reach_col[t]
            Xp = Xq[p * B :]
            Gp = Gq[perm[p] * B :]
            for b in range(na):
                Xp[b] = Gp[b]
        for t in range(reach_ptr[q], reach_ptr[q + 1]):
            p = reach_col[t]
            Xp = Xq[p * B :]
            Ld = LX[col_ptr[p] * B :]
            for b in range(na):
                Xp[b] *= Ld[b]
            for e in range(col_ptr[p] + 1, col_ptr[p + 1]):
                if na == 1:
                    Xq[ent_row[e] * B] -= LX[e * B] * Xp[0]
                    continue
                Xi = Xq[ent_row[e] * B :]
                Le = LX[e * B :]
                for b in range(na):
                    Xi[b] -= Le[b] * Xp[b]
    # the Schur complement S = X^T X and S lam = X^T y + c
    k = 0
    for q1 in range(m):
        X1 = XQ[q1 * rank * B :]
        for q2 in range(q1 + 1):
            X2 = XQ[q2 * rank * B :]
            So = SG[(q1 * m + q2) * B :]
            for b in range(na):
                So[b] = 0.0
            for t in range(pair_ptr[k], pair_ptr[k + 1]):
                p = pair_idx[t]
                if na == 1:
                    So[0] += X1[p * B] * X2[p * B]
                    continue
                X1p = X1[p * B :]
                X2p = X2[p * B :]
                for b in range(na):
                    So[b] += X1p[b] * X2p[b]
            k += 1
        Lq = LAMN[q1 * B :]
        Cq = CC[q1 * B :]
        for b in range(na):
            Lq[b] = Cq[b]
        for t in range(reach_ptr[q1], reach_ptr[q1 + 1]):
            p = reach_col[t]
            X1p = X1[p * B :]
            Yp = YP[p * B :]
            for b in range(na):
                Lq[b] += X1p[b] * Yp[b]
    _cholesky(na, m, SG, SGL, OKA, ZERO, ACC)
    _chol_solve(na, m, SGL, LAMN, ACC)
    # L^T P dz = y - X lam
    for q in range(m):
        Xq = XQ[q * rank * B :]
        Lq = LAMN[q * B :]
        for t in range(reach_ptr[q], reach_ptr[q + 1]):
            p = reach_col[t]
            Xp = Xq[p * B :]
            Yp = YP[p * B :]
            for b in range(na):
                Yp[b] -= Xp[b] * Lq[b]
    for p in range(rank - 1, -1, -1):
        Yp = YP[p * B :]
        for e in range(col_ptr[p] + 1, col_ptr[p + 1]):
            Yi = YP[ent_row[e] * B :]
            Le = LX[e * B :]
            for b in range(na):
                Yp[b] -= Le[b] * Yi[b]
        Ld = LX[col_ptr[p] * B :]
        Da = DZ[perm[p] * B :]
        for b in range(na):
            v = Yp[b] * Ld[b]
            Yp[b] = v
            Da[b] = v
    uncertain = 0
    for b in range(na):
        uncertain += 1 if (ST[b] == ACTIVE) & ~(OKA[b] > 0.5) else 0
    return uncertain


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _keep_proved_steps(na, m, rank, OKA, DZS, LAMS, STS, DZ, LAMN, ST):
    """Slots the sparse step stands for (``OKA``) keep its step and their state.

    ``DZS``, ``LAMS``: its step; ``STS``: the states before the null-space step,
    run for the others, which may mark a slot too close to call.
    """
    for b in range(na):
        ST[b] = STS[b] if OKA[b] > 0.5 else ST[b]
    _take_range_step(na, m, rank, OKA, DZS, LAMS, DZ, LAMN)


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _take_range_step(na, m, rank, GC, DZR, LAMR, DZ, LAMN):
    """Slots with the convexity certificate take the range-space step, the others the null-space one."""
    B = BLOCK
    # rows with the certificate take the range-space step, the others the null-space one
    for i in range(rank):
        for b in range(na):
            DZ[i * B + b] = DZR[i * B + b] if GC[b] > 0.5 else DZ[i * B + b]
    for r in range(m):
        for b in range(na):
            LAMN[r * B + b] = LAMR[r * B + b] if GC[b] > 0.5 else LAMN[r * B + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _merit_slope(na, m, rank, Z, DZ, MU, MUR, LAMN, MISS, SLOPE, D, GN, ST):
    """Penalty parameter and slope of the merit; marks the Gauss-Newton fallbacks, returns their number."""
    B = BLOCK
    _norm(na, m, LAMN, MUR)
    for b in range(na):
        MUR[b] = max(MU[b], 2.0 * MUR[b])
        SLOPE[b] = 0.0
        D[b] = 0.0
    for r in range(rank):
        for b in range(na):
            t = Z[r * B + b] * DZ[r * B + b]
            SLOPE[b] += t
            D[b] += abs(t)
    count = 0
    for b in range(na):
        slope = SLOPE[b] - MUR[b] * MISS[b]
        SLOPE[b] = slope
        act = ST[b] == ACTIVE
        finite = slope - slope == 0.0
        near = ~finite | (abs(slope) <= _SLOPE_MARGIN * (D[b] + MUR[b] * MISS[b]))
        ST[b] = HARD if act & near else ST[b]
        gn = act & ~near & (slope >= 0.0)
        GN[b] = 1.0 if gn else 0.0
        count += 1 if gn else 0
    return count


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _gauss_newton(na, m, rank, G, Z, CC, GL, U, DZG, PHI0, SLACK, MU, MUR, MISS, SLOPE, GN, ST, DZ, ACC):
    """The Gauss-Newton step where Newton's is no descent direction (``GN`` slots)."""
    B = BLOCK
    # Gauss-Newton fallback where Newton's step is no descent direction
    _matvec(na, m, rank, G, Z, U)
    for r in range(m):
        for b in range(na):
            U[r * B + b] = CC[r * B + b] - U[r * B + b]
    _chol_solve(na, m, GL, U, ACC)
    _rmatvec(na, m, rank, G, U, DZG)
    for r in range(rank):
        for b in range(na):
            DZG[r * B + b] = -Z[r * B + b] - DZG[r * B + b]
    _norm(na, m, U, PHI0)
    for b in range(na):
        PHI0[b] = max(MU[b], 2.0 * PHI0[b])
        SLACK[b] = 0.0
    for r in range(rank):
        for b in range(na):
            SLACK[b] += Z[r * B + b] * DZG[r * B + b]
    for b in range(na):
        g = GN[b] > 0.5
        MUR[b] = PHI0[b] if g else MUR[b]
        slope = SLACK[b] - PHI0[b] * MISS[b]
        SLOPE[b] = slope if g else SLOPE[b]
        ST[b] = HARD if g & ~(slope - slope == 0.0) else ST[b]
    for r in range(rank):
        for b in range(na):
            DZ[r * B + b] = DZG[r * B + b] if GN[b] > 0.5 else DZ[r * B + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _line_search_start(na, rank, Z, MU, MUR, MISS, PHI0, SLACK, ALPHA, PEND, ST):
    """Keep the penalty parameter; the merit at the current point, the slack, full steps pending."""
    B = BLOCK
    for b in range(na):
        MU[b] = MUR[b] if ST[b] == ACTIVE else MU[b]

    # ---- backtracking line search on the exact penalty, with a second-order correction
    for b in range(na):
        PHI0[b] = 0.0
    for r in range(rank):
        for b in range(na):
            PHI0[b] += Z[r * B + b] * Z[r * B + b]
    for b in range(na):
        phi0 = 0.5 * PHI0[b] + MUR[b] * MISS[b]
        PHI0[b] = phi0
        SLACK[b] = 1e-14 * (1.0 + abs(phi0))
        ALPHA[b] = 1.0
        PEND[b] = 1.0 if ST[b] == ACTIVE else 0.0


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _trial_point(na, rank, Z, ALPHA, DZ, ZT, PEND, ST):
    """``zt = z + alpha dz`` for the slots still waiting; returns how many wait (0: nothing done)."""
    B = BLOCK
    pending = 0
    for b in range(na):
        pending += 1 if (PEND[b] > 0.5) & (ST[b] == ACTIVE) else 0
    if pending == 0:
        return 0
    for r in range(rank):
        for b in range(na):
            ZT[r * B + b] = Z[r * B + b] + ALPHA[b] * DZ[r * B + b]
    return pending


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _accept(na, rank, OKT, PEND, ST, ZT, ZNEW):
    """Slots whose trial point passed take it; returns how many active slots still wait."""
    B = BLOCK
    failed = 0
    for b in range(na):
        ok = OKT[b] > 0.5
        PEND[b] = 0.0 if ok else PEND[b]
        failed += 1 if (PEND[b] > 0.5) & (ST[b] == ACTIVE) else 0
    for r in range(rank):
        for b in range(na):
            ZNEW[r * B + b] = ZT[r * B + b] if OKT[b] > 0.5 else ZNEW[r * B + b]
    return failed


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _correction_point(na, m, rank, GL, CT, U, G, V2, Z, DZ, ZT, ACC):
    """The second-order correction ``zs = z + dz - G^T gram^-1 c(z + dz)`` (into ``ZT``)."""
    B = BLOCK
    # second-order correction: zs = z + dz - G^T gram^-1 c(z + dz)
    for r in range(m):
        for b in range(na):
            U[r * B + b] = CT[r * B + b]
    _chol_solve(na, m, GL, U, ACC)
    _rmatvec(na, m, rank, G, U, V2)
    for r in range(rank):
        for b in range(na):
            ZT[r * B + b] = Z[r * B + b] + DZ[r * B + b] - V2[r * B + b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _halve(na, PEND, ALPHA):
    """Backtrack: halve the step of the slots still waiting."""
    for b in range(na):
        ALPHA[b] = 0.5 * ALPHA[b] if PEND[b] > 0.5 else ALPHA[b]


@njit(cache=_CACHE, fastmath=_FM, _nrt=False)
def _line_search_end(na, rank, PEND, Z, ALPHA, DZ, ZNEW, ST, IT):
    """Take the accepted points (the last tried one where the search ran out) and count the iteration."""
    B = BLOCK
    for r in range(rank):
        for b in range(na):
            stuck = PEND[b] > 0.5
            ZNEW[r * B + b] = Z[r * B + b] + ALPHA[b] * DZ[r * B + b] if stuck else ZNEW[r * B + b]
    for r in range(rank):
        for b in range(na):
            Z[r * B + b] = ZNEW[r * B + b] if ST[b] == ACTIVE else Z[r * B + b]
    for b in range(na):
        IT[b] += 1.0 if ST[b] == ACTIVE else 0.0


# ---------------------------------------------------------------------------- the exact method


@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def exact_rows(
    theta0,
    targets,
    lens,
    tol_user,
    rel_tol,
    kkt_tol,
    rank,
    l_row,
    l_col,
    l_val,
    l_diag,
    certify,
    plan,
    cov,
    diag,
    w_row,
    w_col,
    w_val,
    axis_code,
    axes,
    seg_start,
    lever,
    has_offset,
    offsets,
    directions,
    tree,
    slide,
    moves,
    root,
    point_idx,
    rows,
    dim,
    hp_ptr,
    hp_k,
    hp_l,
    hp_how,
    hp_mirror,
    tz,
    tp_t,
    tp_h,
    tp_e,
    hp_o,
    hp_t,
    hp_e,
    hp_c,
    max_iter,
    th_out,
    pts_out,
    it_out,
    res_out,
    dist_out,
    state_out,
):
    """The exact method (globalised SQP) on every row, as ``exact.solve_exact``.

    Parameters as :func:`paper_rows`, plus ``kkt_tol``, the nonzeros of the
    covariance factor ``L (dof, rank)`` (sorted by row) and ``certify``: where
    Gershgorin's bound certifies the Lagrangian's Hessian positive definite, take
    the range-space step (as the generated kernels do; the certified rows of a
    block, often one or two, cost a whole block's loops) or the null-space step
    like every other row (``False``); ``plan``: where not empty, the packed plan of
    :mod:`._elimination`, whose sparse step (:func:`_augmented_step`) every block
    takes first; the rows that lack its proof of convexity take the null-space
    step; ``hp_*`` to ``hp_c``, the Hessian's entries and the whitening's
    products that may be nonzero (:func:`exact_products`, made once per linkage,
    factor and set of targets). ``state_out`` 1 marks rows for NumPy.
    """
    n, dof = theta0.shape
    nseg = directions.shape[0]
    npts = nseg + 1
    npx = npts  # rows of P: the points, then the joint origins of segments with slides
    nf = 0  # frames saved for the points that segments branch from
    for i in range(nseg):
        npx = max(npx, tree[i, 3] + 1)
        nf = max(nf, tree[i, 2] + 1)
    nq = point_idx.shape[0]
    m = rows.shape[0]
    nn = rank - m
    nr = max(nn, 1)
    B = BLOCK
    # runtime values (not literals) so that every helper is compiled for one signature only
    one = np.int64(1)
    nil = np.int64(0)
    with_axes = n >= 0
    no_axes = n < 0
    # one workspace allocation, carved into the block's arrays: each starts on a 4 KiB boundary
    # plus a distinct cache-line offset (no 4K aliasing between arrays, see the module docstring)
    total = (
        _chain_workspace_size(dof, npx, nq, m, nseg)
        + (rank * B)
        + (B)
        + (m * B)
        + (m * B)
        + (B)
        + (2 * B)
        + (m * rank * B)
        + (m * m * B)
        + (m * m * B)
        + (B)
        + (B)
        + (B)
        + (m * B)
        + (m * B)
        + (m * B)
        + (rank * B)
        + (rank * B)
        + (B)
        + (B)
        + (dof * dof * B)
        + (dof * rank * B)
        + (rank * rank * B)
        + (max(rank * m, 1) * B)
        + (m * rank * B)
        + (m * B)
        + (rank * rank * B)
        + (nr * nr * B)
        + (nr * nr * B)
        + (nr * B)
        + (B)
        + (B)
        + (B)
        + (B)
        + (rank * B)
        + (rank * B)
        + (rank * B)
        + (rank * B)
        + (B)
        + (B)
        + (B)
        + (B)
        + (B)
        + (B)
        + (B)
        + (B)
        + (3 * B)
        + (max(9 * nf, 1) * B)
        + (3 * B)
    )
    ws = np.empty(total + 1024 * 63)
    TH, TH0, S, C, R, P, W, J3, TG, LN, SC, TOL, ST, IT, o = _chain_workspace(ws, dof, npx, nq, m, nseg)
    Z, o = _carve(ws, o, rank * B, 15)
    Z[:] = 0.0
    MU, o = _carve(ws, o, B, 16)
    MU[:] = 0.0
    CC, o = _carve(ws, o, m * B, 17)
    CT, o = _carve(ws, o, m * B, 18)
    MISS, o = _carve(ws, o, B, 19)
    MISS[:] = 0.0
    MT, o = _carve(ws, o, 2 * B, 20)
    MT[:] = 0.0
    G, o = _carve(ws, o, m * rank * B, 21)
    GR, o = _carve(ws, o, m * m * B, 22)
    GL, o = _carve(ws, o, m * m * B, 23)
    OK, o = _carve(ws, o, B, 24)
    RB, o = _carve(ws, o, B, 25)
    ZERO, o = _carve(ws, o, B, 26)
    ZERO[:] = 0.0
    LAM, o = _carve(ws, o, m * B, 27)
    LAMN, o = _carve(ws, o, m * B, 28)
    U, o = _carve(ws, o, m * B, 29)
    V, o = _carve(ws, o, rank * B, 30)
    V2, o = _carve(ws, o, rank * B, 31)
    STAT, o = _carve(ws, o, B, 32)
    ZN, o = _carve(ws, o, B, 33)
    H, o = _carve(ws, o, dof * dof * B, 34)
    T, o = _carve(ws, o, dof * rank * B, 35)
    HZ, o = _carve(ws, o, rank * rank * B, 36)
    A, o = _carve(ws, o, max(rank * m, 1) * B, 37)
    HV, o = _carve(ws, o, m * rank * B, 38)
    HB, o = _carve(ws, o, m * B, 39)
    Q2, o = _carve(ws, o, rank * rank * B, 40)  # HZ in the null-space basis (_reduced)
    RR, o = _carve(ws, o, nr * nr * B, 42)
    RL, o = _carve(ws, o, nr * nr * B, 43)
    YR, o = _carve(ws, o, nr * B, 44)
    OKH, o = _carve(ws, o, B, 45)
    OKL, o = _carve(ws, o, B, 46)
    SH, o = _carve(ws, o, B, 47)
    SL, o = _carve(ws, o, B, 48)
    DZ, o = _carve(ws, o, rank * B, 49)
    DZG, o = _carve(ws, o, rank * B, 50)
    ZT, o = _carve(ws, o, rank * B, 51)
    ZNEW, o = _carve(ws, o, rank * B, 52)
    MUR, o = _carve(ws, o, B, 53)
    SLOPE, o = _carve(ws, o, B, 54)
    PHI0, o = _carve(ws, o, B, 55)
    SLACK, o = _carve(ws, o, B, 56)
    ALPHA, o = _carve(ws, o, B, 57)
    PEND, o = _carve(ws, o, B, 58)
    OKT, o = _carve(ws, o, B, 59)
    GN, o = _carve(ws, o, B, 60)
    D, o = _carve(ws, o, 3 * B, 61)
    F, o = _carve(ws, o, max(9 * nf, 1) * B, 62)
    L3, o = _carve(ws, o, 3 * B, 63)
    assert o <= ws.shape[0]
    # the range-space Newton step's arrays
    ws2 = np.empty(
        3 * dof * B + rank * rank * B + m * rank * B + 2 * m * m * B + 2 * rank * B + m * B + B + 1024 * 9
    )
    o = 0
    AX, o = _carve(ws2, o, 3 * dof * B, 1)
    HL, o = _carve(ws2, o, rank * rank * B, 2)
    XG, o = _carve(ws2, o, m * rank * B, 3)
    SG, o = _carve(ws2, o, m * m * B, 4)
    SGL, o = _carve(ws2, o, m * m * B, 5)
    YV, o = _carve(ws2, o, rank * B, 6)
    GC, o = _carve(ws2, o, B, 7)
    DZR, o = _carve(ws2, o, rank * B, 8)
    LAMR = ws2[o : o + m * B]
    assert o + m * B <= ws2.shape[0]
    # the sparse step's arrays (an empty plan: none)
    sparse = plan.shape[0] > 0
    nnz = plan[2] if sparse else 0
    ws3 = np.empty((4 * nnz + m * rank + rank + 3) * B + 1024 * 8)
    o = 0
    KX, o = _carve(ws3, o, nnz * B, 1)
    LX, o = _carve(ws3, o, nnz * B, 2)
    LS, o = _carve(ws3, o, nnz * B, 7)
    HK, o = _carve(ws3, o, nnz * B, 8)
    XQ, o = _carve(ws3, o, m * rank * B, 3)
    YP, o = _carve(ws3, o, rank * B, 4)
    RHO, o = _carve(ws3, o, B, 5)
    SHF, o = _carve(ws3, o, B, 6)
    OKA = ws3[o : o + B]
    assert o + B <= ws3.shape[0]
    ROW = np.zeros(B, dtype=np.int64)
    ACC = np.empty(B)
    # the entries no constrained point feeds are zero for good (in the lanes a block uses)
    for e in range(dof * dof):
        H[e * B : e * B + min(n, B)] = 0.0
    for start in range(0, n, B):
        nb = min(B, n - start)
        _load_block(
            start, nb, theta0, targets, lens, tol_user, rel_tol, TH, TH0, TG, LN, SC, TOL, ST, IT, ROW
        )
        _fill_rows(nb, rank, Z, 0.0)
        _fill_rows(nb, one, MU, 0.0)
        _store_rows(
            nb,
            dim,
            no_axes,
            TH,
            TH0,
            P,
            MISS,
            IT,
            ST,
            ROW,
            w_row,
            w_col,
            w_val,
            th_out,
            pts_out,
            it_out,
            res_out,
            dist_out,
            state_out,
            D,
        )
        na = _compact(
            nb,
            ST,
            ROW,
            TH0,
            dof,
            TG,
            m,
            LN,
            nseg,
            SC,
            one,
            TOL,
            one,
            IT,
            one,
            MU,
            one,
            Z,
            rank,
            D,
            nil,
            D,
            nil,
            D,
            nil,
            D,
            nil,
        )
        while na > 0:
            # ---- the main evaluation and the reference's decisions
            _theta_of(na, dof, TH0, Z, l_row, l_col, l_val, TH)
            _forward(
                na,
                TH,
                LN,
                S,
                C,
                R,
                P,
                W,
                F,
                with_axes,
                nseg,
                axis_code,
                axes,
                seg_start,
                has_offset,
                offsets,
                directions,
                tree,
                slide,
                root,
            )
            _constraint(na, P, TG, point_idx, rows, CC, MISS)
            _point_jacobians(na, P, W, lever, slide, moves, point_idx, J3)
            _whiten(na, m, dof, rank, rows, point_idx, moves, J3, l_row, l_col, l_val, l_diag, G)
            if sparse:
                _gram_plan(na, m, rank, G, GR, plan)
            else:
                _gram(na, m, rank, G, GR)
            _fill_rows(na, one, OK, 1.0)
            _cholesky(na, m, GR, GL, OK, ZERO, ACC)
            _rcond_bound(na, m, GR, GL, OK, RB)
            _matvec(na, m, rank, G, Z, LAM)
            _chol_solve(na, m, GL, LAM, ACC)
            active = _exact_decide(
                na, m, rank, kkt_tol, max_iter, G, Z, LAM, V, STAT, ZN, MISS, TOL, SC, RB, IT, ST, D
            )
            _store_rows(
                na,
                dim,
                with_axes,
                TH,
                TH0,
                P,
                MISS,
                IT,
                ST,
                ROW,
                w_row,
                w_col,
                w_val,
                th_out,
                pts_out,
                it_out,
                res_out,
                dist_out,
                state_out,
                D,
            )
            if active == 0:
                break

            # ---- Newton step on the KKT system with the exact Hessian of the Lagrangian
            _hessian(
                na,
                dof,
                dim,
                point_idx,
                rows,
                moves,
                W,
                J3,
                LAM,
                L3,
                AX,
                hp_ptr,
                hp_k,
                hp_l,
                hp_how,
                hp_mirror,
                H,
            )
            if sparse:  # (a plan only where there is a null space)
                _packed_hessian(
                    na,
                    dof,
                    rank,
                    H,
                    tz,
                    tp_t,
                    tp_h,
                    tp_e,
                    hp_c,
                    hp_t,
                    hp_e,
                    l_row,
                    l_val,
                    l_diag,
                    plan,
                    T,
                    HK,
                )
            else:
                _lagrangian_hessian(
                    na, dof, rank, H, tz, tp_t, tp_h, tp_e, hp_o, hp_t, hp_e, l_row, l_val, l_diag, T, HZ
                )
            certain = False  # some rows have the certificate
            uncertain = na
            if nn > 0 and sparse:
                uncertain = _augmented_step(
                    na, m, rank, plan, HK, G, GR, GL, CC, Z, KX, LX, LS, XQ, YP, RHO, SHF, SG, SGL, OKA,
                    ZERO, ACC, DZ, LAMN, ST,
                )  # fmt: skip
                if uncertain > 0:  # kept, with the states, for the slots it stands for (below)
                    _unpack_hessian(na, rank, plan, HK, HZ)  # the dense HZ the null-space step takes
                    _copy_rows(na, rank, DZ, DZR)
                    _copy_rows(na, m, LAMN, LAMR)
                    _copy_rows(na, 1, ST, RHO)
            elif nn > 0 and certify:
                uncertain = _convexity_certificate(na, rank, HZ, GC, D, ST)
                certain = uncertain < na
            if certain:
                # the certified slots first (few, typically), and the range-space step over them only
                nc = _certain_first(
                    na, GC, ST, ROW, TH0, dof, TG, m, LN, nseg, SC, one, TOL, one, IT, one, MU, one,
                    Z, rank, CC, m, MISS, one, G, m * rank, GL, m * m, HZ, rank * rank, TH, dof, P, 3 * npx,
                )  # fmt: skip
                _range_space_step(
                    nc, m, rank, HZ, HL, G, XG, SG, SGL, Z, YV, CC, LAMR, V, DZR, OKL, ZERO, ACC, GC, ST
                )
            if uncertain > 0:
                _null_space_step(
                    na,
                    m,
                    rank,
                    nn,
                    G,
                    A,
                    HV,
                    HB,
                    Q2,
                    HZ,
                    RR,
                    RL,
                    SH,
                    SL,
                    OKH,
                    OKL,
                    ZERO,
                    ACC,
                    CC,
                    GL,
                    U,
                    DZ,
                    Z,
                    V,
                    YR,
                    LAMN,
                    ST,
                )
            if certain:
                _take_range_step(na, m, rank, GC, DZR, LAMR, DZ, LAMN)
            elif nn > 0 and sparse and uncertain > 0:
                _keep_proved_steps(na, m, rank, OKA, DZR, LAMR, RHO, DZ, LAMN, ST)
            count = _merit_slope(na, m, rank, Z, DZ, MU, MUR, LAMN, MISS, SLOPE, D, GN, ST)
            if count > 0:
                _gauss_newton(
                    na, m, rank, G, Z, CC, GL, U, DZG, PHI0, SLACK, MU, MUR, MISS, SLOPE, GN, ST, DZ, ACC
                )
            _line_search_start(na, rank, Z, MU, MUR, MISS, PHI0, SLACK, ALPHA, PEND, ST)
            for trial in range(_MAX_BACKTRACK):
                if _trial_point(na, rank, Z, ALPHA, DZ, ZT, PEND, ST) == 0:
                    break
                _theta_of(na, dof, TH0, ZT, l_row, l_col, l_val, TH)
                _forward(
                    na,
                    TH,
                    LN,
                    S,
                    C,
                    R,
                    P,
                    W,
                    F,
                    no_axes,
                    nseg,
                    axis_code,
                    axes,
                    seg_start,
                    has_offset,
                    offsets,
                    directions,
                    tree,
                    slide,
                    root,
                )
                _constraint(na, P, TG, point_idx, rows, CT, MT)
                _merit_test(na, rank, ZT, MT, MU, PHI0, SLOPE, SLACK, SC, ALPHA, PEND, OKT, ST)
                failed = _accept(na, rank, OKT, PEND, ST, ZT, ZNEW)
                if trial == 0 and failed > 0:
                    _correction_point(na, m, rank, GL, CT, U, G, V2, Z, DZ, ZT, ACC)
                    _theta_of(na, dof, TH0, ZT, l_row, l_col, l_val, TH)
                    _forward(
                        na,
                        TH,
                        LN,
                        S,
                        C,
                        R,
                        P,
                        W,
                        F,
                        no_axes,
                        nseg,
                        axis_code,
                        axes,
                        seg_start,
                        has_offset,
                        offsets,
                        directions,
                        tree,
                        slide,
                        root,
                    )
                    _constraint(na, P, TG, point_idx, rows, CT, MT)
                    _merit_test(na, rank, ZT, MT, MU, PHI0, SLOPE, SLACK, SC, ALPHA, PEND, OKT, ST)
                    _accept(na, rank, OKT, PEND, ST, ZT, ZNEW)
                _halve(na, PEND, ALPHA)
            _line_search_end(na, rank, PEND, Z, ALPHA, DZ, ZNEW, ST, IT)
            _store_rows(
                na,
                dim,
                no_axes,
                TH,
                TH0,
                P,
                MISS,
                IT,
                ST,
                ROW,
                w_row,
                w_col,
                w_val,
                th_out,
                pts_out,
                it_out,
                res_out,
                dist_out,
                state_out,
                D,
            )
            na = _compact(
                na,
                ST,
                ROW,
                TH0,
                dof,
                TG,
                m,
                LN,
                nseg,
                SC,
                one,
                TOL,
                one,
                IT,
                one,
                MU,
                one,
                Z,
                rank,
                D,
                nil,
                D,
                nil,
                D,
                nil,
                D,
                nil,
            )
