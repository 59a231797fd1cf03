"""Kinematics of the six-degree-of-freedom vehicle: a commanded twist integrated exactly.

The paper's gantry takes a *velocity* input on every axis.  The vehicle here
does the same: the twist ``(vx, vy, vz, wx, wy, wz)`` is given in the body
frame (``x`` forward, ``y`` left, ``z`` up; ``wx`` roll, ``wy`` pitch, ``wz``
yaw rate) and held constant over a step, so the pose follows the screw
motion of that twist.  Quaternions are ``(w, x, y, z)`` (MuJoCo's order).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quat_mul", "quat_from_axis_angle", "matrix_from_quat", "integrate_twist", "yaw_from_quat", "roll_pitch_from_quat", "quat_from_yaw"]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of ``(w, x, y, z)`` quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_from_axis_angle(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector ``rotvec`` (axis times angle, rad)."""
    rv = np.asarray(rotvec, dtype=float)
    ang = float(np.linalg.norm(rv))
    if ang < 1e-12:
        return np.array([1.0, 0.5 * rv[0], 0.5 * rv[1], 0.5 * rv[2]]) / math.sqrt(1 + 0.25 * ang * ang)
    s = math.sin(0.5 * ang) / ang
    return np.array([math.cos(0.5 * ang), rv[0] * s, rv[1] * s, rv[2] * s])


def quat_from_yaw(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)])


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (world from body) of a unit quaternion."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def integrate_twist(pos_m: np.ndarray, quat: np.ndarray, twist_body: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose after holding a body-frame twist for ``dt_s`` seconds.

    .. math:: T(t + dt) = T(t) \\exp(dt \\, \\hat\\xi)

    with the SE(3) exponential of the twist ``xi = (v, w)``: rotation
    ``exp(dt [w]_x)`` and translation ``V(dt w) dt v``, where
    ``V(phi) = I + (1 - cos|phi|)/|phi|^2 [phi]_x + (|phi| - sin|phi|)/|phi|^3 [phi]_x^2``.

    Parameters
    ----------
    pos_m : (3,) array
        Position of the body origin in the world, metres.
    quat : (4,) array
        Orientation, world from body, ``(w, x, y, z)``.
    twist_body : (6,) array
        ``(vx, vy, vz)`` in m/s and ``(wx, wy, wz)`` in rad/s, body frame.
    dt_s : float
        Step, seconds.
    """
    v = np.asarray(twist_body[:3], dtype=float) * dt_s
    phi = np.asarray(twist_body[3:], dtype=float) * dt_s
    ang = float(np.linalg.norm(phi))
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if ang < 1e-9:
        V = np.eye(3) + 0.5 * K
    else:
        V = np.eye(3) + (1 - math.cos(ang)) / ang**2 * K + (ang - math.sin(ang)) / ang**3 * (K @ K)
    R = matrix_from_quat(quat)
    new_pos = np.asarray(pos_m, dtype=float) + R @ (V @ v)
    new_q = quat_mul(np.asarray(quat, dtype=float), quat_from_axis_angle(phi))
    return new_pos, new_q / np.linalg.norm(new_q)


def yaw_from_quat(q: np.ndarray) -> float:
    """Heading of the body ``x`` axis in the world ``xy`` plane (rad, from world ``x`` toward ``y``)."""
    R = matrix_from_quat(q)
    return math.atan2(R[1, 0], R[0, 0])


def roll_pitch_from_quat(q: np.ndarray) -> tuple[float, float]:
    """ZYX Euler roll and pitch (rad)."""
    R = matrix_from_quat(q)
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    return roll, pitch
