"""What every layer needs to know about a benchmark, asked of one descriptor.

Each benchmark folder (``v2w_envs/libero/``, ``v2w_envs/liberoplus/``,
``v2w_envs/metaworld/``) holds a ``descriptor.py`` with one :class:`Benchmark`
subclass instance. The registry below is the one place that names them; the
suites, the data layer, training, the leaderboards and the CLI look a benchmark
up here and never import its folder (``tests/test_layout.py`` checks the imports).

What a benchmark must implement (abstract: instantiating a subclass without them
raises ``TypeError`` naming them):

* :meth:`Benchmark.task_ids` and :meth:`Benchmark.instruction`.

What it declares (class attributes) and may override (hooks with defaults):

* protocol: ``name``, ``title``, ``envs`` (gym ids), ``suites`` and aliases,
  ``num_trials``, ``splits``, ``step_limits``, ``expert``; :meth:`task_name`,
  :meth:`task_key`, :meth:`task_env_kwargs`, :meth:`task_units`, :meth:`make_regime`;
* evaluation outputs: :meth:`leaderboard_tables` (its leaderboard tables as
  :class:`LeaderboardTable` specs: columns, row sections, the paper rows beside
  them; the default is one table with a column per task suite and an overall
  column, so a new benchmark shows up in ``v2w leaderboard`` with no other edit),
  :meth:`catalog_label` (the label of a suite's variant catalog, recorded in every
  results row), :meth:`variant_records` (the catalog itself, for benchmarks with
  perturbation ``factors``);
* data: :meth:`state_layout` (how a state vector splits into the demo files' keys).

Adding a benchmark: write ``v2w_envs/<name>/descriptor.py`` (a subclass of
:class:`Benchmark`, overriding what differs) and add one line to
:data:`BENCHMARKS` (or call :func:`register_benchmark` from a plugin). The README's
"Adding a benchmark" section walks through a skeleton.

Nothing here imports a simulator: descriptors are protocol data.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Callable

from v2w_envs import protocol
from v2w_envs.registry import Registry


@dataclass(frozen=True)
class TaskUnit:
    """One (task, perturbation) a suite evaluates: the env kwargs that select it, and its labels."""

    suite: str
    task_id: int
    task_name: str
    env_kwargs: dict
    novel: bool
    factor: str = ""
    variant: int = -1
    first_trial: int | None = None  # a fixed init state (LIBERO-Plus variants); None: the suite's trial_start


@dataclass(frozen=True)
class Column:
    """One success-rate column of a leaderboard table.

    ``select(row) -> bool`` picks the results rows (``suites.db`` columns) the cell counts; ``total``
    columns count every row of the table row. See :func:`by_field`.
    """

    key: str
    header: str
    select: Callable[[dict], bool] | None = None
    total: bool = False


def by_field(key: str, header: str, field: str, value=None) -> Column:
    """A column of the rows whose ``field`` equals ``value`` (default: ``key``)."""
    value = key if value is None else value
    return Column(key, header, lambda row: row.get(field) == value)


def total_column(key: str = "overall", header: str = "Overall") -> Column:
    return Column(key, header, total=True)


@dataclass(frozen=True)
class LeaderboardTable:
    """A leaderboard table a benchmark declares; ``leaderboards/build.py`` fills it from the results rows.

    A table row is one (suite, policy label, checkpoint) of this benchmark's episodes.

    * ``sections``: the first label column. ``"regime"``: ``low-data`` or ``novel <split>``;
      ``"split"``: the novel split (novel-regime episodes only); ``""``: no section column.
    * ``main_split``: with ``sections="regime"``, novel rows of other splits are left out
      (they belong in a split table); also the split of paper rows that name none.
    * ``episodes``: ``"all"``; ``"not-withheld-only"`` leaves out rows whose episodes are all on
      withheld tasks (a ``tasks: novel`` suite, reported in a withheld table); ``"withheld"``
      keeps only the withheld tasks' episodes.
    * ``regimes``: only rows of these regimes (empty: all).
    * ``policies``: only rows of these registered policies (the results rows' ``policy_name``,
      whatever their label; empty: all).
    * ``reference``: the section of ``leaderboards/reference.yaml`` whose paper rows (and caption
      and source) sit beside the measured rows; ``caption`` is used when it gives none.
    * ``catalog``: a Catalog label column (:meth:`Benchmark.catalog_label` of the row's suite, as
      recorded); ``reference_catalog`` labels the paper rows there.
    * ``position``: where the table sits among all tables (``summary`` is 0, ``latency`` 80,
      ``paired`` 100, ``provenance`` 110; ties keep the registry's order).
    """

    id: str
    title: str
    columns: tuple[Column, ...]
    sections: str = "regime"
    main_split: str | None = None
    episodes: str = "all"
    regimes: tuple[str, ...] = ()
    policies: tuple[str, ...] = ()
    reference: str | None = None
    caption: str = ""
    catalog: bool = False
    reference_catalog: str = ""
    position: int = 90


class Benchmark(abc.ABC):
    """The protocol of one benchmark. Subclasses set the class attributes and override what differs.

    ``task_ids`` and ``instruction`` have no default: a subclass that leaves either
    out cannot be instantiated (``TypeError`` naming the missing methods).
    """

    name: str = ""
    title: str = ""
    # gym id -> (entry point, registered kwargs). A regime-specific id registers {"regime": ...};
    # an id without a "regime" kwarg serves every regime (it is passed per episode).
    envs: dict[str, tuple[str, dict]] = {}
    suites: tuple[str, ...] = ()
    suite_aliases: dict[str, str] = {}
    # Whether suites pick task suites (LIBERO's spatial/object/...); False: the benchmark is one task suite.
    selectable_suites: bool = True
    num_trials: int = 50  # fixed init states per task
    default_trials: int = 50  # trials per task when a suite does not say
    trials_wrap: bool = False  # trial ids wrap around num_trials (a variant fixes its own init state)
    splits: dict[str, tuple[int, ...]] = {}  # novel split -> withheld task ids
    default_split: str = ""
    step_limits: dict[str, int] = {}
    default_step_protocol: str = ""
    factors: tuple[str, ...] = ()  # perturbation factors (LIBERO-Plus)
    expert: str | None = None  # "module:Class" of the scripted expert
    records_demos: bool = True  # has its own demonstration files (v2w data collect, training)
    leaderboard_table: str = ""  # the table `v2w leaderboard --print` shows for it (default: its first)

    # ------------------------------------------------------------------ suites and tasks
    def __init__(self):
        if not self.leaderboard_table:
            self.leaderboard_table = self.table_ids[0]

    @property
    def default_suite(self) -> str:
        return self.suites[0]

    def canonical_suite(self, suite: str) -> str:
        suite = self.suite_aliases.get(suite, suite)
        protocol.choose(f"{self.title} suite" if not self.selectable_suites else "suite", suite,
                        list(self.suites) + list(self.suite_aliases))
        return suite

    @abc.abstractmethod
    def task_ids(self, suite: str) -> tuple[int, ...]:
        """The task ids of ``suite``: ``0..n-1``."""

    @abc.abstractmethod
    def instruction(self, suite: str, task_id: int) -> str:
        """The language instruction of a task."""

    def task_name(self, suite: str, task_id: int) -> str:
        """The label results are recorded under."""
        return self.instruction(suite, task_id)

    def task_key(self, suite: str, task_id: int):
        """How a suite YAML or a study config names the task."""
        return int(task_id)

    def resolve_task_ids(self, suite: str, refs) -> list[int]:
        """Task ids from a config's task references (ids here; names where the benchmark names tasks)."""
        return [int(r) for r in refs]

    def check_task_refs(self, where: str, tasks, task_suites) -> None:
        """Validate a suite's ``tasks`` list or mapping."""
        if isinstance(tasks, dict):
            for s, ids in tasks.items():
                for i in ids:
                    protocol.check_task_id(i, len(self.task_ids(s)))
        else:
            for i in tasks:
                protocol.check_task_id(i, 10)

    def task_env_kwargs(self, suite: str, task_id: int) -> dict:
        """The gym kwargs that select the task."""
        return {"suite": suite, "task_id": int(task_id)}

    # ------------------------------------------------------------------ regimes and envs
    def novel_task_ids(self, split: str | None) -> set[int]:
        return set(self.splits[split]) if split else set()

    def make_regime(self, regime: str, split: str | None = None) -> protocol.Regime:
        if regime == "novel":
            split = split or self.default_split
        return protocol.make_regime(regime, split, n_tasks=len(self.task_ids(self.default_suite)), splits=self.splits)

    def env_id(self, regime: str) -> str:
        protocol.choose("regime", regime, protocol.REGIMES)
        for env_id, (_, kwargs) in self.envs.items():
            if kwargs.get("regime") == regime:
                return env_id
        return next(env_id for env_id, (_, kwargs) in self.envs.items() if "regime" not in kwargs)

    def regime_env_kwargs(self, regime: str) -> dict:
        """What an episode must pass for the regime when its gym id does not fix it."""
        return {} if "regime" in self.envs[self.env_id(regime)][1] else {"regime": regime}

    def make_task_env(self, suite: str, task_id: int, image_size: int = 128, **kwargs):
        """The low-data-regime env of a task (the regime only changes bookkeeping, not the scene)."""
        import gymnasium as gym

        import v2w_envs  # noqa: F401  (registers the ids)

        return gym.make(self.env_id("low-data"), **self.task_env_kwargs(suite, task_id), image_size=image_size,
                        disable_env_checker=True, **kwargs)

    # ------------------------------------------------------------------ suites (the harness's YAML)
    def check_variants(self, where: str, variants) -> None:
        if variants:
            raise ValueError(f"{where}: variants apply to benchmarks with perturbation factors "
                             f"({', '.join(n for n in benchmark_names() if get_benchmark(n).factors)}) only")

    def task_units(self, task_suites, tasks, split: str | None, variants=None) -> list[TaskUnit]:
        """The suite's tasks in their fixed order (``tasks``: all | novel | seen | [ids] | {suite: [ids]})."""
        novel = self.novel_task_ids(split)
        out = []
        for s in task_suites:
            n = len(self.task_ids(s))
            if tasks == "all":
                ids = range(n)
            elif tasks == "novel":
                ids = sorted(novel)
            elif tasks == "seen":
                ids = [i for i in range(n) if i not in novel]
            elif isinstance(tasks, dict):
                ids = tasks.get(s, [])
            else:
                ids = tasks
            out.extend(TaskUnit(s, int(i), self.task_name(s, int(i)), self.task_env_kwargs(s, int(i)), int(i) in novel)
                       for i in ids)
        return out

    # ------------------------------------------------------------------ demonstrations
    def state_layout(self, state_dim: int) -> tuple[tuple[str, int], ...]:
        """How a state vector splits into the demo files' ``obs/*`` keys."""
        return (("state", int(state_dim)),)

    # ------------------------------------------------------------------ evaluation outputs
    def leaderboard_tables(self) -> tuple[LeaderboardTable, ...]:
        """The benchmark's leaderboard tables. Default: one table named after the benchmark, sectioned by
        regime, with a column per task suite (when it has several), seen / novel and overall."""
        cols = [by_field(s, s.title(), "task_suite") for s in self.suites] if len(self.suites) > 1 else []
        cols += [Column("seen", "Seen", lambda row: not row["is_novel"]),
                 Column("novel", "Novel", lambda row: bool(row["is_novel"])), total_column()]
        return (LeaderboardTable(self.name.replace("-", "_"), self.title or self.name, tuple(cols),
                                 caption=f"Success rates (%) on {self.title or self.name}."),)

    @property
    def table_ids(self) -> tuple[str, ...]:
        return tuple(t.id for t in self.leaderboard_tables())

    def catalog_label(self, variants: dict) -> str:
        """The label of the variant catalog a suite's ``variants`` block selects (recorded in each results
        row as ``catalog``); ``""`` for a benchmark without variants."""
        return ""

    def variant_records(self, variants: dict, search_dirs=()) -> list[dict] | None:
        """The variant catalog a suite's ``variants`` block draws from (records with ``suite, task_id,
        factor, variant``), for benchmarks with perturbation ``factors``; ``search_dirs``: where named
        catalog files may also sit. None: the benchmark has no variants."""
        return None

    def describe_variant(self, suite: str, variant) -> str:
        """A perturbation variant of ``suite`` in words, for tables that list variants (the scripted expert's
        on the official LIBERO-Plus ids); ``""`` for a benchmark without variants."""
        return ""

    def __repr__(self) -> str:
        return f"<Benchmark {self.name}>"


# The one place benchmarks are named. Descriptors are lazy "module:attr" entries.
BENCHMARKS = Registry("benchmark", {
    "libero": "v2w_envs.libero.descriptor:LIBERO",
    "libero-plus": "v2w_envs.liberoplus.descriptor:LIBERO_PLUS",
    "metaworld": "v2w_envs.metaworld.descriptor:METAWORLD",
    "kitchen": "v2w_envs.kitchen.descriptor:KITCHEN",
    "libero-pro": "v2w_envs.liberopro.descriptor:LIBERO_PRO",
}, entry_point_group="vid2wam.benchmarks")


def register_envs(descriptor: Benchmark) -> None:
    """Register the descriptor's gym ids (lazy entry points: no simulator is imported)."""
    import gymnasium as gym

    # Gymnasium's PassiveEnvChecker is off: in gymnasium 1.4 a first reset() that raises
    # (e.g. trial 50) leaves the checker without its reset data, and every later step()
    # then fails inside the checker with a TypeError, even after a valid reset. The envs
    # check their own arguments, options and actions (v2w_envs/validation.py), and
    # tests/test_metaworld.py runs gymnasium's check_env.
    for env_id, (entry_point, kwargs) in descriptor.envs.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, kwargs=kwargs, disable_env_checker=True)


def register_benchmark(descriptor: Benchmark, *, overwrite: bool = False) -> Benchmark:
    """Add a benchmark from outside this package (a plugin): its descriptor and its gym ids."""
    if not isinstance(descriptor, Benchmark) or not descriptor.name:
        raise ValueError(f"register_benchmark needs a Benchmark instance with a name, got {descriptor!r}")
    BENCHMARKS.register(descriptor.name, descriptor, overwrite=overwrite)
    register_envs(descriptor)
    return descriptor


def get_benchmark(name: str) -> Benchmark:
    """The descriptor registered as ``name``; an unknown name raises naming the valid ones."""
    protocol.choose("benchmark", name, BENCHMARKS.available())
    return BENCHMARKS.factory(name)


def benchmark_names(*, records_demos: bool | None = None) -> tuple[str, ...]:
    """Registered benchmark names (only those with their own demonstration files if ``records_demos``)."""
    names = BENCHMARKS.available()
    if records_demos is not None:
        names = [n for n in names if get_benchmark(n).records_demos == records_demos]
    return tuple(names)
