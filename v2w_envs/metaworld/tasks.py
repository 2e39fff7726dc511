"""Meta-World protocol as pure data: task order, instructions, novel splits, trials.

Nothing here imports Meta-World or MuJoCo, so suites and dataset builders can
reason about the protocol on any machine.

Task ids
    ``task_id`` is the index into :data:`MT50_TASKS`, which is Meta-World's own
    MT50 order (``metaworld.MT50().train_classes`` in metaworld 3.1.1, i.e.
    ``metaworld.env_dict.ALL_V3_ENVIRONMENTS``). It is *not* alphabetical
    (``hand-insert-v3`` comes before the drawer tasks, for instance).

Trials
    Trial ``k`` of a task is ``metaworld.MT1(name, seed=TRIAL_SEED).train_tasks[k]``:
    Meta-World's own sampler (with its rejection loops) draws the object and goal
    positions, so the variations are exactly those of the MT1 benchmark at that seed.
"""

from __future__ import annotations

# Meta-World's MT50 order (task_id -> Meta-World name) with our instruction for each.
_TASKS: tuple[tuple[str, str], ...] = (
    ("assembly-v3", "pick up the nut and put it onto the peg"),
    ("basketball-v3", "pick up the ball and dunk it into the basket"),
    ("bin-picking-v3", "pick up the cube and move it into the other bin"),
    ("box-close-v3", "pick up the lid and put it on the box"),
    ("button-press-topdown-v3", "press the button from the top"),
    ("button-press-topdown-wall-v3", "press the button behind the wall from the top"),
    ("button-press-v3", "press the button from the front"),
    ("button-press-wall-v3", "reach past the wall and press the button from the front"),
    ("coffee-button-v3", "press the button on the coffee machine"),
    ("coffee-pull-v3", "pull the mug away from the coffee machine"),
    ("coffee-push-v3", "push the mug under the coffee machine"),
    ("dial-turn-v3", "turn the dial"),
    ("disassemble-v3", "pick the nut up off the peg"),
    ("door-close-v3", "close the door"),
    ("door-lock-v3", "lock the door by turning the lock down"),
    ("door-open-v3", "open the door"),
    ("door-unlock-v3", "unlock the door by turning the lock"),
    ("hand-insert-v3", "put the gripper into the hole in the table"),
    ("drawer-close-v3", "close the drawer"),
    ("drawer-open-v3", "open the drawer"),
    ("faucet-open-v3", "turn the faucet handle to open the faucet"),
    ("faucet-close-v3", "turn the faucet handle to close the faucet"),
    ("hammer-v3", "pick up the hammer and hammer the nail into the wall"),
    ("handle-press-side-v3", "press the handle down from the side"),
    ("handle-press-v3", "press the handle down"),
    ("handle-pull-side-v3", "pull the handle up from the side"),
    ("handle-pull-v3", "pull the handle up"),
    ("lever-pull-v3", "pull the lever up"),
    ("pick-place-wall-v3", "pick up the puck and place it on the goal behind the wall"),
    ("pick-out-of-hole-v3", "pick the puck up out of the hole"),
    ("pick-place-v3", "pick up the puck and place it on the goal"),
    ("plate-slide-v3", "slide the plate into the cabinet"),
    ("plate-slide-side-v3", "slide the plate sideways into the cabinet"),
    ("plate-slide-back-v3", "slide the plate back out of the cabinet"),
    ("plate-slide-back-side-v3", "slide the plate sideways out of the cabinet"),
    ("peg-insert-side-v3", "pick up the peg and insert it into the hole from the side"),
    ("peg-unplug-side-v3", "pull the peg out of the hole sideways"),
    ("soccer-v3", "push the ball into the goal"),
    ("stick-push-v3", "pick up the stick and use it to push the bottle to the goal"),
    ("stick-pull-v3", "pick up the stick and use it to pull the bottle to the goal"),
    ("push-v3", "push the puck to the goal"),
    ("push-wall-v3", "push the puck around the wall to the goal"),
    ("push-back-v3", "pull the puck back toward the robot to the goal"),
    ("reach-v3", "move the gripper to the goal"),
    ("reach-wall-v3", "move the gripper over the wall to the goal"),
    ("shelf-place-v3", "pick up the block and place it on the shelf"),
    ("sweep-into-v3", "sweep the puck into the hole"),
    ("sweep-v3", "sweep the puck off the edge of the table"),
    ("window-open-v3", "slide the window open"),
    ("window-close-v3", "slide the window closed"),
)

SUITE = "mt50"
MT50_TASKS: tuple[str, ...] = tuple(name for name, _ in _TASKS)
INSTRUCTIONS: dict[str, str] = dict(_TASKS)
TASK_IDS: dict[str, int] = {name: i for i, name in enumerate(MT50_TASKS)}
N_TASKS = len(MT50_TASKS)

# Difficulty buckets of Seo et al. 2022 ("Masked World Models"), the ones LeRobot's
# Meta-World config groups tasks by (easy 28, medium 11, hard 6, very hard 5).
DIFFICULTY: dict[str, tuple[str, ...]] = {
    "medium": ("basketball-v3", "bin-picking-v3", "box-close-v3", "coffee-pull-v3",
               "coffee-push-v3", "hammer-v3", "peg-insert-side-v3", "push-wall-v3",
               "soccer-v3", "sweep-v3", "sweep-into-v3"),
    "hard": ("assembly-v3", "hand-insert-v3", "pick-out-of-hole-v3", "pick-place-v3",
             "push-v3", "push-back-v3"),
    "very_hard": ("shelf-place-v3", "disassemble-v3", "stick-pull-v3", "stick-push-v3",
                  "pick-place-wall-v3"),
}
DIFFICULTY["easy"] = tuple(t for t in MT50_TASKS
                           if not any(t in v for v in DIFFICULTY.values()))
TASK_DIFFICULTY: dict[str, str] = {t: d for d, ts in DIFFICULTY.items() for t in ts}

# Novel-task splits: the Meta-World names withheld from training in each split.
NOVEL_SPLIT_TASKS: dict[str, tuple[str, ...]] = {
    # Meta-World's own ML45 held-out test tasks (ML45_V3["test"]): the standard
    # "unseen task" benchmark, so results compare with the meta-RL literature.
    "ml45": ("bin-picking-v3", "box-close-v3", "hand-insert-v3", "door-lock-v3",
             "door-unlock-v3"),
    # Meta-World's ML10 test tasks, held out of all 50 here: every one has a close
    # relative among the seen tasks (drawer-close, door-open, pick-place, sweep,
    # handle-pull), so it measures transfer to new goals on familiar objects.
    "ml10": ("drawer-open-v3", "door-close-v3", "shelf-place-v3", "sweep-into-v3",
             "lever-pull-v3"),
    # Opposite-direction siblings: each withheld task's mirror (same object and
    # scene, reversed or re-routed motion) stays seen, so only the language and the
    # motion are new. Tests whether the instruction, not the scene, drives behaviour.
    "siblings": ("faucet-close-v3", "window-close-v3", "plate-slide-back-side-v3",
                 "handle-pull-side-v3", "button-press-topdown-wall-v3"),
    # The five "very hard" tasks (multi-stage grasp and tool use) held out: the
    # hardest generalisation, with no demonstration of any long-horizon tool task.
    "very-hard": DIFFICULTY["very_hard"],
}
NOVEL_SPLITS: dict[str, tuple[int, ...]] = {
    split: tuple(sorted(TASK_IDS[t] for t in names)) for split, names in NOVEL_SPLIT_TASKS.items()
}
DEFAULT_SPLIT = "ml45"

# Trials: fixed task variations per task (see module docstring).
N_TRIALS = 50  # Meta-World's _N_GOALS: MT1 makes exactly 50 per task
TRIAL_SEED = 7  # the evaluation seed OpenVLA/openpi use for LIBERO

# Max policy steps per episode. Meta-World's own horizon is max_path_length=500.
STEP_LIMITS: dict[str, int] = {"metaworld": 500}
DEFAULT_STEP_PROTOCOL = "metaworld"

ACTION_DIM = 4  # dx, dy, dz (mocap deltas, scaled by 1/100 m), gripper effort (+1 close)
STATE_DIM = 4  # hand xyz + normalised gripper opening (first 4 Meta-World obs entries)


def resolve_task(name: str) -> str:
    """Meta-World name from ``name``; the ``-v3`` suffix may be omitted."""
    if isinstance(name, str) and name not in TASK_IDS and f"{name}-v3" in TASK_IDS:
        return f"{name}-v3"
    return name
