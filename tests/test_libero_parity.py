"""Our LIBERO frames against LIBERO's own ``OffScreenRenderEnv``, pixel for pixel.

LIBERO runs in a separate process (``v2w_envs.libero.reference``): a second EGL
context in robosuite's process corrupts its frames. Both sides run the same task,
init state, fixture placement (ours, handed to LIBERO) and actions; frames are
compared at reset and after several steps, for every suite and both cameras. Half
of our observations are read only after a later ``reset()`` that moved the
fixtures, so a late read is held to LIBERO's pixels of that step too.
"""

import gymnasium as gym
import numpy as np
import pytest

import v2w_envs  # noqa: F401
from v2w_envs.libero import reference

CASES = [("spatial", 4), ("object", 2), ("goal", 9), ("long", 0)]  # long 0: the living-room table
TRIAL = 7
STEPS = 8
RECORD = [0, 1, 4, 8]
LATE = {1, 8}  # read only after the next reset
SIZE = 64
OTHER_SIZE = ("goal", 9, 120)  # one check at another resolution
MAE_MAX = 0.5  # of 255
WITHIN_8_MIN = 0.99  # fraction of pixels within 8 levels on every channel


def _actions(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-0.6, 0.6, size=(STEPS, 7))
    acts[:, 6] = np.where(np.arange(STEPS) < STEPS // 2, -1.0, 1.0)
    return acts


def _our_episode(suite, task_id, size, actions, render_quality="libero"):
    env = gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id, image_size=size,
                   render_quality=render_quality, disable_env_checker=True)
    u = env.unwrapped
    frames = {cam: {} for cam in ("agentview", "wrist")}
    obs, _ = env.reset(options={"trial": TRIAL})
    placement = u.model.body_pos.copy(), u.model.body_quat.copy()
    kept = {0: obs}
    for i, action in enumerate(actions):
        obs, *_ = env.step(action)
        kept[i + 1] = obs
    for step in RECORD:
        if step not in LATE:
            for cam in frames:
                frames[cam][step] = kept[step][cam]
    env.reset(options={"trial": TRIAL + 1})  # LIBERO re-draws the fixtures here
    moved = float(np.abs(u.model.body_pos - placement[0]).max())
    for step in LATE:
        for cam in frames:
            frames[cam][step] = kept[step][cam]
    env.close()
    return frames, placement, moved


@pytest.fixture(scope="module")
def episodes():
    ours = []
    with reference.in_background() as theirs:  # LIBERO replays each episode while we build the next
        for k, (suite, task_id, size) in enumerate([(s, t, SIZE) for s, t in CASES] + [OTHER_SIZE]):
            actions = _actions(k)
            frames, (body_pos, body_quat), moved = _our_episode(suite, task_id, size, actions)
            ours.append((suite, task_id, size, frames, moved, actions))
            theirs.submit(reference.Episode(suite, task_id, TRIAL, actions, size, body_pos, body_quat,
                                            record=RECORD))
        return ours, theirs.results()


def _errors(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    diff = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return float(diff.mean()), float((diff.max(-1) <= 8).mean())


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_frames_equal_libero_every_suite_camera_and_step(episodes):
    ours, theirs = episodes
    report = []
    for (suite, task_id, size, frames, _, _), ref in zip(ours, theirs):
        for cam in ("agentview", "wrist"):
            for step in RECORD:
                mine, libero = frames[cam][step], ref[cam][step]
                assert mine.shape == libero.shape == (size, size, 3)
                mae, within = _errors(mine, libero)
                report.append((suite, size, cam, step, mae, within))
    bad = [r for r in report if r[4] > MAE_MAX or r[5] < WITHIN_8_MIN]
    assert not bad, f"frames differ from LIBERO's (suite, size, camera, step, MAE, within 8): {bad}"
    assert {r[0] for r in report} == {"spatial", "object", "goal", "long"}


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_late_reads_followed_a_fixture_move(episodes):
    """The late reads above are only a test if the next reset really moved fixtures."""
    ours, _ = episodes
    for suite, task_id, size, _, moved, _ in ours:
        if suite in ("goal", "long"):  # scenes with fixtures (stove, cabinet, table furniture)
            assert moved > 1e-4, (suite, task_id, moved)


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_frames_change_over_the_episode(episodes):
    """A parity test of a frozen scene would prove little: the arm moves between steps."""
    ours, theirs = episodes
    for (suite, *_), ref in zip(ours, theirs):
        assert _errors(ref["wrist"][0], ref["wrist"][8])[0] > 2.0, suite


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_fast_render_quality_is_an_opt_in_that_changes_pixels(episodes):
    """``render_quality="fast"`` (no reflections, no multisampling) is not LIBERO's frame;
    its error stays near the documented figure."""
    ours, theirs = episodes
    suite, task_id, size, _, _, actions = ours[2]
    fast, _, _ = _our_episode(suite, task_id, size, actions, render_quality="fast")
    mae, _ = _errors(fast["agentview"][0], theirs[2]["agentview"][0])
    assert 1.0 < mae < 10.0, mae


def test_bad_render_quality_is_rejected():
    with pytest.raises(ValueError, match="Valid render qualities: libero, fast"):
        gym.make("Vid2WAM/LiberoLowData-v0", suite="goal", render_quality="hq")
