"""``rectipose demo [reach | drive]``: worked examples in one command.

- ``reach`` (the default): rectify one perturbed seated reach and print what changed.
- ``drive``: a seated driver of the whole-body model rectified onto the steering wheel,
  the pedal and the floor (:mod:`rectipose.demos.drive`); prints the per-joint changes
  and writes ``drive.png`` (side and top views).
"""

from __future__ import annotations

import argparse

import numpy as np

#: The demos, in the order of the help text.
DEMOS = ("reach", "drive")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``demo`` subcommand."""
    p = sub.add_parser(
        "demo",
        help="worked examples: a seated reach (default) or a whole-body driver (demo drive)",
        description=(
            "reach (default): perturb a seated reach (hand on a target) by random errors with SDs "
            "1:1:2:2:2:3:3 degrees, rectify the perturbed angles onto the true hand position, and print "
            "the true, predicted and rectified angles (degrees) and the hand's miss before and after. "
            "drive: rectify a predicted whole-body posture of a seated driver (rectipose.models.whole_body, "
            "43 coordinates) so that both hands are on the steering-wheel rim, the right heel on the floor "
            "and the ball of the foot on the pedal, the left heel on the floor and the pelvis at the seat's "
            "H-point (12 constraint rows, joint limits on); print every coordinate before and after "
            "(degrees, pelvis slides mm) and each point's miss (mm), and write DIR/drive.png (side and top "
            "views, needs matplotlib). Layout and prediction: see rectipose.demos.drive. "
            "Exit status 0, 1 if the rectification did not converge, 2 for bad input."
        ),
    )
    p.add_argument(
        "name", nargs="?", choices=DEMOS, default="reach", metavar="NAME", help="reach (default) or drive"
    )
    p.add_argument(
        "--method",
        choices=("paper", "exact"),
        default=None,
        help="rectification method (default: paper for reach, exact for drive)",
    )
    p.add_argument(
        "--out", metavar="DIR", default=None, help="drive: output directory for drive.png (default: .)"
    )
    p.add_argument("--no-plot", action="store_true", help="drive: write no figure (no matplotlib needed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo named by ``args.name``."""
    from . import EXIT_FAILED_ROWS, EXIT_OK, UsageError

    if args.name == "drive":
        from ..demos import drive

        if args.no_plot and args.out is not None:
            raise UsageError("Expected --out or --no-plot, got both (--no-plot writes no file)")
        out = "." if args.out is None else args.out
        if not args.no_plot:
            drive.check_out(out)  # first, before any work
            try:
                import matplotlib  # noqa: F401
            except ImportError:
                raise UsageError(
                    "drive.png needs matplotlib, which is not installed: pip install 'rectipose[plot]' "
                    "(or pass --no-plot)"
                ) from None
        res = drive.run(out, method=args.method or "exact", plot=not args.no_plot)
        return EXIT_OK if res.status == "ok" else EXIT_FAILED_ROWS
    for option, given in (("--out", args.out is not None), ("--no-plot", args.no_plot)):
        if given:
            raise UsageError(f"Expected {option} only with `rectipose demo drive`, got it for {args.name!r}")
    return _reach(args.method or "paper")


def _reach(method: str) -> int:
    """Rectify a perturbed seated-reach posture and print the angles and hand miss."""
    from .. import covariance, models, rectify

    linkage = models.seated_reach()
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])
    target = linkage.forward(true)[-1]
    rng = np.random.default_rng(0)
    sd = np.array([1, 1, 2, 2, 2, 3, 3], dtype=float)
    predicted = true + np.deg2rad(sd) * rng.standard_normal(7)
    res = rectify(linkage, predicted, target, covariance.diagonal(sd, degrees=True), method=method)
    before = np.linalg.norm(linkage.forward(predicted)[-1] - target)
    print(f"{'angle':24s} {'true':>8s} {'predicted':>10s} {'rectified':>10s}  (degrees)")
    for name, t, p, r in zip(
        linkage.angle_names, np.rad2deg(true), np.rad2deg(predicted), np.rad2deg(res.theta)
    ):
        print(f"{name:24s} {t:8.2f} {p:10.2f} {r:10.2f}")
    print(
        f"hand miss: {before:.1f} mm before, {float(res.residual):.2e} mm after "
        f"({method} method, {int(res.iterations)} iterations)"
    )
    return 0 if bool(res.converged) else 1
