"""Scripted LIBERO experts: skill math, and real-simulator episodes on a sample of tasks."""

from __future__ import annotations

import numpy as np
import pytest

from v2w_envs.experts.libero.skills import (
    closing_yaw,
    mat_to_axis_angle,
    rot_axis,
    rot_z,
    rotation_error,
    top_down,
)


# ------------------------------------------------------------------ skill math (no simulator)
def test_axis_angle_of_a_known_rotation():
    np.testing.assert_allclose(mat_to_axis_angle(rot_z(0.3)), [0.0, 0.0, 0.3], atol=1e-9)
    np.testing.assert_allclose(mat_to_axis_angle(np.eye(3)), np.zeros(3), atol=1e-12)
    R = rot_axis([1.0, 2.0, -1.0], 1.2)
    w = mat_to_axis_angle(R)
    np.testing.assert_allclose(np.linalg.norm(w), 1.2, atol=1e-9)
    np.testing.assert_allclose(w / 1.2, np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0), atol=1e-9)


def test_axis_angle_round_trips_including_near_pi():
    rng = np.random.default_rng(0)
    for angle in [0.01, 0.7, 2.0, 3.0, np.pi - 1e-6]:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = rot_axis(axis, angle)
        w = mat_to_axis_angle(R)
        np.testing.assert_allclose(rot_axis(w, np.linalg.norm(w)), R, atol=1e-6)


def test_rotation_error_is_the_world_frame_delta_osc_applies():
    R_cur = rot_axis([0.2, -0.5, 1.0], 0.8) @ top_down(0.4)
    R_tgt = top_down(-0.6)
    w = rotation_error(R_tgt, R_cur)
    # OSC_POSE premultiplies the delta: R_new = exp(w) @ R_cur.
    np.testing.assert_allclose(rot_axis(w, np.linalg.norm(w)) @ R_cur, R_tgt, atol=1e-9)


def test_closing_yaw_aligns_the_finger_axis_and_picks_the_nearer_half_turn():
    for direction in ([1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [-0.3, 0.8]):
        d = np.array(direction) / np.linalg.norm(direction)
        yaw = closing_yaw(d, 0.0)
        assert abs(yaw) <= np.pi / 2 + 1e-9
        fingers = top_down(yaw)[:2, 1]  # the fingers close along the gripper's y axis
        assert abs(abs(fingers @ d) - 1.0) < 1e-9
    assert abs(closing_yaw([0.0, 1.0], 3.0) - np.pi) < 1e-9  # stays near the current yaw


# ------------------------------------------------------------------ real episodes
def _libero_env(suite: str, task_id: int):
    import gymnasium as gym

    import v2w_envs  # noqa: F401

    return gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id, image_size=64,
                    disable_env_checker=True)


def _bound_expert(env, trial: int):
    """The public expert bound to ``env``, reset on init state ``trial``; returns (expert, first obs)."""
    from v2w_envs.experts.libero import LiberoExpert

    obs, _ = env.reset(options={"trial": trial})
    expert = LiberoExpert()
    expert.bind(env)
    expert.reset(env.unwrapped.task)
    return expert, obs


def _run(suite: str, task_id: int, trial: int):
    from v2w_envs.experts.libero import LiberoExpert

    env = _libero_env(suite, task_id)
    expert = LiberoExpert()
    try:
        expert.bind(env)
        obs, info = env.reset(options={"trial": trial})
        expert.reset(env.unwrapped.task)
        steps, success = 0, bool(info["is_success"])
        assert not success, "the task must not start solved"
        while True:
            chunk = expert.act(obs, env.unwrapped.instruction)
            assert chunk.shape == (1, 7) and np.all(np.abs(chunk) <= 1.0)
            obs, _, terminated, truncated, info = env.step(chunk[0])
            steps += 1
            if terminated or truncated:
                break
        return bool(info["is_success"]), steps, env.unwrapped.render_count, env.unwrapped.max_episode_steps
    finally:
        env.close()


# One task per suite (fast ones), covering bowl rim grasps, box grasps, the stove knob and a
# grasp-and-insert into the caddy; each solves in ~60-110 steps at physics speed.
@pytest.mark.parametrize(
    "suite,task_id,trial",
    [("spatial", 7, 0), ("object", 4, 1), ("goal", 9, 2), ("long", 9, 0),
     # the drawer skills: goal 1 sets the bowl clear of the open drawer's footprint first
     # (~270 steps), long 1 fills the bottom drawer and pushes it shut (~160 steps)
     ("goal", 1, 1), ("long", 1, 1)],
)
def test_expert_solves_a_task_of_each_suite(suite, task_id, trial):
    success, steps, renders, limit = _run(suite, task_id, trial)
    assert success, f"{suite} task {task_id} trial {trial} not solved in {steps} steps"
    assert steps < limit
    assert renders == 0  # privileged state only: the expert never reads an image


def test_expert_needs_bind_before_reset():
    from v2w_envs.experts.libero import LiberoExpert

    with pytest.raises(RuntimeError, match="bind"):
        LiberoExpert().reset(None)


class _BoxScene:
    """Just what ``hand_clearance`` reads: obstacle AABBs."""

    def __init__(self, boxes):
        self.boxes = boxes

    def obstacle_boxes(self, exclude=None):
        return (np.array([b[0] for b in self.boxes], dtype=float), np.array([b[1] for b in self.boxes], dtype=float))


def test_hand_clearance_sees_what_hangs_over_the_grasp_and_the_hand_width():
    from v2w_envs.experts.libero.manip import HAND_BOXES, hand_clearance

    grasp = np.array([0.0, 0.0, 0.92])
    # A drawer 14 cm above the grip site: the hand is below it at the grasp, but hits it on the way down.
    drawer = ([-0.05, -0.05, 1.06], [0.05, 0.05, 1.12])
    assert hand_clearance(_BoxScene([drawer]), "bowl", grasp, 0.0) < -0.05
    assert hand_clearance(_BoxScene([drawer]), "bowl", grasp, 0.0, sweep=0.0) == pytest.approx(1.06 - (0.92 + 0.126))
    # A post 12 cm to the side along the closing axis (yaw 0 closes along world y): the
    # 21 cm hand clears it by 1.4 cm; turned a quarter, the hand is 7 cm wide and clears it by 8.4 cm.
    post = ([-0.01, 0.12, 0.90], [0.01, 0.14, 1.0])
    along, across = HAND_BOXES[0][:2]
    assert hand_clearance(_BoxScene([post]), "bowl", grasp, 0.0) == pytest.approx(0.12 - along)
    assert hand_clearance(_BoxScene([post]), "bowl", grasp, np.pi / 2) == pytest.approx(0.12 - across)
    # Supports under the grasp do not count.
    table = ([-1, -1, 0.8], [1, 1, 0.90])
    assert hand_clearance(_BoxScene([table]), "bowl", grasp, 0.0) == 1.0


def test_long6_milk_carton_is_the_blocker_and_its_spot_clears_both_boxes():
    """long 6, init state 17: the hand of the cream cheese's grasp lands on the milk carton;
    the carton's aside spot leaves both boxes' grasp hands clear of it."""
    from v2w_envs.experts.libero import plans
    from v2w_envs.experts.libero.manip import grasp_for, hand_gap
    from v2w_envs.experts.libero.scene import Scene
    from v2w_envs.experts.libero.skills import Expert

    env = _libero_env("long", 6)
    try:
        env.reset(options={"trial": 17})
        ex = Expert(Scene(env))
        sc = ex.scene
        assert plans.goal_objects(ex) == ["cream_cheese_1", "butter_1"]
        assert plans.grasp_blocker(ex, "cream_cheese_1", plans.ASIDE_BELOW) == "milk_1"
        assert plans.grasp_blocker(ex, "cream_cheese_1", -0.2) is None  # no overlap that deep
        d = plans.aside_spot(ex, "milk_1", ["cream_cheese_1", "butter_1"])
        assert d is not None and 0.05 < np.linalg.norm(d) <= 0.31
        blo, bhi = sc.geom_boxes(sc._geoms("milk_1"))
        for box in ("cream_cheese_1", "butter_1"):
            g = grasp_for(ex, box)
            assert hand_gap(blo + d, bhi + d, g.pos, g.yaw) >= plans.ASIDE_GRASP_MARGIN
        g = grasp_for(ex, "cream_cheese_1")
        assert hand_gap(blo, bhi, g.pos, g.yaw) < -0.02  # where it stands now, the hand lands on it
    finally:
        env.close()


def test_spatial4_pinch_sits_on_the_bowl_wall_not_outside_the_rim():
    """spatial 4, init state 7: the bowl leans on the plate's rim; the usual rim pinch (5 mm
    outside the rim) closed past the wall three times. Its plan pinches the wall itself."""
    from v2w_envs.experts.libero import plans
    from v2w_envs.experts.libero.manip import best_rim_grasp, cup_center
    from v2w_envs.experts.libero.scene import Scene
    from v2w_envs.experts.libero.skills import Expert, yaw_of

    assert plans.TASK_PLANS[("spatial", 4)] is plans.spatial_bowl_next_to_plate
    env = _libero_env("spatial", 4)
    try:
        env.reset(options={"trial": 7})
        ex = Expert(Scene(env))
        sc, bowl = ex.scene, "akita_black_bowl_1"
        lo, hi = sc.aabb(bowl)
        r = min((hi - lo)[:2]) / 2
        c = cup_center(sc, bowl)
        rim, _ = best_rim_grasp(sc, bowl, yaw_of(sc.eef_mat()))
        wall = plans.wall_pinch(ex, bowl)
        assert np.linalg.norm(rim.pos[:2] - c[:2]) == pytest.approx(r + 0.005, abs=1e-6)
        assert np.linalg.norm(wall.pos[:2] - c[:2]) == pytest.approx(r - plans.BOWL_WALL_INSET, abs=1e-6)
        assert wall.yaw == pytest.approx(rim.yaw) and wall.pos[2] == pytest.approx(rim.pos[2])
    finally:
        env.close()


def test_long4_second_target_is_found_below_the_hand_over_the_basket():
    """long 4, init state 25: after the soup can the hand hovers over the basket; the cream
    cheese's target surface must be the basket's floor, not the hand (found below it)."""
    from v2w_envs.experts.libero import plans

    assert plans.TASK_PLANS[("long", 4)] is plans.long_soup_and_cheese_in_basket
    env = _libero_env("long", 4)
    try:
        expert, obs = _bound_expert(env, 25)
        for _ in range(200):
            obs, *_ = env.step(expert.act(obs)[0])
            if "alphabet_soup_1" in expert.expert.placed:
                break
        ex = expert.expert
        assert ex.placed == {"alphabet_soup_1"}
        region = "basket_1_contain_region"
        _, hi = ex.scene.aabb("basket_1")
        hand = ex.scene.eef_pos()
        assert abs(hand[:2] - ex.scene.region_box(region)[0][:2]).max() < 0.03  # hovering over the basket
        _, z_hand = plans.target_of(ex, "cream_cheese_1", "in", region)
        _, z_floor = plans.target_of(ex, "cream_cheese_1", "in", region, skip_robot=True)
        assert z_hand > hi[2]  # the ray stops on the hand
        assert z_floor < hi[2] - 0.05  # below the hand: inside the basket
    finally:
        env.close()


def test_spatial2_drawer_pinch_sits_on_the_bowl_wall():
    """spatial 2, init state 12: the bowl is wedged under the cabinet top's edge; a pinch 5 mm
    outside its rim tilted it and slid off. The pads now close on the wall (5 mm inside the rim),
    across the drawer, the hand above the drawer's walls."""
    from v2w_envs.experts.libero import fixtures, plans
    from v2w_envs.experts.libero.manip import cup_center
    from v2w_envs.experts.libero.scene import Scene
    from v2w_envs.experts.libero.skills import Expert

    env = _libero_env("spatial", 2)
    try:
        env.reset(options={"trial": 12})
        ex = Expert(Scene(env))
        sc, bowl, region = ex.scene, "akita_black_bowl_1", "wooden_cabinet_1_top_region"
        g = plans.drawer_bowl_grasp(ex, bowl, region)
        lo, hi = sc.aabb(bowl)
        c = cup_center(sc, bowl)
        d = g.pos[:2] - c[:2]
        assert np.linalg.norm(d) == pytest.approx(min((hi - lo)[:2]) / 2 - plans.DRAWER_BOWL_WALL_INSET, abs=1e-6)
        pull = fixtures._drawer(ex, region)[4]
        assert abs(d @ pull[:2]) < 1e-6  # across the drawer
        wall_top = fixtures.drawer_open_box(ex, region)[1][2]
        assert g.pos[2] == pytest.approx(max(hi[2] - 0.028, wall_top - 0.022)) and g.width == 0.04
    finally:
        env.close()


def test_goal1_bowl_is_pinched_on_its_wall_when_set_clear_of_the_drawer():
    """goal 1, init state 14: no slide clears the drawer's open footprint, so the bowl is picked
    and set down first; the fingers close on its wall (wall_pinch), not 5 mm outside its rim
    (that pinch pushed the bowl and closed on nothing in 10 of 50 layouts)."""
    from v2w_envs.experts.libero import plans
    from v2w_envs.experts.libero.manip import cup_center
    from v2w_envs.experts.libero.skills import CLOSE

    env = _libero_env("goal", 1)
    try:
        expert, obs = _bound_expert(env, 14)
        bowl = "akita_black_bowl_1"
        for _ in range(80):
            obs, *_ = env.step(expert.act(obs)[0])
            if expert.expert.grip == CLOSE:
                break
        sc = expert.expert.scene
        assert expert.expert.grip == CLOSE
        lo, hi = sc.aabb(bowl)
        r = min((hi - lo)[:2]) / 2
        d = np.linalg.norm(sc.eef_pos()[:2] - cup_center(sc, bowl)[:2])
        assert abs(d - (r - plans.BOWL_WALL_INSET)) < 0.005  # the rim pinch would be at r + 0.005
        # The second pick (after the drawer is opened) goes 5 mm deeper, following the leaning wall inward.
        g0 = plans.wall_pinch(expert.expert, bowl)
        g1 = plans.wall_pinch(expert.expert, bowl, plans.DRAWER_REPICK_DEEPER)
        assert plans.DRAWER_REPICK_DEEPER == pytest.approx(0.005)
        assert g0.pos[2] - g1.pos[2] == pytest.approx(0.005)
        c = cup_center(sc, bowl)[:2]
        inward = np.linalg.norm(g0.pos[:2] - c) - np.linalg.norm(g1.pos[:2] - c)
        assert inward == pytest.approx(0.005 * plans.BOWL_WALL_LEAN)
    finally:
        env.close()
