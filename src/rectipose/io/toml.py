"""Linkages out as TOML model files (the layout :meth:`~rectipose.Linkage.from_toml` reads).

A minimal writer for the plain data of :meth:`~rectipose.Linkage.to_dict`
(strings, numbers, booleans, lists of them, the ``[[segment]]`` tables); the
standard library reads TOML but does not write it.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from typing import Any

from .._output import check_output, write_text

__all__ = ["dumps_model", "write_toml"]


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if hasattr(v, "tolist"):
        return _value(v.tolist())
    raise ValueError(f"Expected plain data (str, number, bool, list) in a model, got {type(v).__name__}")


def dumps_model(data: Mapping[str, Any]) -> str:
    """A TOML document for a model dictionary (:meth:`~rectipose.Linkage.to_dict`'s layout)."""
    lines = [f"{key} = {_value(v)}" for key, v in data.items() if key != "segment"]
    for seg in data.get("segment", []):
        lines += ["", "[[segment]]"]
        lines += [f"{key} = {_value(v)}" for key, v in seg.items()]
    return "\n".join(lines) + "\n"


def write_toml(path: str | os.PathLike, linkage) -> None:
    """Write a linkage as a TOML model file (atomically)."""
    check_output(path, "model output", (".toml",))
    write_text(path, dumps_model(linkage.to_dict()), "model output")
