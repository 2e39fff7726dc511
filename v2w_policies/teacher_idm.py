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

    def act(self, obs: dict, instruction: str) -> np.ndarray:
        return self._act([obs], [instruction], [self])[0]

    def act_batch(self, observations, instructions, slots=None) -> list[np.ndarray]:
        """Each request's rollout from its slot's generator (the teacher generates one video at a time),
        then one IDM pass over every rollout's frame windows."""
        return self._act(list(observations), list(instructions), list(slots or [self] * len(observations)))

    @torch.no_grad()
    def _act(self, observations: list[dict], instructions: list[str], slots: list) -> list[np.ndarray]:
        """``slots[i]``: whose generator request ``i`` draws from, and where its imagined frames are kept."""
        from v2w_policies.models.frames import obs_frame, resize_uint8
        from v2w_policies.models.idm import window_indices

        d = int(self.idm.config.frame_offset)
        videos = []
        for obs, instruction, slot in zip(observations, instructions, slots):
            video = self.teacher.generate_from_frame(obs_frame(obs, self.view_size), instruction,
                                                     self.execute + d + 1, generator=slot.generator)
            slot.predicted_frames = np.asarray(video[1:])  # the imagined future (v2w eval --save-predicted)
            videos.append(resize_uint8(video, tuple(self.idm.config.image_size)))
        if len(videos) == 1:
            labels = [self.idm.label_video(videos[0])]
        else:  # every rollout's (t-d, t, t+d) windows, each clamped to its own rollout, in one IDM pass
            windows = np.concatenate([v[window_indices(len(v), d)] for v in videos])
            self.idm.eval()
            flat = self.idm.predict(torch.from_numpy(windows).to(next(self.idm.parameters()).device))
            labels = np.split(flat.float().cpu().numpy(), np.cumsum([len(v) for v in videos])[:-1])
        # The IDM is a regressor and overshoots the bounded action space (the envs reject
        # |a| > 1); clip as the student policies clip to the demonstrated range.
        return [as_chunk(np.clip(acts, -1.0, 1.0)[: self.execute], int(self.idm.config.out_dim),
                         who="teacher-idm policy") for acts in labels]


def make_teacher_idm_policy(checkpoint: str | None = None, idm: str | None = None, device: str = "cpu", **kw):
    return TeacherIDMPolicy(checkpoint=checkpoint, idm=idm, device=device, **kw)
