"""Language factor: the instruction replaced by a rewrite from a shipped, reviewed table.

``language_rewrites.yaml`` holds, for each of the 40 tasks, rewrites of three
kinds ordered by distance from the original wording. Unit strength ``s`` picks
the kind: ``s <= 0.4`` synonym, ``s <= 0.6`` paraphrase, else added context;
the variant's seed picks the rewrite within the kind.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import yaml

from v2w_envs.libero import paper

TABLE_PATH = Path(__file__).with_name("language_rewrites.yaml")
KINDS = ("synonym", "paraphrase", "context")


@functools.lru_cache(maxsize=1)
def table() -> dict:
    data = yaml.safe_load(TABLE_PATH.read_text())
    for suite, tasks in paper.LIBERO_TASKS.items():
        for instruction in tasks:
            entry = data.get(suite, {}).get(instruction)
            if not entry or any(not entry.get(k) for k in KINDS):
                raise ValueError(f"{TABLE_PATH}: task {suite!r} {instruction!r} lacks rewrites of kinds {list(KINDS)}")
    return data


def kind_for(strength: float) -> str:
    s = float(strength)
    return "synonym" if s <= 0.4 + 1e-9 else "paraphrase" if s <= 0.6 + 1e-9 else "context"


def rewrite(suite: str, instruction: str, seed: int, strength: float) -> tuple[str, dict]:
    """The rewritten instruction and what was chosen."""
    kind = kind_for(strength)
    options = table()[suite][instruction][kind]
    idx = int(np.random.default_rng([seed, 3]).integers(len(options)))
    return options[idx], {"kind": kind, "index": idx}
