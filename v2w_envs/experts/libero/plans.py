"""Task plans: skill compositions derived from the BDDL goal, with per-task plans
for the fixture tasks and multi-step Long tasks."""

from __future__ import annotations

import numpy as np

from v2w_envs.experts.libero import fixtures
from v2w_envs.experts.libero.manip import (
    HAND_BOXES,
    HAND_MARGIN,
    Grasp,
    _kind,
    best_rim_grasp,
    cup_center,
    eef_for_origin,
    grasp_for,
    hand_clearance,
    hand_gap,
    local_extent,
    pick,
    place,
    rim_grasp,
)
from v2w_envs.experts.libero.scene import surface_z
from v2w_envs.experts.libero.skills import (
    CLOSE,
    OPEN,
    Expert,
    Skill,
    closing_yaw,
    hold,
    move,
    rot_axis,
    set_gripper,
    top_down,
    travel,
    yaw_of,
)


def _is_object(ex: Expert, name: str) -> bool:
    return name in ex.scene.raw.env.objects_dict


def table_z(ex: Expert) -> float:
    """Height of the work surface (the lowest object's resting bottom)."""
    zs = [ex.scene.aabb(o)[0][2] for o in ex.scene.raw.env.objects_dict]
    return float(min(zs))


def target_of(ex: Expert, obj: str, pred: str, ref: str, skip_robot: bool = False):
    """(xy callable, surface z) where ``obj`` should go to satisfy ``pred(obj, ref)``
    (``skip_robot``: the region's surface is found below the hand where it hovers over it)."""
    scene = ex.scene
    if _is_object(ex, ref):
        def xy():
            if ref.startswith(("akita_black_bowl", "plate")):
                return scene.obj_pos(ref)[:2]
            lo, hi = scene.aabb(ref)
            return ((lo + hi) / 2)[:2]
        lo, hi = scene.aabb(ref)
        return xy, float(hi[2]) if not ref.startswith("plate") else float(lo[2] + 0.015)
    center, _ = scene.region_box(ref)
    def xy():
        return scene.region_box(ref)[0][:2]

    carried = scene.raw.env.obj_body_id[obj]
    z = surface_z(scene, center[:2], center[2] + 0.4, exclude_body=carried, skip_robot=skip_robot)
    return xy, z


def pick_place(ex: Expert, obj: str, pred: str, ref: str, *, prefer=None, drop: float = 0.015,
               clearance: float = 0.06, offset=(0.0, 0.0), target=None, grasp=None,
               aside_below: float | None = None, skip_robot: bool = False) -> Skill:
    """Pick ``obj`` and put it where ``pred(obj, ref)`` holds (``offset``: xy shift of the
    target; ``target``: a callable giving the target xy instead of the reference's centre;
    ``grasp``: a callable giving the grasp to use instead of the chosen one; ``aside_below``:
    a box's neighbour that its grasp's hand would overlap by more than ``-aside_below`` m
    is first set aside, see :func:`set_aside_blocker`; ``skip_robot``: see :func:`target_of`)."""
    scene = ex.scene
    base = table_z(ex)
    xy0, z_surf = target_of(ex, obj, pred, ref, skip_robot=skip_robot)
    if target is not None:
        xy0 = target

    def xy():
        return np.asarray(xy0()) + np.asarray(offset)

    if _kind(obj) == "box":
        yield from clear_box_for_grasp(ex, obj)
        if aside_below is not None:
            yield from set_aside_blocker(ex, obj, aside_below)
    # Safe travel height: everything near the path, plus the held object's height.
    lo, hi = scene.aabb(obj)
    height = hi[2] - lo[2]
    obstacles = max(z_surf, base + 0.12)
    for attempt in range(3):
        ok = yield from pick(ex, obj, safe_z=max(hi[2] + 0.05, base + 0.2), lift_z=obstacles + height + clearance,
                             prefer=prefer, grasp=grasp() if grasp is not None else None)
        if ok:
            break
        lo, hi = scene.aabb(obj)
    gap = scene.eef_pos()[2] - scene.aabb(obj)[0][2]
    safe = obstacles + clearance + gap
    yield from place(ex, obj, xy, bottom_z=z_surf + drop, safe_z=safe)
    ex.placed.add(obj)
    return True


BOX_BLOCKED = -0.02  # hand overlap (m) with a neighbour at which a box is pushed clear before its grasp
# (2 cm: the object suite's crowded boxes overlap by up to 1.9 cm by this box estimate and are grasped fine)
PUSH_MARGIN = 0.005  # the pushing hand moves slowly along a known line: half the grasp margin


def clear_box_for_grasp(ex: Expert, obj: str) -> Skill:
    """Push a box along its long side, away from a neighbour its grasp's hand would land on.

    A box is pinched across its thin side, so the 21 cm hand lies along that side; a
    tall neighbour there (a milk carton beside the cream cheese) leaves no room. The box
    is pushed 3-8 cm along its long side (the hand then along the push line, the closed
    fingers low behind it) to the nearest spot where the grasp's hand clears by 1 cm and
    the pushing hand clears all along the way; nothing happens where no such push exists.
    """
    scene = ex.scene
    lo, hi = scene.aabb(obj)
    support = lo[2] + 0.005  # the table under the box is no obstacle
    g = grasp_for(ex, obj)
    if hand_clearance(scene, obj, g.pos, g.yaw, ignore_below=support) >= BOX_BLOCKED:
        return False
    R = scene.obj_mat(obj)
    up = int(np.argmax(np.abs(R[2])))
    horiz = [i for i in range(3) if i != up]
    lo_l, hi_l = local_extent(scene, obj)
    ext_l = hi_l - lo_l
    long_ = horiz[0] if ext_l[horiz[0]] >= ext_l[horiz[1]] else horiz[1]
    axis = R[:, long_].copy()
    axis[2] = 0.0
    axis /= np.linalg.norm(axis)
    half = float(ext_l[long_] / 2)
    z_push = lo[2] + 0.012
    for dist in np.arange(0.03, 0.081, 0.01):
        for u in (axis, -axis):
            shift = u * dist
            if hand_clearance(scene, obj, g.pos + shift, g.yaw, ignore_below=support) < HAND_MARGIN:
                continue
            push_yaw = closing_yaw(u, yaw_of(scene.eef_mat()))
            start = scene.obj_pos(obj) - u * (half + 0.015)
            path = [np.r_[(start + f * (shift + 0.015 * u))[:2], z_push] for f in np.linspace(0.0, 1.0, 5)]
            if min(hand_clearance(scene, obj, p, push_yaw, ignore_below=support, sweep=0.1, boxes=HAND_BOXES[:1])
                   for p in path) < PUSH_MARGIN:
                continue
            goal = scene.obj_pos(obj)[:2] + shift[:2]
            yield from fixtures.push_object(ex, obj, goal, max_steps=40, standoff=0.015)
            return True
    return False


ASIDE_FOOTPRINT_MARGIN = 0.02  # a set-aside object stands this far (AABB to AABB) from everything else
ASIDE_GRASP_MARGIN = 0.02  # and this far from the hand of every grasp still to come


def goal_objects(ex: Expert) -> list[str]:
    """The objects the BDDL goal moves (first argument of its "on" / "in" predicates)."""
    return [p[1] for p in ex.scene.problem["goal_state"] if p[0].lower() in ("on", "in") and _is_object(ex, p[1])]


def grasp_blocker(ex: Expert, obj: str, below: float) -> str | None:
    """The movable object the hand of ``obj``'s grasp overlaps most, where that gap is under
    ``below`` (m); objects the goal names (to move or to receive) are never the blocker."""
    scene = ex.scene
    named = [a for p in scene.problem["goal_state"] for a in p[1:]]
    lo, _ = scene.aabb(obj)
    g = grasp_for(ex, obj)
    worst, worst_gap = None, below
    for other in scene.raw.env.objects_dict:
        if other == obj or any(a == other or a.startswith(other + "_") for a in named):
            continue
        blo, bhi = scene.geom_boxes(scene._geoms(other))
        keep = bhi[:, 2] > lo[2] + 0.005
        gap = hand_gap(blo[keep], bhi[keep], g.pos, g.yaw)
        if gap < worst_gap:
            worst, worst_gap = other, gap
    return worst


def aside_spot(ex: Expert, blocker: str, targets) -> np.ndarray | None:
    """Nearest body-origin shift (dx, dy, 0) for ``blocker`` to a table spot where it stands
    clear of everything, its own grasp's hand clears its neighbours there, and it leaves
    the hands of the grasps of ``targets`` (the objects still to pick) clear."""
    scene = ex.scene
    base = table_z(ex)
    blo, bhi = scene.geom_boxes(scene._geoms(blocker))
    lo, hi = blo.min(0), bhi.max(0)
    olo, ohi = scene.obstacle_boxes(exclude=blocker)
    near = (ohi[:, 2] > base + 0.005) & (olo[:, 2] < hi[2])
    olo, ohi = olo[near], ohi[near]
    grasps = [grasp_for(ex, t) for t in targets]
    g_b = grasp_for(ex, blocker)
    body = scene.obj_pos(blocker)
    for dist in np.arange(0.06, 0.301, 0.02):
        best = None
        for ang in np.linspace(0, 2 * np.pi, 24, endpoint=False):
            d = np.array([np.cos(ang), np.sin(ang), 0.0]) * dist
            if not (-0.3 < body[0] + d[0] < 0.2 and abs(body[1] + d[1]) < 0.3):
                continue  # the arm's comfortable reach
            foot = np.maximum(np.maximum(olo[:, :2] - (hi[:2] + d[:2]), (lo[:2] + d[:2]) - ohi[:, :2]), 0.0)
            if np.min(np.linalg.norm(foot, axis=1)) < ASIDE_FOOTPRINT_MARGIN:
                continue
            if any(hand_gap(blo + d, bhi + d, g.pos, g.yaw) < ASIDE_GRASP_MARGIN for g in grasps):
                continue
            gap = hand_clearance(scene, blocker, g_b.pos + d, g_b.yaw, ignore_below=base + 0.005)
            if gap > HAND_MARGIN and (best is None or gap > best[1]):
                best = (d, gap)
        if best is not None:
            return best[0]
    return None


def set_aside_blocker(ex: Expert, obj: str, below: float) -> Skill:
    """Where the hand of ``obj``'s grasp would land on a neighbour (overlap past ``-below``)
    that the goal does not name, pick that neighbour up and stand it on the nearest free
    table spot that leaves the grasps still to come clear (a milk carton beside the cream
    cheese: the hand, 21 cm along the fingers' closing axis, lands on the carton's top)."""
    scene = ex.scene
    blocker = grasp_blocker(ex, obj, below)
    if blocker is None:
        return False
    targets = [t for t in goal_objects(ex) if t == obj or t not in ex.placed]
    d = aside_spot(ex, blocker, targets)
    if d is None:
        return False
    base = table_z(ex)
    lo, hi = scene.aabb(blocker)
    g = grasp_for(ex, blocker)
    # Carried with its bottom 3 cm above every other object's top.
    tops = [scene.aabb(o)[1][2] for o in scene.raw.env.objects_dict if o != blocker]
    carry = max(tops) + 0.03 + (g.pos[2] - lo[2])
    goal = scene.obj_pos(blocker)[:2] + d[:2]
    ok = yield from pick(ex, blocker, safe_z=hi[2] + 0.05, lift_z=carry, grasp=g)
    if not ok:
        return False
    yield from place(ex, blocker, goal, bottom_z=base + 0.005, safe_z=carry, retreat=0.06)
    return True


def long_bowl_in_bottom_drawer(ex: Expert) -> Skill:
    """long 1: the bottom drawer starts open under the closed middle one. The bowl goes
    into the drawer's exposed front part, held from the side across the pull (the 21 cm
    hand then stays clear of the middle drawer's front), then a flat hand pushes it shut."""
    scene = ex.scene
    bowl, region = "akita_black_bowl_1", "white_cabinet_1_bottom_region"
    pull = fixtures._drawer(ex, region)[4]
    center, half = scene.region_box(region)
    along = float(abs(half[:2] @ np.abs(pull[:2])))
    # Centre of the exposed part: 6.5 cm in from the drawer's front wall (it opens ~14 cm,
    # the middle drawer's face covers the rest); the bowl is 10.7 cm across.
    def xy():
        return scene.region_box(region)[0][:2] + pull[:2] * (along - 0.065)

    side = np.array([-pull[1], pull[0], 0.0])
    if side[0] > 0:
        side = -side  # the near side (toward the robot) where it is a choice
    yield from pick_place(ex, bowl, "in", region, prefer=side, drop=0.03, clearance=0.06, target=xy)
    yield from fixtures.close_low_drawer(ex, region)


def generic_plan(ex: Expert, **pick_kw) -> Skill:
    """The goal's predicates in order, one skill each (``pick_kw``: for every pick and place)."""
    goal = ex.scene.problem["goal_state"]
    for pred in goal:
        name = pred[0].lower()
        if name in ("on", "in"):
            yield from pick_place(ex, pred[1], name, pred[2], **pick_kw)
        elif name == "open":
            yield from fixtures.open_drawer(ex, pred[1])
        elif name == "close":
            yield from fixtures.close_region(ex, pred[1])
        elif name == "turnon":
            yield from fixtures.turn_on_stove(ex, pred[1])
        else:
            raise ValueError(f"the LIBERO expert has no skill for BDDL predicate {pred}; "
                             "supported predicates: on, in, open, close, turnon")
    return True


def plan_for(ex: Expert, task) -> Skill:
    custom = TASK_PLANS.get((task.suite, task.task_id))
    body = custom(ex) if custom is not None else generic_plan(ex)
    yield from body
    # Done (or out of ideas): hold still; the env ends the episode on success.
    while True:
        yield from hold(ex, 10)


def free_spot(ex: Expert, obj: str, avoid=(), margin: float = 0.006, max_shift: float = 0.2,
              path: bool = False):
    """Nearest table spot for ``obj`` (a bowl) from which it can still be rim-grasped
    with the ``avoid`` boxes in place, its footprint clear of the other objects
    (with ``path``, all along the straight slide there too: for :func:`drag`).

    Returns the shift (dx, dy, 0) of its body origin, or None if no spot in reach.
    """
    scene = ex.scene
    lo, hi = scene.aabb(obj)
    c = cup_center(scene, obj)
    # Everything standing on the table near the bowl's height, fixtures included (a stove's rim).
    olo, ohi = scene.obstacle_boxes(exclude=obj)
    keep = (ohi[:, 2] > lo[2] + 0.005) & (olo[:, 2] < hi[2] + 0.02)
    olo, ohi = olo[keep], ohi[keep]
    radius = float(max(hi[:2] - lo[:2]) / 2)

    def blocked(d):
        # The bowl's footprint is a disc: its distance to every obstacle box must exceed the margin.
        p = c[:2] + d[:2]
        gap = np.linalg.norm(np.maximum(np.maximum(olo[:, :2] - p, p - ohi[:, :2]), 0.0), axis=1)
        return bool(np.any(gap < radius + margin))

    for dist in np.arange(0.04, max_shift + 1e-9, 0.02):
        best = None
        for ang in np.linspace(0, 2 * np.pi, 24, endpoint=False):
            d = np.array([np.cos(ang), np.sin(ang), 0.0]) * dist
            if not (-0.3 < c[0] + d[0] < 0.2 and abs(c[1] + d[1]) < 0.3):
                continue  # stay in the arm's comfortable reach
            fracs = np.linspace(0.125, 1.0, 8) if path else (1.0,)
            if any(blocked(f * d) for f in fracs):
                continue
            if path and drag_yaw(ex, obj, d) is None:
                continue
            g, gap = best_rim_grasp(scene, obj, yaw_of(scene.eef_mat()), extra=avoid, center=c + d)
            if gap > HAND_MARGIN and (best is None or gap > best[1]):
                best = (d, gap)
        if best is not None:
            return best[0]
    return None


DRAG_DEPTH = 0.03  # grip site above the bowl's bottom while it is slid (fingers inside the cup)


def drag_yaw(ex: Expert, obj: str, shift) -> float | None:
    """Yaw for sliding ``obj`` by ``shift`` at which the 21 cm hand (2.4 cm above the
    fingertips, so beside a bowl's rim) clears every other object and fixture all along
    the slide; fingers closing across the motion or along it, or None if neither does."""
    scene = ex.scene
    lo, _ = scene.aabb(obj)
    c = cup_center(scene, obj)
    d = np.asarray(shift, dtype=np.float64)[:2]
    u = d / max(np.linalg.norm(d), 1e-9)
    best, best_gap = None, HAND_MARGIN
    for direction in (np.r_[-u[1], u[0]], u):
        yaw = closing_yaw(direction, yaw_of(scene.eef_mat()))
        # The hand box only: the closed fingers are inside the cup.
        gap = min(hand_clearance(scene, obj, np.r_[c[:2] + f * d, lo[2] + DRAG_DEPTH], yaw, sweep=0.05,
                                 boxes=HAND_BOXES[:1])
                  for f in np.linspace(0.0, 1.0, 6))
        if gap > best_gap:
            best, best_gap = yaw, gap
    return best


def drag(ex: Expert, obj: str, shift, max_steps: int = 40) -> Skill:
    """Slide a bowl along the table by ``shift``: the closed fingers go down inside its cup,
    low (little tipping torque), and move until its origin is there; then straight up."""
    scene = ex.scene
    lo, hi = scene.aabb(obj)
    start = scene.obj_pos(obj)[:2].copy()
    goal = start + np.asarray(shift, dtype=np.float64)[:2]
    c = cup_center(scene, obj)
    direction = goal - start
    direction /= max(np.linalg.norm(direction), 1e-9)
    z_in = lo[2] + DRAG_DEPTH
    yaw = drag_yaw(ex, obj, shift)
    R = top_down(yaw if yaw is not None else closing_yaw(np.r_[-direction[1], direction[0]], yaw_of(scene.eef_mat())))
    ex.grip = CLOSE
    yield from travel(ex, np.r_[c[:2] - 0.01 * direction, z_in], R, safe_z=hi[2] + 0.04, tol=0.012, max_steps=60)
    for _ in range(max_steps):
        err = goal - scene.obj_pos(obj)[:2]
        if np.linalg.norm(err) < 0.008:
            break
        yield from move(ex, np.r_[scene.eef_pos()[:2] + err, z_in], R, tol=0.0, rtol=0.0, max_steps=1, kp=1.5,
                        max_speed=0.5)
    p = scene.eef_pos()
    yield from move(ex, np.r_[p[:2] - 0.01 * direction, hi[2] + 0.04], R, tol=0.02, max_steps=15)
    return bool(np.linalg.norm(goal - scene.obj_pos(obj)[:2]) < 0.02)


DRAWER_REPICK_DEEPER = 0.005  # goal 1's second pick of the bowl (after the drawer is opened) is this much lower


def drawer_then_bowl(ex: Expert, obj: str, region: str) -> Skill:
    """Open a drawer, then put a bowl in it. The open drawer overhangs the table in
    front of the cabinet: a bowl standing there could no longer be grasped from above,
    so it is first set down clear of the drawer's open footprint."""
    scene = ex.scene
    open_box = fixtures.drawer_open_box(ex, region)
    _, gap = best_rim_grasp(scene, obj, yaw_of(scene.eef_mat()), extra=[open_box])
    if gap < HAND_MARGIN:
        # Sliding the bowl along the table (fingers inside it) is ~50 steps shorter than a
        # pick and place, which the 300-step budget needs; a lift only where no slide is clear.
        shift = free_spot(ex, obj, avoid=[open_box], max_shift=0.14, path=True)
        if shift is not None:
            yield from drag(ex, obj, shift)
            shift = None
        else:
            shift = free_spot(ex, obj, avoid=[open_box])
        if shift is not None:
            base = table_z(ex)
            target = scene.obj_pos(obj)[:2] + shift[:2]
            ok = yield from pick(ex, obj, safe_z=base + 0.16, lift_z=base + 0.1, grasp=wall_pinch(ex, obj))
            if ok:
                # Set down from 2 cm: a rim-held bowl hangs tilted, and lowering it onto the
                # table edge-first stalls the descent.
                yield from place(ex, obj, target, bottom_z=base + 0.02, safe_z=base + 0.1, retreat=0.04,
                                 lower_steps=15)
    yield from fixtures.open_drawer(ex, region)
    # Released a little high: the hand (below the rim-held bowl's top) must clear the drawer walls.
    # Pinched on the wall (see wall_pinch): a pinch 5 mm outside the rim pushed the bowl 1-1.5 cm
    # and closed on nothing, three times, in 10 of 50 layouts (300-step timeouts). 5 mm deeper than
    # the first pick: the arm, coming from the drawer's handle, rises ~4.5 mm while the fingers
    # close, and pads that high on the leaning wall slid off it (init states 3 and 34).
    yield from pick_place(ex, obj, "in", region, drop=0.03, clearance=0.08,
                          grasp=lambda: wall_pinch(ex, obj, deeper=DRAWER_REPICK_DEEPER))


# At the drawer pinch's height (1.5 cm under the rim) the flaring wall stands ~5 mm inside the rim's
# radius (8 mm at 2.8 cm, BOWL_WALL_INSET). A pinch 5 mm outside the rim left the inner pad to drag the
# bowl 1-1.5 cm onto the outer one, and a bowl wedged under the cabinet top's edge tilts instead: the
# pads slid off the rim.
DRAWER_BOWL_WALL_INSET = 0.005


def drawer_bowl_grasp(ex: Expert, bowl: str, region: str) -> Grasp:
    """Pinch of a bowl standing in an open drawer: on the side with the widest gap to a side
    wall, fingers closing across the drawer and pre-closed to 4 cm, the grip site 2.2 cm under
    the walls' top, the pads on the wall itself (``DRAWER_BOWL_WALL_INSET`` inside the rim)."""
    scene = ex.scene
    pull = fixtures._drawer(ex, region)[4]
    wall_top = float(fixtures.drawer_open_box(ex, region)[1][2])
    lateral = np.array([-pull[1], pull[0], 0.0])
    center, half = scene.region_box(region)
    c = cup_center(scene, bowl)
    # Room beside the bowl toward each side wall (the region spans the drawer's inside).
    reach = float(abs(half[:2] @ np.abs(lateral[:2])))
    off = float((c - center)[:2] @ lateral[:2])
    side = lateral if reach - off >= reach + off else -lateral
    g = rim_grasp(scene, bowl, side, yaw_of(scene.eef_mat()))
    g.pos[2] = max(g.pos[2], wall_top - 0.022)
    lo, hi = scene.aabb(bowl)
    u = side[:2] / np.linalg.norm(side[:2])
    g.pos[:2] = c[:2] + (min((hi - lo)[:2]) / 2 - DRAWER_BOWL_WALL_INSET) * u
    g.approach = 0.05
    g.width = 0.04
    return g


def spatial_bowl_from_drawer(ex: Expert) -> Skill:
    """spatial 2: the bowl stands in the open top drawer, its rim just below the drawer's
    walls, 1.5-2 cm from the front wall and under the cabinet top's edge at the back. The
    wall is pinched on the side with the widest gap to a side wall (about 6 cm), fingers
    closing across the drawer and pre-closed to 4 cm so the outer finger fits in that gap,
    the grip site 2.2 cm under the walls' top: the 21 cm hand (underside 2.4 cm above the
    site) then passes 2 mm above the walls, with the finger pads on the wall
    (:func:`drawer_bowl_grasp`)."""
    bowl, region = "akita_black_bowl_1", "wooden_cabinet_1_top_region"
    wall_top = float(fixtures.drawer_open_box(ex, region)[1][2])
    # Carried high enough for its bottom to clear the drawer's front wall.
    clearance = wall_top + 0.03 - max(target_of(ex, bowl, "on", "plate_1")[1], table_z(ex) + 0.12)
    yield from pick_place(ex, bowl, "on", "plate_1", grasp=lambda: drawer_bowl_grasp(ex, bowl, region),
                          clearance=max(clearance, 0.06))


BOWL_WALL_INSET = 0.008  # the bowl's wall flares: 2.8 cm under the rim it stands ~1 cm inside the rim's radius
RAISED_LIFT = 0.08  # a bowl taken off a raised support is lifted (and carried) this far above that support


BOWL_WALL_LEAN = 0.25  # the wall's panels lean out ~15 deg: its radius shrinks 2.5 mm per cm further down


def wall_pinch(ex: Expert, bowl: str, deeper: float = 0.0) -> Grasp:
    """The best rim side's pinch placed on the bowl's wall at the grasp height (the pads
    closing on it together) rather than 5 mm outside the rim; ``deeper``: that much
    below the usual grasp height (the wall followed inward)."""
    scene = ex.scene
    g, _ = best_rim_grasp(scene, bowl, yaw_of(scene.eef_mat()))
    c = cup_center(scene, bowl)
    lo, hi = scene.aabb(bowl)
    u = g.pos[:2] - c[:2]
    u /= np.linalg.norm(u)
    g.pos[:2] = c[:2] + (min((hi - lo)[:2]) / 2 - BOWL_WALL_INSET - BOWL_WALL_LEAN * deeper) * u
    g.pos[2] -= deeper
    return g


def spatial_bowl_next_to_plate(ex: Expert) -> Skill:
    """spatial 4: the bowl next to the plate onto the plate (wall pinch)."""
    bowl = "akita_black_bowl_1"
    yield from pick_place(ex, bowl, "on", "plate_1", grasp=lambda: wall_pinch(ex, bowl))


def spatial_bowl_from_cabinet(ex: Expert) -> Skill:
    """spatial 9: the bowl stands on the cabinet's top, 23 cm above the table. The rim pinch
    is placed on the wall itself at the grasp height (pads closing on it together, so the
    bowl is not dragged across the top), and the bowl is lifted 8 cm off the top and carried
    there: a rim-held bowl hangs tilted with its far edge still on the top after the usual
    6 cm lift (so the lift was judged failed and retried), and a carry planned from the
    table's height dragged it across the top and over its edge."""
    scene = ex.scene
    bowl = "akita_black_bowl_1"

    def grasp():
        return wall_pinch(ex, bowl)

    bottom = float(scene.aabb(bowl)[0][2])
    obstacles = max(target_of(ex, bowl, "on", "plate_1")[1], table_z(ex) + 0.12)  # as pick_place reckons them
    clearance = max(0.06, bottom + RAISED_LIFT - obstacles)
    yield from pick_place(ex, bowl, "on", "plate_1", grasp=grasp, clearance=clearance)


def goal_drawer_then_bowl(ex: Expert) -> Skill:
    """goal 1: open the top drawer, then put the bowl inside it."""
    yield from drawer_then_bowl(ex, "akita_black_bowl_1", "wooden_cabinet_1_top_region")


def long_two_moka_pots(ex: Expert) -> Skill:
    """long 3: the knob first (pots would crowd it), then the pots side by side on the burner."""
    yield from fixtures.turn_on_stove(ex, "flat_stove_1")
    yield from pick_place(ex, "moka_pot_1", "on", "flat_stove_1_cook_region", offset=(-0.045, 0.0))
    yield from pick_place(ex, "moka_pot_2", "on", "flat_stove_1_cook_region", offset=(0.045, 0.0))


def goal_push_plate(ex: Expert) -> Skill:
    """goal 2: push the plate along the table into the stove-front region."""
    region = "main_table_stove_front_region"
    # Pushing from behind puts the hand against the cabinet handles in many
    # layouts; a rim pinch (the plate's rim is 2 cm tall) and a short carry is safe.
    yield from pick_place(ex, "plate_1", "on", region, drop=0.005, clearance=0.03)


RACK_SHELF_GEOM = "wine_rack_1_g1"  # the rack's upper shelf board (the top region lies along its front lip)


def shelf_frame(ex: Expert, geom: str) -> tuple[np.ndarray, np.ndarray]:
    """(uphill direction, upward normal) of a tilted board geom, from its thin axis."""
    m = ex.scene.model
    gid = m.geom_name2id(geom)
    R = ex.scene.geom_mat(geom)
    size = m.geom_size[gid]
    thin = int(np.argmin(size))
    normal = R[:, thin] * np.sign(R[2, thin])
    # Uphill: the in-plane axis with the largest vertical component, pointing up.
    rest = [i for i in range(3) if i != thin]
    k = max(rest, key=lambda i: abs(R[2, i]))
    uphill = R[:, k] * np.sign(R[2, k])
    return uphill, normal


def goal_bottle_on_rack(ex: Expert) -> Skill:
    """goal 7: lay the wine bottle on the rack's tilted upper shelf, bottom against the front lip.

    The top region is a thin slab along the shelf's front lip, so the bottle's origin (the
    centre of its base) must end there with the bottle touching the rack: the bottle lies
    along the slope, neck uphill, as it comes to rest. It is grasped at the neck (fingers
    closing along the lip), tilted so its axis follows the slope, lowered along the shelf's
    normal beside the rack's centre post and let go once it rests.
    """
    scene = ex.scene
    bottle, region = "wine_bottle_1", "wine_rack_1_top_region"
    uphill, normal = shelf_frame(ex, RACK_SHELF_GEOM)
    site = scene.site_pos(region)
    lip = np.cross(uphill, normal)  # along the lip (horizontal)
    lip /= np.linalg.norm(lip)
    lo, hi = scene.aabb(bottle)
    c = (lo + hi) / 2
    # The side of the centre post nearer the bottle; 6.5 cm off the post (bottle 4.3 cm across).
    side = np.sign((c - site) @ lip) or 1.0
    # Where the bottle's origin comes to rest (measured: 1 cm behind the site, 3 cm up).
    rest = site + side * 0.065 * lip + np.array([0.0, -0.01, 0.03])
    yaw = closing_yaw(lip, yaw_of(scene.eef_mat()))
    grasp = Grasp(np.r_[c[:2], hi[2] - 0.025], yaw)
    base = table_z(ex)
    ok = False
    for _ in range(2):
        ok = yield from pick(ex, bottle, safe_z=hi[2] + 0.06, lift_z=base + 0.48, grasp=grasp)
        if ok:
            break
        lo, hi = scene.aabb(bottle)
        c = (lo + hi) / 2
        grasp = Grasp(np.r_[c[:2], hi[2] - 0.025], yaw)
    # Tilt about the lip so the gripper axis (and the bottle hanging along it) points downhill.
    down = -uphill
    tilt = float(np.arccos(np.clip(-down[2], -1.0, 1.0)))
    axis = np.cross([0.0, 0.0, -1.0], down)
    R = rot_axis(axis, tilt) @ top_down(yaw) if np.linalg.norm(axis) > 1e-6 else top_down(yaw)

    def eef_for(h):  # the bottle's origin ``h`` above its resting point, along the shelf normal
        return eef_for_origin(scene, bottle, rest + h * normal)

    p = scene.eef_pos()
    yield from move(ex, np.r_[p[:2], base + 0.48], R, tol=0.03, rtol=0.15, max_steps=40)
    yield from move(ex, eef_for(0.08), R, tol=0.015, rtol=0.1, max_steps=60)
    yield from move(ex, eef_for(0.0), R, tol=0.006, max_steps=40, kp=1.2, max_speed=0.4)
    yield from set_gripper(ex, False, steps=8, rot=R)
    p = scene.eef_pos()
    yield from move(ex, p - 0.06 * down + [0, 0, 0.04], R, tol=0.02, max_steps=20)
    return True


MUG_HANDLE_BAR = (0.0, -0.064, 0.05)  # handle's vertical bar, from the mug's body origin (its frame is fixed)


def mug_into_microwave(ex: Expert, mug: str, name: str = "microwave_1", tilt: float = 0.35) -> Skill:
    """Put a mug into the microwave through its front opening, held by its handle.

    The cavity is 14 cm tall and the mug 10 cm: no hand fits above it inside. The
    handle (facing away from the microwave) is pinched across its vertical bar, the
    hand tilted ``tilt`` rad back from the opening so its top stays outside while the
    mug is slid in level, 2 cm above the floor; clear of the control panel's front
    ledge on the other side, then set down and let go.
    """
    scene = ex.scene
    region = f"{name}_heating_region"
    center, half = scene.region_box(region)
    lo_c, hi_c = scene.aabb(mug)
    cavity_floor = float(center[2] - half[2]) + 0.008
    # Where the mug's origin goes: 2.5 cm past the region's front face, x clear of the panel ledge.
    ledge_lo_x = float(scene.geom_box(f"{name}_g8")[0][0])  # the control panel's front ledge
    tx = min(float(center[0]), ledge_lo_x - 0.106 - 0.015)
    front_y = float(center[1] - half[1])
    goal = np.array([tx, front_y + 0.025, cavity_floor + 0.012])
    yaw = closing_yaw([1.0, 0.0, 0.0], yaw_of(scene.eef_mat()))
    R = rot_axis([1.0, 0.0, 0.0], tilt) @ top_down(yaw)  # fingertips toward +y, the hand leaning back

    def bar():
        return scene.obj_pos(mug) + np.asarray(MUG_HANDLE_BAR)

    ex.grip = OPEN
    yield from travel(ex, bar() + [0.0, 0.0, 0.06], R, safe_z=hi_c[2] + 0.06, tol=0.012)
    yield from move(ex, bar, R, tol=0.004, max_steps=40, kp=3.0, max_speed=0.6)
    yield from set_gripper(ex, True, steps=8, rot=R)

    def eef_for(target):
        return eef_for_origin(scene, mug, target)

    carry_z = goal[2] + 0.01
    # Over the other objects (another mug may stand on the way), then down in front of the opening.
    others = [scene.aabb(o)[1][2] for o in scene.raw.env.objects_dict if o != mug]
    high_z = max([carry_z] + [z + 0.03 for z in others])
    yield from move(ex, eef_for(np.r_[scene.obj_pos(mug)[:2], high_z]), R, tol=0.02, max_steps=30)
    yield from move(ex, eef_for(np.r_[goal[0], front_y - 0.09, high_z]), R, tol=0.02, max_steps=60)
    yield from move(ex, eef_for(np.r_[goal[0], front_y - 0.09, carry_z]), R, tol=0.012, max_steps=30)
    yield from move(ex, eef_for(np.r_[goal[0], goal[1], carry_z]), R, tol=0.008, max_steps=60, kp=1.5,
                    max_speed=0.6)
    yield from move(ex, eef_for(goal), R, tol=0.006, max_steps=20, kp=1.2, max_speed=0.4)
    yield from set_gripper(ex, False, steps=6, rot=R)
    p = scene.eef_pos()
    yield from move(ex, p + [0.0, -0.10, 0.02], R, tol=0.02, max_steps=25)
    return True


def long_mug_in_microwave(ex: Expert) -> Skill:
    """long 2: the yellow-and-white mug into the microwave by its handle, then close the door."""
    yield from mug_into_microwave(ex, "white_yellow_mug_1")
    yield from fixtures.close_microwave(ex, "microwave_1")


ASIDE_BELOW = -0.005  # hand overlap (m) with a neighbour at which it is set aside before a box's grasp


def long_boxes_in_basket(ex: Expert) -> Skill:
    """long 6: cream cheese and butter into the basket. Both stand in a row with the milk
    carton (13 cm tall) between them: a neighbour the hand would land on is set aside first."""
    yield from generic_plan(ex, aside_below=ASIDE_BELOW)


def long_cans_in_basket(ex: Expert) -> Skill:
    """long 5: alphabet soup and tomato sauce into the basket. After the first can the hand
    hovers 8 cm over the basket, where the second's target surface is sought: it is found
    below the hand (a ray that stopped on the hand had the can carried 40 cm up and let go
    from there, and it bounced out of the basket)."""
    yield from generic_plan(ex, skip_robot=True)


def long_soup_and_cheese_in_basket(ex: Expert) -> Skill:
    """long 4: alphabet soup and cream cheese box into the basket. As in long 5, the second
    object's target surface is sought below the hand hovering over the basket (a ray that
    stopped on the hand had the box lifted 50 cm and dropped from 45 cm over the basket's
    floor: it bounced out)."""
    yield from generic_plan(ex, skip_robot=True)


TASK_PLANS: dict = {
    ("spatial", 2): spatial_bowl_from_drawer,
    ("spatial", 4): spatial_bowl_next_to_plate,
    ("spatial", 9): spatial_bowl_from_cabinet,
    ("goal", 1): goal_drawer_then_bowl,
    ("goal", 2): goal_push_plate,
    ("goal", 7): goal_bottle_on_rack,
    ("long", 1): long_bowl_in_bottom_drawer,
    ("long", 2): long_mug_in_microwave,
    ("long", 3): long_two_moka_pots,
    ("long", 4): long_soup_and_cheese_in_basket,
    ("long", 5): long_cans_in_basket,
    ("long", 6): long_boxes_in_basket,
}
