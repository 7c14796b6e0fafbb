"""Model files other tools use, in and out: URDF, MJCF, BVH, TOML; OpenSim ``.mot`` and ``.trc``.

Readers (each also a :class:`~rectipose.Linkage` classmethod):

- :func:`~rectipose.io.linkage_from_urdf` (``rectipose.io.urdf``, the standard library's XML parser);
- :func:`~rectipose.io.linkage_from_mjcf` (``rectipose.io.mjcf``, MuJoCo's compiler:
  ``pip install "rectipose[mujoco]"``), also from a compiled ``mujoco.MjModel``;
- :func:`~rectipose.io.read_bvh` (``rectipose.io.bvh``): skeleton, frames and frame time;
- :func:`~rectipose.io.read_mot`, :func:`~rectipose.io.read_trc` (``rectipose.io.opensim``): an
  OpenSim motion (coordinates, degrees and metres in the file) and marker file back;
- :func:`~rectipose.io.load_file`: by suffix (``.toml``, ``.urdf``, ``.xml``/``.mjcf``, ``.bvh``).

Writers (atomic): :func:`~rectipose.io.write_bvh`, :func:`~rectipose.io.write_mot`,
:func:`~rectipose.io.write_trc`, :func:`~rectipose.io.write_toml`.

Points are the file's links/bodies/joints, named by them, at their frame
origins in the file's world frame and unit; coordinates follow the file's
joint order and names (see each module). Where a joint's origin is away from
its parent frame's origin the linkage has an auxiliary point
``<frame>.joint`` there (a segment's joint sits at its proximal point).
"""

from __future__ import annotations

import os
from pathlib import Path

from .bvh import linkage_from_bvh, read_bvh, write_bvh
from .mjcf import linkage_from_mjcf, qpos_from_theta, theta_from_qpos
from .opensim import MotFile, TrcFile, marker_names, opensim_unit, read_mot, read_trc, write_mot, write_trc
from .toml import dumps_model, write_toml
from .urdf import linkage_from_urdf

__all__ = [
    "load_file",
    "SUFFIXES",
    "linkage_from_urdf",
    "linkage_from_mjcf",
    "linkage_from_bvh",
    "read_bvh",
    "write_bvh",
    "write_mot",
    "write_trc",
    "read_mot",
    "read_trc",
    "MotFile",
    "TrcFile",
    "opensim_unit",
    "write_toml",
    "dumps_model",
    "marker_names",
    "theta_from_qpos",
    "qpos_from_theta",
]

#: Model-file suffixes and their formats.
SUFFIXES = {".toml": "toml", ".urdf": "urdf", ".xml": "mjcf", ".mjcf": "mjcf", ".bvh": "bvh"}


def load_file(path: str | os.PathLike):
    """A linkage from a model file, by its suffix (see :data:`~rectipose.io.SUFFIXES`).

    Raises
    ------
    ValueError
        For another suffix (naming the valid ones) or a bad file.
    """
    from ..linkage import Linkage

    p = Path(path)
    kind = SUFFIXES.get(p.suffix.lower())
    if kind is None:
        raise ValueError(f"Expected a model file ending in {', '.join(SUFFIXES)}, got {str(path)!r}")
    if kind == "toml":
        return Linkage.from_toml(p)
    return {"urdf": linkage_from_urdf, "mjcf": linkage_from_mjcf, "bvh": linkage_from_bvh}[kind](p)
