"""Rollout videos: which episodes get one, where the file goes, how frames are made."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from suites.loader import EpisodeSpec

VIDEO_FPS = 20


@dataclass
class VideoConfig:
    directory: str
    select: str = "first:1"  # all | failures | successes | first:N | trials:a,b,...
    predicted: bool = False  # also write the policy's imagined future beside the rollout (--save-predicted)

    def __post_init__(self):
        import os

        if os.path.exists(self.directory) and not os.path.isdir(self.directory):
            raise ValueError(f"--video-dir {self.directory!r} is a file; give a directory (created if missing)")
        kind, _, arg = self.select.partition(":")
        valid = "all, failures, successes, first:N (first N trials of each task), trials:A,B,..."
        if kind in ("all", "failures", "successes") and not arg:
            return
        try:
            if kind == "first" and int(arg) >= 1:
                return
            if kind == "trials" and [int(x) for x in arg.split(",")]:
                return
        except ValueError:
            pass
        raise ValueError(f"--video-episodes {self.select!r} not understood; valid: {valid}")

    def wants(self, spec: EpisodeSpec, trial_rank: int, success: bool | None) -> bool | None:
        """True/False, or None when it depends on the outcome not known yet."""
        kind, _, arg = self.select.partition(":")
        if kind == "all":
            return True
        if kind == "first":
            return trial_rank < int(arg)
        if kind == "trials":
            return spec.trial in {int(x) for x in arg.split(",")}
        if success is None:
            return None
        return (not success) if kind == "failures" else success


def video_path(directory: str, spec: EpisodeSpec, label: str, ckpt: str) -> Path:
    def clean(s):
        return "".join(c if c.isalnum() or c in "-_." else "-" for c in str(s))

    var = f"__{spec.factor}{spec.variant}" if spec.factor else ""
    stem = (f"{clean(spec.suite)}__{clean(label)}__{ckpt[:8]}__{clean(spec.task_key)}"
            f"__trial{spec.trial:02d}{var}__seed{spec.seed}")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    path, k = d / f"{stem}.mp4", 1
    while path.exists():  # a retried episode gets a new file; an old video is never overwritten
        k += 1
        path = d / f"{stem}__{k}.mp4"
    return path


def frame(obs) -> np.ndarray | None:
    views = [np.asarray(obs[k]) for k in ("agentview", "wrist") if isinstance(obs, dict) and k in obs]
    views = [v for v in views if v.ndim == 3 and v.shape[-1] == 3]
    if not views:
        return None
    h = max(v.shape[0] for v in views)
    views = [np.pad(v, ((0, h - v.shape[0]), (0, 0), (0, 0))) for v in views]
    img = np.concatenate(views, axis=1).astype(np.uint8)
    # H.264 with yuv420p needs even sides.
    return np.pad(img, ((0, img.shape[0] % 2), (0, img.shape[1] % 2), (0, 0)))


def write_video(path: Path, frames: list[np.ndarray]) -> None:
    import imageio.v2 as imageio

    with imageio.get_writer(str(path), fps=VIDEO_FPS, codec="libx264", macro_block_size=1,
                            ffmpeg_log_level="error") as writer:
        for f in frames:
            writer.append_data(f)


def predicted_path(video: Path) -> Path:
    return video.with_name(video.stem + "__predicted.mp4")


def side_by_side(rollout: np.ndarray, predicted: np.ndarray | None) -> np.ndarray:
    """The rollout frame with the policy's predicted frame for the same step to its right
    (scaled to the rollout's height; black where the policy predicted none)."""
    h = rollout.shape[0]
    if predicted is None:
        right = np.zeros((h, h, 3), np.uint8)
    else:
        img = np.asarray(predicted, dtype=np.uint8)
        rows = np.arange(h) * img.shape[0] // h
        cols = np.arange(max(1, img.shape[1] * h // img.shape[0])) * img.shape[0] // h
        right = img[rows][:, np.minimum(cols, img.shape[1] - 1)]
    out = np.concatenate([rollout, right[..., :3]], axis=1)
    return np.pad(out, ((0, 0), (0, out.shape[1] % 2), (0, 0)))
