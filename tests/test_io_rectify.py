"""Rectification on a loaded whole-body MJCF model: hands and feet on targets, against SLSQP on MuJoCo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

import rectipose
from rectipose.io import mjcf

mujoco = pytest.importorskip("mujoco")

from _mujoco_jacobian import qvel_per_theta, theta_jacobian  # noqa: E402

HUMANOID = Path(__file__).parent / "data" / "humanoid.xml"
ENDS = ("hand_r", "hand_l", "foot_r", "foot_l")


@pytest.fixture(scope="module")
def setup():
    model = mujoco.MjModel.from_xml_path(str(HUMANOID))
    linkage = rectipose.Linkage.from_mjcf(model)
    rng = np.random.default_rng(11)
    lo, hi = linkage.limits.T
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(finite, (np.where(finite, lo, 0) + np.where(finite, hi, 0)) / 2, 0.0)
    half = np.where(finite, (np.where(finite, hi, 1) - np.where(finite, lo, 0)) / 2, 0.5)
    true = mid + 0.5 * half * rng.uniform(-1, 1, (2, linkage.dof))
    sd = np.where(linkage.is_slide, 0.05, np.deg2rad(8.0))
    pred = true + sd * rng.normal(size=true.shape)
    cov = np.diag(sd**2)
    return model, linkage, true, pred, cov


def _mujoco_ends(model, data, theta):
    data.qpos[:] = mjcf.qpos_from_theta(model, theta)
    mujoco.mj_kinematics(model, data)
    return np.concatenate([data.xpos[model.body(b).id] for b in ENDS])


def _mujoco_ends_jacobian(model, data, theta):
    _mujoco_ends(model, data, theta)
    mujoco.mj_comPos(model, data)
    chain = qvel_per_theta(model, theta)
    return np.vstack([theta_jacobian(model, data, theta, model.body(b).id, chain) for b in ENDS])


def _slsqp(model, pred, cov, goal, bounds=None, start=None):
    """The same problem solved by scipy's SLSQP with MuJoCo's kinematics and Jacobians."""
    data = mujoco.MjData(model)
    inv = np.linalg.inv(cov)
    sol = minimize(
        lambda t: (t - pred) @ inv @ (t - pred),
        pred if start is None else start,
        jac=lambda t: 2 * inv @ (t - pred),
        constraints=[
            {
                "type": "eq",
                "fun": lambda t: _mujoco_ends(model, data, t) - goal,
                "jac": lambda t: _mujoco_ends_jacobian(model, data, t),
            }
        ],
        bounds=bounds,
        method="SLSQP",
        options={"maxiter": 500, "ftol": 1e-12},
    )
    assert np.abs(_mujoco_ends(model, data, sol.x) - goal).max() < 1e-6, sol.message
    return sol.x, float(np.sqrt(sol.fun))


@pytest.mark.parametrize("limits", [False, True])
def test_exact_is_never_worse_than_slsqp_and_honours_the_files_limits(setup, limits):
    model, linkage, true, pred, cov = setup
    data = mujoco.MjData(model)
    t, p = true[int(limits)], pred[int(limits)].copy()
    knee = linkage.coordinate_names.index("knee_r")  # range [-150, 0] deg in the file
    if limits:
        p[knee] = np.deg2rad(15.0)  # a prediction beyond the file's limit, which the result must respect
    goal = _mujoco_ends(model, data, t)  # reachable: a posture within the limits reaches it
    target = {name: goal[3 * i : 3 * i + 3] for i, name in enumerate(ENDS)}
    res = rectipose.rectify(linkage, p, target, cov, method="exact", limits=limits or None)
    assert str(res.status) == "ok", res.status
    np.testing.assert_allclose(_mujoco_ends(model, data, res.theta), goal, atol=1e-9)  # MuJoCo agrees
    bounds = start = None
    if limits:
        lo, hi = linkage.limits.T
        free = rectipose.rectify(linkage, p, target, cov, method="exact")
        assert free.theta[knee] > hi[knee]  # without limits the knee would bend the wrong way
        assert np.all(res.theta >= lo - 1e-12) and np.all(res.theta <= hi + 1e-12)
        assert res.at_limit[knee] == 1
        bounds = list(zip(np.where(np.isfinite(lo), lo, None), np.where(np.isfinite(hi), hi, None)))
        start = np.clip(p, lo, hi)
    _, slsqp = _slsqp(model, p, cov, goal, bounds, start)
    inv = np.linalg.inv(cov)
    ours = float(np.sqrt((res.theta - p) @ inv @ (res.theta - p)))
    np.testing.assert_allclose(ours, float(res.distance), rtol=1e-9)
    assert ours <= slsqp * (1 + 1e-6) + 1e-9
