"""``v2w config list|show``: the training and study configs, resolved, with every field's doc and default.

    v2w config list
    v2w config show tiny                              # a bundled training config (base: chain merged)
    v2w config show tiny --set student.train.steps=50  # with overrides, checked like `v2w train --set`
    v2w config show quickstart                        # the quickstart's study; also v2w_cli/studies/NAME
    v2w config show path/to/my.yaml

Each line is ``key: value  # doc (default: ...)``; a field the file leaves out shows its default and says so.
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
STUDIES = HERE / "studies"


def study_names() -> list[str]:
    return ["quickstart", *sorted(p.stem for p in STUDIES.glob("*.yaml"))]


def _study_path(name: str) -> Path | None:
    if name == "quickstart":
        return HERE / "quickstart.yaml"
    if (STUDIES / f"{name}.yaml").exists():
        return STUDIES / f"{name}.yaml"
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.exists():
        import yaml

        data = yaml.safe_load(p.read_text())
        if isinstance(data, dict) and "model_config" in data:  # a study names its training config
            return p
    return None


def resolve(name: str, overrides: list[str] | None = None) -> tuple[type, dict]:
    """(schema class, checked config dict) of a training or study config name or path."""
    from v2w_policies.configs import BUNDLED, apply_overrides, load_config
    from v2w_policies.configs.schema import ConfigError, RunConfig, StudyConfig

    study = _study_path(name)
    if study is not None:
        if overrides:
            raise ConfigError("--set applies to training configs; a study's student stages take "
                              "`student_overrides`")
        from v2w_cli.quickstart import load_config as load_study

        import yaml

        load_study(study)  # checked whole (its training configs and student_overrides too)
        return StudyConfig, yaml.safe_load(study.read_text())  # as written: absent keys show as defaults
    if name not in BUNDLED and not Path(name).exists():
        raise ConfigError(f"unknown config {name!r}: training configs are {', '.join(BUNDLED)}; studies are "
                          f"{', '.join(study_names())}; or give a YAML path")
    return RunConfig, apply_overrides(load_config(name), overrides)


def render(cls, cfg: dict, indent: int = 0) -> list[str]:
    """``key: value  # doc (default: ...)`` lines of ``cfg`` against the section ``cls``."""
    import json

    from v2w_policies.configs.schema import REQUIRED, _section_type, default_of, fields_of, type_name

    lines, pad = [], "  " * indent
    for name, (tp, f) in fields_of(cls).items():
        default = default_of(f)
        doc = f.metadata.get("doc", "")
        sub = _section_type(tp)
        given = name in cfg
        value = cfg.get(name) if given else (None if default is REQUIRED else default)
        if sub is not None and (isinstance(value, dict) or (value is not None and not isinstance(value, dict))):
            lines.append(f"{pad}{name}:{'' if given else '  (default)'}  # {doc}")
            as_dict = value if isinstance(value, dict) else __import__("dataclasses").asdict(value)
            lines += render(sub, as_dict, indent + 1)
            continue
        if default is REQUIRED:
            note = "required"
        elif given:
            note = f"default: {json.dumps(_plain(default))}"
        else:
            note = "default, not in the file"
        shown = json.dumps(_plain(value))
        lines.append(f"{pad}{name}: {shown}  # {doc} ({type_name(tp)}; {note})")
    return lines


def _plain(x):
    import dataclasses

    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    return list(x) if isinstance(x, tuple) else x


def cmd_list(args) -> int:
    from v2w_policies.configs import BUNDLED

    print("training configs (v2w train --config NAME):", ", ".join(BUNDLED))
    print("studies (v2w quickstart --config):", ", ".join(study_names()))
    return 0


def cmd_show(args) -> int:
    cls, cfg = resolve(args.name, args.overrides)
    print(f"# {args.name}: {' '.join((cls.__doc__ or '').split())}")
    print("\n".join(render(cls, cfg)))
    return 0


def add_commands(subparsers) -> None:
    p = subparsers.add_parser("config", help="list the configs, or show one resolved with every field's doc")
    sub = p.add_subparsers(dest="config_command", metavar="ACTION")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
    s = sub.add_parser("list", help="the bundled training configs and the studies")
    s.set_defaults(func=cmd_list)
    s = sub.add_parser("show", help="a config resolved (base: chain, --set) with each field's doc and default")
    s.add_argument("name", help="training config (tiny, paper, ...), study (quickstart, ...) or a YAML path")
    s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a training-config entry, e.g. student.train.steps=50 (repeatable)")
    s.set_defaults(func=cmd_show)
