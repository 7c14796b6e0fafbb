"""MJCF (MuJoCo) models: a :class:`~rectipose.Linkage` from MuJoCo's own compiler.

The file is compiled by MuJoCo (``pip install "rectipose[mujoco]"``), so its
defaults, classes, ``childclass``, includes, frames and angle units are
MuJoCo's business; the linkage is read from the compiled ``MjModel``
(``body_parentid``, ``body_pos``, ``body_quat``, ``jnt_type``, ``jnt_axis``,
``jnt_pos``, ``jnt_range``, ``jnt_limited``, ``qpos0``).

Conventions:

- one point per body, named by it (an unnamed body ``body<id>``), at the
  body frame's origin (MuJoCo's ``data.xpos``); the root is ``world``;
- coordinates in MuJoCo's ``qpos`` order, named by the joints (an unnamed
  joint ``joint<id>``): a ``hinge`` is an angle (radians), a ``slide`` a
  slide (metres), each with its ``range`` when limited; the coordinate is
  ``qpos`` itself (a joint's ``ref`` is folded into the frame);
- a ``ball`` joint becomes three angles ``<joint>_rx, _ry, _rz``, intrinsic
  rotations about the body's x, y, z axes (scipy's ``"XYZ"`` Euler angles of
  the joint's quaternion); its cone limit has no counterpart and is dropped
  with a warning;
- a ``free`` joint becomes three slides ``<joint>_tx, _ty, _tz`` along the
  world axes and three angles ``<joint>_rx, _ry, _rz`` as for a ball;
- bodies without joints are fixed frames; a joint anchored away from its
  body's origin (``pos``) turns the body about the anchor, as in MuJoCo;
- mesh files that cannot be found are replaced by a small placeholder (the
  kinematics never use them); sites, tendons and equality constraints are not read.

:func:`~rectipose.io.theta_from_qpos` and :func:`~rectipose.io.qpos_from_theta` convert postures.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ._tree import TreeBuilder

__all__ = ["linkage_from_mjcf", "compile_mjcf", "theta_from_qpos", "qpos_from_theta"]

_FREE, _BALL, _SLIDE, _HINGE = 0, 1, 2, 3
_EULER = "XYZ"
_UNIT = np.eye(3)


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - the extra is installed in the tests
        raise ImportError(
            "Reading MJCF models needs mujoco, which is not installed: pip install 'rectipose[mujoco]'",
            name="mujoco",
        ) from exc
    return mujoco


def compile_mjcf(source: str | os.PathLike | Any):
    """Compile an MJCF file (or take a compiled ``mujoco.MjModel``) with MuJoCo.

    A mesh file that cannot be opened is replaced by a tiny placeholder mesh
    (kinematics never use meshes).

    Raises
    ------
    ValueError
        Naming the file and MuJoCo's message (which names the element and line).
    """
    mujoco = _mujoco()
    if isinstance(source, mujoco.MjModel):
        return source
    if not isinstance(source, (str, os.PathLike)):
        raise ValueError(f"Expected an MJCF path or a mujoco.MjModel, got {type(source).__name__}")
    path = Path(source)
    if not path.is_file():
        raise ValueError(f"Expected an existing MJCF file, got {str(path)!r}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        message = str(exc)
        if "opening file" not in message and "resource" not in message.lower():
            raise ValueError(f"Invalid MJCF file {str(path)!r}: {_one_line(message)}") from None
    try:  # a missing asset: compile again with placeholder meshes
        spec = mujoco.MjSpec.from_file(str(path))
        for mesh in spec.meshes:
            mesh.file = ""
            mesh.uservert = [0, 0, 0, 1e-2, 0, 0, 0, 1e-2, 0, 0, 0, 1e-2]
        return spec.compile()
    except ValueError as exc:
        raise ValueError(f"Invalid MJCF file {str(path)!r}: {_one_line(str(exc))}") from None


def _one_line(message: str) -> str:
    return "; ".join(part.strip() for part in message.strip().splitlines() if part.strip())


def _name(model: Any, kind: str, index: int) -> str:
    mujoco = _mujoco()
    obj = mujoco.mjtObj.mjOBJ_BODY if kind == "body" else mujoco.mjtObj.mjOBJ_JOINT
    return mujoco.mj_id2name(model, obj, index) or f"{kind}{index}"


def _rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    w, x, y, z = quat_wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def _ref_rotation(axis: np.ndarray, ref: float) -> np.ndarray:
    from ..linkage import rotation_about

    return rotation_about(axis, -ref) if ref else _UNIT


def _runs(model: Any, joints: list[int]) -> list[dict[str, Any]]:
    """Split a body's joints into runs that one segment serves: slides, then hinges about one anchor."""
    runs: list[dict[str, Any]] = []
    for j in joints:
        kind = int(model.jnt_type[j])
        pos = np.array(model.jnt_pos[j], dtype=float)
        cur = runs[-1] if runs else None
        if kind == _SLIDE:
            if cur is None or cur["hinges"]:
                cur = dict(slides=[], hinges=[], anchor=np.zeros(3), ref=(None, 0.0))
                runs.append(cur)
            cur["slides"].append(j)
            continue
        first_ref = kind == _HINGE and model.qpos0[model.jnt_qposadr[j]] != 0
        if (
            cur is None
            or (cur["hinges"] and not np.array_equal(cur["anchor"], pos))
            or (first_ref and (cur["hinges"] or cur["slides"]))
        ):
            cur = dict(slides=[], hinges=[], anchor=pos, ref=(None, 0.0))
            runs.append(cur)
        if not cur["hinges"]:
            cur["anchor"] = pos
            if first_ref:
                cur["ref"] = (
                    np.array(model.jnt_axis[j], dtype=float),
                    float(model.qpos0[model.jnt_qposadr[j]]),
                )
        cur["hinges"].append(j)
    return runs


def linkage_from_mjcf(source: str | os.PathLike | Any, *, name: str | None = None):
    """A linkage from an MJCF file or a compiled ``mujoco.MjModel``.

    Parameters
    ----------
    source : str, path or mujoco.MjModel
        The model (compiled with MuJoCo).
    name : str, optional
        The linkage's name (default: the model's ``<mujoco model=...>``, else the file's stem).

    Returns
    -------
    linkage : Linkage
        Points ``world`` and one per body, coordinates in ``qpos`` order, metres
        (see the module's conventions).

    Raises
    ------
    ValueError
        A file MuJoCo cannot compile (naming the file, element and line), or a
        model without any joint.
    """
    model = compile_mjcf(source)
    where = repr(str(source)) if isinstance(source, (str, os.PathLike)) else "the MjModel"
    if name is None:
        name = (model.names[: model.names.find(b"\0")].decode() if model.names else "") or (
            Path(source).stem if isinstance(source, (str, os.PathLike)) else "mjcf"
        )
    adr = [int(a) for a in model.jnt_qposadr]
    if adr != sorted(adr):  # pragma: no cover - MuJoCo allocates qpos in joint order
        raise ValueError(f"Expected joints in qpos order in MJCF model {where}")
    builder = TreeBuilder(_name(model, "body", 0))
    points = [builder.root]
    for b in range(1, model.nbody):
        body = _name(model, "body", b)
        parent = points[int(model.body_parentid[b])]
        points.append(body)
        first, count = int(model.body_jntadr[b]), int(model.body_jntnum[b])
        joints = list(range(first, first + count)) if count > 0 else []
        pos = np.array(model.body_pos[b], dtype=float)
        quat = _rotation(model.body_quat[b])
        if not joints:
            builder.fixed(parent, body, pos, quat)
            continue
        kinds = [int(model.jnt_type[j]) for j in joints]
        if _FREE in kinds:
            if len(joints) != 1:  # pragma: no cover - MuJoCo refuses it
                raise ValueError(f"Expected a free joint alone in body {body!r} of MJCF model {where}")
            jname = _name(model, "joint", joints[0])
            builder.joint(
                builder.root,
                body,
                slides=list(_UNIT),
                slide_names=[f"{jname}_t{a}" for a in "xyz"],
                axes=list(_UNIT),
                angles=[f"{jname}_r{a}" for a in "xyz"],
            )
            continue
        _body_segments(model, builder, parent, body, pos, quat, joints, where)
    return builder.build(name=name, unit="m")


def _body_segments(model, builder, parent, body, pos, quat, joints, where) -> None:
    runs = _runs(model, joints)
    frame = quat  # rotation still to apply (the body's quat, before the first run)
    vector = pos  # translation from the current point, in its frame (before ``frame``)
    current = parent
    for r, run in enumerate(runs):
        ref_axis, ref = run["ref"]
        rref = _ref_rotation(ref_axis, ref) if ref_axis is not None else _UNIT
        offset = frame @ rref
        slides, slide_names, slide_limits = [], [], []
        shift = np.zeros(3)
        for j in run["slides"]:
            axis = np.array(model.jnt_axis[j], dtype=float)
            slides.append(rref.T @ axis)
            slide_names.append(_name(model, "joint", j))
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-np.inf, np.inf)
            slide_limits.append((float(lo), float(hi)))
            shift -= axis * float(model.qpos0[model.jnt_qposadr[j]])
        axes, angles, limits = [], [], []
        for j in run["hinges"]:
            jname = _name(model, "joint", j)
            if int(model.jnt_type[j]) == _BALL:
                axes.extend(_UNIT)
                angles.extend(f"{jname}_r{a}" for a in "xyz")
                limits.extend([(-np.inf, np.inf)] * 3)
                if model.jnt_limited[j]:
                    warnings.warn(
                        f"Ball joint {jname!r} of MJCF model {where} has a cone limit "
                        f"({np.rad2deg(model.jnt_range[j][1]):g} deg), which its Euler angles "
                        f"{jname}_rx/_ry/_rz cannot express: the limit is dropped",
                        UserWarning,
                        stacklevel=4,
                    )
                continue
            axes.append(np.array(model.jnt_axis[j], dtype=float))
            angles.append(jname)
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-np.inf, np.inf)
            limits.append((float(lo), float(hi)))
        anchor = run["anchor"]
        # translation to the joint origin: in the current point's frame, then ``frame``
        translation = vector + frame @ (anchor + shift)
        last = r == len(runs) - 1
        point = body if last else f"{body}.frame{r + 1}"
        if np.any(translation):  # to the joint origin (the anchor): <body>.joint, <body>.joint1, ...
            aux = f"{body}.joint{r or ''}"
            builder.fixed(current, aux, translation, offset)
            current, offset = aux, _UNIT
        builder.joint(
            current,
            point,
            offset=None if np.array_equal(offset, _UNIT) else offset,
            slides=slides,
            slide_names=slide_names,
            slide_limits=np.array(slide_limits).reshape(-1, 2) if slides else None,
            axes=axes,
            angles=angles,
            limits=np.array(limits).reshape(-1, 2) if axes else None,
            back=-anchor if axes else np.zeros(3),
        )
        current = point
        frame, vector = _UNIT, np.zeros(3)


def _layout(model: Any) -> list[tuple[int, int, int]]:
    """Per joint: (type, qpos address, first coordinate index)."""
    out, k = [], 0
    for kind, adr in zip(np.asarray(model.jnt_type).tolist(), np.asarray(model.jnt_qposadr).tolist()):
        out.append((kind, adr, k))
        k += {_FREE: 6, _BALL: 3}.get(kind, 1)
    return out


def theta_from_qpos(model: Any, qpos: Any) -> np.ndarray:
    """Coordinates of :func:`~rectipose.io.linkage_from_mjcf`'s linkage from MuJoCo ``qpos``.

    Parameters
    ----------
    model : mujoco.MjModel or path
        The model (as given to :func:`~rectipose.io.linkage_from_mjcf`).
    qpos : array_like, shape (..., nq)

    Returns
    -------
    theta : ndarray, shape (..., dof)
        Hinges and slides as in ``qpos``; ball and free quaternions as ``"XYZ"`` Euler angles, radians.
    """
    from scipy.spatial.transform import Rotation

    model = compile_mjcf(model)
    qpos = np.asarray(qpos, dtype=float)
    layout = _layout(model)
    dof = layout[-1][2] + {_FREE: 6, _BALL: 3}.get(layout[-1][0], 1) if layout else 0
    flat = qpos.reshape(-1, model.nq)
    theta = np.empty((flat.shape[0], dof))
    for kind, a, k in layout:
        if kind in (_HINGE, _SLIDE):
            theta[:, k] = flat[:, a]
            continue
        if kind == _FREE:
            theta[:, k : k + 3] = flat[:, a : a + 3]
            k, a = k + 3, a + 3
        quat = flat[:, a : a + 4]
        theta[:, k : k + 3] = Rotation.from_quat(quat[:, [1, 2, 3, 0]]).as_euler(_EULER)
    return theta.reshape(qpos.shape[:-1] + (dof,))


def qpos_from_theta(model: Any, theta: Any) -> np.ndarray:
    """MuJoCo ``qpos`` from coordinates of :func:`~rectipose.io.linkage_from_mjcf`'s linkage (the inverse).

    Parameters
    ----------
    model : mujoco.MjModel or path
    theta : array_like, shape (..., dof)

    Returns
    -------
    qpos : ndarray, shape (..., nq)
    """
    from scipy.spatial.transform import Rotation

    model = compile_mjcf(model)
    theta = np.asarray(theta, dtype=float)
    flat = theta.reshape(-1, theta.shape[-1])
    qpos = np.tile(np.array(model.qpos0, dtype=float), (flat.shape[0], 1))
    for kind, a, k in _layout(model):
        if kind in (_HINGE, _SLIDE):
            qpos[:, a] = flat[:, k]
            continue
        if kind == _FREE:
            qpos[:, a : a + 3] = flat[:, k : k + 3]
            k, a = k + 3, a + 3
        xyzw = Rotation.from_euler(_EULER, flat[:, k : k + 3]).as_quat()
        qpos[:, a : a + 4] = xyzw[:, [3, 0, 1, 2]]
    return qpos.reshape(theta.shape[:-1] + (model.nq,))
