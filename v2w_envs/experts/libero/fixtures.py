"""Fixture skills: drawers, microwave door, stove knob.

Fixture state is read from the joints (closed loop on the joint value), the
grasp points from the handle geoms, which move with the fixture.
"""

from __future__ import annotations

import numpy as np

from v2w_envs.experts.libero.skills import (
    CLOSE,
    closing_yaw,
    OPEN,
    Expert,
    Skill,
    move,
    rot_axis,
    set_gripper,
    top_down,
    travel,
    yaw_of,
)

DRAWER_HANDLE_GEOM = {"top": "g18", "middle": "g29", "bottom": "g40"}
DRAWER_OPEN_Q, DRAWER_CLOSED_Q = -0.14, 0.0  # LIBERO's thresholds on the slide joint


def horizontal_frame(approach) -> np.ndarray:
    """Gripper frame pointing along horizontal ``approach``, fingers closing vertically."""
    z = np.array([approach[0], approach[1], 0.0])
    z /= np.linalg.norm(z)
    y = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def _drawer(ex: Expert, region: str):
    """(cabinet, level, joint name, handle geom, pull direction) of a drawer region."""
    for level in DRAWER_HANDLE_GEOM:
        tag = f"_{level}_region"
        if region.endswith(tag):
            cab = region[: -len(tag)]
            joint = f"{cab}_{level}_level"
            m = ex.scene.env.model
            jid = m.joint(joint).id
            axis = ex.scene.env.data.xaxis[jid].copy()
            # Opening drives q negative: the drawer front moves along -axis.
            pull = -axis
            pull[2] = 0.0
            pull /= np.linalg.norm(pull)
            return cab, level, joint, f"{cab}_{DRAWER_HANDLE_GEOM[level]}", pull
    raise ValueError(f"{region!r} is not a drawer region")


DRAWER_TRAVEL = 0.16  # slide range of LIBERO's cabinet drawers (q from 0.0 to -0.16)


def drawer_open_box(ex: Expert, region: str) -> tuple[np.ndarray, np.ndarray]:
    """World AABB the drawer of ``region`` will occupy once pulled fully open.

    Used to plan around it before opening: an open drawer overhangs whatever
    stands in front of its cabinet.
    """
    scene = ex.scene
    m = scene.env.model
    _, _, joint, _, pull = _drawer(ex, region)
    body = m.jnt_bodyid[m.joint(joint).id]
    gids = []
    for g in range(m.ngeom):
        if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
            continue
        b = m.geom_bodyid[g]
        while b not in (0, body):
            b = m.body_parentid[b]
        if b == body:
            gids.append(g)
    lo, hi = scene.geom_boxes(gids)
    shift = pull * max(0.0, DRAWER_TRAVEL + scene.qpos(joint))
    return lo.min(axis=0) + shift, hi.max(axis=0) + shift


def open_drawer(ex: Expert, region: str, travel_z: float | None = None) -> Skill:
    """Grasp the handle bar with a horizontal gripper and pull until the drawer is open."""
    scene = ex.scene
    cab, level, joint, handle, pull = _drawer(ex, region)
    R = horizontal_frame(-pull)
    h = scene.geom_pos(handle)
    safe = travel_z if travel_z is not None else h[2] + 0.08
    ex.grip = OPEN
    yield from travel(ex, h + 0.09 * pull, R, safe_z=max(safe, h[2]), tol=0.015)
    yield from move(ex, lambda: scene.geom_pos(handle) - 0.005 * pull, R, tol=0.006, max_steps=40, kp=2.5,
                    max_speed=0.5)
    yield from set_gripper(ex, True, steps=8, rot=R)
    # Pull while tracking the handle, until the joint reports open (with margin).
    for _ in range(60):
        if scene.qpos(joint) < DRAWER_OPEN_Q - 0.012:
            break
        target = scene.geom_pos(handle) + 0.06 * pull
        target[2] = h[2]
        yield from move(ex, target, R, tol=0.001, max_steps=1, kp=1.5, max_speed=0.6)
    yield from set_gripper(ex, False, steps=5, rot=R)
    p = scene.eef_pos()
    yield from move(ex, p + 0.06 * pull, R, tol=0.02, max_steps=15)
    return scene.qpos(joint) < DRAWER_OPEN_Q


def close_drawer(ex: Expert, region: str, tilt: float = 0.0) -> Skill:
    """Push the drawer front (below the handle) with closed fingers until the joint reads closed."""
    scene = ex.scene
    cab, level, joint, handle, pull = _drawer(ex, region)
    R = horizontal_frame(-pull)
    h = scene.geom_pos(handle)
    ex.grip = CLOSE
    yield from travel(ex, h + 0.10 * pull + [0, 0, 0.0], R, safe_z=h[2] + 0.10, tol=0.02)
    for _ in range(80):
        if scene.qpos(joint) > DRAWER_CLOSED_Q + 0.004:
            break
        target = scene.geom_pos(handle) - 0.05 * pull
        target[2] = h[2]
        yield from move(ex, target, R, tol=0.001, max_steps=1, kp=1.5, max_speed=0.8)
    p = scene.eef_pos()
    yield from move(ex, p + 0.08 * pull, R, tol=0.02, max_steps=15)
    return scene.qpos(joint) > DRAWER_CLOSED_Q


def close_low_drawer(ex: Expert, region: str, tilt: float = 0.6, max_steps: int = 90) -> Skill:
    """Close a drawer that has another drawer right above it.

    A gripper pointing into the cabinet would put the 21 cm hand (fingers closing
    vertically) into the table. Instead the fingertips, pointing down and tilted
    ``tilt`` rad toward the push, press the handle bar's front, hand long along the
    front: the hand then stays just in front of the drawer above when the front is flush.
    """
    scene = ex.scene
    cab, level, joint, handle, pull = _drawer(ex, region)
    push = -pull
    yaw = closing_yaw(np.cross([0.0, 0.0, 1.0], push), yaw_of(scene.eef_mat()))  # fingers close along the bar
    R = rot_axis(np.cross(push, [0.0, 0.0, 1.0]), tilt) @ top_down(yaw)
    h = scene.geom_pos(handle)

    def at(depth):
        # grip site ``depth`` past the handle's front face (finger and bar ~2 cm thick together)
        p = scene.geom_pos(handle) + (depth - 0.02) * push
        p[2] = h[2]
        return p

    ex.grip = CLOSE
    yield from travel(ex, at(-0.04), R, safe_z=h[2] + 0.12, tol=0.012)
    for _ in range(max_steps):
        if scene.qpos(joint) > DRAWER_CLOSED_Q + 0.004:
            break
        yield from move(ex, at(0.03), R, tol=0.0, rtol=0.0, max_steps=1, kp=1.5, max_speed=0.8)
    p = scene.eef_pos()
    yield from move(ex, p - 0.05 * push + [0, 0, 0.04], R, tol=0.02, max_steps=15)
    return scene.qpos(joint) > DRAWER_CLOSED_Q


def close_region(ex: Expert, name: str) -> Skill:
    if name.startswith("microwave"):
        return (yield from close_microwave(ex, name))
    return (yield from close_drawer(ex, name))


def turn_on_stove(ex: Expert, stove: str, twist: float = 1.1) -> Skill:
    """Pinch the knob bar top-down and twist it about the (vertical) hinge."""
    scene = ex.scene
    joint = f"{stove}_button"
    m, d = scene.env.model, scene.env.data
    jid = m.joint(joint).id
    body = m.jnt_bodyid[jid]
    # The knob's bar: the collision geoms of the knob body, spread along one axis.
    gids = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body and (m.geom_contype[g] or m.geom_conaffinity[g])]
    pts = d.geom_xpos[gids]
    span = pts.max(0) - pts.min(0)
    bar = np.array([1.0, 0.0, 0.0]) if span[0] >= span[1] else np.array([0.0, 1.0, 0.0])
    center = (pts.max(0) + pts.min(0)) / 2
    axis = d.xaxis[jid]
    sign = 1.0 if axis[2] > 0 else -1.0
    # Fingers close across the bar (perpendicular to it).
    perp = np.array([-bar[1], bar[0], 0.0])
    from v2w_envs.experts.libero.skills import closing_yaw

    yaw0 = closing_yaw(perp, yaw_of(scene.eef_mat()))
    grasp = np.r_[center[:2], pts[:, 2].max() + 0.005]
    ex.grip = OPEN
    yield from travel(ex, grasp + [0, 0, 0.06], top_down(yaw0), safe_z=grasp[2] + 0.08, tol=0.012)
    yield from move(ex, grasp, top_down(yaw0), tol=0.006, max_steps=30, kp=2.5, max_speed=0.6)
    yield from set_gripper(ex, True, steps=8, rot=top_down(yaw0))
    for _ in range(60):
        if scene.qpos(joint) > 0.65:
            break
        q = scene.qpos(joint)
        yaw = yaw0 + sign * min(twist, q + 0.5)
        yield from move(ex, grasp, top_down(yaw), tol=0.0, rtol=0.0, max_steps=1, kp=2.0)
    yield from set_gripper(ex, False, steps=5)
    p = scene.eef_pos()
    yield from move(ex, p + [0, 0, 0.08], None, tol=0.02, max_steps=15)
    return scene.qpos(joint) >= 0.5


def close_microwave(ex: Expert, name: str = "microwave_1", max_steps: int = 120) -> Skill:
    """Push the door's outer face along its arc, closed loop on the hinge angle.

    Only the closed fingertips touch the door, near its top edge: the hand stays above
    the door (and above the microwave's top once the door is shut), so the wrist keeps
    one yaw. A yaw that followed the door turned the wrist by the whole swing (up to
    1.96 rad open) and stalled the arm against its joint limits.
    """
    scene = ex.scene
    m, d = scene.env.model, scene.env.data
    joint = f"{name}_microjoint"
    jid = m.joint(joint).id
    top = max(float(scene.geom_box(f"{name}_g17")[1][2]), float(scene.geom_box(f"{name}_g6")[1][2]))
    z = top - 0.015  # hand underside (2.4 cm above the grip site) ~1 cm above door and cabinet tops
    # q rises toward closed (> -0.005): the face moves along axis x (p - anchor).
    def contact_and_tangent():
        a, axis = d.xanchor[jid].copy(), d.xaxis[jid].copy()
        p = scene.geom_pos(f"{name}_g17")
        rvec = p - a
        rvec[2] = 0.0
        t = np.cross(axis, rvec)
        t /= max(np.linalg.norm(t), 1e-6)
        point = a + 0.8 * rvec
        return np.r_[point[:2], z], t

    point, t = contact_and_tangent()
    R = top_down(yaw_of(scene.eef_mat()))
    ex.grip = CLOSE
    yield from travel(ex, point - 0.07 * t, R, safe_z=z + 0.15, tol=0.015)
    for _ in range(max_steps):
        if scene.qpos(joint) > -0.005 + 0.003:
            break
        point, t = contact_and_tangent()
        yield from move(ex, point + 0.03 * t, R, tol=0.0, max_steps=1, kp=1.5, max_speed=0.7)
    p = scene.eef_pos()
    yield from move(ex, p - 0.05 * t + [0, 0, 0.05], R, tol=0.02, max_steps=15)
    return scene.qpos(joint) > -0.005


def push_object(ex: Expert, obj: str, goal_xy, max_steps: int = 160, standoff: float = 0.03) -> Skill:
    """Push ``obj`` along the table with the closed fingers until its origin reaches ``goal_xy``.

    The contact point is re-aimed every step (behind the object, on the line to
    the goal), so sideways drift is corrected; the speed drops near the goal
    because the BDDL region can be as small as 2 cm.
    """
    scene = ex.scene
    def goal():
        return np.asarray(goal_xy() if callable(goal_xy) else goal_xy, dtype=np.float64)[:2]

    lo, hi = scene.aabb(obj)
    r = float(max(hi[:2] - lo[:2]) / 2)
    z = lo[2] + 0.012
    R = top_down(yaw_of(scene.eef_mat()))

    def direction():
        d = goal() - scene.obj_pos(obj)[:2]
        return d / max(np.linalg.norm(d), 1e-6)

    u = direction()
    # The hand is 21 cm long across the fingers: keep that length along the push
    # line, where it sweeps only the object's own path.
    from v2w_envs.experts.libero.skills import closing_yaw

    R = top_down(closing_yaw(u, yaw_of(scene.eef_mat())))
    start = np.r_[scene.obj_pos(obj)[:2] - u * (r + standoff), z]
    ex.grip = CLOSE
    yield from travel(ex, start, R, safe_z=hi[2] + 0.18, tol=0.01)  # clear of tall bottles
    for _ in range(max_steps):
        d = goal() - scene.obj_pos(obj)[:2]
        dist = float(np.linalg.norm(d))
        if dist < 0.003:
            break
        u = d / max(dist, 1e-6)
        contact = scene.obj_pos(obj)[:2] - u * (r + 0.005)
        target = np.r_[contact + u * min(dist, 0.03), z]
        # Lateral error from the push line: step sideways before pushing on.
        yield from move(ex, target, R, tol=0.0, max_steps=1, kp=1.2, max_speed=0.5 if dist > 0.03 else 0.2)
    p = scene.eef_pos()
    yield from move(ex, np.r_[p[:2] - 0.03 * u, p[2] + 0.08], R, tol=0.02, max_steps=20)
    return True
