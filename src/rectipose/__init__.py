"""rectipose: rectify postures predicted as joint angles so that they meet their task constraints.

Implements Faraway, Zhang & Chaffin (1999), "Rectifying postures reconstructed
from joint angles to meet constraints", J Biomech 32, and the exact
constrained optimum. Angles are in radians; lengths and coordinates in the
linkage's own unit (the built-in human models use millimetres).
"""

from __future__ import annotations

from numpy import deg2rad, rad2deg

from . import covariance, models
from .exceptions import RectificationError
from .linkage import Linkage, Segment
from .rectify import (
    MotionRectification,
    Rectification,
    precompile,
    rectify,
    rectify_function,
    rectify_motion,
    release_memory,
    second_difference,
)
from .sampling import sample

__version__ = "0.1.0"

__all__ = [
    "Linkage",
    "Segment",
    "Rectification",
    "MotionRectification",
    "RectificationError",
    "covariance",
    "deg2rad",
    "models",
    "precompile",
    "release_memory",
    "rad2deg",
    "rectify",
    "rectify_function",
    "rectify_motion",
    "second_difference",
    "sample",
    "rectify_frame",
    "forward_frame",
    "fit_frame",
]


#: Submodules reachable as ``rectipose.<name>`` after a plain ``import rectipose``, imported on
#: first access (pandas, matplotlib and the experiment's reference data are not needed to rectify).
_LAZY_SUBMODULES = ("demos", "experiment", "fitting", "io", "plot", "predict", "simulate", "study", "tables")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_LAZY_SUBMODULES))


def __getattr__(name: str):
    # heavy or optional submodules load on first use, not at ``import rectipose``
    if name in _LAZY_SUBMODULES:
        import importlib

        return importlib.import_module(f".{name}", __name__)
    if name in ("rectify_frame", "forward_frame", "fit_frame"):
        from . import tables

        return getattr(tables, name)
    raise AttributeError(f"module 'rectipose' has no attribute {name!r}")
