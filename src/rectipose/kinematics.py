"""Forward kinematics, geometric Jacobians and their second derivatives for a Linkage.

These are the inner numerics: inputs are already validated, flattened to one
batch axis and held in 3-D (a 2-D linkage lives in the ``xy`` plane).

A linkage is a tree (segments in topological order, ``linkage.parents``): one
pass from the root outwards gives every point and every coordinate's world
axis; a serial chain is the tree whose parent of segment ``i`` is point ``i``,
and goes through the same code with the same floating-point operations as a
chain-only implementation.

For an angle ``k`` whose joint origin is ``o_k`` with world axis ``w_k``, the
derivative of a point ``P`` is ``w_k x (P - o_k)``; for a slide ``k`` along the
world direction ``a_k`` it is ``a_k``; both are zero for a point that is not
distal to the joint (``linkage.moves[j, k]`` is False). Second derivatives,
for coordinates ``k <= l`` both on the path from ``P`` to the root (so ``k`` is
proximal to, or in the same joint as, ``l``):

- ``k`` an angle: ``d/dq_k (dP/dq_l) = w_k x dP/dq_l`` (the rotation turns the
  axis, the lever and a slide direction of ``l`` alike);
- ``k`` a slide: zero (a translation changes no axis and no lever; the slides
  of a joint come before its rotations).

So for a multiplier ``lam`` the contraction
``sum_i lam_i d2 P_i / dq_k dq_l = (lam x w_k) . J_l`` for an angle ``k``, and 0
for a slide ``k``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # no runtime import: linkage -> kinematics -> linkage would be a circle
    from .linkage import Linkage


class JointAxes(np.ndarray):
    """World axes of a linkage's coordinates, shape (N, dof, 3), as returned by :func:`chain`.

    A plain ndarray view that also carries ``origins`` (N, dof, 3), the world
    position of each coordinate's joint origin, when the linkage has slides
    (the origin then is not a named point). Arrays derived from it (slices,
    arithmetic) do not carry ``origins``.
    """

    origins: np.ndarray | None = None

    def __array_finalize__(self, obj: object) -> None:
        self.origins = None


#: Per unit axis (by its bytes): the identity, its cross-product matrix and its outer product.
_ROTATION_TERMS: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _rotation_terms(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    key = axis.tobytes()
    terms = _ROTATION_TERMS.get(key)
    if terms is None:
        x, y, z = axis
        cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        terms = (np.eye(3), cross, np.outer(axis, axis))
        if len(_ROTATION_TERMS) < 4096:  # (axes come from models: few distinct ones)
            _ROTATION_TERMS[key] = terms
    return terms


def _rotations(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    # Rodrigues' formula; the constant terms are computed once per axis (the same numbers)
    eye, cross, outer = _rotation_terms(axis)
    c = np.cos(angle)[:, None, None]
    s = np.sin(angle)[:, None, None]
    return c * eye + s * cross + (1.0 - c) * outer


def chain(linkage: Linkage, theta: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point positions and world joint axes of the tree, one pass from the root outwards.

    Parameters
    ----------
    linkage : Linkage
    theta : ndarray, shape (N, dof)
        Coordinates: angles in radians, slides in the length unit.
    lengths : ndarray, shape (N, n_segments)

    Returns
    -------
    points : ndarray, shape (N, n_points, 3)
    axes : ndarray (:class:`JointAxes`), shape (N, dof, 3)
        World direction of each coordinate's rotation axis or slide; when the
        linkage has slides, ``axes.origins`` (N, dof, 3) holds each
        coordinate's joint origin.
    """
    n = theta.shape[0]
    points = np.zeros((n, linkage.n_points, 3))
    axes = np.empty((n, linkage.dof, 3))
    origins = np.empty((n, linkage.dof, 3)) if linkage.has_slides else None
    if linkage.placed_root:
        points[:, 0] = linkage.root_position
    root = np.broadcast_to(linkage.root_rotation, (n, 3, 3))
    frames = [root] + [None] * linkage.n_segments  # frame of each point's segment
    k = 0
    for i, seg in enumerate(linkage.segments):
        p = linkage.parents[i]
        rot = frames[p]
        origin = points[:, p]
        if linkage.has_offset[i]:
            rot = rot @ seg.offset
        for axis in seg._slides:
            axes[:, k] = rot @ axis
            origin = origin + theta[:, k, None] * axes[:, k]
            k += 1
        start = k - len(seg._slides)
        for axis in seg._axes:
            axes[:, k] = rot @ axis
            rot = rot @ _rotations(axis, theta[:, k])
            k += 1
        if origins is not None:
            origins[:, start:k] = origin[:, None, :]
        points[:, i + 1] = origin + lengths[:, i, None] * (rot @ seg.direction)
        frames[i + 1] = rot
    out = axes.view(JointAxes)
    out.origins = origins
    return points, out


def joint_origins(linkage: Linkage, points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """World joint origin of each coordinate, shape (N, dof, 3).

    ``axes.origins`` when :func:`chain` gave it (a linkage with slides),
    otherwise each coordinate's proximal point.
    """
    origins = getattr(axes, "origins", None)
    if origins is not None:
        return origins
    if linkage.has_slides:
        raise ValueError(
            "Expected the axes returned by chain() (they carry the joint origins of a linkage with "
            "slides), got an array without them"
        )
    return points[:, linkage.dof_parent, :]


def point_jacobian(linkage: Linkage, points: np.ndarray, axes: np.ndarray, j: int) -> np.ndarray:
    """Geometric Jacobian of point ``j``.

    Parameters
    ----------
    linkage : Linkage
    points : ndarray, shape (N, n_points, 3)
    axes : ndarray, shape (N, dof, 3)
        As returned by :func:`chain`.
    j : int
        Point index.

    Returns
    -------
    J : ndarray, shape (N, 3, dof)
        Zero columns for the coordinates not on the path from point ``j`` to the root.
    """
    lever = points[:, j, None, :] - joint_origins(linkage, points, axes)
    cols = np.cross(np.asarray(axes), lever)
    if linkage.has_slides:
        cols[:, linkage.is_slide] = np.asarray(axes)[:, linkage.is_slide]
    cols[:, ~linkage.moves[j]] = 0.0
    return np.swapaxes(cols, 1, 2)


def point_hessian_dot(
    linkage: Linkage, axes: np.ndarray, jac: np.ndarray, j: int, lam: np.ndarray
) -> np.ndarray:
    """Second derivatives of point ``j`` contracted with a multiplier.

    Parameters
    ----------
    linkage : Linkage
    axes : ndarray, shape (N, dof, 3)
        World joint axes from :func:`chain`.
    jac : ndarray, shape (N, 3, dof)
        Jacobian of point ``j`` from :func:`point_jacobian`.
    j : int
        Point index.
    lam : ndarray, shape (N, 3)
        Multiplier.

    Returns
    -------
    H : ndarray, shape (N, dof, dof)
        ``H[:, k, l] = sum_i lam[:, i] * d2 P_i / dq_k dq_l``.
    """
    a = np.cross(lam[:, None, :], np.asarray(axes))
    a[:, ~linkage.moves[j]] = 0.0
    if linkage.has_slides:
        a[:, linkage.is_slide] = 0.0  # a translation turns nothing
    m = a @ jac  # m[k, l] = (lam x w_k) . J_l
    # (np.triu's numbers, its masks made once per size)
    on, above = _triangles(m.shape[-1])
    upper = np.where(on, m, np.zeros(1, m.dtype))
    return upper + np.swapaxes(np.where(above, m, np.zeros(1, m.dtype)), 1, 2)


_TRIANGLES: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _triangles(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the upper triangle with and without the diagonal, shape (size, size)."""
    masks = _TRIANGLES.get(size)
    if masks is None:
        rows, cols = np.indices((size, size))
        masks = _TRIANGLES[size] = (cols >= rows, cols > rows)
    return masks


def point_jacobians_of(linkage: Linkage, lengths: np.ndarray):
    """A callable giving the Jacobians of every point, for fixed per-posture lengths.

    Parameters
    ----------
    linkage : Linkage
    lengths : ndarray, shape (N, n_segments) or (n_segments,)

    Returns
    -------
    point_jacobians : callable
        ``point_jacobians(theta (N, dof)) -> (N, n_points, dim, dof)``.
    """

    def point_jacobians(theta: np.ndarray) -> np.ndarray:
        lens = np.broadcast_to(lengths, (theta.shape[0], linkage.n_segments))
        pts, axes = chain(linkage, theta, lens)
        return np.stack(
            [point_jacobian(linkage, pts, axes, j)[:, : linkage.dim] for j in range(linkage.n_points)],
            axis=1,
        )

    return point_jacobians
