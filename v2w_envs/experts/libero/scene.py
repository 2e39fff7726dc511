"""Privileged scene state of a LIBERO env, read fresh each step (closed loop)."""

from __future__ import annotations

import numpy as np

from v2w_envs.geometry import quat_xyzw_to_mat


class Scene:
    """Poses of the robot, objects, fixture parts and BDDL regions, in the world frame."""

    def __init__(self, env):
        self.env = env.unwrapped
        self.raw = self.env.raw_env  # LIBERO ControlEnv
        self.problem = self.raw.env.parsed_problem
        self._aabb_cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    # ---------------------------------------------------------------- raw handles
    @property
    def sim(self):
        return self.env.sim

    @property
    def model(self):
        return self.env.sim.model

    @property
    def data(self):
        return self.env.sim.data

    # ---------------------------------------------------------------- robot
    @property
    def obs(self) -> dict:
        return self.env.raw_obs

    def eef_pos(self) -> np.ndarray:
        return np.asarray(self.obs["robot0_eef_pos"], dtype=np.float64)

    def eef_mat(self) -> np.ndarray:
        return quat_xyzw_to_mat(self.obs["robot0_eef_quat"])

    def gripper_width(self) -> float:
        q = self.obs["robot0_gripper_qpos"]
        return float(q[0] - q[1])

    # ---------------------------------------------------------------- objects
    def body_pos(self, name: str) -> np.ndarray:
        return self.data.body_xpos[self.model.body_name2id(name)].copy()

    def body_mat(self, name: str) -> np.ndarray:
        return self.data.body_xmat[self.model.body_name2id(name)].reshape(3, 3).copy()

    def obj_pos(self, name: str) -> np.ndarray:
        """Body origin of a LIBERO object (what the BDDL predicates test)."""
        return self.data.body_xpos[self.raw.env.obj_body_id[name]].copy()

    def obj_mat(self, name: str) -> np.ndarray:
        return self.data.body_xmat[self.raw.env.obj_body_id[name]].reshape(3, 3).copy()

    def geom_pos(self, name: str) -> np.ndarray:
        return self.data.geom_xpos[self.model.geom_name2id(name)].copy()

    def geom_mat(self, name: str) -> np.ndarray:
        return self.data.geom_xmat[self.model.geom_name2id(name)].reshape(3, 3).copy()

    def site_pos(self, name: str) -> np.ndarray:
        return self.data.site_xpos[self.model.site_name2id(name)].copy()

    def site_mat(self, name: str) -> np.ndarray:
        return self.data.site_xmat[self.model.site_name2id(name)].reshape(3, 3).copy()

    def geom_boxes(self, ids) -> tuple[np.ndarray, np.ndarray]:
        """World-frame (lo, hi) AABBs, shape (n, 3) each, of the geoms ``ids``, from their local AABBs."""
        m, d = self.env.model, self.env.data
        ids = np.asarray(ids, dtype=int)
        R = d.geom_xmat[ids].reshape(-1, 3, 3)
        c = d.geom_xpos[ids] + np.einsum("nij,nj->ni", R, m.geom_aabb[ids, :3])
        h = np.einsum("nij,nj->ni", np.abs(R), m.geom_aabb[ids, 3:])
        return c - h, c + h

    def geom_box(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World (lo, hi) AABB of one geom."""
        lo, hi = self.geom_boxes([self.model.geom_name2id(name)])
        return lo[0], hi[0]

    def qpos(self, joint: str) -> float:
        return float(self.data.qpos[self.model.get_joint_qpos_addr(joint)])

    def region_box(self, region: str) -> tuple[np.ndarray, np.ndarray]:
        """(center, half extents) of a BDDL region, as LIBERO's ``in_box`` tests it."""
        site = self.raw.env.object_sites_dict[region]
        center = self.site_pos(region)
        half = np.abs(self.site_mat(region) @ np.asarray(site.size, dtype=np.float64))
        return center, half

    def _geoms(self, obj: str) -> np.ndarray:
        """Collision geoms of an object's body subtree (cached: the model never changes)."""
        if obj not in self._aabb_cache:
            m = self.env.model
            root = self.raw.env.obj_body_id[obj]
            ids = []
            for g in range(m.ngeom):
                if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                    continue  # visual-only mesh
                b = m.geom_bodyid[g]
                while b != 0 and b != root:
                    b = m.body_parentid[b]
                if b == root:
                    ids.append(g)
            self._aabb_cache[obj] = np.asarray(ids, dtype=int)
        return self._aabb_cache[obj]

    def aabb(self, obj: str) -> tuple[np.ndarray, np.ndarray]:
        """World-frame (lo, hi) of an object's collision geoms, from their local AABBs."""
        lo, hi = self.geom_boxes(self._geoms(obj))
        return lo.min(axis=0), hi.max(axis=0)

    def obstacle_boxes(self, exclude: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World (lo, hi) AABBs of every collision geom except the robot's and ``exclude``'s.

        Fixtures count (drawer walls, cabinet tops, racks): what the hand can hit.
        """
        m = self.env.model
        key = ("obstacles", exclude)
        if key not in self._aabb_cache:
            skip = set(self._geoms(exclude).tolist()) if exclude is not None else set()
            ids = []
            for g in range(m.ngeom):
                if (m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0) or g in skip:
                    continue
                root = m.body_rootid[m.geom_bodyid[g]]
                if m.body(root).name.startswith(("robot", "gripper", "mount")) or m.geom_bodyid[g] == 0:
                    continue  # the arm itself and the floor
                ids.append(g)
            self._aabb_cache[key] = np.asarray(ids, dtype=int)
        return self.geom_boxes(self._aabb_cache[key])

    def contacts(self, a: str, b: str) -> bool:
        """Whether objects ``a`` and ``b`` touch (LIBERO's own contact test)."""
        env = self.raw.env
        return bool(env.check_contact(env.get_object(a), env.get_object(b)))





ROBOT_ROOTS = ("robot", "gripper", "mount")  # root-body name prefixes of the arm's own geoms


def surface_z(scene: Scene, xy, z_from: float, exclude_body: int = -1, radius: float = 0.0,
              skip_robot: bool = False) -> float:
    """Height of the highest collision surface under ``xy`` (rays cast down from
    ``z_from``; with ``radius``, also at 4 points around ``xy`` and the max kept).
    With ``skip_robot``, a ray that hits the arm (the hand hovering over the spot) goes on below it."""
    import mujoco

    m, d = scene.env.model, scene.env.data
    groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # robosuite collision geoms live in group 0
    gid = np.zeros(1, dtype=np.int32)
    best = -np.inf
    offsets = [(0.0, 0.0)] + ([(radius, 0), (-radius, 0), (0, radius), (0, -radius)] if radius else [])
    for dx, dy in offsets:
        z = z_from
        for _ in range(20):
            pnt = np.array([xy[0] + dx, xy[1] + dy, z], dtype=np.float64)
            dist = mujoco.mj_ray(m, d, pnt, np.array([0.0, 0.0, -1.0]), groups, 1, exclude_body, gid)
            if dist < 0:
                break
            hit = m.body(m.body_rootid[m.geom_bodyid[gid[0]]]).name
            if skip_robot and hit.startswith(ROBOT_ROOTS):
                z = z - dist - 1e-4
                continue
            best = max(best, z - dist)
            break
    return float(best)
