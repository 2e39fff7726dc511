"""Meta-World's own renderer (``render_mode="rgb_array"``), as the reference our env is held to.

The parity test runs it in a process of its own, so its GL context never shares a
process with our renderer. An episode is Meta-World's own loop for one of our
trials: ``set_task`` (the trial's ``MT1(task, seed=7)`` record), ``reset()`` twice
(as our env does), then the actions; ``render()`` after each, from ``corner2``
moved to LeRobot's place (rotated upright, as ours) and from ``gripperPOV``.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from dataclasses import dataclass

import numpy as np


@dataclass
class Episode:
    task: str  # Meta-World name, e.g. "reach-v3"
    trial: int
    actions: np.ndarray  # (T, 4)
    image_size: int = 64


def run_episode(ep: Episode) -> dict:
    """Run ``ep`` with Meta-World's own renderer here; upright frames per step (0 = reset)."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    from v2w_envs.metaworld.env import AGENTVIEW_CAMERA, AGENTVIEW_CAMERA_POS, VIEWS, _trial_tasks

    raw = ALL_V3_ENVIRONMENTS[ep.task](render_mode="rgb_array", camera_name=AGENTVIEW_CAMERA,
                                       width=ep.image_size, height=ep.image_size)
    raw.max_path_length = len(ep.actions) + 1
    model = raw.model
    model.cam_pos[model.camera(AGENTVIEW_CAMERA).id] = AGENTVIEW_CAMERA_POS
    raw.set_task(_trial_tasks(ep.task)[ep.trial])
    raw.reset()
    raw.reset()
    out = {view: {} for view in VIEWS}

    def keep(step):
        for view, (camera, rotate) in VIEWS.items():
            raw.mujoco_renderer.camera_id = model.camera(camera).id
            img = raw.render()
            out[view][step] = np.ascontiguousarray(img[::-1, ::-1] if rotate else img)

    keep(0)
    for i, action in enumerate(np.asarray(ep.actions, dtype=np.float32)):
        raw.step(action)
        keep(i + 1)
    raw.close()
    return out


def run_in_subprocess(episodes: list[Episode], timeout: float = 900) -> list[dict]:
    """Run the episodes in a fresh Python process."""
    with tempfile.TemporaryDirectory(prefix="v2w-mw-ref-") as tmp:
        request, result = os.path.join(tmp, "request.pkl"), os.path.join(tmp, "result.pkl")
        with open(request, "wb") as f:
            pickle.dump(episodes, f)
        env = dict(os.environ)
        env.setdefault("MUJOCO_GL", "egl")
        env.setdefault("PYOPENGL_PLATFORM", env["MUJOCO_GL"])
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        code = f"from v2w_envs.metaworld.reference import serve; serve({request!r}, {result!r})"
        proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                              timeout=timeout)
        if proc.returncode != 0:
            raise RuntimeError(f"Meta-World reference process failed (rc {proc.returncode}):\n{proc.stderr[-4000:]}")
        with open(result, "rb") as f:
            return pickle.load(f)


def serve(request: str, result: str) -> None:
    """Run the pickled episodes in ``request`` and pickle their results to ``result``."""
    with open(request, "rb") as f:
        episodes = pickle.load(f)
    with open(result, "wb") as f:
        pickle.dump([run_episode(ep) for ep in episodes], f)
