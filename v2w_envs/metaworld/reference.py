"""Meta-World's own renderer (``render_mode="rgb_array"``), as the reference our env is held to.

The parity test runs it in a process of its own, so its GL context never shares a
process with our renderer. An episode is Meta-World's own loop for one of our
trials: ``set_task`` (the trial's ``MT1(task, seed=7)`` record), ``reset()`` twice
(as our env does), then the actions; ``render()`` after each, from ``corner2``
moved to LeRobot's place (rotated upright, as ours) and from ``gripperPOV``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from v2w_envs import isolated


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


TIMEOUT_S = 900  # a whole reference process: its episodes and its simulator's start
WHAT = "Meta-World reference"  # how a failing child is named in the error


def run_in_subprocess(episodes: list[Episode], timeout: float = TIMEOUT_S) -> list[dict]:
    """Run the episodes in a fresh Python process (see :mod:`v2w_envs.isolated`)."""
    return isolated.run_in_subprocess(run_episode, episodes, timeout=timeout, what=WHAT)


def in_background(timeout: float = TIMEOUT_S) -> isolated.InBackground:
    """Episodes handed over one at a time (``submit``), each run in its own fresh process beside the caller.
    Use it as a context manager, so a caller that fails cancels the episodes still queued."""
    return isolated.InBackground(run_episode, timeout=timeout, what=WHAT)
