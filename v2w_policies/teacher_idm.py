"""``teacher-idm``: the online Teacher Policy of the paper's ablation.

Every chunk, the video teacher generates a short rollout from the current frame
and instruction, and the action IDM recovers the actions from it; the chunk is
executed open-loop. Slow by design (a full video generation per chunk).

``checkpoint`` is the teacher folder (``v2w train teacher --out``) or a run
folder holding ``teacher/`` and ``idm/``; ``idm`` defaults to ``idm/`` beside
the teacher.
"""

from __future__ import annotations

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import numpy as np
import torch

from v2w_policies.base import as_chunk


class TeacherIDMPolicy:
    def __init__(self, checkpoint: str | None = None, idm: str | None = None, device: str = "cpu",
                 execute_steps: int = 8, seed: int = 0, sample_steps: int | None = None):
        import os

        from v2w_policies.models.idm import load_idm
        from v2w_policies.models.teacher import VideoTeacher, checkpoint_dir

        if not checkpoint:
            raise ValueError("teacher-idm needs checkpoint=TEACHER_DIR (and idm=IDM_DIR)")
        if os.path.isdir(os.path.join(checkpoint, "teacher")):  # a run folder holding teacher/ and idm/
            idm = idm or os.path.join(checkpoint, "idm")
            checkpoint = os.path.join(checkpoint, "teacher")
        if not idm:  # default: an idm/ folder beside the teacher's
            idm = os.path.join(os.path.dirname(os.path.abspath(checkpoint)), "idm")
        from v2w_policies.checkpoint_files import check_folder

        for folder in (checkpoint, idm):
            if os.path.isdir(folder):
                check_folder(folder)  # a damaged weights/config file is named before loading
        self.teacher = VideoTeacher.from_pretrained(checkpoint_dir(checkpoint), device=device)
        if sample_steps:
            self.teacher.options["sample_steps"] = int(sample_steps)
        self.idm = load_idm(idm, "action", device)
        self.view_size = tuple(self.teacher.options["view_size"])
        self.execute = int(execute_steps)
        self._seed = int(seed)
        self.generator = torch.Generator().manual_seed(self._seed)

    def seed(self, seed: int) -> None:
        """Called by the harness per episode: generation is then reproducible."""
        self._seed = int(seed)
        self.reset()

    def reset(self, task=None) -> None:
        self.generator = torch.Generator().manual_seed(self._seed)

    @torch.no_grad()
    def act(self, obs: dict, instruction: str) -> np.ndarray:
        from v2w_policies.models.frames import obs_frame, resize_uint8

        frame = obs_frame(obs, self.view_size)
        d = int(self.idm.config.frame_offset)
        video = self.teacher.generate_from_frame(frame, instruction, self.execute + d + 1, generator=self.generator)
        acts = self.idm.label_video(resize_uint8(video, tuple(self.idm.config.image_size)))
        # The IDM is a regressor and overshoots the bounded action space (the envs reject
        # |a| > 1); clip as the student policies clip to the demonstrated range.
        acts = np.clip(acts, -1.0, 1.0)
        return as_chunk(acts[: self.execute], int(self.idm.config.out_dim), who="teacher-idm policy")


def make_teacher_idm_policy(checkpoint: str | None = None, idm: str | None = None, device: str = "cpu", **kw):
    return TeacherIDMPolicy(checkpoint=checkpoint, idm=idm, device=device, **kw)
