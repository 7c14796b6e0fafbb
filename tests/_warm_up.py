"""Compiles, side by side with the tests, what a session on a cold Numba cache needs (a test helper).

On a new machine (a fresh clone, as in CI) nothing is compiled yet: the generic kernels take one to
two minutes to compile, and the kernels generated for tests/test_codegen.py's linkages several
minutes more. Compiled one after another by the first test that needs each, they made most of the
suite's time on two cores. So once the tests are collected, ``start`` (called by conftest.py) has
them compiled in other processes while the tests run:

* each generic kernel not in Numba's cache yet, in the child process rectipose itself starts for a
  cold cache (``fast._compile_generic_later``). While one compiles, a call here that needs it waits
  for that child, small batches included (``fast.NUMPY_BELOW`` is 0 for the session): a cold cache
  changes no test's backend. How small batches behave on a cold cache is tested in
  tests/test_cold_start.py, in a fresh process or with the settings it patches;
* the kernels generated for tests/test_codegen.py (its ``KERNELS``), where that module is collected
  after other tests (to run alongside them: alone, its tests compile what they use), in ``WORKERS``
  processes at low priority, each starting once a generic compile is done
  (``python tests/_warm_up.py I N PID``); test_codegen waits for them (``wait_generated``) before
  its first test.

The kernels are compiled by the code path the tests take (``fast._specialised_args`` with
``RECTIPOSE_SPECIALISE=1``), for the same sources and argument types, so the tests still run and
check exactly the kernels they would have compiled; test_codegen's background-compile test keeps a
cache directory of its own and compiles there itself. With a warm cache nothing is compiled.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

#: Processes compiling test_codegen's generated kernels (two cores: the tests' process is the third).
WORKERS = 2

_workers: list[subprocess.Popen] = []


def _generic_cold(fast, kernels, method: str) -> bool:
    """Whether ``method``'s generic kernel is in no Numba cache (``"nocache"``: none to fill)."""
    from rectipose.models import planar_arm

    prep = fast._prepare(planar_arm([1.0, 1.0]), np.zeros(2), np.zeros(2), None, None, None, None)
    kernel, args = fast._generic_call(kernels, prep, method)
    return fast._generic_state(kernel, args) == "cold"


def start(items) -> None:
    """Start the compiles this session's ``items`` (collected tests) need; nothing where all are cached."""
    try:
        from rectipose.rectify import fast
    except ImportError:  # pragma: no cover - the package itself is broken: the tests say so
        return
    kernels = fast._load_kernels()
    if kernels is None:  # no Numba: the fast-path tests skip
        return
    cold = [method for method in ("paper", "exact") if _generic_cold(fast, kernels, method)]
    if cold:
        fast.NUMPY_BELOW = 0  # every call waits for the compile below, as a large batch does
        fast._noted = True  # and says nothing of it (the log line would land in a test's output)
        for method in cold:
            fast._compile_generic_later(method)
    modules = [getattr(getattr(item, "module", None), "__name__", "") for item in items]
    if "test_codegen" in modules[1:] and modules[0] != "test_codegen":  # with earlier tests to run alongside
        jobs = _pending()
        script = str(Path(__file__).resolve())
        env = dict(os.environ, RECTIPOSE_SPECIALISE="1")
        count = min(WORKERS, len(jobs))
        # each starts compiling once a generic compile is done (they need the cores first)
        after = [getattr(fast._compiling.get(("generic", method)), "pid", 0) for method in cold]
        after += [0] * count
        _workers.extend(
            subprocess.Popen(
                [sys.executable, script, str(i), str(count), str(after[i])],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                env=env,
            )
            for i in range(count)
        )


def wait_generated() -> None:
    """Wait for the processes compiling test_codegen's kernels; one that failed is reported as a warning.

    (The tests then compile what is missing themselves, and fail there if a kernel does not compile.)
    """
    while _workers:
        worker = _workers.pop()
        _, err = worker.communicate()
        if worker.returncode != 0:
            text = err.decode(errors="replace")[-2000:]
            warnings.warn(f"tests/_warm_up.py exited with {worker.returncode}:\n{text}", stacklevel=2)


def stop() -> None:
    """End the compiles of a session that ends first (interrupted, or stopped at a failure)."""
    while _workers:
        worker = _workers.pop()
        if worker.poll() is None:
            worker.kill()
        worker.communicate()


def _pending() -> list[tuple]:
    """test_codegen's ``KERNELS`` not compiled yet: ``(source size, linkage, prep, method, lanes)`` each."""
    import test_codegen

    from rectipose.rectify import _codegen, fast

    default_lanes = _codegen.lanes
    jobs, sources = [], set()
    try:
        for config, method, lanes in test_codegen.KERNELS:
            _codegen.lanes = default_lanes if lanes is None else (lambda width=lanes: width)
            linkage, pred, target, cov = test_codegen.CONFIGS[config](np.random.default_rng(0), 4)
            prep = fast._prepare(linkage, pred, target, cov, None, None, None)
            key = fast._generated_key(linkage, prep, method)
            write = _codegen.paper_source if method == "paper" else _codegen.exact_source
            source = write(linkage, key[1], linkage.dim, key[3])
            if source not in sources and not _codegen.compiled(source):
                sources.add(source)
                jobs.append((len(source), linkage, prep, method, _codegen.lanes))
    finally:
        _codegen.lanes = default_lanes
    return jobs


def _compile_share(index: int, count: int) -> None:
    """Compile this process's share of the pending kernels (largest first, each to the lightest share)."""
    from rectipose.rectify import _codegen, fast

    shares = [0] * count
    for size, linkage, prep, method, lanes in sorted(_pending(), key=lambda job: -job[0]):
        share = shares.index(min(shares))
        shares[share] += size
        if share == index:
            _codegen.lanes = lanes
            assert fast._specialised_args(linkage, prep, method, 1, None, mode="1") is not None


if __name__ == "__main__":  # python tests/_warm_up.py INDEX COUNT PID: compile share INDEX once PID ended
    import time

    from rectipose.rectify import _codegen

    os.nice(10)  # the spare core's work: the tests' own process goes first
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    deadline = time.monotonic() + 600.0  # (a stuck compile, or its pid taken by another process)
    while int(sys.argv[3]) and _codegen.alive(int(sys.argv[3])) and time.monotonic() < deadline:
        time.sleep(0.5)
    _compile_share(int(sys.argv[1]), int(sys.argv[2]))
