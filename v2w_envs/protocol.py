"""The evaluation protocol as pure data: paper task ids, splits, regimes, step limits.

Nothing here imports a simulator, so suites, data builders and leaderboards can
reason about the protocol on any machine.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field, asdict

# LIBERO's tables live in its folder (v2w_envs/libero/paper.py); the generic helpers below still take
# them as their defaults (LIBERO was the paper's first benchmark), and the names stay importable here.
from v2w_envs.libero.paper import (  # noqa: E402,F401
    DEFAULT_SPLIT,
    DEFAULT_STEP_PROTOCOL,
    LIBERO_NATIVE_SUITE,
    LIBERO_SUITE_ALIASES,
    LIBERO_TASKS,
    LOW_DATA_DEMOS_PER_TASK,
    NOVEL_DEMOS_PER_SEEN_TASK,
    NOVEL_SPLITS,
    NUM_LIBERO_TRIALS,
    SETTLE_ACTION,
    SETTLE_STEPS,
    STEP_LIMITS,
)

REGIMES = ("low-data", "novel")


def choose(name: str, value, valid) -> None:
    """Raise a ValueError naming `value` and listing `valid` (with a suggestion)."""
    valid = list(valid)
    if value in valid:
        return
    hint = difflib.get_close_matches(str(value), [str(v) for v in valid], n=1)
    did = f" Did you mean {hint[0]!r}?" if hint else ""
    raise ValueError(f"Unknown {name} {value!r}. Valid {name}s: {', '.join(map(str, valid))}.{did}")


def check_keys(where: str, got, valid) -> None:
    """Raise a ValueError naming the keys of `got` not in `valid` (with suggestions)."""
    unknown = sorted(set(got) - set(valid))
    if unknown:
        hints = [f"{k!r} (did you mean {m[0]!r}?)" if (m := difflib.get_close_matches(k, valid, n=1)) else repr(k)
                 for k in unknown]
        raise ValueError(f"{where}: unknown keys {', '.join(hints)}. Valid keys: {', '.join(sorted(valid))}.")


def canonical_suite(suite: str) -> str:
    suite = LIBERO_SUITE_ALIASES.get(suite, suite)
    choose("suite", suite, list(LIBERO_TASKS) + list(LIBERO_SUITE_ALIASES))
    return suite


def check_split(split: str, splits=NOVEL_SPLITS) -> str:
    choose("split", split, splits)
    return split


def check_task_id(task_id, n_tasks: int = 10) -> int:
    if isinstance(task_id, bool) or not isinstance(task_id, (int,)) and not hasattr(task_id, "__index__"):
        raise ValueError(f"task_id must be an integer in 0-{n_tasks - 1}, got {task_id!r}.")
    task_id = int(task_id)
    choose("task_id", task_id, range(n_tasks))
    return task_id


@dataclass(frozen=True)
class Regime:
    """Which task ids a model may learn from, and how many demos each."""

    name: str  # "low-data" or "novel"
    split: str | None  # None for low-data
    seen_task_ids: tuple[int, ...]
    novel_task_ids: tuple[int, ...]
    demos_per_seen_task: int
    demos_per_novel_task: int = 0

    def is_novel(self, task_id: int) -> bool:
        return task_id in self.novel_task_ids

    def demo_budget(self, task_id: int) -> int:
        return self.demos_per_novel_task if self.is_novel(task_id) else self.demos_per_seen_task

    def as_dict(self) -> dict:
        return asdict(self)


def make_regime(name: str, split: str | None = None, n_tasks: int = 10,
                splits: dict[str, tuple[int, ...]] = NOVEL_SPLITS,
                demos_per_seen_task: int | None = None) -> Regime:
    choose("regime", name, REGIMES)
    all_ids = tuple(range(n_tasks))
    if name == "low-data":
        return Regime("low-data", None, all_ids, (), demos_per_seen_task or LOW_DATA_DEMOS_PER_TASK)
    split = check_split(split or DEFAULT_SPLIT, splits)
    novel = tuple(splits[split])
    return Regime("novel", split, tuple(i for i in all_ids if i not in novel), novel,
                  demos_per_seen_task or NOVEL_DEMOS_PER_SEEN_TASK, 0)


@dataclass(frozen=True)
class TaskSpec:
    """What a policy is told about the task (``env.unwrapped.task``)."""

    benchmark: str  # "libero" | "metaworld"
    suite: str
    task_id: int  # the paper's id
    native_task_id: int | str
    instruction: str
    is_novel: bool
    action_dim: int
    name: str = ""
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)
