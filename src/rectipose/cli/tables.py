"""``rectipose rectify | rectify-motion | forward | fit | models``: posture tables from the shell.

Tables are CSV or Parquet (by extension; ``-`` is CSV on stdin/stdout), one
row per posture. Column conventions are documented in each command's
``--help`` and in :mod:`rectipose.tables.columns`.
"""

from __future__ import annotations

import argparse
import math
import sys

from . import EXIT_FAILED_ROWS, EXIT_OK, UsageError, add_stature_option, load_model_option
from ._opensim import MOTION_SUFFIXES, is_motion_output, write_frame, write_motion

COLUMNS_HELP = """\
columns (for a model with angles A, segments S and points P; axes x, y[, z]):
  <angle>                    predicted angle, degrees (radians with --radians)
  <segment>                  optional per-row segment length, model unit (mm for
                             the built-in models); else --lengths or the model's
  <point>_target_x/_y[/_z]   target of a constrained point; the constrained
                             coordinates are exactly the target columns present
                             (one or several points; e.g. hand_target_z alone
                             fixes the hand's height and leaves x, y free)
output: every input column unchanged and in order, then
  <angle>_rectified          rectified angle, same unit as the input
  <point>_x/_y[/_z]          every point of the rectified posture, root first
  converged, iterations, residual_mm (target miss, model unit: the norm over all
                             constrained coordinates), mahalanobis,
  status                     "ok" or why the row was not solved: missing value,
                             non-numeric value, out of reach, singular, not converged,
                             infeasible within limits (with --limits)
covariance: --sd 2 (every angle) | --sd 1,1,2,2,2,3,3 (one per angle, in order) |
  --sd torso=1 upper_arm=2 forearm=3 (a segment name stands for the angles of the
  joint that turns it; an angle name overrides; a bare number sets the rest) |
  --cov FILE (CSV matrix, header = angle names, degrees^2 unless --radians).
  Default: SD 1 for every angle (1 degree; 1 radian with --radians), so that
  mahalanobis is the size of the correction in degrees (radians).
slides (translational coordinates of a tree model, e.g. a floating pelvis): their
  columns, --sd and --cov entries are in the model's length unit, never degrees.
exit status: 0 every row solved, 1 some rows not solved (kept and flagged),
  2 usage error (nothing written). `rectipose models` lists models and their names.
"""

MOTION_HELP = """\
columns: a motion id column (--motion-column, default motion), a frame or time column
  (--time-column: default time if present, else frame; each value once per motion,
  rows in any order), <angle> per frame (degrees, or radians with --radians),
  <point>_target_x/_y[/_z] on the constrained frames only (empty cells elsewhere; a
  frame's constrained coordinates are exactly its non-empty target cells), optional
  <segment> lengths (the same on every frame of a motion).
prior: time_kernel(frame/time values, --time-scale, --kernel) (x) the per-frame
  covariance (--sd / --cov, as for rectify; default SD 1 degree).
output: every input column unchanged and in order, then <angle>_rectified, <point>_x/_y[/_z],
  constrained (the frame has a target), and per motion (repeated on its rows): converged,
  iterations, residual_mm (model unit), mahalanobis (of the whole motion), status ("ok",
  or why the motion was not solved; also "invalid frames", "lengths differ between frames"),
  outside_limits, rectified_outside_limits (the frame's angles outside the range of motion).
The table is read whole (a motion cannot be split). Exit status: 0 every motion solved,
  1 some motions not solved (kept and flagged), 2 usage error (nothing written).
BVH motions: INPUT walk.bvh (no --model: its skeleton is the model) with --targets FILE, a
  table with a frame column (0-based frame index; --time-scale in frames) or a time column
  (seconds, multiples of the frame time; --time-scale in seconds) and target columns, one
  row per constrained frame (e.g. RightHand_end_target_x/_y/_z). The motion becomes the long
  table above (columns motion, frame, time, <coordinate> per BVH channel, the targets):
  -o out.bvh writes the rectified motion on the same skeleton and frame time (a motion not
  solved: its prediction, exit 1), -o out.csv that table, -o out.mot / out.trc OpenSim files.
"""

FORWARD_HELP = """\
columns: <angle> (degrees, or radians with --radians), optional <segment> lengths.
output: every input column, then <point>_x/_y[/_z] of every point, root first, and
  status ("ok", "missing value" or "non-numeric value"; such rows get NaN points).
exit status: 0 all rows computed, 1 some rows had missing or non-numeric angles, 2 usage error.
"""

FIT_HELP = """\
columns: <point>_x/_y[/_z] for every point of the model (root first; the root is
  moved to the origin), optional <segment> columns fixing those lengths.
output: every input column, then <angle> (degrees, or radians with --radians),
  <segment> lengths implied by the points (for segments without an input column),
  misfit_mm (RMS distance of the fitted points, model unit), converged, status.
exit status: 0 all rows fitted, 1 some rows not fitted, 2 usage error.
"""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def _check_output_suffix(output: str, extra: tuple[str, ...]) -> None:
    """Before any work: ``-o`` names a table or one of the ``extra`` suffixes this command also writes."""
    from ..tables.chunks import _EXTENSIONS, STDIO

    if output == STDIO or output.lower().endswith(tuple(_EXTENSIONS) + extra):
        return
    raise UsageError(
        f"Expected an output file ending in {', '.join((*_EXTENSIONS, *extra))} "
        f"(or '-' for CSV on stdout), got {output!r}"
    )


#: ``--lengths`` help per command: rectify and forward use the model's lengths by default, fit fits them.
LENGTHS_HELP = {
    "rectify": "segment lengths for rows without length columns: one per segment (300,250) "
    "or by name (upper_arm=310 forearm=270); default: the model's",
    "forward": "segment lengths for rows without length columns: one per segment (300,250) "
    "or by name (upper_arm=310 forearm=270); default: the model's",
    "fit": "fix these segment lengths (one per segment, 300,250, or by name, upper_arm=310) for rows "
    "without length columns; default: each length is fitted, the distance between its two points",
}

#: ``--radians`` help per command (only rectify has --sd and --cov).
RADIANS_HELP = {
    "rectify": "angles (and --sd, --cov) in radians, not degrees (slides: always the model's unit)",
    "forward": "input angles in radians, not degrees",
    "fit": "write the fitted angles in radians, not degrees",
}


def _common(p: argparse.ArgumentParser, command: str, motion: bool = False) -> None:
    from ..tables.files import DEFAULT_CHUNKSIZE

    p.add_argument(
        "input",
        metavar="INPUT",
        help="input: .csv, .csv.gz, .parquet, .pq, or - (CSV on stdin)"
        + ("; or a .bvh motion (its skeleton is the model; targets from --targets)" if motion else ""),
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="OUTPUT",
        default="-",
        help="output table, same formats (default: - stdout); "
        + (
            "or .bvh (the rectified motion; with a .bvh INPUT), .mot (OpenSim motion of the rectified "
            "coordinates, degrees) or .trc (markers at the points): these hold one motion"
            if motion
            else "or .mot (OpenSim motion of the rectified coordinates, degrees) or .trc "
            "(markers at the points)"
            if command == "rectify"
            else "or .trc (markers at the points)"
            if command == "forward"
            else ""
        ),
    )
    p.add_argument(
        "-m",
        "--model",
        required=not motion,
        help="seated-reach | whole-body | planar:L1,L2,... | PATH.toml, .urdf, .xml/.mjcf (MJCF), .bvh "
        "(see `rectipose models`)"
        + (
            "; required (no default) unless INPUT is a .bvh motion, whose skeleton is the model"
            if motion
            else ""
        ),
    )
    add_stature_option(p)
    p.add_argument(
        "--bvh-unit",
        choices=BVH_UNITS,
        help="length unit of a .bvh model"
        + (" or INPUT" if motion else "")
        + " (BVH files do not state it; default cm): the unit of its position channels and "
        "points, converted to metres in a .mot and named in a .trc",
    )
    p.add_argument(
        "--lengths",
        nargs="+",
        metavar="L",
        help=LENGTHS_HELP[command],
    )
    p.add_argument("--radians", action="store_true", help=RADIANS_HELP[command])
    p.add_argument(
        "--replace",
        action="store_true",
        help="let output columns overwrite input columns of the same name (default: error)",
    )
    p.add_argument(
        "--chunksize",
        type=_positive_int,
        default=DEFAULT_CHUNKSIZE,
        metavar="N",
        help=f"rows held in memory at once (default {DEFAULT_CHUNKSIZE})",
    )
    p.add_argument(
        "-q", "--quiet", action="store_true", help="no progress bar, no summary unless some rows failed"
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``rectify``, ``forward``, ``fit`` and ``models`` subcommands."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser(
        "rectify",
        help="rectify a table of predicted postures (CSV/Parquet) onto their targets",
        description="Rectify every row (posture) of a table so its constrained points meet their "
        "targets, keeping every input column and row.",
        epilog=COLUMNS_HELP,
        formatter_class=fmt,
    )
    _common(p, "rectify")
    prior = p.add_mutually_exclusive_group()
    prior.add_argument(
        "--sd",
        nargs="+",
        metavar="SD",
        help="prediction SDs, degrees (see below); default 1 for every angle, the scale of mahalanobis",
    )
    prior.add_argument(
        "--cov",
        metavar="FILE",
        help="prediction covariance matrix, CSV with angle headers, degrees^2 unless --radians (see below)",
    )
    p.add_argument("--method", choices=("paper", "exact"), default="paper", help="default: paper")
    p.add_argument("--max-iter", type=_positive_int, metavar="N", help="iteration limit (default 100)")
    p.add_argument(
        "--tol",
        type=_positive_float,
        metavar="T",
        help="tolerance on the miss, model unit (default 1e-10 of the row's total segment length)",
    )
    p.add_argument(
        "--limits",
        action="store_true",
        help="keep the angles within the model's range of motion (see `rectipose models`)",
    )
    p.set_defaults(func=run_rectify)

    p = sub.add_parser(
        "rectify-motion",
        help="rectify a long table of predicted motions (one row per frame) with a prior over time",
        description="Rectify every motion of a long table (rows = frames, a motion id column and a "
        "frame or time column) so its constrained frames meet their targets, the corrections spread "
        "over the other frames by a time kernel; keeps every input column and row. Or a BVH motion "
        "(INPUT walk.bvh, --targets FILE) into a rectified BVH (-o out.bvh).",
        epilog=MOTION_HELP,
        formatter_class=fmt,
    )
    _common(p, "rectify", motion=True)
    p.add_argument(
        "--targets",
        metavar="FILE",
        help="with a .bvh INPUT: table (CSV/Parquet) of the constrained frames, a frame column "
        "(0-based) or a time column (seconds) and <point>_target_x/_y/_z columns; required with a "
        ".bvh INPUT, no default (see below)",
    )
    prior = p.add_mutually_exclusive_group()
    prior.add_argument(
        "--sd",
        nargs="+",
        metavar="SD",
        help="per-frame prediction SDs, degrees, as for rectify; default 1 for every angle",
    )
    prior.add_argument(
        "--cov",
        metavar="FILE",
        help="per-frame prediction covariance, CSV as for rectify (default: the --sd default)",
    )
    p.add_argument(
        "--time-scale",
        type=_positive_float,
        required=True,
        metavar="S",
        help="length scale of the time kernel, in the unit of the frame/time column "
        "(for a .bvh INPUT: frames, or seconds if --targets has a time column)",
    )
    p.add_argument(
        "--kernel",
        choices=("squared_exponential", "matern52", "matern32"),
        default="squared_exponential",
        help="time kernel (default squared_exponential)",
    )
    p.add_argument(
        "--nugget",
        type=_nonnegative_float,
        default=0.0,
        metavar="X",
        help="added to the time kernel's diagonal (independent per-frame noise, >= 0; default 0); "
        "a small nugget such as 1e-6 keeps the prior well conditioned when many frames are constrained",
    )
    p.add_argument(
        "--motion-column", default="motion", metavar="NAME", help="motion id column (default motion)"
    )
    p.add_argument(
        "--time-column", metavar="NAME", help="frame or time column (default: time if present, else frame)"
    )
    p.add_argument("--method", choices=("paper", "exact"), default="paper", help="default: paper")
    p.add_argument("--max-iter", type=_positive_int, metavar="N", help="iteration limit (default 100)")
    p.add_argument(
        "--tol",
        type=_positive_float,
        metavar="T",
        help="tolerance on the miss over all constrained frames, model unit "
        "(default 1e-10 of the motion's total segment length)",
    )
    p.add_argument(
        "--limits", action="store_true", help="keep every frame within the model's range of motion"
    )
    p.set_defaults(func=run_rectify_motion)

    p = sub.add_parser(
        "forward",
        help="forward kinematics: a table of angles to joint coordinates",
        description="Joint coordinates of every row of a table of angles.",
        epilog=FORWARD_HELP,
        formatter_class=fmt,
    )
    _common(p, "forward")
    p.set_defaults(func=run_forward)

    p = sub.add_parser(
        "fit",
        help="fit angles and segment lengths to a table of joint coordinates",
        description="Angles (and segment lengths) whose forward kinematics best match the joint "
        "coordinates of every row.",
        epilog=FIT_HELP,
        formatter_class=fmt,
    )
    _common(p, "fit")
    p.add_argument(
        "--max-iter", type=_positive_int, metavar="N", help="iteration limit of the fit (default 200)"
    )
    p.add_argument(
        "--tol",
        type=_positive_float,
        metavar="T",
        help="relative tolerance of the fit (default 1e-12 of the chain length)",
    )
    p.set_defaults(func=run_fit)

    p = sub.add_parser(
        "models",
        help="list the built-in models with their angles, points and segments",
        description="List built-in models, or describe the given models (a built-in name, planar:L1,L2,... "
        "or PATH.toml, as the other commands' model option takes), "
        "with the column names a table for them uses.",
    )
    p.add_argument("specs", nargs="*", metavar="MODEL", help="models to describe (default: the built-ins)")
    add_stature_option(p)
    p.set_defaults(func=run_models)


def _progress(args: argparse.Namespace) -> bool:
    return not args.quiet and sys.stderr.isatty()


def _finish(args: argparse.Namespace, report) -> int:
    message = report.bad_cell_message()
    if message:  # a warning: the run goes on, the rows are kept with a status
        print(f"rectipose {args.command}: warning: {message}", file=sys.stderr)
    if report.failed or not args.quiet:
        print(f"rectipose {args.command}: {report.summary()}", file=sys.stderr)
    for hint in report.hints():
        print(f"rectipose {args.command}: warning: {hint}", file=sys.stderr)
    return EXIT_FAILED_ROWS if report.failed else EXIT_OK


#: ``--bvh-unit`` choices: the length units OpenSim reads (see :func:`rectipose.io.opensim_unit`).
BVH_UNITS = ("mm", "cm", "m")


def _model(args: argparse.Namespace):
    """The ``--model`` linkage; a BVH file's labelled with ``--bvh-unit`` (default cm)."""
    import os

    if _is_bvh(args.model or "") and args.stature is None and os.path.isfile(args.model):
        from ..io import linkage_from_bvh

        return linkage_from_bvh(args.model, unit=args.bvh_unit or "cm")
    if args.bvh_unit is not None and not _is_bvh(args.model or ""):
        raise UsageError(
            f"--bvh-unit: only with a .bvh model{' or INPUT' if args.command == 'rectify-motion' else ''}"
            f" (the unit of a file that does not state it), got --model {args.model!r}"
        )
    return load_model_option(args.model, args.stature)


def _check_opensim_output(output: str, linkage) -> None:
    """Before any work: a ``.mot``/``.trc`` output this linkage can be written to (its unit)."""
    from ..io.opensim import check_opensim_output

    if is_motion_output(output):
        check_opensim_output(output, linkage)


def _guard(run):
    """Turn I/O errors into one-line usage errors; exit quietly on a closed stdout pipe."""

    def wrapped(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except BrokenPipeError:  # e.g. `rectipose rectify in.csv | head`
            import os

            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 128 + 13  # what a process killed by SIGPIPE reports, as `yes | head` does
        except (FileNotFoundError, ValueError, UsageError):
            raise
        except OSError as exc:
            name = f" {exc.filename!r}" if exc.filename else ""
            raise UsageError(f"{exc.strerror or exc}{name}") from None

    wrapped.__doc__ = run.__doc__
    return wrapped


@_guard
def run_rectify(args: argparse.Namespace) -> int:
    """Run ``rectipose rectify``."""
    from ..tables import prior

    _check_output_suffix(args.output, MOTION_SUFFIXES)
    linkage = _model(args)
    degrees = not args.radians
    cov = prior.read_covariance(args.cov, linkage, degrees=degrees) if args.cov else None
    if is_motion_output(args.output):
        from ..tables.columns import RECTIFIED

        def table(path: str):
            return _rectify(args, linkage, cov, degrees, path)

        report = write_motion(args.output, linkage, table, coordinates=RECTIFIED, degrees=degrees)
        return _finish(args, report)
    return _finish(args, _rectify(args, linkage, cov, degrees, args.output))


def _rectify(args: argparse.Namespace, linkage, cov, degrees: bool, output: str):
    from ..tables.files import rectify_file

    return rectify_file(
        args.input,
        output,
        linkage,
        cov,
        sd=args.sd,
        lengths=args.lengths,
        degrees=degrees,
        method=args.method,
        max_iter=args.max_iter,
        tol=args.tol,
        limits=args.limits,
        replace=args.replace,
        chunksize=args.chunksize,
        progress=_progress(args),
    )


def _is_bvh(path: str) -> bool:
    return path != "-" and path.lower().endswith(".bvh")


@_guard
def run_rectify_motion(args: argparse.Namespace) -> int:
    """Run ``rectipose rectify-motion``."""
    from .._output import check_output
    from ..tables import prior
    from ..tables.motion import rectify_motion_file

    _check_output_suffix(args.output, (*MOTION_SUFFIXES, ".bvh"))
    bvh_in, bvh_out, opensim_out = _is_bvh(args.input), _is_bvh(args.output), is_motion_output(args.output)
    if bvh_in and args.model is not None:
        raise UsageError("--model: not with a .bvh INPUT (the file's skeleton is the model)")
    if bvh_in and args.stature is not None:
        raise UsageError("--stature: not with a .bvh INPUT (the file's skeleton has its own lengths)")
    if bvh_in and args.targets is None:
        raise UsageError(
            "--targets FILE is required with a .bvh INPUT (the frames to constrain and their targets)"
        )
    if not bvh_in and args.targets is not None:
        raise UsageError("--targets: only with a .bvh INPUT (a table holds its own target columns)")
    if not bvh_in and args.model is None:
        raise UsageError("the following arguments are required: -m/--model (unless INPUT is a .bvh motion)")
    if bvh_out and not bvh_in:
        raise UsageError(
            f"Expected a .bvh INPUT for a .bvh output (its skeleton and frame time), got {args.input!r}"
        )
    degrees = not args.radians
    options = dict(
        sd=args.sd, lengths=args.lengths, degrees=degrees, method=args.method, max_iter=args.max_iter,
        tol=args.tol, limits=args.limits, replace=args.replace, time_scale=args.time_scale,
        kernel=args.kernel, nugget=args.nugget, motion=args.motion_column, time=args.time_column,
    )  # fmt: skip
    if not (bvh_in or bvh_out or opensim_out):
        linkage = _model(args)
        cov = prior.read_covariance(args.cov, linkage, degrees=degrees) if args.cov else None
        return _finish(args, rectify_motion_file(args.input, args.output, linkage, cov, **options))
    from ..tables.files import _same_file

    for other in (args.input, args.targets):
        if other is not None and _same_file(other, args.output):
            raise UsageError(f"Expected an output file other than the inputs, got {args.output!r} for both")
    if bvh_out:
        check_output(args.output, "output", (".bvh",))
    elif opensim_out:
        check_output(args.output, "output", MOTION_SUFFIXES)
    else:
        _check_table_output(args.output)
    if bvh_in:
        from ..io import read_bvh

        linkage, theta, frame_time = read_bvh(args.input, unit=args.bvh_unit or "cm")
    else:
        linkage = _model(args)
    _check_opensim_output(args.output, linkage)
    cov = prior.read_covariance(args.cov, linkage, degrees=degrees) if args.cov else None
    return _finish(
        args,
        _rectify_motion(
            args, linkage, cov, options, theta if bvh_in else None, frame_time if bvh_in else None
        ),
    )


def _check_table_output(output: str) -> None:
    from .._output import check_output
    from ..tables.chunks import STDIO, table_format

    table_format(output, "an output file")
    if output != STDIO:
        check_output(output, "output")


def _rectify_motion(args: argparse.Namespace, linkage, cov, options: dict, theta, frame_time):
    """A BVH motion (``theta`` given) or a table of one motion to a ``.bvh``/``.mot``/``.trc`` or table."""
    import numpy as np
    import pandas as pd

    from ..io import write_bvh
    from ..tables.chunks import Chunk
    from ..tables.columns import RECTIFIED
    from ..tables.motion import MotionPlan, bvh_motion_frame, motion_options, read_whole, write_table

    cov, options = motion_options(linkage, cov, options)
    if theta is not None:
        targets, target_columns = read_whole(args.targets)
        from pathlib import Path

        df = bvh_motion_frame(
            linkage, theta, frame_time, targets.to_pandas(), name=Path(args.input).stem,
            motion=args.motion_column, time=args.time_column, degrees=options["degrees"],
            what=f"targets file {args.targets!r}",
        )  # fmt: skip
        whole, columns = Chunk(frame=df), list(df.columns)
        # the kernel runs on the column that placed the targets: frames, or seconds
        options["time"] = args.time_column or ("time" if "time" in target_columns else "frame")
    else:
        whole, columns = read_whole(args.input)
    plan = MotionPlan(linkage, columns, cov, **options)
    df = whole.select(plan.input_columns)
    if theta is None:  # a table into a .mot/.trc: one motion, written in frame order
        ids = pd.unique(df[plan.motion_col])
        if len(ids) != 1:
            raise UsageError(
                f"Expected one motion (column {plan.motion_col!r}) for {args.output!r}, got {len(ids)}; "
                "write a table (.csv, .parquet) for several"
            )
    new, report = plan(df)
    if not (_is_bvh(args.output) or is_motion_output(args.output)):
        write_table(whole, args.output, new, plan.dropped)
        return report
    out = pd.concat([whole.to_pandas().drop(columns=list(plan.dropped)), new], axis=1)
    order = np.argsort(
        pd.to_numeric(out[plan.time_col], errors="coerce").to_numpy(dtype=float), kind="stable"
    )
    out = out.iloc[order]
    if _is_bvh(args.output):
        values = out[[f"{c}{RECTIFIED}" for c in linkage.coordinate_names]].to_numpy(dtype=float)
        if options["degrees"]:
            values = np.where(linkage.is_slide, values, np.deg2rad(values))
        write_bvh(args.output, linkage, values, frame_time)
    else:
        write_frame(args.output, linkage, out, coordinates=RECTIFIED, degrees=options["degrees"])
    return report


@_guard
def run_forward(args: argparse.Namespace) -> int:
    """Run ``rectipose forward``."""
    from ..tables.files import forward_file

    _check_output_suffix(args.output, (".trc",))
    linkage = _model(args)

    def table(path: str):
        return forward_file(
            args.input,
            path,
            linkage,
            lengths=args.lengths,
            degrees=not args.radians,
            replace=args.replace,
            chunksize=args.chunksize,
            progress=_progress(args),
        )

    if is_motion_output(args.output):
        report = write_motion(args.output, linkage, table, coordinates=None, degrees=not args.radians)
    else:
        report = table(args.output)
    return _finish(args, report)


@_guard
def run_fit(args: argparse.Namespace) -> int:
    """Run ``rectipose fit``."""
    from ..tables.files import fit_file

    report = fit_file(
        args.input,
        args.output,
        _model(args),
        lengths=args.lengths,
        degrees=not args.radians,
        max_iter=args.max_iter,
        tol=args.tol,
        replace=args.replace,
        chunksize=args.chunksize,
        progress=_progress(args),
    )
    return _finish(args, report)


def describe(linkage) -> str:
    """Several lines describing a linkage and the columns of its tables."""
    import numpy as np

    from ..tables import columns as C

    if linkage.has_slides:
        count = (
            f"{linkage.dof} coordinates ({len(linkage.angle_names)} angles, "
            f"{len(linkage.slide_names)} slides)"
        )
    else:
        count = f"{linkage.dof} angles"
    lines = [f"{linkage.name}: {linkage.dim}-D, {count}, unit {linkage.unit}"]
    if linkage.is_tree:
        lines[0] += f", a tree with {len(linkage.leaves)} leaves ({', '.join(linkage.leaves)})"
    if linkage.placed_root:
        lines[0] += f", root placed at {linkage.root_position[: linkage.dim].tolist()}"
    angles, slides = [], []
    for name, slide, (lo, hi) in zip(linkage.coordinate_names, linkage.is_slide, linkage.limits):
        if not slide:
            lo, hi = np.rad2deg([lo, hi])
        text = f"{name} [{lo:g}, {hi:g}]" if np.isfinite([lo, hi]).any() else name
        (slides if slide else angles).append(text)
    if angles:
        lines.append("  angles (degrees, range of motion):  " + ", ".join(angles))
    if slides:
        lines.append(f"  slides ({linkage.unit}, limits):  " + ", ".join(slides))
    segs = []
    for s, parent in zip(linkage.segments, linkage.parents):
        coords = ", ".join(s.coordinate_names) or "rigid"
        branch = f" from {linkage.point_names[parent]}" if s.parent is not None else ""
        segs.append(f"{s.name}={s.length:g} ({coords}){branch}")
    lines.append(f"  segments (default length, {linkage.unit}; its joint's coordinates):  " + ", ".join(segs))
    lines.append(f"  points (root first):  {', '.join(linkage.point_names)}")
    last = linkage.leaves[0] if linkage.is_tree else linkage.point_names[-1]
    lines.append(f"  target columns, e.g.:  {', '.join(C.target_columns(linkage, last))}")
    return "\n".join(lines)


def run_models(args: argparse.Namespace) -> int:
    """Run ``rectipose models``."""
    from ..models import BUILTIN

    if args.specs:
        linkages = [load_model_option(spec, args.stature, "model", hint="") for spec in args.specs]
        blocks = [f"{spec}\n{describe(linkage)}" for spec, linkage in zip(args.specs, linkages)]
    else:
        blocks = [f"{name}\n{describe(load_model_option(name, args.stature))}" for name in BUILTIN]
        blocks.append(
            "planar:L1,L2,...\n  a 2-D arm with one angle per segment and the given lengths: angles q1..qn, "
            "segments s1..sn, points p0..pn (try `rectipose models planar:300,250`)"
        )
        blocks.append(
            "PATH.toml\n  a model file; format: see examples/planar3.toml (a chain), "
            "examples/tree_floating.toml (a tree with a floating root) and the README; "
            "PATH.urdf, PATH.xml/.mjcf (MJCF, needs mujoco) and PATH.bvh are read as well"
        )
    print("\n\n".join(blocks))
    return EXIT_OK
