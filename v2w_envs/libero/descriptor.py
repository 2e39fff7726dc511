"""LIBERO's descriptor: the paper's task ids per suite, its splits, step limits and env ids."""

from __future__ import annotations

from v2w_envs import protocol
from v2w_envs.benchmark import Benchmark

# robosuite's proprioception in LIBERO's files: eef position, axis-angle orientation, two finger joints.
LIBERO_STATE_LAYOUT = (("ee_pos", 3), ("ee_ori", 3), ("gripper_states", 2))


class LiberoBenchmark(Benchmark):
    name = "libero"
    title = "LIBERO"
    envs = {
        "Vid2WAM/LiberoLowData-v0": ("v2w_envs.libero.env:LiberoEnv", {"regime": "low-data"}),
        "Vid2WAM/LiberoNovel-v0": ("v2w_envs.libero.env:LiberoEnv", {"regime": "novel"}),
    }
    suites = tuple(protocol.LIBERO_TASKS)
    suite_aliases = protocol.LIBERO_SUITE_ALIASES
    num_trials = default_trials = protocol.NUM_LIBERO_TRIALS
    splits = protocol.NOVEL_SPLITS
    default_split = protocol.DEFAULT_SPLIT
    step_limits = protocol.STEP_LIMITS
    default_step_protocol = protocol.DEFAULT_STEP_PROTOCOL
    expert = "v2w_envs.experts.libero:LiberoExpert"
    leaderboard_table = "libero"
    # Leaderboard columns (id, header): one per suite.
    suite_columns = (("spatial", "Spatial"), ("object", "Object"), ("goal", "Goal"), ("long", "Long"))

    def canonical_suite(self, suite: str) -> str:
        return protocol.canonical_suite(suite)

    def task_ids(self, suite: str) -> tuple[int, ...]:
        return tuple(range(len(protocol.LIBERO_TASKS[suite])))

    def instruction(self, suite: str, task_id: int) -> str:
        return protocol.LIBERO_TASKS[suite][task_id]

    def state_layout(self, state_dim: int) -> tuple[tuple[str, int], ...]:
        return LIBERO_STATE_LAYOUT if state_dim == 8 else super().state_layout(state_dim)


LIBERO = LiberoBenchmark()
