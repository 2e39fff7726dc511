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

Modules, one per seam: :mod:`.layout` (names, cameras, orientations, state
layouts), :mod:`.official` (official LIBERO files), :mod:`.files` (metadata and
structure checks), :mod:`.read`, :mod:`.write` (atomic appends),
:mod:`.importing` and :mod:`.repair`. Everything is importable from here.

Integrity: every dataset is written with HDF5's fletcher32 checksum, and demos
are appended copy-on-write (the file is copied, the demo added to the copy, the
copy renamed over the original), so a killed writer never leaves a half-written
file behind. A file that was truncated or damaged afterwards gives a
:class:`DemoFileError` that names the file and the first damaged demo.
"""

from v2w_envs.data.hdf5.files import DemoInfo, FileInfo, inspect, verify
from v2w_envs.data.hdf5.importing import import_files
from v2w_envs.data.hdf5.layout import (CONSUMER_FACING, EXTRA_DATASETS, FILE_SUFFIX, FORMAT, IMAGE_DATASETS,
                                       LIBERO_STATE_LAYOUT, OPENCV, ORIENTATIONS, ROBOSUITE_RAW, UPRIGHT,
                                       DemoFileError, demo_file_name, demo_path, find_files, from_upright,
                                       state_layout_for, to_upright)
from v2w_envs.data.hdf5.official import resolve_libero_instruction
from v2w_envs.data.hdf5.read import H5Frames, close_handles, read_demo, read_episodes
from v2w_envs.data.hdf5.repair import repair
from v2w_envs.data.hdf5.write import DemoWriter, write_episodes

__all__ = [
    "CONSUMER_FACING", "EXTRA_DATASETS", "FILE_SUFFIX", "FORMAT", "IMAGE_DATASETS", "LIBERO_STATE_LAYOUT", "OPENCV",
    "ORIENTATIONS", "ROBOSUITE_RAW", "UPRIGHT", "DemoFileError", "DemoInfo", "DemoWriter", "FileInfo", "H5Frames",
    "close_handles", "demo_file_name", "demo_path", "find_files", "from_upright", "import_files", "inspect",
    "read_demo", "read_episodes", "repair", "resolve_libero_instruction", "state_layout_for", "to_upright",
    "verify", "write_episodes",
]
