"""Evaluation protocols as data: load, validate and expand ``suites/*.yaml``.

A suite names a benchmark, a regime (and split), the tasks, how many trials
(init states) per task, the seeds, the image size, the step-limit protocol and
how action chunks are executed. :meth:`Suite.episodes` expands it into the
deterministic list of :class:`EpisodeSpec` the harness runs; the order never
depends on how many workers run it, so results stay paired across policies.

Keys (``*`` = required)::

    name            str, defaults to the file name
    description     str
    paper_table     str or list of the tex labels the suite reproduces
    benchmark*      libero | libero-plus | metaworld
    env_id          defaults by benchmark and regime
    regime*         low-data | novel
    split           novel regime only: 0/1 | 3/6 | 8/9 (default 8/9); Meta-World: ml45 | ml10 | ...
    task_suites     LIBERO suites (default: all four)
    tasks           all | novel | seen | [ids] | {suite: [ids]}  (Meta-World: all | [names])
    trials          trials per task (LIBERO: init states 0..trials-1 from trial_start)
    trial_start     first init state (default 0)
    seeds           list of reset seeds (default [7], as OpenVLA/openpi)
    image_size      camera resolution (default 224)
    step_protocol   openvla | lerobot (default openvla)
    max_steps       cap on policy steps, below the protocol's limit (smoke suites only)
    replan_every    execute at most this many actions of each chunk, then ask again
                    (default: the whole chunk)
    variants        libero-plus: {catalog: NAME|PATH, factors: [...], per_suite: N|all}
                    or {catalog, factors, per_factor: N, seed: S}: N variants of each factor per
                    suite, a seeded draw (v2w_envs.liberoplus.descriptor.seeded_subsample)
                    (catalog ``liberoplus/official``: the official LIBERO-Plus ids that run offline)
    env_kwargs      extra keyword arguments for gym.make
    min_episodes    cells with fewer episodes are marked in the leaderboard
"""

from __future__ import annotations

import csv
import difflib
import functools
import hashlib
import json
import os
from dataclasses import dataclass, field, asdict
from pathlib import Path
from typing import Any

import yaml

from v2w_envs import protocol
from v2w_envs.benchmark import benchmark_names, get_benchmark
from v2w_envs.liberoplus.catalog import FACTORS as CATALOG_FACTORS

SUITES_DIR = Path(__file__).resolve().parent
DEFAULT_SEEDS = (7,)  # OpenVLA/openpi; LIBERO's fixed init states make it matter little
DEFAULT_IMAGE_SIZE = 224
DEFAULT_MIN_EPISODES = 50

KNOWN_KEYS = {
    "name", "description", "paper_table", "benchmark", "env_id", "regime", "split", "task_suites",
    "tasks", "trials", "trial_start", "seeds", "image_size", "step_protocol", "max_steps",
    "replan_every", "variants", "env_kwargs", "min_episodes",
}
DEFAULT_CATALOG = "liberoplus/catalog"  # v2w_envs/liberoplus/catalog.yaml
OFFICIAL_CATALOG = "liberoplus/official"  # the official ids that run offline (v2w_envs/liberoplus/official.py)
# Named catalogs are looked up here, then in the envs package (where the stored one lives).
CATALOG_DIRS = (SUITES_DIR, Path(__file__).resolve().parents[1] / "v2w_envs")


_unknown_keys = protocol.check_keys


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to run: which env, which init state, which seed."""

    suite: str
    benchmark: str
    env_id: str
    env_kwargs: tuple  # sorted (key, value) pairs, hashable so workers can cache envs
    task_suite: str
    task_id: int
    task_name: str
    trial: int
    seed: int
    regime: str
    split: str
    factor: str = ""
    variant: int = -1
    expected_novel: bool = False  # from the protocol; the env's task.is_novel is recorded
    max_steps: int | None = None
    replan_every: int | None = None

    @property
    def task_key(self) -> str:
        return f"{self.task_suite}/{self.task_id}" if self.task_id >= 0 else self.task_name

    def key(self, policy: str, checkpoint_hash: str) -> tuple:
        # Same order as suites.db.KEY_COLUMNS.
        return (self.suite, policy, checkpoint_hash, self.task_key, self.trial, self.factor, self.variant, self.seed)

    def kwargs(self) -> dict:
        return dict(self.env_kwargs)

    def describe(self) -> str:
        var = f" {self.factor}#{self.variant}" if self.factor else ""
        return f"{self.task_key} trial {self.trial}{var} seed {self.seed}"

    def as_dict(self) -> dict:
        d = asdict(self)
        d["env_kwargs"] = dict(self.env_kwargs)
        return d


@dataclass
class Suite:
    name: str
    benchmark: str
    regime: str
    env_id: str
    split: str | None = None
    description: str = ""
    paper_table: tuple[str, ...] = ()
    task_suites: tuple[str, ...] = tuple(protocol.LIBERO_TASKS)
    tasks: Any = "all"
    trials: int = protocol.NUM_LIBERO_TRIALS
    trial_start: int = 0
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    image_size: int = DEFAULT_IMAGE_SIZE
    step_protocol: str = protocol.DEFAULT_STEP_PROTOCOL
    max_steps: int | None = None
    replan_every: int | None = None
    variants: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    min_episodes: int = DEFAULT_MIN_EPISODES
    path: str | None = None

    # ------------------------------------------------------------------ expansion
    def _common(self) -> dict:
        kw = {"image_size": self.image_size, "step_protocol": self.step_protocol}
        if self.max_steps is not None:
            # The env truncates (and reports truncation) itself; the harness also enforces it.
            kw["max_steps"] = self.max_steps
        if self.regime == "novel":
            kw["split"] = self.split
        kw.update(get_benchmark(self.benchmark).regime_env_kwargs(self.regime))
        kw.update(self.env_kwargs)
        return kw

    def task_units(self):
        """The suite's (task, variant) units in their fixed order, from the benchmark's descriptor."""
        bm = get_benchmark(self.benchmark)
        variants = None
        if bm.factors:
            variants = {**self.variants, "records": load_catalog(self.variants.get("catalog", DEFAULT_CATALOG))}
        return bm.task_units(self.task_suites, self.tasks, self.split, variants)

    def episodes(self, trials: int | None = None) -> list[EpisodeSpec]:
        """All episodes of the suite, in a fixed order (``trials`` overrides trials per task)."""
        given = trials is not None
        trials = self.trials if trials is None else trials
        if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
            raise ValueError(f"trials must be a positive integer, got {trials!r}")
        bm = get_benchmark(self.benchmark)
        if given and not bm.trials_wrap and self.trial_start + trials > bm.num_trials:
            n = bm.num_trials  # the same check as the suite YAML's trials, for --trials
            raise ValueError(f"--trials {trials}: trials {self.trial_start}..{self.trial_start + trials - 1} of suite "
                             f"{self.name!r} exceed the benchmark's {n} fixed initial states (0-{n - 1}); "
                             f"use at most {n - self.trial_start}")
        base = dict(suite=self.name, benchmark=self.benchmark, env_id=self.env_id, regime=self.regime,
                    split=self.split or "", max_steps=self.max_steps, replan_every=self.replan_every)
        common = self._common()
        out: list[EpisodeSpec] = []
        for unit in self.task_units():
            kw = tuple(sorted({**common, **unit.env_kwargs}.items()))
            for seed in self.seeds:
                for k in range(trials):
                    if unit.first_trial is None:
                        trial = self.trial_start + k
                    else:  # a variant's own init state; trials > 1 repeats it from further init states
                        trial = (unit.first_trial + k) % bm.num_trials
                    out.append(EpisodeSpec(**base, env_kwargs=kw, task_suite=unit.suite, task_id=unit.task_id,
                                           task_name=unit.task_name, trial=trial, seed=seed, factor=unit.factor,
                                           variant=unit.variant, expected_novel=unit.novel))
        return out

    def fingerprint(self) -> str:
        """A short hash of the protocol, to tell two different files of the same name apart."""
        return self._hash(("path", "description"))

    def protocol_fingerprint(self) -> str:
        """:meth:`fingerprint` without the episode selection (task suites, tasks, init states):
        runs that take different episodes of one protocol (``--trials``, a ``--tasks`` subset)
        share it, runs that would play an episode differently do not."""
        return self._hash(("path", "description", "task_suites", "tasks", "trials", "trial_start"))

    def _hash(self, leave_out: tuple[str, ...]) -> str:
        d = {k: v for k, v in asdict(self).items() if k not in leave_out}
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:12]


# --------------------------------------------------------------------------- catalog
def load_catalog(name_or_path: str) -> list[dict]:
    """LIBERO-Plus variants: a list of records with ``suite, task_id, factor, variant`` (``trial`` optional).

    ``name_or_path`` is a file in ``suites/`` (``.yaml``, ``.json`` or ``.csv``, with or
    without extension) or a path. A YAML/JSON file may be a list of records or a
    mapping with a ``variants`` list.
    """
    if name_or_path == OFFICIAL_CATALOG:
        return official_catalog()
    path = _find_file(name_or_path, (".yaml", ".yml", ".json", ".csv"), CATALOG_DIRS)
    if path is None:
        raise ValueError(f"LIBERO-Plus variant catalog {name_or_path!r} not found (looked in "
                         f"{', '.join(map(str, CATALOG_DIRS))} for .yaml/.json/.csv); the stored one is "
                         f"{DEFAULT_CATALOG!r}, written by `v2w plus catalog --write`")
    return [dict(r) for r in _read_catalog(str(path.resolve()), path.stat().st_mtime)]


def official_catalog() -> list[dict]:
    """The official LIBERO-Plus variants that run with the installed assets (LIBERO's, or
    ``$V2W_LIBERO_PLUS_ASSETS``), as catalog records; ``factor`` is the id's category."""
    from v2w_envs.liberoplus import official

    assets = official.resolve_assets()
    return [{"suite": r["suite"], "task_id": r["task_id"], "factor": r["category"], "variant": r["variant"],
             "trial": 0, "catalog": "official"}
            for s in protocol.LIBERO_TASKS for r in official.variants(s) if not official.missing_files(r, assets)]


@functools.lru_cache(maxsize=8)
def _read_catalog(path: str, mtime: float) -> tuple:
    # Parsing the 2,000-variant YAML takes ~1 s; every LIBERO-Plus suite reads it.
    path = Path(path)
    if path.suffix == ".csv":
        with open(path, newline="") as f:
            records = list(csv.DictReader(f))
    else:
        data = yaml.load(path.read_text(), Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
        records = data.get("variants", data) if isinstance(data, dict) else data
    if not isinstance(records, list):
        raise ValueError(f"catalog {path}: expected a list of variants or a mapping with a 'variants' list")
    out = []
    for i, r in enumerate(records):
        missing = {"suite", "task_id", "factor", "variant"} - set(r)
        if missing:
            raise ValueError(f"catalog {path}: record {i} lacks {sorted(missing)}")
        factor = str(r["factor"])
        protocol.choose("factor", factor, CATALOG_FACTORS)
        rec = {"suite": protocol.canonical_suite(str(r["suite"])), "task_id": int(r["task_id"]),
               "factor": factor, "variant": int(r["variant"])}
        if r.get("trial") not in (None, ""):
            rec["trial"] = int(r["trial"])
        out.append(rec)
    return tuple(out)


# --------------------------------------------------------------------------- loading
def _find_file(name_or_path: str, exts, dirs=(SUITES_DIR,)) -> Path | None:
    p = Path(name_or_path)
    if p.is_file():
        return p
    for d in dirs:
        for ext in ("",) + tuple(exts):
            cand = d / f"{name_or_path}{ext}"
            if cand.is_file():
                return cand
    return None


def available_suites() -> list[str]:
    return sorted(p.stem for p in SUITES_DIR.glob("*.yaml") if _is_suite_file(p))


def _is_suite_file(path: Path) -> bool:
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        return False
    return isinstance(data, dict) and "benchmark" in data and "regime" in data


def load_suite(name_or_path: str | os.PathLike) -> Suite:
    """A suite by name (``suites/<name>.yaml``) or YAML path; raises ``ValueError`` naming what is wrong."""
    name_or_path = str(name_or_path)
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        if not p.is_file():
            raise FileNotFoundError(f"suite file {name_or_path!r} does not exist")
        path = p
    else:
        path = SUITES_DIR / f"{name_or_path}.yaml"
        if not path.is_file() or not _is_suite_file(path):
            valid = available_suites()
            hint = difflib.get_close_matches(name_or_path, valid, n=1)
            did = f" Did you mean {hint[0]!r}?" if hint else ""
            raise ValueError(
                f"Unknown suite {name_or_path!r}. Valid suites: {', '.join(valid)} (or a path to a .yaml file).{did}"
            )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"suite {path}: not valid YAML: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"suite {path}: expected a mapping of keys, got {type(data).__name__}")
    return parse_suite(data, default_name=path.stem, path=str(path))


def parse_suite(data: dict, default_name: str = "suite", path: str | None = None) -> Suite:
    where = f"suite {path or default_name}"
    _unknown_keys(where, data, KNOWN_KEYS)
    for req in ("benchmark", "regime"):
        if req not in data:
            raise ValueError(f"{where}: missing required key {req!r}")
    benchmark, regime = data["benchmark"], data["regime"]
    protocol.choose("benchmark", benchmark, benchmark_names())
    protocol.choose("regime", regime, protocol.REGIMES)
    split = data.get("split")
    if split is not None:
        split = str(split)
    bm = get_benchmark(benchmark)
    step_limits, default_steps, n_trials = bm.step_limits, bm.default_step_protocol, bm.num_trials
    if regime == "novel":
        split = protocol.check_split(split or bm.default_split, bm.splits)
    elif split is not None:
        raise ValueError(f"{where}: split {split!r} given, but the low-data regime has no withheld tasks; remove it")

    def pos_int(key, default, allow_none=False):
        v = data.get(key, default)
        if v is None and allow_none:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "trial_start" else 1):
            raise ValueError(
                f"{where}: {key} must be a {'non-negative' if key == 'trial_start' else 'positive'} integer, got {v!r}"
            )
        return v

    trials = pos_int("trials", bm.default_trials)
    trial_start = pos_int("trial_start", 0)
    if not bm.trials_wrap and trial_start + trials > n_trials:
        raise ValueError(f"{where}: trials {trial_start}..{trial_start + trials - 1} exceed the benchmark's "
                         f"{n_trials} fixed initial states (0-{n_trials - 1})")
    seeds = data.get("seeds", list(DEFAULT_SEEDS))
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = [seeds]
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise ValueError(f"{where}: seeds must be a non-empty list of integers, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{where}: seeds has duplicates: {seeds}")
    image_size = pos_int("image_size", DEFAULT_IMAGE_SIZE)
    step_protocol = data.get("step_protocol", default_steps)
    protocol.choose("step_protocol", step_protocol, step_limits)
    max_steps = pos_int("max_steps", None, allow_none=True)
    replan_every = pos_int("replan_every", None, allow_none=True)
    min_episodes = pos_int("min_episodes", DEFAULT_MIN_EPISODES)
    env_kwargs = data.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{where}: env_kwargs must be a mapping, got {env_kwargs!r}")
    for key in ("max_steps", "image_size"):  # checked here too, so a bad value fails before any episode runs
        if key in env_kwargs:
            v = env_kwargs[key]
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{where}: env_kwargs.{key} must be a positive integer, got {v!r}")
    paper_table = data.get("paper_table") or ()
    paper_table = (paper_table,) if isinstance(paper_table, str) else tuple(paper_table)

    task_suites = data.get("task_suites", list(bm.suites))
    if not bm.selectable_suites:
        if "task_suites" in data:
            raise ValueError(f"{where}: task_suites applies to benchmarks with several task suites "
                             f"({', '.join(n for n in benchmark_names() if get_benchmark(n).selectable_suites)}); "
                             f"{bm.title} suites list tasks")
        task_suites = []
    else:
        if isinstance(task_suites, str):
            task_suites = [task_suites]
        task_suites = [bm.canonical_suite(s) for s in task_suites]
    tasks = data.get("tasks", "all")
    if isinstance(tasks, str):
        protocol.choose("tasks selector", tasks, ("all", "novel", "seen"))
        if tasks != "all" and split is None:
            raise ValueError(f"{where}: tasks: {tasks} needs a novel split (regime: novel, split: ...)")
    elif isinstance(tasks, (dict, list)):
        if isinstance(tasks, dict) and bm.selectable_suites:
            _unknown_keys(f"{where}: tasks", tasks, task_suites)
        bm.check_task_refs(where, tasks, task_suites)
    else:
        raise ValueError(f"{where}: tasks must be all|novel|seen, a list or a mapping, got {tasks!r}")

    variants = data.get("variants") or {}
    bm.check_variants(where, variants)

    env_id = data.get("env_id") or bm.env_id(regime)
    return Suite(
        name=str(data.get("name", default_name)), benchmark=benchmark, regime=regime, env_id=env_id, split=split,
        description=str(data.get("description", "")).strip(), paper_table=paper_table,
        task_suites=tuple(task_suites), tasks=tasks, trials=trials, trial_start=trial_start, seeds=tuple(seeds),
        image_size=image_size, step_protocol=step_protocol, max_steps=max_steps, replan_every=replan_every,
        variants=dict(variants), env_kwargs=dict(env_kwargs), min_episodes=min_episodes, path=path,
    )
