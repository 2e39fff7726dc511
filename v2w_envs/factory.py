"""Build the env for one (benchmark, suite, task) without knowing the gym ids.

Data collection, simulator teachers and the harness all need "the env of this
task"; the benchmark's descriptor knows which registered id and kwargs that is.
"""

from __future__ import annotations

import gymnasium as gym

from v2w_envs.benchmark import benchmark_names, get_benchmark
from v2w_envs.protocol import choose



def make_task_env(benchmark: str, suite: str, task_id: int, image_size: int = 128, **kwargs) -> gym.Env:
    """The low-data-regime env of a task (the regime only changes bookkeeping, not the scene)."""
    choose("benchmark", benchmark, benchmark_names(records_demos=True))
    return get_benchmark(benchmark).make_task_env(suite, task_id, image_size, **kwargs)
