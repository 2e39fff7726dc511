"""Gymnasium environments for the Vid2WAM evaluation protocol.

Importing this package registers (lazily: no simulator is imported here)::

    Vid2WAM/LiberoLowData-v0     LIBERO task, low-data regime (10 demos per task)
    Vid2WAM/LiberoNovel-v0       LIBERO task, novel-task regime for one split
    Vid2WAM/LiberoPlus-v0        LIBERO task under one LIBERO-Plus perturbation variant
    Vid2WAM/MetaWorldLowData-v0  Meta-World task, low-data regime
    Vid2WAM/MetaWorldNovel-v0    Meta-World task, novel-task regime

Example::

    import gymnasium as gym, v2w_envs
    env = gym.make("Vid2WAM/LiberoNovel-v0", suite="object", split="8/9", task_id=8)
    obs, info = env.reset(options={"trial": 0})
"""

import os

# Headless rendering unless the user chose a backend (EGL works on CPU-only machines).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

# The envs truncate at their own, suite-dependent step limit, so no TimeLimit here.
# Each benchmark's descriptor (v2w_envs/<benchmark>/descriptor.py) owns its ids.
from v2w_envs.benchmark import benchmark_names, get_benchmark, register_envs  # noqa: E402

for _name in benchmark_names():
    register_envs(get_benchmark(_name))

ENV_IDS = tuple(env_id for name in benchmark_names() for env_id in get_benchmark(name).envs)
__all__ = ["ENV_IDS"]
