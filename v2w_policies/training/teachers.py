"""The teacher interface used by ``v2w distill`` and the teacher+IDM policy.

A teacher turns a first observation and its instruction into a rollout video:

    generate(first_frame: Episode, num_frames: int) -> uint8 (T, H, 2W, 3)

frames are composites ``[agentview | wrist]`` at the teacher's ``view_size``,
frame 0 is the given observation, and ``T <= num_frames`` (a teacher may stop
early, e.g. at the 8 s cutoff). Other teachers (a simulator oracle, degraded
oracles) implement the same method and register with :func:`register_teacher`;
the pseudo actions come from the IDM applied to these frames (a teacher that
sets ``last_actions``, the labelled ``oracle-idm`` upper bound, replaces them).
Factories are called as ``factory(spec=, checkpoint=, device=, config=, view_size=)``
and should accept (and may ignore) any of these.
"""

from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import numpy as np
import torch

from v2w_envs.registry import Registry
from v2w_policies.models.frames import compose


@runtime_checkable
class Teacher(Protocol):
    name: str
    view_size: tuple[int, int]

    def generate(self, first_frame, num_frames: int) -> np.ndarray: ...


class LearnedTeacher:
    """The video diffusion teacher (:class:`~v2w_policies.models.teacher.VideoTeacher`)."""

    name = "learned"

    def __init__(self, checkpoint: str | None = None, device: str = "cpu", seed: int = 0, spec: str = "learned",
                 config: dict | None = None, **_):
        from v2w_policies.models.teacher import VideoTeacher, checkpoint_dir

        if not checkpoint:
            raise ValueError("the learned teacher needs a checkpoint folder (from `v2w train teacher --out`)")
        self.model = VideoTeacher.from_pretrained(checkpoint_dir(checkpoint), device=device)
        self.view_size = tuple(self.model.options["view_size"])
        self.seed = seed

    def generate(self, first_frame, num_frames: int, generator: torch.Generator | None = None) -> np.ndarray:
        frame = compose(first_frame.agentview[0], first_frame.wrist[0], self.view_size)
        g = generator or torch.Generator().manual_seed(
            self.seed + 1000 * max(first_frame.trial, 0) + first_frame.task_id
        )
        return self.model.generate_from_frame(frame, first_frame.instruction, num_frames, generator=g)


ENTRY_POINT_GROUP = "vid2wam.teachers"
TEACHERS = Registry("teacher", {
    "learned": LearnedTeacher,
    # Simulator teachers of the teacher-quality ladder, imported on first use.
    "oracle": "v2w_policies.training.sim_teachers:OracleTeacher",
    "degraded": "v2w_policies.training.sim_teachers:DegradedTeacher",
    "oracle-idm": "v2w_policies.training.sim_teachers:make_oracle_idm",
}, entry_point_group=ENTRY_POINT_GROUP)


def register_teacher(name: str, factory: Callable | str, overwrite: bool = False) -> None:
    """Add a teacher: a callable or a lazy ``"module:attr"`` string, called as
    ``factory(spec=..., checkpoint=..., device=..., config=...)`` (``spec`` is the full ``name:args`` string)."""
    TEACHERS.register(name, factory, overwrite=overwrite)


def available_teachers() -> list[str]:
    return TEACHERS.available()


def make_teacher(spec: str, checkpoint: str | None = None, device: str = "cpu", config: dict | None = None,
                 **kw) -> Teacher:
    """``spec`` is ``name`` or ``name:args`` (e.g. ``degraded:blur=0.5``); the factory parses its args."""
    kind = spec.split(":", 1)[0]
    if kind not in TEACHERS:
        raise ValueError(f"unknown teacher {spec!r}; registered teachers: {', '.join(available_teachers())}")
    factory = TEACHERS.factory(kind)
    if config is not None:
        kw.setdefault("view_size", tuple(config["view_size"]))
    return factory(spec=spec, checkpoint=checkpoint, device=device, config=config, **kw)
