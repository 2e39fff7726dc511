"""The regime-aware dataset builder: what each model may learn from.

Teacher, IDM and student training all get their demonstrations here, so the
paper's data budgets (``tab:data_budget``) are enforced in one place:

- **low-data**: every task of the suite, exactly ``demos_per_task`` (10)
  successful demos each, the first ones by trial order. A task with fewer is an
  error naming it and its count (``allow_fewer=True`` takes what there is).
- **novel** (split ``a/b``): all demos of the seen tasks; the withheld tasks'
  trajectories are never served to anyone. :meth:`RegimeDataset.first_frames`
  gives their first frame, state and instruction (the teacher seeds rollouts
  from them), read from the stored frame 0 or taken from the env's reset at the
  official init states.

The leak guard: asking for a withheld task's trajectories
(:meth:`RegimeDataset.trajectories_for_task`), or naming a withheld task's file
explicitly in ``paths``, raises :class:`LeakError`. Files of withheld tasks that
sit in a *directory* passed in ``paths`` are indexed for first frames only.

    ds = RegimeDataset(["data/libero"], "libero", "goal", "novel", split="8/9")
    episodes = ds.trajectories("teacher")   # 8 seen tasks, all their demos
    seeds = ds.first_frames()                # incl. tasks 8 and 9, actions None
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from v2w_envs import protocol
from v2w_envs.data import hdf5
from v2w_envs.data.episode import Episode

CONSUMERS = ("teacher", "idm", "student")
FIRST_FRAME_SOURCES = ("auto", "files", "env")


class LeakError(ValueError):
    """A request that would expose a withheld task's trajectory to training."""


@dataclass(frozen=True)
class DemoRef:
    path: str
    demo: str
    trial: int
    task_id: int
    success: bool


def resolve_regime(benchmark: str, regime, split: str | None) -> protocol.Regime:
    if isinstance(regime, protocol.Regime):
        if split is not None and split != regime.split:
            raise ValueError(f"split={split!r} disagrees with the given regime's split {regime.split!r}")
        return regime
    protocol.choose("regime", regime, protocol.REGIMES)
    if regime == "low-data" and split is not None:
        raise ValueError("split applies to the novel regime only; the low-data regime withholds no task")
    from v2w_envs.benchmark import get_benchmark

    return get_benchmark(benchmark).make_regime(regime, split)


class RegimeDataset:
    """Demos of one (benchmark, suite) under one regime; see the module docstring.

    Args:
        paths: demo files and/or directories of them (searched recursively).
        benchmark: ``libero`` or ``metaworld``.
        suite: LIBERO ``spatial|object|goal|long`` (aliases accepted), Meta-World ``mt50``.
        regime: ``"low-data"``, ``"novel"`` or a :class:`~v2w_envs.protocol.Regime`.
        split: the novel split (``"0/1"``, ``"3/6"``, ``"8/9"``; Meta-World's own names).
        demos_per_task: demos per seen task; low-data default 10 (exact), novel default
            all of them (a number makes it exact too).
        tasks: restrict to these task ids (default: the whole suite).
        allow_fewer: serve tasks with fewer demos than the budget instead of raising.
        first_frame_paths: extra files (withheld tasks' included) read for first frames only.
        lazy: images as :class:`~v2w_envs.data.hdf5.H5Frames` read on indexing (large datasets).
    """

    def __init__(self, paths, benchmark: str, suite: str, regime="low-data", split: str | None = None,
                 demos_per_task: int | None = None, *, tasks=None, allow_fewer: bool = False,
                 first_frame_paths=(), lazy: bool = False):
        from v2w_envs.data.collect import canonical_suite, task_ids

        self.benchmark = benchmark
        self.suite = canonical_suite(benchmark, suite)
        self.regime = resolve_regime(benchmark, regime, split)
        all_ids = task_ids(benchmark, self.suite)
        self.task_ids = tuple(all_ids) if tasks is None else tuple(sorted({int(t) for t in tasks}))
        for t in self.task_ids:
            protocol.choose("task_id", t, all_ids)
        if demos_per_task is not None and int(demos_per_task) < 1:
            raise ValueError(f"demos_per_task must be >= 1, got {demos_per_task}")
        if self.regime.name == "low-data":
            self.budget = int(demos_per_task or self.regime.demos_per_seen_task)
        else:
            self.budget = int(demos_per_task) if demos_per_task else None  # None: all of them
        self.allow_fewer, self.lazy = bool(allow_fewer), bool(lazy)

        self._infos: dict[str, hdf5.FileInfo] = {}
        self._train: dict[int, list[DemoRef]] = {}  # trajectory sources (seen tasks only)
        self._seeds: dict[int, list[DemoRef]] = {}  # first-frame-only sources (withheld tasks)
        self._files: dict[int, list[str]] = {}  # trajectory files per seen task (for messages)
        self._index(paths, first_frame_paths)

    # ------------------------------------------------------------------ indexing
    @property
    def seen_task_ids(self) -> tuple[int, ...]:
        return tuple(t for t in self.task_ids if not self.regime.is_novel(t))

    @property
    def withheld_task_ids(self) -> tuple[int, ...]:
        return tuple(t for t in self.task_ids if self.regime.is_novel(t))

    def tasks_with_demos(self) -> list[int]:
        """The seen tasks that have at least one successful demo in the given files."""
        return sorted(t for t, refs in self._train.items() if refs)

    def _index(self, paths, first_frame_paths) -> None:
        if isinstance(paths, (str, os.PathLike)):
            paths = [paths]
        if isinstance(first_frame_paths, (str, os.PathLike)):
            first_frame_paths = [first_frame_paths]
        entries = []  # (file, explicitly named, first frames only)
        for p in map(os.fspath, paths):
            explicit = not os.path.isdir(p)
            entries += [(f, explicit, False) for f in hdf5.find_files([p])]
        for p in map(os.fspath, first_frame_paths):
            entries += [(f, True, True) for f in hdf5.find_files([p])]
        seen_trials: dict[tuple[int, int], str] = {}
        for path, explicit, seeds_only in entries:
            info = self._infos.get(path) or hdf5.inspect(path)
            self._infos[path] = info
            if (info.benchmark, info.suite) != (self.benchmark, self.suite):
                if explicit:
                    raise ValueError(f"{path} holds {info.benchmark}/{info.suite} task {info.task_id}, "
                                     f"not {self.benchmark}/{self.suite}")
                continue  # a directory may hold every suite
            if info.task_id not in self.task_ids:
                continue
            withheld = self.regime.is_novel(info.task_id)
            if withheld and explicit and not seeds_only:
                raise LeakError(
                    f"{path} holds trajectories of task {info.task_id} ({info.instruction!r}), which the novel "
                    f"regime (split {self.regime.split}) withholds from teacher, IDM and student. Remove it "
                    "from paths, or pass it as first_frame_paths to use only its first frames.")
            refs = [DemoRef(path, d.key, d.trial, info.task_id, d.success) for d in info.demos]
            if withheld or seeds_only:
                self._seeds.setdefault(info.task_id, []).extend(refs)
                continue
            for r in refs:
                if r.success and r.trial >= 0:
                    other = seen_trials.setdefault((r.task_id, r.trial), path)
                    if other != path:
                        raise ValueError(f"task {r.task_id} trial {r.trial} is stored twice: in {other} and "
                                         f"{path}; keep one of the files")
            self._train.setdefault(info.task_id, []).extend(r for r in refs if r.success)
            self._files.setdefault(info.task_id, []).append(path)
        for refs in self._train.values():
            # Trial order (trial k = official init state k); unknown trials (official
            # human demos) after, in file order.
            refs.sort(key=lambda r: (r.trial < 0, r.trial if r.trial >= 0 else 0))

    # ------------------------------------------------------------------ trajectories
    def _check_consumer(self, consumer: str) -> None:
        protocol.choose("consumer", consumer, CONSUMERS)

    def plan(self, task_id: int, consumer: str = "student") -> list[DemoRef]:
        """Which demos :meth:`trajectories_for_task` serves (no image data read)."""
        self._check_consumer(consumer)
        task_id = int(task_id)
        if task_id not in self.task_ids:
            protocol.choose("task_id", task_id, self.task_ids)
        if self.regime.is_novel(task_id):
            raise LeakError(
                f"task {task_id} is withheld in the novel regime (split {self.regime.split}): its trajectories "
                f"may not be used by the {consumer} (nor by any of {', '.join(CONSUMERS)}). "
                "first_frames() gives its first frames and instruction for seeding teacher rollouts.")
        refs = self._train.get(task_id, [])
        wanted = self.budget if self.budget is not None else max(len(refs), 1)
        if len(refs) < wanted and not self.allow_fewer:
            where = ", ".join(self._files.get(task_id, [])) or "none of the given paths"
            raise ValueError(
                f"task {task_id} ({self.instruction(task_id)!r}) has {len(refs)} successful demos, the "
                f"{self.regime.name} regime needs {wanted}; found in {where}. Record more "
                "(v2w data collect resumes) or pass allow_fewer=True.")
        return refs if self.budget is None else refs[: self.budget]

    def trajectories_for_task(self, task_id: int, consumer: str = "student") -> list[Episode]:
        return self._read(self.plan(task_id, consumer))

    def _read(self, refs: list[DemoRef], first_frame_only: bool = False) -> list[Episode]:
        # One open per file, results back in the order of `refs`.
        by_path: dict[str, list[DemoRef]] = {}
        for r in refs:
            by_path.setdefault(r.path, []).append(r)
        got = {}
        for path, rs in by_path.items():
            eps = hdf5.read_episodes(path, [r.demo for r in rs], info=self._infos[path], lazy=self.lazy,
                                     first_frame_only=first_frame_only)
            got.update({(path, r.demo): ep for r, ep in zip(rs, eps)})
        return [got[(r.path, r.demo)] for r in refs]

    def trajectories(self, consumer: str = "student") -> list[Episode]:
        """Every demo the regime lets `consumer` learn from (seen tasks only)."""
        self._check_consumer(consumer)
        episodes = []
        for t in self.seen_task_ids:
            episodes += self.trajectories_for_task(t, consumer)
        return episodes

    def counts(self, consumer: str = "student") -> dict[int, int]:
        """Demos served per seen task."""
        return {t: len(self.plan(t, consumer)) for t in self.seen_task_ids}

    def instruction(self, task_id: int) -> str:
        from v2w_envs.data.collect import instruction_of

        return instruction_of(self.benchmark, self.suite, task_id)

    # ------------------------------------------------------------------ first frames
    def first_frames(self, source: str = "auto", trials=None, image_size: int | None = None,
                     which: str = "all", seen_source: str = "demos") -> list[Episode]:
        """First frame, state and instruction of every (task, trial) available, withheld
        tasks included; ``actions`` is None, so none of them can be trained on as a
        trajectory.

        Seen tasks: frame 0 of each demo :meth:`trajectories` serves. Withheld tasks:
        frame 0 of their stored demos (``source="files"``), or the env's reset at the
        official init states (``source="env"``, `trials` default: all of them);
        ``"auto"`` uses files where a task has them and the env otherwise.
        `which`: ``"all"``, ``"seen"`` or ``"withheld"`` tasks; ``meta["withheld"]``
        marks each frame either way. ``seen_source="env"`` takes seen tasks' first
        frames from env resets at `trials` instead of the served demos (the low-data
        regime's teacher rollouts then start from init states no demo covers).
        """
        protocol.choose("first-frame source", source, FIRST_FRAME_SOURCES)
        protocol.choose("first-frame selection", which, ("all", "seen", "withheld"))
        protocol.choose("seen-task first-frame source", seen_source, ("demos", "env"))
        out: list[Episode] = []
        for t in self.seen_task_ids if which != "withheld" else ():
            if seen_source == "env":
                if trials is None:
                    raise ValueError("seen_source='env' needs explicit trials (init states to reset to)")
                out += self._env_first_frames(t, trials, image_size, withheld=False)
                continue
            out += self._first_frames_of(self.plan(t), withheld=False)
        for t in self.withheld_task_ids if which != "seen" else ():
            refs = _unique_trials(self._seeds.get(t, []))
            if trials is not None:
                refs = [r for r in refs if r.trial in set(trials)]
            if source == "files" or (source == "auto" and refs):
                if not refs:
                    raise ValueError(f"no stored first frames of withheld task {t}; use source='env'")
                out += self._first_frames_of(refs, withheld=True)
            else:
                out += self._env_first_frames(t, trials, image_size, withheld=True)
        return out

    def _first_frames_of(self, refs: list[DemoRef], withheld: bool) -> list[Episode]:
        eps = self._read(refs, first_frame_only=True)  # reads frame 0 only, never the trajectory
        for ep in eps:
            ep.meta.update(first_frame_source="file", withheld=withheld)
        return eps

    def _image_size(self) -> int:
        sizes = {i.image_shape[0] for i in self._infos.values() if i.image_shape}
        return sizes.pop() if len(sizes) == 1 else 128

    def _env_first_frames(self, task_id: int, trials, image_size: int | None, withheld: bool) -> list[Episode]:
        from v2w_envs.data.collect import make_env, num_trials

        trials = list(range(num_trials(self.benchmark))) if trials is None else [int(k) for k in trials]
        env = make_env(self.benchmark, self.suite, task_id, image_size or self._image_size())
        try:
            out = []
            for k in trials:
                obs, _ = env.reset(options={"trial": k})
                out.append(Episode(
                    benchmark=self.benchmark, suite=self.suite, task_id=task_id, instruction=env.unwrapped.instruction,
                    agentview=np.asarray(obs["agentview"])[None], wrist=np.asarray(obs["wrist"])[None],
                    states=np.asarray(obs["state"], np.float32)[None], actions=None, trial=k,
                    meta={"first_frame_source": "env", "withheld": withheld}))
            return out
        finally:
            env.close()

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict:
        return {
            "benchmark": self.benchmark, "suite": self.suite, "regime": self.regime.as_dict(),
            "budget_per_seen_task": self.budget or "all",
            "available": {t: len(self._train.get(t, [])) for t in self.seen_task_ids},
            "withheld_first_frame_files": {t: len(_unique_trials(self._seeds.get(t, [])))
                                           for t in self.withheld_task_ids},
        }


def _unique_trials(refs: list[DemoRef]) -> list[DemoRef]:
    seen, out = set(), []
    for r in sorted(refs, key=lambda r: (r.trial < 0, r.trial)):
        key = (r.trial, r.path, r.demo) if r.trial < 0 else r.trial
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out
