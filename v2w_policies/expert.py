"""``expert``: the scripted experts, as a policy.

The experts read privileged simulator state (object and fixture poses), so they
need the env itself: the harness calls :meth:`ExpertPolicy.bind` with
``env.unwrapped`` before every ``reset``. The benchmark-specific expert is
chosen from ``task.benchmark`` at reset and built once per benchmark.
"""

from __future__ import annotations

import numpy as np

from v2w_envs.benchmark import benchmark_names, get_benchmark
from v2w_envs.registry import load_target

# benchmark -> "module:Class" (the descriptors' experts); each class has bind(env), reset(task), act(obs, instruction).
# ``task.benchmark`` is the registry name (a LIBERO-Plus env reports "libero-plus" and uses LIBERO's expert).
EXPERTS = {name: get_benchmark(name).expert for name in benchmark_names() if get_benchmark(name).expert}


class ExpertPolicy:
    def __init__(self, **expert_kwargs):
        self.expert_kwargs = expert_kwargs  # passed to the expert class
        self._experts: dict = {}
        self._env = None
        self._active = None

    def __copy__(self) -> "ExpertPolicy":
        """A slot of ``--envs-per-worker``: experts of its own (each follows the env it is bound to)."""
        return ExpertPolicy(**self.expert_kwargs)

    def bind(self, env) -> None:
        self._env = env

    def reset(self, task) -> None:
        if task is None:
            raise ValueError("ExpertPolicy.reset needs the env's task (env.unwrapped.task)")
        benchmark = getattr(task, "benchmark", None)
        if benchmark not in EXPERTS:
            raise ValueError(f"no scripted expert for benchmark {benchmark!r}; experts exist for: {', '.join(EXPERTS)}")
        if self._env is None:
            raise RuntimeError("the expert reads the simulator: call bind(env) before reset (the harness does)")
        if benchmark not in self._experts:
            self._experts[benchmark] = load_target(EXPERTS[benchmark])(**self.expert_kwargs)
        self._active = self._experts[benchmark]
        self._active.bind(self._env)
        self._active.reset(task)

    def act(self, obs: dict, instruction: str) -> np.ndarray:
        if self._active is None:
            raise RuntimeError("call reset(task) before act()")
        return self._active.act(obs, instruction)
