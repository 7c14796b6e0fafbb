"""The ``rectipose`` command line.

Each subcommand lives in its own module exposing ``register(subparsers)``,
which adds an ``argparse`` sub-parser whose ``func(args) -> int`` runs it.
Exit status: 0 success, 1 some postures/rows not solved, 2 usage errors
(files that cannot be read or written, missing optional dependencies).
These errors are reported as one line on stderr, never as a traceback; only
an unexpected internal error (a bug) shows its traceback. SIGINT, SIGTERM and SIGHUP stop a command
cleanly: partial outputs are removed, existing outputs are kept, and the
exit status is 128 + the signal number (130, 143, 129).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import Any

#: Subcommand modules, in the order they are listed by ``rectipose --help``.
COMMANDS = ("reproduce", "demo", "tables", "simulate", "study")

EXIT_OK = 0
EXIT_FAILED_ROWS = 1
EXIT_USAGE = 2


class UsageError(Exception):
    """A user error: reported as one line on stderr with exit status 2."""


#: Optional modules and the extra that installs each (see pyproject.toml).
EXTRAS = {
    "pyarrow": ("Parquet files need pyarrow", "parquet", " (or use .csv)"),
    "matplotlib": ("--plot needs matplotlib", "plot", ""),
    "numba": ("The compiled kernels need numba", "fast", ""),
    "dask": ("Dask frames need dask", "dask", ""),
    "distributed": ("Dask frames need distributed", "dask", ""),
    "mujoco": ("MJCF models (.xml, .mjcf) need mujoco", "mujoco", " (or use a .urdf or .toml model)"),
}


def missing_dependency_message(exc: ImportError) -> str:
    """One line naming the missing optional module and the extra that installs it."""
    name = (exc.name or "").partition(".")[0]
    if name not in EXTRAS:
        # pandas reports a missing Parquet engine as a several-line ImportError without a name
        name = next((n for n in EXTRAS if n in str(exc)), name)
    if name in EXTRAS:
        what, extra, alternative = EXTRAS[name]
        return f"{what}, which is not installed: pip install 'rectipose[{extra}]'{alternative}"
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return f"A required module is missing ({first}); reinstall rectipose: pip install rectipose"


def check_plot_option(path: str, option: str = "--plot") -> None:
    """Before any work: a figure path with a suffix every figure output accepts, and matplotlib.

    An ``ImportError`` (matplotlib missing) is turned into its one-line hint by :func:`main`.
    """
    from ..plot import check_figure_path

    try:
        check_figure_path(path, f"a {option} path")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    import matplotlib  # noqa: F401


STATURE_HELP = (
    "standing height, mm: scale the built-in model's default segment lengths to it "
    "(whole-body, seated-reach; default 1756, the ANSUR II mean man)"
)


def add_stature_option(p: argparse.ArgumentParser) -> None:
    """Add ``--stature MM`` (scales a built-in model chosen by name; see :func:`load_model_option`)."""
    p.add_argument("--stature", metavar="MM", help=STATURE_HELP)


def load_model_option(
    spec: str, stature: str | None, option: str = "--model", hint: str = "; give its lengths with --lengths"
):
    """The linkage of ``--model spec`` scaled to ``--stature`` (a built-in model with a stature only).

    Raises
    ------
    UsageError
        Naming ``--stature``: not a positive finite number, or the model is not
        a built-in one that scales with stature (a model file or ``planar:``
        has its own lengths: use ``--lengths``).
    """
    import inspect
    import math

    from ..models import BUILTIN
    from ..models.spec import load_model

    if stature is None:
        return load_model(spec)
    try:
        height = float(stature)
    except ValueError:
        height = math.nan
    if not (math.isfinite(height) and height > 0):
        raise UsageError(f"Expected --stature a positive number of mm, got {stature!r}")
    name = str(spec).strip()
    if name not in BUILTIN or "stature" not in inspect.signature(BUILTIN[name]).parameters:
        scaled = ", ".join(n for n, f in BUILTIN.items() if "stature" in inspect.signature(f).parameters)
        raise UsageError(
            f"Expected --stature only with a built-in model that scales with stature ({scaled}), "
            f"got {option} {spec!r}{hint}"
        )
    return load_model(name, stature=height)


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM or SIGHUP, so that outputs are cleaned up as for SIGINT."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


#: Signals that stop a command cleanly: SIGINT raises KeyboardInterrupt, the others Terminated.
_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


def _install_signal_handlers(fired: list) -> dict:
    """Make SIGINT/SIGTERM/SIGHUP raise (once), noting the signal in ``fired``; returns the old handlers.

    The note matters when a library turns the exception into another one
    (pandas reports an exception raised while it reads stdin as a parser
    error): the signal still decides the exit status and message.
    """
    import signal

    def handler(signum, frame):
        if not fired:  # a second signal while cleaning up is ignored
            fired.append(signum)
            raise KeyboardInterrupt if signum == signal.SIGINT else Terminated(signum)

    previous = {}
    for name in _SIGNALS:
        signum = getattr(signal, name, None)
        if signum is None:  # pragma: no cover - not on this platform
            continue
        try:
            if signal.getsignal(signum) is signal.SIG_IGN:
                continue  # ignored on purpose (nohup, a background job): keep it so
            previous[signum] = signal.signal(signum, handler)
        except ValueError:  # pragma: no cover - not the main thread
            pass
    return previous


def _restore_signal_handlers(previous: dict) -> None:
    import signal

    for signum, old in previous.items():
        signal.signal(signum, signal.SIG_DFL if old is None else old)


def _os_error_message(exc: OSError) -> str:
    """``"<reason>: '<file>'"`` for an ``OSError`` (no errno numbers)."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{reason}: {exc.filename!r}" if exc.filename else reason


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit 2), as every other usage error.

    argparse prints its whole usage block before the message; here the message
    points at ``-h`` instead, for every option of every subcommand.
    """

    def error(self, message: str):  # noqa: D102 - argparse's hook
        message = " ".join(str(message).split())
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} -h)\n")


def build_parser() -> argparse.ArgumentParser:
    """The top-level argument parser with every subcommand registered."""
    from .. import __version__

    parser = OneLineParser(
        prog="rectipose",
        description="Rectify postures predicted as joint angles so that they meet their task "
        "constraints (Faraway, Zhang & Chaffin 1999).",
    )
    parser.add_argument("--version", action="version", version=f"rectipose {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name in COMMANDS:
        importlib.import_module(f".{name}", __name__).register(sub)
    return parser


def _one_line_warning(command: str) -> Any:
    """A ``warnings.showwarning`` that prints ``rectipose COMMAND: warning: MESSAGE`` on one line."""

    def show(message: Any, category: Any, filename: Any, lineno: Any, file: Any = None, line: Any = None):
        text = " ".join(str(message).split())
        print(f"rectipose {command}: warning: {text}", file=sys.stderr if file is None else file)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    import signal

    fired: list = []
    previous = _install_signal_handlers(fired)
    try:
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _one_line_warning(args.command)
                return int(args.func(args) or 0)
        except Exception:
            if fired:  # the signal came first, whatever it became on its way out
                raise (KeyboardInterrupt if fired[0] == signal.SIGINT else Terminated(fired[0])) from None
            raise
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): stop quietly, as Unix tools do
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except ImportError as exc:  # an optional extra that this command needs is not installed
        print(f"rectipose {args.command}: error: {missing_dependency_message(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except (UsageError, ValueError) as exc:
        print(f"rectipose {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # a file that cannot be read or written: full disk, permissions, ...
        print(f"rectipose {args.command}: error: {_os_error_message(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except Terminated as exc:
        print(f"rectipose {args.command}: terminated ({signal.Signals(exc.signum).name})", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print(f"rectipose {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        _restore_signal_handlers(previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
