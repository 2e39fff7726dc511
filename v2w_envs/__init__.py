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

import gymnasium as gym

# Headless rendering unless the user chose a backend (EGL works on CPU-only machines).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

# The envs truncate at their own, suite-dependent step limit, so no TimeLimit here.
_ENVS = {
    "Vid2WAM/LiberoLowData-v0": ("v2w_envs.libero.env:LiberoEnv", {"regime": "low-data"}),
    "Vid2WAM/LiberoNovel-v0": ("v2w_envs.libero.env:LiberoEnv", {"regime": "novel"}),
    "Vid2WAM/LiberoPlus-v0": ("v2w_envs.liberoplus.env:LiberoPlusEnv", {}),
    "Vid2WAM/MetaWorldLowData-v0": ("v2w_envs.metaworld.env:MetaWorldEnv", {"regime": "low-data"}),
    "Vid2WAM/MetaWorldNovel-v0": ("v2w_envs.metaworld.env:MetaWorldEnv", {"regime": "novel"}),
}

# Gymnasium's PassiveEnvChecker is off: in gymnasium 1.4 a first reset() that raises
# (e.g. trial 50) leaves the checker without its reset data, and every later step()
# then fails inside the checker with a TypeError, even after a valid reset. The envs
# check their own arguments, options and actions (v2w_envs/validation.py), and the
# tests run gymnasium's full check_env on every id instead.
for _env_id, (_entry_point, _kwargs) in _ENVS.items():
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_entry_point, kwargs=_kwargs, disable_env_checker=True)

ENV_IDS = tuple(_ENVS)
__all__ = ["ENV_IDS"]
