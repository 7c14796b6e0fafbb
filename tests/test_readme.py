"""Every code block of README.md runs, and so do the shell and TOML blocks of the docs pages in :data:`PAGES`.

README's Python blocks run in one namespace (later blocks use the names of earlier ones, as a
reader would), in a temporary directory holding a copy of ``examples/`` (the docs pages' Python is
``>>>`` doctests, run by tests/test_docs.py). Shell blocks (README's fenced ``bash`` blocks and the
pages' ``.. code-block:: bash``) run line by line (``\\`` continuations joined, comments dropped)
with ``bash`` in the same kind of directory, ``rectipose`` being this interpreter's command line; a
command may exit 0, or 1 when its summary says rows were flagged (the example table has
deliberately bad rows), never 2 (usage error), and never print a traceback. ``toml`` blocks must
load as models. The few lines that are not run are in :data:`SKIP`, each with its reason.
"""

import contextlib
import importlib.util
import io
import os
import re
import shlex
import shutil
import stat
import subprocess
import sys
import textwrap
import traceback
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

#: Docs pages whose shell and TOML blocks run as README's do (most of README's commands moved there).
PAGES = [
    ROOT / "docs" / page
    for page in (
        "tutorials/reproduce.rst",
        "tutorials/tables.rst",
        "howto/covariance.rst",
        "howto/study.rst",
        "howto/trees.rst",
        "reference/model_format.rst",
        "howto/motions.rst",
        "howto/model_files.rst",
        "howto/big_files.rst",
        "tutorials/whole_body.rst",
    )
]

#: Shell lines not run, by a substring of the line, with the reason.
SKIP = {
    "pip install": "installs packages (the fresh-venv check of the release does this)",
    "python -m pytest": "runs this test suite",
    "--trials 100000": "slow: 600,000 rectifications (8-30 s)",
    "benchmarks/bench_rectify.py": "slow: the benchmark",
    "rectify big.parquet": "needs the 10-million-row file the page measures (not in examples/)",
}

#: What the summary line of a run with flagged rows (exit status 1) says.
FLAGGED = re.compile(r"\d+ failed|not solved|did not converge")

#: Optional modules whose absence skips the blocks or lines that need them.
NEEDS = {"matplotlib": ("--plot", "rectipose.plot", "plot_"), "pyarrow": (".parquet", ".pq")}


def rst_blocks(path, language):
    """``[(line number, code)]`` of the ``.. code-block:: language`` directives of an .rst page."""
    lines = path.read_text(encoding="utf-8").splitlines()
    found = []
    for number, line in enumerate(lines, 1):
        directive = re.match(r"^(\s*)\.\. code-block:: (\w+)\s*$", line)
        if not directive or directive.group(2) != language:
            continue
        indent, body, start = len(directive.group(1)), [], None
        for offset, text in enumerate(lines[number:], number + 1):
            if text.strip() and len(text) - len(text.lstrip()) <= indent:
                break
            if start is None and (not text.strip() or text.lstrip().startswith(":")):
                continue  # the blank line and options after the directive
            start = start or offset - 1
            body.append(text)
        found.append((start or number, textwrap.dedent("\n".join(body)).strip("\n")))
    return found


def sources(language):
    """``[(where, line number, code)]``: README's fenced blocks of ``language``, then the pages'."""
    found = [("README.md", number, code) for number, code in blocks(language)]
    for page in PAGES:
        where = str(page.relative_to(ROOT))
        found += [(where, number, code) for number, code in rst_blocks(page, language)]
    return found


def blocks(language):
    """``[(line number, code)]`` of the fenced blocks of ``language`` in README.md."""
    found, current, start = [], None, 0
    for number, line in enumerate(README.read_text(encoding="utf-8").splitlines(), 1):
        fence = re.match(r"^```(\w*)\s*$", line)
        if fence and current is None:
            current, start, lang = [], number, fence.group(1)
        elif fence and current is not None:
            if lang == language:
                found.append((start, "\n".join(current)))
            current = None
        elif current is not None:
            current.append(line)
    assert current is None, "README.md has an unclosed code block"
    return found


def shell_lines():
    """``[(where, line number, command)]`` of every shell block, continuations joined, comments dropped."""
    lines = []
    for where, start, code in sources("bash"):
        pending, first = "", 0
        for offset, raw in enumerate(code.splitlines(), 1):
            text = re.sub(r"\s+#.*$", "", raw).strip() if not raw.lstrip().startswith("#") else ""
            if not text and not pending:
                continue
            first = first or start + offset
            if text.endswith("\\"):
                pending += text[:-1] + " "
                continue
            lines.append((where, first, pending + text))
            pending, first = "", 0
    return lines


def missing_extra(text):
    """The optional module that ``text`` needs and that is not installed, else ``None``."""
    for module, marks in NEEDS.items():
        if any(m in text for m in marks) and importlib.util.find_spec(module) is None:
            return module
    return None


def run_line(line, cwd):
    """Run one shell line: ``(exit status, stderr)``.

    A plain ``rectipose ...`` command (no pipe, redirection or stdin/stdout table) runs in this
    process through :func:`rectipose.cli.main`, which is what the console script calls (it saves
    an interpreter start per line); any other line runs with ``bash``.
    """
    args = shlex.split(line)
    if args[0] == "rectipose" and not set(args) & {"|", ">", "<", "&&", ";", "-"}:
        from rectipose.cli import main

        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = main(args[1:])
            except SystemExit as exc:  # argparse
                status = exc.code
            except BaseException:
                traceback.print_exc()
                status = -1
        return status, err.getvalue()
    command = ["bash", "-c", f"set -o pipefail; {line}"]
    run = subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=120)
    return run.returncode, run.stderr


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A temporary directory with the repository's examples and a ``rectipose`` command on PATH."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    bindir = tmp_path / ".bin"
    bindir.mkdir()
    shim = bindir / "rectipose"
    main = "import sys; from rectipose.cli import main; sys.exit(main())"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -c "{main}" "$@"\n')
    shim.chmod(shim.stat().st_mode | stat.S_IEXEC)
    src = str(ROOT / "src")
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [src, os.environ.get("PYTHONPATH")])))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_readme_has_code_blocks():
    assert len(blocks("python")) >= 1 and len(shell_lines()) >= 12
    assert {where for where, _, _ in shell_lines()} >= {"README.md", "docs/tutorials/tables.rst"}


def test_python_blocks_run_in_order(workdir):
    namespace = {"__name__": "__readme__"}
    for start, code in blocks("python"):
        need = missing_extra(code)
        if need:
            continue  # e.g. the figure block without matplotlib
        try:
            exec(compile(code, f"README.md:{start}", "exec"), namespace)
        except Exception as exc:  # pragma: no cover - the failure message is the point
            pytest.fail(f"README.md python block at line {start} fails: {type(exc).__name__}: {exc}")
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


def test_shell_commands_run(workdir):
    ran = 0
    for page, number, line in shell_lines():
        if "rectipose" not in line or any(key in line for key in SKIP) or missing_extra(line):
            continue
        status, stderr = run_line(line, workdir)
        where = f"{page}:{number}: {line}\n{stderr[-2000:]}"
        assert "Traceback" not in stderr, where
        # 1 only for rows or trials that were flagged, as the summary line says
        assert status == 0 or (status == 1 and FLAGGED.search(stderr)), where
        ran += 1
    assert ran >= 12


def test_toml_blocks_load_as_models(workdir):
    from rectipose.models import load_model

    found = sources("toml")
    assert found, "no toml blocks: the scan is broken"
    for where, start, code in found:
        path = workdir / f"{Path(where).stem}_{start}.toml"
        path.write_text(code, encoding="utf-8")
        load_model(str(path))


def test_skip_list_is_used():
    """Every skipped line still exists in the README or a page (a stale entry would hide nothing)."""
    text = "\n".join(p.read_text(encoding="utf-8") for p in [README, *PAGES])
    for key in SKIP:
        assert key in text, f"SKIP entry {key!r} matches no README line"


def test_attribute_paths_in_the_readme_exist_after_a_plain_import():
    """Every ``rectipose.a.b`` written in the README resolves after ``import rectipose``."""
    names = sorted(set(re.findall(r"\brectipose(?:\.[A-Za-z_]\w*)+", README.read_text(encoding="utf-8"))))
    code = (
        "import rectipose, sys\n"
        f"for name in {names!r}:\n"
        "    obj = rectipose\n"
        "    for part in name.split('.')[1:]:\n"
        "        obj = getattr(obj, part)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_attribute_paths_in_the_docs_pages_exist():
    """Every ``rectipose.a.b`` written in a docs page names something (a module imported as needed)."""
    built = {"_build", "generated"}  # Sphinx's output and autosummary's generated stubs
    pages = sorted(p for p in (ROOT / "docs").rglob("*.rst") if not built & set(p.parts))
    text = "\n".join(p.read_text(encoding="utf-8") for p in pages)
    names = sorted(set(re.findall(r"\brectipose(?:\.[A-Za-z_]\w*)+", text)))
    assert len(names) > 20, names
    code = (
        "import importlib, rectipose\n"
        f"for name in {names!r}:\n"
        "    parts = name.split('.')\n"
        "    for cut in range(len(parts), 0, -1):\n"
        "        try:\n"
        "            obj = importlib.import_module('.'.join(parts[:cut]))\n"
        "        except ImportError:\n"
        "            continue\n"
        "        break\n"
        "    for part in parts[cut:]:\n"
        "        obj = getattr(obj, part)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
