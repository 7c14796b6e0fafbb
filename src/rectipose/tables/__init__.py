"""Posture tables: rectify, forward and fit on pandas/Dask frames and CSV/Parquet files.

pandas and tqdm are dependencies of rectipose; Parquet files need the
``parquet`` extra (pyarrow), Dask frames the ``dask`` extra. Column
conventions are in :mod:`rectipose.tables.columns`; covariance and length
specifications in :mod:`rectipose.tables.prior`.

- :func:`rectify_frame`, :func:`forward_frame`, :func:`fit_frame`: DataFrame in,
  DataFrame out (pandas or Dask).
- :func:`rectify_file`, :func:`forward_file`, :func:`fit_file`: CSV/Parquet file
  in, file out, in chunks of bounded memory; return a :class:`TableReport`.
- :func:`rectify_motion_frame`, :func:`rectify_motion_file`: long tables of motions
  (one row per frame), see :mod:`rectipose.tables.motion`.
"""

from __future__ import annotations

from .files import fit_file, forward_file, rectify_file
from .frame import fit_frame, forward_frame, rectify_frame
from .motion import rectify_motion_file, rectify_motion_frame
from .prior import read_covariance
from .report import TableReport

__all__ = [
    "rectify_frame",
    "forward_frame",
    "fit_frame",
    "rectify_file",
    "forward_file",
    "fit_file",
    "rectify_motion_frame",
    "rectify_motion_file",
    "read_covariance",
    "TableReport",
]
