"""LIBERO-Plus: every factor changes what it claims, reproducibly, and keeps the task solvable.

Real simulator, 64 px images. The scene under test is goal task 3 ("put the bowl on the
plate"), trial 0, unless stated. Pixel margins are mean absolute differences in grey levels
(0-255) of the agentview image against the unperturbed scene at the same trial; each image
factor is tested at its weakest strength level (0.2) where the catalog allows, so every
stronger variant changes the image more.
"""

from __future__ import annotations

from collections import Counter

import gymnasium as gym
import numpy as np
import pytest

import v2w_envs  # noqa: F401  (registers the ids)
from v2w_envs import protocol
from v2w_envs.libero.env import LiberoEnv
from v2w_envs.liberoplus import catalog, language, layout, noise

SIZE = 64
SUITE, TASK, TRIAL = "goal", 3, 0
# Stated margins (mean |difference| in grey levels).
CAMERA_MARGIN = 10.0
LIGHT_MARGIN = 10.0
BACKGROUND_MARGIN = 5.0
NOISE_MARGIN = 4.0
HOLD = np.array([0, 0, 0, 0, 0, 0, -1.0])


def weakest(factor: str, suite: str = SUITE) -> int:
    return next(r["variant"] for r in catalog.variants(suite, factor) if r["strength"] == min(catalog.STRENGTH_LEVELS))


def make(factor, variant, suite=SUITE, task_id=TASK):
    return gym.make("Vid2WAM/LiberoPlus-v0", suite=suite, task_id=task_id, catalog="procedural", factor=factor,
                    variant=variant, image_size=SIZE)


def mad(a, b) -> float:
    return float(np.abs(np.asarray(a, float) - np.asarray(b, float)).mean())


@pytest.fixture(scope="module")
def baseline():
    env = LiberoEnv(suite=SUITE, task_id=TASK, image_size=SIZE)
    obs, _ = env.reset(options={"trial": TRIAL})
    out = {"agentview": obs["agentview"].copy(), "wrist": obs["wrist"].copy(),
           "qpos": env.raw_obs["robot0_joint_pos"].copy(),
           "objects": {n: env.raw_obs[f"{n}_pos"].copy() for n in env.raw_env.env.objects_dict}}
    env.close()
    return out


# ---------------------------------------------------------------------------- catalog
def test_catalog_500_per_suite_uniform():
    counts = catalog.factor_counts()
    assert sum(counts.values()) == 500 and max(counts.values()) - min(counts.values()) <= 1
    for suite in protocol.LIBERO_TASKS:
        recs = catalog.variants(suite)
        assert len(recs) == 500
        by_factor = Counter(r["factor"] for r in recs)
        assert set(by_factor) == set(catalog.FACTORS)
        assert max(by_factor.values()) - min(by_factor.values()) <= 1
        assert set(Counter(r["task_id"] for r in recs).values()) == {50}  # uniform over the 10 tasks
        for f in catalog.FACTORS:
            levels = Counter(r["strength"] for r in recs if r["factor"] == f)
            assert set(levels) == set(catalog.STRENGTH_LEVELS) and max(levels.values()) - min(levels.values()) <= 1
        assert len({r["seed"] for r in recs}) == 500


def test_stored_catalog_is_the_generated_one():
    stored = catalog.variants()
    assert stored == [r for s in protocol.LIBERO_TASKS for r in catalog.generate(s)]
    assert catalog.lookup("goal", "light", 17)["seed"] == catalog.variant_seed("goal", "light", 17)


def test_unknown_factor_or_variant_raises_listing_valid_values():
    with pytest.raises(ValueError, match="Valid factors: camera, robot, language, light, background, noise, layout"):
        make("lighting", 0)
    with pytest.raises(ValueError, match=r"Valid variants: 0-70"):
        make("light", 71)
    with pytest.raises(ValueError, match=r"Valid variants: 0-71"):
        make("camera", -1)
    with pytest.raises(ValueError, match="factor is required"):
        gym.make("Vid2WAM/LiberoPlus-v0", suite=SUITE, task_id=TASK, catalog="procedural", variant=0)
    with pytest.raises(ValueError, match="Valid suites"):
        make("light", 0, suite="kitchen")


# ---------------------------------------------------------------------------- language
def test_rewrite_table_covers_all_40_tasks():
    table = language.table()
    for suite, tasks in protocol.LIBERO_TASKS.items():
        for instruction in tasks:
            for kind in language.KINDS:
                rewrites = table[suite][instruction][kind]
                assert rewrites and all(isinstance(r, str) and r.strip() and r != instruction for r in rewrites)


def test_language_factor_rewrites_instruction():
    env = make("language", 17)
    u = env.unwrapped
    assert u.instruction and u.instruction != protocol.LIBERO_TASKS[SUITE][TASK]
    assert u.task.instruction == u.instruction  # what a policy's reset(task) sees
    assert u.instruction in language.table()[SUITE][u.original_instruction][language.kind_for(u.strength)]
    _, info = env.reset(options={"trial": TRIAL})
    assert info["factor"] == "language" and info["variant"] == 17
    env.close()
    assert make("language", 17).unwrapped.instruction == u.instruction


# ---------------------------------------------------------------------------- image factors
def test_light_variant_17_relights_identically(baseline):
    # The done-when: goal task 3, light variant 17, identical on every run.
    a = make("light", 17)
    obs_a, info = a.reset(options={"trial": TRIAL})
    assert info["factor"] == "light" and info["variant"] == 17 and info["strength"] == 0.4
    assert a.unwrapped.task.extra["factor"] == "light" and a.unwrapped.task.extra["strength"] == 0.4
    assert mad(obs_a["agentview"], baseline["agentview"]) > LIGHT_MARGIN
    assert mad(obs_a["wrist"], baseline["wrist"]) > LIGHT_MARGIN
    img_a = obs_a["agentview"].copy()
    a.close()
    b = make("light", 17)
    obs_b, _ = b.reset(options={"trial": TRIAL})
    assert np.array_equal(obs_b["agentview"], img_a)
    b.close()


def test_light_weakest_level(baseline):
    env = make("light", weakest("light"))
    obs, _ = env.reset(options={"trial": TRIAL})
    assert mad(obs["agentview"], baseline["agentview"]) > LIGHT_MARGIN
    env.close()


def test_camera_moves_agentview_only(baseline):
    env = make("camera", weakest("camera"))
    obs, _ = env.reset(options={"trial": TRIAL})
    assert mad(obs["agentview"], baseline["agentview"]) > CAMERA_MARGIN
    assert np.array_equal(obs["wrist"], baseline["wrist"])  # the wrist camera is rigidly mounted
    again, _ = env.reset(options={"trial": TRIAL})
    assert np.array_equal(again["agentview"], obs["agentview"])
    env.close()


def test_background_changes_surfaces(baseline):
    env = make("background", weakest("background"))
    obs, _ = env.reset(options={"trial": TRIAL})
    assert mad(obs["agentview"], baseline["agentview"]) > BACKGROUND_MARGIN
    assert mad(obs["wrist"], baseline["wrist"]) > BACKGROUND_MARGIN  # the table under the gripper
    env.close()


def test_background_in_the_living_room_arena():
    # Another arena: its table is drawn in a plain colour (no material), its room is a backdrop mesh.
    base = LiberoEnv(suite="long", task_id=6, image_size=SIZE)
    ref, _ = base.reset(options={"trial": TRIAL})
    ref = ref["agentview"].copy()
    base.close()
    env = make("background", weakest("background", "long"), suite="long", task_id=6)
    obs, _ = env.reset(options={"trial": TRIAL})
    assert mad(obs["agentview"], ref) > BACKGROUND_MARGIN
    env.close()


def test_noise_is_deterministic_per_step(baseline):
    env = make("noise", weakest("noise"))
    obs, _ = env.reset(options={"trial": TRIAL})
    first = obs["agentview"].copy()
    assert mad(first, baseline["agentview"]) > NOISE_MARGIN
    obs1, *_ = env.step(HOLD)
    step1 = obs1["agentview"].copy()
    again, _ = env.reset(options={"trial": TRIAL})
    assert np.array_equal(again["agentview"], first)  # same variant, same step: same image
    obs1b, *_ = env.step(HOLD)
    assert np.array_equal(obs1b["agentview"], step1)
    env.close()


def test_every_noise_variant_degrades_beyond_margin(baseline):
    # The sensor model is pure image processing: check all variants of a suite on the baseline frame.
    img = baseline["agentview"]
    for r in catalog.variants(SUITE, "noise"):
        p = noise.parameters(r["seed"], r["strength"])
        out = noise.apply(img, p, r["seed"], "agentview", 0)
        assert out.dtype == np.uint8 and out.shape == img.shape
        assert mad(out, img) > NOISE_MARGIN, (r, p)
        assert np.array_equal(out, noise.apply(img, p, r["seed"], "agentview", 0))


# ---------------------------------------------------------------------------- state factors
def step_until_success(env, steps=30) -> bool:
    for _ in range(steps):
        _, _, terminated, _, info = env.step(HOLD)
        if info["is_success"]:
            assert terminated
            return True
    return False


def test_robot_perturbs_joints_and_stays_solvable(baseline):
    env = make("robot", weakest("robot"))
    u = env.unwrapped
    _, info = env.reset(options={"trial": TRIAL})
    q = u.raw_obs["robot0_joint_pos"].copy()
    assert np.abs(q - baseline["qpos"]).max() > 0.05
    assert not info["is_success"]
    _, _ = env.reset(options={"trial": TRIAL})
    assert np.array_equal(u.raw_obs["robot0_joint_pos"], q)
    # Reachable: the arm answers the controller from its new start.
    e0 = u.raw_obs["robot0_eef_pos"].copy()
    for _ in range(8):
        env.step(np.array([0.0, 0.0, 0.5, 0, 0, 0, -1.0]))
    assert u.raw_obs["robot0_eef_pos"][2] - e0[2] > 0.02
    layout.set_goal_state(u.raw_env.env)
    assert step_until_success(env)
    env.close()


def test_layout_displaces_target_adds_distractors_and_stays_solvable(baseline):
    env = make("layout", 17)
    u = env.unwrapped
    _, info = env.reset(options={"trial": TRIAL})
    names = [n for n, _ in u._distractors]
    assert 1 <= len(names) <= 3 and all(n in u.raw_env.env.objects_dict for n in names)
    for n in names:  # on the table, in the scene's own frame of objects
        assert u.raw_obs[f"{n}_pos"][2] > 0.8
    target = u.perturbation["target"]
    assert target == "akita_black_bowl_1" and u.perturbation["displaced"]
    moved = np.linalg.norm(u.raw_obs[f"{target}_pos"][:2] - baseline["objects"][target][:2])
    assert moved > 0.01
    assert not info["is_success"]
    poses = {n: u.raw_obs[f"{n}_pos"].copy() for n in names + [target]}
    env.reset(options={"trial": TRIAL})
    assert all(np.array_equal(u.raw_obs[f"{n}_pos"], p) for n, p in poses.items())
    layout.set_goal_state(u.raw_env.env)
    assert step_until_success(env)
    # A fresh simulator (close, then reset rebuilds it from the BDDL) gives the same scene.
    env.close()
    env.reset(options={"trial": TRIAL})
    assert [n for n, _ in u._distractors] == names
    assert all(np.array_equal(u.raw_obs[f"{n}_pos"], p) for n, p in poses.items())
    env.close()


@pytest.mark.parametrize("factor,suite,task_id", [
    ("layout", "object", 1),  # floor arena, In(basket)
    ("layout", "long", 2),  # microwave: In + Close
    ("robot", "spatial", 0),
    ("robot", "long", 0),  # TurnOn + On(stove)
])
def test_sampled_variants_remain_solvable(factor, suite, task_id):
    rec = next(r for r in catalog.variants(suite, factor) if r["task_id"] == task_id)
    env = make(factor, rec["variant"], suite=suite, task_id=task_id)
    _, info = env.reset(options={"trial": rec["trial"]})
    assert not info["is_success"]
    if factor == "layout":
        assert env.unwrapped.perturbation["distractors"]
    layout.set_goal_state(env.unwrapped.raw_env.env)
    assert step_until_success(env), env.unwrapped.perturbation
    env.close()


def test_low_data_regime_accepts_the_suites_split():
    env = gym.make("Vid2WAM/LiberoPlus-v0", suite="spatial", task_id=8, catalog="procedural", factor="noise",
                   variant=0,
                   regime="low-data", split="8/9", image_size=SIZE)
    assert env.unwrapped.regime.name == "low-data" and not env.unwrapped.task.is_novel
    novel = gym.make("Vid2WAM/LiberoPlus-v0", suite="spatial", task_id=8, catalog="procedural", factor="noise",
                   variant=0, image_size=SIZE)
    assert novel.unwrapped.task.is_novel and novel.unwrapped.regime.split == "8/9"
