"""LIBERO-Plus's descriptor: LIBERO's tasks and splits, evaluated per catalog variant of seven factors."""

from __future__ import annotations

from v2w_envs import protocol
from v2w_envs.benchmark import TaskUnit
from v2w_envs.libero.descriptor import LiberoBenchmark
from v2w_envs.liberoplus.catalog import FACTORS

VARIANT_KEYS = {"catalog", "factors", "per_suite"}


class LiberoPlusBenchmark(LiberoBenchmark):
    name = "libero-plus"
    title = "LIBERO-Plus"
    # One id serves both regimes: each episode passes its regime.
    envs = {"Vid2WAM/LiberoPlus-v0": ("v2w_envs.liberoplus.env:LiberoPlusEnv", {})}
    default_trials = 1  # a variant fixes its init state; more trials repeat it from the next ones
    trials_wrap = True
    factors = FACTORS
    records_demos = False  # trained on LIBERO's demonstrations
    leaderboard_table = "libero_plus"
    # Leaderboard columns (id, header) after the suites: one per factor.
    factor_columns = tuple(zip(FACTORS, ("Cam.", "Robot", "Lang.", "Light", "BG", "Noise", "Layout")))

    def check_variants(self, where: str, variants) -> None:
        if not isinstance(variants, dict):
            raise ValueError(f"{where}: variants must be a mapping with keys {sorted(VARIANT_KEYS)}")
        protocol.check_keys(f"{where}: variants", variants, VARIANT_KEYS)
        for f in variants.get("factors", []):
            protocol.choose("factor", f, self.factors)
        ps = variants.get("per_suite", "all")
        if ps != "all" and (isinstance(ps, bool) or not isinstance(ps, int) or ps < 1):
            raise ValueError(f"{where}: variants.per_suite must be 'all' or a positive integer, got {ps!r}")

    def task_units(self, task_suites, tasks, split: str | None, variants=None) -> list[TaskUnit]:
        """One unit per catalog variant; ``variants``: ``{"records": [...], "factors": [...], "per_suite": N|all}``."""
        variants = variants or {}
        records = variants.get("records", [])
        factors = variants.get("factors", list(self.factors))
        per_suite = variants.get("per_suite", "all")
        novel = self.novel_task_ids(split)
        out = []
        for s in task_suites:
            pool = [v for v in records if v["suite"] == s and v["factor"] in factors]
            if tasks == "novel":
                pool = [v for v in pool if v["task_id"] in novel]
            elif tasks == "seen":
                pool = [v for v in pool if v["task_id"] not in novel]
            elif isinstance(tasks, (list, dict)):
                ids = tasks.get(s, []) if isinstance(tasks, dict) else tasks
                pool = [v for v in pool if v["task_id"] in ids]
            for v in pool if per_suite == "all" else _stratified(pool, int(per_suite), factors):
                tid = v["task_id"]
                out.append(TaskUnit(s, tid, self.task_name(s, tid),
                                    {**self.task_env_kwargs(s, tid), "catalog": v.get("catalog", "procedural"),
                                     "factor": v["factor"], "variant": v["variant"]},
                                    tid in novel, factor=v["factor"], variant=v["variant"],
                                    first_trial=v.get("trial", 0)))
        return out


def _stratified(pool: list[dict], n: int, factors) -> list[dict]:
    """``n`` variants spread evenly over the factors present, evenly spaced within each."""
    by_factor = {f: [v for v in pool if v["factor"] == f] for f in factors}
    by_factor = {f: vs for f, vs in by_factor.items() if vs}
    if not by_factor:
        return []
    share, extra = divmod(n, len(by_factor))
    out = []
    for i, (f, vs) in enumerate(by_factor.items()):
        k = min(len(vs), share + (1 if i < extra else 0))
        out.extend(vs[int(j * len(vs) / k)] for j in range(k)) if k else None
    return out


LIBERO_PLUS = LiberoPlusBenchmark()
