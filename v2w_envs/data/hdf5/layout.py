"""The file layout: format tag, file names, camera datasets, image orientations, state layouts."""

from __future__ import annotations

import glob
import os

import numpy as np

from v2w_envs import protocol
from v2w_envs.benchmark import BENCHMARKS, get_benchmark

# The state layout of robomimic-format files (LIBERO's official demos: eef position, axis-angle orientation,
# two finger joints): what a file without a ``state_layout`` attribute holds. A benchmark's own layout comes
# from its descriptor (Benchmark.state_layout).
LIBERO_STATE_LAYOUT = (("ee_pos", 3), ("ee_ori", 3), ("gripper_states", 2))

FORMAT = "vid2wam-demos/1"
FILE_SUFFIX = "_demo.hdf5"  # LIBERO's own naming: <task>_demo.hdf5

UPRIGHT = "upright"  # what every consumer gets (the env's observation convention)
ROBOSUITE_RAW = "robosuite_raw"  # official LIBERO files: upright rotated 180 degrees
OPENCV = "opencv"  # robosuite's "opencv" convention: raw flipped vertically
ORIENTATIONS = (UPRIGHT, ROBOSUITE_RAW, OPENCV)

IMAGE_DATASETS = {"agentview": "obs/agentview_rgb", "wrist": "obs/eye_in_hand_rgb"}
EXTRA_DATASETS = {"joint_states": "obs/joint_states", "sim_states": "states", "ee_quat": "obs/ee_quat"}
CONSUMER_FACING = ("actions",) + tuple(IMAGE_DATASETS.values())


class DemoFileError(ValueError):
    """A demo file that cannot be read as recorded; the message names file and demo."""


def demo_file_name(benchmark: str, suite: str, task_id: int) -> str:
    return f"{benchmark}_{suite}_task{int(task_id):02d}{FILE_SUFFIX}"


def demo_path(out_dir: str, benchmark: str, suite: str, task_id: int) -> str:
    """Where ``v2w data collect`` / ``import`` put the demos of one task."""
    return os.path.join(out_dir, demo_file_name(benchmark, suite, task_id))


def find_files(paths) -> list[str]:
    """Files named by `paths`; directories contribute their ``*.hdf5`` (recursively)."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    found = []
    for p in map(os.fspath, paths):
        if os.path.isdir(p):
            found += sorted(glob.glob(os.path.join(p, "**", "*.hdf5"), recursive=True))
        elif os.path.isfile(p):
            found.append(p)
        else:
            raise FileNotFoundError(f"no such demo file or directory: {p}")
    return found


def to_upright(frames: np.ndarray, orientation: str) -> np.ndarray:
    """(..., H, W, 3) frames stored in `orientation`, as upright frames."""
    protocol.choose("image_orientation", orientation, ORIENTATIONS)
    if orientation == ROBOSUITE_RAW:
        return np.ascontiguousarray(frames[..., ::-1, ::-1, :])
    if orientation == OPENCV:  # already flipped vertically: only the horizontal flip is left
        return np.ascontiguousarray(frames[..., :, ::-1, :])
    return frames


def from_upright(frames: np.ndarray, orientation: str) -> np.ndarray:
    # Both conversions are involutions (flips), so storing is the same operation.
    return to_upright(frames, orientation)


def state_layout_for(benchmark: str, state_dim: int) -> tuple[tuple[str, int], ...]:
    """How an Episode's state vector is split into the layout's ``obs/*`` keys: the benchmark's descriptor
    says; for a benchmark not registered, an 8-d state is the robomimic layout."""
    if benchmark in BENCHMARKS:
        return get_benchmark(benchmark).state_layout(state_dim)
    if state_dim == 8:
        return LIBERO_STATE_LAYOUT
    return (("state", int(state_dim)),)


