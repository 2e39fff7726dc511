"""Reading demos as :class:`~v2w_envs.data.episode.Episode` objects, eagerly or frame by frame."""

from __future__ import annotations

import os

import numpy as np

from v2w_envs.data.episode import Episode
from v2w_envs.data.hdf5.files import DemoInfo, FileInfo, check_finite, inspect, json_attr, open_file
from v2w_envs.data.hdf5.layout import EXTRA_DATASETS, IMAGE_DATASETS, DemoFileError, to_upright


class H5Frames:
    """Frames of one camera, read from the file on indexing (memory stays flat for
    datasets larger than RAM). Indexing and ``np.asarray`` give upright uint8 frames."""

    def __init__(self, path: str, key: str, shape: tuple, orientation: str):
        self.path, self.key, self.shape, self.orientation = path, key, tuple(shape), orientation
        self.dtype = np.dtype(np.uint8)
        self.ndim = len(self.shape)

    def __len__(self):
        return self.shape[0]

    def _dataset(self):
        return _handle(self.path)[self.key]

    def __getitem__(self, index):
        time, rest = (index[0], index[1:]) if isinstance(index, tuple) else (index, ())
        ds = self._dataset()
        if isinstance(time, (int, np.integer)):
            t = int(time) + (self.shape[0] if time < 0 else 0)
            if not 0 <= t < self.shape[0]:
                raise IndexError(f"frame {time} out of range for {self.shape[0]} frames")
            frames = to_upright(ds[t : t + 1], self.orientation)[0]
        else:
            idx = np.arange(self.shape[0])[time]
            uniq, inverse = np.unique(idx, return_inverse=True)  # h5py wants increasing indices
            frames = to_upright(ds[uniq] if len(uniq) else ds[0:0], self.orientation)[inverse]
        return frames[rest] if rest else frames

    def __array__(self, dtype=None, copy=None):
        frames = to_upright(self._dataset()[()], self.orientation)
        return frames.astype(dtype) if dtype is not None else frames

    def astype(self, dtype):
        return np.asarray(self).astype(dtype)

    def __repr__(self):
        return f"H5Frames({self.path!r}, {self.key!r}, shape={self.shape})"


_HANDLES: dict = {}


def _handle(path: str):
    # One read handle per (process, file): DataLoader workers fork and must not share one.
    key = (os.getpid(), path)
    if key not in _HANDLES:
        _HANDLES[key] = open_file(path)
    return _HANDLES[key]


def close_handles() -> None:
    for key in [k for k in _HANDLES if k[0] == os.getpid()]:
        _HANDLES.pop(key).close()


def read_demo(path: str, demo: str, *, info: FileInfo | None = None, extras: bool = True,
              lazy: bool = False, first_frame_only: bool = False) -> Episode:
    """One demo as an Episode with upright images (actions None if `first_frame_only`)."""
    return read_episodes(path, [demo], info=info, extras=extras, lazy=lazy, first_frame_only=first_frame_only)[0]


def read_episodes(path: str, demos=None, *, info: FileInfo | None = None, extras: bool = True,
                  lazy: bool = False, first_frame_only: bool = False) -> list[Episode]:
    """Demos of one file (default: all, in file order), the file opened once."""
    info = info or inspect(path)
    by_key = {d.key: d for d in info.demos}
    keys = list(by_key) if demos is None else list(demos)
    for key in keys:
        if key not in by_key:
            raise DemoFileError(f"{path}: no demo {key!r}; the file holds {', '.join(by_key) or 'no demos'}")
    with open_file(path) as f:
        return [read_demo_group(f, path, by_key[k], info, extras, lazy, first_frame_only) for k in keys]


def read_demo_group(f, path: str, d: DemoInfo, info: FileInfo, extras: bool, lazy: bool,
               first_frame_only: bool) -> Episode:
    demo = d.key
    try:
        g = f["data"][demo]
        window = slice(0, 1) if first_frame_only else slice(None)
        images = {}
        for name, key in IMAGE_DATASETS.items():
            if lazy and not first_frame_only:
                images[name] = H5Frames(path, f"data/{demo}/{key}", g[key].shape, info.image_orientation)
            else:
                images[name] = to_upright(g[key][window], info.image_orientation)
        parts = {f"obs/{k}": g[f"obs/{k}"][window].astype(np.float32).reshape(-1, n) for k, n in info.state_layout}
        states = np.concatenate(list(parts.values()), axis=1)
        actions = None if first_frame_only else g["actions"][()].astype(np.float32)
        ext = {}
        if extras:
            for name, key in EXTRA_DATASETS.items():
                if key in g and g[key].shape[0] == d.num_samples and g[key].ndim == 2 and g[key].shape[1] > 0:
                    ext[name] = g[key][window]
        meta = json_attr(g, "meta", {})
    except Exception as err:  # noqa: BLE001 - checksum failures, unreadable chunks
        raise DemoFileError(f"{path}: {demo}: data is damaged ({type(err).__name__}: {err})") from None
    check_finite(path, demo, {"actions": actions, **parts})  # NaN data must never reach training
    meta.update(file=path, demo=demo, success=d.success, official=info.official,
                stored_orientation=info.image_orientation)
    return Episode(benchmark=info.benchmark, suite=info.suite, task_id=info.task_id, instruction=info.instruction,
                   agentview=images["agentview"], wrist=images["wrist"], states=states, actions=actions,
                   trial=d.trial, source=str(meta.pop("source", "real")), meta=meta, extras=ext)


