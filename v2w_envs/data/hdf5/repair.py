"""``v2w data repair``: keep the intact demos of a damaged file."""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile

from v2w_envs.data.hdf5.files import DemoInfo, FileInfo, read_attr, check_demo, demo_keys, json_attr, read_all
from v2w_envs.data.hdf5.layout import LIBERO_STATE_LAYOUT, UPRIGHT, DemoFileError
from v2w_envs.data.hdf5.read import read_demo_group
from v2w_envs.data.hdf5.write import DemoWriter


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
                if read_attr(data, "vid2wam_format") is None:
                    raise DemoFileError(f"{path}: an official LIBERO file; restore it instead of repairing it")
                attrs = {k: read_attr(data, k) for k in data.attrs}
                layout = tuple((str(k), int(d)) for k, d in (json_attr(data, "state_layout", None)
                                                              or LIBERO_STATE_LAYOUT))
                kept, lost = [], []
                for key in demo_keys(data):
                    try:
                        length, shape, adim = check_demo(path, key, data[key], layout, attrs["benchmark"])
                        read_all(data[key])
                        d = data[key]
                        kept.append((DemoInfo(key, length, int(read_attr(d, "trial", -1)),
                                              bool(read_attr(d, "success", True))), shape, adim))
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
        with writer, h5py.File(source, "r") as f:
            writer.append_many((read_demo_group(f, source, d, info, True, False, False), d.success) for d in info.demos)
            writer.set_failed_trials(info.failed_trials)
        os.replace(path, path + ".damaged")
        shutil.move(fixed, path)
    return {"path": path, "kept": [d.key for d in info.demos], "lost": lost, "damaged_copy": path + ".damaged"}
