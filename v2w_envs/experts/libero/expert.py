"""``LiberoExpert``: the scripted expert policy for the four LIBERO suites."""

from __future__ import annotations

import numpy as np

from v2w_envs.experts.libero.plans import plan_for
from v2w_envs.experts.libero.scene import Scene
from v2w_envs.experts.libero.skills import Expert


class LiberoExpert:
    """Closed-loop scripted expert reading privileged simulator state.

    Protocol: ``bind(env)`` then ``reset(task)`` then ``act(obs, instruction)``,
    which returns one action as a ``(1, 7)`` chunk. The plan is a generator of
    skills; each call advances it by one step after the env has moved on, so
    every decision sees the current poses.
    """

    action_dim = 7

    def __init__(self):
        self._env = None
        self._plan = None
        self.expert: Expert | None = None
        self.task = None

    def bind(self, env) -> None:
        self._env = env

    def reset(self, task) -> None:
        if self._env is None:
            raise RuntimeError("LiberoExpert needs bind(env) before reset(task): it reads privileged state")
        self.task = task
        self._plan = None  # built on the first act(), after the env's own reset

    def act(self, obs, instruction: str | None = None) -> np.ndarray:
        if self._plan is None:
            self.expert = Expert(Scene(self._env))
            self._plan = plan_for(self.expert, self.task)
        action = next(self._plan)
        self.expert.steps += 1
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)[None]
