"""Build the env for one (benchmark, suite, task) without knowing the gym ids.

Data collection, simulator teachers and the harness all need "the env of this
task"; this is the one place that knows which registered id and kwargs that is.
"""

from __future__ import annotations

import gymnasium as gym

import v2w_envs  # noqa: F401  (registers the ids)
from v2w_envs.protocol import choose

BENCHMARKS = ("libero", "metaworld")


def make_task_env(benchmark: str, suite: str, task_id: int, image_size: int = 128, **kwargs) -> gym.Env:
    """The low-data-regime env of a task (the regime only changes bookkeeping, not the scene)."""
    choose("benchmark", benchmark, BENCHMARKS)
    if benchmark == "libero":
        return gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id, image_size=image_size,
                        disable_env_checker=True, **kwargs)
    return gym.make("Vid2WAM/MetaWorldLowData-v0", task_id=task_id, image_size=image_size,
                    disable_env_checker=True, **kwargs)
