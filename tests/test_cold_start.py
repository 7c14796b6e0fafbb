"""Small jobs never wait for a compile: with a cold Numba cache they run on NumPy while a child compiles.

The subprocess test starts from empty caches (``NUMBA_CACHE_DIR``,
``RECTIPOSE_CACHE_DIR``), as on a new machine; no timing is asserted: the
kernels are checked to have no compiled signature in the process that
answered.
"""

import json
import logging
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import rectipose
from rectipose import models, rectify
from rectipose.rectify import fast

pytest.importorskip("numba")

SRC = str(Path(rectipose.__file__).resolve().parents[1])

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from rectipose import models, rectify
    from rectipose.rectify import fast

    arm = models.seated_reach()
    rng = np.random.default_rng(1)
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + 0.1 * rng.normal(size=(6, 7))
    pred, target = true + 0.02 * rng.normal(size=(6, 7)), arm.forward(true)[:, -1]
    out = {}
    for method in ("paper", "exact"):
        res = rectify(arm, pred, target, method=method)
        ref = rectify(arm, pred, target, method=method, backend="numpy")
        out[method] = {
            "backend": res._extra.get("backend"),
            "same": bool(np.array_equal(res.theta, ref.theta) and np.array_equal(res.status, ref.status)),
            "compiling": ("generic", method) in fast._compiling,
        }
    k = fast._kernels
    made = (k.paper_rows, k.exact_rows, k.paper_products, k.exact_products)
    out["signatures_here"] = sum(len(f.signatures) for f in made)
    if sys.argv[1] == "wait":  # the child compiles the paper kernel into the cache; the next call loads it
        fast._compiling.pop(("generic", "exact")).kill()
        out["compiled"] = fast.wait_for_compiles(timeout=900)
        res = rectify(arm, pred, target)
        out["after"] = res._extra.get("backend")
        out["after_same"] = bool(np.allclose(res.theta, rectify(arm, pred, target, backend="numpy").theta,
                                             rtol=0, atol=1e-10))
    else:
        for child in fast._compiling.values():
            child.kill()
    print(json.dumps(out))
    """
)


def run_cold(tmp_path, mode):
    env = dict(os.environ)
    env.update(
        NUMBA_CACHE_DIR=str(tmp_path / "numba"),
        RECTIPOSE_CACHE_DIR=str(tmp_path / "rectipose"),
        PYTHONPATH=SRC,
    )
    env.pop("RECTIPOSE_NUMBA_CACHE", None)
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, mode], env=env, capture_output=True, text=True, timeout=1200
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_small_batch_on_a_cold_cache_runs_on_numpy_while_a_child_compiles(tmp_path):
    out = run_cold(tmp_path, "kill")
    for method in ("paper", "exact"):
        assert out[method] == {"backend": None, "same": True, "compiling": True}, method
    assert out["signatures_here"] == 0  # nothing was compiled in the process that answered


def test_after_the_background_compile_a_small_batch_takes_the_compiled_kernel(tmp_path):
    out = run_cold(tmp_path, "wait")
    assert out["compiled"] and out["after"] == "numba" and out["after_same"]
    assert any((tmp_path / "numba").rglob("*paper_rows*.nbi"))
    assert any((tmp_path / "numba").rglob("*paper_products*.nbi"))  # (the lists the kernel takes, too)


@pytest.fixture
def cold(monkeypatch):
    """This process as if the generic kernels were not compiled on the machine (they are: calls are quick)."""
    monkeypatch.setattr(fast, "_generic_ready", {})
    monkeypatch.setattr(fast, "_noted", False)
    monkeypatch.setattr(fast, "_compiling", {})
    monkeypatch.setattr(fast, "_generic_state", lambda kernel, args: "cold")
    monkeypatch.setattr(fast, "NUMPY_BELOW", 500)  # (keeps the batches here small)
    started = []
    monkeypatch.setattr(fast, "_compile_generic_later", lambda method: started.append(method))
    return started


def problem(n):
    arm = models.seated_reach()
    rng = np.random.default_rng(2)
    true = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + 0.1 * rng.normal(size=(n, 7))
    return arm, true + 0.02 * rng.normal(size=(n, 7)), arm.forward(true)[:, -1]


def test_small_auto_batches_go_to_numpy_and_start_one_compile(cold, caplog):
    arm, pred, target = problem(fast.NUMPY_BELOW - 1)
    with caplog.at_level(logging.WARNING, logger="rectipose"):
        res = rectify(arm, pred[:6], target[:6])
        big_but_small = rectify(arm, pred, target)
    assert res._extra.get("backend") is None and big_but_small._extra.get("backend") is None
    assert cold == ["paper", "paper"]  # (the stand-in records each request; the real one starts once)
    assert "compiling" not in caplog.text


def test_calls_that_need_the_kernels_wait_and_say_so_once(cold, caplog, monkeypatch):
    arm, pred, target = problem(fast.NUMPY_BELOW)
    with caplog.at_level(logging.WARNING, logger="rectipose"):
        large = rectify(arm, pred, target)  # NUMPY_BELOW postures: worth the compile
        forced = rectify(arm, pred[:6], target[:6], backend="numba")
        exact = rectify(arm, pred[:6], target[:6], method="exact", backend="numba")
    assert large._extra["backend"] == forced._extra["backend"] == exact._extra["backend"] == "numba"
    assert cold == []
    assert caplog.text.count("compiling fast kernels (once per machine") == 1


def test_a_call_that_needs_the_kernel_waits_for_the_background_compile(cold, monkeypatch):
    class Child:
        waited = False

        def poll(self):
            return None if not self.waited else 0

        def wait(self, timeout=None):
            self.waited = True
            return 0

    child = Child()
    monkeypatch.setitem(fast._compiling, ("generic", "paper"), child)
    arm, pred, target = problem(8)
    assert rectify(arm, pred, target)._extra.get("backend") is None and not child.waited
    assert rectify(arm, pred, target, backend="numba")._extra["backend"] == "numba"
    assert child.waited


def test_once_ready_no_further_check():
    arm, pred, target = problem(3)
    rectify(arm, pred, target, backend="numba")
    assert fast._generic_ready["paper"]
    assert rectify(arm, pred, target)._extra["backend"] == "numba"


def test_one_background_compile_at_a_time_per_machine(monkeypatch, tmp_path):
    """A compile child waits while another live process holds the claim; a dead holder's claim is taken."""
    import threading

    from rectipose.rectify import _codegen

    monkeypatch.setenv("RECTIPOSE_CACHE_DIR", str(tmp_path))
    with _codegen._one_compile("t", poll=0.01):
        claims = list(_codegen._kernel_dir().glob(".compiling-t-*"))
        assert len(claims) == 1 and claims[0].read_text() == str(os.getpid())
    assert not list(_codegen._kernel_dir().glob(".compiling-t-*"))  # removed when done
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    path = claims[0]
    path.write_text(str(holder.pid))
    entered = threading.Event()

    def second():
        with _codegen._one_compile("t", poll=0.01):
            entered.set()

    thread = threading.Thread(target=second)
    thread.start()
    assert not entered.wait(0.5)  # waits while the holder runs
    holder.kill()
    holder.wait()
    assert entered.wait(30)  # the dead holder's claim is taken over
    thread.join()


def test_waiting_for_compiles_is_bounded(monkeypatch, tmp_path, cold):
    """A stuck compile child: wait_for_compiles says False at its timeout; a call that needs the kernel
    stops waiting after COMPILE_WAIT and compiles (here: has) it itself; a stale claim is taken over."""
    from rectipose.rectify import _codegen

    stuck = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        monkeypatch.setitem(fast._compiling, ("generic", "paper"), stuck)
        assert fast.wait_for_compiles(timeout=0.2) is False
        monkeypatch.setattr(fast, "COMPILE_WAIT", 0.2)
        arm, pred, target = problem(8)
        assert rectify(arm, pred, target, backend="numba")._extra["backend"] == "numba"
        monkeypatch.setenv("RECTIPOSE_CACHE_DIR", str(tmp_path))
        with _codegen._one_compile("s"):
            (claim,) = _codegen._kernel_dir().glob(".compiling-s-*")
        claim.write_text(str(stuck.pid))  # alive, but its claim is older than `stale`
        os.utime(claim, (0, 0))
        with _codegen._one_compile("s", poll=0.01, stale=60.0):
            assert claim.read_text() == str(os.getpid())
    finally:
        stuck.kill()
        stuck.wait()


def test_without_a_disk_cache_small_batches_stay_on_numpy_and_start_no_compile(cold, monkeypatch):
    """RECTIPOSE_NUMBA_CACHE=0 or an untrusted Numba cache: a child's compile would be lost."""
    monkeypatch.setattr(fast, "_generic_state", lambda kernel, args: "nocache")
    arm, pred, target = problem(8)
    assert rectify(arm, pred, target)._extra.get("backend") is None
    assert cold == []
    assert rectify(arm, pred, target, backend="numba")._extra["backend"] == "numba"
