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


# The installed packages of this project: a policy defined in them is a built-in.
PACKAGE_ROOTS = tuple(Path(__file__).resolve().parents[1] / name
                      for name in ("v2w_policies", "v2w_envs", "suites", "v2w_cli", "leaderboards"))


def package_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("vid2wam")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        import tomllib

        return tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["version"]


def _module_files(module_name: str) -> list[Path]:
    """The source files of an importable module: the file, or every .py of a package."""
    module = sys.modules.get(module_name)
    origin = getattr(module, "__file__", None)
    if origin is None and module is None:
        try:
            spec = importlib.util.find_spec(module_name)
        except (ImportError, ValueError):  # e.g. an interactive session's main module has no spec
            spec = None
        origin = spec.origin if spec else None
    if not origin or not Path(origin).is_file():
        return []
    path = Path(origin).resolve()
    if path.name == "__init__.py":
        return sorted(p for p in path.parent.rglob("*.py") if "__pycache__" not in p.parts)
    return [path]


def _target_module(target) -> str | None:
    if isinstance(target, str):
        return target.partition(":")[0] or None
    return getattr(target, "__module__", None)


def policy_identity(target, plugins=(), policy_args: dict | None = None) -> str:
    """What identifies a policy that has no checkpoint, in place of a checkpoint hash.

    A policy defined outside the package (in a ``--plugin`` or an installed third-party
    module) is ``src-<hash>``: a sha256 over the plugins' source files, the file that
    defines the policy, and the policy arguments, so editing the code (or changing a
    ``--policy-arg``) makes a new row instead of silently reusing the old episodes.
    A built-in is ``v<package version>``, plus ``+<hash of the arguments>`` when it has any.
    """
    import hashlib
    import json

    module = _target_module(target)
    own = _module_files(module) if module else []  # a script's own module: its file, via sys.modules
    args = json.dumps(policy_args or {}, sort_keys=True, default=str)
    if own and all(any(root in f.parents for root in PACKAGE_ROOTS) for f in own):
        version = f"v{package_version()}"
        return version if not policy_args else f"{version}+{hashlib.sha256(args.encode()).hexdigest()[:8]}"
    files = set(own)
    for plugin in plugins:
        files |= {Path(plugin).resolve()} if plugin.endswith(".py") or Path(plugin).is_file() else set(
            _module_files(plugin))
    h = hashlib.sha256(f"{module}:{getattr(target, '__qualname__', target)}".encode() + b"\0")
    for f in sorted(files):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    h.update(args.encode())
    return f"src-{h.hexdigest()[:16]}"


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
