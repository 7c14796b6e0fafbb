"""Kernels generated for one linkage give the generic kernel's answers bit for bit, and the reference's.

Each configuration below compiles its kernels once per machine (cached on
disk with the generated source, see ``rectipose.rectify._codegen``), so the
configurations are few and fixed: the benchmark's seated reach with a
diagonal covariance; a 3-D chain with general axes, an offset, two
constrained points and unequal variances; a planar arm with a correlated
covariance (a dense factor). (The dense factor is the planar arm's: on the
3-D chain it made the exact kernel's source 257 KB instead of 157 KB, and
its compile about twice as long.)
"""

import hashlib
import os
import re
import sys
import warnings
from pathlib import Path

import _warm_up
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_fast import assert_same

import rectipose
from rectipose import Linkage, Segment, models, rectify
from rectipose.rectify import _codegen, fast

pytest.importorskip("numba")

FIELDS = ("theta", "points", "converged", "iterations", "residual", "distance", "status")
N = 3000  # above fast.SERIAL_BELOW, so a generated kernel may take the batch


def seated_reach(rng, n):
    linkage = models.seated_reach()
    sd = np.deg2rad([1, 1, 2, 2, 2, 3, 3])
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + 0.1 * rng.normal(size=(n, 7))
    pred = true + sd * rng.standard_normal((n, 7))
    return linkage, pred, linkage.forward(true)[:, -1], np.diag(sd**2)


def general_chain(rng, n):
    """General (non-coordinate) axes, a fixed offset, targets for two points, unequal variances."""
    linkage = Linkage(
        [
            Segment("a", "p1", 1.0, direction=(0.3, 0.9, 0.2), axes=["Z", [0.3, 0.5, 0.81]]),
            Segment(
                "b",
                "p2",
                0.8,
                direction=(1.0, 0.0, 0.0),
                axes=["-X", "Y"],
                offset=Rotation.from_euler("xyz", [0.3, -0.2, 0.5]).as_matrix(),
            ),
            Segment("c", "p3", 0.6, direction=(0.0, 0.0, 1.0), axes=["Y", "Z"]),
            Segment("d", "p4", 0.5, direction=(0.0, 1.0, 0.0), axes=["X"]),
        ],
        root="p0",
        dim=3,
    )
    cov = np.diag(0.002 * rng.uniform(0.5, 2.0, size=7))
    true = 0.5 * rng.normal(size=(n, 7))
    pred = true + rng.multivariate_normal(np.zeros(7), cov, size=n)
    pts = linkage.forward(true)
    return linkage, pred, {"p2": pts[:, 2], "p4": pts[:, 4]}, cov


def planar(rng, n):
    """A planar arm, a correlated covariance (a dense factor)."""
    linkage = models.planar_arm([300.0, 250.0, 180.0])
    true = np.deg2rad([30.0, 40.0, 20.0]) + 0.2 * rng.normal(size=(n, 3))
    pred = true + np.deg2rad(3.0) * rng.standard_normal((n, 3))
    correlation = np.array([[1.0, -0.35, 0.25], [-0.35, 1.0, -0.3], [0.25, -0.3, 1.0]])
    return linkage, pred, linkage.forward(true)[:, -1], np.deg2rad(3.0) ** 2 * correlation


CONFIGS = {"seated_reach": seated_reach, "general_chain": general_chain, "planar": planar}
#: The generated kernels this module compiles into the shared cache, as (configuration, method, lane
#: width; ``None``: the CPU's): on a cold cache tests/_warm_up.py compiles them while earlier tests run.
KERNELS = [(config, method, None) for config in CONFIGS for method in ("paper", "exact")] + [
    ("planar", method, lanes)
    for lanes in (_codegen.NARROW_LANES, _codegen.WIDE_LANES)
    for method in ("paper", "exact")
]
#: At most this share of a batch leaves the generated kernel's common path for the generic kernel
#: (the general chain's random postures are often near a singularity: many updates, curved paths).
HANDED_ON = {"seated_reach": 0.02, "general_chain": 0.8, "planar": 0.1}


@pytest.fixture(scope="module", autouse=True)
def _kernels_compiled_alongside():
    """The kernels of ``KERNELS`` compiled in other processes during the session's earlier tests."""
    _warm_up.wait_generated()


def with_bad_rows(linkage, pred, target, rng):
    """Missing values, an unreachable target and a huge angle among ordinary postures."""
    pred = pred.copy()
    pred[5, 0] = np.nan
    pred[17, -1] = 1.0e6
    far = 10.0 * linkage.scale
    if isinstance(target, dict):
        target = {k: v.copy() for k, v in target.items()}
        first = next(iter(target))
        target[first][11] = far
        target[first][23, 0] = np.nan
    else:
        target = target.copy()
        target[11] = far
        target[23, 0] = np.nan
    return pred, target


def assert_one_signature(linkage):
    """Every generated kernel of ``linkage`` was compiled once, for the types its calls pass."""
    kernels = [k for k in fast._descriptions[linkage].generated.values() if callable(k)]
    assert kernels
    for kernel in kernels:
        assert len(kernel.signatures) == 1, kernel.signatures


def solve(monkeypatch, mode, *args, **kw):
    monkeypatch.setenv("RECTIPOSE_SPECIALISE", mode)
    return rectify(*args, backend="numba" if mode != "numpy" else "numpy", **kw)


@pytest.mark.parametrize("method", ["paper", "exact"])
@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_generated_kernel_equals_generic_kernel_bit_for_bit_and_the_reference(monkeypatch, config, method):
    rng = np.random.default_rng(11)
    linkage, pred, target, cov = CONFIGS[config](rng, N)
    pred, target = with_bad_rows(linkage, pred, target, rng)
    gen = solve(monkeypatch, "1", linkage, pred, target, cov, method=method)
    generic = solve(monkeypatch, "0", linkage, pred, target, cov, method=method)
    ref = rectify(linkage, pred, target, cov, method=method, backend="numpy")
    assert gen._extra["kernel"] == "generated"
    assert generic._extra["kernel"] == "generic"
    # the generated kernel takes the common path; the generic kernel gets only the rest
    assert gen._extra["generic_rows"] <= HANDED_ON[config] * N
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(gen, name), getattr(generic, name), err_msg=name)
    assert_same(gen, ref, linkage.scale, failed_iterations=False)
    assert not ref.converged[[5, 11, 23]].any()
    assert ref.converged.mean() > 0.95


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_per_posture_lengths_and_one_target_for_all(monkeypatch, method):
    rng = np.random.default_rng(5)
    linkage, pred, target, cov = seated_reach(rng, N)
    lengths = linkage.lengths * rng.uniform(0.9, 1.1, size=(N, linkage.n_segments))
    gen = solve(monkeypatch, "1", linkage, pred, target[0], cov, method=method, lengths=lengths)
    ref = rectify(linkage, pred, target[0], cov, method=method, lengths=lengths, backend="numpy")
    assert gen._extra["kernel"] == "generated"
    assert_same(gen, ref, linkage.scale, failed_iterations=False)


def test_kernels_compile_in_the_background_after_many_postures(monkeypatch, tmp_path):
    """A background compile starts after SPECIALISE_MIN_ROWS postures; meanwhile the generic kernel runs."""
    monkeypatch.setenv("RECTIPOSE_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("RECTIPOSE_SPECIALISE", "auto")
    monkeypatch.setattr(fast, "SPECIALISE_MIN_ROWS", N)
    rng = np.random.default_rng(2)
    # four segments: a structure no other test compiles, so its kernel is nowhere on disk
    linkage = models.planar_arm([310.0, 250.0, 180.0, 90.0])
    true = np.deg2rad([30.0, 40.0, 20.0, 10.0]) + 0.2 * rng.normal(size=(N, 4))
    pred, target = true + 0.05 * rng.normal(size=(N, 4)), linkage.forward(true)[:, -1]
    rectify(linkage, pred[:1], target[:1], backend="numba")  # the generic kernel is compiled (here if need)
    small = rectify(linkage, pred[:100], target[:100])
    assert small._extra["kernel"] == "generic"
    assert not (tmp_path / "kernels").exists()
    # batches count together (a table in chunks): N - 1 postures so far, then one batch of N
    rectify(linkage, pred[: N - 1], target[: N - 1])
    assert not (tmp_path / "kernels").exists()
    large = rectify(linkage, pred, target)
    assert large._extra["kernel"] == "generic"  # this call does not wait for the compiler
    # the compiler runs in another process (its lock and the GIL stay out of this one)
    source = _codegen.paper_source(linkage, (linkage.n_points - 1,), 2, True)
    assert fast._compiling[source].pid != os.getpid()
    assert fast.wait_for_compiles(timeout=600)
    assert _codegen.compiled(source)
    # Numba's index sits beside the source, or under NUMBA_CACHE_DIR where that is set
    name = _codegen._module_name(source)
    index = _codegen._numba_index_dir(tmp_path / "kernels" / f"{name}.py")
    if not os.environ.get("NUMBA_CACHE_DIR"):
        assert index == tmp_path / "kernels" / "__pycache__"
    assert any(index.glob(f"{name}.*.nbi"))
    after = rectify(linkage, pred, target)
    assert after._extra["kernel"] == "generated"
    assert_one_signature(linkage)  # what the child compiled is what the calls use
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(after, name), getattr(large, name), err_msg=name)
    # now compiled, a fresh linkage object takes it even for a small batch; "0" turns it off
    again = models.planar_arm([310.0, 250.0, 180.0, 90.0])
    assert rectify(again, pred[: N - 1], target[: N - 1])._extra["kernel"] == "generated"
    monkeypatch.setenv("RECTIPOSE_SPECIALISE", "0")
    assert rectify(again, pred, target)._extra["kernel"] == "generic"


def test_precompile_readies_the_kernels_of_a_call(monkeypatch):
    monkeypatch.setenv("RECTIPOSE_SPECIALISE", "auto")
    linkage = models.seated_reach()
    cov = np.diag(np.deg2rad([1, 1, 2, 2, 2, 3, 3]) ** 2)
    for method in ("paper", "exact"):
        assert rectipose.precompile(linkage, np.zeros(3), cov, method=method)
    rng = np.random.default_rng(8)
    _, pred, target, _ = seated_reach(rng, N)
    assert rectify(linkage, pred, target, cov, method="exact")._extra["kernel"] == "generated"
    assert rectify(linkage, pred, target, cov, method="paper")._extra["kernel"] == "generated"
    assert_one_signature(linkage)
    # a call the generated kernels do not take (an angle with no variance: fewer whitened angles),
    # and bad arguments
    frozen = cov.copy()
    frozen[0, 0] = 0.0
    assert not rectipose.precompile(linkage, np.zeros(3), frozen, method="exact")
    with pytest.raises(ValueError, match="root"):
        rectipose.precompile(linkage, {"asis": np.zeros(3)}, cov)
    with pytest.raises(ValueError, match="method"):
        rectipose.precompile(linkage, np.zeros(3), cov, method="newton")
    with pytest.raises(ValueError):
        rectipose.precompile(linkage, np.zeros(2), cov)


def test_unwritable_cache_falls_back_to_the_generic_kernel(monkeypatch):
    def refuse(source):
        raise OSError("read-only file system")

    monkeypatch.setenv("RECTIPOSE_SPECIALISE", "1")
    monkeypatch.setattr(_codegen, "load", refuse)
    rng = np.random.default_rng(4)
    linkage, pred, target, cov = planar(rng, N)
    linkage = models.planar_arm([320.0, 250.0, 180.0])
    with pytest.warns(UserWarning, match="cannot write generated kernels"):
        res = rectify(linkage, pred, target, cov)
    assert res._extra["kernel"] == "generic"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once per linkage, not per call
        assert rectify(linkage, pred, target, cov)._extra["kernel"] == "generic"
    ref = rectify(linkage, pred, target, cov, backend="numpy")
    assert_same(res, ref, linkage.scale)


def test_generated_source_folds_the_linkage_constants():
    """Zero terms of the seated reach's offsets and directions never reach the kernel."""
    source = _codegen.paper_source(models.seated_reach(), (4,), 3, True)
    for folded in (r"[*+-] \(0\.0\)", r"\(0\.0\) [*+-]", r"[*] \(1\.0\)", r"\(1\.0\) [*]"):
        assert re.search(folded, source) is None, folded
    assert source == _codegen.paper_source(models.seated_reach(), (4,), 3, True)


def test_generated_source_names_the_kernels_it_imports_and_its_lane_width(monkeypatch):
    """A changed ``_kernels.py`` (which Numba's cache cannot see) or lane width is a new kernel."""
    from rectipose.rectify import _kernels

    linkage = models.planar_arm([300.0, 250.0, 180.0])
    source = _codegen.paper_source(linkage, (3,), 2, True)
    digest = hashlib.sha256(Path(_kernels.__file__).read_bytes()).hexdigest()[:16]
    assert digest in source
    assert f"\nL = {_codegen.lanes()}\n" in source
    monkeypatch.setattr(_codegen, "lanes", lambda: _codegen.NARROW_LANES)
    narrow = _codegen.paper_source(linkage, (3,), 2, True)
    assert f"\nL = {_codegen.NARROW_LANES}\n" in narrow and "_wide_vectors()\n    n = " not in narrow
    monkeypatch.setattr(_codegen, "lanes", lambda: _codegen.WIDE_LANES)
    wide = _codegen.paper_source(linkage, (3,), 2, True)
    assert f"\nL = {_codegen.WIDE_LANES}\n" in wide and "_wide_vectors()\n    n = " in wide
    assert _codegen._module_name(narrow) != _codegen._module_name(wide)


@pytest.mark.parametrize("method", ["paper", "exact"])
@pytest.mark.parametrize("width", ["narrow", "wide"])
def test_either_lane_width_gives_the_generic_kernels_bits_wherever_a_posture_sits(monkeypatch, width, method):
    """Four lanes (CPUs without AVX-512) and eight: the generic kernel's bits, bad rows included.

    The batch is no whole number of blocks, with bad rows in its last block
    (whose unused lanes compute on the previous block's inputs), and the same
    postures shifted by one row give the same bits.
    """
    lanes = _codegen.NARROW_LANES if width == "narrow" else _codegen.WIDE_LANES
    monkeypatch.setattr(_codegen, "lanes", lambda: lanes)
    rng = np.random.default_rng(12)
    n = N + 3
    _, pred, target, cov = planar(rng, n)
    linkage = models.planar_arm([300.0, 250.0, 180.0])  # a fresh object: its kernels are generated anew
    pred, target = with_bad_rows(linkage, pred, target, rng)
    pred[n - 2, 1] = np.nan
    target[n - 1] = 10.0 * linkage.scale
    gen = solve(monkeypatch, "1", linkage, pred, target, cov, method=method)
    shifted = solve(monkeypatch, "1", linkage, pred[1:], target[1:], cov, method=method)
    generic = solve(monkeypatch, "0", linkage, pred, target, cov, method=method)
    assert gen._extra["kernel"] == shifted._extra["kernel"] == "generated"
    module = next(iter(fast._descriptions[linkage].generated.values())).__module__
    assert f"\nL = {lanes}\n" in Path(sys.modules[module].__file__).read_text()
    assert not gen.converged[[n - 2, n - 1]].any()
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(gen, name), getattr(generic, name), err_msg=name)
        np.testing.assert_array_equal(getattr(shifted, name), getattr(gen, name)[1:], err_msg=name)


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_single_postures_take_a_loaded_kernel_bit_for_bit(monkeypatch, method):
    """Once loaded, a generated kernel also takes small batches and single postures (same bits)."""
    rng = np.random.default_rng(9)
    linkage, pred, target, cov = seated_reach(rng, 6)
    pred[5, 2] = np.nan
    assert rectipose.precompile(linkage, target, cov, method=method)
    for i in range(6):
        monkeypatch.setenv("RECTIPOSE_SPECIALISE", "auto")
        one = rectify(linkage, pred[i], target[i], cov, method=method)
        monkeypatch.setenv("RECTIPOSE_SPECIALISE", "0")
        generic = rectify(linkage, pred[i], target[i], cov, method=method)
        assert (one._extra["kernel"], generic._extra["kernel"]) == ("generated", "generic")
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(one, name), getattr(generic, name), err_msg=name)
        ref = rectify(linkage, pred[i], target[i], cov, method=method, backend="numpy")
        assert_same(one, ref, linkage.scale)


def test_a_kernel_that_fails_to_compile_falls_back_to_the_generic_kernel(monkeypatch):
    class Broken:
        @staticmethod
        def rows(*args):
            raise TypeError("cannot unify float64 and int64")

    monkeypatch.setenv("RECTIPOSE_SPECIALISE", "1")
    monkeypatch.setattr(_codegen, "load", lambda source: Broken)
    rng = np.random.default_rng(6)
    linkage, pred, target, cov = planar(rng, N)
    linkage = models.planar_arm([330.0, 250.0, 180.0])
    with pytest.warns(UserWarning, match="failed to compile"):
        res = rectify(linkage, pred, target, cov, method="exact")
    assert res._extra["kernel"] == "generic"
    assert_same(res, rectify(linkage, pred, target, cov, method="exact", backend="numpy"), linkage.scale)
