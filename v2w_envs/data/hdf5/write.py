"""Writing demos: :class:`DemoWriter` appends them, one atomic copy-on-write commit each."""

from __future__ import annotations

import glob
import io
import json
import os
import shutil
import sys

import numpy as np

from v2w_envs import protocol
from v2w_envs.data.episode import Episode
from v2w_envs.data.hdf5.files import FileInfo, read_attr, demo_keys, open_file, inspect
from v2w_envs.data.hdf5.layout import (EXTRA_DATASETS, FORMAT, IMAGE_DATASETS, LIBERO_STATE_LAYOUT, ROBOSUITE_RAW,
                                       UPRIGHT, DemoFileError, from_upright, state_layout_for)


def _fsync(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _lock_path(path: str) -> str:
    head, tail = os.path.split(os.path.abspath(path))
    return os.path.join(head, f".{tail}.lock")


class DemoWriter:
    """Appends demos of one task to its file, one atomic commit per demo.

    Opening an existing file validates it and checks it holds the same task, so
    a resumed recording can never mix tasks; ``attempted_trials`` tells the
    recorder what to skip. A writer holds an exclusive lock on the file (a
    ``.NAME.lock`` beside it) until :meth:`close`: a second writer of the same
    file (a concurrent ``v2w data collect``) waits, then reads what the first
    recorded and skips it, so no trial is ever recorded twice and no commit
    replaces another's.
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
        self._lock = _acquire_lock(self.path)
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
            # compared as the file stores them: JSON turns the env's tuples (kitchen's camera poses) into lists
            if render_settings is not None and self.info.render_settings != json.loads(json.dumps(render_settings)):
                raise DemoFileError(f"{self.path} holds frames rendered with "
                                    f"{self.info.render_settings or 'unrecorded settings'}; refusing to append frames "
                                    f"rendered with {render_settings}. Use another --out directory.")

    def close(self) -> None:
        """Release the file's lock (a closed writer appends nothing more)."""
        if self._lock is not None:
            self._lock.close()  # closing the descriptor releases the flock
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def attempted_trials(self) -> set[int]:
        return self.info.attempted_trials if self.info else set()

    @property
    def num_successful(self) -> int:
        return len(self.info.successful) if self.info else 0

    def _commit(self, changes) -> None:
        if self._lock is None:
            raise RuntimeError(f"DemoWriter for {self.path} is closed")
        self._commit_locked(changes)

    def _commit_locked(self, changes) -> None:
        """Apply `changes` (callables taking the ``data`` group) to a copy of the file,
        then rename the copy over it: readers see all of them or none."""
        tmp = f"{self.path}.tmp-{os.getpid()}"
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        # A failed write (disk full, ulimit -f) makes h5py print a traceback per object it frees: stderr is
        # held while HDF5 writes, passed on after a commit and dropped after a failure (one DemoFileError).
        real_stderr, held = sys.stderr, io.StringIO()
        sys.stderr = held
        failed = False
        try:
            if os.path.exists(self.path):
                shutil.copyfile(self.path, tmp)
            # One HDF5 session per change: closing flushes that demo's index entries
            # before the next demo's data, so a truncated file still lists its demos.
            for change in changes:
                with open_file(tmp, "a") as f:
                    data = f.require_group("data")
                    if read_attr(data, "vid2wam_format") is None:
                        self._write_file_attrs(data)
                    change(data)
                    data.attrs["num_demos"] = len(demo_keys(data))
                    data.attrs["total"] = int(sum(data[k]["actions"].shape[0] for k in demo_keys(data)))
            _fsync(tmp)
            os.replace(tmp, self.path)
        except (OSError, RuntimeError) as err:
            failed = True
            kept = len(self.info.demos) if self.info else 0
            reason = " ".join(str(err).split())[:200]
            raise DemoFileError(f"could not write {self.path} ({type(err).__name__}: {reason}); the file is unchanged "
                                f"({kept} demos). Free disk space or raise the file-size limit (ulimit -f), then "
                                "re-run the same command: recording resumes") from None
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
            if failed:
                import gc

                gc.collect()  # frees the failed session's HDF5 objects while their tracebacks are still held
            sys.stderr = real_stderr
            if not failed and held.getvalue():
                real_stderr.write(held.getvalue())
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
                self._check_room(ep)
                yield lambda data, ep=ep, success=success: keys.append(self._write_demo(data, ep, bool(success)))

        self._commit(changes())
        return keys

    def _check_room(self, ep: Episode) -> None:
        """Refuse a demo that cannot fit (disk space, ``ulimit -f``) before HDF5 writes any of it: an HDF5
        file whose write failed can crash the process when the library shuts down."""
        import resource

        need = sum(np.asarray(a).nbytes for a in (ep.agentview, ep.wrist, ep.states, ep.actions) if a is not None)
        need += sum(np.asarray(v).nbytes for v in ep.extras.values()) + (64 << 10)  # uncompressed, plus headers
        tmp = f"{self.path}.tmp-{os.getpid()}"
        size = os.path.getsize(tmp) if os.path.exists(tmp) else (os.path.getsize(self.path)
                                                                  if os.path.exists(self.path) else 0)
        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        free = shutil.disk_usage(os.path.dirname(os.path.abspath(self.path))).free
        room = min(limit - size if limit != resource.RLIM_INFINITY else free, free)
        if need > room:
            why = ("the file-size limit (ulimit -f)" if limit != resource.RLIM_INFINITY and limit - size < free
                   else "the free disk space")
            kept = len(self.info.demos) if self.info else 0
            raise DemoFileError(f"could not write {self.path}: the next demo needs up to {need / 1e6:.1f} MB but "
                                f"{why} leaves {max(room, 0) / 1e6:.1f} MB; the file is unchanged ({kept} demos). "
                                "Free disk space or raise the file-size limit (ulimit -f), then re-run the same "
                                "command: recording resumes")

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
        stored = json.loads(read_attr(data, "state_layout", "null") or "null")
        if stored is None:
            data.attrs["state_layout"] = json.dumps(layout)
        elif tuple(map(tuple, stored)) != tuple(layout):
            raise ValueError(f"state layout {layout} differs from the file's {stored}")
        keys = demo_keys(data)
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
            failed = set(json.loads(read_attr(data, "failed_trials", "[]")))
            failed.add(int(trial))
            data.attrs["failed_trials"] = json.dumps(sorted(failed))

        self._commit([change])

    def set_failed_trials(self, trials) -> None:
        """Replace the file's list of failed trials (``v2w data repair`` restores it)."""

        def change(data):
            data.attrs["failed_trials"] = json.dumps(sorted({int(t) for t in trials}))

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
    with writer:
        writer.append_many((ep, bool(ep.meta.get("success", True))) for ep in episodes)
    return writer.info




def _acquire_lock(path: str):
    """An exclusive ``flock`` on ``path``'s lock file, waiting (with one message) while another writer holds it."""
    import fcntl
    import sys

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    f = open(_lock_path(path), "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        print(f"{path}: waiting for {holder}, which is writing this file; its trials will be skipped",
              file=sys.stderr, flush=True)
        fcntl.flock(f, fcntl.LOCK_EX)
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()}\n")
    f.flush()
    return f
