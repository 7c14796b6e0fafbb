"""Worked examples that run in one command (``rectipose demo NAME``).

- :mod:`rectipose.demos.drive`: a seated driver of :func:`rectipose.models.whole_body`
  rectified onto the steering wheel, the pedal and the floor (``rectipose demo drive``).
"""

from __future__ import annotations

from . import drive  # light: numpy and the model (matplotlib only when it draws)

__all__ = ["drive"]
