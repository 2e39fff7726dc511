"""LIBERO-PRO's own evaluation loop, as the reference ``Vid2WAM/LiberoPro-v0`` is held to.

LIBERO-PRO evaluates with LIBERO's ``OffScreenRenderEnv`` on its perturbed BDDL file and
its init states: ``reset()``, ``set_init_state(states[trial])``, 10 no-op steps with the
gripper open, then the actions. The caller passes the fixture placement its env drew
(LIBERO re-draws it at every reset; no init state records it). Runs in a process of its
own (:mod:`v2w_envs.isolated`): a second EGL context beside robosuite's corrupts frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from v2w_envs import isolated, protocol
from v2w_envs.libero.reference import RAW_CAMERAS, upright


@dataclass
class Episode:
    suite: str
    task_id: int
    factor: str
    variant: int
    trial: int
    actions: np.ndarray  # (T, 7)
    image_size: int
    body_pos: np.ndarray
    body_quat: np.ndarray
    record: tuple[int, ...]


def run_episode(ep: Episode) -> dict:
    from libero.libero.envs import OffScreenRenderEnv

    from v2w_envs.liberopro.env import init_states, resolve

    task = resolve(ep.suite, ep.task_id, ep.factor, ep.variant)
    env = OffScreenRenderEnv(bddl_file_name=task.bddl_file, camera_heights=ep.image_size, camera_widths=ep.image_size)
    try:
        env.reset()
        model = env.sim.model._model
        model.body_pos[:] = ep.body_pos
        model.body_quat[:] = ep.body_quat
        raw = env.set_init_state(init_states(ep.suite, ep.task_id, ep.factor, ep.variant)[ep.trial])
        for _ in range(protocol.SETTLE_STEPS):
            raw, *_ = env.step(np.asarray(protocol.SETTLE_ACTION, dtype=np.float64))
        out = {name: {} for name in RAW_CAMERAS}
        for i in range(len(ep.actions) + 1):
            if i:
                raw, *_ = env.step(np.asarray(ep.actions[i - 1], dtype=np.float64))
            if i in ep.record:
                for name, key in RAW_CAMERAS.items():
                    out[name][i] = upright(raw[key])
        out["language"] = env.language_instruction if hasattr(env, "language_instruction") else None
        return out
    finally:
        env.close()


def run_in_subprocess(episodes: list[Episode], timeout: float = 1800) -> list[dict]:
    return isolated.run_in_subprocess(run_episode, episodes, timeout=timeout, what="LIBERO-PRO reference")
