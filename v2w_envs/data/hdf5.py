"""Demonstrations on disk, in LIBERO's robomimic-style HDF5 layout.

One file holds the demos of one (benchmark, suite, task)::

    data/                       attrs: env_args, problem_info (JSON, with language_instruction),
                                       total, num_demos, bddl_file_name (LIBERO), ...
        demo_0/                 attrs: num_samples, and ours: trial, success, source
            actions             float32 (T, A)
            obs/agentview_rgb   uint8 (T, H, W, 3)
            obs/eye_in_hand_rgb uint8 (T, H, W, 3)
            obs/ee_pos          (T, 3)
            obs/ee_ori          (T, 3)   axis-angle
            obs/ee_states       (T, 6)   ee_pos + ee_ori, as the official files
            obs/gripper_states  (T, 2)
            obs/joint_states    (T, 7)   when the recorder had them
            rewards, dones      (T,)     1 at the last step of a successful demo
            states              (T, N)   the simulator's flattened state ((T, 0) if unknown)

Frame t is the observation *before* action t (T frames, T actions), as in the
official files. Files written here also carry ``vid2wam_format``, ``benchmark``,
``suite``, ``task_id`` (the paper's id), ``image_orientation``, ``state_layout``,
``render_settings`` (JSON: the env's render quality and image size; absent in files
written before LIBERO-equal frames) and the trials that failed, so a resumed
recording does not retry them.

Images: the official LIBERO files store robosuite's raw render (upside down,
``macros_image_convention="opengl"``); ours are upright by default. Readers always
hand out upright frames (see :func:`to_upright`), whatever the file holds.

Integrity: every dataset is written with HDF5's fletcher32 checksum, and demos
are appended copy-on-write (the file is copied, the demo added to the copy, the
copy renamed over the original), so a killed writer never leaves a half-written
file behind. A file that was truncated or damaged afterwards gives a
:class:`DemoFileError` that names the file and the first damaged demo.
"""

from __future__ import annotations

import glob
import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field

import numpy as np

from v2w_envs import protocol
from v2w_envs.benchmark import BENCHMARKS, get_benchmark
from v2w_envs.libero.descriptor import LIBERO_STATE_LAYOUT
from v2w_envs.data.episode import Episode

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


# ---------------------------------------------------------------------------- naming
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


# ---------------------------------------------------------------------------- orientation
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
    """How an Episode's state vector is split into the layout's ``obs/*`` keys."""
    if state_dim == 8:
        return LIBERO_STATE_LAYOUT
    if benchmark in BENCHMARKS:
        return get_benchmark(benchmark).state_layout(state_dim)
    return (("state", int(state_dim)),)


# ---------------------------------------------------------------------------- official LIBERO
def _normalize_instruction(text: str) -> str:
    return " ".join(str(text).strip().strip('"').strip().lower().split())


def resolve_libero_instruction(instruction: str, suite_hint: str | None = None) -> tuple[str, int]:
    """(suite, paper task id) of a LIBERO instruction; raises naming the known tasks."""
    text = _normalize_instruction(instruction)
    hits = [(s, i) for s, tasks in protocol.LIBERO_TASKS.items() for i, t in enumerate(tasks) if t == text]
    if suite_hint is not None:
        in_suite = [h for h in hits if h[0] == suite_hint]
        hits = in_suite or hits
    if len(hits) == 1:
        return hits[0]
    if len(hits) > 1:
        raise DemoFileError(
            f"instruction {text!r} belongs to several suites ({', '.join(s for s, _ in hits)}); "
            "name the suite (the file's bddl_file_name or its folder, e.g. libero_goal)"
        )
    raise DemoFileError(
        f"instruction {text!r} is not one of the paper's 40 LIBERO tasks (suites "
        f"{', '.join(protocol.LIBERO_TASKS)}); only LIBERO spatial/object/goal/10 files can be read"
    )


def _suite_hint(*texts) -> str | None:
    for text in texts:
        if not text:
            continue
        for native, suite in sorted(protocol.LIBERO_SUITE_ALIASES.items(), key=lambda kv: -len(kv[0])):
            if native in str(text):
                return suite
    return None


def _instruction_from_filename(path: str) -> str:
    # Official names: "turn_on_the_stove_demo.hdf5", "KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5".
    stem = os.path.basename(path)
    stem = stem[: -len(FILE_SUFFIX)] if stem.endswith(FILE_SUFFIX) else os.path.splitext(stem)[0]
    words = stem.split("_")
    while words and (words[0].isupper() or words[0].isdigit()):
        words.pop(0)
    return " ".join(words)


# ---------------------------------------------------------------------------- metadata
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


def _attr(group, name, default=None):
    value = group.attrs.get(name, default)
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, np.generic):
        value = value.item()
    return value


def _json_attr(group, name, default):
    raw = _attr(group, name)
    if raw is None:
        return default
    try:
        return json.loads(raw)
    except (TypeError, json.JSONDecodeError):
        return default


def _demo_keys(data_group) -> list[str]:
    keys = [k for k in data_group.keys() if re.fullmatch(r"demo_\d+", k)]
    return sorted(keys, key=lambda k: int(k[5:]))


def _check_demo(path: str, key: str, demo, layout, benchmark: str) -> tuple[int, tuple, int]:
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
    num_samples = _attr(demo, "num_samples")
    if num_samples is not None and int(num_samples) != length:
        fail(f"num_samples attr says {num_samples} but the datasets hold {length} steps")
    return length, image_shape, action_dim


def _open(path: str, mode: str = "r"):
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
                keys = _demo_keys(data)
                for key in keys:
                    try:
                        _read_all(data[key])
                    except Exception as demo_err:  # noqa: BLE001 - any failure marks the damage
                        intact = keys[: keys.index(key)]
                        return (f"{head}; {key} is damaged ({type(demo_err).__name__}: {demo_err}); "
                                f"intact before it: {', '.join(intact) or 'none'}. "
                                "`v2w data repair` keeps the intact demos (then collect resumes), or restore the file.")
        except Exception as meta_err:  # noqa: BLE001
            return f"{head}; its demo index is damaged too ({meta_err}), so no demo can be read."
    return f"{head}; all demos read back, but the file cannot be opened as it is. Restore or re-record it."


def _read_all(group) -> None:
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
    with _open(path) as f:
        if "data" not in f:
            raise DemoFileError(f"{path}: no 'data' group; not a robomimic/LIBERO demo file (top level: {list(f)})")
        data = f["data"]
        official = _attr(data, "vid2wam_format") is None
        if official:
            problem = _json_attr(data, "problem_info", {})
            instruction = problem.get("language_instruction") or _instruction_from_filename(path)
            if isinstance(instruction, (list, tuple)):
                instruction = " ".join(map(str, instruction))
            hint = suite_hint or _suite_hint(_attr(data, "bddl_file_name"), path)
            try:
                suite, task_id = resolve_libero_instruction(instruction, hint)
            except DemoFileError as e:
                raise DemoFileError(f"{path}: {e}") from None
            benchmark, instruction = "libero", protocol.LIBERO_TASKS[suite][task_id]
            convention = _attr(data, "macros_image_convention", "opengl")
            orientation = OPENCV if convention == "opencv" else ROBOSUITE_RAW
            layout = LIBERO_STATE_LAYOUT
            keys = _demo_keys(data)
            obs0 = data[keys[0]].get("obs", {}) if keys else {}
            if keys and "ee_pos" not in obs0 and "ee_states" in obs0:
                layout = (("ee_states", 6), ("gripper_states", 2))  # files with only the combined key
            failed = []
            render = None
        else:
            benchmark, suite = _attr(data, "benchmark"), _attr(data, "suite")
            task_id, instruction = int(_attr(data, "task_id")), _attr(data, "instruction")
            orientation = _attr(data, "image_orientation", UPRIGHT)
            if orientation not in ORIENTATIONS:
                raise DemoFileError(f"{path}: unknown image_orientation {orientation!r}; valid: {', '.join(ORIENTATIONS)}")
            layout = tuple((str(k), int(d)) for k, d in (_json_attr(data, "state_layout", None) or LIBERO_STATE_LAYOUT))
            failed = [int(t) for t in _json_attr(data, "failed_trials", [])]
            render = _json_attr(data, "render_settings", None)
        info = FileInfo(path, benchmark, suite, task_id, instruction, official, orientation, layout, (), 0,
                        failed_trials=failed, render_settings=render)
        for key in _demo_keys(data):
            demo = data[key]
            length, image_shape, action_dim = _check_demo(path, key, demo, layout, benchmark)
            if info.image_shape and (image_shape, action_dim) != (info.image_shape, info.action_dim):
                raise DemoFileError(f"{path}: {key}: images {image_shape} / action dim {action_dim} differ from "
                                    f"the file's other demos ({info.image_shape} / {info.action_dim})")
            info.image_shape, info.action_dim = image_shape, action_dim
            info.demos.append(DemoInfo(key, length, int(_attr(demo, "trial", -1)), bool(_attr(demo, "success", True))))
    return info


def verify(path: str) -> FileInfo:
    """:func:`inspect` plus reading every byte (fletcher32 checksums catch damaged data)."""
    info = inspect(path)
    with _open(path) as f:
        for demo in info.demos:
            try:
                _read_all(f["data"][demo.key])
            except Exception as err:  # noqa: BLE001
                raise DemoFileError(f"{path}: {demo.key}: data is damaged ({type(err).__name__}: {err})") from None
    return info


# ---------------------------------------------------------------------------- reading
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
        _HANDLES[key] = _open(path)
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
    with _open(path) as f:
        return [_read_demo(f, path, by_key[k], info, extras, lazy, first_frame_only) for k in keys]


def _read_demo(f, path: str, d: DemoInfo, info: FileInfo, extras: bool, lazy: bool,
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
        states = np.concatenate([g[f"obs/{k}"][window].astype(np.float32).reshape(-1, n)
                                 for k, n in info.state_layout], axis=1)
        actions = None if first_frame_only else g["actions"][()].astype(np.float32)
        ext = {}
        if extras:
            for name, key in EXTRA_DATASETS.items():
                if key in g and g[key].shape[0] == d.num_samples and g[key].ndim == 2 and g[key].shape[1] > 0:
                    ext[name] = g[key][window]
        meta = _json_attr(g, "meta", {})
    except Exception as err:  # noqa: BLE001 - checksum failures, unreadable chunks
        raise DemoFileError(f"{path}: {demo}: data is damaged ({type(err).__name__}: {err})") from None
    meta.update(file=path, demo=demo, success=d.success, official=info.official,
                stored_orientation=info.image_orientation)
    return Episode(benchmark=info.benchmark, suite=info.suite, task_id=info.task_id, instruction=info.instruction,
                   agentview=images["agentview"], wrist=images["wrist"], states=states, actions=actions,
                   trial=d.trial, source=str(meta.pop("source", "real")), meta=meta, extras=ext)


# ---------------------------------------------------------------------------- writing
def _fsync(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class DemoWriter:
    """Appends demos of one task to its file, one atomic commit per demo.

    Opening an existing file validates it and checks it holds the same task, so
    a resumed recording can never mix tasks; ``attempted_trials`` tells the
    recorder what to skip.
    """

    def __init__(self, path: str, *, benchmark: str, suite: str, task_id: int, instruction: str,
                 image_orientation: str = UPRIGHT, env_args: dict | None = None,
                 problem_name: str = "", bddl_file: str | None = None, compression: str | None = "lzf",
                 render_settings: dict | None = None):
        protocol.choose("image_orientation", image_orientation, (UPRIGHT, ROBOSUITE_RAW))
        self.path = os.fspath(path)
        self.benchmark, self.suite, self.task_id, self.instruction = benchmark, suite, int(task_id), instruction
        self.orientation, self.compression = image_orientation, compression
        self.env_args = env_args or {"env_name": f"{benchmark}/{suite}", "type": 1, "env_kwargs": {}}
        self.problem_name, self.bddl_file = problem_name, bddl_file
        self.render_settings = render_settings
        for stale in glob.glob(glob.escape(self.path) + ".tmp-*"):
            os.remove(stale)  # left by a writer that was killed mid-commit; the original is intact
        self.info: FileInfo | None = None
        if os.path.exists(self.path):
            self.info = inspect(self.path)
            mine = (benchmark, suite, self.task_id)
            theirs = (self.info.benchmark, self.info.suite, self.info.task_id)
            if self.info.official or theirs != mine:
                raise DemoFileError(f"{self.path} holds {theirs} (official={self.info.official}); "
                                    f"refusing to append demos of {mine}. Use another --out directory.")
            self.orientation = self.info.image_orientation
            if render_settings is not None and self.info.render_settings != render_settings:
                raise DemoFileError(f"{self.path} holds frames rendered with {self.info.render_settings or 'unrecorded settings'}; "
                                    f"refusing to append frames rendered with {render_settings}. Use another --out directory.")

    @property
    def attempted_trials(self) -> set[int]:
        return self.info.attempted_trials if self.info else set()

    @property
    def num_successful(self) -> int:
        return len(self.info.successful) if self.info else 0

    def _commit(self, changes) -> None:
        """Apply `changes` (callables taking the ``data`` group) to a copy of the file,
        then rename the copy over it: readers see all of them or none."""
        tmp = f"{self.path}.tmp-{os.getpid()}"
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        if os.path.exists(self.path):
            shutil.copyfile(self.path, tmp)
        try:
            # One HDF5 session per change: closing flushes that demo's index entries
            # before the next demo's data, so a truncated file still lists its demos.
            for change in changes:
                with _open(tmp, "a") as f:
                    data = f.require_group("data")
                    if _attr(data, "vid2wam_format") is None:
                        self._write_file_attrs(data)
                    change(data)
                    data.attrs["num_demos"] = len(_demo_keys(data))
                    data.attrs["total"] = int(sum(data[k]["actions"].shape[0] for k in _demo_keys(data)))
            _fsync(tmp)
            os.replace(tmp, self.path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
        self.info = inspect(self.path)

    def _write_file_attrs(self, data) -> None:
        a = data.attrs
        a["vid2wam_format"] = FORMAT
        a["benchmark"], a["suite"], a["task_id"], a["instruction"] = (
            self.benchmark, self.suite, self.task_id, self.instruction)
        a["image_orientation"] = self.orientation
        # What official LIBERO tooling reads (robomimic's env_args, LIBERO's problem_info).
        a["env_args"] = json.dumps(self.env_args)
        a["problem_info"] = json.dumps({"problem_name": self.problem_name, "domain_name": self.suite,
                                        "language_instruction": self.instruction})
        a["macros_image_convention"] = "opengl" if self.orientation == ROBOSUITE_RAW else "vid2wam_upright"
        if self.bddl_file:
            a["bddl_file_name"] = self.bddl_file
        a["failed_trials"] = "[]"
        if self.render_settings is not None:
            a["render_settings"] = json.dumps(self.render_settings)
        a["state_layout"] = "null"  # set with the first demo, from its state size

    def _dataset(self, group, name, array, image=False):
        array = np.asarray(array)
        if array.size == 0:
            return group.create_dataset(name, data=array)
        opts = {"fletcher32": True}
        if image:
            opts.update(chunks=(1,) + array.shape[1:], compression=self.compression)
        return group.create_dataset(name, data=array, **opts)

    def append(self, episode: Episode, success: bool = True) -> str:
        """Write one demo (atomically); returns its key."""
        return self.append_many([(episode, success)])[0]

    def append_many(self, episodes) -> list[str]:
        """Write several demos in one atomic commit; `episodes` yields Episodes or
        (Episode, success) pairs and is consumed inside the commit (streaming)."""
        keys: list[str] = []

        def changes():
            for item in episodes:
                ep, success = item if isinstance(item, tuple) else (item, True)
                yield lambda data, ep=ep, success=success: keys.append(self._write_demo(data, ep, bool(success)))

        self._commit(changes())
        return keys

    def _write_demo(self, data, ep: Episode, success: bool) -> str:
        if ep.actions is None:
            raise ValueError("cannot store a first-frame-only Episode as a demo (it has no actions)")
        if (ep.benchmark, ep.suite, int(ep.task_id)) != (self.benchmark, self.suite, self.task_id):
            raise ValueError(f"episode of {(ep.benchmark, ep.suite, ep.task_id)} given to the writer of "
                             f"{(self.benchmark, self.suite, self.task_id)}")
        T = ep.length
        shapes = {"wrist": np.shape(ep.wrist), "states": np.shape(ep.states), "actions": np.shape(ep.actions)}
        if any(s[0] != T for s in shapes.values()) or np.ndim(ep.states) != 2 or np.ndim(ep.actions) != 2:
            raise ValueError(f"episode arrays disagree in length: agentview {np.shape(ep.agentview)}, {shapes}")
        layout = state_layout_for(ep.benchmark, np.shape(ep.states)[1])
        stored = json.loads(_attr(data, "state_layout", "null") or "null")
        if stored is None:
            data.attrs["state_layout"] = json.dumps(layout)
        elif tuple(map(tuple, stored)) != tuple(layout):
            raise ValueError(f"state layout {layout} differs from the file's {stored}")
        keys = _demo_keys(data)
        key = f"demo_{int(keys[-1][5:]) + 1 if keys else 0}"
        g = data.create_group(key)
        self._dataset(g, "actions", np.asarray(ep.actions, np.float32))
        for name, dkey in IMAGE_DATASETS.items():
            frames = np.asarray(getattr(ep, name), dtype=np.uint8)
            self._dataset(g, dkey, from_upright(frames, self.orientation), image=True)
        states = np.asarray(ep.states, np.float32)
        offset = 0
        for obs_key, dim in layout:
            self._dataset(g, f"obs/{obs_key}", states[:, offset : offset + dim])
            offset += dim
        if layout == LIBERO_STATE_LAYOUT:
            self._dataset(g, "obs/ee_states", states[:, :6])  # the official files have it too
        for name, dkey in EXTRA_DATASETS.items():
            if name in ep.extras:
                self._dataset(g, dkey, np.asarray(ep.extras[name]))
        if "states" not in g:
            self._dataset(g, "states", np.zeros((T, 0)))
        last = np.zeros(T, np.float32)
        last[-1] = float(success)
        self._dataset(g, "rewards", last)
        self._dataset(g, "dones", last.astype(np.uint8))
        g.attrs["num_samples"] = T
        g.attrs["trial"] = int(ep.trial)
        g.attrs["success"] = bool(success)
        meta = {k: v for k, v in ep.meta.items() if k not in _READ_META and _jsonable(v)}
        meta["source"] = ep.source
        g.attrs["meta"] = json.dumps(meta)
        return key

    def record_failure(self, trial: int) -> None:
        """Remember a failed trial (not stored as a demo) so a resumed run skips it."""

        def change(data):
            failed = set(json.loads(_attr(data, "failed_trials", "[]")))
            failed.add(int(trial))
            data.attrs["failed_trials"] = json.dumps(sorted(failed))

        self._commit([change])


# Added by read_demo; describing the file read from, not the demo.
_READ_META = ("file", "demo", "success", "official", "stored_orientation")


def _jsonable(value) -> bool:
    try:
        json.dumps(value)
        return True
    except (TypeError, ValueError):
        return False


def write_episodes(path: str, episodes, *, overwrite: bool = False, **writer_kwargs) -> FileInfo:
    """Write Episodes of one task to a new file (convenience over :class:`DemoWriter`)."""
    episodes = list(episodes)
    if not episodes:
        raise ValueError("no episodes to write")
    if os.path.exists(path):
        if not overwrite:
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
        os.remove(path)
    first = episodes[0]
    writer = DemoWriter(path, benchmark=first.benchmark, suite=first.suite, task_id=first.task_id,
                        instruction=first.instruction, **writer_kwargs)
    writer.append_many((ep, bool(ep.meta.get("success", True))) for ep in episodes)
    return writer.info


# ---------------------------------------------------------------------------- import
def import_files(paths, out_dir: str, *, suite: str | None = None, progress: bool = True) -> list[dict]:
    """Copy demo files (official LIBERO ones included) into ``out_dir`` in our layout:
    one file per task under :func:`demo_path`, upright images, paper task ids.
    Re-running skips demos already imported (matched by source file and demo)."""
    from tqdm.auto import tqdm

    hint = protocol.canonical_suite(suite) if suite else None
    results = []
    sources = find_files(paths)
    if not sources:
        raise FileNotFoundError(f"no .hdf5 files found in {', '.join(map(str, paths))}")
    for src in sources:
        info = inspect(src, suite_hint=hint)
        dst = demo_path(out_dir, info.benchmark, info.suite, info.task_id)
        if os.path.abspath(dst) == os.path.abspath(src):
            raise ValueError(f"{src} is already in place in {out_dir}; import into another directory")
        writer = DemoWriter(dst, benchmark=info.benchmark, suite=info.suite, task_id=info.task_id,
                            instruction=info.instruction,
                            env_args={"env_name": _low_data_env_id(info.benchmark),
                                      "type": 1, "env_kwargs": {"imported_from": os.path.abspath(src)}})
        done = _imported_demos(dst) if os.path.exists(dst) else set()
        todo = [d for d in info.demos if (os.path.basename(src), d.key) not in done]

        def episodes(todo=todo, info=info, src=src):
            for d in tqdm(todo, desc=os.path.basename(src), unit="demo", disable=not progress):
                ep = read_demo(src, d.key, info=info)
                ep.meta.update(source_file=os.path.basename(src), source_demo=d.key)
                yield ep, d.success

        if todo:
            writer.append_many(episodes())
        results.append({"source": src, "dest": dst, "suite": info.suite, "task_id": info.task_id,
                        "imported": len(todo), "skipped": len(info.demos) - len(todo),
                        "source_orientation": info.image_orientation})
    return results


def _low_data_env_id(benchmark: str) -> str:
    return get_benchmark(benchmark).env_id("low-data") if benchmark in BENCHMARKS else benchmark


def _imported_demos(path: str) -> set[tuple[str, str]]:
    info = inspect(path)
    out = set()
    with _open(path) as f:
        for d in info.demos:
            meta = _json_attr(f["data"][d.key], "meta", {})
            if "source_file" in meta:
                out.add((meta["source_file"], meta.get("source_demo")))
    return out


# ---------------------------------------------------------------------------- repair
def repair(path: str) -> dict:
    """Keep the intact demos of a damaged file written by vid2wam (truncated, or with a
    demo missing datasets or failing its checksums): they are rewritten into a fresh
    file at `path`, the original is kept as ``PATH.damaged``. Returns what was kept
    and lost. Official LIBERO files are never modified: import them again instead."""
    import h5py

    path = os.fspath(path)
    with tempfile.TemporaryDirectory(prefix="v2w-repair-") as tmp:
        source = path
        try:
            h5py.File(path, "r").close()
        except OSError as err:
            match = re.search(r"stored_eof = (\d+)", str(err))
            if not match:
                raise DemoFileError(f"{path}: cannot be opened at all ({err}); nothing to repair") from None
            source = os.path.join(tmp, "padded.hdf5")  # zero-padded to its recorded size
            shutil.copyfile(path, source)
            with open(source, "r+b") as fh:
                fh.truncate(int(match.group(1)))
        try:
            with h5py.File(source, "r") as f:
                data = f["data"]
                if _attr(data, "vid2wam_format") is None:
                    raise DemoFileError(f"{path}: an official LIBERO file; restore it instead of repairing it")
                attrs = {k: _attr(data, k) for k in data.attrs}
                layout = tuple((str(k), int(d)) for k, d in (_json_attr(data, "state_layout", None)
                                                              or LIBERO_STATE_LAYOUT))
                kept, lost = [], []
                for key in _demo_keys(data):
                    try:
                        length, shape, adim = _check_demo(path, key, data[key], layout, attrs["benchmark"])
                        _read_all(data[key])
                        d = data[key]
                        kept.append((DemoInfo(key, length, int(_attr(d, "trial", -1)),
                                              bool(_attr(d, "success", True))), shape, adim))
                    except Exception:  # noqa: BLE001 - anything unreadable is lost
                        lost.append(key)
        except DemoFileError:
            raise
        except Exception as err:  # noqa: BLE001
            raise DemoFileError(f"{path}: its demo index is unreadable ({err}); nothing can be salvaged") from None
        info = FileInfo(source, attrs["benchmark"], attrs["suite"], int(attrs["task_id"]), attrs["instruction"],
                        False, attrs.get("image_orientation", UPRIGHT), layout,
                        kept[0][1] if kept else (), kept[0][2] if kept else 0, [k[0] for k in kept],
                        [int(t) for t in json.loads(attrs.get("failed_trials") or "[]")])
        fixed = os.path.join(tmp, "fixed.hdf5")
        writer = DemoWriter(fixed, benchmark=info.benchmark, suite=info.suite, task_id=info.task_id,
                            instruction=info.instruction, image_orientation=info.image_orientation,
                            env_args=json.loads(attrs.get("env_args") or "null"),
                            problem_name=json.loads(attrs.get("problem_info") or "{}").get("problem_name", ""),
                            bddl_file=attrs.get("bddl_file_name"),
                            render_settings=json.loads(attrs.get("render_settings") or "null"))
        with h5py.File(source, "r") as f:
            writer.append_many((_read_demo(f, source, d, info, True, False, False), d.success) for d in info.demos)

        def restore_failures(data):
            data.attrs["failed_trials"] = json.dumps(sorted(set(info.failed_trials)))

        writer._commit([restore_failures])
        os.replace(path, path + ".damaged")
        shutil.move(fixed, path)
    return {"path": path, "kept": [d.key for d in info.demos], "lost": lost, "damaged_copy": path + ".damaged"}
