"""FrankaKitchen protocol as pure data: subtasks, instructions, novel splits, trials, limits.

Nothing here imports Gymnasium-Robotics or MuJoCo.

Tasks
    ``task_id`` indexes :data:`SUBTASKS`, the seven subtasks of Gymnasium-Robotics'
    ``FrankaKitchen-v1`` (its ``tasks_to_complete`` names). A task is one subtask:
    the episode succeeds (``is_success``, ``terminated``) the first step that
    subtask's joints are within Gymnasium-Robotics' ``BONUS_THRESH`` (0.3, the
    Euclidean norm over the subtask's goal entries) of their goal.

Trials
    Trial ``k`` adds seeded uniform noise to the initial state (``INIT_NOISE``: the
    seven arm joints and the kettle's x, y) from ``np.random.default_rng((TRIAL_SEED, k))``
    and seeds Gymnasium-Robotics' own observation and control noise with
    ``TRIAL_SEED * 1000 + k``, so an episode is a function of (task, trial, actions).
"""

from __future__ import annotations

BENCHMARK = "kitchen"
SUITE = "kitchen"

# task_id -> (Gymnasium-Robotics subtask, instruction)
_TASKS: tuple[tuple[str, str], ...] = (
    ("microwave", "open the microwave door"),
    ("kettle", "move the kettle to the top left burner"),
    ("light switch", "turn on the light switch"),
    ("slide cabinet", "slide the cabinet door open"),
    ("hinge cabinet", "open the hinged cabinet door"),
    ("bottom burner", "turn the knob of the bottom burner"),
    ("top burner", "turn the knob of the top burner"),
)
SUBTASKS: tuple[str, ...] = tuple(name for name, _ in _TASKS)
INSTRUCTIONS: dict[str, str] = dict(_TASKS)
TASK_IDS: dict[str, int] = {name: i for i, name in enumerate(SUBTASKS)}
N_TASKS = len(SUBTASKS)

# The kind of motion each subtask needs (the leaderboard's column groups).
TASK_KINDS: dict[str, str] = {
    "microwave": "door", "slide cabinet": "door", "hinge cabinet": "door",
    "light switch": "turn", "bottom burner": "turn", "top burner": "turn",
    "kettle": "carry",
}

# Novel-task splits: the subtasks withheld from training (documented in the README).
NOVEL_SPLIT_TASKS: dict[str, tuple[str, ...]] = {
    # Each withheld subtask has a seen sibling on the same kind of joint (bottom burner,
    # microwave door): only the instruction and the place are new.
    "siblings": ("top burner", "hinge cabinet"),
    # Every hinged door withheld: the motion itself (a swing about a vertical axis) is new.
    "hinges": ("microwave", "hinge cabinet"),
    # The only pick-and-place withheld: no seen subtask lifts anything.
    "kettle": ("kettle",),
}
NOVEL_SPLITS: dict[str, tuple[int, ...]] = {
    split: tuple(sorted(TASK_IDS[t] for t in names)) for split, names in NOVEL_SPLIT_TASKS.items()
}
DEFAULT_SPLIT = "siblings"

N_TRIALS = 50
TRIAL_SEED = 7
# Uniform half-widths of the per-trial initial noise.
INIT_NOISE = {"arm_joints": 0.05, "kettle_xy": 0.01}  # rad, m

# Max policy steps per episode (12.5 Hz control: 200 steps = 16 s).
STEP_LIMITS: dict[str, int] = {"kitchen": 200}
DEFAULT_STEP_PROTOCOL = "kitchen"

ACTION_DIM = 9  # joint velocities of the 7 arm joints and the 2 fingers, in [-1, 1]
ACTION_SCALE = 2.0  # rad/s (m/s for the fingers) per unit of action (Gymnasium-Robotics' act_rng)
STATE_DIM = 9  # the 9 robot joint positions Gymnasium-Robotics observes (with its sensor noise)


def resolve_task(name) -> str:
    """A subtask name from a name or an underscore/dash spelling of it ("light_switch")."""
    if isinstance(name, str) and name not in TASK_IDS:
        spaced = name.replace("_", " ").replace("-", " ")
        if spaced in TASK_IDS:
            return spaced
    return name
