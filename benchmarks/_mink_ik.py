"""mink (MuJoCo QP-based differential IK) solving rectipose's problem on a linkage's MJCF.

The problem: ``min (q - q~)^T Sigma^-1 (q - q~)`` subject to the targeted
bodies' positions ``x_b(q) = t_b``. mink has no task for either half, so:

- :class:`MahalanobisTask`, the posture term: error ``L^-1 (q - q~)`` and
  Jacobian ``L^-1`` with ``Sigma = L L^T`` (columns permuted to MuJoCo's
  ``qpos`` order), as a regular (soft, least-squares) task;
- :class:`PointTargets`, the targets: error ``x_b(q) - t_b`` stacked over the
  bodies, Jacobian from ``mujoco.mj_jacBody``, passed to ``mink.solve_ik`` as
  ``constraints=`` (mink 1.3 enforces those as QP equalities ``J dq = -e``,
  i.e. hard constraints linearised at the current posture).

Each ``solve_ik`` then gives the step of the QP
``min |L^-1 (q + dq - q~)|^2  s.t.  J dq = -(x - t)``, whose fixed points are the
problem's KKT points. mink has no line search: a step is damped (scaled down)
so that no angle moves more than ``max_angle_step`` radians and no slide more
than ``max_slide_step`` length units, which only acts far from the solution.
:func:`solve` iterates ``solve_ik`` + ``integrate_inplace`` until the miss (the
norm over all constraint rows) is within ``tol`` and the step's Mahalanobis
norm within ``step_tol``.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np


class MahalanobisTask(mink.Task):
    """Posture term ``|L^-1 (q - q~)|^2`` (``white = L^-1`` in ``qpos`` order)."""

    def __init__(self, white: np.ndarray):
        super().__init__(cost=np.ones(white.shape[0]), gain=1.0)
        self.white = white
        self.target = np.zeros(white.shape[1])

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return self.white @ (configuration.q - self.target)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return self.white


class PointTargets(mink.Task):
    """Positions of bodies (``data.xpos``) at targets, shape (3 * n_bodies,)."""

    def __init__(self, model: mujoco.MjModel, bodies: list[str]):
        super().__init__(cost=np.ones(3 * len(bodies)), gain=1.0)
        self.ids = [model.body(b).id for b in bodies]
        self.target = np.zeros(3 * len(self.ids))
        self._jac = np.zeros((3 * len(self.ids), model.nv))

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return configuration.data.xpos[self.ids].ravel() - self.target

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        model, data = configuration.model, configuration.data
        for r, b in enumerate(self.ids):
            mujoco.mj_jacBody(model, data, self._jac[3 * r : 3 * r + 3], None, b)
        return self._jac


class MinkRectifier:
    """mink set up once for a model; :meth:`solve` rectifies one posture (``qpos`` order)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        white: np.ndarray,
        bodies: list[str],
        *,
        tol: float,
        step_tol: float = 1e-9,
        max_iter: int = 200,
        max_angle_step: float = 0.3,
        max_slide_step: float = 200.0,
        solver: str = "daqp",
    ):
        self.model = model
        self.configuration = mink.Configuration(model)
        self.posture = MahalanobisTask(white)
        self.points = PointTargets(model, bodies)
        self.tol, self.step_tol, self.max_iter, self.solver = tol, step_tol, max_iter, solver
        slide = np.zeros(model.nv, dtype=bool)
        slide[model.jnt_dofadr[model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE]] = True
        self._cap = np.where(slide, max_slide_step, max_angle_step)
        self.reached_at: int | None = None

    def solve(self, q_pred: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, int, float]:
        """Rectified ``qpos``, iterations and the final miss, from the prediction.

        ``target`` is the stacked body positions, shape (3 * n_bodies,).
        """
        cfg = self.configuration
        self.reached_at = None  # the iteration at which the miss first met tol
        self.posture.target = q_pred
        self.points.target = target
        cfg.update(q_pred)
        for it in range(1, self.max_iter + 1):
            dq = mink.solve_ik(cfg, [self.posture], 1.0, self.solver, limits=[], constraints=[self.points])
            worst = np.max(np.abs(dq) / self._cap)
            if worst > 1.0:
                dq = dq / worst  # damped far from the solution (mink has no line search)
            cfg.integrate_inplace(dq, 1.0)
            miss = float(np.linalg.norm(self.points.compute_error(cfg)))
            if self.reached_at is None and miss <= self.tol:
                self.reached_at = it
            if miss <= self.tol and np.linalg.norm(self.posture.white @ dq) <= self.step_tol:
                return cfg.q.copy(), it, miss
        return cfg.q.copy(), self.max_iter, miss
