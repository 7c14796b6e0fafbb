"""The real command line (subprocesses): rectipose rectify / forward / fit / models."""

import os
import pty
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from rectipose.models import seated_reach

REACH = seated_reach()
SD = "1,1,2,2,2,3,3"
CLI = "import sys; from rectipose.cli import main; sys.exit(main())"


def cli(*args, stdin=None, cwd=None, **kw):
    """Run ``rectipose ARGS`` in a fresh interpreter (exactly what the console script runs)."""
    return subprocess.run(
        [sys.executable, "-c", CLI, *map(str, args)],
        input=stdin,
        capture_output=True,
        text=True,
        cwd=cwd,
        **kw,
    )


def reach_table(n, seed=0):
    """n seated-reach predictions (degrees) with reachable hand targets and per-row lengths."""
    rng = np.random.default_rng(seed)
    base = np.array([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])
    true = base + rng.normal(0.0, [5, 2, 4, 10, 8, 10, 15], size=(n, 7))
    lens = REACH.lengths * rng.uniform(0.9, 1.1, size=(n, 1))
    hand = REACH.forward(np.deg2rad(true), lens)[:, -1]
    pred = true + rng.normal(0.0, [1, 1, 2, 2, 2, 3, 3], size=(n, 7))
    df = pd.DataFrame({"subject": [f"S{i:02d}" for i in range(n)]})
    df[list(REACH.angle_names)] = pred
    df[list(REACH.segment_names)] = lens
    df[["hand_target_x", "hand_target_y", "hand_target_z"]] = hand
    return df


@pytest.fixture
def table(tmp_path):
    path = tmp_path / "in.csv"
    reach_table(8).to_csv(path, index=False)
    return path


def assert_usage_error(run, message, *outputs):
    """Exit 2, one line on stderr containing ``message``, no traceback, no output file."""
    assert run.returncode == 2, run.stderr
    assert message in run.stderr, run.stderr
    assert "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    for out in outputs:
        assert not os.path.exists(out)
        assert not [p for p in os.listdir(os.path.dirname(out)) if p.endswith(".tmp")]


def test_rectify_all_solved_exits_0_with_summary(table, tmp_path):
    """Every row solved: exit 0, every input column then the new ones, a one-line summary, no bar."""
    out = tmp_path / "out.csv"
    run = cli("rectify", table, "-o", out, "--model", "seated-reach", "--sd", SD)
    assert run.returncode == 0, run.stderr
    assert run.stderr.startswith("rectipose rectify: 8 rows, 8 solved; worst residual of solved rows ")
    assert run.stderr.endswith(" mm\n") and "\r" not in run.stderr  # not a TTY: no progress bar
    df, res = pd.read_csv(table), pd.read_csv(out)
    assert list(res.columns[: df.shape[1]]) == list(df.columns)
    pd.testing.assert_frame_equal(res[df.columns], df)
    diag = ["converged", "iterations", "residual_mm", "mahalanobis", "status"]
    assert list(res.columns[-7:]) == diag + ["outside_limits", "rectified_outside_limits"]
    assert (res["status"] == "ok").all()
    np.testing.assert_allclose(res[["hand_x", "hand_y", "hand_z"]], df.iloc[:, -3:], atol=1e-6)
    quiet = cli("rectify", table, "-o", tmp_path / "q.csv", "-m", "seated-reach", "--sd", SD, "-q")
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_stdin_stdout_and_console_script(table, tmp_path):
    """``-`` reads CSV from stdin and writes CSV to stdout; the installed script behaves the same."""
    out = tmp_path / "out.csv"
    cli("rectify", table, "-o", out, "-m", "seated-reach", "-q")
    run = cli("rectify", "-", "-m", "seated-reach", "-q", stdin=table.read_text())
    assert run.returncode == 0, run.stderr
    assert run.stdout == out.read_text()
    script = shutil.which("rectipose")
    if script is None:
        pytest.skip("rectipose console script not on PATH")
    run = subprocess.run(
        [script, "rectify", table, "-m", "seated-reach", "-q"], capture_output=True, text=True
    )
    assert run.returncode == 0 and run.stdout == out.read_text()


def test_failed_rows_exit_1_and_every_row_is_written(tmp_path):
    """Rows that cannot be solved are kept in order and flagged; the others are exactly as when
    they are rectified alone; exit 1 with the failures counted by reason."""
    df = reach_table(8)
    df.loc[2, "elbow_flexion"] = np.nan
    df.loc[5, "hand_target_x"] = 5000.0
    df.to_csv(tmp_path / "in.csv", index=False)
    good = [0, 1, 3, 4, 6, 7]
    df.loc[good].to_csv(tmp_path / "good.csv", index=False)
    run = cli("rectify", tmp_path / "in.csv", "-o", tmp_path / "out.csv", "-m", "seated-reach", "--sd", SD)
    assert run.returncode == 1, run.stderr
    assert "8 rows, 6 solved, 2 failed (missing value: 1, out of reach: 1)" in run.stderr
    cli("rectify", tmp_path / "good.csv", "-o", tmp_path / "ref.csv", "-m", "seated-reach", "--sd", SD)
    res, ref = pd.read_csv(tmp_path / "out.csv"), pd.read_csv(tmp_path / "ref.csv")
    assert res["subject"].tolist() == df["subject"].tolist()
    assert res["status"].tolist() == ["ok", "ok", "missing value", "ok", "ok", "out of reach", "ok", "ok"]
    pd.testing.assert_frame_equal(res.loc[good].reset_index(drop=True), ref, check_exact=True)


def test_negative_length_row_is_written_and_flagged(tmp_path):
    """A negative or -inf length: that row kept and flagged "invalid length", exit 1, others solved."""
    df = reach_table(5)
    df.loc[1, "forearm"] = -df.loc[1, "forearm"]
    df.loc[3, "upper_arm"] = -np.inf
    df.to_csv(tmp_path / "in.csv", index=False)
    run = cli("rectify", tmp_path / "in.csv", "-o", tmp_path / "out.csv", "-m", "seated-reach", "--sd", SD)
    assert run.returncode == 1, run.stderr
    assert "5 rows, 3 solved, 2 failed (invalid length: 2)" in run.stderr and "Traceback" not in run.stderr
    res = pd.read_csv(tmp_path / "out.csv")
    assert res["status"].tolist() == ["ok", "invalid length", "ok", "invalid length", "ok"]
    assert res.loc[[1, 3], "hand_x"].isna().all()
    np.testing.assert_array_equal(res.loc[1, [f"{a}_rectified" for a in REACH.angle_names]].to_numpy(float),
                                  df.loc[1, list(REACH.angle_names)].to_numpy(float))  # fmt: skip
    fwd = cli("forward", tmp_path / "in.csv", "-o", tmp_path / "fwd.csv", "-m", "seated-reach")
    assert fwd.returncode == 1 and "invalid length: 2" in fwd.stderr, fwd.stderr
    assert pd.read_csv(tmp_path / "fwd.csv").loc[[1, 3], "hand_x"].isna().all()


@pytest.mark.parametrize(
    ("column", "values", "what"),
    [
        ("elbow_flexion", [True, False, True], "booleans"),
        ("elbow_flexion", pd.to_datetime(["2020-01-01", "2020-01-02", None]), "dates/times"),
        ("forearm", pd.to_timedelta([1, 2, 3], unit="s"), "time deltas"),
        ("hand_target_x", [True, False, True], "booleans"),
    ],
)
def test_typed_parquet_column_of_non_numbers_is_a_column_error(tmp_path, column, values, what):
    """A bool/timestamp/duration Parquet column taken as angles, lengths or targets: one line naming it."""
    pytest.importorskip("pyarrow")
    df = reach_table(3)
    df[column] = values
    df.to_parquet(tmp_path / "in.parquet", index=False)
    out = tmp_path / "out.csv"
    run = cli("rectify", tmp_path / "in.parquet", "-o", out, "-m", "seated-reach")
    assert_usage_error(run, f"Expected numbers in column {column!r}, got {what}", out)


def test_nullable_parquet_columns_keep_working(tmp_path):
    """Int64/Float64 (nullable) columns are numbers; their NA is a missing value, its row flagged."""
    pytest.importorskip("pyarrow")
    df = reach_table(3)
    df["elbow_flexion"] = pd.array([60.0, None, 70.0], dtype="Float64")
    df["upper_arm"] = pd.array(df["upper_arm"].round().astype(int), dtype="Int64")
    df.to_parquet(tmp_path / "in.parquet", index=False)
    run = cli("rectify", tmp_path / "in.parquet", "-o", tmp_path / "out.csv", "-m", "seated-reach")
    assert run.returncode == 1, run.stderr
    assert pd.read_csv(tmp_path / "out.csv")["status"].tolist() == ["ok", "missing value", "ok"]


def test_unit_mistakes_get_a_one_line_warning_each(tmp_path):
    """Degrees read as radians, lengths or targets in metres: a warning line; a sound table gets none."""
    df = reach_table(6)
    df.to_csv(tmp_path / "deg.csv", index=False)
    run = cli("rectify", tmp_path / "deg.csv", "-o", tmp_path / "o1.csv", "-m", "seated-reach", "--radians")
    outside = int(pd.read_csv(tmp_path / "o1.csv")["outside_limits"].sum())
    assert outside > 0
    expected = f"warning: {outside} of 6 predictions outside the range of motion: are the angles in degrees?"
    assert expected in run.stderr, run.stderr
    metres = df.copy()
    metres[list(REACH.segment_names)] /= 1000.0
    metres[["hand_target_x", "hand_target_y", "hand_target_z"]] /= 1000.0
    metres.to_csv(tmp_path / "m.csv", index=False)
    run = cli("rectify", tmp_path / "m.csv", "-o", tmp_path / "o2.csv", "-m", "seated-reach")
    assert "every segment length is below 1/100 of the model's: are the lengths in metres?" in run.stderr
    targets_only = df.drop(columns=list(REACH.segment_names))
    targets_only[["hand_target_x", "hand_target_y", "hand_target_z"]] /= 1000.0
    targets_only.to_csv(tmp_path / "t.csv", index=False)
    run = cli("rectify", tmp_path / "t.csv", "-o", tmp_path / "o3.csv", "-m", "seated-reach")
    assert "are the targets in metres? (the model is in mm)" in run.stderr, run.stderr
    sound = cli("rectify", tmp_path / "deg.csv", "-o", tmp_path / "o4.csv", "-m", "seated-reach")
    assert "warning" not in sound.stderr and sound.returncode == 0, sound.stderr
    assert not pd.read_csv(tmp_path / "o4.csv")["outside_limits"].any()


BAD_MODELS = ["segment = 5\n", 'dim = 2.7\n[[segment]]\nname = "a"\npoint = "b"\nlength = 1\n']
BAD_MODELS += ['[[segment]]\nname = "a"\npoint = "b"\nlength = [1, 2]\n']


@pytest.mark.parametrize("bad", BAD_MODELS)
def test_bad_model_file_is_a_usage_error(tmp_path, table, bad):
    """`models bad.toml` and `rectify --model bad.toml`: exit 2, one line, no traceback."""
    (tmp_path / "bad.toml").write_text(bad)
    assert_usage_error(cli("models", tmp_path / "bad.toml"), "bad.toml")
    out = tmp_path / "out.csv"
    assert_usage_error(cli("rectify", table, "-o", out, "--model", tmp_path / "bad.toml"), "bad.toml", out)


def test_model_file_with_unknown_suffix_says_it_was_read_as_toml(tmp_path, table):
    """`--model m.yaml` (not TOML): the one-line error says why TOML, and lists the known suffixes."""
    model = tmp_path / "m.yaml"
    model.write_text("name: arm\nsegments:\n  - upper_arm\n")
    out = tmp_path / "out.csv"
    run = cli("rectify", table, "-o", out, "--model", model)
    assert_usage_error(run, "Invalid TOML in model file", out)
    note = "no known suffix, so it was read as TOML; known suffixes: .toml .urdf .xml .mjcf .bvh"
    assert note in run.stderr
    # a valid TOML model under another suffix still loads (backward compatibility)
    good = tmp_path / "arm.model"
    good.write_text('[[segment]]\nname = "a"\npoint = "b"\nlength = 300\n')
    assert cli("models", good).returncode == 0
    # a .toml file that does not parse: no suffix note (it was read as TOML because it says so)
    (tmp_path / "bad.toml").write_text("name: arm\n")
    run = cli("models", tmp_path / "bad.toml")
    assert run.returncode == 2 and "Invalid TOML" in run.stderr and "known suffix" not in run.stderr


def test_non_numeric_cell_is_named_and_good_rows_still_written(tmp_path):
    """A non-numeric cell: one error line naming value, column and row; its row flagged; exit 1."""
    text = reach_table(4).to_csv(index=False).splitlines()
    cells = text[2].split(",")
    cells[4] = "4O.5"  # shoulder_flexion of row 2, a letter O for a zero
    text[2] = ",".join(cells)
    (tmp_path / "in.csv").write_text("\n".join(text) + "\n")
    run = cli("rectify", tmp_path / "in.csv", "-o", tmp_path / "out.csv", "-m", "seated-reach")
    assert run.returncode == 1
    assert (
        "rectipose rectify: warning: non-numeric value '4O.5' in column 'shoulder_flexion' at row 2;"
        in run.stderr
    )
    assert "Traceback" not in run.stderr
    res = pd.read_csv(tmp_path / "out.csv", dtype={"shoulder_flexion": str})
    assert res["status"].tolist() == ["ok", "non-numeric value", "ok", "ok"]
    assert res.loc[1, "shoulder_flexion"] == "4O.5"
    assert res.loc[[0, 2, 3], "converged"].all()


def test_missing_input_file(tmp_path):
    """A missing input file: exit 2, one line naming it, nothing written."""
    out = tmp_path / "out.csv"
    run = cli("rectify", tmp_path / "nope.csv", "-o", out, "-m", "seated-reach")
    assert_usage_error(run, f"rectipose rectify: error: Input file '{tmp_path / 'nope.csv'}' not found", out)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "elbow_flexion",
            "elbow_flexon",
            "Missing column 'elbow_flexion' (angle of model 'seated-reach', degrees); did you mean "
            "'elbow_flexon'?",
        ),
        ("hand_target_z", "hand_target_Z", "Unexpected column 'hand_target_Z': target columns of point"),
    ],
)
def test_misspelt_column_names_closest_match(tmp_path, old, new, message):
    """A missing or misspelt column: exit 2, the expected column and the closest one, nothing written."""
    reach_table(3).rename(columns={old: new}).to_csv(tmp_path / "in.csv", index=False)
    out = tmp_path / "out.csv"
    run = cli("rectify", tmp_path / "in.csv", "-o", out, "-m", "seated-reach")
    assert_usage_error(run, message, out)
    if old == "hand_target_z":
        assert "did you mean 'hand_target_z'?" in run.stderr  # (absent, it would leave z free)


def test_no_target_columns_names_a_misspelt_one(tmp_path):
    """No point has target columns: exit 2, the expected names and the column that looks misspelt."""
    df = reach_table(3).drop(columns=["hand_target_y", "hand_target_z"])
    df.rename(columns={"hand_target_x": "hand_tagret_x"}).to_csv(tmp_path / "in.csv", index=False)
    out = tmp_path / "out.parquet"
    run = cli("rectify", tmp_path / "in.csv", "-o", out, "-m", "seated-reach")
    assert_usage_error(run, "column 'hand_tagret_x' looks like a misspelt 'hand_target_x'", out)


def _cov_file(path, matrix, header=None):
    header = list(REACH.angle_names) if header is None else header
    lines = [",".join(header)] + [",".join(str(v) for v in row) for row in matrix]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("asymmetric", "Expected the matrix to be symmetric"),
        ("indefinite", "Expected the matrix to be positive semi-definite"),
        ("missing angle", "Expected a column for every angle, got none for ['elbow_flexion']"),
        ("misspelt", "Unknown angle 'elbow_flex': valid names are"),
        ("non-numeric", "Expected numbers, got 'x' in row 1, column 'torso_flexion'"),
        ("not square", "Expected a square 7 x 7 matrix, got 6 rows"),
    ],
)
def test_invalid_covariance_file(table, tmp_path, case, message):
    """A covariance file that is not a valid covariance: exit 2, why, nothing written."""
    cov = np.diag(np.array([1, 1, 2, 2, 2, 3, 3.0]) ** 2).astype(object)
    header = None
    if case == "asymmetric":
        cov[0, 1] = 0.9
    elif case == "indefinite":
        cov[0, 1] = cov[1, 0] = 5.0
    elif case == "missing angle":
        cov, header = cov[:6, :6], list(REACH.angle_names[:6])
    elif case == "misspelt":
        header = list(REACH.angle_names[:6]) + ["elbow_flex"]
    elif case == "non-numeric":
        cov[0, 0] = "x"
    elif case == "not square":
        cov = cov[:6]
    path = _cov_file(tmp_path / "cov.csv", cov, header)
    out = tmp_path / "out.csv"
    run = cli("rectify", table, "-o", out, "-m", "seated-reach", "--cov", path)
    assert_usage_error(run, f"error: Invalid covariance file '{path}': {message}", out)


def test_cov_file_in_degrees_equals_sd(table, tmp_path):
    """--cov with diag(sd^2) in degrees^2 gives the same numbers as --sd."""
    sd = np.array([1, 1, 2, 2, 2, 3, 3.0])
    path = _cov_file(tmp_path / "cov.csv", np.diag(sd**2))
    a = cli("rectify", table, "-o", tmp_path / "a.csv", "-m", "seated-reach", "--cov", path)
    b = cli("rectify", table, "-o", tmp_path / "b.csv", "-m", "seated-reach", "--sd", SD)
    assert a.returncode == b.returncode == 0
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "a.csv"), pd.read_csv(tmp_path / "b.csv"))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["-m", "seated_reach"],
            "Unknown model 'seated_reach': valid models are the built-in 'seated-reach'",
        ),
        (["-m", "seated-reach", "--sd", "1,2"], "Expected sd as one value or 7 values"),
        (["-m", "seated-reach", "--sd", "torso=1"], "Expected an sd for every angle"),
        (["-m", "seated-reach", "--lengths", "300"], "Expected 4 lengths (one per segment"),
        (["-m", "planar:300,abc"], "Expected model 'planar:L1,L2,...' with numeric segment lengths"),
        (["-m", "nope.toml"], "Model file 'nope.toml' not found"),
    ],
)
def test_bad_options_are_usage_errors(table, tmp_path, args, message):
    """Bad --model/--sd/--lengths: exit 2 with the reason, nothing written."""
    out = tmp_path / "out.csv"
    assert_usage_error(cli("rectify", table, "-o", out, *args), message, out)


def test_bad_paths_are_usage_errors(table, tmp_path):
    """Same input and output, unknown extensions, missing output directory: exit 2."""
    assert_usage_error(
        cli("rectify", table, "-o", table, "-m", "seated-reach"),
        "Expected an output file other than the input",
    )
    out = tmp_path / "out.xlsx"
    assert_usage_error(
        cli("rectify", table, "-o", out, "-m", "seated-reach"),
        "Expected an output file ending in .csv, .csv.gz, .parquet, .pq, .mot, .trc (or '-'",
        out,
    )
    assert_usage_error(  # forward writes marker (.trc) files, not .mot
        cli("forward", table, "-o", out, "-m", "seated-reach"),
        "Expected an output file ending in .csv, .csv.gz, .parquet, .pq, .trc (or '-'",
        out,
    )
    # argparse's own errors are one line too (no usage block)
    assert_usage_error(
        cli("rectify", table, "-o", tmp_path / "o.csv", "-m", "seated-reach", "--tol", "-1"),
        "rectipose rectify: error: argument --tol: expected a positive number, got '-1'",
        tmp_path / "o.csv",
    )
    assert_usage_error(
        cli("rectify", tmp_path / "in.txt", "-m", "seated-reach"), "Expected an input file ending in .csv"
    )
    assert_usage_error(
        cli("rectify", table, "-o", tmp_path / "no" / "out.csv", "-m", "seated-reach"),
        "Expected an existing directory for output",
    )
    run = cli("rectify", table)  # argparse: --model is required
    assert run.returncode == 2 and "--model" in run.stderr


def test_parquet_radians_forward_fit_forward(tmp_path):
    """forward then fit then forward through the CLI (Parquet, radians) reproduces the points."""
    df = reach_table(6).drop(columns=["hand_target_x", "hand_target_y", "hand_target_z"])
    df[list(REACH.angle_names)] = np.deg2rad(df[list(REACH.angle_names)])
    df.to_parquet(tmp_path / "angles.parquet", index=False)
    model = ["-m", "seated-reach", "--radians"]
    run = cli("forward", tmp_path / "angles.parquet", "-o", tmp_path / "pts.parquet", *model)
    assert run.returncode == 0 and "6 rows, 6 computed" in run.stderr
    pts = pd.read_parquet(tmp_path / "pts.parquet")
    cols = [f"{p}_{ax}" for p in REACH.point_names for ax in "xyz"]
    np.testing.assert_allclose(
        pts[cols].to_numpy(),
        REACH.forward(df[list(REACH.angle_names)], df[list(REACH.segment_names)]).reshape(6, -1),
    )
    pts[["subject"] + cols].to_parquet(tmp_path / "only_pts.parquet", index=False)
    run = cli(
        "fit", tmp_path / "only_pts.parquet", "-o", tmp_path / "fit.csv", "-m", "seated-reach", "--radians"
    )
    assert run.returncode == 0, run.stderr
    assert "6 rows, 6 fitted; worst misfit of fitted rows" in run.stderr
    run = cli(
        "forward", tmp_path / "fit.csv", "-o", tmp_path / "again.csv", "-m", "seated-reach", "--radians"
    )
    assert run.returncode == 2 and "Output column 'asis_x' already exists" in run.stderr
    run = cli("forward", tmp_path / "fit.csv", "-o", tmp_path / "again.csv", *model, "--replace")
    assert run.returncode == 0, run.stderr
    again = pd.read_csv(tmp_path / "again.csv")
    np.testing.assert_allclose(again[cols].to_numpy(), pts[cols].to_numpy(), atol=1e-6 * REACH.scale)
    np.testing.assert_allclose(again[list(REACH.segment_names)], df[list(REACH.segment_names)], rtol=1e-9)


def test_models_lists_builtins_and_describes_specs(tmp_path):
    """`rectipose models` lists the built-in models with angles, points and segments."""
    run = cli("models")
    assert run.returncode == 0
    assert "seated-reach" in run.stdout
    for name in REACH.angle_names + REACH.point_names + REACH.segment_names:
        assert name in run.stdout
    assert "hand_target_x, hand_target_y, hand_target_z" in run.stdout
    run = cli(
        "models", "planar:300,250", os.path.join(os.path.dirname(__file__), "..", "examples", "planar3.toml")
    )
    assert run.returncode == 0
    assert "s1=300 (q1), s2=250 (q2)" in run.stdout and "fingertip_target_x, fingertip_target_y" in run.stdout
    assert_usage_error(cli("models", "nope"), "Unknown model 'nope'")


def test_help_documents_columns_and_exit_codes():
    """`rectipose rectify --help` states the column conventions, units and exit status."""
    run = cli("rectify", "--help")
    assert run.returncode == 0
    for text in ("<point>_target_x", "<angle>_rectified", "degrees", "exit status", "2 usage error", "--sd"):
        assert text in run.stdout


def test_progress_bar_on_a_terminal_only(table, tmp_path):
    """On a TTY stderr a progress bar is drawn (carriage returns); --quiet suppresses it."""
    outputs = {}
    for flag in ("", "--quiet"):
        master, slave = pty.openpty()
        args = ["rectify", table, "-o", tmp_path / f"o{flag}.csv", "-m", "seated-reach", "--chunksize", "2"]
        args += [flag] if flag else []
        run = subprocess.run(
            [sys.executable, "-c", CLI, *map(str, args)], stderr=slave, stdout=subprocess.DEVNULL
        )
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
        os.close(master)
        assert run.returncode == 0
        outputs[flag] = b"".join(chunks).decode()
    assert "rows" in outputs[""] and "\r" in outputs[""]
    assert outputs["--quiet"] == ""


def test_closed_stdout_pipe_ends_quietly(tmp_path):
    """A reader that stops early (`| head`) ends the run without a traceback (status 141, as SIGPIPE)."""
    rng = np.random.default_rng(1)
    pd.DataFrame(rng.uniform(-90, 90, size=(20_000, 2)), columns=["q1", "q2"]).to_csv(tmp_path / "in.csv")
    args = ["forward", str(tmp_path / "in.csv"), "-m", "planar:1,1", "--chunksize", "500"]
    pipe = subprocess.PIPE
    proc = subprocess.Popen([sys.executable, "-c", CLI, *args], stdout=pipe, stderr=pipe)
    assert proc.stdout.readline().startswith(b",q1,q2,p0_x")
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait() == 141 and "Traceback" not in err and "Exception" not in err, err
