"""LIBERO-Plus variant catalogs as files: the stored procedural one, the official ids, or a user's file.

A suite's ``variants: {catalog: NAME|PATH, ...}`` names one; :func:`load_catalog` reads it as records
``{suite, task_id, factor, variant[, trial]}`` and :func:`label` is what results rows record about it
(``official`` or ``procedural``). The suite loader reaches this module only through the descriptor
(:meth:`LiberoPlusBenchmark.variant_records`, :meth:`~LiberoPlusBenchmark.catalog_label`).
"""

from __future__ import annotations

import csv
import functools
from pathlib import Path

import yaml

from v2w_envs.libero import paper
from v2w_envs import protocol
from v2w_envs.liberoplus.catalog import FACTORS

DEFAULT_CATALOG = "liberoplus/catalog"  # v2w_envs/liberoplus/catalog.yaml
OFFICIAL_CATALOG = "liberoplus/official"  # the official ids that run offline (v2w_envs/liberoplus/official.py)
ENVS_DIR = Path(__file__).resolve().parents[1]  # named catalogs "liberoplus/<name>" resolve here


def label(variants: dict) -> str:
    """``official`` for the official ids' catalog, else ``procedural``."""
    return "official" if variants.get("catalog", DEFAULT_CATALOG) == OFFICIAL_CATALOG else "procedural"


def load_catalog(name_or_path: str, search_dirs=()) -> list[dict]:
    """LIBERO-Plus variants: a list of records with ``suite, task_id, factor, variant`` (``trial`` optional).

    ``name_or_path`` is a file in one of ``search_dirs`` or in ``v2w_envs/`` (``.yaml``, ``.json`` or
    ``.csv``, with or without extension) or a path. A YAML/JSON file may be a list of records or a
    mapping with a ``variants`` list.
    """
    if name_or_path == OFFICIAL_CATALOG:
        return official_catalog()
    dirs = (*map(Path, search_dirs), ENVS_DIR)
    path = _find_file(name_or_path, (".yaml", ".yml", ".json", ".csv"), dirs)
    if path is None:
        raise ValueError(f"LIBERO-Plus variant catalog {name_or_path!r} not found (looked in "
                         f"{', '.join(map(str, dirs))} for .yaml/.json/.csv); the stored one is "
                         f"{DEFAULT_CATALOG!r}, written by `v2w plus catalog --write`")
    return [dict(r) for r in _read_catalog(str(path.resolve()), path.stat().st_mtime)]


def official_catalog() -> list[dict]:
    """The official LIBERO-Plus variants that run with the installed assets (LIBERO's, or
    ``$V2W_LIBERO_PLUS_ASSETS``), as catalog records; ``factor`` is the id's category."""
    from v2w_envs.liberoplus import official

    assets = official.resolve_assets()
    return [{"suite": r["suite"], "task_id": r["task_id"], "factor": r["category"], "variant": r["variant"],
             "trial": 0, "catalog": "official"}
            for s in paper.LIBERO_TASKS for r in official.variants(s) if not official.missing_files(r, assets)]


def _find_file(name_or_path: str, exts, dirs) -> Path | None:
    p = Path(name_or_path)
    if p.is_file():
        return p
    for d in dirs:
        for ext in ("",) + tuple(exts):
            cand = d / f"{name_or_path}{ext}"
            if cand.is_file():
                return cand
    return None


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
        protocol.choose("factor", factor, FACTORS)
        rec = {"suite": protocol.canonical_suite(str(r["suite"])), "task_id": int(r["task_id"]),
               "factor": factor, "variant": int(r["variant"])}
        if r.get("trial") not in (None, ""):
            rec["trial"] = int(r["trial"])
        out.append(rec)
    return tuple(out)
