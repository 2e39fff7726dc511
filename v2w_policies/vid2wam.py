"""``vid2wam``: the distilled student WAM (any Vid2WAM variant), and the deployment wrapper
shared with ``fastwam``.

Deployment path (paper Sec. 3): encode the current frame once, cache the video
expert's keys/values, denoise only the action chunk against the cache, through
the real-source adapter (or the real action expert). No future video, no
teacher, no IDM, no pseudo adapter.
"""

from __future__ import annotations

import os

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import numpy as np
import torch

from v2w_policies.base import as_chunk


def resolve_student_dir(checkpoint: str) -> str:
    if not checkpoint:
        raise ValueError("a student checkpoint folder is required (checkpoint=..., from `v2w train student`)")
    for cand in (checkpoint, os.path.dirname(os.path.abspath(checkpoint))):
        if os.path.exists(os.path.join(cand, "wam_config.json")):
            return cand
    raise FileNotFoundError(f"no student checkpoint at {checkpoint} (expected wam_config.json, model/, vae/)")


class WAMPolicy:
    def __init__(self, checkpoint: str, device: str = "cpu", num_steps: int | None = None,
                 execute_steps: int | None = None, seed: int = 0, expect_variant: str | None = None):
        from v2w_policies.models.student import WAMTransformer
        from v2w_policies.models.text import TextEncoder
        from v2w_policies.models.vae import VideoVAE, load_diffusers_model

        from v2w_policies.checkpoint_files import check_folder, check_json

        root = resolve_student_dir(checkpoint)
        self.meta = check_json(os.path.join(root, "wam_config.json"))
        check_folder(root)  # a truncated weights file is named here, not deep inside safetensors
        self.variant = self.meta["variant"]
        if expect_variant == "fastwam" and self.variant != "fastwam":
            print(f"note: loading a {self.variant!r} student as fastwam")
        self.device = device
        self.model = load_diffusers_model(WAMTransformer, os.path.join(root, "model")).to(device).eval()
        self.vae = VideoVAE.from_pretrained(os.path.join(root, "vae")).to(device)
        self.text = TextEncoder.from_config(self.meta["text_encoder"], device=device)
        self.view_size = tuple(self.meta["view_size"])
        self.num_steps = int(num_steps or self.meta["sample_steps"])
        self.execute = int(execute_steps or self.meta["execute_steps"])
        self._seed = int(seed)
        self.generator = torch.Generator(device="cpu").manual_seed(self._seed)

    @property
    def action_dim(self) -> int:
        return int(self.model.config.action_dim)

    def seed(self, seed: int) -> None:
        """Called by the harness per episode: the sampling noise is then reproducible."""
        self._seed = int(seed)
        self.reset()

    def reset(self, task=None) -> None:
        self.generator = torch.Generator(device="cpu").manual_seed(self._seed)

    def _chunk_noise(self, generator: torch.Generator) -> torch.Tensor:
        """One request's sampling noise ``(1, H, A)``: a seed drawn from the episode's generator."""
        noise_g = torch.Generator().manual_seed(int(torch.randint(2**31, (1,), generator=generator)))
        m = self.model.config
        return torch.randn(1, m.chunk_size, m.action_dim, generator=noise_g)

    def act(self, obs: dict, instruction: str) -> np.ndarray:
        return self._act([obs], [instruction], [self.generator])[0]

    def act_batch(self, observations, instructions, slots=None) -> list[np.ndarray]:
        """One forward pass for every request (see :class:`v2w_policies.base.BatchPolicy`); each request's
        noise comes from its slot's generator, so a chunk equals the one ``act`` gives in that episode."""
        generators = [self.generator] * len(observations) if slots is None else [s.generator for s in slots]
        return self._act(list(observations), list(instructions), generators)

    def _inputs(self, frames: np.ndarray, states, instructions: list[str]) -> tuple:
        """The model's inputs for composed frames ``(B, H, 2W, 3)`` at the student's view size, their robot
        states and instructions: first latents, normalised states, text features (all in the model's dtype)."""
        m = self.model
        z = self.vae.encode(torch.from_numpy(np.ascontiguousarray(frames))[:, None].to(self.device))
        state = torch.as_tensor(np.stack([np.asarray(s, np.float32) for s in states]), device=self.device)
        if state.shape[-1] != m.config.state_dim:
            raise ValueError(
                f"observation state has {state.shape[-1]} dims; this checkpoint expects {m.config.state_dim}"
            )
        state = (state - m.state_mean) / m.state_std
        text = self.text.encode(list(instructions)).to(self.device)
        return z.to(m.dtype), state.to(m.dtype), text.to(m.dtype)

    @torch.no_grad()
    def _act(self, observations: list[dict], instructions: list[str], generators: list) -> list[np.ndarray]:
        from v2w_policies.models.frames import obs_frame

        # Resize here: the harness renders at its own size.
        frames = np.stack([obs_frame(obs, self.view_size) for obs in observations])
        z, state, text = self._inputs(frames, [obs["state"] for obs in observations], instructions)
        m = self.model
        noise = torch.cat([self._chunk_noise(g) for g in generators])
        y = m.sample_actions(z, state, text, num_steps=self.num_steps,
                             shift=float(self.meta.get("time_shift_action", 5.0)), noise=noise)
        actions = (y.float() * m.action_std + m.action_mean).cpu().numpy()
        if "action_low" in self.meta:
            actions = np.clip(actions, self.meta["action_low"], self.meta["action_high"])
        return [as_chunk(a[: self.execute], self.action_dim, who=f"{self.variant} policy") for a in actions]

    def video_meta(self) -> dict:
        """What the video expert predicts: ``video_frames`` future frames, ``video_stride`` recorded steps apart,
        sampled with ``time_shift_video``. Checkpoints from before wam_config.json recorded them: their named
        config's values."""
        from v2w_policies.configs import load_config

        keys = ("video_frames", "video_stride", "time_shift_video")
        if all(k in self.meta for k in keys):
            return {k: self.meta[k] for k in keys}
        if not self.meta.get("config_name"):
            raise ValueError("this student checkpoint records neither video_frames nor its config's name")
        sc = load_config(self.meta["config_name"])["student"]
        self.meta.update(video_frames=int(sc["video_frames"]), video_stride=int(sc["video_stride"]),
                         time_shift_video=float(sc["time_shift_video"]))
        return {k: self.meta[k] for k in keys}

    @torch.no_grad()
    def imagine(self, obs: dict, instruction: str, generator: torch.Generator | None = None) -> np.ndarray:
        """The video expert's predicted future: uint8 ``(1 + F, H, 2W, 3)``, the current frame and the
        ``video_frames`` future frames it was trained on, ``video_stride`` recorded steps apart (decoded by the
        student's VAE). Fast-WAM's deployment never runs this; it measures the world model inside the policy."""
        from v2w_policies.models.frames import obs_frame

        return self.imagine_from_frame(obs_frame(obs, self.view_size), obs["state"], instruction, generator)

    @torch.no_grad()
    def imagine_from_frame(self, frame: np.ndarray, state, instruction: str,
                           generator: torch.Generator | None = None) -> np.ndarray:
        """:meth:`imagine` from a composed ``[agentview | wrist]`` frame at the student's view size and the
        robot state."""
        video = self.video_meta()
        z, state, text = self._inputs(np.asarray(frame)[None], [state], [instruction])
        future = self.model.sample_video(z, state, text, int(video["video_frames"]), num_steps=self.num_steps,
                                         shift=float(video["time_shift_video"]),
                                         generator=generator or self.generator)
        return self.vae.decode(torch.cat([z, future], 2).float())[0].cpu().numpy()


def make_vid2wam_policy(checkpoint: str | None = None, device: str = "cpu", **kw):
    """Load a ``v2w train student --variant vid2wam|no-adapter|...`` checkpoint folder."""
    return WAMPolicy(checkpoint, device=device, expect_variant="vid2wam", **kw)
