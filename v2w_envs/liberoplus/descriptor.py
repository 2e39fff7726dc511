"""LIBERO-Plus's descriptor: LIBERO's tasks and splits, evaluated per catalog variant of seven factors."""

from __future__ import annotations

import hashlib

import numpy as np

from v2w_envs import protocol
from v2w_envs.benchmark import TaskUnit, by_field
from v2w_envs.libero.descriptor import LiberoBenchmark
from v2w_envs.liberoplus import catalogs
from v2w_envs.liberoplus.catalog import FACTORS

VARIANT_KEYS = {"catalog", "factors", "per_suite", "per_factor", "seed"}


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
    table_prefix = "libero_plus"
    position_offset = 10
    paper_catalog = "official (10,030)"  # the paper's rows: every official LIBERO-Plus variant

    def columns(self, *, factors: bool = True) -> list:
        """The suite columns, then (``factors``) one per perturbation factor."""
        cols = super().columns()
        return cols + ([by_field(k, h, "factor") for k, h in self.factor_columns] if factors else [])

    def catalog_label(self, variants: dict) -> str:
        return catalogs.label(variants)

    def variant_records(self, variants: dict, search_dirs=()) -> list[dict]:
        return catalogs.load_catalog(variants.get("catalog", catalogs.DEFAULT_CATALOG), search_dirs)

    def describe_variant(self, suite: str, variant) -> str:
        from v2w_envs.liberoplus import official

        return official.describe(official.lookup(suite, variant))

    def check_variants(self, where: str, variants) -> None:
        if not isinstance(variants, dict):
            raise ValueError(f"{where}: variants must be a mapping with keys {sorted(VARIANT_KEYS)}")
        protocol.check_keys(f"{where}: variants", variants, VARIANT_KEYS)
        for f in variants.get("factors", []):
            protocol.choose("factor", f, self.factors)
        ps = variants.get("per_suite", "all")
        if ps != "all" and (isinstance(ps, bool) or not isinstance(ps, int) or ps < 1):
            raise ValueError(f"{where}: variants.per_suite must be 'all' or a positive integer, got {ps!r}")
        pf = variants.get("per_factor")
        if pf is not None and (isinstance(pf, bool) or not isinstance(pf, int) or pf < 1):
            raise ValueError(f"{where}: variants.per_factor must be a positive integer (variants of each factor "
                             f"per suite), got {pf!r}")
        if pf is not None and "per_suite" in variants:
            raise ValueError(f"{where}: variants.per_factor (a seeded subsample per factor) and variants.per_suite "
                             "(evenly spaced over the factors) exclude each other; give one of them")
        seed = variants.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"{where}: variants.seed must be a non-negative integer, got {seed!r}")
        if "seed" in variants and pf is None:
            raise ValueError(f"{where}: variants.seed seeds the per_factor subsample; give variants.per_factor too")

    def task_units(self, task_suites, tasks, split: str | None, variants=None) -> list[TaskUnit]:
        """One unit per catalog variant; ``variants``: ``{"records": [...], "factors": [...],
        "per_suite": N|all}`` or ``{..., "per_factor": N, "seed": S}`` (:func:`seeded_subsample`)."""
        variants = variants or {}
        records = variants.get("records", [])
        factors = variants.get("factors", list(self.factors))
        per_suite = variants.get("per_suite", "all")
        per_factor = variants.get("per_factor")
        if variants.get("factors") is not None and records:
            present = {v["factor"] for v in records if v["suite"] in task_suites}
            empty = [f for f in factors if f not in present]
            if empty:
                catalog = variants.get("catalog", "liberoplus/catalog")
                raise ValueError(f"variants.factors: catalog {catalog!r} has no variant of {', '.join(empty)} in "
                                 f"suites {', '.join(task_suites)}. Factors it has there: "
                                 f"{', '.join(f for f in self.factors if f in present)}"
                                 + (" (the official ids of the others need LIBERO-Plus's assets: "
                                    "$V2W_LIBERO_PLUS_ASSETS)" if "official" in str(catalog) else "") + ".")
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
            if per_factor is not None:
                chosen = seeded_subsample(pool, int(per_factor), factors, int(variants.get("seed", 0)))
            elif per_suite == "all":
                chosen = pool
            else:
                chosen = _stratified(pool, int(per_suite), factors)
            for v in chosen:
                tid = v["task_id"]
                out.append(TaskUnit(s, tid, self.task_name(s, tid),
                                    {**self.task_env_kwargs(s, tid), "catalog": v.get("catalog", "procedural"),
                                     "factor": v["factor"], "variant": v["variant"]},
                                    tid in novel, factor=v["factor"], variant=v["variant"],
                                    first_trial=v.get("trial", 0)))
        return out


def seeded_subsample(pool: list[dict], n: int, factors, seed: int = 0) -> list[dict]:
    """``n`` variants of each factor (all if fewer), drawn without replacement, in catalog order.

    Per (seed, suite, factor) the draw is a NumPy ``default_rng`` seeded from a sha256 of
    ``"liberoplus/subsample/{seed}/{suite}/{factor}"``, over that factor's pool sorted by
    variant id, so the subsample is the same on every machine and a factor's draw does not
    depend on the others (or on which factors a suite lists).
    """
    out = []
    for f in factors:
        vs = sorted((v for v in pool if v["factor"] == f), key=lambda v: v["variant"])
        if not vs:
            continue
        digest = hashlib.sha256(f"liberoplus/subsample/{seed}/{vs[0]['suite']}/{f}".encode()).digest()
        rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
        picks = sorted(rng.choice(len(vs), size=min(n, len(vs)), replace=False)) if len(vs) > n else range(len(vs))
        out.extend(vs[int(i)] for i in picks)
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
