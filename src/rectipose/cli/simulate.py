"""``rectipose simulate``: write a simulated reach population (subjects x targets) as a table."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` subcommand."""
    p = sub.add_parser(
        "simulate",
        help="write a SIMULATED seated-reach population (true angles, lengths, targets, joint coordinates)",
        description=(
            "Simulate subjects (stature from ANSUR II, segment lengths from Drillis & Contini ratios with "
            "correlated residuals) reaching the same targets in an in-vehicle reach region, with postures "
            "from a documented behavioural model, all within the joint limits (see rectipose.simulate). "
            "Columns: subject, trial, sex, stature (mm), one per segment (mm), <point>_target_x/y/z (mm), "
            "<point>_x/_y/_z for every point (true coordinates, mm), one per angle (true angles, degrees), "
            "source ('simulated': `rectipose study` then says its data are simulated). "
            "The data are simulated, not measured."
        ),
    )
    p.add_argument("--subjects", type=int, default=20, metavar="N", help="number of subjects (default 20)")
    p.add_argument("--targets", type=int, default=30, metavar="M", help="targets per subject (default 30)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument(
        "--female-fraction",
        type=float,
        default=0.5,
        metavar="F",
        help="probability that a subject is female (default 0.5)",
    )
    p.add_argument(
        "--model",
        default="seated-reach",
        help="the model (default seated-reach); the simulated behaviour is the seated reach's, so another "
        "model must have its angles (no slides): for a tree such as whole-body, call "
        "rectipose.simulate.simulate(linkage=..., posture=..., region=...) in Python",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="POP",
        help="output table: .csv or .parquet (by extension), '-' for CSV on stdout",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Simulate and write the population table."""
    from .._output import check_output
    from ..models.spec import load_model
    from ..simulate import NEUTRAL_DEG, TABLE_SUFFIXES, Anthropometry, simulate, write_table
    from . import UsageError

    if args.subjects < 1 or args.targets < 1:
        raise UsageError(f"Expected --subjects and --targets >= 1, got {args.subjects} and {args.targets}")
    if args.output != "-":
        check_output(args.output, "an output file", TABLE_SUFFIXES)  # before any work
    linkage = load_model(args.model)
    if set(linkage.coordinate_names) != set(NEUTRAL_DEG):
        raise UsageError(
            f"Expected --model with the seated reach's angles {list(NEUTRAL_DEG)}, got {args.model!r} with "
            f"{linkage.dof} coordinates: the simulated behaviour is the seated reach's; for another model "
            "call rectipose.simulate.simulate(linkage=..., posture=..., region=...) in Python"
        )
    anthro = Anthropometry(female_fraction=args.female_fraction)
    pop = simulate(args.subjects, args.targets, seed=args.seed, linkage=linkage, anthropometry=anthro)
    frame = pop.to_frame()
    if args.output == "-":
        frame.to_csv(sys.stdout, index=False)
    else:
        write_table(frame, args.output)
    print(
        f"rectipose simulate: {len(frame)} rows ({args.subjects} subjects x {args.targets} targets, "
        f"seed {args.seed}) -> {args.output}",
        file=sys.stderr,
    )
    return 0
