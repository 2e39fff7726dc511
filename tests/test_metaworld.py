"""The Meta-World envs and expert on the real simulator (small images for speed)."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

import v2w_envs  # noqa: F401  (registers the envs; sets MUJOCO_GL before mujoco loads)
from v2w_envs.experts.metaworld import MetaWorldExpert
from v2w_envs.metaworld import tasks as T
from v2w_envs.metaworld.env import MetaWorldEnv
from v2w_envs.lazy_obs import PENDING

import mujoco  # noqa: E402  (after v2w_envs picked the headless GL backend)

SIZE = 64
LOW, NOVEL = "Vid2WAM/MetaWorldLowData-v0", "Vid2WAM/MetaWorldNovel-v0"


def make(task, env_id=LOW, **kw):
    # No passive checker: it reads (renders) the first observations, which the
    # render-counting tests must control themselves.
    kw.setdefault("image_size", SIZE)
    return gym.make(env_id, task=task, disable_env_checker=True, **kw)


@pytest.fixture(scope="module")
def reach():
    env = make("reach-v3")
    yield env
    env.close()


def run_expert(env, trial):
    expert = MetaWorldExpert()
    expert.bind(env)
    obs, info = env.reset(options={"trial": trial})
    expert.reset(env.unwrapped.task)
    flags = [info["is_success"]]
    terminated = truncated = False
    while not (terminated or truncated):
        action = expert.act(obs, env.unwrapped.instruction)
        assert action.shape == (1, 4) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
        obs, _, terminated, truncated, info = env.step(action[0])
        flags.append(info["is_success"])
    return flags, terminated, truncated


# ------------------------------------------------------------------ pure data
def test_task_table_matches_metaworld():
    from metaworld.env_dict import ML10_V3, ML45_V3, MT50_V3
    from metaworld.policies import ENV_POLICY_MAP

    assert T.MT50_TASKS == tuple(MT50_V3) and T.N_TASKS == 50
    assert set(ENV_POLICY_MAP) == set(T.MT50_TASKS)  # every task has a scripted expert
    instructions = [T.INSTRUCTIONS[t] for t in T.MT50_TASKS]
    assert len(set(instructions)) == 50 and all(i and i == i.strip().lower() for i in instructions)
    assert set(T.NOVEL_SPLIT_TASKS["ml45"]) == set(ML45_V3["test"])
    assert set(T.NOVEL_SPLIT_TASKS["ml10"]) == set(ML10_V3["test"])
    assert len(T.NOVEL_SPLITS) >= 3 and all(len(ids) == 5 for ids in T.NOVEL_SPLITS.values())
    assert {d: len(v) for d, v in T.DIFFICULTY.items()} == {"easy": 28, "medium": 11, "hard": 6, "very_hard": 5}
    # "siblings": each withheld task keeps a same-object sibling among the seen tasks
    seen = set(T.MT50_TASKS) - set(T.NOVEL_SPLIT_TASKS["siblings"])
    for task in T.NOVEL_SPLIT_TASKS["siblings"]:
        assert any(task.split("-")[0] == s.split("-")[0] for s in seen), task


def test_protocol_modules_import_no_simulator():
    import subprocess
    import sys

    code = ("import sys, v2w_envs.metaworld.tasks, v2w_envs.metaworld.env, v2w_envs.experts.metaworld; "
            "bad = [m for m in ('metaworld', 'mujoco') if m in sys.modules]; assert not bad, bad")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]


def test_split_membership_and_regimes():
    for split, ids in T.NOVEL_SPLITS.items():
        for name in T.NOVEL_SPLIT_TASKS[split]:
            env = make(name, NOVEL, split=split)
            u = env.unwrapped
            assert u.regime.name == "novel" and u.regime.split == split
            assert u.regime.novel_task_ids == ids and T.TASK_IDS[name] in ids
            assert u.task.is_novel and u.task.native_task_id == name and u.task.task_id == T.TASK_IDS[name]
            assert set(u.regime.seen_task_ids) == set(range(50)) - set(ids)
    env = make("door-lock-v3", NOVEL)  # default split is ml45, where door-lock is withheld
    assert env.unwrapped.regime.split == "ml45" and env.unwrapped.task.is_novel
    env = make("door-open-v3", NOVEL, split="ml45")
    assert not env.unwrapped.task.is_novel
    low = make("door-lock-v3").unwrapped
    assert low.regime.name == "low-data" and low.regime.novel_task_ids == ()
    assert low.regime.seen_task_ids == tuple(range(50)) and low.regime.demo_budget(14) == 10
    assert not low.task.is_novel
    t = low.task
    assert (t.benchmark, t.suite, t.task_id, t.action_dim) == ("metaworld", "mt50", 14, 4)
    assert low.instruction == t.instruction == T.INSTRUCTIONS["door-lock-v3"]
    # task names without the version suffix, and by index
    assert make("door-lock").unwrapped.task.task_id == 14
    assert gym.make(LOW, task_id=14, disable_env_checker=True).unwrapped.task.native_task_id == "door-lock-v3"
    assert low._raw is None  # no simulator before the first reset (forkable)
    pickle.loads(pickle.dumps(make("door-lock-v3").unwrapped))


# ----------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("kwargs, valid", [
    (dict(task="door-opn-v3"), "door-open-v3"),
    (dict(task_id=50), "49"),
    (dict(task_id="3"), "integer"),
    (dict(task="door-open-v3", task_id=3), "task_id 15"),
    (dict(task="reach-v3", split="ml45"), "novel regime"),
    (dict(task="reach-v3", image_size=0), "image_size"),
    (dict(task="reach-v3", step_protocol="openvla"), "metaworld"),
])
def test_bad_constructor_arguments(kwargs, valid):
    with pytest.raises(ValueError, match=valid):
        gym.make(LOW, disable_env_checker=True, **kwargs)


def test_bad_split_and_render_mode():
    with pytest.raises(ValueError, match="ml45"):
        gym.make(NOVEL, task="reach-v3", split="ml46", disable_env_checker=True)
    with pytest.raises(ValueError, match="rgb_array"):
        MetaWorldEnv(task="reach-v3", render_mode="depth_array")


def test_bad_reset_and_actions(reach):
    with pytest.raises(RuntimeError, match="reset"):
        make("reach-v3").unwrapped.step(np.zeros(4))
    for trial in (50, -1, 1.5, True):
        with pytest.raises(ValueError, match="trial"):
            reach.reset(options={"trial": trial})
    with pytest.raises(ValueError, match="trial"):
        reach.reset(options={"trail": 0})
    reach.reset(options={"trial": 0})
    for action, why in [(np.zeros(3), "shape"), (np.zeros((1, 4)), "shape"), ([0, 0, np.nan, 0], "NaN"),
                        ([0, 1.5, 0, 0], r"\[-1, 1\]"), (["a", 0, 0, 0], "numeric")]:
        with pytest.raises(ValueError, match=why):
            reach.step(action)
    reach.step([0, 0, 0, 1.0])  # plain lists at the bound are fine


# -------------------------------------------------------------- determinism
def test_trials_are_fixed_variations():
    a, b = make("pick-place-v3").unwrapped, make("pick-place-v3").unwrapped
    obs_a, _ = a.reset(options={"trial": 5})
    b.reset(options={"trial": 20})
    obs_b20 = b.raw_obs.copy()
    obs_b, _ = b.reset(options={"trial": 5})  # after another trial: same first observation
    np.testing.assert_array_equal(a.raw_obs, b.raw_obs)
    np.testing.assert_array_equal(obs_a["state"], obs_b["state"])
    np.testing.assert_array_equal(obs_a["agentview"], obs_b["agentview"])
    assert not np.allclose(a.raw_obs[4:7], obs_b20[4:7])  # other trial, other object position
    hands, pucks = set(), set()
    for k in range(10):
        obs, _ = a.reset(options={"trial": k})
        hands.add(tuple(np.round(obs["state"], 4)))
        pucks.add(tuple(np.round(a.raw_obs[4:7], 4)))
    assert len(hands) == 1 and len(pucks) == 10  # same start pose, a new puck position per trial
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 4))
    for env in (a, b):
        env.reset(options={"trial": 5})
        for act in actions:
            env.step(act)
    np.testing.assert_array_equal(a.raw_obs, b.raw_obs)
    # without a trial, the seed picks one reproducibly
    a.reset(seed=3)
    t1 = a.trial
    a.reset(seed=3)
    assert a.trial == t1


# ------------------------------------------------------------------- expert
@pytest.mark.parametrize("task", ["reach-v3", "button-press-topdown-v3", "drawer-close-v3"])
def test_expert_success_flips_and_terminates(task):
    env = make(task)
    flags, terminated, truncated = run_expert(env, trial=0)
    assert terminated and not truncated and flags[-1] is True
    assert not any(flags[:-1]) and 5 < len(flags) < 500
    assert env.unwrapped.render_count == 0  # nothing read an image
    # doing nothing does not succeed: the flag is the task's, not a constant
    env.reset(options={"trial": 0})
    for _ in range(30):
        _, _, terminated, _, info = env.step(np.zeros(4))
        assert info["is_success"] is False and not terminated


def test_expert_protocol_errors(reach):
    expert = MetaWorldExpert()
    with pytest.raises(RuntimeError, match="bind"):
        expert.act({}, "")
    expert.bind(reach)
    with pytest.raises(ValueError, match="reach-v3"):
        expert.reset("door-open-v3")  # not the bound env's task
    with pytest.raises(ValueError, match="door-open-v3"):
        expert.reset("door-opn-v3")
    with pytest.raises(ValueError, match="Meta-World env"):
        MetaWorldExpert().bind(object())


def test_truncation_at_step_limit():
    env = make("reach-v3", max_steps=5)
    assert env.unwrapped.max_steps == env.unwrapped.max_episode_steps == 5  # one name set as LIBERO's
    env.reset(options={"trial": 0})
    for i in range(5):
        _, _, terminated, truncated, info = env.step(np.zeros(4))
        assert not terminated and truncated == (i == 4)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))


# --------------------------------------------------------------- rendering
def _centroid(seg, geom_ids):
    mask = (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[..., 0], list(geom_ids))
    assert mask.sum() >= 3, "object not visible"
    rows, cols = np.nonzero(mask)
    return rows.mean(), cols.mean()


def _subtree_geoms(model, body):
    root = model.body(body).id
    bodies = {root}
    for b in range(model.nbody):  # parents precede children in MuJoCo's body order
        if model.body_parentid[b] in bodies:
            bodies.add(b)
    return {g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies}


def _move(env, delta, steps=15):  # the mocap weld lags, so move for a while
    for _ in range(steps):
        env.step(np.append(delta, -1.0))


def test_images_are_upright_and_not_mirrored():
    env = make("reach-v3", image_size=96)
    u = env.unwrapped
    env.reset(options={"trial": 0})
    model, data = u.raw_env.model, u.raw_env.data
    hand, puck = _subtree_geoms(model, "hand"), {model.geom("objGeom").id}

    # agentview (fixed camera): the hand rising must move up the image, and the hand
    # moving to the viewer's right (view direction x world up) must move right.
    cam = model.camera("corner2").id
    forward = -data.cam_xmat[cam].reshape(3, 3)[:, 2]  # MuJoCo cameras look along -z
    right = np.cross(forward, [0, 0, 1])[:2]
    right /= np.linalg.norm(right)
    r0, c0 = _centroid(u.segmentation("agentview"), hand)
    z0 = u.raw_obs[2]
    _move(env, [0, 0, 1])
    assert u.raw_obs[2] > z0 + 0.03
    r1, c1 = _centroid(u.segmentation("agentview"), hand)
    assert r1 < r0 - 2, "hand went up in the world but not in the image: agentview is upside down"
    _move(env, [*right, 0])
    r2, c2 = _centroid(u.segmentation("agentview"), hand)
    assert c2 > c1 + 2, "hand went right but moved left in the image: agentview is mirrored"

    # wrist (camera on the hand, looking down): far side of the table (+y) at the top
    # and +x on the right, so a fixed object drifts down / left as the hand moves +y / +x.
    env.reset(options={"trial": 0})
    r0, c0 = _centroid(u.segmentation("wrist"), puck)
    _move(env, [0, 1, 0], steps=4)
    r1, c1 = _centroid(u.segmentation("wrist"), puck)
    assert r1 > r0 + 2, "wrist view: moving toward the far side should move the scene down"
    _move(env, [1, 0, 0], steps=4)
    r2, c2 = _centroid(u.segmentation("wrist"), puck)
    assert c2 < c1 - 2, "wrist view is mirrored"
    env.close()


def test_two_envs_render_in_isolation():
    actions = np.random.default_rng(1).uniform(-1, 1, (3, 4))

    def run(envs):
        """Reset every env, then step them in turn, reading both images at once."""
        seen = {id(env): [] for env in envs}
        for env in envs:
            obs, _ = env.reset(options={"trial": 2})
            seen[id(env)] += [obs["agentview"], obs["wrist"]]
        for act in actions:
            for env in envs:
                obs, *_ = env.step(act)
                seen[id(env)] += [obs["agentview"], obs["wrist"]]
        for env in envs:
            env.close()
        return [seen[id(env)] for env in envs]

    (alone_a,) = run([make("door-open-v3")])
    (alone_b,) = run([make("drawer-open-v3")])
    both_a, both_b = run([make("door-open-v3"), make("drawer-open-v3")])
    assert len(both_a) == 2 * (len(actions) + 1)
    for alone, both in ((alone_a, both_a), (alone_b, both_b)):
        for img_alone, img_both in zip(alone, both):
            np.testing.assert_array_equal(img_alone, img_both)
    assert not np.array_equal(alone_a[0], alone_b[0])  # different scenes


def test_lazy_rendering_and_late_reads(reach):
    u = reach.unwrapped
    start = u.render_count
    obs0, _ = reach.reset(options={"trial": 1})
    for _ in range(10):
        obs, *_ = reach.step(np.array([0.5, 0, 0.2, 1.0]))
    assert u.render_count == start, "stepping without reading images must not render"
    assert dict.__getitem__(obs, "agentview") is PENDING and not obs.is_rendered("agentview")
    assert obs["state"].dtype == np.float32 and np.array_equal(obs["state"], u.raw_obs[:4].astype(np.float32))
    img = obs["agentview"]
    assert img.shape == (SIZE, SIZE, 3) and img.dtype == np.uint8 and u.render_count == start + 1
    assert obs["agentview"] is img and u.render_count == start + 1  # cached
    wrist = obs["wrist"]
    assert u.render_count == start + 2 and not np.array_equal(img, wrist)

    # The lazy image equals a direct render of the live simulator at that step...
    renderer = u._ensure_renderer()
    renderer.update_scene(u.raw_env.data, camera="corner2")
    np.testing.assert_array_equal(img, renderer.render()[::-1, ::-1])
    # ...and reading late (after more steps, or after the next reset into another
    # trial, which moves the fixtures) gives the image of its own time step.
    late = obs0  # reset observation of trial 1, never read so far
    reach.reset(options={"trial": 7})
    fresh = make("reach-v3")
    np.testing.assert_array_equal(late["agentview"], fresh.reset(options={"trial": 1})[0]["agentview"])
    fresh.close()

    # Whole-dict access materialises: pickle gives a plain dict, dict(obs) real arrays.
    obs, _ = reach.reset(options={"trial": 1})
    plain = pickle.loads(pickle.dumps(obs))
    assert type(plain) is dict and set(plain) == {"agentview", "wrist", "state"}
    np.testing.assert_array_equal(plain["agentview"], late["agentview"])
    assert all(isinstance(v, np.ndarray) for v in dict(obs).values())
    assert all(isinstance(v, np.ndarray) for v in {**obs}.values())
    assert reach.observation_space.contains(obs)
    np.testing.assert_array_equal(reach.render(), obs["agentview"])


def test_gymnasium_env_checker_and_sync_vector_env():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(LOW, task="reach-v3", image_size=32)
    check_env(env.unwrapped)
    env.close()
    venv = gym.make_vec(LOW, num_envs=2, vectorization_mode="sync", task="reach-v3", image_size=32)
    obs, info = venv.reset(seed=0, options={"trial": 3})
    assert obs["agentview"].shape == (2, 32, 32, 3) and obs["state"].shape == (2, 4)
    np.testing.assert_array_equal(obs["agentview"][0], obs["agentview"][1])  # same trial
    obs, reward, terminated, truncated, info = venv.step(np.zeros((2, 4), np.float32))
    assert info["is_success"].shape == (2,) and not info["is_success"].any()
    venv.close()



_FORK_SCRIPT = """
import multiprocessing as mp, numpy as np, gymnasium as gym, v2w_envs
env = gym.make("Vid2WAM/MetaWorldLowData-v0", task="reach-v3", image_size=32, disable_env_checker=True)
assert env.unwrapped._raw is None  # constructed, no simulator yet
env.reset(options={"trial": 0})  # physics only: still no GL context in this process

def first_image(_):
    return env.reset(options={"trial": 3})[0]["agentview"]

with mp.get_context("fork").Pool(2) as pool:
    images = pool.map(first_image, range(2))
venv = gym.make_vec("Vid2WAM/MetaWorldLowData-v0", num_envs=2, vectorization_mode="async",
                    vector_kwargs={"context": "fork"}, task="reach-v3", image_size=32)
obs, _ = venv.reset(options={"trial": 3})
venv.close()
parent = first_image(0)  # the parent renders only after its last fork
assert parent.std() > 10
assert all(np.array_equal(img, parent) for img in [*images, *obs["agentview"]])
print("forked ok")
"""


def test_constructed_envs_fork():
    # Envs built (even reset) in a parent fork cleanly and render in the children.
    # EGL is not fork-safe once a process has rendered (children then hang), so this
    # runs in a fresh interpreter that renders only after forking.
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _FORK_SCRIPT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "forked ok" in out.stdout, out.stderr[-3000:]


# ------------------------------------------------------ parity with Meta-World's renderer
def test_frames_equal_metaworld_own_renderer_in_a_separate_process():
    """Same task, trial and actions rendered by Meta-World's ``render_mode="rgb_array"``
    (in its own process) and by us: equal at reset and after steps, both cameras, also
    when our observations are read only after the next reset; ``fast`` (the default) differs."""
    from v2w_envs.metaworld import reference

    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, size=(5, 4)).astype(np.float32)
    tasks, ours, fast = ["door-open-v3", "pick-place-v3"], [], None
    with reference.in_background() as background:  # Meta-World renders its episodes while we render ours
        for task in tasks:
            background.submit(reference.Episode(task, 2, acts, SIZE))
        for task in tasks:
            env = make(task, render_quality="metaworld")
            obs, _ = env.reset(options={"trial": 2})
            kept = {0: obs}
            for i, a in enumerate(acts):
                obs, *_ = env.step(a)
                kept[i + 1] = obs
            env.reset(options={"trial": 9})  # moves the objects: late reads must not follow
            ours.append({view: {k: o[view] for k, o in kept.items()} for view in ("agentview", "wrist")})
            env.close()
        env = make("door-open-v3")  # the default: fast
        assert env.unwrapped.render_quality == "fast"
        fast = env.reset(options={"trial": 2})[0]["agentview"]
        env.close()
        refs = background.results()
    for task, mine, theirs in zip(tasks, ours, refs):
        for view in ("agentview", "wrist"):
            for step in range(len(acts) + 1):
                diff = np.abs(mine[view][step].astype(int) - theirs[view][step])
                assert diff.mean() <= 0.5 and (diff.max(-1) <= 8).mean() >= 0.99, (task, view, step, diff.mean())
        assert np.abs(theirs["wrist"][0].astype(int) - theirs["wrist"][5]).mean() > 1.0  # the arm moved
    assert np.abs(fast.astype(int) - refs[0]["agentview"][0]).mean() > 1.0


def test_bad_render_quality_names_the_choices():
    with pytest.raises(ValueError, match="Valid render qualities: metaworld, fast"):
        make("reach-v3", render_quality="libero")
