"""Grasp selection, pick and place, built on the primitive skills."""

from __future__ import annotations

import numpy as np

from v2w_envs.experts.libero.skills import (
    CLOSE,
    OPEN,
    Expert,
    Skill,
    closing_yaw,
    hold,
    move,
    set_gripper,
    top_down,
    travel,
    yaw_of,
)

RIM_OBJECTS = ("akita_black_bowl", "plate", "porcelain_mug", "white_yellow_mug", "red_coffee_mug")
MAX_OPENING = 0.075  # fingers' usable span (m)
OPEN_WIDTH = 0.08  # finger opening when fully open (m)
GRIPPER_TRAVEL_STEPS = 8  # env steps of a +1 gripper command from fully open to the closed target


class Grasp:
    """A top-down grasp: gripper-site position and yaw, plus how far to pre-approach."""

    def __init__(self, pos, yaw: float, approach: float = 0.08, tilt=None, width: float | None = None):
        self.pos = np.asarray(pos, dtype=np.float64)
        self.yaw = float(yaw)
        self.approach = approach
        self.tilt = tilt  # optional extra rotation (world frame) applied after the yaw
        self.width = width  # fingers pre-closed to this opening (m) before the descent; None: fully open

    @property
    def rot(self) -> np.ndarray:
        R = top_down(self.yaw)
        return R if self.tilt is None else self.tilt @ R


def _kind(obj: str) -> str:
    for prefix in RIM_OBJECTS:
        if obj.startswith(prefix):
            return "rim"
    if obj.startswith("moka_pot"):
        return "moka"
    if obj.startswith("wine_bottle"):
        return "bottle"
    return "box"


def cup_center(scene, obj: str) -> np.ndarray:
    """Centre of a bowl or mug's cup: the AABB centre, minus a mug's handle side."""
    lo, hi = scene.aabb(obj)
    c = (lo + hi) / 2
    ext = hi - lo
    if not obj.startswith("akita_black_bowl") and abs(ext[0] - ext[1]) > 0.02:
        # The handle sticks out along the long horizontal axis; the cup is the
        # square part at the far end from the handle. Find the handle side from
        # the body origin, which sits nearer the cup for LIBERO's mugs.
        ax = int(np.argmax(ext[:2]))
        r = ext[1 - ax] / 2
        body = scene.obj_pos(obj)
        if body[ax] < c[ax]:
            c[ax] = lo[ax] + r
        else:
            c[ax] = hi[ax] - r
    return c


def grasp_for(ex: Expert, obj: str, prefer=None) -> Grasp:
    """Choose a top-down grasp of ``obj`` from its current pose and shape."""
    scene = ex.scene
    lo, hi = scene.aabb(obj)
    ext = hi - lo
    cur_yaw = yaw_of(scene.eef_mat())
    kind = _kind(obj)
    if kind == "rim":
        if prefer is not None:
            return rim_grasp(scene, obj, prefer, cur_yaw)
        return best_rim_grasp(scene, obj, cur_yaw)[0]
    if kind == "moka":
        # Pinch the handle bar across it. The handle is the far end of the pot's
        # long horizontal axis, on the side away from the body origin (pot axis).
        body = scene.obj_pos(obj)
        ax = int(np.argmax(ext[:2]))
        bar = np.zeros(3)
        bar[ax] = -1.0 if body[ax] - lo[ax] > hi[ax] - body[ax] else 1.0
        handle = body + 0.073 * bar + np.array([0.0, 0.0, 0.049])
        perp = np.array([-bar[1], bar[0], 0.0])
        return Grasp(handle, closing_yaw(perp, cur_yaw))
    if kind == "bottle":
        c = (lo + hi) / 2
        return Grasp(np.r_[c[:2], hi[2] - 0.03], cur_yaw)
    # Box-like: close across the thinner horizontal side of the object's own frame.
    R = scene.obj_mat(obj)
    up = int(np.argmax(np.abs(R[2])))
    horiz = [i for i in range(3) if i != up]
    lo_l, hi_l = local_extent(scene, obj)
    ext_l = hi_l - lo_l
    thin = horiz[0] if ext_l[horiz[0]] <= ext_l[horiz[1]] else horiz[1]
    direction = R[:, thin]
    c = (lo + hi) / 2
    depth = min(0.03, ext[2] / 2)
    return Grasp(np.r_[c[:2], hi[2] - depth], closing_yaw(direction, cur_yaw))


# Panda hand collision volume in the top-down grasp frame, relative to the grip site
# (measured from the model's hand and finger geoms): (along the closing axis, across
# it, z range above the site). The hand box is the wide part; the open fingers are narrow.
HAND_MARGIN = 0.01  # geom AABBs and drawer travel are estimates: keep the hand this far off
HAND_BOXES = ((0.106, 0.036, 0.020, 0.126), (0.070, 0.014, -0.012, 0.052))


def hand_clearance(scene, obj: str, pos, yaw: float, ignore_below: float | None = None,
                   extra=(), sweep: float = 0.25, boxes=HAND_BOXES) -> float:
    """Signed gap (m) between the open hand descending onto a top-down grasp ``(pos, yaw)``
    and the nearest collision geom other than ``obj``'s and the robot's (negative: overlap).

    The hand's volume is swept ``sweep`` m upward: it comes down from above, so whatever
    hangs over the grasp (an open drawer) is hit on the way. ``extra``: more (lo, hi)
    boxes, e.g. where a fixture will be. Geoms whose top lies below ``ignore_below``
    (default: 1.5 cm under the grip site) are supports and do not count.
    """
    lo_o, hi_o = scene.obstacle_boxes(exclude=obj)
    if len(extra):
        lo_o = np.vstack([lo_o] + [np.asarray(b[0], dtype=np.float64)[None] for b in extra])
        hi_o = np.vstack([hi_o] + [np.asarray(b[1], dtype=np.float64)[None] for b in extra])
    floor = (pos[2] - 0.015) if ignore_below is None else ignore_below
    keep = hi_o[:, 2] > floor
    return hand_gap(lo_o[keep], hi_o[keep], pos, yaw, sweep, boxes)


def hand_gap(lo_o, hi_o, pos, yaw: float, sweep: float = 0.25, boxes=HAND_BOXES) -> float:
    """Signed gap (m) between the hand volume of a top-down grasp ``(pos, yaw)``, swept
    ``sweep`` m upward, and the boxes ``(lo_o, hi_o)`` (shape (n, 3) each); 1.0 if none."""
    if not len(lo_o):
        return 1.0
    c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
    best = 1.0
    for along, across, z0, z1 in boxes:
        # top_down(yaw) closes the fingers along (sin yaw, -cos yaw): world half extents.
        half = np.array([along * s + across * c, along * c + across * s])
        lo = np.r_[pos[:2] - half, pos[2] + z0]
        hi = np.r_[pos[:2] + half, pos[2] + z1 + sweep]
        gap = np.maximum(lo_o - hi, lo - hi_o).max(axis=1)
        best = min(best, float(gap.min()))
    return best


def rim_grasp(scene, obj: str, u, cur_yaw: float = 0.0, center=None) -> "Grasp":
    """Rim pinch of a bowl or mug on side ``u`` (unit, horizontal) of its cup."""
    lo, hi = scene.aabb(obj)
    ext = hi - lo
    c = cup_center(scene, obj) if center is None else np.asarray(center, dtype=np.float64)
    r = min(ext[0], ext[1]) / 2
    z = max(hi[2] - 0.028, lo[2] + 0.012)  # deep, but fingertips off the table
    u = np.asarray(u, dtype=np.float64)
    u = u / np.linalg.norm(u[:2])
    # Pads straddle the wall slightly off-centre (outward): the inner pad drags
    # the wall onto the outer one, which tolerates cm-level position error.
    return Grasp(np.r_[c[:2] + (r + 0.005) * u[:2], z], closing_yaw(u, cur_yaw))


RIM_SIDES = ((-1, 0, 0), (0, 1, 0), (0, -1, 0), (1, 0, 0))


def best_rim_grasp(scene, obj: str, cur_yaw: float = 0.0, extra=(), center=None) -> tuple["Grasp", float]:
    """The rim grasp with most room for the outer finger and the hand, and its hand gap.

    The near side (-x, toward the robot) wins ties: far grasps strain the wrist.
    """
    best, best_score, best_gap = None, -np.inf, None
    for v in RIM_SIDES:
        g = rim_grasp(scene, obj, v, cur_yaw, center)
        room = min(clearance(scene, obj, g.pos), 0.06)
        gap = hand_clearance(scene, obj, g.pos, g.yaw, extra=extra)
        # A hand descending within HAND_MARGIN of a fixture or object counts heavily against a side.
        score = room + 10.0 * min(gap - HAND_MARGIN, 0.0) + (0.01 if v[0] < 0 else 0.0) - (0.02 if v[0] > 0 else 0.0)
        if score > best_score:
            best, best_score, best_gap = g, score, gap
    return best, best_gap


def clearance(scene, obj: str, p) -> float:
    """Horizontal distance from point ``p`` to the nearest other object standing
    above ``p``'s height minus 1 cm (a support under the object doesn't count)."""
    best = 1.0
    for other in scene.raw.env.objects_dict:
        if other == obj:
            continue
        lo, hi = scene.aabb(other)
        if hi[2] < p[2] - 0.01:
            continue
        d = np.maximum(np.maximum(lo[:2] - p[:2], p[:2] - hi[:2]), 0.0)
        best = min(best, float(np.linalg.norm(d)))
    return best


def local_extent(scene, obj: str):
    """Object AABB in its own body frame (cached: rigid objects)."""
    key = ("local", obj)
    if key not in scene._aabb_cache:
        m, d = scene.env.model, scene.env.data
        ids = scene._geoms(obj)
        body = scene.obj_pos(obj)
        Rb = scene.obj_mat(obj)
        pts = []
        for g in ids:
            Rg = d.geom_xmat[g].reshape(3, 3)
            c = d.geom_xpos[g] + Rg @ m.geom_aabb[g, :3]
            h = m.geom_aabb[g, 3:]
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        pts.append(Rb.T @ (c + Rg @ (h * [sx, sy, sz]) - body))
        pts = np.asarray(pts)
        scene._aabb_cache[key] = (pts.min(0), pts.max(0))
    return scene._aabb_cache[key]


def pick(ex: Expert, obj: str, *, safe_z: float, lift_z: float | None = None, prefer=None,
         grasp: Grasp | None = None) -> Skill:
    """Approach from above at a safe height, descend, close, lift to ``lift_z``."""
    g = grasp or grasp_for(ex, obj, prefer)
    R = g.rot
    above = g.pos + np.array([0.0, 0.0, g.approach])
    ex.grip = OPEN
    yield from travel(ex, above, R, safe_z=max(safe_z, above[2]), tol=0.015)
    if g.width is not None:
        # Narrow the open fingers, then hold that opening (action 0). The command is
        # integrated (fully open to closed in GRIPPER_TRAVEL_STEPS steps) and the fingers
        # lag it, so the number of closing steps is counted rather than the width watched.
        ex.grip = CLOSE
        n = int(round(GRIPPER_TRAVEL_STEPS * (1.0 - g.width / OPEN_WIDTH)))
        yield from hold(ex, max(n, 0), rot=R)
        ex.grip = 0.0
    yield from move(ex, g.pos, R, tol=0.004, max_steps=40, kp=3.0, max_speed=0.6)
    yield from set_gripper(ex, True, steps=8, rot=R)
    top = max(lift_z if lift_z is not None else safe_z, g.pos[2] + 0.06)  # never press back down
    z0 = ex.scene.obj_pos(obj)[2]
    yield from move(ex, np.r_[g.pos[:2], top], R, tol=0.02, max_steps=40)
    # Lifted at all? (A rim-held bowl hangs tilted, so its lowest point may barely rise.)
    return bool(ex.scene.obj_pos(obj)[2] > z0 + 0.015)


def holding(ex: Expert, obj: str) -> bool:
    """The fingers are closed on something and the object is off its support."""
    return ex.scene.gripper_width() > 0.002 and ex.grip == CLOSE


def eef_for_origin(scene, obj: str, target):
    """A moving end-effector goal that brings the held ``obj``'s body origin to ``target``
    (a point, or a callable giving one): the object's offset from the gripper is re-read
    every step, so a grasp that slipped or swung still lands on target."""
    def f():
        off = scene.obj_pos(obj) - scene.eef_pos()
        return np.asarray(target() if callable(target) else target) - off
    return f


def place(ex: Expert, obj: str, target_xy, *, bottom_z: float, safe_z: float, rot=None,
          release_steps: int = 6, retreat: float = 0.08, xy_tol: float = 0.01, lower_steps: int = 40) -> Skill:
    """Carry the held ``obj`` so its body origin lands over ``target_xy`` and its
    bottom at ``bottom_z``; open and retreat upward.

    The object's offset from the gripper is re-measured every step, so a grasp
    that slipped or swung still lands on target.
    """
    scene = ex.scene
    R = rot if rot is not None else scene.eef_mat()

    def eef_goal(z_bottom):
        def f():
            lo, _ = scene.aabb(obj)
            off = scene.obj_pos(obj) - scene.eef_pos()
            if np.linalg.norm(off[:2]) > 0.15:  # dropped: stay put, the caller retries
                return scene.eef_pos()
            gap = scene.eef_pos()[2] - lo[2]
            xy = np.asarray(f_target())[:2] - off[:2]
            return np.r_[xy, z_bottom + gap]
        return f

    f_target = target_xy if callable(target_xy) else (lambda: target_xy)
    p_now = scene.eef_pos()
    if p_now[2] < safe_z - 0.03:
        yield from move(ex, np.r_[p_now[:2], safe_z], R, tol=0.03, rtol=10.0, max_steps=40)
    hi_goal = eef_goal(bottom_z + 0.06)
    yield from move(ex, lambda: np.r_[hi_goal()[:2], max(safe_z, hi_goal()[2])], R, tol=0.03, rtol=0.3,
                    max_steps=60)
    yield from move(ex, hi_goal, R, tol=xy_tol + 0.01, max_steps=40)
    yield from move(ex, eef_goal(bottom_z), R, tol=xy_tol, max_steps=lower_steps, kp=1.2, max_speed=0.6)
    yield from set_gripper(ex, False, steps=release_steps, rot=R)
    p = scene.eef_pos()
    yield from move(ex, p + np.array([0, 0, retreat]), R, tol=0.02, max_steps=20)
    return True
