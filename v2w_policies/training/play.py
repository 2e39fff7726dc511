"""Play data for the IDM: cheap action-labelled rollouts in the *seen* tasks' scenes.

An IDM trained on a handful of expert demos per task can learn "this scene at this phase of the
task -> this action" instead of reading the motion between its frames; on a withheld task (new
motion in a seen scene) that shortcut gives the seen tasks' average action. Play rollouts break the
shortcut: the scripted expert of a seen task with Gaussian noise on its motion command (held for a
few steps, so the frames show it), and now and then a stretch of one uniformly random motion (the
gripper stays the expert's), so the same scene and phase come with many motions.
Every step's label is the action the env executed (clipped to the action box).

Never a withheld task: :func:`play_episodes` takes its task list from the regime dataset's
``seen_task_ids`` and raises :class:`~v2w_envs.data.builder.LeakError` when asked for a task the
regime withholds, so no withheld-task trajectory can enter this path. The init states are
official trials from ``trial_start`` on (by default past the ones the demos use).

``other_tasks`` adds play in the scenes of the benchmark's tasks *outside* the study (neither seen
nor in the study's split; ``"all"`` = every such task the regime does not withhold, or a list of
task names / ids): the paper's IDM "can be trained using task-agnostic interaction data collected
with the same robot embodiment", and four seen scenes are few enough for an IDM to recall them
instead of reading the motion. Every task the regime withholds (all of its split, not only the
study's withheld tasks) raises :class:`LeakError` there too.

Config (``idm.play``; ``episodes_per_task: 0`` or no ``play`` key = off)::

    play: {episodes_per_task: 10, noise: 0.3, hold: 5, random_prob: 0.05, random_len: 10,
           max_steps: 80, trial_start: 20, seed: 0, other_tasks: [], episodes_per_other_task: 5}
"""

from __future__ import annotations

import os

import numpy as np

from v2w_envs.data.builder import LeakError
from v2w_policies.configs.schema import PlayConfig, defaults_of
from v2w_envs.data.episode import Episode

DEFAULTS = defaults_of(PlayConfig)  # the schema holds the keys, their docs and defaults


def play_config(cfg_idm: dict) -> dict:
    """``idm.play`` with the defaults filled in and checked (``episodes_per_task`` 0 = no play data)."""
    given = cfg_idm.get("play") or {}
    unknown = sorted(set(given) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown idm.play key(s) {unknown}; valid: {', '.join(DEFAULTS)}")
    p = {**DEFAULTS, **given}
    for k in ("episodes_per_task", "hold", "random_len", "max_steps", "trial_start", "seed",
              "episodes_per_other_task"):
        if isinstance(p[k], bool) or not isinstance(p[k], int) or p[k] < 0:
            raise ValueError(f"idm.play.{k} must be a non-negative integer, got {p[k]!r}")
    if p["max_steps"] < 2 or p["random_len"] < 1 or p["hold"] < 1:
        raise ValueError("idm.play.max_steps must be >= 2, idm.play.random_len and idm.play.hold >= 1")
    if not float(p["noise"]) >= 0:
        raise ValueError(f"idm.play.noise must be >= 0, got {p['noise']!r}")
    if not 0.0 <= float(p["random_prob"]) <= 1.0:
        raise ValueError(f"idm.play.random_prob must be in [0, 1], got {p['random_prob']!r}")
    other = p["other_tasks"]
    if not (other == "all" or (isinstance(other, (list, tuple)) and all(isinstance(t, (str, int)) for t in other))):
        raise ValueError(f"idm.play.other_tasks must be 'all' or a list of task names or ids, got {other!r}")
    return p


def refuse_withheld(dataset, task_id: int, what: str) -> None:
    """:class:`LeakError` if the regime withholds `task_id` (`what` names it in the message)."""
    if dataset.regime.is_novel(task_id):
        raise LeakError(f"{what} is withheld in the novel regime (split {dataset.regime.split}): no play rollout "
                        "may be recorded in its env for the IDM")


def play_tasks(dataset, tasks=None) -> list[int]:
    """The tasks play data may come from: the dataset's seen tasks (or the given subset of them).
    A withheld task raises :class:`LeakError`."""
    seen = list(dataset.seen_task_ids)
    if tasks is None:
        return seen
    out = []
    for t in (int(t) for t in tasks):
        refuse_withheld(dataset, t, f"task {t}")
        if t not in seen:
            raise ValueError(f"task {t} is not among the dataset's seen tasks {seen}")
        out.append(t)
    return out


def other_play_tasks(dataset, spec) -> list[int]:
    """Task ids for ``idm.play.other_tasks``: tasks of the dataset's suite outside the study's task
    list. A task the regime withholds raises :class:`LeakError`, a study task ``ValueError`` (its
    play is ``episodes_per_task``'s)."""
    from v2w_envs.benchmark import get_benchmark

    bench = get_benchmark(dataset.benchmark)
    study = set(dataset.task_ids)
    if spec == "all":
        return [t for t in bench.task_ids(dataset.suite) if t not in study and not dataset.regime.is_novel(t)]
    names = [t for t in spec if isinstance(t, str)]
    ids = [int(t) for t in spec if not isinstance(t, str)] + (bench.resolve_task_ids(dataset.suite, names)
                                                               if names else [])
    valid = set(bench.task_ids(dataset.suite))
    out = []
    for t in ids:
        if t not in valid:
            raise ValueError(f"idm.play.other_tasks: task {t} is not a task of {dataset.benchmark}/{dataset.suite}")
        refuse_withheld(dataset, t, f"idm.play.other_tasks: task {t} ({bench.task_name(dataset.suite, t)})")
        if t in study:
            raise ValueError(f"idm.play.other_tasks: task {t} is one of the study's tasks {sorted(study)}; "
                             "seen tasks get play through idm.play.episodes_per_task")
        if t not in out:
            out.append(t)
    return out


def noisy_actions(expert_action: np.ndarray, rng: np.random.Generator, p: dict, state: dict) -> np.ndarray:
    """One play action: inside a random stretch a uniform motion, else the expert's plus Gaussian
    noise; the gripper (the last dimension) always the expert's; clipped to [-1, 1].

    Both are held for several steps (the noise is redrawn every ``hold`` steps, a random stretch
    keeps one motion for ``random_len`` steps): the IDM sees ``(t-d, t, t+d)``, and a command that
    changes every step moves the hand too little within one step to be read from the frames, so
    i.i.d. per-step noise would be a label the frames cannot tell. ``state`` carries the held
    noise and motion and the steps left of each."""
    motion = slice(0, len(expert_action) - 1)
    if state.get("left", 0) <= 0 and rng.random() < float(p["random_prob"]):
        state["left"] = int(p["random_len"])
        state["random"] = rng.uniform(-1.0, 1.0, size=expert_action.shape)
    a = np.array(expert_action, dtype=np.float64)
    if state.get("left", 0) > 0:
        state["left"] -= 1
        a[motion] = state["random"][motion]
    else:
        if state.get("hold_left", 0) <= 0:
            state["noise"] = rng.normal(0.0, float(p["noise"]), size=expert_action.shape)
            state["hold_left"] = int(p["hold"])
        state["hold_left"] -= 1
        a[motion] += state["noise"][motion]
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def play_episode(env, p: dict, trial: int, rng: np.random.Generator) -> Episode:
    """One noisy-expert rollout in `env` from init state `trial` (frame t is seen before action t)."""
    import v2w_policies

    u = env.unwrapped
    expert = v2w_policies.make("expert")
    expert.bind(u)
    obs, _ = env.reset(options={"trial": int(trial)})
    expert.reset(u.task)
    adim = env.action_space.shape[0]
    frames = {"agentview": [], "wrist": [], "state": []}
    actions, state = [], {}
    done = False
    while not done and len(actions) < int(p["max_steps"]):
        chunk = np.asarray(expert.act(obs, u.instruction), dtype=np.float32).reshape(-1, adim)
        for a in chunk:
            for k in frames:
                frames[k].append(np.asarray(obs[k]))
            act = noisy_actions(a, rng, p, state)
            actions.append(act)
            obs, _, terminated, truncated, _ = env.step(act)
            done = terminated or truncated
            if done or len(actions) >= int(p["max_steps"]):
                break
    task = u.task
    return Episode(benchmark=task.benchmark, suite=task.suite, task_id=int(task.task_id), instruction=u.instruction,
                   agentview=np.stack(frames["agentview"]).astype(np.uint8),
                   wrist=np.stack(frames["wrist"]).astype(np.uint8),
                   states=np.stack(frames["state"]).astype(np.float32), actions=np.stack(actions),
                   trial=int(trial), source="play", meta={"policy": "expert+noise", "play": dict(p)})


def play_episodes(dataset, cfg_idm: dict, image_size: int, tasks=None, log=None,
                  cache: str | None = None) -> list[Episode]:
    """``idm.play.episodes_per_task`` play rollouts in each seen task's env of `dataset` (a
    :class:`~v2w_envs.data.builder.RegimeDataset`), and ``episodes_per_other_task`` in each of
    ``other_tasks``'; [] when play is off.

    ``cache``: an ``.npz`` file. Play is deterministic in its config, its task plan and the image size,
    so a second IDM trained on the same play (another architecture, another augmentation) reads the
    rollouts from there instead of simulating them again; a cache made for other play raises."""
    from tqdm.auto import tqdm

    from v2w_envs.data.collect import make_env, num_trials

    p = play_config(cfg_idm)
    if p["episodes_per_task"] == 0:
        return []
    plan = [(t, p["episodes_per_task"]) for t in play_tasks(dataset, tasks)]
    if tasks is None:
        plan += [(t, p["episodes_per_other_task"]) for t in other_play_tasks(dataset, p["other_tasks"])]
    key = {"benchmark": dataset.benchmark, "suite": dataset.suite, "plan": [[int(t), int(n)] for t, n in plan],
           "image_size": int(image_size), "play": dict(p)}
    if cache and os.path.exists(cache):
        out = read_play_cache(cache, key)
        for ep in out:  # the cache's tasks are the plan's (checked), and none is withheld
            if dataset.regime.is_novel(ep.task_id):
                raise LeakError(f"play cache {cache}: rollout of withheld task {ep.task_id}")
        if log:
            log(f"[idm/play] {len(out)} rollouts, {sum(e.length for e in out)} steps, read from {cache}")
        return out
    out = []
    for t, n in tqdm(plan, desc="idm play", unit="task", disable=len(plan) <= 8):
        rng = np.random.default_rng([int(p["seed"]), t])
        env = make_env(dataset.benchmark, dataset.suite, t, int(image_size))
        try:
            n_trials = num_trials(dataset.benchmark)
            for k in range(n):
                ep = play_episode(env, p, (p["trial_start"] + k) % n_trials, rng)
                if dataset.regime.is_novel(ep.task_id):  # the env's own task, checked again
                    raise LeakError(f"play rollout of withheld task {ep.task_id}")
                out.append(ep)
        finally:
            env.close()
        if log:
            log(f"[idm/play] task {t}: {n} rollouts, "
                f"{sum(e.length for e in out if e.task_id == t)} steps")
    if cache:
        write_play_cache(cache, key, out)
    return out


def write_play_cache(path: str, key: dict, episodes: list[Episode]) -> None:
    """All play rollouts in one ``.npz`` (written to a temporary name, then renamed: a killed write
    leaves no cache), with ``key`` (what made them) beside the arrays."""
    import json

    arrays = {"key": np.array(json.dumps(key, sort_keys=True))}
    for i, ep in enumerate(episodes):
        arrays[f"e{i}_agentview"], arrays[f"e{i}_wrist"] = ep.agentview, ep.wrist
        arrays[f"e{i}_states"], arrays[f"e{i}_actions"] = ep.states, ep.actions
        arrays[f"e{i}_info"] = np.array(json.dumps({"task_id": ep.task_id, "trial": ep.trial,
                                                    "instruction": ep.instruction, "meta": ep.meta}))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp-{os.getpid()}.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def read_play_cache(path: str, key: dict) -> list[Episode]:
    """The rollouts of a :func:`write_play_cache` file made with exactly ``key``; else a ValueError naming
    what differs."""
    import json

    with np.load(path) as z:
        stored = json.loads(str(z["key"]))
        want = json.loads(json.dumps(key, sort_keys=True))
        if stored != want:
            diff = sorted(k for k in set(stored) | set(want) if stored.get(k) != want.get(k))
            if "play" in diff:
                diff = [d for d in diff if d != "play"] + [
                    f"play.{k}" for k in sorted(set(stored["play"]) | set(want["play"]))
                    if stored["play"].get(k) != want["play"].get(k)]
            raise ValueError(f"play cache {path} was made for other play (differs in {', '.join(diff)}); "
                             "pass another cache file or delete this one")
        n = sum(1 for name in z.files if name.endswith("_info"))
        out = []
        for i in range(n):
            info = json.loads(str(z[f"e{i}_info"]))
            out.append(Episode(benchmark=key["benchmark"], suite=key["suite"], task_id=int(info["task_id"]),
                               instruction=info["instruction"], agentview=z[f"e{i}_agentview"],
                               wrist=z[f"e{i}_wrist"], states=z[f"e{i}_states"], actions=z[f"e{i}_actions"],
                               trial=int(info["trial"]), source="play", meta=info["meta"]))
    return out


def idm_play(cfg: dict, selection: dict, episodes, log=None, cache: str | None = None) -> list[Episode]:
    """``cfg["idm"]["play"]``'s rollouts in the selection's seen tasks, at the demos' image size (``episodes``:
    the IDM's demos); [] when play is off. ``selection``: :func:`~v2w_policies.training.data.regime_dataset`'s
    keyword arguments (data, benchmark, suite, regime, split, tasks). ``v2w train idm`` trains on these.
    ``cache``: read them from / write them to this ``.npz`` (``--play-cache``, :func:`play_episodes`)."""
    from v2w_policies.training.data import regime_dataset

    if play_config(cfg["idm"])["episodes_per_task"] == 0:
        return []
    return play_episodes(regime_dataset(**selection), cfg["idm"], int(episodes[0].agentview.shape[1]), log=log,
                         cache=cache)
