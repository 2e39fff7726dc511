"""Meta-World's descriptor: MT50 as one task suite, named tasks, its own splits and step limit."""

from __future__ import annotations

from v2w_envs import protocol
from v2w_envs.benchmark import Benchmark, Column, LeaderboardTable, TaskUnit, total_column
from v2w_envs.metaworld import tasks as T


class MetaWorldBenchmark(Benchmark):
    name = "metaworld"
    title = "Meta-World"
    envs = {
        "Vid2WAM/MetaWorldLowData-v0": ("v2w_envs.metaworld.env:MetaWorldEnv", {"regime": "low-data"}),
        "Vid2WAM/MetaWorldNovel-v0": ("v2w_envs.metaworld.env:MetaWorldEnv", {"regime": "novel"}),
    }
    suites = (T.SUITE,)
    selectable_suites = False
    num_trials = T.N_TRIALS
    default_trials = protocol.NUM_LIBERO_TRIALS  # a suite's default: 50 trials, as for LIBERO
    splits = T.NOVEL_SPLITS
    default_split = T.DEFAULT_SPLIT
    step_limits = T.STEP_LIMITS
    default_step_protocol = T.DEFAULT_STEP_PROTOCOL
    expert = "v2w_envs.experts.metaworld:MetaWorldExpert"
    leaderboard_table = "metaworld"
    # Leaderboard columns: Seo et al.'s difficulty buckets (task_groups), seen/novel, overall.
    task_groups = T.TASK_DIFFICULTY
    leaderboard_columns = (("easy", "Easy"), ("medium", "Medium"), ("hard", "Hard"), ("very_hard", "Very hard"),
                           ("seen", "Seen"), ("novel", "Novel"), ("overall", "Overall"))

    def leaderboard_tables(self) -> tuple[LeaderboardTable, ...]:
        """One table: Seo et al.'s difficulty buckets, seen / novel tasks and overall, sectioned by regime
        and split. The paper reports no Meta-World numbers, so it has no reference rows."""
        groups = [Column(k, h, lambda row, k=k: self.task_groups.get(row["task_name"]) == k)
                  for k, h in self.leaderboard_columns if k not in ("seen", "novel", "overall")]
        cols = (*groups, Column("seen", "Seen", lambda row: not row["is_novel"]),
                Column("novel", "Novel", lambda row: bool(row["is_novel"])), total_column())
        return (LeaderboardTable(
            "metaworld", "Meta-World (MT50)", cols, position=90,
            caption="Success rates (%) on Meta-World by difficulty bucket (Seo et al. 2022) and seen/novel tasks. "
                    "The paper reports no Meta-World numbers, so there are no reference rows."),)

    def task_ids(self, suite: str) -> tuple[int, ...]:
        return tuple(range(T.N_TASKS))

    def instruction(self, suite: str, task_id: int) -> str:
        return T.INSTRUCTIONS[T.MT50_TASKS[task_id]]

    def task_name(self, suite: str, task_id: int) -> str:
        return T.MT50_TASKS[task_id]

    def task_key(self, suite: str, task_id: int) -> str:
        return T.MT50_TASKS[task_id]

    def resolve_task_ids(self, suite: str, refs) -> list[int]:
        bad = [n for n in refs if n not in T.TASK_IDS]
        if bad:
            raise ValueError(f"unknown Meta-World tasks {bad}; valid: {', '.join(T.TASK_IDS)}")
        return [T.TASK_IDS[n] for n in refs]

    def check_task_refs(self, where: str, tasks, task_suites) -> None:
        if isinstance(tasks, dict):
            raise ValueError(f"{where}: Meta-World tasks must be 'all' or a list of task names")
        for t in tasks:
            protocol.choose("Meta-World task", T.resolve_task(str(t)), T.MT50_TASKS)

    def task_env_kwargs(self, suite: str, task_id: int) -> dict:
        return {"task": T.MT50_TASKS[task_id]}

    def make_regime(self, regime: str, split: str | None = None) -> protocol.Regime:
        from v2w_envs.metaworld.env import make_metaworld_regime

        return make_metaworld_regime(regime, split)

    def task_units(self, task_suites, tasks, split: str | None, variants=None) -> list[TaskUnit]:
        novel = set(T.NOVEL_SPLIT_TASKS[split]) if split else set()
        names = list(T.MT50_TASKS)
        if isinstance(tasks, list):
            picked = [T.resolve_task(str(t)) for t in tasks]
        elif tasks == "all":
            picked = names
        else:
            picked = [n for n in names if (n in novel) == (tasks == "novel")]
        return [TaskUnit(T.SUITE, T.TASK_IDS[n], n, {"task": n}, n in novel) for n in picked]

    def state_layout(self, state_dim: int) -> tuple[tuple[str, int], ...]:
        if state_dim == T.STATE_DIM:
            return (("ee_pos", 3), ("gripper_states", 1))  # hand position, gripper opening
        return super().state_layout(state_dim)


METAWORLD = MetaWorldBenchmark()
