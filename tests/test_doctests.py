"""The Examples sections of the public docstrings run and give what they say."""

import doctest
import importlib

import pytest

MODULES = [
    "rectipose.linkage",
    "rectipose.io.opensim",
    "rectipose.covariance",
    "rectipose.models.planar",
    "rectipose.rectify",
    "rectipose.rectify.motion",
    "rectipose.tables.motion",
    "rectipose.sampling",
    "rectipose.demos.drive",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0


def test_import_is_light():
    """`import rectipose` pulls in neither scipy.optimize, pandas nor matplotlib."""
    import subprocess
    import sys

    code = (
        "import sys, rectipose; heavy = [m for m in ('pandas', 'matplotlib', 'numba', 'dask', "
        "'scipy.optimize') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
