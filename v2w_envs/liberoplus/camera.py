"""Camera factor: the agentview camera orbits its look-at point, rolls and zooms.

The look-at point is where the camera's optical axis meets the scene (a ray
cast), so the table stays in view. Per unit strength ``s`` (0, 1]: yaw about the
vertical +-(6 + 18 s) deg, elevation +-(3 + 9 s) deg, distance x(1 +- (0.04 + 0.16 s)),
roll +-(1 + 5 s) deg, field of view 45 +- (3 + 12 s) deg; every sign and the
fraction of each range (0.6-1.0) are drawn from the variant's seed. Only the
agentview camera moves (the wrist camera is rigidly mounted on the hand).
"""

from __future__ import annotations

import mujoco
import numpy as np

from v2w_envs.geometry import rotation_about

CAMERA = "agentview"


def parameters(seed: int, strength: float) -> dict:
    rng = np.random.default_rng([seed, 1])
    s = float(strength)

    def draw(base, slope):  # a magnitude in 60-100% of the range, random sign
        return float(rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 1.0) * (base + slope * s))

    return {
        "yaw_deg": draw(6.0, 18.0),
        "pitch_deg": draw(3.0, 9.0),
        "distance_scale": 1.0 + draw(0.04, 0.16),
        "roll_deg": draw(1.0, 5.0),
        "fovy_delta_deg": draw(3.0, 12.0),
    }


def apply(model, data, seed: int, strength: float) -> dict:
    """Move the agentview camera in ``model`` (a fixed world camera); returns what was applied."""
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
    if cid < 0:
        raise RuntimeError(f"the scene has no {CAMERA!r} camera")
    if model.cam_bodyid[cid] != 0:
        raise RuntimeError(f"camera {CAMERA!r} is not a world camera; cannot orbit it")
    p = parameters(seed, strength)
    pos = model.cam_pos[cid].copy()
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, model.cam_quat[cid])
    mat = mat.reshape(3, 3)
    forward = -mat[:, 2]  # MuJoCo cameras look along their -z axis
    geomid = np.zeros(1, np.int32)
    mujoco.mj_forward(model, data)
    dist = mujoco.mj_ray(model, data, pos, forward, None, 1, -1, geomid)
    if not 0.1 < dist < 5.0:
        dist = 1.0  # nothing hit: orbit a point 1 m ahead
    target = pos + dist * forward

    offset = pos - target
    offset = rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(p["yaw_deg"])) @ offset
    side = np.cross(offset, [0.0, 0.0, 1.0])
    offset = rotation_about(side, np.radians(p["pitch_deg"])) @ offset
    new_pos = target + offset * p["distance_scale"]

    f = target - new_pos
    f /= np.linalg.norm(f)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    roll = rotation_about(f, np.radians(p["roll_deg"]))
    r_cam = np.stack([roll @ right, roll @ up, -f], axis=1)  # columns: camera x, y, z
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r_cam.reshape(-1))
    model.cam_pos[cid] = new_pos
    model.cam_quat[cid] = quat
    model.cam_fovy[cid] = float(np.clip(model.cam_fovy[cid] + p["fovy_delta_deg"], 20.0, 90.0))
    return {**p, "pos": new_pos.round(4).tolist(), "fovy": float(model.cam_fovy[cid])}
