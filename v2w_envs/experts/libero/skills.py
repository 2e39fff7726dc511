"""Skill library of the scripted LIBERO experts.

Every skill is a generator that yields one 7-D OSC_POSE action per env step and
reads the privileged scene state again after each step (closed loop). Skills
compose with ``yield from``; a skill's return value tells whether it reached
its goal. Actions are deltas in the world frame: |a| = 1 is 5 cm or 0.5 rad.
"""

from __future__ import annotations

from typing import Callable, Iterator, Union

import numpy as np

from v2w_envs.experts.libero.scene import Scene

POS_SCALE = 0.05  # metres per unit action
ROT_SCALE = 0.5  # radians per unit action
OPEN, CLOSE = -1.0, 1.0
# Top-down grasp frame: gripper z down, fingers closing along world y at yaw 0.
TOP_DOWN = np.diag([1.0, -1.0, -1.0])

Vec = Union[np.ndarray, Callable[[], np.ndarray]]
Skill = Iterator[np.ndarray]


# ------------------------------------------------------------------ rotation math
def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_axis(axis, angle: float) -> np.ndarray:
    """Rodrigues: rotation by ``angle`` about unit ``axis``."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def mat_to_axis_angle(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (axis * angle, angle in [0, pi]) of a rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    if angle < 1e-7:
        return np.zeros(3)
    if np.pi - angle < 1e-4:
        # Near pi the antisymmetric part vanishes: take the axis from R + I.
        M = (R + np.eye(3)) / 2.0
        axis = M[np.argmax(np.diag(M))]
        anti = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        if axis @ anti < 0:  # the residual antisymmetric part still tells the sign
            axis = -axis
        return axis / np.linalg.norm(axis) * angle
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2.0 * np.sin(angle))
    return w * angle


def rotation_error(R_target: np.ndarray, R_current: np.ndarray) -> np.ndarray:
    """World-frame axis-angle that takes ``R_current`` to ``R_target`` (OSC's delta convention)."""
    return mat_to_axis_angle(R_target @ R_current.T)


def top_down(yaw: float = 0.0) -> np.ndarray:
    return rot_z(yaw) @ TOP_DOWN


def closing_yaw(direction, current_yaw: float = 0.0) -> float:
    """Yaw of a top-down grasp whose fingers close along horizontal ``direction``.

    A parallel gripper is symmetric under a half turn, so return the solution
    nearest the current yaw (and within [-pi/2, pi/2] of it) to avoid big wrist turns.
    """
    dx, dy = float(direction[0]), float(direction[1])
    # top_down(yaw)[:, 1] = (sin yaw, -cos yaw, 0)
    yaw = np.arctan2(dx, -dy)
    while yaw - current_yaw > np.pi / 2:
        yaw -= np.pi
    while yaw - current_yaw < -np.pi / 2:
        yaw += np.pi
    return float(yaw)


def yaw_of(R: np.ndarray) -> float:
    """Yaw of a (near) top-down gripper frame, from its x axis."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def _value(v):
    return v() if callable(v) else v


# ------------------------------------------------------------------ controller
def servo_action(scene: Scene, pos, rot, grip: float, kp: float = 1.5, kr: float = 1.5,
                 max_speed: float = 1.0) -> np.ndarray:
    """Saturating P-control toward a world pose, as a clipped OSC delta action."""
    a = np.zeros(7)
    err = np.asarray(pos, dtype=np.float64) - scene.eef_pos()
    a[:3] = np.clip(kp * err / POS_SCALE, -max_speed, max_speed)
    if rot is not None:
        a[3:6] = np.clip(kr * rotation_error(rot, scene.eef_mat()) / ROT_SCALE, -1.0, 1.0)
    a[6] = grip
    return np.clip(a, -1.0, 1.0)


class Expert:
    """Mutable state shared by the skills of one episode (the held grip command)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.grip = OPEN
        self.steps = 0
        self.trace: list = []  # (step, target, reached): for debugging failed episodes
        self.placed: set = set()  # objects already put where the goal wants them


def move(ex: Expert, pos: Vec, rot=None, *, tol: float = 0.01, rtol: float = 0.1, max_steps: int = 60,
         kp: float = 1.5, max_speed: float = 1.0, grip: float | None = None) -> Skill:
    """Servo the gripper site to ``pos`` (and orientation ``rot``); both may be callables."""
    if grip is not None:
        ex.grip = grip
    for _ in range(max_steps):
        p = np.asarray(_value(pos), dtype=np.float64)
        R = _value(rot)
        ok = np.linalg.norm(p - ex.scene.eef_pos()) < tol
        if R is not None:
            ok = ok and np.linalg.norm(rotation_error(R, ex.scene.eef_mat())) < rtol
        if ok:
            ex.trace.append((ex.steps, p.round(3).tolist(), True))
            return True
        yield servo_action(ex.scene, p, R, ex.grip, kp=kp, max_speed=max_speed)
    if max_steps > 1:
        ex.trace.append((ex.steps, p.round(3).tolist(), False, ex.scene.eef_pos().round(3).tolist()))
    return False


def hold(ex: Expert, steps: int, grip: float | None = None, rot=None) -> Skill:
    """Stay put for ``steps`` steps (e.g. while the fingers close)."""
    if grip is not None:
        ex.grip = grip
    p = ex.scene.eef_pos()
    R = ex.scene.eef_mat() if rot is None else rot
    for _ in range(steps):
        yield servo_action(ex.scene, p, R, ex.grip, kp=3.0)
    return True


def set_gripper(ex: Expert, close: bool, steps: int = 10, rot=None) -> Skill:
    yield from hold(ex, steps, CLOSE if close else OPEN, rot)
    return True


def travel(ex: Expert, pos: Vec, rot=None, *, safe_z: float, tol: float = 0.01, max_steps: int = 120,
           via_tol: float = 0.03) -> Skill:
    """Move at a safe height: rise to ``safe_z``, cross, then descend to ``pos``.

    The via points use a loose tolerance; the horizontal leg also lets the wrist
    turn to ``rot`` so the descent only corrects the residual.
    """
    p_now = ex.scene.eef_pos()
    if p_now[2] < safe_z - via_tol:
        yield from move(ex, lambda: np.r_[p_now[:2], safe_z + 0.01], rot, tol=via_tol, rtol=10.0,
                        max_steps=max_steps // 3)
    yield from move(ex, lambda: np.r_[np.asarray(_value(pos))[:2], max(safe_z, np.asarray(_value(pos))[2])],
                    rot, tol=via_tol, rtol=0.3, max_steps=max_steps // 2)
    return (yield from move(ex, pos, rot, tol=tol, max_steps=max_steps // 2))
