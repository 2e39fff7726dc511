"""Run configs as data files: ``tiny`` (CPU, minutes), ``tiny-idm`` (``tiny`` with the IDM recipe that
meets the paper's ValAcc bar on the quickstart's data, leaderboards/idm.md), ``play-idm`` (``tiny`` with a larger
IDM trunk trained on play data too: ValAcc at the bar, 80.6% with ``idm.project=true``, and better than a blind
label on the withheld tasks' frames, leaderboards/idm.md), ``broad-play-idm`` (``play-idm`` with play in the
scenes of the Meta-World tasks outside the study that the regime does not withhold too), ``libero-idm``
(``tiny`` with the LIBERO IDM recipe, leaderboards/idm_libero.md) and ``paper`` (the paper's sizes).

``load_config("tiny")`` reads the bundled YAML; any other string is a path.
``apply_overrides(cfg, ["student.train.steps=10", ...])`` edits dotted keys.
"""

from __future__ import annotations

import copy
import os

import yaml

HERE = os.path.dirname(__file__)
BUNDLED = ("tiny", "tiny-idm", "play-idm", "broad-play-idm", "libero-idm", "paper")


def load_config(name_or_path: str) -> dict:
    path = os.path.join(HERE, f"{name_or_path}.yaml") if name_or_path in BUNDLED else name_or_path
    if not os.path.exists(path):
        raise ValueError(
            f"unknown config {name_or_path!r}: bundled configs are {', '.join(BUNDLED)}, or give a YAML path"
        )
    with open(path) as f:
        cfg = yaml.safe_load(f)
    base = cfg.pop("base", None)
    if base:
        merged = load_config(base)
        _merge(merged, cfg)
        cfg = merged
    return cfg


def _merge(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def apply_overrides(cfg: dict, overrides: list[str] | None) -> dict:
    for item in overrides or []:
        if "=" not in item:
            raise ValueError(f"override {item!r} must look like key.sub=value")
        key, val = item.split("=", 1)
        node, last = config_node(cfg, key, what=f"override {item!r}")
        node[last] = yaml.safe_load(val)
    return cfg


def config_node(cfg: dict, key: str, what: str | None = None) -> tuple[dict, str]:
    """``"student.train.steps"`` -> (the ``student.train`` section, ``"steps"``); the sections must exist."""
    node, parts = cfg, key.split(".")
    for p in parts[:-1]:
        if not isinstance(node.get(p), dict):
            raise ValueError(f"{what or key}: {p!r} is not a section of the config")
        node = node[p]
    return node, parts[-1]
