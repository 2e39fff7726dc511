"""Reading a file's metadata and checking its structure (:func:`inspect`, :func:`verify`)."""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field

import numpy as np

from v2w_envs import protocol
from v2w_envs.data.hdf5.layout import (CONSUMER_FACING, IMAGE_DATASETS, LIBERO_STATE_LAYOUT, OPENCV, ORIENTATIONS,
                                       ROBOSUITE_RAW, UPRIGHT, DemoFileError)
from v2w_envs.data.hdf5.official import instruction_from_filename, resolve_libero_instruction, suite_from_names


@dataclass
class DemoInfo:
    key: str  # "demo_3"
    num_samples: int
    trial: int  # official init state it started from; -1 if unknown (official human demos)
    success: bool


@dataclass
class FileInfo:
    path: str
    benchmark: str
    suite: str
    task_id: int
    instruction: str
    official: bool  # an official LIBERO file (not written by vid2wam)
    image_orientation: str
    state_layout: tuple
    image_shape: tuple  # (H, W, 3)
    action_dim: int
    demos: list[DemoInfo] = field(default_factory=list)
    failed_trials: list[int] = field(default_factory=list)
    # How the frames were rendered (the env's ``render_settings``); None: not recorded
    # (official files: LIBERO's own renderer; older vid2wam files: before LIBERO-equal frames).
    render_settings: dict | None = None

    @property
    def successful(self) -> list[DemoInfo]:
        return [d for d in self.demos if d.success]

    @property
    def attempted_trials(self) -> set[int]:
        return {d.trial for d in self.demos if d.trial >= 0} | set(self.failed_trials)


def read_attr(group, name, default=None):
    value = group.attrs.get(name, default)
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, np.generic):
        value = value.item()
    return value


def json_attr(group, name, default):
    raw = read_attr(group, name)
    if raw is None:
        return default
    try:
        return json.loads(raw)
    except (TypeError, json.JSONDecodeError):
        return default


def demo_keys(data_group) -> list[str]:
    keys = [k for k in data_group.keys() if re.fullmatch(r"demo_\d+", k)]
    return sorted(keys, key=lambda k: int(k[5:]))


def check_demo(path: str, key: str, demo, layout, benchmark: str) -> tuple[int, tuple, int]:
    """Structure of one demo from dataset headers only (no data read): (T, image shape, A)."""
    import h5py

    def fail(msg):
        raise DemoFileError(f"{path}: {key}: {msg}")

    required = list(CONSUMER_FACING) + [f"obs/{name}" for name, _ in layout]
    present = []
    demo.visit(lambda name: present.append(name) if isinstance(demo[name], h5py.Dataset) else None)
    missing = [r for r in required if r not in present]
    if missing:
        fail(f"missing dataset(s) {', '.join(missing)} (present: {', '.join(sorted(present)) or 'none'})")
    actions = demo["actions"]
    if actions.ndim != 2 or actions.shape[0] < 1:
        fail(f"actions has shape {actions.shape}; expected (T, action_dim) with T >= 1")
    length, action_dim = actions.shape
    image_shape = None
    for name in IMAGE_DATASETS.values():
        ds = demo[name]
        if ds.ndim != 4 or ds.shape[-1] != 3 or ds.dtype != np.uint8:
            fail(f"{name} has shape {ds.shape} and dtype {ds.dtype}; expected uint8 (T, H, W, 3)")
        if ds.shape[0] != length:
            fail(f"{name} has {ds.shape[0]} frames but actions has {length} steps")
        image_shape = image_shape or tuple(ds.shape[1:])
        if tuple(ds.shape[1:]) != image_shape:
            fail(f"cameras differ in size: {image_shape} vs {tuple(ds.shape[1:])}")
    for name, dim in layout:
        ds = demo[f"obs/{name}"]
        if ds.shape != (length, dim):
            fail(f"obs/{name} has shape {ds.shape}; expected ({length}, {dim})")
    num_samples = read_attr(demo, "num_samples")
    if num_samples is not None and int(num_samples) != length:
        fail(f"num_samples attr says {num_samples} but the datasets hold {length} steps")
    return length, image_shape, action_dim


def open_file(path: str, mode: str = "r"):
    """h5py.File, or a DemoFileError saying what is wrong with the file (and which demo)."""
    import h5py

    try:
        return h5py.File(path, mode)
    except FileNotFoundError:
        raise FileNotFoundError(f"no such demo file: {path}") from None
    except OSError as err:
        raise DemoFileError(_diagnose_unopenable(path, err)) from None


def _diagnose_unopenable(path: str, err: Exception) -> str:
    """Explain why HDF5 refused `path`; for a truncated file, name the first damaged demo.

    HDF5 refuses a file shorter than the end-of-file its superblock records. A
    zero-padded copy opens, and the fletcher32 checksums (or broken metadata) then
    show which demos lay past the cut.
    """
    import h5py

    message = str(err)
    match = re.search(r"stored_eof = (\d+)", message)
    size = os.path.getsize(path)
    if "truncated" not in message or not match:
        return f"{path}: not a readable HDF5 file (corrupted, or not HDF5): {message}"
    stored = int(match.group(1))
    head = f"{path}: file is truncated ({size} of {stored} bytes)"
    with tempfile.TemporaryDirectory(prefix="v2w-diag-") as tmp:
        padded = os.path.join(tmp, "padded.hdf5")
        shutil.copyfile(path, padded)
        with open(padded, "r+b") as fh:
            fh.truncate(stored)  # extends with zeros
        try:
            with h5py.File(padded, "r") as f:
                data = f["data"]
                keys = demo_keys(data)
                for key in keys:
                    try:
                        read_all(data[key])
                    except Exception as demo_err:  # noqa: BLE001 - any failure marks the damage
                        intact = keys[: keys.index(key)]
                        return (f"{head}; {key} is damaged ({type(demo_err).__name__}: {demo_err}); "
                                f"intact before it: {', '.join(intact) or 'none'}. "
                                "`v2w data repair` keeps the intact demos (then collect resumes), or restore the file.")
        except Exception as meta_err:  # noqa: BLE001
            return f"{head}; its demo index is damaged too ({meta_err}), so no demo can be read."
    return f"{head}; all demos read back, but the file cannot be opened as it is. Restore or re-record it."


def read_all(group) -> None:
    import h5py

    def read(name):
        node = group[name]
        if isinstance(node, h5py.Dataset):
            node[()]

    group.visit(read)


_INFO_CACHE: dict = {}


def inspect(path: str, suite_hint: str | None = None) -> FileInfo:
    """Metadata of a demo file (ours or an official LIBERO one), checking every demo's
    structure from dataset headers. Raises DemoFileError naming the file and demo.

    Cached per (path, size, mtime): commits replace the file, so a change is seen.
    Treat the returned FileInfo as read-only."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"no such demo file: {path}") from None
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns, suite_hint)
    if key not in _INFO_CACHE:
        if len(_INFO_CACHE) > 4096:
            _INFO_CACHE.clear()
        _INFO_CACHE[key] = _inspect(path, suite_hint)
    return _INFO_CACHE[key]


def _inspect(path: str, suite_hint: str | None) -> FileInfo:
    with open_file(path) as f:
        if "data" not in f:
            raise DemoFileError(f"{path}: no 'data' group; not a robomimic/LIBERO demo file (top level: {list(f)})")
        data = f["data"]
        official = read_attr(data, "vid2wam_format") is None
        if official:
            problem = json_attr(data, "problem_info", {})
            instruction = problem.get("language_instruction") or instruction_from_filename(path)
            if isinstance(instruction, (list, tuple)):
                instruction = " ".join(map(str, instruction))
            hint = suite_hint or suite_from_names(read_attr(data, "bddl_file_name"), path)
            try:
                suite, task_id = resolve_libero_instruction(instruction, hint)
            except DemoFileError as e:
                raise DemoFileError(f"{path}: {e}") from None
            benchmark, instruction = "libero", protocol.LIBERO_TASKS[suite][task_id]
            convention = read_attr(data, "macros_image_convention", "opengl")
            orientation = OPENCV if convention == "opencv" else ROBOSUITE_RAW
            layout = LIBERO_STATE_LAYOUT
            keys = demo_keys(data)
            obs0 = data[keys[0]].get("obs", {}) if keys else {}
            if keys and "ee_pos" not in obs0 and "ee_states" in obs0:
                layout = (("ee_states", 6), ("gripper_states", 2))  # files with only the combined key
            failed = []
            render = None
        else:
            benchmark, suite = read_attr(data, "benchmark"), read_attr(data, "suite")
            task_id, instruction = int(read_attr(data, "task_id")), read_attr(data, "instruction")
            orientation = read_attr(data, "image_orientation", UPRIGHT)
            if orientation not in ORIENTATIONS:
                raise DemoFileError(
                    f"{path}: unknown image_orientation {orientation!r}; valid: {', '.join(ORIENTATIONS)}"
                )
            layout = tuple((str(k), int(d)) for k, d in (json_attr(data, "state_layout", None) or LIBERO_STATE_LAYOUT))
            failed = [int(t) for t in json_attr(data, "failed_trials", [])]
            render = json_attr(data, "render_settings", None)
        info = FileInfo(path, benchmark, suite, task_id, instruction, official, orientation, layout, (), 0,
                        failed_trials=failed, render_settings=render)
        for key in demo_keys(data):
            demo = data[key]
            length, image_shape, action_dim = check_demo(path, key, demo, layout, benchmark)
            if info.image_shape and (image_shape, action_dim) != (info.image_shape, info.action_dim):
                raise DemoFileError(f"{path}: {key}: images {image_shape} / action dim {action_dim} differ from "
                                    f"the file's other demos ({info.image_shape} / {info.action_dim})")
            info.image_shape, info.action_dim = image_shape, action_dim
            info.demos.append(
                DemoInfo(key, length, int(read_attr(demo, "trial", -1)), bool(read_attr(demo, "success", True)))
            )
    return info


def check_finite(path: str, demo: str, arrays: dict) -> None:
    """A DemoFileError naming the file, demo, dataset, step and dim of the first NaN/inf value."""
    for name, arr in arrays.items():
        if arr is None or not np.issubdtype(np.asarray(arr).dtype, np.floating):
            continue
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            t, *d = (int(x) for x in bad[0])
            raise DemoFileError(f"{path}: {demo}: {name} holds {int(len(bad))} NaN/inf value(s), the first at step "
                                f"{t}{f', dim {d[0]}' if d else ''} ({arr[tuple(bad[0])]}); re-record the demo "
                                f"(`v2w data repair` drops it) before training on this file")


def check_action_box(path: str, demo: str, actions: np.ndarray, low: float = -1.0, high: float = 1.0) -> None:
    """The recorded actions lie in the env's action box (every Vid2WAM env's is [-1, 1])."""
    from v2w_envs.validation import out_of_range

    bad = out_of_range(actions, low, high)
    if bad.size:
        t, d = (int(x) for x in bad[0])
        raise DemoFileError(f"{path}: {demo}: actions leave the action box [{low:g}, {high:g}] at {len(bad)} "
                            f"value(s), the first at step {t}, dim {d} ({float(actions[t, d]):g})")


def verify(path: str) -> FileInfo:
    """:func:`inspect` plus reading every byte (fletcher32 checksums catch damaged data), and checking the
    values: actions and states finite, actions inside the [-1, 1] action box."""
    info = inspect(path)
    with open_file(path) as f:
        for demo in info.demos:
            try:
                group = f["data"][demo.key]
                read_all(group)
                actions = group["actions"][()]
                states = {name: group[f"obs/{name}"][()] for name, _ in info.state_layout}
            except Exception as err:  # noqa: BLE001
                raise DemoFileError(f"{path}: {demo.key}: data is damaged ({type(err).__name__}: {err})") from None
            check_finite(path, demo.key, {"actions": actions, **{f"obs/{k}": v for k, v in states.items()}})
            check_action_box(path, demo.key, actions)
    return info


