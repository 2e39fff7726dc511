"""The Meta-World expert: Meta-World's own scripted policies (``metaworld.policies``).

    expert = MetaWorldExpert()
    expert.bind(env)                      # the harness does this before each reset
    obs, info = env.reset(options={"trial": 0})
    expert.reset(env.unwrapped.task)
    action = expert.act(obs, env.unwrapped.instruction)[0]

The scripted policies read Meta-World's full 39-d observation (object and goal
positions), which the learned policies never see: ``act`` ignores ``obs`` and reads
``env.unwrapped.raw_obs`` from the bound env instead.
"""

from __future__ import annotations

import warnings

import numpy as np

from v2w_envs import protocol
from v2w_envs.metaworld import tasks as T
from v2w_envs.metaworld.descriptor import METAWORLD


def _task_name(task) -> str:
    if isinstance(task, dict):
        task = task.get("native_task_id")
    name = getattr(task, "native_task_id", task)
    if not isinstance(name, str):
        raise ValueError(f"expected a Meta-World task (TaskSpec or name such as 'door-open-v3'), got {task!r}.")
    name = T.resolve_task(name)
    protocol.choose("Meta-World task", name, T.MT50_TASKS)
    return name


class MetaWorldExpert:
    """Policy-protocol wrapper around ``metaworld.policies.ENV_POLICY_MAP[task]``."""

    action_dim = T.ACTION_DIM

    def __init__(self) -> None:
        self._env = None
        self._policy = None
        self._task = None

    def bind(self, env) -> None:
        env = getattr(env, "unwrapped", env)
        task = getattr(env, "task", None)
        if getattr(task, "benchmark", None) != METAWORLD.name or not hasattr(env, "raw_obs"):
            raise ValueError(f"MetaWorldExpert needs a Vid2WAM Meta-World env, got {type(env).__name__}.")
        self._env = env

    def reset(self, task) -> None:
        name = _task_name(task)
        if self._env is not None and self._env.task.native_task_id != name:
            raise ValueError(f"reset with task {name!r}, but the bound env runs "
                             f"{self._env.task.native_task_id!r}.")
        from metaworld.policies import ENV_POLICY_MAP

        self._policy = ENV_POLICY_MAP[name]()
        self._task = name

    def act(self, obs, instruction: str | None = None) -> np.ndarray:
        if self._env is None:
            raise RuntimeError("MetaWorldExpert.act needs the simulator: call bind(env) first.")
        if self._policy is None:
            raise RuntimeError("call reset(task) before act().")
        raw = self._env.raw_obs
        if raw is None:
            raise RuntimeError("the bound env has not been reset yet.")
        with warnings.catch_warnings():
            # metaworld.policies.move warns whenever a gain saturates; the env clips anyway.
            warnings.simplefilter("ignore", UserWarning)
            action = self._policy.get_action(raw)
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0).reshape(1, T.ACTION_DIM)
