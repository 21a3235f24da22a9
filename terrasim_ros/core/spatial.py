"""Small rotation helpers shared by the core.

Quaternions are arrays ``(..., 4)`` ordered ``(x, y, z, w)`` as in ROS
messages; rotation matrices are ``(..., 3, 3)`` and map body-frame vectors to
the parent (inertial) frame.  Angles in radians.
"""
from __future__ import annotations

import numpy as np


def skew(a: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == np.cross(a, b)``.  ``a``: (..., 3)."""
    a = np.asarray(a, dtype=float)
    out = np.zeros(a.shape[:-1] + (3, 3))
    out[..., 0, 1] = -a[..., 2]
    out[..., 0, 2] = a[..., 1]
    out[..., 1, 0] = a[..., 2]
    out[..., 1, 2] = -a[..., 0]
    out[..., 2, 0] = -a[..., 1]
    out[..., 2, 1] = a[..., 0]
    return out


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of unit quaternion(s) ``q`` (..., 4) in xyzw order."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat_unnormalised(m: np.ndarray) -> np.ndarray:
    """Quaternion (4,) xyzw of rotation matrix ``m`` (3, 3) before normalisation and
    sign choice (Shepperd's method: the branch of the largest diagonal term)."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        return np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                         (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2]]))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * np.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 0.0))
    q = np.empty(4)
    q[i] = 0.25 * s
    q[j] = (m[j, i] + m[i, j]) / s
    q[k] = (m[k, i] + m[i, k]) / s
    q[3] = (m[k, j] - m[j, k]) / s
    return q


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) in xyzw order, with w >= 0, of rotation matrix ``m`` (3, 3)."""
    q = matrix_to_quat_unnormalised(np.asarray(m, dtype=float))
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of xyzw quaternions (..., 4)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def quat_from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """xyzw quaternion of a rotation by ``angle`` (rad) about unit ``axis`` (3,)."""
    axis = np.asarray(axis, dtype=float)
    half = 0.5 * angle
    return np.concatenate([axis * np.sin(half), [np.cos(half)]])


def quat_integrate_world(q: np.ndarray, omega_world: np.ndarray, dt: float) -> np.ndarray:
    """Advance orientation ``q`` (4,) by a world-frame angular velocity (3,) over ``dt`` s.

    Exact for constant ``omega_world``: ``q_new = exp(omega dt / 2) * q``,
    renormalised.
    """
    theta = float(np.linalg.norm(omega_world)) * dt
    if theta < 1e-12:
        dq = np.array([0.5 * dt * omega_world[0], 0.5 * dt * omega_world[1],
                       0.5 * dt * omega_world[2], 1.0])
    else:
        dq = quat_from_axis_angle(np.asarray(omega_world) * dt / theta, theta)
    out = quat_multiply(dq, q)
    return out / np.linalg.norm(out)


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """xyzw quaternion of fixed-axis roll (x), pitch (y), yaw (z): R = Rz Ry Rx."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])


def rpy_from_matrix(m: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) in rad of rotation matrix (3, 3), with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    m = np.asarray(m, dtype=float)
    pitch = np.arcsin(np.clip(-m[2, 0], -1.0, 1.0))
    roll = np.arctan2(m[2, 1], m[2, 2])
    yaw = np.arctan2(m[1, 0], m[0, 0])
    return np.array([roll, pitch, yaw])
