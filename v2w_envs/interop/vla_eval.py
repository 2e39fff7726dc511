"""Our envs as a vla-eval benchmark: ``vla-eval run --no-docker --config CONFIG.yaml`` with any vla-eval
model server (``v2w serve --protocol vla-eval`` among them).

A config (``server.url`` is the model server; ``params`` go to :class:`Vid2WAMBenchmark`)::

    server: {url: "ws://localhost:8000"}
    output_dir: results-vla-eval
    benchmarks:
      - benchmark: "v2w_envs.interop.vla_eval:Vid2WAMBenchmark"
        episodes_per_task: 2            # trials 0, 1 of each task
        params: {env_id: "Vid2WAM/MetaWorldNovel-v0", tasks: novel, split: ml45, image_size: 224}

Tasks are the regime's: ``tasks: novel`` (the split's withheld tasks), ``seen``, ``all`` or
a list of task names (LIBERO: also ``suites``). Episode ``k`` of a task is our trial ``k``
(the benchmark's k-th official initial state) with reset seed ``seed``, as in ``v2w eval``,
so the two harnesses play the same episodes. Observations reach the model server in
vla-eval's layout (``images.agentview``, ``images.wrist``, ``states``, ``task_description``),
upright; an action may be one ``(action_dim,)`` row or a ``(K, action_dim)`` chunk, which is
played open-loop. ``get_result`` reports ``success``, ``is_novel`` and our ``steps``.

Importing this module needs ``vla-eval`` (``pip install vla-eval``); the rest of the
package does not.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from vla_eval.benchmarks.base import StepBenchmark, StepResult

from v2w_envs.interop.observations import to_vla_eval

TASK_CHOICES = ("novel", "seen", "all")


def _descriptor(env_id: str):
    from v2w_envs.benchmark import benchmark_names, get_benchmark

    for name in benchmark_names():
        d = get_benchmark(name)
        if env_id in d.envs:
            return d
    ids = sorted(i for n in benchmark_names() for i in get_benchmark(n).envs)
    raise ValueError(f"unknown env_id {env_id!r}; valid: {', '.join(ids)}")


class Vid2WAMBenchmark(StepBenchmark):
    """One Vid2WAM env id as a vla-eval benchmark.

    Args:
        env_id (`str`): a ``Vid2WAM/...`` id (``Vid2WAM/MetaWorldNovel-v0``, ``Vid2WAM/LiberoNovel-v0``, ...).
        tasks (`str` or `list`, defaults to `"novel"`): ``novel`` | ``seen`` | ``all`` or task names.
        suites (`list`, optional): LIBERO task suites (default: every suite of the benchmark).
        split (`str`, optional): the novel split (default: the benchmark's).
        image_size, max_steps, step_protocol, render_quality: passed to the env.
        seed (`int`, defaults to `7`): the reset seed of every episode (the suites' seed).
    """

    render_backends = frozenset({"gpu", "cpu"})

    @classmethod
    def configure_render(cls, mode: str) -> dict[str, str]:
        # EGL runs on a GPU and, through Mesa, on a CPU-only machine; a user's MUJOCO_GL wins.
        gl = os.environ.setdefault("MUJOCO_GL", "egl")
        os.environ.setdefault("PYOPENGL_PLATFORM", gl)
        return {"MUJOCO_GL": gl}

    def __init__(self, env_id: str = "Vid2WAM/MetaWorldNovel-v0", tasks: Any = "novel", suites: list | None = None,
                 split: str | None = None, image_size: int = 224, max_steps: int | None = None,
                 step_protocol: str | None = None, render_quality: str | None = None, seed: int = 7) -> None:
        super().__init__()
        import v2w_envs  # noqa: F401  (registers the ids)

        self.descriptor = _descriptor(env_id)
        if isinstance(tasks, str) and tasks not in TASK_CHOICES:
            tasks = [tasks]
        if isinstance(tasks, str):
            tasks = {"seen": "seen", "novel": "novel", "all": "all"}[tasks]
        self.env_id, self.tasks, self.seed = env_id, tasks, int(seed)
        self.regime = self.descriptor.envs[env_id][1].get("regime", "")
        self.split = split or self.descriptor.default_split
        self.suites = list(suites or self.descriptor.suites)
        self.env_kwargs = {"image_size": int(image_size)}
        for key, value in (("max_steps", max_steps), ("step_protocol", step_protocol),
                           ("render_quality", render_quality)):
            if value is not None:
                self.env_kwargs[key] = value
        if self.regime == "novel":
            self.env_kwargs["split"] = self.split
        self._env = None
        self._env_key = None
        self._success = False
        self._steps = 0
        self._is_novel = False
        self._instruction = ""

    def get_tasks(self) -> list[dict]:
        units = self.descriptor.task_units(self.suites, self.tasks, self.split)
        tasks = [{"name": str(u.task_name), "suite": u.suite, "task_id": int(u.task_id), "is_novel": bool(u.novel),
                  "env_kwargs": dict(u.env_kwargs)} for u in units]
        if tasks:  # the action size, sent to the model server with every episode start
            self._make_env(tasks[0])
            dim = int(self._env.action_space.shape[0])
            for t in tasks:
                t["action_dim"] = dim
        return tasks

    def _make_env(self, task: dict):
        import gymnasium as gym

        key = tuple(sorted(task["env_kwargs"].items()))
        if self._env is None or self._env_key != key:
            self.cleanup()
            self._env = gym.make(self.env_id, **task["env_kwargs"], **self.env_kwargs)
            self._env_key = key
        return self._env

    def cleanup(self) -> None:
        if self._env is not None:
            self._env.close()
        self._env = None

    def reset(self, task: dict) -> Any:
        self._make_env(task)
        obs, info = self._env.reset(seed=self.seed, options={"trial": int(task.get("episode_idx", 0))})
        base = self._env.unwrapped
        self._instruction = str(getattr(base, "instruction", task["name"]))
        self._is_novel = bool(getattr(getattr(base, "task", None), "is_novel", task.get("is_novel", False)))
        self._success, self._steps = bool(info.get("is_success", False)), 0
        return obs

    def step(self, action: dict) -> StepResult:
        raw = action.get("actions", action.get("action")) if isinstance(action, dict) else action
        chunk = np.asarray(raw, dtype=np.float32)
        chunk = chunk[None] if chunk.ndim == 1 else chunk
        obs, reward, done, info = None, 0.0, False, {}
        for row in chunk:  # a chunk is played open-loop, as `v2w eval` plays one
            obs, reward, terminated, truncated, info = self._env.step(row)
            self._steps += 1
            self._success = self._success or bool(info.get("is_success", False))
            done = self._success or terminated or truncated
            if done:
                break
        return StepResult(obs=obs, reward=float(reward), done=bool(done), info=dict(info))

    def make_obs(self, raw_obs: Any, task: dict) -> dict:
        return to_vla_eval(raw_obs, self._instruction)

    def get_step_result(self, step_result: StepResult) -> dict:
        return {"success": bool(self._success), "is_novel": self._is_novel, "env_steps": self._steps}

    def get_metric_keys(self) -> dict[str, str]:
        return {"success": "mean"}

    def get_metadata(self) -> dict[str, Any]:
        # The env truncates at the protocol's own step limit; this is only vla-eval's outer cap.
        return {"max_steps": int(self.env_kwargs.get("max_steps") or 100_000),
                "max_episodes_per_task": int(self.descriptor.num_trials), "regime": self.regime,
                "split": self.split, "env_id": self.env_id}
