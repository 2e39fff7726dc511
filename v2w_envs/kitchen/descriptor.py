"""FrankaKitchen's descriptor: the seven subtasks as one task suite, named tasks, its splits and step limit."""

from __future__ import annotations

from v2w_envs import protocol
from v2w_envs.benchmark import Benchmark, Column, LeaderboardTable, TaskUnit, total_column
from v2w_envs.kitchen import tasks as T


class KitchenBenchmark(Benchmark):
    name = T.BENCHMARK
    title = "FrankaKitchen"
    envs = {
        "Vid2WAM/KitchenLowData-v0": ("v2w_envs.kitchen.env:KitchenEnv", {"regime": "low-data"}),
        "Vid2WAM/KitchenNovel-v0": ("v2w_envs.kitchen.env:KitchenEnv", {"regime": "novel"}),
    }
    suites = (T.SUITE,)
    selectable_suites = False
    num_trials = default_trials = T.N_TRIALS
    splits = T.NOVEL_SPLITS
    default_split = T.DEFAULT_SPLIT
    step_limits = T.STEP_LIMITS
    default_step_protocol = T.DEFAULT_STEP_PROTOCOL
    expert = "v2w_envs.kitchen.expert:KitchenExpert"
    leaderboard_table = "kitchen"
    # Leaderboard column groups: the kind of motion each subtask needs.
    task_groups = T.TASK_KINDS
    group_columns = (("door", "Doors"), ("turn", "Knobs, switch"), ("carry", "Kettle"))

    def leaderboard_tables(self) -> tuple[LeaderboardTable, ...]:
        """One table: the kinds of motion (doors, knobs and switch, the kettle), seen / novel subtasks and
        overall, sectioned by regime and split. The paper reports no FrankaKitchen numbers."""
        groups = [Column(k, h, lambda row, k=k: self.task_groups.get(row["task_name"]) == k)
                  for k, h in self.group_columns]
        cols = (*groups, Column("seen", "Seen", lambda row: not row["is_novel"]),
                Column("novel", "Novel", lambda row: bool(row["is_novel"])), total_column())
        return (LeaderboardTable(
            "kitchen", "FrankaKitchen (Gymnasium-Robotics)", cols, position=91,
            caption="Success rates (%) on the seven FrankaKitchen subtasks by kind of motion and seen/novel "
                    "subtasks. The paper reports no FrankaKitchen numbers, so there are no reference rows."),)

    def task_ids(self, suite: str) -> tuple[int, ...]:
        return tuple(range(T.N_TASKS))

    def instruction(self, suite: str, task_id: int) -> str:
        return T.INSTRUCTIONS[T.SUBTASKS[task_id]]

    def task_name(self, suite: str, task_id: int) -> str:
        return T.SUBTASKS[task_id]

    def task_key(self, suite: str, task_id: int) -> str:
        return T.SUBTASKS[task_id]

    def resolve_task_ids(self, suite: str, refs) -> list[int]:
        names = [T.resolve_task(str(r)) if not isinstance(r, int) else T.SUBTASKS[r] for r in refs]
        bad = [n for n in names if n not in T.TASK_IDS]
        if bad:
            raise ValueError(f"unknown FrankaKitchen subtasks {bad}; valid: {', '.join(T.SUBTASKS)}")
        return [T.TASK_IDS[n] for n in names]

    def check_task_refs(self, where: str, tasks, task_suites) -> None:
        if isinstance(tasks, dict):
            raise ValueError(f"{where}: FrankaKitchen tasks must be 'all', 'seen', 'novel' or a list of subtasks")
        for t in tasks:
            protocol.choose("FrankaKitchen subtask", T.resolve_task(str(t)), T.SUBTASKS)

    def task_env_kwargs(self, suite: str, task_id: int) -> dict:
        return {"task": T.SUBTASKS[task_id]}

    def make_regime(self, regime: str, split: str | None = None) -> protocol.Regime:
        from v2w_envs.kitchen.env import make_kitchen_regime

        return make_kitchen_regime(regime, split)

    def task_units(self, task_suites, tasks, split: str | None, variants=None) -> list[TaskUnit]:
        novel = set(T.NOVEL_SPLIT_TASKS[split]) if split else set()
        if isinstance(tasks, list):
            picked = [T.resolve_task(str(t)) for t in tasks]
        elif tasks == "all":
            picked = list(T.SUBTASKS)
        else:
            picked = [n for n in T.SUBTASKS if (n in novel) == (tasks == "novel")]
        return [TaskUnit(T.SUITE, T.TASK_IDS[n], n, {"task": n}, n in novel) for n in picked]

    def state_layout(self, state_dim: int) -> tuple[tuple[str, int], ...]:
        if state_dim == T.STATE_DIM:
            return (("joint_pos", 7), ("gripper_states", 2))  # arm joints, finger joints
        return super().state_layout(state_dim)


KITCHEN = KitchenBenchmark()
