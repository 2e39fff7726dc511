"""Rotations, quaternions and downward ray casts shared by the experts and the LIBERO-Plus factors.

Quaternions are MuJoCo's ``(w, x, y, z)`` unless a name says ``xyzw`` (robosuite's
observation order). MuJoCo is imported on first use only.
"""

from __future__ import annotations

import numpy as np

DOWN = np.array([0.0, 0.0, -1.0])
RAY_STEP = 1e-4  # m past each hit, so the next cast starts below the geom it went through


def rotation_about(axis, angle: float) -> np.ndarray:
    """The 3x3 rotation by ``angle`` (rad) about ``axis`` (Rodrigues' formula)."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def quat_about(axis: str, angle: float) -> np.ndarray:
    """The ``(w, x, y, z)`` quaternion of a rotation by ``angle`` about the world ``"x"``, ``"y"`` or ``"z"`` axis."""
    q = np.zeros(4)
    q[0] = np.cos(angle / 2)
    q["xyz".index(axis) + 1] = np.sin(angle / 2)
    return q


def quat_mul(a, b) -> np.ndarray:
    """``a * b`` of two ``(w, x, y, z)`` quaternions (MuJoCo's product)."""
    import mujoco

    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def quat_xyzw_to_mat(q) -> np.ndarray:
    """The 3x3 rotation of an ``(x, y, z, w)`` quaternion (robosuite's order); need not be normalised."""
    x, y, z, w = (float(v) for v in q)
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def ray_down(model, data, origin, passes_through, exclude_body: int = -1, max_hits: int = 50):
    """Cast straight down from ``origin``, looking through geoms ``passes_through(geom_id)`` accepts.

    Returns ``(z, geom_id)``: ``z`` is the origin height of the cast that would start
    just below the hit (``RAY_STEP`` under the surface), ``geom_id`` the geom hit;
    ``(None, -1)`` if nothing (else) is below.
    """
    import mujoco

    origin = np.array(origin, dtype=np.float64)
    geomid = np.zeros(1, np.int32)
    for _ in range(max_hits):
        dist = mujoco.mj_ray(model, data, origin, DOWN, None, 1, exclude_body, geomid)
        if dist < 0:
            return None, -1
        origin[2] -= dist + RAY_STEP
        if not passes_through(int(geomid[0])):
            return float(origin[2]), int(geomid[0])
    return None, -1
