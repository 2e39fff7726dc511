"""The pseudo-data (distillation) buffer: one HDF5 file per rollout.

Each ``rollout_XXXXXX.h5`` holds the paper's tuple
``(o_0, instruction, z_hat (student-space future latents), a_hat, e_hat)`` plus masks:

=================  ===========================  ==========================================
dataset / attr     shape                        meaning
=================  ===========================  ==========================================
``first_frame``    uint8 (H, W, 3)              o_0 (composite agentview | wrist)
``latents``        float16 (C, Tz, h, w)        student VAE latents of the teacher rollout
``latent_mask``    uint8 (Tz,)                  1 = real generated frame
``actions``        float32 (T, A)               IDM pseudo actions, one per rollout frame
``states``         float32 (T, S)               IDM pseudo states
``action_mask``    uint8 (T,)                   1 = the IDM saw a true future frame t+d
``frames``         uint8 (T, H, W, 3), optional the rollout at the student's frame size, from
                                                which a temporal student VAE encodes windows
                                                that start anywhere in the rollout
attrs              instruction, task_id, trial, source episode, teacher name, latent stride
=================  ===========================  ==========================================

Files are written to a temp name and renamed, so a crash never leaves a partial
rollout and ``v2w distill`` resumes by skipping the indices already on disk.
"""

from __future__ import annotations

import glob
import json
import os

import h5py
import numpy as np

FIELDS = ("first_frame", "latents", "latent_mask", "actions", "states", "action_mask")
OPTIONAL_FIELDS = ("frames",)


class PseudoBuffer:
    def __init__(self, root: str):
        self.root = root
        os.makedirs(root, exist_ok=True)

    def path(self, index: int) -> str:
        return os.path.join(self.root, f"rollout_{index:06d}.h5")

    def has(self, index: int) -> bool:
        return os.path.exists(self.path(index))

    def indices(self) -> list[int]:
        return sorted(int(os.path.basename(p)[8:14]) for p in glob.glob(os.path.join(self.root, "rollout_*.h5")))

    def __len__(self) -> int:
        return len(self.indices())

    def write(self, index: int, record: dict) -> str:
        missing = [k for k in FIELDS + ("instruction",) if k not in record]
        if missing:
            raise ValueError(f"pseudo record is missing {missing}; required: {list(FIELDS) + ['instruction']}")
        tmp = self.path(index) + ".tmp"
        with h5py.File(tmp, "w") as f:
            f.create_dataset("first_frame", data=np.asarray(record["first_frame"], np.uint8))
            f.create_dataset("latents", data=np.asarray(record["latents"], np.float16), compression="gzip")
            f.create_dataset("latent_mask", data=np.asarray(record["latent_mask"], np.uint8))
            f.create_dataset("actions", data=np.asarray(record["actions"], np.float32))
            f.create_dataset("states", data=np.asarray(record["states"], np.float32))
            f.create_dataset("action_mask", data=np.asarray(record["action_mask"], np.uint8))
            if record.get("frames") is not None:
                f.create_dataset("frames", data=np.asarray(record["frames"], np.uint8), compression="gzip")
            f.attrs["instruction"] = record["instruction"]
            meta = {k: v for k, v in record.items() if k not in FIELDS + OPTIONAL_FIELDS and k != "instruction"}
            f.attrs["meta"] = json.dumps(meta, default=str)
        os.replace(tmp, self.path(index))
        return self.path(index)

    def read(self, index: int) -> dict:
        with h5py.File(self.path(index), "r") as f:
            rec = {k: f[k][()] for k in FIELDS + OPTIONAL_FIELDS if k in f}
            rec["latents"] = rec["latents"].astype(np.float32)
            rec["instruction"] = str(f.attrs["instruction"])
            rec.update(json.loads(f.attrs["meta"]))
        return rec

    def load_all(self) -> list[dict]:
        recs = [self.read(i) for i in self.indices()]
        if not recs:
            raise ValueError(f"the pseudo-data buffer at {self.root} is empty; run `v2w distill` first")
        return recs
