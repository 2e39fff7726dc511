"""Plugins and policy configs: what a worker needs to rebuild the policy.

A plugin (``--plugin my_policy.py`` or ``--plugin my_pkg.policies``) registers
policies when imported. Every process that runs episodes imports the same
plugins *before* it unpickles anything, because a pickled policy factory is a
reference to a class or function inside the plugin module.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from v2w_policies import registry


def resolve_plugin(plugin: str) -> str:
    """A file plugin as an absolute path (workers may start in another directory); a module name as given."""
    path = Path(plugin)
    if plugin.endswith(".py") or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f"plugin file {plugin!r} does not exist")
        return str(path.resolve())
    return plugin


def import_plugin(plugin: str):
    """Import a plugin by dotted module name or by file path (``my_policy.py``)."""
    path = Path(plugin)
    if plugin.endswith(".py") or path.is_file():
        path = Path(resolve_plugin(plugin))
        name = path.stem
        resolved = str(path.resolve())
        existing = sys.modules.get(name)
        if existing is not None and getattr(existing, "__file__", None) == resolved:
            return existing
        spec = importlib.util.spec_from_file_location(name, resolved)
        module = importlib.util.module_from_spec(spec)
        # Registered under its stem so objects defined there pickle by reference
        # into worker processes, which import the same file under the same name.
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        return module
    try:
        return importlib.import_module(plugin)
    except ModuleNotFoundError as err:
        if err.name and plugin.startswith(err.name):
            raise ValueError(f"plugin {plugin!r}: no module named {err.name!r} (give a dotted module name "
                             "importable from here, or a path to a .py file)") from err
        raise


def factory_target(name: str):
    """The registry entry for ``name`` (a callable or a "module:attr" string)."""
    return registry.entry(name)


def parse_policy_args(items: list[str] | None) -> dict:
    """``["k=v", ...]`` -> dict; values are parsed as YAML scalars (``3``, ``0.5``, ``true``, ``[1, 2]``)."""
    import yaml

    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--policy-arg expects key=value, got {item!r}")
        out[key.strip()] = yaml.safe_load(value) if value.strip() else ""
    return out


@dataclass
class PolicyConfig:
    name: str
    label: str
    target: Any  # registry entry: "module:attr" or a picklable callable
    kwargs: dict
    plugins: tuple[str, ...] = ()

    def build(self):
        target = self.target
        if not isinstance(target, str) and registry.is_registered(self.name):
            target = registry.entry(self.name)  # the worker's own (plugin-imported) registration
        factory = registry.load_factory(target)
        try:
            return factory(**self.kwargs)
        except TypeError as err:
            raise ValueError(f"could not build policy {self.name!r} with arguments {self.kwargs}: {err}") from err



def import_plugins(plugins, sys_path=()) -> None:
    """What every worker does first: the parent's import path, then each plugin."""
    import os

    for p in reversed(list(sys_path)):
        if p not in sys.path and os.path.isdir(p):
            sys.path.insert(0, p)
    for plugin in plugins:
        import_plugin(plugin)
