"""``rectipose study``: leave-one-subject-out prediction + rectification study on a posture table."""

from __future__ import annotations

import argparse
import json
import sys


def _names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [t.strip() for t in text.split(",") if t.strip()]
    return names


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``study`` subcommand."""
    p = sub.add_parser(
        "study",
        help="leave-one-subject-out study: predict angles, reconstruct, rectify, report errors per joint",
        description=(
            "For each subject: fit the angle prediction model (rectipose.predict) on the other subjects, "
            "predict the subject's angles for its targets, reconstruct with its own segment lengths, "
            "rectify (paper and exact methods, without and with joint limits) using the model's "
            "covariance, its diagonal and the identity, and report the median distance (mm) of each "
            "joint from its true position before and after (the paper's Table 2 layout). "
            "Input columns: subject; one per angle (true angles, degrees); <point>_target_x/y/z (mm); "
            "segment lengths by segment name (mm) and/or true coordinates <p>_x/_y/_z (mm); covariates "
            "(default: the target columns, quadratic, plus stature if present). "
            "Exit status: 0 all rectified, 1 some postures not solved, 2 usage error."
        ),
    )
    p.add_argument("input", metavar="POP", help="posture table, .csv or .parquet")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON (tidy records)")
    p.add_argument(
        "--plot",
        metavar="PATH",
        help="write a figure of the median errors: .png, .pdf or .svg (needs matplotlib)",
    )
    p.add_argument(
        "--model",
        default="seated-reach",
        help="model: built-in name or a model file PATH.toml, .urdf, .xml/.mjcf, .bvh (default seated-reach)",
    )
    p.add_argument(
        "--covariates",
        metavar="COLS",
        help="comma-separated covariate columns (default: the target columns, plus stature if present)",
    )
    p.add_argument(
        "--poly",
        metavar="COLS",
        help="comma-separated covariates with polynomial terms (default: the targets)",
    )
    p.add_argument("--degree", type=int, default=2, help="polynomial degree (default 2)")
    p.add_argument(
        "--spline",
        metavar="COLS",
        help="comma-separated covariates with natural-spline terms (default: none)",
    )
    p.add_argument(
        "--shrinkage",
        default=None,
        metavar="auto|LAMBDA",
        help="shrink the residual covariance towards its diagonal (default: none)",
    )
    p.add_argument(
        "--method",
        choices=("paper", "exact", "both"),
        default="both",
        help="rectification method(s) (default both)",
    )
    p.add_argument(
        "--limits",
        choices=("off", "on", "both"),
        default="both",
        help="rectify without (off) and/or with (on) the joint limits (default both)",
    )
    p.add_argument("--subject", default="subject", metavar="COL", help="subject column (default 'subject')")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the study and print/write its results."""
    from .._output import check_outputs, save_figure, write_text
    from ..plot import FIGURE_SUFFIXES
    from ..study import loso_study, plot_study, read_table
    from . import EXIT_FAILED_ROWS, EXIT_OK, UsageError, check_plot_option

    # every output is checked before the study runs (and written atomically after)
    if args.plot:
        check_plot_option(args.plot)  # (the suffixes every figure output takes, and matplotlib)
    check_outputs((args.json, "--json", (".json",)), (args.plot, "--plot", FIGURE_SUFFIXES))
    if args.shrinkage is None or args.shrinkage == "auto":
        shrinkage = args.shrinkage
    else:
        try:
            shrinkage = float(args.shrinkage)
        except ValueError:
            raise UsageError(
                f"Expected --shrinkage 'auto' or a number in [0, 1], got {args.shrinkage!r}"
            ) from None
    frame = read_table(args.input)
    methods = ("paper", "exact") if args.method == "both" else (args.method,)
    limits = {"off": (False,), "on": (True,), "both": (False, True)}[args.limits]
    covariates = _names(args.covariates)
    poly = _names(args.poly)
    if covariates is not None and poly is None:
        poly = [c for c in covariates if "_target_" in c]
    result = loso_study(
        frame,
        linkage=args.model,
        covariates=covariates,
        poly=poly,
        degree=args.degree,
        spline=_names(args.spline),
        shrinkage=shrinkage,
        methods=methods,
        limits=limits,
        subject=args.subject,
    )
    print(result.table())
    print(f"({result.seconds:.1f} s)")
    if args.json:
        write_text(args.json, json.dumps(result.to_dict(), indent=2) + "\n", "--json")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        axes = plot_study(result)
        save_figure(axes[0].figure, args.plot, "--plot", dpi=120)
    if result.n_failed:
        print(f"rectipose study: {result.n_failed} rectification(s) not solved", file=sys.stderr)
        return EXIT_FAILED_ROWS
    return EXIT_OK
