"""Our LIBERO step's physics against LIBERO's own env, bit for bit.

``v2w_envs.libero.stepping`` skips MuJoCo passes that recompute an unchanged
state; this holds it to LIBERO's own env (robosuite's own step, in a separate
process): ``ControlEnv``, the class ``OffScreenRenderEnv`` extends, without its
cameras (a render costs 0.3 s a step here and changes no physics): same task,
init state, fixture placement and 100 actions (gripper opening and closing,
contacts with the scene), then ``qpos`` and ``qvel`` must be equal to the last bit.
"""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import v2w_envs  # noqa: F401
from v2w_envs.libero import reference

STEPS = 100
CASES = [("goal", 9, 3), ("spatial", 4, 11)]  # (suite, task id, trial): a cabinet scene, a bowls-and-plate one


def _actions(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-0.7, 0.7, size=(STEPS, 7))
    acts[:, 6] = np.where(np.arange(STEPS) % 30 < 15, -1.0, 1.0)
    return acts


def _step_with_one_solve_less(env, action) -> None:
    """Our stepper, but the controller's forward reuses the substep's first pass whole (its solve too)."""
    u = env.unwrapped
    domain = u.raw_env.env
    for substep in range(25):
        mujoco.mj_forward(u.model, u.data)
        domain.sim.forward = lambda: None
        try:
            domain._pre_action(action, substep == 0)
        finally:
            del domain.sim.forward
        mujoco.mj_step2(u.model, u.data)
        domain._update_observables()


@pytest.fixture(scope="module")
def runs():
    ours, episodes = [], []
    for k, (suite, task_id, trial) in enumerate(CASES):
        env = gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id, image_size=16,
                       max_steps=10 * STEPS, disable_env_checker=True)
        u = env.unwrapped
        actions = _actions(k)
        env.reset(options={"trial": trial})
        assert u.fast_step, "the bit-identical stepper should apply to LIBERO's own domains"
        start = u.raw_obs["robot0_eef_pos"].copy()
        for a in actions:
            env.step(a)
        run = {"qpos": u.data.qpos.copy(), "qvel": u.data.qvel.copy(),
               "moved": float(np.abs(u.raw_obs["robot0_eef_pos"] - start).max())}
        episodes.append(reference.Episode(suite, task_id, trial, actions, None, u.model.body_pos.copy(),
                                          u.model.body_quat.copy(), record=[]))
        if k == 0:  # the same episode with one constraint solve a substep too few
            env.reset(options={"trial": trial})
            for a in actions:
                _step_with_one_solve_less(env, a)
            run["qpos_one_solve_less"] = u.data.qpos.copy()
        ours.append(run)
        env.close()
    return ours, reference.run_in_subprocess(episodes)


@pytest.mark.parametrize("case", range(len(CASES)), ids=[f"{s}-{t}" for s, t, _ in CASES])
def test_qpos_qvel_bit_equal_after_100_steps(runs, case):
    ours, theirs = runs[0][case], runs[1][case]
    assert ours["qpos"].tobytes() == theirs["qpos"].tobytes(), np.abs(ours["qpos"] - theirs["qpos"]).max()
    assert ours["qvel"].tobytes() == theirs["qvel"].tobytes(), np.abs(ours["qvel"] - theirs["qvel"]).max()
    assert ours["moved"] > 0.05  # the arm really moved


def test_the_comparison_sees_one_solve_less(runs):
    """Bit equality is a real bar: one constraint solve fewer per substep moves ``qpos``."""
    ours, theirs = runs[0][0], runs[1][0]
    assert ours["qpos_one_solve_less"].tobytes() != theirs["qpos"].tobytes()


def test_the_fast_step_is_a_public_switch():
    """``fast_step`` (what benchmarks/env_step.py times against robosuite's stock step): set after the first
    reset; off, ``step`` goes through robosuite's ``env.step`` and gives the same state."""
    env = gym.make("Vid2WAM/LiberoLowData-v0", suite="goal", task_id=9, image_size=16, max_steps=50,
                   disable_env_checker=True)
    u = env.unwrapped
    with pytest.raises(RuntimeError, match="first reset"):
        u.fast_step = False
    qpos = {}
    for fast in (True, False):
        env.reset(options={"trial": 3})
        u.fast_step = fast
        assert u.fast_step is fast
        for a in _actions(0)[:5]:
            env.step(a)
        qpos[fast] = u.data.qpos.copy()
    assert np.array_equal(qpos[True], qpos[False])
    env.close()
