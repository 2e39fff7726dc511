"""LIBERO-PRO's descriptor: LIBERO's tasks, ids and splits, evaluated under six perturbation factors."""

from __future__ import annotations

from v2w_envs import protocol
from v2w_envs.benchmark import LeaderboardTable, TaskUnit, by_field, total_column
from v2w_envs.libero.descriptor import LiberoBenchmark
from v2w_envs.liberopro.factors import FACTORS

VARIANT_KEYS = {"factors", "variants"}


class LiberoProBenchmark(LiberoBenchmark):
    name = "libero-pro"
    title = "LIBERO-PRO"
    # One id serves both regimes: each episode passes its regime.
    envs = {"Vid2WAM/LiberoPro-v0": ("v2w_envs.liberopro.env:LiberoProEnv", {})}
    factors = FACTORS
    records_demos = False  # trained on LIBERO's demonstrations
    leaderboard_table = "libero_pro"
    factor_columns = tuple(zip(FACTORS, ("Lang.", "Object", "Swap", "Position", "Task", "Distractor")))

    def leaderboard_tables(self) -> tuple[LeaderboardTable, ...]:
        """One table: a column per suite and per factor, and overall, sectioned by regime."""
        # factor column keys are prefixed: "object" is both a suite and a factor
        cols = (*self.columns(), *(by_field(f"factor_{k}", h, "factor", k) for k, h in self.factor_columns),
                total_column())
        return (LeaderboardTable(
            "libero_pro", "LIBERO-PRO (suite x perturbation)", cols, episodes="not-withheld-only",
            main_split=self.main_split, position=25,
            caption="Success rates (%) on LIBERO's tasks under LIBERO-PRO's perturbations (its BDDL files and "
                    "init states). The paper reports no LIBERO-PRO numbers."),)

    def variant_records(self, variants: dict, search_dirs=()) -> list[dict]:
        """No catalog file: the variants are the installed problem folders (``task_units`` lists them)."""
        return []

    def check_variants(self, where: str, variants) -> None:
        if variants is None:
            return
        if not isinstance(variants, dict):
            raise ValueError(f"{where}: variants must be a mapping with keys {sorted(VARIANT_KEYS)}")
        protocol.check_keys(f"{where}: variants", variants, VARIANT_KEYS)
        for f in variants.get("factors", []):
            protocol.choose("factor", f, self.factors)
        which = variants.get("variants", "first")
        if which not in ("first", "all"):
            raise ValueError(f"{where}: variants.variants must be 'first' (variant 0 of each factor) or 'all', "
                             f"got {which!r}")

    def task_units(self, task_suites, tasks, split: str | None, variants=None) -> list[TaskUnit]:
        """One unit per (task, factor, variant): ``variants`` ``{"factors": [...], "variants": first|all}``."""
        from v2w_envs.liberopro.factors import installed_variants

        variants = variants or {}
        factors = variants.get("factors", list(self.factors))
        which = variants.get("variants", "first")
        out = []
        for unit in super().task_units(task_suites, tasks, split):
            for f in factors:
                n = len(installed_variants(unit.suite, f))
                for v in range(n if which == "all" else min(n, 1)):
                    out.append(TaskUnit(unit.suite, unit.task_id, unit.task_name,
                                        {**unit.env_kwargs, "factor": f, "variant": v}, unit.novel, factor=f,
                                        variant=v))
        return out


LIBERO_PRO = LiberoProBenchmark()
