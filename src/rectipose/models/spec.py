"""Model specifications: one string names a linkage on the command line and in tables.

A specification is one of

- a built-in name from :data:`rectipose.models.BUILTIN`, e.g. ``"seated-reach"``;
- ``"planar:L1,L2[,...]"``: a 2-D arm (:func:`rectipose.models.planar_arm`) with
  those segment lengths;
- the path of a model file: TOML (``*.toml``, format in ``examples/planar3.toml``
  and :meth:`rectipose.Linkage.from_toml`), URDF (``*.urdf``), MJCF
  (``*.xml``, ``*.mjcf``) or BVH (``*.bvh``), see :meth:`rectipose.Linkage.from_file`.

Examples
--------
>>> from rectipose.models import load_model
>>> load_model("planar:300,250").segment_names
['s1', 's2']
>>> load_model("seated-reach").point_names
['asis', 'sternum', 'shoulder', 'elbow', 'hand']
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any

from ..linkage import Linkage

__all__ = ["load_model"]

#: Suffixes of model files (:func:`rectipose.io.load_file`): TOML, URDF, MJCF, BVH.
MODEL_SUFFIXES = (".toml", ".urdf", ".xml", ".mjcf", ".bvh")

#: Prefix of the parametric planar-arm specification.
PLANAR_PREFIX = "planar:"


def _valid_forms() -> str:
    from . import BUILTIN

    names = ", ".join(repr(n) for n in BUILTIN)
    return (
        f"valid models are the built-in {names}, 'planar:L1,L2,...' (segment lengths) or a PATH.toml file "
        "(or .urdf, .xml/.mjcf, .bvh)"
    )


def _planar(spec: str) -> Linkage:
    from .planar import planar_arm

    body = spec[len(PLANAR_PREFIX) :]
    items = [item.strip() for item in body.split(",")]
    try:
        lengths = [float(item) for item in items]
    except ValueError:
        raise ValueError(
            f"Expected model 'planar:L1,L2,...' with numeric segment lengths, got {spec!r}"
        ) from None
    if not lengths or any(not (v > 0 and v < float("inf")) for v in lengths):
        raise ValueError(f"Expected model 'planar:L1,L2,...' with positive finite lengths, got {spec!r}")
    return planar_arm(lengths)


def load_model(spec: str | Path | Linkage, **kwargs: Any) -> Linkage:
    """The linkage named by a model specification.

    Parameters
    ----------
    spec : str, path or Linkage
        ``"seated-reach"`` (or any name in :data:`rectipose.models.BUILTIN`),
        ``"planar:L1,L2,..."``, or the path of a model file (TOML, URDF, MJCF, BVH). A
        :class:`~rectipose.Linkage` is returned unchanged.
    **kwargs
        Passed to the built-in constructor (e.g. ``lengths=``); not allowed for
        planar specifications or files.

    Returns
    -------
    linkage : Linkage

    Raises
    ------
    ValueError
        If the specification names no model; the message lists the valid
        built-in names and forms (and the closest built-in name).
    """
    from . import BUILTIN

    if isinstance(spec, Linkage):
        return spec
    if isinstance(spec, Path):
        spec = str(spec)
    if not isinstance(spec, str):
        raise ValueError(f"Expected a model name, 'planar:...' or a .toml path, got {type(spec).__name__}")
    text = spec.strip()
    if text in BUILTIN:
        return BUILTIN[text](**kwargs)
    if kwargs:
        raise ValueError(f"Expected no keyword arguments for model {spec!r}, got {sorted(kwargs)}")
    if text.lower().startswith(PLANAR_PREFIX):
        return _planar(text)
    path = Path(text)
    if path.suffix.lower() in MODEL_SUFFIXES or path.is_file():
        if not path.is_file():
            raise ValueError(f"Model file {text!r} not found")
        if path.suffix.lower() in MODEL_SUFFIXES:
            return Linkage.from_file(path)
        try:
            return Linkage.from_toml(path)  # another suffix: a TOML model, as before
        except ValueError as exc:
            raise ValueError(
                f"{exc} (model file {text!r} has no known suffix, so it was read as TOML; "
                f"known suffixes: {' '.join(MODEL_SUFFIXES)})"
            ) from None
    close = difflib.get_close_matches(text, list(BUILTIN) + ["planar"], n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ValueError(f"Unknown model {spec!r}: {_valid_forms()}{hint}")
