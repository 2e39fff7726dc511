"""A fast stand-in for the LIBERO env and a few policies, shared by the harness tests.

Imported by the tests and, as a ``--plugin``, by spawned eval workers and CLI
subprocesses (which is why it lives in a module, not in a test function).
No tests here.

The fake task is "push right": the episode succeeds once the policy has sent
``5 + task_id`` actions with ``action[0] > 0.5``; it truncates at the step limit.
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import v2w_policies
from v2w_envs import protocol

FAKE_ENV_ID = "V2WTest/FakeLibero-v0"


class FakeLiberoEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, suite="goal", task_id=0, regime="low-data", split=None, image_size=16,
                 step_protocol="openvla", max_steps=None, step_delay=0.0, render_mode="rgb_array"):
        self.suite = protocol.canonical_suite(suite)
        self.regime = protocol.make_regime(regime, split)
        self.task = protocol.TaskSpec("libero", self.suite, int(task_id), int(task_id),
                                      protocol.LIBERO_TASKS[self.suite][task_id],
                                      self.regime.is_novel(task_id), 7)
        self.instruction = self.task.instruction
        self.max_steps = int(max_steps or protocol.STEP_LIMITS[step_protocol][self.suite])
        self.needed = 5 + int(task_id)
        self.step_delay = float(step_delay)
        img = spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
        self.observation_space = spaces.Dict({"agentview": img, "wrist": img,
                                              "state": spaces.Box(-np.inf, np.inf, (8,), np.float32)})
        self.action_space = spaces.Box(-1.0, 1.0, (7,), np.float32)
        self.size = image_size
        self.created_pid = os.getpid()

    def _obs(self):
        v = np.uint8(min(255, 20 * self.pushes))
        img = np.full((self.size, self.size, 3), v, np.uint8)
        state = np.zeros(8, np.float32)
        state[0] = self.pushes
        state[1] = self.trial
        return {"agentview": img, "wrist": img.copy(), "state": state}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.trial = int((options or {}).get("trial", 0))
        self.pushes = 0
        self.steps = 0
        return self._obs(), {"is_success": False}

    def step(self, action):
        action = np.asarray(action)
        if action.shape != (7,):
            raise ValueError(f"action has shape {action.shape}; expected (7,)")
        if self.step_delay:
            time.sleep(self.step_delay)
        self.steps += 1
        self.pushes += int(action[0] > 0.5)
        success = self.pushes >= self.needed
        truncated = self.steps >= self.max_steps and not success
        return self._obs(), float(success), success, truncated, {"is_success": success}


if FAKE_ENV_ID not in gym.registry:
    gym.register(FAKE_ENV_ID, entry_point=FakeLiberoEnv, disable_env_checker=True)


class PushPolicy:
    """Solves the fake task: chunks of ``chunk_size`` "push right" actions."""

    def __init__(self, chunk_size=4, fail_task=None, fail_trial=None):
        self.chunk_size, self.fail_task, self.fail_trial = chunk_size, fail_task, fail_trial
        self.env = None
        self.task = None

    def bind(self, env):
        self.env = env

    def reset(self, task):
        if self.env is None:
            raise RuntimeError("bind(env) was not called before reset")
        self.task = task

    def act(self, obs, instruction):
        if instruction != self.task.instruction:
            raise RuntimeError("instruction does not match the task")
        if self.task.task_id == self.fail_task and int(obs["state"][1]) == self.fail_trial:
            raise RuntimeError(f"boom on task {self.task.task_id} trial {self.fail_trial}")
        chunk = np.zeros((self.chunk_size, 7), np.float32)
        chunk[:, 0] = 1.0
        return chunk


class BadShapePolicy:
    def reset(self, task):
        pass

    def act(self, obs, instruction):
        return np.zeros((3, 5), np.float32)


class SlowPushPolicy(PushPolicy):
    def act(self, obs, instruction):
        time.sleep(0.05)
        return super().act(obs, instruction)


class CoinPushPolicy:
    """Pushes right with probability 0.6 per action, from a generator seeded per episode, with ``act_batch``:
    an episode's outcome depends on its own seed, so a slot that used another episode's state shows."""

    batch_sizes: list = []  # every act_batch call's size (visible to in-process runs)

    def __init__(self, chunk_size=3, step_delay=0.0):
        self.chunk_size, self.step_delay = chunk_size, step_delay
        self.rng = np.random.default_rng(0)

    def seed(self, seed):
        self.rng = np.random.default_rng(seed)

    def reset(self, task):
        pass

    def _chunk(self, rng):
        chunk = np.zeros((self.chunk_size, 7), np.float32)
        chunk[:, 0] = np.where(rng.random(self.chunk_size) < 0.6, 1.0, -1.0)
        return chunk

    def act(self, obs, instruction):
        return self._chunk(self.rng)

    def act_batch(self, observations, instructions, slots=None):
        CoinPushPolicy.batch_sizes.append(len(observations))
        if self.step_delay:
            time.sleep(self.step_delay)
        return [self._chunk(s.rng) for s in (slots or [self] * len(observations))]


class ServerStyleCoinPolicy(CoinPushPolicy):
    """``act_batch(observations, instructions)`` without slots (a policy server's form): its state is one."""

    def act_batch(self, observations, instructions):
        CoinPushPolicy.batch_sizes.append(len(observations))
        return [self._chunk(self.rng) for _ in observations]


for _name, _factory in (("fake-push", PushPolicy), ("fake-bad-shape", BadShapePolicy), ("fake-slow", SlowPushPolicy),
                        ("fake-coin", CoinPushPolicy), ("fake-coin-server-style", ServerStyleCoinPolicy)):
    v2w_policies.register(_name, _factory, overwrite=True)


def fake_suite_yaml(tmp_path, name="fake", trials=3, tasks="{goal: [0, 1], spatial: [2]}", extra=""):
    path = tmp_path / f"{name}.yaml"
    path.write_text(
        f"name: {name}\nbenchmark: libero\nregime: low-data\nenv_id: {FAKE_ENV_ID}\n"
        f"task_suites: [goal, spatial]\ntasks: {tasks}\ntrials: {trials}\nimage_size: 16\nmax_steps: 30\n{extra}")
    return path
