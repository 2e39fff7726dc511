"""The evaluation protocol as pure data: paper task ids, splits, regimes, step limits.

Nothing here imports a simulator, so suites, data builders and leaderboards can
reason about the protocol on any machine.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field, asdict

# --------------------------------------------------------------------------
# LIBERO task ids: the paper's suite-local "Task-ID Mapping" tables
# (Appendix, Sensitivity to Novel-Task Selection). They are NOT LIBERO's native
# order; the env maps them to native tasks by instruction text.
LIBERO_TASKS: dict[str, tuple[str, ...]] = {
    "spatial": (
        "pick up the black bowl between the plate and the ramekin and place it on the plate",
        "pick up the black bowl from table center and place it on the plate",
        "pick up the black bowl in the top drawer of the wooden cabinet and place it on the plate",
        "pick up the black bowl next to the cookie box and place it on the plate",
        "pick up the black bowl next to the plate and place it on the plate",
        "pick up the black bowl next to the ramekin and place it on the plate",
        "pick up the black bowl on the cookie box and place it on the plate",
        "pick up the black bowl on the ramekin and place it on the plate",
        "pick up the black bowl on the stove and place it on the plate",
        "pick up the black bowl on the wooden cabinet and place it on the plate",
    ),
    "object": (
        "pick up the alphabet soup and place it in the basket",
        "pick up the bbq sauce and place it in the basket",
        "pick up the butter and place it in the basket",
        "pick up the chocolate pudding and place it in the basket",
        "pick up the cream cheese and place it in the basket",
        "pick up the ketchup and place it in the basket",
        "pick up the milk and place it in the basket",
        "pick up the orange juice and place it in the basket",
        "pick up the salad dressing and place it in the basket",
        "pick up the tomato sauce and place it in the basket",
    ),
    "goal": (
        "open the middle drawer of the cabinet",
        "open the top drawer and put the bowl inside",
        "push the plate to the front of the stove",
        "put the bowl on the plate",
        "put the bowl on the stove",
        "put the bowl on top of the cabinet",
        "put the cream cheese in the bowl",
        "put the wine bottle on the rack",
        "put the wine bottle on top of the cabinet",
        "turn on the stove",
    ),
    "long": (
        "turn on the stove and put the moka pot on it",
        "put the black bowl in the bottom drawer of the cabinet and close it",
        "put the yellow and white mug in the microwave and close it",
        "put both moka pots on the stove",
        "put both the alphabet soup and the cream cheese box in the basket",
        "put both the alphabet soup and the tomato sauce in the basket",
        "put both the cream cheese box and the butter in the basket",
        "put the white mug on the left plate and put the yellow and white mug on the right plate",
        "put the white mug on the plate and put the chocolate pudding to the right of the plate",
        "pick up the book and place it in the back compartment of the caddy",
    ),
}

# Names LIBERO itself uses for the suites, accepted as aliases.
LIBERO_SUITE_ALIASES = {
    "libero_spatial": "spatial",
    "libero_object": "object",
    "libero_goal": "goal",
    "libero_10": "long",
    "libero_long": "long",
}
LIBERO_NATIVE_SUITE = {"spatial": "libero_spatial", "object": "libero_object",
                       "goal": "libero_goal", "long": "libero_10"}

# The paper's three novel splits: the listed ids are withheld in every suite.
NOVEL_SPLITS: dict[str, tuple[int, ...]] = {"0/1": (0, 1), "3/6": (3, 6), "8/9": (8, 9)}
DEFAULT_SPLIT = "8/9"

# Max policy steps, settle steps not counted. "openvla" is the OpenVLA/openpi
# protocol (the default); "lerobot" differs only in spatial (280).
STEP_LIMITS: dict[str, dict[str, int]] = {
    "openvla": {"spatial": 220, "object": 280, "goal": 300, "long": 520},
    "lerobot": {"spatial": 280, "object": 280, "goal": 300, "long": 520},
}
DEFAULT_STEP_PROTOCOL = "openvla"

# No-op steps after set_init_state so objects dropped into place come to rest
# (num_steps_wait=10 in OpenVLA, openpi and LeRobot).
SETTLE_STEPS = 10
SETTLE_ACTION = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)  # gripper open

NUM_LIBERO_TRIALS = 50  # official init states per task
LOW_DATA_DEMOS_PER_TASK = 10
# The paper's novel regime uses "all" demonstrations of seen tasks
# (1,366 for 32 tasks); our own collector records this many per seen task.
NOVEL_DEMOS_PER_SEEN_TASK = 50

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
