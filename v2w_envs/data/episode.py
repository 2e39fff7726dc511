"""The in-memory unit of demonstration data shared by every consumer.

An :class:`Episode` is one trajectory as recorded (or one first frame for a
withheld task, with no trajectory). Teacher, IDM and student training all
receive episodes from :mod:`v2w_envs.data.builder`, never from files directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Episode:
    benchmark: str  # "libero" | "metaworld"
    suite: str
    task_id: int  # paper task id (suite-local)
    instruction: str
    agentview: np.ndarray  # uint8 (T, H, W, 3), upright; T == 1 for first-frame-only
    wrist: np.ndarray  # uint8 (T, H, W, 3)
    states: np.ndarray  # float32 (T, S)
    actions: np.ndarray | None  # float32 (T, A); None for first-frame-only records
    trial: int = -1  # init-state index the episode started from
    source: str = "real"  # "real" | "pseudo"
    meta: dict = field(default_factory=dict)
    # Optional per-step arrays kept for file round-trips, each (T, ...): "joint_states",
    # "sim_states" (the simulator's flattened state, LIBERO's `states`), "ee_quat".
    extras: dict = field(default_factory=dict)

    @property
    def length(self) -> int:
        return int(self.agentview.shape[0])

    @property
    def first_frame_only(self) -> bool:
        return self.actions is None
