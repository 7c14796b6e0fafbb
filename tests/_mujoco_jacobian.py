"""MuJoCo's Jacobian (mj_jacBody, per qvel) in rectipose.io.mjcf's coordinates (Euler angles: ball, free)."""

import mujoco
import numpy as np


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def euler_rates(angles):
    """Body-frame angular velocity per rate of the intrinsic XYZ Euler angles (R = Rx Ry Rz), shape (3, 3)."""
    a, b, c = angles
    rx, ry = _rx(a), _ry(b)
    full = rx @ ry @ _rz(c)
    world = np.column_stack([[1.0, 0, 0], rx @ [0, 1.0, 0], rx @ ry @ [0, 0, 1.0]])
    return full.T @ world


def qvel_per_theta(model, theta):
    """d qvel / d theta, shape (nv, dof): identity for hinges and slides, Euler rates for ball and free."""
    dof = len(theta)
    out = np.zeros((model.nv, dof))
    types, dofadr = np.asarray(model.jnt_type), np.asarray(model.jnt_dofadr)
    k = 0
    for kind, d in zip(types, dofadr):
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            out[d : d + 3, k : k + 3] = np.eye(3)
            out[d + 3 : d + 6, k + 3 : k + 6] = euler_rates(theta[k + 3 : k + 6])
            k += 6
        elif kind == mujoco.mjtJoint.mjJNT_BALL:
            out[d : d + 3, k : k + 3] = euler_rates(theta[k : k + 3])
            k += 3
        else:
            out[d, k] = 1.0
            k += 1
    return out


def theta_jacobian(model, data, theta, body, chain=None):
    """d xpos[body] / d theta, shape (3, dof), from mj_jacBody and the chain rule (data at theta)."""
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacBody(model, data, jacp, None, body)
    return jacp @ (qvel_per_theta(model, theta) if chain is None else chain)
