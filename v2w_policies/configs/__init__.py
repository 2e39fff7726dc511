"""Run configs as data files: ``tiny`` (CPU, minutes), ``tiny-idm`` (``tiny`` with the IDM recipe that
meets the paper's ValAcc bar on the quickstart's data, leaderboards/tables/idm.md), ``play-idm`` (``tiny`` with a larger
IDM trunk trained on play data too: ValAcc at the bar, 80.6% with ``idm.project=true``, and better than a blind
label on the withheld tasks' frames, leaderboards/tables/idm.md), ``broad-play-idm`` (``play-idm`` with play in the
scenes of the Meta-World tasks outside the study that the regime does not withhold too), ``libero-idm``
(``tiny`` with the LIBERO IDM recipe, leaderboards/tables/idm_libero.md) and ``paper`` (the paper's sizes).

``load_config("tiny")`` reads the bundled YAML (any other string is a path), merges its ``base:`` chain and
checks the result against :class:`~v2w_policies.configs.schema.RunConfig`; ``apply_overrides(cfg,
["student.train.steps=10", ...])`` edits dotted keys and checks again. An unknown key, a wrong type or a value
that would not train raises :class:`~v2w_policies.configs.schema.ConfigError` before any data is read.
"""

from __future__ import annotations

import copy
import os

import yaml

from v2w_policies.configs.schema import ConfigError, RunConfig, field_at, validate

HERE = os.path.dirname(__file__)
# The bundled configs are the YAML files of this folder, listed once.
BUNDLED = tuple(sorted(f[:-5] for f in os.listdir(HERE) if f.endswith(".yaml")))

__all__ = ["BUNDLED", "ConfigError", "apply_overrides", "check_config", "config_node", "load_config",
           "read_yaml_chain"]


def _resolve(name_or_path: str, relative_to: str | None = None) -> str:
    if name_or_path in BUNDLED:
        return os.path.join(HERE, f"{name_or_path}.yaml")
    if relative_to and not os.path.isabs(name_or_path):
        near = os.path.join(os.path.dirname(relative_to), name_or_path)
        if os.path.exists(near):
            return near
    if not os.path.exists(name_or_path):
        raise ValueError(
            f"unknown config {name_or_path!r}: bundled configs are {', '.join(BUNDLED)}, or give a YAML path"
        )
    return name_or_path


def read_yaml_chain(name_or_path: str, _chain: tuple[str, ...] = (), _from: str | None = None) -> dict:
    """The YAML of ``name_or_path`` merged over its ``base:`` chain (no schema check). A ``base:`` that
    leads back to a file of the chain raises, naming the cycle."""
    path = os.path.realpath(_resolve(name_or_path, _from))
    if path in _chain:
        names = [os.path.basename(p) for p in (*_chain, path)]
        raise ConfigError(f"config `base:` cycle: {' -> '.join(names)}")
    try:
        with open(path) as f:
            cfg = yaml.safe_load(f)
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: not a readable YAML file ({e})") from None
    if not isinstance(cfg, dict):
        raise ConfigError(f"{path}: a config must be a mapping of keys, got {type(cfg).__name__}")
    base = cfg.pop("base", None)
    if base is not None:
        if not isinstance(base, str) or not base:
            raise ConfigError(f"{path}: `base` must be a config name or path, got {base!r}")
        merged = read_yaml_chain(base, (*_chain, path), path)
        _merge(merged, cfg)
        cfg = merged
    return cfg


def load_config(name_or_path: str) -> dict:
    """The checked config ``name_or_path`` as a plain dict (what the stages read)."""
    cfg = read_yaml_chain(name_or_path)
    check_config(cfg, where=str(name_or_path))
    return cfg


def check_config(cfg: dict, where: str = "") -> RunConfig:
    """``cfg`` as a :class:`RunConfig`; :class:`ConfigError` naming the first key that would not run."""
    return validate(RunConfig, cfg, where=where)


def _merge(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def apply_overrides(cfg: dict, overrides: list[str] | None, check: bool = True) -> dict:
    """Set each ``key.sub=value`` (the value read as YAML) in ``cfg``; the key must be one of the schema's,
    and the result is checked whole."""
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key.sub=value")
        key, val = item.split("=", 1)
        field_at(RunConfig, key.strip())  # unknown key: raises with the nearest valid one
        try:
            value = yaml.safe_load(val)
        except yaml.YAMLError as e:
            raise ConfigError(f"override {item!r}: the value is not valid YAML ({e})") from None
        node, last = config_node(cfg, key.strip(), what=f"override {item!r}", create=True)
        node[last] = value
    if check and overrides:
        check_config(cfg, where="--set " + " ".join(overrides))
    return cfg


def config_node(cfg: dict, key: str, what: str | None = None, create: bool = False) -> tuple[dict, str]:
    """``"student.train.steps"`` -> (the ``student.train`` section, ``"steps"``); the sections must exist
    (``create``: sections the schema has but the config leaves out are added)."""
    node, parts = cfg, key.split(".")
    for p in parts[:-1]:
        if create and node.get(p) is None:
            node[p] = {}
        if not isinstance(node.get(p), dict):
            raise ConfigError(f"{what or key}: {p!r} is not a section of the config")
        node = node[p]
    return node, parts[-1]
