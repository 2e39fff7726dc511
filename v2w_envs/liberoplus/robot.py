"""Robot factor: the arm's initial joint configuration perturbed.

Each of the 7 arm joints is offset by ``+-U(0.5, 1) * (0.08 + 0.27 s)`` rad for
unit strength ``s`` (0, 1], signs and fractions from the variant's seed. A draw
is kept only if it is

- within every joint's range by a 0.1 rad margin (the controller is not born at a limit),
- collision-free: no contact appears that the unperturbed start did not have,
- reachable: the end effector stays within 0.3 m of its nominal start and at
  least 5 cm above the surface below the nominal start (so the workspace is still in reach).

Otherwise the next draw of the same seed is tried, shrinking the offsets by 10%
every 5 draws; the first valid draw is used, so a (variant, trial) always gives
the same start.
"""

from __future__ import annotations

import mujoco
import numpy as np

from v2w_envs.geometry import ray_down

LIMIT_MARGIN = 0.1  # rad
MAX_EEF_SHIFT = 0.3  # m
MIN_EEF_ABOVE_TABLE = 0.05  # m
MAX_DRAWS = 40


def _is_robot(model, geom: int) -> bool:
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[geom])) or ""
    return name.startswith(("robot0_", "gripper0_"))


def contact_pairs(model, data, robot_only: bool = True) -> set[tuple[int, int]]:
    pairs = set()
    for c in data.contact[: data.ncon]:
        a, b = int(c.geom1), int(c.geom2)
        if c.dist > 0:  # within margin, not touching
            continue
        if robot_only and not (_is_robot(model, a) or _is_robot(model, b)):
            continue
        pairs.add((min(a, b), max(a, b)))
    return pairs


def surface_below(model, data, point) -> float:
    """Height of the first non-robot surface straight below ``point`` (the table, or what stands on it)."""
    z, _ = ray_down(model, data, point, lambda g: _is_robot(model, g))  # step through the arm's own geoms
    return 0.0 if z is None else z


def parameters(seed: int, strength: float, n_joints: int = 7) -> dict:
    s = float(strength)
    return {"max_offset_rad": 0.08 + 0.27 * s, "n_joints": n_joints, "seed": int(seed)}


def apply(robosuite_env, seed: int, strength: float, trial: int) -> dict:
    """Perturb the arm of ``robosuite_env`` (already in its start state); returns the offsets."""
    sim = robosuite_env.sim
    model, data = sim.model._model, sim.data._data
    robot = robosuite_env.robots[0]
    qadr = np.asarray(robot._ref_joint_pos_indexes)
    vadr = np.asarray(robot._ref_joint_vel_indexes)
    jids = [model.joint(name).id for name in robot.robot_joints]
    lo, hi = model.jnt_range[jids, 0] + LIMIT_MARGIN, model.jnt_range[jids, 1] - LIMIT_MARGIN
    eef_site = robot.eef_site_id if hasattr(robot, "eef_site_id") else model.site("gripper0_grip_site").id

    mujoco.mj_forward(model, data)
    q0 = data.qpos[qadr].copy()
    eef0 = data.site_xpos[eef_site].copy()
    allowed = contact_pairs(model, data)
    table_z = surface_below(model, data, eef0)
    p = parameters(seed, strength, len(qadr))
    rng = np.random.default_rng([seed, 2, trial])
    for draw in range(MAX_DRAWS):
        scale = p["max_offset_rad"] * 0.9 ** (draw // 5)
        offset = rng.choice([-1.0, 1.0], len(qadr)) * rng.uniform(0.5, 1.0, len(qadr)) * scale
        q = q0 + offset
        if np.any(q < lo) or np.any(q > hi):
            continue
        data.qpos[qadr] = q
        data.qvel[vadr] = 0.0
        mujoco.mj_forward(model, data)
        eef = data.site_xpos[eef_site]
        new_contacts = contact_pairs(model, data) - allowed
        if (not new_contacts and np.linalg.norm(eef - eef0) <= MAX_EEF_SHIFT
                and eef[2] >= table_z + MIN_EEF_ABOVE_TABLE):
            return {**p, "draw": draw, "offset_rad": offset.round(4).tolist(),
                    "eef_shift_m": round(float(np.linalg.norm(eef - eef0)), 4)}
    data.qpos[qadr] = q0
    mujoco.mj_forward(model, data)
    raise RuntimeError(f"robot perturbation: no collision-free, reachable draw in {MAX_DRAWS} tries "
                       f"(seed {seed}, strength {strength}, trial {trial})")
