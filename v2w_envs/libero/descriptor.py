"""LIBERO's descriptor: the paper's task ids per suite, its splits, step limits and env ids."""

from __future__ import annotations

from v2w_envs.libero import paper
from v2w_envs import protocol
from v2w_envs.benchmark import Benchmark, LeaderboardTable, by_field, total_column

# robosuite's proprioception in LIBERO's files: eef position, axis-angle orientation, two finger joints.
LIBERO_STATE_LAYOUT = (("ee_pos", 3), ("ee_ori", 3), ("gripper_states", 2))


class LiberoBenchmark(Benchmark):
    name = "libero"
    title = "LIBERO"
    envs = {
        "Vid2WAM/LiberoLowData-v0": ("v2w_envs.libero.env:LiberoEnv", {"regime": "low-data"}),
        "Vid2WAM/LiberoNovel-v0": ("v2w_envs.libero.env:LiberoEnv", {"regime": "novel"}),
    }
    suites = tuple(paper.LIBERO_TASKS)
    suite_aliases = paper.LIBERO_SUITE_ALIASES
    num_trials = default_trials = paper.NUM_LIBERO_TRIALS
    splits = paper.NOVEL_SPLITS
    default_split = paper.DEFAULT_SPLIT
    step_limits = paper.STEP_LIMITS
    default_step_protocol = paper.DEFAULT_STEP_PROTOCOL
    expert = "v2w_envs.experts.libero:LiberoExpert"
    leaderboard_table = "libero"
    # Leaderboard columns (id, header): one per suite.
    suite_columns = (("spatial", "Spatial"), ("object", "Object"), ("goal", "Goal"), ("long", "Long"))
    # The table-id prefix and title of its leaderboard tables (LIBERO-Plus reuses them with its factors).
    table_prefix = "libero"
    main_split = paper.DEFAULT_SPLIT  # the paper's main-table split; the others: the split tables

    def columns(self, *, factors: bool = True) -> list:
        """The suite columns (the success rate per task suite)."""
        return [by_field(k, h, "task_suite") for k, h in self.suite_columns]

    def leaderboard_tables(self) -> tuple[LeaderboardTable, ...]:
        """The paper's LIBERO tables: the main one (regime sections: low-data and the 8/9 split), the
        split-sensitivity and withheld-task tables (one section per split) and the ablation (low-data)."""
        p, title = self.table_prefix, self.title
        main = (*self.columns(), total_column(*(("overall", "Overall") if self.factors else ("avg", "Avg."))))
        suites_only = (*self.columns(factors=False), total_column("avg", "Avg."))
        common = dict(main_split=self.main_split, catalog=bool(self.factors),
                      reference_catalog=getattr(self, "paper_catalog", ""))
        tables = [
            LeaderboardTable(p, f"{title} ({'suite x perturbation' if self.factors else 'per suite'})", main,
                             episodes="not-withheld-only", reference=p, position=10 + self.position_offset,
                             **common),
            LeaderboardTable(f"{p}_split_sensitivity", f"{title} split sensitivity (full benchmark)", main,
                             sections="split", episodes="not-withheld-only", reference=f"{p}_split_sensitivity",
                             position=30 + 2 * self.position_offset, **common),
            LeaderboardTable(f"{p}_withheld", f"{title} withheld tasks only", suites_only, sections="split",
                             episodes="withheld", reference=f"{p}_withheld", position=31 + 2 * self.position_offset,
                             **common),
        ]
        if not self.factors:
            tables.append(LeaderboardTable("ablation", "Ablations (LIBERO, low-data regime)", suites_only,
                                           sections="", regimes=("low-data",), reference="ablation", position=70,
                                           # the package's students and the teacher policy, any label; another
                                           # policy's low-data rows are in the LIBERO table
                                           policies=("fastwam", "vid2wam", "teacher-idm")))
        return tuple(tables)

    position_offset = 0  # LIBERO-Plus's tables sit after LIBERO's

    def canonical_suite(self, suite: str) -> str:
        return protocol.canonical_suite(suite)

    def task_ids(self, suite: str) -> tuple[int, ...]:
        return tuple(range(len(paper.LIBERO_TASKS[suite])))

    def instruction(self, suite: str, task_id: int) -> str:
        return paper.LIBERO_TASKS[suite][task_id]

    def state_layout(self, state_dim: int) -> tuple[tuple[str, int], ...]:
        return LIBERO_STATE_LAYOUT if state_dim == 8 else super().state_layout(state_dim)


LIBERO = LiberoBenchmark()
