"""What a teacher checkpoint was trained on, and the guard that keeps withheld tasks out of it.

Every ``v2w train teacher`` run writes ``trained_on`` into the checkpoint's ``teacher_config.json``:
the benchmark, suite and task ids of every trajectory that reached its weights, including those of
the checkpoint it started from (``--init-from``, e.g. the task-agnostic pretraining). A checkpoint
whose list meets the tasks a regime withholds cannot be used to fine-tune or distil in that regime:
:func:`refuse_leak` raises :class:`~v2w_envs.data.builder.LeakError` naming the tasks.
"""

from __future__ import annotations

import json
import os

from v2w_envs.data.builder import LeakError


def tasks_of(episodes) -> list[dict]:
    """``trained_on`` entries of a list of episodes: one per (benchmark, suite), task ids sorted."""
    groups: dict[tuple[str, str], set[int]] = {}
    for e in episodes:
        groups.setdefault((str(e.benchmark), str(e.suite)), set()).add(int(e.task_id))
    return [{"benchmark": b, "suite": s, "task_ids": sorted(ids)} for (b, s), ids in sorted(groups.items())]


def merge(*lists: list[dict]) -> list[dict]:
    """The union of several ``trained_on`` lists."""
    groups: dict[tuple[str, str], set[int]] = {}
    for entries in lists:
        for g in entries or []:
            groups.setdefault((g["benchmark"], g["suite"]), set()).update(int(t) for t in g["task_ids"])
    return [{"benchmark": b, "suite": s, "task_ids": sorted(ids)} for (b, s), ids in sorted(groups.items())]


def read_trained_on(checkpoint: str) -> list[dict] | None:
    """``trained_on`` of a teacher checkpoint folder (``None``: written before the field existed)."""
    from v2w_policies.models.teacher import checkpoint_dir

    with open(os.path.join(checkpoint_dir(checkpoint), "teacher_config.json")) as f:
        return json.load(f).get("trained_on")


def refuse_leak(trained_on: list[dict] | None, benchmark: str, suite: str, withheld, what: str) -> None:
    """:class:`LeakError` if ``trained_on`` holds any of ``withheld`` (task ids of ``benchmark/suite``)."""
    withheld = {int(t) for t in withheld}
    if not withheld or trained_on is None:
        return
    hit = sorted({t for g in trained_on if (g["benchmark"], g["suite"]) == (benchmark, suite)
                  for t in g["task_ids"]} & withheld)
    if hit:
        raise LeakError(f"{what} was trained on task(s) {hit} of {benchmark}/{suite}, which this regime withholds "
                        f"(withheld: {sorted(withheld)}); use a checkpoint trained without them")
