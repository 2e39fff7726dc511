"""Layout factor: the target object displaced and confounding objects added.

Distractors are real objects from LIBERO's object library (categories not
already in the scene), declared in a patched copy of the task's BDDL file so
LIBERO builds them into the MJCF like any other object. The official init
states do not know them: :class:`StateMap` maps a LIBERO init state onto the
larger model by joint name, and :func:`arrange` then places the distractors and
moves the target.

For unit strength ``s`` (0, 1]:

- ``1 + round(2 s)`` distractors (1-3), upright, random yaw, on free table
  spots (a downward ray must hit the table, with clearance from every object,
  fixture, goal region and the gripper);
- the target (the first movable object of the goal, or of ``obj_of_interest``)
  slides ``(0.02 + 0.05 s) * U(0.7, 1)`` m in a seeded direction, if it rests
  on the table (a target on a box, ramekin, stove or in a drawer stays: moving
  it would change what the instruction refers to) and the new spot is free.

A layout is rejected and redrawn (same seed, next draw) if any distractor or
the target touches anything but the table, or the goal already holds: the goal
stays reachable, which the tests check by setting the simulator to it
(:func:`set_goal_state`).
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from v2w_envs.geometry import RAY_STEP, quat_about, quat_mul, ray_down

# Small graspable objects of the original LIBERO library (not LIBERO-PRO's recoloured copies).
DISTRACTOR_POOL = (
    "alphabet_soup", "bbq_sauce", "butter", "chocolate_pudding", "cookies", "cream_cheese", "ketchup",
    "macaroni_and_cheese", "milk", "orange_juice", "popcorn", "salad_dressing", "tomato_sauce",
    "glazed_rim_porcelain_ramekin", "red_coffee_mug", "porcelain_mug", "white_yellow_mug",
)
PREFIX = "v2wdistractor"
CLEARANCE = 0.02  # m between footprints
GRIPPER_CLEARANCE = 0.10  # m around the gripper's xy
MAX_DRAWS = 60
SPOT_TRIES = 150
TARGET_TRIES = 24  # candidate target displacements per draw
TARGET_RADIUS_FACTOR = 0.6
PREFER_DISPLACED_DRAWS = 20  # after this many draws, a layout that leaves the target in place is accepted
AREA_MARGIN = 0.25  # m: distractors go within the objects' own spread widened by this (and on the table)


def n_distractors(strength: float) -> int:
    return 1 + int(round(2 * float(strength)))


def target_shift(strength: float) -> float:
    return 0.02 + 0.05 * float(strength)


# ------------------------------------------------------------------ BDDL patch
def _block(text: str, key: str) -> str:
    m = re.search(r"\(:" + key + r"\b(.*?)\)", text, re.S)
    return m.group(1) if m else ""


def scene_categories(bddl_text: str) -> set[str]:
    cats = set()
    for key in ("objects", "fixtures"):
        cats.update(re.findall(r"\S+\s+-\s+(\S+)", _block(bddl_text, key)))
    return cats


def choose_distractors(bddl_text: str, seed: int, strength: float) -> list[tuple[str, str]]:
    """``[(object name, category)]`` for the variant: categories absent from the scene."""
    present = scene_categories(bddl_text)
    pool = [c for c in DISTRACTOR_POOL if c not in present]
    rng = np.random.default_rng([seed, 7])
    cats = rng.choice(pool, size=min(n_distractors(strength), len(pool)), replace=False)
    return [(f"{PREFIX}{i}_{c}", str(c)) for i, c in enumerate(cats)]


def patched_bddl(bddl_file: str, distractors: list[tuple[str, str]]) -> str:
    """A copy of ``bddl_file`` that also declares the distractors (no init predicate: we place them)."""
    text = Path(bddl_file).read_text()
    m = re.search(r"\(:objects\b", text)
    if m is None:
        raise RuntimeError(f"{bddl_file}: no (:objects ...) block to add distractors to")
    decl = "".join(f"\n    {name} - {cat}" for name, cat in distractors)
    text = text[: m.end()] + decl + text[m.end():]
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    out_dir = Path(tempfile.gettempdir()) / "vid2wam_liberoplus"
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{Path(bddl_file).stem}_{digest}.bddl"
    if not out.exists():  # content-addressed: concurrent workers write the same bytes
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, out)
    return str(out)


# ------------------------------------------------------------------ state mapping
class StateMap:
    """Maps LIBERO's flattened init state (time, qpos, qvel) onto a model with extra free joints."""

    def __init__(self, model, extra_joint_names: list[str]):
        extra_q, extra_v = set(), set()
        for name in extra_joint_names:
            j = model.joint(name)
            adr, dadr = int(j.qposadr[0]), int(j.dofadr[0])
            extra_q.update(range(adr, adr + 7))
            extra_v.update(range(dadr, dadr + 6))
        self.nq, self.nv = model.nq, model.nv
        self.keep_q = np.array([i for i in range(model.nq) if i not in extra_q], int)
        self.keep_v = np.array([i for i in range(model.nv) if i not in extra_v], int)

    def expand(self, state: np.ndarray, current_qpos: np.ndarray) -> np.ndarray:
        n_q, n_v = len(self.keep_q), len(self.keep_v)
        if len(state) != 1 + n_q + n_v:
            raise RuntimeError(f"init state has {len(state)} entries; expected {1 + n_q + n_v} for the unpatched scene")
        qpos = current_qpos.copy()
        qpos[self.keep_q] = state[1:1 + n_q]
        qvel = np.zeros(self.nv)
        qvel[self.keep_v] = state[1 + n_q:]
        return np.concatenate([[state[0]], qpos, qvel])


# ------------------------------------------------------------------ geometry helpers
def _body_geoms(model, body_ids) -> list[int]:
    body_ids = set(body_ids)
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in body_ids
            and (model.geom_contype[g] or model.geom_conaffinity[g])]


def _subtree(model, root: int) -> list[int]:
    return [b for b in range(model.nbody) if _is_descendant(model, b, root)]


def _is_descendant(model, b: int, root: int) -> bool:
    while b > 0:
        if b == root:
            return True
        b = int(model.body_parentid[b])
    return root == 0


def _lowest_z(model, data, geoms) -> float:
    low = np.inf
    for g in geoms:
        c, h = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
        mat = data.geom_xmat[g].reshape(3, 3)
        centre = data.geom_xpos[g] + mat @ c
        low = min(low, centre[2] - np.abs(mat[2]) @ h)
    return float(low)


def _footprint(model, data, geoms, body_xy) -> tuple[np.ndarray, float]:
    """The geoms' xy bounding box as (centre offset from the body origin, radius)."""
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for g in geoms:
        c, h = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
        mat = data.geom_xmat[g].reshape(3, 3)
        centre = (data.geom_xpos[g] + mat @ c)[:2]
        ext = np.abs(mat[:2]) @ h
        lo, hi = np.minimum(lo, centre - ext), np.maximum(hi, centre + ext)
    return (lo + hi) / 2 - body_xy, float(np.linalg.norm(hi - lo) / 2)


class _Scene:
    """What placement needs to know about a robosuite LIBERO env."""

    def __init__(self, env, distractor_names):
        self.env = env
        self.model, self.data = env.sim.model._model, env.sim.data._data
        m = self.model
        self.distractors = list(distractor_names)
        self.robot_bodies = {b for b in range(m.nbody) if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "")
                             .startswith(("robot0_", "gripper0_", "mount0_"))}
        self.root = {name: m.body(env.objects_dict[name].root_body).id for name in env.objects_dict}
        for name in env.fixtures_dict:
            if name in ("main_table", "floor", "countertop", "coffee_table"):
                continue
            self.root[name] = m.body(env.fixtures_dict[name].root_body).id
        self.geoms = {name: _body_geoms(m, _subtree(m, b)) for name, b in self.root.items()}
        # The support: world/floor/table bodies by name, plus whatever non-object body lies right
        # under the scene's objects (arenas name their tables differently).
        object_bodies = {int(m.geom_bodyid[g]) for geoms in self.geoms.values() for g in geoms}
        self.support_bodies = {0} | {b for b in range(m.nbody) if b not in object_bodies and any(
            k in (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "") for k in ("table", "floor"))}
        mujoco.mj_kinematics(m, self.data)
        for name in env.objects_dict:
            if name in self.distractors:
                continue
            low = _lowest_z(m, self.data, self.geoms[name])
            _, body = self.ray_down(self.data.xpos[self.root[name]][:2], self.root[name], z_from=low + 0.01)
            if (
                body >= 0
                and body not in object_bodies
                and not (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or "").startswith(
                    ("robot0_", "gripper0_", "mount0_")
                )
            ):
                self.support_bodies.add(body)

    def free_joint(self, name):
        return self.env.objects_dict[name].joints[-1]

    def set_pose(self, name, pos, quat):
        self.env.sim.data.set_joint_qpos(self.free_joint(name), np.concatenate([pos, quat]))
        mujoco.mj_kinematics(self.model, self.data)

    def pose(self, name):
        q = self.env.sim.data.get_joint_qpos(self.free_joint(name))
        return np.array(q[:3]), np.array(q[3:])

    def ray_down(self, xy, exclude_body=-1, z_from=3.0):
        """(height, body) of the first non-robot geom below (x, y, z_from); (None, -1) if none."""
        # The arm is not a surface: look through it.
        z, geom = ray_down(self.model, self.data, (xy[0], xy[1], z_from),
                           lambda g: int(self.model.geom_bodyid[g]) in self.robot_bodies, exclude_body)
        if z is None:
            return None, -1
        return float(z + RAY_STEP), int(self.model.geom_bodyid[geom])

    def obstacles(self, skip: str):
        """(xy, radius) circles of every other object and fixture collision geom."""
        out = []
        for name, geoms in self.geoms.items():
            if name == skip:
                continue
            for g in geoms:
                if self.data.geom_xpos[g][2] < -1.0:
                    continue  # parked below the floor while the layout is drawn
                # The geom's bounding box seen from above, as a circle.
                c, h = self.model.geom_aabb[g][:3], self.model.geom_aabb[g][3:]
                mat = self.data.geom_xmat[g].reshape(3, 3)
                centre = self.data.geom_xpos[g] + mat @ c
                out.append((centre[:2].copy(), float(np.linalg.norm(np.abs(mat[:2]) @ h))))
        return out

    def drop_to_surface(self, name, xy, quat, surface_z):
        pos = np.array([xy[0], xy[1], surface_z + 0.3])
        self.set_pose(name, pos, quat)
        pos[2] += surface_z + 0.002 - _lowest_z(self.model, self.data, self.geoms[name])
        self.set_pose(name, pos, quat)
        return pos

    def touching_other_than_support(self, names) -> list[str]:
        mujoco.mj_forward(self.model, self.data)
        bad = []
        mine = {g: n for n in names for g in self.geoms[n]}
        for c in self.data.contact[: self.data.ncon]:
            if c.dist > 0:
                continue
            for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if a in mine and self.model.geom_bodyid[b] not in self.support_bodies:
                    bad.append(f"{mine[a]}~{mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, b)}")
        return bad


def goal_target(env) -> str | None:
    """The movable object the task is about: first goal argument that is a movable object."""
    for pred in env.parsed_problem["goal_state"]:
        for arg in pred[1:]:
            if arg in env.objects_dict and not arg.startswith(PREFIX):
                return arg
    for name in env.parsed_problem.get("obj_of_interest", []):
        if name in env.objects_dict:
            return name
    return None


def _goal_sites(env):
    out = []
    for pred in env.parsed_problem["goal_state"]:
        for arg in pred[1:]:
            if arg in env.object_sites_dict:
                out.append(arg)
    return out


class _Placement:
    """One layout's fixed context (start poses, goal regions, placement area) and its placement steps.

    :func:`arrange` runs the draws; each draw restores the start, moves the target
    (:meth:`displace_target`), places the distractors (:meth:`place_distractors`) and
    is then checked as a whole. The draws share one random stream, so a layout is a
    function of (seed, trial).
    """

    def __init__(self, env, distractors, seed: int, strength: float, trial: int):
        self.env, self.distractors, self.strength = env, distractors, strength
        self.scene = scene = _Scene(env, [n for n, _ in distractors])
        m, d = self.m, self.d = scene.model, scene.data
        mujoco.mj_forward(m, d)
        self.rng = np.random.default_rng([seed, 7, trial])
        self.target = goal_target(env)
        self.start = {n: scene.pose(n) for n in env.objects_dict}
        self.parking = {name: np.array([0.0, 0.0, -5.0 - 0.5 * i]) for i, (name, _) in enumerate(distractors)}
        self.eef_xy = d.site_xpos[m.site("gripper0_grip_site").id][:2].copy()
        self.goal_circles = []
        for site in _goal_sites(env):
            sid = m.site(site).id
            self.goal_circles.append((d.site_xpos[sid][:2].copy(),
                                      max(float(np.linalg.norm(m.site_size[sid][:2])), 0.05)))
        # Placement area: the objects' own spread, widened; free_spot keeps footprints over the support.
        movable = [n for n in env.objects_dict if not n.startswith(PREFIX)]
        xy = np.array([self.start[n][0][:2] for n in movable])
        self.lo, self.hi = xy.min(0) - AREA_MARGIN, xy.max(0) + AREA_MARGIN
        # Rays for free spots start above the objects but below the arm, which is not an obstacle on the table.
        self.ray_from = max(float(self.start[n][0][2]) for n in movable) + 0.15
        self.rejected: dict[str, int] = {}
        self.target_info = {"target": self.target, "displaced": False, "shift_m": 0.0}
        self.target_movable = self._target_rests_on_table()

    def _target_rests_on_table(self) -> bool:
        if self.target is None:
            return False
        scene, target = self.scene, self.target
        tpos, _ = self.start[target]
        low = _lowest_z(self.m, self.d, scene.geoms[target])
        # Cast from inside the object (itself excluded): what is right under it. Not from high up:
        # the arm above would shadow it; not from its bottom: some init states sink it into the floor.
        surf, body = scene.ray_down(tpos[:2], exclude_body=scene.root[target], z_from=max(low + 0.03, float(tpos[2])))
        # Official init states hold objects a few cm up (they drop during the settle steps): what
        # matters is that the table, not a box or a drawer, is the first thing below.
        movable = body in scene.support_bodies and surf is not None and low - surf < 0.1
        if not movable:
            below = mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_BODY, body) if body >= 0 else None
            self.target_info["reason"] = f"target does not rest on the table (below it: {below})"
        return movable

    def reject(self, why: str) -> None:
        self.rejected[why] = self.rejected.get(why, 0) + 1

    def free_spot(self, name, xy_c, radius, placed, clearance=CLEARANCE, gripper=True):
        """Support height if a footprint circle at ``xy_c`` is free, else None."""
        scene, surf = self.scene, None
        for dxy in ((0, 0), (radius, 0), (-radius, 0), (0, radius), (0, -radius)):
            z, body = scene.ray_down(xy_c + np.asarray(dxy), exclude_body=scene.root[name], z_from=self.ray_from)
            if z is None or body not in scene.support_bodies:
                return self.reject("not over the table")
            surf = z if surf is None else max(surf, z)
        for c, r in scene.obstacles(name) + self.goal_circles + placed:
            if np.linalg.norm(xy_c - c) < r + radius + clearance:
                return self.reject("too close to an object")
        if gripper and np.linalg.norm(xy_c - self.eef_xy) < GRIPPER_CLEARANCE + radius:
            return self.reject("under the gripper")
        return surf

    def restore_start(self) -> None:
        """The start layout, distractors parked apart far below the floor."""
        for n, (p, q) in self.start.items():
            self.scene.set_pose(n, self.parking[n] if n in self.parking else p, q)

    def displace_target(self, placed: list, info: dict) -> None:
        """Slide the target to a free spot nearby (recorded in ``info``), or leave it where it was."""
        scene, target = self.scene, self.target
        tpos, tquat = self.start[target]
        park = np.array([0.0, 0.0, -9.0])
        info.update(displaced=False, reason="no free spot on this draw")
        for _ in range(TARGET_TRIES):
            shift = target_shift(self.strength) * self.rng.uniform(0.7, 1.0)
            ang = self.rng.uniform(0, 2 * np.pi)
            new_xy = tpos[:2] + shift * np.array([np.cos(ang), np.sin(ang)])
            scene.set_pose(target, np.array([*new_xy, tpos[2]]), tquat)
            offset, radius = _footprint(self.m, self.d, scene.geoms[target], new_xy)
            scene.set_pose(target, park, tquat)
            # LIBERO's own layouts are tighter than our bounding circles: for the target the
            # circles only screen candidates, and the contact test below decides.
            surf = self.free_spot(target, new_xy + offset, TARGET_RADIUS_FACTOR * radius, placed, clearance=0.0,
                                  gripper=False)  # the target starts near the gripper anyway
            if surf is None:
                continue
            scene.drop_to_surface(target, new_xy, tquat, surf)
            if scene.touching_other_than_support([target]):
                self.reject("target would touch another object")
                continue
            placed.append((new_xy + offset, radius))
            info.update(displaced=True, shift_m=round(float(shift), 4), angle_rad=round(float(ang), 4))
            info.pop("reason", None)
            return
        scene.set_pose(target, tpos, tquat)

    def _upright_quat(self, name: str) -> np.ndarray:
        """The object's authored upright rotation, then a random yaw."""
        obj = self.env.objects_dict[name]
        rot, axis = getattr(obj, "rotation", None), getattr(obj, "rotation_axis", None) or "z"
        if isinstance(rot, dict) or axis not in ("x", "y", "z"):
            rot, axis = 0.0, "z"  # an unusual convention: upright as authored
        angle = float(np.mean(rot)) if isinstance(rot, (tuple, list)) else float(rot or 0.0)
        return quat_mul(quat_about("z", self.rng.uniform(0, 2 * np.pi)), quat_about(axis, angle))

    def place_distractors(self, placed: list) -> dict | None:
        """Each distractor on a free spot of the area; their poses, or None if one finds no spot."""
        scene, poses = self.scene, {}
        for name, cat in self.distractors:
            quat = self._upright_quat(name)
            for _ in range(SPOT_TRIES):
                cand = self.rng.uniform(self.lo, self.hi)  # where the footprint's centre goes
                scene.set_pose(name, np.array([*cand, 1.5]), quat)
                offset, radius = _footprint(self.m, self.d, scene.geoms[name], cand)
                scene.set_pose(name, self.parking[name], quat)
                surf = self.free_spot(name, cand, radius, placed)
                if surf is not None:
                    pos = scene.drop_to_surface(name, cand - offset, quat, surf)
                    placed.append((cand, radius))
                    poses[name] = {"category": cat, "pos": pos.round(4).tolist()}
                    break
            else:
                self.reject(f"no spot for {cat}")
                return None
        return poses

    def rejects_whole(self, info: dict, draw: int) -> bool:
        """Whether the draw's layout fails a whole-scene check (contacts, goal already met, target unmoved)."""
        check = [n for n, _ in self.distractors] + ([self.target] if info.get("displaced") else [])
        touching = self.scene.touching_other_than_support(check)
        if touching:
            self.reject("contact: " + touching[0])
            return True
        if self.env._check_success():
            self.reject("goal already holds")
            return True
        # prefer a draw that really moves the target
        return self.target_movable and not info.get("displaced") and draw < PREFER_DISPLACED_DRAWS


def arrange(env, distractors: list[tuple[str, str]], seed: int, strength: float, trial: int) -> dict:
    """Place the distractors and displace the target in ``env`` (robosuite LIBERO env, in its start state)."""
    plan = _Placement(env, distractors, seed, strength, trial)
    for draw in range(MAX_DRAWS):
        plan.restore_start()
        placed: list[tuple[np.ndarray, float]] = []
        info = dict(plan.target_info)
        if plan.target_movable:
            plan.displace_target(placed, info)
        poses = plan.place_distractors(placed)
        if poses is None or plan.rejects_whole(info, draw):
            continue
        return {**info, "draw": draw, "distractors": poses, "rejections": dict(plan.rejected)}
    raise RuntimeError(f"layout: no valid arrangement in {MAX_DRAWS} draws (seed {seed}, trial {trial}); "
                       f"rejections: {plan.rejected}")


# ------------------------------------------------------------------ goal reachability
def set_goal_state(env) -> list[str]:
    """Teleport the scene so every goal predicate of ``env`` (robosuite LIBERO env) can hold.

    Movable objects are dropped onto / into their goal object or region, articulated
    fixtures are set to a joint value inside the goal range. Returns what was done;
    raises ValueError for predicates it cannot set. The caller steps the
    physics to let dropped objects settle before checking success.
    """
    scene = _Scene(env, [n for n in env.objects_dict if n.startswith(PREFIX)])
    m, d = scene.model, scene.data
    done = []
    used: dict[str, int] = {}  # goal regions already given an object
    preds = env.parsed_problem["goal_state"]
    sharing: dict[str, int] = {}
    for pred in preds:
        if pred[0] in ("on", "in"):
            sharing[pred[2]] = sharing.get(pred[2], 0) + 1
    # Articulations first: a drawer must be open before something can go in it.
    for pred in sorted(preds, key=lambda p: p[0] in ("on", "in")):
        kind = pred[0]
        if kind in ("open", "close", "turnon", "turnoff"):
            name = pred[1]
            state = env.object_states_dict[name]
            parent = getattr(state, "parent_name", name)
            obj = env.get_object(parent)
            key = {"open": "default_open_ranges", "close": "default_close_ranges",
                   "turnon": "default_turnon_ranges", "turnoff": "default_turnoff_ranges"}[kind]
            ranges = obj.object_properties["articulation"][key]
            state.set_joint(float(np.mean(ranges)))
            done.append(f"{kind} {name}")
        elif kind in ("on", "in"):
            a, b = pred[1], pred[2]
            mujoco.mj_forward(m, d)
            z_from, spread = 3.0, None
            if b in env.object_sites_dict:
                sid = m.site(b).id
                site = d.site_xpos[sid]
                xy = site[:2].copy()
                k, n = used.get(b, 0), sharing[b]
                used[b] = k + 1
                if n > 1:  # several objects into one region (both moka pots on the stove): along its diagonal
                    half = d.site_xmat[sid].reshape(3, 3)[:2, :2] @ m.site_size[sid][:2]
                    spread = (k - (n - 1) / 2) * 2 * 0.7 * half
                if kind == "in":  # a region inside a container (drawer, basket): cast from inside it
                    z_from = float(site[2]) + 0.01
            elif b in scene.root:
                xy = d.xpos[scene.root[b]][:2].copy()
            else:
                raise ValueError(f"goal {pred}: set_goal_state cannot place onto or into {b!r}")
            _, quat = scene.pose(a)
            scene.set_pose(a, np.array([*xy, 2.0]), quat)
            offset, radius = _footprint(m, d, scene.geoms[a], xy)
            if spread is not None:
                xy = xy + spread  # body origins (what "on a region" tests) stay inside the region
            scene.set_pose(a, np.array([0.0, 0.0, -9.0]), quat)
            mujoco.mj_kinematics(m, d)
            # On a surface: the highest point under the whole footprint (knobs, rims); into a
            # container: its floor under the centre (the walls would be hit otherwise).
            if kind == "in":
                probes = [xy]
            else:
                probes = [
                    xy + offset + 0.8 * np.asarray(p)
                    for p in ((0, 0), (radius, 0), (-radius, 0), (0, radius), (0, -radius))
                ]
            heights = [scene.ray_down(p, exclude_body=scene.root[a], z_from=z_from)[0] for p in probes]
            heights = [h for h in heights if h is not None]
            if not heights:
                raise RuntimeError(f"goal {pred}: nothing below the target to place {a!r} on")
            surf = max(heights)
            scene.drop_to_surface(a, xy, quat, surf + 0.005)
            env.sim.data.set_joint_qvel(scene.free_joint(a), np.zeros(6))
            done.append(f"{kind} {a} {b}")
        else:
            raise ValueError(
                f"goal predicate {pred[0]!r} is not supported by set_goal_state; "
                "supported: on, in, open, close, turnon, turnoff"
            )
    env.sim.forward()
    return done
