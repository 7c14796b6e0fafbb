"""Boundary validation: convert user input once, raise clear ``ValueError``s.

Every ``check_*`` function returns a float64 array (or a normalised value) and
raises ``ValueError("Expected ..., got ...")`` naming the offending argument.
Inner numerics trust what these functions return.
"""

from __future__ import annotations

import difflib
import numbers
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np


def read_text_file(path: str | os.PathLike, what: str, expected: str | None = None) -> str:
    """The text of a file (UTF-8, undecodable bytes replaced), or a ``ValueError`` naming it.

    ``what`` names the file in messages (``"BVH file"``); ``expected`` the missing-file
    message's description of it, if other (e.g. with its suffixes).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"Expected an existing {expected or what}, got {str(path)!r}")
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"Cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None


def closest_names(name: str, valid: Iterable[str]) -> str:
    """Return a hint naming the closest valid name(s), for error messages."""
    valid = list(valid)
    close = difflib.get_close_matches(name, valid, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"valid names are {valid}{hint}"


def check_name(name: str, valid: Iterable[str], what: str) -> str:
    """Check that ``name`` is one of ``valid``; raise a ``ValueError`` listing them."""
    valid = list(valid)
    if name not in valid:
        raise ValueError(f"Unknown {what} {name!r}: {closest_names(str(name), valid)}")
    return name


#: What a rejected dtype kind holds, for messages.
_KINDS = {
    "b": "booleans",
    "c": "complex numbers",
    "m": "time deltas (timedelta64)",
    "M": "dates/times (datetime64)",
    "U": "strings",
    "S": "bytes",
    "V": "structured records",
}


def _is_missing(item: Any) -> bool:
    """``None`` or ``pandas.NA``/``NaT`` (recognised without importing pandas)."""
    return item is None or type(item).__name__ in ("NAType", "NaTType")


def _object_reals(arr: np.ndarray, name: str) -> np.ndarray:
    """An object array of real numbers (``None``/``pandas.NA``: NaN) as float64."""
    out = np.empty(arr.shape, dtype=np.float64)
    flat = out.reshape(-1)
    for i, item in enumerate(arr.flat):
        if _is_missing(item):
            flat[i] = np.nan
        elif isinstance(item, numbers.Real) and not isinstance(item, (bool, np.bool_)):
            flat[i] = float(item)
        else:
            raise ValueError(f"Expected {name} to hold numbers (real), got {type(item).__name__} {item!r}")
    return out


def as_real_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a float64 array, refusing what would be silently coerced.

    Integers and floats of any precision are converted; ``None`` and
    ``pandas.NA`` in object arrays become NaN (a missing value). Booleans,
    complex numbers, dates/times and time deltas, strings, objects that are
    not real numbers and masked arrays (whose mask would be ignored) raise a
    ``ValueError`` naming ``name``.
    """
    if isinstance(value, np.ma.MaskedArray):
        raise ValueError(
            f"Expected {name} as a plain array, got a masked array (its mask would be ignored): "
            "pass value.filled(np.nan) to mark the masked entries as missing"
        )
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, RecursionError) as exc:
        raise ValueError(f"Expected {name} to be a numeric array-like, got {_short(value)}") from exc
    kind = arr.dtype.kind
    if kind in "fiu":
        return arr.astype(np.float64, copy=False)
    if kind == "O":
        return _object_reals(arr, name)
    what = _KINDS.get(kind, f"dtype {arr.dtype}")
    raise ValueError(f"Expected {name} to be numeric (real numbers), got {what} (dtype {arr.dtype})")


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_array(value, name: str, *, last: int | None = None, ndim_min: int = 0) -> np.ndarray:
    """Convert to a float64 array whose last axis has length ``last`` (if given).

    See :func:`as_real_array` for what is refused.
    """
    arr = as_real_array(value, name)
    if arr.ndim < ndim_min:
        raise ValueError(f"Expected {name} with at least {ndim_min} dimension(s), got shape {arr.shape}")
    if last is not None and (arr.ndim == 0 or arr.shape[-1] != last):
        raise ValueError(f"Expected {name} with shape (..., {last}), got shape {arr.shape}")
    return arr


def check_real(
    value: Any,
    name: str,
    *,
    low: float = -np.inf,
    strict_low: bool = False,
    high: float = np.inf,
    allow_none: bool = False,
) -> float | None:
    """A real scalar option (not bool, finite, within bounds) as a float; ``ValueError`` otherwise.

    ``strict_low=True`` excludes ``low`` itself (``low=0, strict_low=True``: positive).
    """
    if value is None and allow_none:
        return None
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    if ok:
        val = float(value)
        ok = bool(np.isfinite(val)) and (val > low if strict_low else val >= low) and val <= high
    if not ok:
        bound = ""
        if np.isfinite(low):
            bound = f" {'>' if strict_low else '>='} {low:g}"
        if np.isfinite(high):
            bound += f"{' and' if bound else ''} <= {high:g}"
        raise ValueError(f"Expected {name} to be a finite number{bound}, got {_short(value)}")
    return val


def check_int(value: Any, name: str, *, low: int = 1) -> int:
    """An integer option (not bool, ``>= low``) as an int; ``ValueError`` otherwise."""
    what = {1: "a positive integer", 0: "a non-negative integer"}.get(low, f"an integer >= {low}")
    ok = not isinstance(value, (bool, np.bool_)) and isinstance(value, (numbers.Integral, float, np.floating))
    if ok and isinstance(value, (float, np.floating)):
        ok = bool(np.isfinite(value)) and float(value).is_integer()
    if not ok or value < low:
        raise ValueError(f"Expected {what} {name}, got {_short(value)}")
    return int(value)


def check_bool(value: Any, name: str) -> bool:
    """A flag given as ``True``/``False`` (not a string such as ``"no"``); ``ValueError`` otherwise."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"Expected {name} to be True or False, got {_short(value)}")
    return bool(value)


def check_level(level: Any, name: str = "level") -> float:
    """A confidence level strictly between 0 and 1 as a float; ``ValueError`` otherwise."""
    ok = isinstance(level, numbers.Real) and not isinstance(level, (bool, np.bool_))
    if not ok or not 0.0 < float(level) < 1.0:  # (NaN fails too)
        raise ValueError(f"Expected a confidence {name} strictly between 0 and 1, got {_short(level)}")
    return float(level)
