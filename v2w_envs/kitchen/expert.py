"""The FrankaKitchen expert: grasp a subtask's handle, then drive its joint with the hand held rigidly to it.

    expert = KitchenExpert()
    expert.bind(env)                       # the harness does this before each reset
    obs, info = env.reset(options={"trial": 0})
    expert.reset(env.unwrapped.task)
    action = expert.act(obs, env.unwrapped.instruction)[0]

Every subtask is one plan: open the fingers, move to a pre-grasp pose in front of
the handle, move onto it, close the fingers, then *carry the grasp along the
articulation*: each step the target hand pose is the grasp pose relative to the
handle's body, composed with that body's pose after advancing its joint a small
increment toward the goal (a rotation about the hinge axis through its anchor, a
translation along a slide, a waypoint for the free kettle). Because the increment
is applied to the joint's measured value, the plan is closed-loop: a door that
lags keeps the target on its handle.

Hand poses become actions by damped-least-squares inverse kinematics on the
``end_effector`` site's 6-D Jacobian over the seven arm joints (with a null-space
pull toward the initial posture), and a joint step ``dq`` becomes the 9-D
joint-velocity action ``dq / (2 * dt)`` (the env scales an action of 1 to 2 rad/s
over its 80 ms step). The fingers are the last two entries: +1 opens, -1 closes.

The expert reads the simulator (joint values and body poses), which the learned
policies never see: ``act`` ignores ``obs`` and reads the bound env's MuJoCo data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from v2w_envs import protocol
from v2w_envs.kitchen import tasks as T

# Hand orientations (columns: the end_effector site's x, y, z axes in the world).
# The approach axis is the site's z; the fingers close along its y.
FORWARD = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # point +y, fingers along x
FORWARD_FLAT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # point +y, fingers along z
DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])  # point -z, fingers along y


@dataclass(frozen=True)
class Plan:
    """How to grasp a subtask's handle and which way to drive it."""

    site: str  # the handle's site
    orientation: np.ndarray  # hand orientation at the grasp
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # grasp point minus the site, world frame
    approach: float = 0.10  # pre-grasp distance back along the approach axis
    depth: float = 0.0  # grasp this far past the site along the approach axis (handle deeper between the fingers)
    joint: str = ""  # the joint to drive ("" for the kettle: waypoints)
    goal: float = 0.0  # the joint value to drive toward
    increment: float = 0.05  # joint advance per step (rad or m)
    turn_hand: bool = True  # the hand turns with the handle (False: a round handle turns between the fingers)
    # Learn the joints' lag only from joint steps below this (rad). The kettle's hand comes down from above
    # and learning the inertia of that fast move as lag overshoots into the handle; elsewhere the lag is learnt
    # always (the high cabinets need it learnt on the way up).
    slow_step: float = np.inf
    push: bool = False  # fingers closed throughout: the closed hand pushes the handle instead of holding it


PLANS: dict[str, Plan] = {
    "microwave": Plan("microhandle_site", FORWARD, joint="microwave", goal=-1.0, increment=0.06),
    "kettle": Plan("kettle_site", DOWN, approach=0.15, slow_step=0.10),
    "light switch": Plan("light_site", FORWARD, offset=(0.03, 0.0, 0.0), joint="light_switch", goal=-0.69,
                         increment=0.10, push=True),
    "slide cabinet": Plan("slide_site", FORWARD, joint="slide_cabinet", goal=0.40, increment=0.02),
    # The door handle sits at the edge of the arm's reach: held 6 cm below its middle, 2 cm deep.
    "hinge cabinet": Plan("hinge_site2", FORWARD, offset=(0.0, 0.0, -0.06), depth=0.02, turn_hand=False,
                          joint="right_hinge_cabinet", goal=1.55, increment=0.06),
    "bottom burner": Plan("knob2_site", FORWARD, joint="knob_Joint_2", goal=-1.2, increment=0.08),
    "top burner": Plan("knob4_site", FORWARD, joint="knob_Joint_4", goal=-1.2, increment=0.08),
}
# The kettle's path after the grasp: lift, carry over the top-left burner, set down (body displacements, m).
KETTLE_WAYPOINTS = ((0.0, 0.0, 0.10), (0.04, 0.40, 0.10), (0.04, 0.40, 0.01))
KETTLE_SPEED = 0.025  # m per step

ARM = slice(0, 7)
DAMPING = 0.05
MAX_POS_STEP = 0.04  # m of hand motion asked per step
MAX_ROT_STEP = 0.25  # rad
NULLSPACE_GAIN = 0.05
LIMIT_MARGIN = 0.3  # rad from a joint limit where the null space starts pushing back
BIAS_RATE = 0.5  # how fast the lag estimate follows (per step)
MAX_BIAS = 0.3  # rad


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Axis * angle of a rotation matrix."""
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    if angle < 1e-6:
        return np.zeros(3)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.sin(angle)
    if s < 1e-6:  # ~pi: take the axis from the symmetric part
        w, V = np.linalg.eigh((R + R.T) / 2.0)
        return V[:, np.argmax(w)] * angle
    return v / (2.0 * s) * angle


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


class KitchenExpert:
    """Scripted policy for the seven FrankaKitchen subtasks (see the module docstring)."""

    action_dim = T.ACTION_DIM

    def __init__(self) -> None:
        self._env = None
        self.subtask: str | None = None
        self.phase = ""
        self.steps = 0

    def bind(self, env) -> None:
        env = getattr(env, "unwrapped", env)
        task = getattr(env, "task", None)
        if getattr(task, "benchmark", None) != T.BENCHMARK or not hasattr(env, "sim"):
            raise ValueError(f"KitchenExpert needs a Vid2WAM kitchen env, got {type(env).__name__}.")
        self._env = env

    def reset(self, task) -> None:
        name = task.get("native_task_id") if isinstance(task, dict) else getattr(task, "native_task_id", task)
        protocol.choose("kitchen subtask", name, T.SUBTASKS)
        if self._env is not None and self._env.task.native_task_id != name:
            raise ValueError(f"reset with subtask {name!r}, but the bound env runs {self._env.task.native_task_id!r}.")
        self.subtask = name
        self.plan = PLANS[name]
        self.phase, self.steps, self._phase_steps = "orient", 0, 0
        self._rel = None  # hand pose in the handle body's frame, fixed at the grasp
        self._waypoint = 0
        self._q_home = None
        self._intended, self._bias, self._slow = None, np.zeros(7), False

    # ------------------------------------------------------------------ kinematics
    def _site_pose(self, name):
        d = self._env.sim.data
        return d.site(name).xpos.copy(), d.site(name).xmat.reshape(3, 3).copy()

    def _body_pose(self, body_id):
        d = self._env.sim.data
        return d.xpos[body_id].copy(), d.xmat[body_id].reshape(3, 3).copy()

    def _ik(self, p_des, R_des) -> np.ndarray:
        import mujoco

        m, d = self._env.sim.model, self._env.sim.data
        sid = m.site("end_effector").id
        p, R = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
        dp = p_des - p
        n = np.linalg.norm(dp)
        if n > MAX_POS_STEP:
            dp *= MAX_POS_STEP / n
        dr = _rotvec(R_des @ R.T)
        n = np.linalg.norm(dr)
        if n > MAX_ROT_STEP:
            dr *= MAX_ROT_STEP / n
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, sid)
        J = np.vstack([jacp[:, ARM], jacr[:, ARM]])
        q = d.qpos[ARM]
        low, high = self._env.sim.robot_env.robot_pos_bound[ARM].T
        # Null space: away from the joint limits (a joint within LIMIT_MARGIN is pushed back).
        margin = np.minimum(q - low, high - q)
        posture = np.where(q - low < LIMIT_MARGIN, 1.0, 0.0) - np.where(high - q < LIMIT_MARGIN, 1.0, 0.0)
        posture = NULLSPACE_GAIN * posture * np.clip(LIMIT_MARGIN - margin, 0.0, None) / LIMIT_MARGIN
        free = np.ones(7, bool)
        for _ in range(3):  # a joint the step would push past its limit is held, and the rest re-solved
            Jf = J * free
            J_pinv = Jf.T @ np.linalg.inv(Jf @ Jf.T + DAMPING ** 2 * np.eye(6))
            dq = J_pinv @ np.concatenate([dp, dr]) + (np.eye(7) - J_pinv @ Jf) @ posture * free
            blocked = free & (((q + dq) < low + 0.02) & (dq < 0) | ((q + dq) > high - 0.02) & (dq > 0))
            if not blocked.any():
                break
            free &= ~blocked
        return dq

    def _action(self, p_des, R_des, fingers: float) -> np.ndarray:
        q = self._env.sim.data.qpos[ARM]
        # Learn the joints' steady lag (gravity against the position servos) while the hand moves
        # slowly; during fast moves the lag is mostly inertia, and learning it would overshoot.
        if self._intended is not None and self._slow:
            self._bias = np.clip(self._bias + BIAS_RATE * (self._intended - q), -MAX_BIAS, MAX_BIAS)
        dq = self._ik(p_des, R_des)
        self._intended = q + dq
        self._slow = float(np.linalg.norm(dq)) < self.plan.slow_step
        action = np.empty(T.ACTION_DIM, np.float32)
        action[:7] = np.clip((dq + self._bias) / (T.ACTION_SCALE * self._env.control_dt), -1.0, 1.0)
        action[7:] = fingers
        return action

    def _hand_error(self, p_des, R_des) -> tuple[float, float]:
        p, R = self._site_pose("end_effector")
        return float(np.linalg.norm(p_des - p)), float(np.linalg.norm(_rotvec(R_des @ R.T)))

    # ------------------------------------------------------------------ plan
    def _grasp_pose(self):
        plan = self.plan
        p_site, _ = self._site_pose(plan.site)
        return p_site + np.asarray(plan.offset) + plan.orientation[:, 2] * plan.depth, plan.orientation

    def _advanced_body_pose(self):
        """The handle body's pose after one increment of its motion toward the goal."""
        m, d = self._env.sim.model, self._env.sim.data
        plan = self.plan
        bid = m.site(plan.site).bodyid[0]
        p_body, R_body = self._body_pose(bid)
        if not plan.joint:  # the kettle: toward the next waypoint of its free motion
            target = self._kettle_start + np.asarray(KETTLE_WAYPOINTS[self._waypoint])
            delta = target - p_body
            n = np.linalg.norm(delta)
            if n < 0.015 and self._waypoint < len(KETTLE_WAYPOINTS) - 1:
                self._waypoint += 1
            if n > KETTLE_SPEED:
                delta *= KETTLE_SPEED / n
            return p_body + delta, self._kettle_R
        j = m.joint(plan.joint).id
        q = d.qpos[m.jnt_qposadr[j]]
        step = float(np.clip(plan.goal - q, -plan.increment, plan.increment))
        axis, anchor = d.xaxis[j].copy(), d.xanchor[j].copy()
        if m.jnt_type[j] == 2:  # slide
            return p_body + axis * step, R_body
        Rot = _axis_rotation(axis, step)
        return anchor + Rot @ (p_body - anchor), Rot @ R_body

    def act(self, obs=None, instruction: str | None = None) -> np.ndarray:
        if self._env is None:
            raise RuntimeError("KitchenExpert.act needs the simulator: call bind(env) first.")
        if self.subtask is None:
            raise RuntimeError("call reset(task) before act().")
        d = self._env.sim.data
        if self._q_home is None:
            self._q_home = d.qpos[ARM].copy()
            self._p_start = d.site("end_effector").xpos.copy()
        self.steps += 1
        self._phase_steps += 1
        plan = self.plan
        p_grasp, R_grasp = self._grasp_pose()
        open_ = -1.0 if plan.push else 1.0
        if self.phase == "orient":  # turn the hand in place first, so the swing sweeps free space
            if self._hand_error(self._p_start, R_grasp)[1] < 0.15 or self._phase_steps > 30:
                self._next("pregrasp")
            return self._action(self._p_start, R_grasp, open_)[None]
        if self.phase == "pregrasp":
            p_des = p_grasp - R_grasp[:, 2] * plan.approach
            if self._hand_error(p_des, R_grasp) < (0.02, 0.1) or self._phase_steps > 60:
                self._next("reach")
            return self._action(p_des, R_grasp, open_)[None]
        if self.phase == "reach":
            e = self._hand_error(p_grasp, R_grasp)
            if (e[0] < 0.008 and e[1] < 0.06) or self._phase_steps > 40:
                self._next("close")
            return self._action(p_grasp, R_grasp, open_)[None]
        if self.phase == "close":
            if self._phase_steps >= 6:
                m = self._env.sim.model
                bid = m.site(plan.site).bodyid[0]
                p_b, R_b = self._body_pose(bid)
                p_h, R_h = (p_grasp, R_grasp) if plan.push else self._site_pose("end_effector")
                self._rel = (R_b.T @ (p_h - p_b), R_b.T @ R_h)
                self._kettle_start, self._kettle_R = p_b, R_b
                self._next("drive")
            return self._action(p_grasp, R_grasp, -1.0)[None]
        # drive: carry the grasp with the handle's body
        p_b, R_b = self._advanced_body_pose()
        if plan.turn_hand:
            p_des, R_des = p_b + R_b @ self._rel[0], R_b @ self._rel[1]
        else:  # the hand keeps its orientation and stays centred on the (advanced) handle
            m = self._env.sim.model
            site = m.site(plan.site).id
            p_des = p_b + R_b @ m.site_pos[site] + np.asarray(plan.offset) + R_grasp[:, 2] * plan.depth
            R_des = R_grasp
        return self._action(p_des, R_des, -1.0)[None]

    def _next(self, phase: str) -> None:
        self.phase, self._phase_steps = phase, 0
