"""The documentation builds with warnings as errors, its key pages exist, and its code runs.

The build (``python -m sphinx -W -b html docs <tmp>``) runs every gallery script, renders
the API reference from the docstrings and the CLI reference from the parser. It needs the
``docs`` extra and is skipped, with that reason, where Sphinx is not installed.
"""

import doctest
import importlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RST_WITH_CODE = sorted(p for p in DOCS.rglob("*.rst") if "_build" not in p.parts and ">>> " in p.read_text())


def _missing(*modules):
    return [m for m in modules if importlib.util.find_spec(m) is None]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    missing = _missing("sphinx", "pydata_sphinx_theme", "numpydoc", "sphinx_gallery", "matplotlib")
    if missing:
        pytest.skip(f"the docs extra is not installed (pip install '.[docs]'): missing {', '.join(missing)}")
    out = tmp_path_factory.mktemp("html")
    env = dict(os.environ, MPLBACKEND="Agg", RECTIPOSE_DOCS_INTERSPHINX="off")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            str(DOCS),
            str(out),
            "-d",
            str(tmp_path_factory.mktemp("doctrees")),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, f"sphinx -W failed:\n{proc.stderr[-6000:]}"
    return out


def test_build_succeeds_with_key_pages(site):
    """Warnings are errors, and the front page, a tutorial, the rectify API page and a gallery page exist."""
    for page in [
        "index.html",
        "tutorials/reproduce.html",
        "tutorials/tables.html",
        "reference/generated/rectipose.rectify.html",
        "auto_examples/index.html",
        "auto_examples/plot_stick_figures.html",
        "explanation/method.html",
    ]:
        assert (site / page).is_file(), page
    rectify_page = (site / "reference/generated/rectipose.rectify.html").read_text()
    assert "shape (..., dof)" in rectify_page and "Rectification" in rectify_page


def test_gallery_pages_have_figures(site):
    """Every gallery script ran during the build and its page shows at least one rendered figure."""
    scripts = sorted((ROOT / "examples" / "gallery").glob("plot_*.py"))
    assert len(scripts) >= 6
    for script in scripts:
        html = (site / "auto_examples" / f"{script.stem}.html").read_text()
        assert re.search(rf"images/sphx_glr_{script.stem}_\d+\.png", html), script.name
    for png in (site / "_images").glob("sphx_glr_*.png"):
        assert png.stat().st_size > 1000, png.name


def test_cli_reference_lists_every_subcommand(site):
    """The CLI page is generated from the parser: every subcommand has a section with its --help."""
    from rectipose.cli import build_parser

    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        from rectipose_docs import subcommands
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    html = (site / "reference" / "cli.html").read_text()
    names = list(subcommands(build_parser()))
    assert {"reproduce", "rectify", "study"} <= set(names)
    for name in names:
        assert f'id="cli-{name}"' in html, name
        assert f"usage: rectipose {name}" in html, name


def test_math_is_rendered_by_mathjax(site):
    """Pages with math load MathJax and keep the TeX for it."""
    html = (site / "explanation" / "method.html").read_text()
    assert "mathjax" in html.lower() and r"\Sigma" in html


def test_api_reference_covers_all():
    """Every name in the public modules' __all__ is in the API reference (numpy's deg2rad/rad2deg aside)."""
    text = (DOCS / "reference" / "api.rst").read_text()
    listed = set(re.findall(r"^   ([\w.]+)$", text, flags=re.M))
    missing = []
    for modname in [
        "rectipose",
        "rectipose.covariance",
        "rectipose.models",
        "rectipose.tables",
        "rectipose.io",
        "rectipose.predict",
        "rectipose.simulate",
        "rectipose.study",
        "rectipose.experiment",
    ]:
        if _missing("pandas") and modname in ("rectipose.tables", "rectipose.study", "rectipose.simulate"):
            continue
        module = importlib.import_module(modname)
        prefix = modname.removeprefix("rectipose").lstrip(".")
        for name in module.__all__:
            if modname == "rectipose" and name in ("deg2rad", "rad2deg", "covariance", "models"):
                continue
            full = f"{prefix}.{name}" if prefix else name
            if full not in listed and not (modname == "rectipose" and f"tables.{name}" in listed):
                missing.append(f"{modname}.{name}")
    assert not missing, f"not in docs/reference/api.rst: {missing}"


def test_environment_variables_documented():
    """Every RECTIPOSE_*/NUMBA_* variable the package reads is in the environment reference."""
    page = (DOCS / "reference" / "environment.rst").read_text()
    read = set()
    for path in (ROOT / "src" / "rectipose").rglob("*.py"):
        read |= set(re.findall(r"\b((?:RECTIPOSE|NUMBA)_[A-Z_]+[A-Z])\b", path.read_text()))
    assert read, "found no variables: the scan is broken"
    assert not sorted(v for v in read if f"``{v}``" not in page)


@pytest.mark.parametrize("path", RST_WITH_CODE, ids=lambda p: str(p.relative_to(DOCS)))
def test_rst_code_runs(path, monkeypatch):
    """The >>> blocks of the pages run and print what they say (from the repository root)."""
    needs_pandas = any(word in path.read_text() for word in ("pandas", "simulate_population", "_frame("))
    if needs_pandas and _missing("pandas"):
        pytest.skip("needs pandas (the tables extra)")
    if "import dask" in path.read_text() and _missing("dask", "pyarrow"):
        pytest.skip(f"needs {', '.join(_missing('dask', 'pyarrow'))} (the dask and parquet extras)")
    monkeypatch.chdir(ROOT)
    result = doctest.testfile(
        str(path), module_relative=False, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    )
    assert result.attempted > 0
    assert result.failed == 0


#: reST that shows through when a docstring's markup is not parsed (e.g. a free paragraph inside a
#: numpydoc Parameters/Attributes section is rendered as a definition's text, roles and all).
RAW_MARKUP = re.compile(r":(?:mod|func|class|meth|attr|data|obj|exc|math|ref|doc):`|``")


def test_api_pages_have_no_raw_markup(site):
    """No generated API page shows raw reST roles or double-backtick literals in its text."""
    pages = sorted((site / "reference" / "generated").glob("*.html"))
    assert pages
    leftovers = []
    for page in pages:
        html = page.read_text(encoding="utf-8")
        body = re.sub(r"<(script|style)\b.*?</\1>", "", html, flags=re.S)
        text = re.sub(r"<[^>]+>", "", body)
        for match in RAW_MARKUP.finditer(text):
            leftovers.append(f"{page.name}: ...{text[max(0, match.start() - 60) : match.end() + 20]!r}...")
    assert not leftovers, "\n".join(leftovers[:20])


def test_explanation_and_tutorial_show_gallery_figures(site):
    """The method page and the whole-body tutorial embed their gallery figures, and the images were copied."""
    for page, stem in [
        ("explanation/method.html", "plot_paper_vs_exact"),
        ("tutorials/whole_body.html", "plot_drive"),
    ]:
        html = (site / page).read_text(encoding="utf-8")
        found = re.findall(rf'<img[^>]+src="([^"]*sphx_glr_{stem}_001\.png)"', html)
        assert found, page
        assert (site / page).parent.joinpath(found[0]).resolve().is_file(), found[0]
