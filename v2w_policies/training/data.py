"""Sampling training examples from :class:`~v2w_envs.data.episode.Episode` lists.

Episodes come from the regime-aware builder (``v2w_envs.data.builder``). Frames are always the
composite ``[agentview | wrist]`` at the config's view size.
"""

from __future__ import annotations

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import numpy as np
import torch

from v2w_policies.models.frames import compose, episode_frames
from v2w_policies.models.idm import val_split_size, window_indices

CONSUMERS = ("teacher", "idm", "student")


def regime_dataset(data, *, benchmark: str = "libero", suite: str = "spatial", regime: str = "low-data",
                   split: str | None = None, tasks=None, demos_per_task: int | None = None,
                   allow_fewer: bool = False, lazy: bool = False):
    """The regime-aware view of the demonstration files in `data` (a path or a list of paths).

    `tasks` restricts to paper task ids (a list or a ``"0,1,2"`` string); the other
    arguments are :class:`~v2w_envs.data.builder.RegimeDataset`'s (``lazy``: images read from the
    files on indexing, for :class:`StreamingFrames`).
    """
    from v2w_envs.data.builder import RegimeDataset

    if not data:
        raise ValueError("--data PATH (HDF5 file or folder of demonstrations) is required")
    kw = {}
    if tasks:
        kw["tasks"] = [int(t) for t in str(tasks).split(",") if t.strip()] if isinstance(tasks, str) else list(tasks)
    if demos_per_task:
        kw["demos_per_task"] = demos_per_task
    if allow_fewer:
        kw["allow_fewer"] = True
    if lazy:
        kw["lazy"] = True
    return RegimeDataset(data, benchmark=benchmark, suite=suite, regime=regime, split=split, **kw)


def load_trajectories(consumer: str, data, **selection):
    """The full trajectories `consumer` may train on; `selection` as in :func:`regime_dataset`."""
    if consumer not in CONSUMERS:
        raise ValueError(f"unknown consumer {consumer!r}; valid: {', '.join(CONSUMERS)}")
    eps = [e for e in regime_dataset(data, **selection).trajectories(consumer=consumer) if not e.first_frame_only]
    if not eps:
        raise ValueError(f"the builder returned no trajectories for consumer {consumer!r} with these arguments")
    return eps


def dims_of(episodes) -> tuple[int, int]:
    """(action_dim, state_dim) taken from the data."""
    a = next((e.actions.shape[-1] for e in episodes if e.actions is not None), None)
    if a is None:
        raise ValueError("no episode carries actions; cannot infer the action dimension")
    return int(a), int(episodes[0].states.shape[-1])


class FramesCache:
    """Composite frames per episode, resized once."""

    def __init__(self, episodes, view_size):
        self.episodes = list(episodes)
        self.frames = [episode_frames(e, tuple(view_size)) for e in self.episodes]


class EpisodeFrames:
    """One episode's composite frames, composed (and read, for lazy episodes) only when indexed."""

    def __init__(self, episode, view_size):
        self.episode, self.view_size = episode, tuple(view_size)

    def __len__(self):
        return self.episode.length

    def __getitem__(self, index):
        return compose(self.episode.agentview[index], self.episode.wrist[index], self.view_size)


class StreamingFrames:
    """:class:`FramesCache`'s interface without the cache: a sample reads and composes only its own frames
    (from the HDF5 files when the episodes are lazy), so memory stays flat however large the dataset.
    Used when the config says ``data.stream: true``; DataLoader workers each open their own file handles."""

    def __init__(self, episodes, view_size):
        self.episodes = list(episodes)
        self.frames = [EpisodeFrames(e, view_size) for e in self.episodes]


def make_frames(episodes, cfg: dict, view_size=None):
    """The frame source of a stage (at ``view_size``, default the config's): streamed (``data.stream``) or
    cached in RAM."""
    stream = bool(cfg.get("data", {}).get("stream", False))
    return (StreamingFrames if stream else FramesCache)(episodes, tuple(view_size or cfg["view_size"]))


def episode_source(ep) -> str:
    """Where an episode came from, for error messages: ``FILE:demo_N``, or the task and trial of an
    episode made in memory (play, a pseudo rollout)."""
    if ep.meta and ep.meta.get("file"):
        return f"{ep.meta['file']}:{ep.meta.get('demo', '?')}"
    return f"task {ep.task_id} trial {ep.trial} (in memory)"


# ----------------------------------------------------------------------------- IDM
def idm_split(episodes, seed: int, split_episodes: int | None = None):
    """The paper's frame-level split of the first ``split_episodes`` episodes (default all):
    ``(index, val, train, n_extra)``, rows ``(episode, t)``; the later episodes' rows (play data)
    are appended to ``train`` only (``n_extra`` of them)."""
    n_split = len(episodes) if split_episodes is None else int(split_episodes)
    rows = [(i, t) for i, e in enumerate(episodes) for t in range(e.length)]
    index = np.array([r for r in rows if r[0] < n_split], dtype=np.int64)
    extra = np.array([r for r in rows if r[0] >= n_split], dtype=np.int64).reshape(-1, 2)
    perm = np.random.default_rng(seed).permutation(len(index))
    n_val = val_split_size(len(index))
    return index, index[perm[:n_val]], np.concatenate([index[perm[n_val:]], extra]), len(extra)


class IDMSamples:
    """Frame-level samples (episode, t) with the paper's validation split.

    ``split_episodes``: only the first that many episodes (the demonstrations) are split into
    train and validation; the rest (play data, :mod:`~v2w_policies.training.play`) only add
    training samples, so the validation split is the one the demonstrations alone give.

    ``play_share``: the share of each training batch drawn from those extra episodes' samples
    (the rest from the demonstrations' training samples); ``None`` draws every training sample
    alike, so a large play set crowds out the demonstrations."""

    def __init__(self, cache: FramesCache, target: str, offset: int, seed: int, split_episodes: int | None = None,
                 play_share: float | None = None):
        if target not in ("action", "state"):
            raise ValueError(f"IDM target must be 'action' or 'state', got {target!r}")
        self.cache, self.target, self.offset = cache, target, offset
        n_split = len(cache.episodes) if split_episodes is None else int(split_episodes)
        if not 0 < n_split <= len(cache.episodes):
            raise ValueError(f"split_episodes must be in [1, {len(cache.episodes)}], got {split_episodes!r}")
        self.index, self.val, self.train, self.n_extra = idm_split(cache.episodes, seed, n_split)
        if play_share is not None and not 0.0 <= float(play_share) <= 1.0:
            raise ValueError(f"idm.train.play_share must be in [0, 1] or null, got {play_share!r}")
        self.play_share = None if play_share is None else float(play_share)
        extra = self.train[:, 0] >= n_split
        self.train_demo, self.train_extra = self.train[~extra], self.train[extra]
        y = np.concatenate([self._targets(self.cache.episodes[i])[[t]] for i, t in self.train])
        self.train_targets = y
        self.mean = y.mean(0).astype(np.float32)
        self.std = np.maximum(y.std(0), 1e-6).astype(np.float32)  # constant dims (e.g. unused) stay finite

    def _targets(self, ep):
        return ep.actions if self.target == "action" else ep.states

    def batch(self, rows):
        frames, ys = [], []
        for i, t in rows:
            f = self.cache.frames[i]
            idx = window_indices(len(f), self.offset)[t]
            frames.append(f[idx])
            ys.append(self._targets(self.cache.episodes[i])[t])
        return torch.from_numpy(np.stack(frames)), torch.from_numpy(np.stack(ys).astype(np.float32))

    def sample(self, batch_size, g):
        """``(frames, targets, {"source_files": ...})``: a training batch and the episodes it came from."""
        rows = self._sample_rows(batch_size, g)
        x, y = self.batch(rows)
        return x, y, {"source_files": sorted({episode_source(self.cache.episodes[i]) for i, _ in rows})}

    def _sample_rows(self, batch_size, g):
        if self.play_share is None or not len(self.train_extra):
            rows = self.train[torch.randint(len(self.train), (batch_size,), generator=g).numpy()]
        else:
            k = int(round(batch_size * self.play_share))
            rows = np.concatenate([
                self.train_extra[torch.randint(len(self.train_extra), (k,), generator=g).numpy()],
                self.train_demo[torch.randint(len(self.train_demo), (batch_size - k,), generator=g).numpy()]])
        return rows


# ----------------------------------------------------------------------------- teacher
def teacher_clip(frames: np.ndarray, start: int, length: int, stride: int):
    """Clip of ``length`` frames every ``stride`` steps from ``start``, padded with the last frame."""
    idx = start + stride * np.arange(length)
    valid = idx < len(frames)
    return frames[np.minimum(idx, len(frames) - 1)], valid


def sample_teacher_batch(cache: FramesCache, batch_size, length, stride, g):
    """``(clips, valid, texts, {"source_files": ...})``: teacher training clips and the episodes they came from."""
    clips, valid, texts, sources = [], [], [], []
    for _ in range(batch_size):
        i = int(torch.randint(len(cache.frames), (1,), generator=g))
        f = cache.frames[i]
        # Half the clips start at the first frame: rollouts are always generated from o_0.
        start = 0 if torch.rand(1, generator=g).item() < 0.5 else int(torch.randint(len(f), (1,), generator=g))
        c, v = teacher_clip(f, start, length, stride)
        clips.append(c)
        valid.append(v)
        texts.append(cache.episodes[i].instruction)
        sources.append(episode_source(cache.episodes[i]))
    return (torch.from_numpy(np.stack(clips)), torch.from_numpy(np.stack(valid)), texts,
            {"source_files": sorted(set(sources))})


# ----------------------------------------------------------------------------- student
def real_window(frames, ep, t0, n_future, stride, chunk):
    """One real sample: frames [t0, t0+s, ..., t0+F s], actions a[t0:t0+H], state s[t0], masks."""
    T = len(frames)
    fidx = t0 + stride * np.arange(n_future + 1)
    fmask = fidx < T
    aidx = t0 + np.arange(chunk)
    amask = aidx < T
    return (
        frames[np.minimum(fidx, T - 1)],
        fmask,
        ep.actions[np.minimum(aidx, T - 1)],
        amask,
        ep.states[t0],
    )


def sample_real_batch(cache: FramesCache, batch_size, n_future, stride, chunk, g):
    out = {"frames": [], "latent_mask": [], "actions": [], "action_mask": [], "state": [], "instr": [],
           "source_files": []}
    for _ in range(batch_size):
        i = int(torch.randint(len(cache.frames), (1,), generator=g))
        f, ep = cache.frames[i], cache.episodes[i]
        out["source_files"].append(episode_source(ep))
        t0 = int(torch.randint(len(f), (1,), generator=g))
        fr, fm, a, am, s = real_window(f, ep, t0, n_future, stride, chunk)
        for k, v in zip(
            ("frames", "latent_mask", "actions", "action_mask", "state", "instr"), (fr, fm, a, am, s, ep.instruction)
        ):
            out[k].append(v)
    return out


def latent_validity(frame_valid: torch.Tensor, temporal_stride: int) -> torch.Tensor:
    """Frame validity ``(B, 1 + ts*k)`` -> latent validity ``(B, 1 + k)`` for a causal temporal VAE.

    Latent 0 is frame 0 alone; latent j >= 1 covers frames ``ts*(j-1)+1 .. ts*j``. A latent is
    ignored only when all its frames are padding (paper App. "Temporal masking"; Fast-WAM's
    ``view(B, -1, ts).all(2)`` on the padding flags).
    """
    ts = int(temporal_stride)
    if ts == 1:
        return frame_valid
    b, t = frame_valid.shape
    if (t - 1) % ts:
        raise ValueError(f"{t} frames do not form whole latents of a temporal stride {ts} VAE (need 1 + {ts}k)")
    v = frame_valid.bool()
    return torch.cat([v[:, :1], v[:, 1:].reshape(b, -1, ts).any(2)], dim=1).to(frame_valid.dtype)


def pseudo_window_starts(record) -> int:
    """Number of valid window starts of a pseudo rollout: the frames whose IDM label saw a true future."""
    return max(1, int(np.asarray(record["action_mask"]).sum()))


def sample_pseudo_frame_batch(records, batch_size, n_frames, stride, chunk, g):
    """Pseudo windows from the stored rollout frames, starting anywhere in the valid part of each rollout.

    Same layout as :func:`sample_real_batch` (frames, frame-level mask, actions, mask, state, instr, t0),
    so the windows are encoded by the student VAE at every step exactly as real ones are. Used with a
    temporal VAE, where latents of the whole rollout cannot be cut into windows that start at a
    clean single-frame latent (Fast-WAM also re-encodes every sampled clip).
    """
    out = {"frames": [], "latent_mask": [], "actions": [], "action_mask": [], "state": [], "instr": [], "t0": []}
    for _ in range(batch_size):
        r = records[int(torch.randint(len(records), (1,), generator=g))]
        if "frames" not in r:
            raise ValueError("this pseudo buffer stores no rollout frames (written before windows were sampled from "
                             "frames); a temporal student VAE needs them: re-run `v2w distill` into a new folder")
        f = r["frames"]
        T = len(f)
        t0 = int(torch.randint(pseudo_window_starts(r), (1,), generator=g))
        fidx = t0 + stride * np.arange(n_frames + 1)
        aidx = t0 + np.arange(chunk)
        out["frames"].append(f[np.minimum(fidx, T - 1)])
        out["latent_mask"].append(fidx < T)
        out["actions"].append(r["actions"][np.minimum(aidx, T - 1)])
        out["action_mask"].append((aidx < T) & (r["action_mask"][np.minimum(aidx, T - 1)] > 0))
        out["state"].append(r["states"][t0])
        out["instr"].append(r["instruction"])
        out["t0"].append(t0)
    return out


def sample_pseudo_batch(records, batch_size, n_future, stride, chunk, g, per_frame_latents: bool = True):
    """Pseudo samples from buffer latents (already in student space), for a VAE without temporal
    compression: one latent per ``stride`` frames, a window may start at any latent."""
    if not per_frame_latents:
        raise ValueError("buffer latents of a temporal VAE cannot be windowed; use sample_pseudo_frame_batch")
    out = {"latents": [], "latent_mask": [], "actions": [], "action_mask": [], "state": [], "instr": [], "t0": []}
    for _ in range(batch_size):
        r = records[int(torch.randint(len(records), (1,), generator=g))]
        z = r["latents"]  # (C, Tz, h, w), one latent per `stride` frames
        T = len(r["actions"])
        j = int(torch.randint(z.shape[1], (1,), generator=g))
        li = j + np.arange(n_future + 1)
        lm = (li < z.shape[1]) & (r["latent_mask"][np.minimum(li, z.shape[1] - 1)] > 0)
        t0 = j * stride
        aidx = t0 + np.arange(chunk)
        am = (aidx < T) & (r["action_mask"][np.minimum(aidx, T - 1)] > 0)
        out["latents"].append(z[:, np.minimum(li, z.shape[1] - 1)])
        out["latent_mask"].append(lm)
        out["actions"].append(r["actions"][np.minimum(aidx, T - 1)])
        out["action_mask"].append(am)
        out["state"].append(r["states"][min(t0, T - 1)])
        out["instr"].append(r["instruction"])
        out["t0"].append(t0)
    return out
