"""LIBERO's protocol as data: the paper's task ids per suite, LIBERO's suite names, the novel splits,
step limits, init states and demo budgets. Pure data (no simulator); LIBERO-Plus uses the same tasks.
"""

from __future__ import annotations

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
