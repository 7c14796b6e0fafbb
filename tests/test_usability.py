"""New-user friction: help texts, one-line errors, figure paths, progress units, names, defaults."""

import argparse
import re
import sys

import numpy as np
import pandas as pd
import pytest

import rectipose
from rectipose import cli
from rectipose.models import seated_reach

REACH = seated_reach()
EXAMPLE = "examples/reach_predictions.csv"


def subcommands():
    """``{name: parser}`` of every ``rectipose`` subcommand."""
    parser = cli.build_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices, {c.dest: c.help for c in action._choices_actions}


def help_texts(parser):
    """Every text a subcommand's --help prints: description, epilog and option helps."""
    yield parser.description or ""
    yield parser.epilog or ""
    for action in parser._actions:
        yield action.help or ""


def run(argv, capsys):
    """``rectipose ARGV`` in this process: (exit status, stderr)."""
    status = cli.main([str(a) for a in argv])
    return status, capsys.readouterr().err


def assert_one_line_error(status, err, *texts):
    assert status == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for text in texts:
        assert text in err, err


# ---------------------------------------------------------------- help texts


def test_every_subcommand_and_option_has_a_help_text():
    parsers, summaries = subcommands()
    assert set(parsers) >= {"reproduce", "demo", "rectify", "forward", "fit", "models", "simulate", "study"}
    for name, parser in parsers.items():
        assert summaries.get(name), f"{name}: no summary in `rectipose --help`"
        assert parser.description, f"{name}: no description in `rectipose {name} --help`"
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name}: option {action.option_strings or action.dest} has no help"


def test_every_optional_setting_states_its_default():
    """An option that is not required and takes a value says what happens without it (its default),
    unless it names an output that is simply not written without it (--json, --plot)."""
    parsers, _ = subcommands()
    outputs = {"--json", "--plot"}
    for name, parser in parsers.items():
        for action in parser._actions:
            if not action.option_strings or action.required or action.nargs == 0:
                continue
            if outputs & set(action.option_strings):
                continue
            assert "default" in action.help or "see below" in action.help, (
                f"{name} {action.option_strings}: help does not state the default: {action.help!r}"
            )


def test_help_mentions_only_options_the_command_has():
    parsers, _ = subcommands()
    for name, parser in parsers.items():
        own = {s for a in parser._actions for s in a.option_strings}
        for text in help_texts(parser):
            for option in re.findall(r"(?<![\w-])--[a-z][a-z-]*", text):
                assert option in own, f"`rectipose {name} --help` mentions {option}, which it does not have"


def test_fit_help_says_lengths_are_fitted_and_forward_fit_have_no_prior():
    parsers, _ = subcommands()
    lengths = {
        n: next(a.help for a in parsers[n]._actions if "--lengths" in a.option_strings)
        for n in ("rectify", "forward", "fit")
    }
    assert "the model's" in lengths["rectify"] and "the model's" in lengths["forward"]
    assert "the model's" not in lengths["fit"] and "fitted" in lengths["fit"]
    for name in ("forward", "fit"):
        assert not any("--sd" in t or "--cov" in t for t in help_texts(parsers[name]))


def test_default_sd_is_stated_in_every_place_it_applies():
    parsers, _ = subcommands()
    sd_help = next(a.help for a in parsers["rectify"]._actions if "--sd" in a.option_strings)
    assert "default 1" in sd_help and "mahalanobis" in sd_help
    assert "SD 1 for every angle" in parsers["rectify"].epilog
    assert "1 radian" in rectipose.rectify.__doc__
    assert "1 degree" in rectipose.tables.rectify_frame.__doc__


def test_default_sd_means_what_the_docs_say():
    """rectify's default (identity): distance = |correction| in radians; rectify_frame's and the CLI's
    default (SD 1 in the table's unit): mahalanobis = |correction| in degrees."""
    theta = np.deg2rad([-15, 2, 10, 45, 10, 30, 70])
    target = np.array([450.0, 180.0, 260.0])
    res = rectipose.rectify(REACH, theta, target)
    np.testing.assert_allclose(res.distance, np.linalg.norm(res.theta - theta), rtol=1e-12)
    df = pd.read_csv(EXAMPLE)
    out = rectipose.tables.rectify_frame(df, REACH)
    ok = out["status"] == "ok"
    names = list(REACH.angle_names)
    change = out.loc[ok, [f"{n}_rectified" for n in names]].to_numpy() - df.loc[ok, names].to_numpy(float)
    np.testing.assert_allclose(out.loc[ok, "mahalanobis"], np.linalg.norm(change, axis=1), rtol=1e-10)


# ---------------------------------------------------------------- one-line errors


@pytest.fixture
def no_pyarrow(monkeypatch):
    for name in [m for m in sys.modules if m == "pyarrow" or m.startswith("pyarrow.")] + ["pyarrow"]:
        monkeypatch.setitem(sys.modules, name, None)


def test_parquet_without_pyarrow_is_a_one_line_hint(no_pyarrow, tmp_path, capsys):
    hint = "pip install 'rectipose[parquet]'"
    out = tmp_path / "out.parquet"
    status, err = run(["rectify", EXAMPLE, "-o", out, "--model", "seated-reach", "--sd", "2"], capsys)
    assert_one_line_error(status, err, "Parquet files need pyarrow", hint)
    assert not out.exists()
    status, err = run(["simulate", "--subjects", "2", "--targets", "2", "-o", tmp_path / "p.parquet"], capsys)
    assert_one_line_error(status, err, hint)
    status, err = run(["study", tmp_path / "missing.parquet"], capsys)
    assert status == 2


def test_missing_matplotlib_is_a_one_line_hint_before_any_work(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    status, err = run(["reproduce", "--plot", tmp_path / "r.png"], capsys)
    assert_one_line_error(status, err, "pip install 'rectipose[plot]'")
    # the study stops before reading its input (which does not exist here)
    status, err = run(["study", tmp_path / "missing.csv", "--plot", tmp_path / "s.png"], capsys)
    assert_one_line_error(status, err, "pip install 'rectipose[plot]'")


def test_os_errors_are_one_line(tmp_path, capsys):
    """An output path that is a directory (here for commands without their own file checks)."""
    (tmp_path / "d.json").mkdir()
    status, err = run(
        ["reproduce", "--trials", "2", "--boot", "5", "--quiet", "--json", tmp_path / "d.json"], capsys
    )
    assert_one_line_error(status, err)
    (tmp_path / "d.csv").mkdir()
    status, err = run(["simulate", "--subjects", "2", "--targets", "2", "-o", tmp_path / "d.csv"], capsys)
    assert_one_line_error(status, err)


def test_missing_dependency_message_is_one_line_for_pandas_engine_errors():
    exc = ImportError(
        "Unable to find a usable engine; tried using: 'pyarrow', 'fastparquet'.\nA suitable "
        "version of pyarrow or fastparquet is required for parquet support."
    )
    message = cli.missing_dependency_message(exc)
    assert "\n" not in message and "rectipose[parquet]" in message
    other = cli.missing_dependency_message(ModuleNotFoundError("No module named 'foo'", name="foo"))
    assert "\n" not in other and "foo" in other


# ---------------------------------------------------------------- figure paths


@pytest.fixture(scope="module")
def population(tmp_path_factory):
    from rectipose.simulate import simulate_population

    path = tmp_path_factory.mktemp("pop") / "pop.csv"
    simulate_population(5, 12, seed=0).to_csv(path, index=False)
    return path


@pytest.mark.parametrize("suffix", [".png", ".pdf", ".svg"])
def test_every_plot_option_accepts_png_pdf_svg(suffix, population, tmp_path, capsys):
    magic = {".png": b"\x89PNG", ".pdf": b"%PDF", ".svg": b"<?xml"}[suffix]
    path = tmp_path / f"r{suffix}"
    status, _ = run(["reproduce", "--trials", "2", "--boot", "5", "--quiet", "--plot", path], capsys)
    assert status == 0 and path.read_bytes().startswith(magic)
    path = tmp_path / f"s{suffix}"
    status, _ = run(["study", population, "--method", "exact", "--limits", "off", "--plot", path], capsys)
    assert status == 0 and path.read_bytes().startswith(magic)


def test_every_figure_output_rejects_other_suffixes_with_one_message(population, tmp_path, capsys):
    messages = []
    for argv in (
        ["reproduce", "--plot", tmp_path / "r.jpg"],
        ["study", population, "--plot", tmp_path / "s.jpg"],
    ):
        status, err = run(argv, capsys)
        assert_one_line_error(status, err, ".png, .pdf, .svg")
        messages.append(err.split("error: ", 1)[1])
    assert messages[0].replace("r.jpg", "X") == messages[1].replace("s.jpg", "X")
    from rectipose.experiment import reproduce
    from rectipose.experiment.figure import plot_reproduction

    with pytest.raises(ValueError, match=r"\.png, \.pdf, \.svg"):
        plot_reproduction(reproduce(2, 0, n_boot=5), path=tmp_path / "x.jpg")


# ---------------------------------------------------------------- progress bars


def test_progress_bar_counts_whole_rows(tmp_path, capsys):
    from rectipose.tables.files import rectify_file

    rectify_file(EXAMPLE, tmp_path / "o.csv", "seated-reach", sd=2, progress=True)
    err = capsys.readouterr().err  # the first line is always drawn; later ones depend on timing
    assert "0rows" in err and "rows/s" in err, err
    assert ".00" not in err and " rows" not in err and "s/ " not in err, err


# ---------------------------------------------------------------- study on simulated data


def test_study_says_its_data_are_simulated(population, tmp_path, capsys):
    import matplotlib

    matplotlib.use("Agg")
    from rectipose.simulate import simulate_population
    from rectipose.study import SIMULATED_CAPTION, loso_study, plot_study

    pop = simulate_population(5, 12, seed=0)
    result = loso_study(pop, methods=("exact",), limits=(False,))
    assert result.source == "simulated" and result.to_dict()["source"] == "simulated"
    assert SIMULATED_CAPTION in result.table().splitlines()[0]
    assert SIMULATED_CAPTION in plot_study(result)[0].figure._suptitle.get_text()
    # measured data (no source column) carry no such caption
    measured = loso_study(pop.drop(columns="source"), methods=("exact",), limits=(False,))
    assert measured.source is None and SIMULATED_CAPTION not in measured.table()
    assert "simulated" not in plot_study(measured)[0].figure._suptitle.get_text()
    # through the command line and a CSV file
    status, _ = run(["study", population, "--method", "exact", "--limits", "off"], capsys)
    assert status == 0


# ---------------------------------------------------------------- linkage names


def test_linkage_names_select_pandas_columns():
    df = pd.DataFrame(np.zeros((3, REACH.dof + 1)), columns=["subject", *REACH.angle_names])
    assert df[REACH.angle_names].shape == (3, REACH.dof)
    assert list(df.loc[:, REACH.angle_names].columns) == list(REACH.angle_names)
    df[REACH.angle_names] = np.ones((3, REACH.dof))
    assert df[REACH.angle_names].to_numpy().sum() == 3 * REACH.dof
    points = pd.DataFrame(np.zeros((1, REACH.n_points)), columns=REACH.point_names)
    assert points[REACH.point_names].shape == (1, REACH.n_points)
    assert pd.DataFrame(columns=REACH.segment_names)[REACH.segment_names].shape == (0, REACH.n_segments)


def test_linkage_names_keep_their_tuple_behaviour():
    import copy
    import pickle

    names = REACH.angle_names
    as_tuple = tuple(names)
    assert names == as_tuple and names == list(as_tuple) and names != as_tuple[:-1]
    assert hash(names) == hash(as_tuple) and {names: 1}[as_tuple] == 1
    assert names.index("elbow_flexion") == REACH.dof - 1
    assert REACH.point_names[1:] == ("sternum", "shoulder", "elbow", "hand")
    assert tuple(REACH.point_names[1:]) + ("total",) == ("sternum", "shoulder", "elbow", "hand", "total")
    assert ("x",) + REACH.segment_names == ("x", "torso", "clavicle", "upper_arm", "forearm")
    assert len(REACH.angle_names + REACH.point_names + REACH.segment_names) == 7 + 5 + 4
    assert pickle.loads(pickle.dumps(names)) == names and copy.deepcopy(names) == names
    for change in (lambda n: n.append("x"), lambda n: n.__setitem__(0, "x"), lambda n: n.sort()):
        with pytest.raises(TypeError, match="read-only"):
            change(names)
    assert names == as_tuple


# ---------------------------------------------------------------- lazy submodules


def test_readme_attribute_paths_work_after_plain_import():
    import subprocess

    code = "import rectipose; rectipose.experiment.reproduce; rectipose.experiment.ISB_BIAS_SIGNS"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    assert "experiment" in dir(rectipose)


def test_cli_warnings_are_one_line_naming_the_command(monkeypatch, capsys):
    """A warning raised under a command prints as one line, not Python's file:line: source form."""
    import argparse
    import warnings

    from rectipose import cli

    def noisy(args):
        warnings.warn("the prior is singular\n   add a nugget", RuntimeWarning, stacklevel=1)
        return 0

    class Parser:
        def parse_args(self, argv):
            return argparse.Namespace(func=noisy, command="rectify-motion")

    monkeypatch.setattr(cli, "build_parser", lambda: Parser())
    assert cli.main([]) == 0
    expected = "rectipose rectify-motion: warning: the prior is singular add a nugget\n"
    assert capsys.readouterr().err == expected
    with warnings.catch_warnings(record=True) as seen:  # the handler is restored after the command
        warnings.simplefilter("always")
        warnings.warn("outside", UserWarning, stacklevel=1)
    assert [str(w.message) for w in seen] == ["outside"]
