"""Synthetic episodes for tests and benchmarks (no simulator).

A bright square moves on a dark background by the first two action dims
(``p_{t+1} = p_t + speed * a_t[:2]``); the wrist view shows the gripper command
as brightness. States are ``[x, y, gripper, ...zeros]``. An IDM can recover the
motion from (t-1, t, t+1); a policy can learn "move towards the instruction's
corner".
"""

from __future__ import annotations

import numpy as np

from v2w_envs.data.episode import Episode

CORNERS = {"top left": (-1, -1), "top right": (1, -1), "bottom left": (-1, 1), "bottom right": (1, 1)}


def render(pos, grip, size=32):
    img = np.full((size, size, 3), 20, np.uint8)
    c = ((np.asarray(pos) + 1) / 2 * (size - 7)).astype(int)
    img[c[1] : c[1] + 6, c[0] : c[0] + 6] = (230, 180, 40)
    wrist = np.full((size, size, 3), int(60 + 80 * (grip + 1)), np.uint8)
    wrist[size // 3 : 2 * size // 3, size // 3 : 2 * size // 3] = (40, 40, 200)
    return img, wrist


def make_episode(seed: int, length: int = 24, action_dim: int = 7, state_dim: int = 8, size: int = 32,
                 task_id: int | None = None, benchmark: str = "libero", speed: float = 0.12) -> Episode:
    rng = np.random.default_rng(seed)
    names = list(CORNERS)
    task = int(rng.integers(len(names))) if task_id is None else task_id % len(names)
    goal = np.array(CORNERS[names[task]], float) * 0.9
    pos = rng.uniform(-0.6, 0.6, 2)
    av, wr, st, ac = [], [], [], []
    for t in range(length):
        grip = 1.0 if t > length // 2 else -1.0
        a = np.zeros(action_dim, np.float32)
        a[:2] = np.clip((goal - pos) / (speed * 3) + rng.normal(0, 0.1, 2), -1, 1)
        a[-1] = grip
        img, w = render(pos, grip, size)
        s = np.zeros(state_dim, np.float32)
        s[:2], s[2] = pos, grip
        av.append(img), wr.append(w), st.append(s), ac.append(a)
        pos = np.clip(pos + speed * a[:2], -1, 1)
    return Episode(benchmark=benchmark, suite="synthetic", task_id=task, instruction=f"move to the {names[task]}",
                   agentview=np.stack(av), wrist=np.stack(wr), states=np.stack(st), actions=np.stack(ac),
                   trial=seed)


def make_episodes(n: int, seed: int = 0, **kw) -> list[Episode]:
    return [make_episode(seed * 1000 + i, task_id=i, **kw) for i in range(n)]


def first_frame(ep: Episode) -> Episode:
    return Episode(benchmark=ep.benchmark, suite=ep.suite, task_id=ep.task_id, instruction=ep.instruction,
                   agentview=ep.agentview[:1], wrist=ep.wrist[:1], states=ep.states[:1], actions=None, trial=ep.trial)


# ----------------------------------------------------------------------------- micro sizes for tests
MICRO_STUDENT = dict(latent_channels=12, patch_size=(1, 2, 2), video_hidden_dim=32, video_ffn_dim=64,
                     action_hidden_dim=24, action_ffn_dim=48, num_layers=2, num_heads=2, head_dim=8, text_dim=16,
                     freq_dim=32, action_dim=7, state_dim=8, chunk_size=6, adapter_bottleneck=16)


def micro_config(**over) -> dict:
    """The tiny config shrunk further (16x16 views, hash text encoder) so unit tests run in seconds."""
    import copy

    from v2w_policies.configs import load_config

    cfg = copy.deepcopy(load_config("tiny"))
    cfg["text_encoder"] = {"kind": "hash", "dim": 16}
    cfg["view_size"] = [16, 16]
    cfg["student"]["vae"] = {"kind": "patch", "patch": 2}
    cfg["teacher"]["vae"] = {"kind": "patch", "patch": 2}
    cfg["student"]["model"].update(video_hidden_dim=32, video_ffn_dim=64, action_hidden_dim=24, action_ffn_dim=48,
                                   head_dim=8, freq_dim=32, chunk_size=6, adapter_bottleneck=16)
    cfg["teacher"]["transformer"].update(attention_head_dim=8, ffn_dim=32, num_layers=1)
    cfg["teacher"].update(clip_frames=5, chunk_latent_frames=5, sample_steps=3)
    cfg["idm"]["model"].update(width=8, num_keypoints=8, hidden_dim=32)
    cfg["idm"]["frame_offset"] = 1  # the synthetic scenes move a full cell per step
    for key, val in over.items():
        node = cfg
        *path, last = key.split(".")
        for p in path:
            node = node[p]
        node[last] = val
    return cfg


def micro_teacher(**opts):
    """A :class:`~v2w_policies.models.teacher.VideoTeacher` of :func:`micro_config` (seeded), with teacher options."""
    import torch

    from v2w_policies.training.pipeline import build_teacher

    torch.manual_seed(0)
    cfg = micro_config()
    cfg["teacher"].update(opts)
    return build_teacher(cfg)


def perturb_(module, std: float = 0.05, seed: int = 0) -> None:
    """Add noise to every weight (zero-initialised adapters / heads become non-trivial)."""
    import torch

    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(torch.randn(p.shape, generator=g) * std)


def pseudo_records(episodes, cfg: dict, stride: int = 4) -> list[dict]:
    """Buffer records made from real episodes (the expert's frames and actions as if a teacher had
    generated them), in the layout ``distill`` writes: for tests of the student's pseudo stream."""
    import torch

    from v2w_policies.models.frames import episode_frames
    from v2w_policies.models.vae import VideoVAE

    vae = VideoVAE.from_config(cfg["student"]["vae"])
    out = []
    for ep in episodes:
        full = episode_frames(ep, tuple(cfg["view_size"]))
        with torch.no_grad():
            z = vae.encode(torch.from_numpy(np.ascontiguousarray(full[::stride]))[None])[0].numpy()
        out.append({"frames": full, "latents": z, "latent_mask": np.ones(z.shape[1], np.uint8), "actions": ep.actions,
                    "states": ep.states, "action_mask": np.ones(len(ep.actions), np.uint8),
                    "instruction": ep.instruction, "latent_stride": stride, "task_id": ep.task_id})
    return out
