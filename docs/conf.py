"""Sphinx configuration of the rectipose documentation.

Build (warnings are errors): ``python -m sphinx -W -b html docs docs/_build/html``.

Environment switches (all optional):

``RECTIPOSE_DOCS_INTERSPHINX``
    ``auto`` (default): link to the NumPy, SciPy, pandas, Matplotlib and Python
    docs whose inventory is reachable (a local copy in ``RECTIPOSE_DOCS_INVENTORIES``
    or the project's site, probed with a short timeout); projects that are not
    reachable are left out, so an offline build passes with ``-W`` and those
    names stay plain text. ``on``: require every inventory (a failed fetch is a
    warning, hence an error under ``-W``); for a published build. ``off``: none.
``RECTIPOSE_DOCS_INVENTORIES``
    A directory of saved inventories named ``<project>-objects.inv``
    (``numpy-objects.inv``, ...), tried after the project's site.
``RECTIPOSE_DOCS_MATHJAX``
    A local MathJax distribution (a directory holding ``tex-mml-chtml.js``,
    e.g. ``npm install mathjax@4`` then ``node_modules/mathjax``) copied into the
    site, for reading the built pages without internet access. Default: MathJax
    from its CDN, which any reader online gets.
"""

from __future__ import annotations

import os
import sys
import urllib.request
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE / "_ext"))
if (ROOT / "src" / "rectipose").is_dir():
    # document this checkout's package, not whatever rectipose is installed
    sys.path.insert(0, str(ROOT / "src"))
os.environ.setdefault("MPLBACKEND", "Agg")

import rectipose  # noqa: E402

project = "rectipose"
author = "rectipose developers"
copyright = "rectipose developers"  # noqa: A001
version = release = rectipose.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "rectipose_docs",
]

exclude_patterns = ["_build", "auto_examples/*.ipynb", "auto_examples/*.py", "**/*.zip"]
templates_path = ["_templates"]
default_role = "py:obj"
smartquotes = False  # keep "(..., dof)" and quotes in shapes and code-like text as written

# -- API reference ---------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "inherited-members": False}
autodoc_typehints = "none"  # the numpydoc Parameters sections carry types and shapes
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# numpydoc's validation is not run: the docstrings document shapes, units and
# behaviour, but several public helpers lack a Returns or Parameters section
# (listed in docs/README.md); checks would make the build fail on them.
numpydoc_validation_checks: set[str] = set()

# -- Gallery -----------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples" / "gallery"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "reference_url": {"rectipose": None},
    "backreferences_dir": None,
    "matplotlib_animations": False,
    "show_memory": False,
    "abort_on_example_error": True,
    "image_scrapers": ("matplotlib",),
}
warnings.filterwarnings("ignore", category=UserWarning, message="Matplotlib is currently using agg")

# -- Intersphinx (see the module docstring) --------------------------------------
_INTERSPHINX = {
    "python": "https://docs.python.org/3/",
    "numpy": "https://numpy.org/doc/stable/",
    "scipy": "https://docs.scipy.org/doc/scipy/",
    "pandas": "https://pandas.pydata.org/docs/",
    "matplotlib": "https://matplotlib.org/stable/",
}
intersphinx_timeout = 5
intersphinx_skipped: list[str] = []  # read by rectipose_docs to say what was left out


def _reachable(url: str, timeout: float = 3.0) -> bool:
    try:
        request = urllib.request.Request(url, method="HEAD")
        with urllib.request.urlopen(request, timeout=timeout):
            return True
    except Exception:
        return False


def _intersphinx_mapping() -> dict:
    mode = os.environ.get("RECTIPOSE_DOCS_INTERSPHINX", "auto").strip().lower()
    if mode not in {"auto", "on", "off"}:
        raise ValueError(f"Expected RECTIPOSE_DOCS_INTERSPHINX to be auto, on or off, got {mode!r}")
    if mode == "off":
        intersphinx_skipped.extend(_INTERSPHINX)
        return {}
    saved = os.environ.get("RECTIPOSE_DOCS_INVENTORIES")
    mapping = {}
    for name, url in _INTERSPHINX.items():
        local = Path(saved, f"{name}-objects.inv") if saved else None
        locations: tuple = (None, str(local)) if local is not None and local.is_file() else (None,)
        if mode == "auto" and len(locations) == 1 and not _reachable(url + "objects.inv"):
            intersphinx_skipped.append(name)
            continue
        mapping[name] = (url, locations)
    return mapping


intersphinx_mapping = _intersphinx_mapping()

# -- Cross-references: every one must resolve (a broken one fails the -W build) ----
nitpicky = True
nitpick_ignore_regex = [
    # projects whose inventory was not reachable: their names cannot be checked here
    (r"py:.*", rf"{name}(\..*)?")
    for name in intersphinx_skipped
]
# references in src/ docstrings to targets that are not documented under that name;
# fix the docstring (see docs/README.md), then delete its line here
nitpick_ignore: list[tuple[str, str]] = []

# -- Math --------------------------------------------------------------------------
_mathjax = os.environ.get("RECTIPOSE_DOCS_MATHJAX")
html_static_path: list[str] = ["_static"]
if _mathjax:
    if not (Path(_mathjax) / "tex-mml-chtml.js").is_file():
        raise ValueError(f"Expected RECTIPOSE_DOCS_MATHJAX to hold tex-mml-chtml.js, got {_mathjax!r}")
    html_static_path.append(str(Path(_mathjax).resolve()))  # copied to _static/
    mathjax_path = "tex-mml-chtml.js"
    _font = Path(_mathjax).resolve().parent / "@mathjax" / "mathjax-newcm-font"
    if _font.is_dir():
        # MathJax 4 loads its font separately; serve it from the site too
        html_static_path.append(str(_font.parent))
        mathjax4_config = {"loader": {"paths": {"mathjax-newcm": "[mathjax]/mathjax-newcm-font"}}}

# -- HTML --------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"rectipose {release}"
html_theme_options = {
    "navbar_align": "left",
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "header_links_before_dropdown": 6,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_sidebars = {"index": []}
html_css_files = ["rectipose.css"]
html_show_sourcelink = False
html_copy_source = False
