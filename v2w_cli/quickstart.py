"""``v2w quickstart``: the main job, end to end, on the embedded default.

Stages (each one a ``v2w`` command, printed before it runs, so you can rerun or
vary any of them by hand):

1. ``data collect``   scripted-expert demos of the seen tasks
2. ``train idm``      inverse dynamics models (action and state)
3. ``train teacher``  the image-to-video flow-matching teacher, fine-tuned from the shipped pretrained
                      teacher (``--from-scratch``: pretrained here first, on the other tasks' demos)
4. ``distill``        teacher rollouts from seen and withheld first frames, IDM-labelled
5. ``train student``  Fast-WAM (real data only) and Vid2WAM (real + pseudo)
6. ``eval``           expert, Fast-WAM, Vid2WAM and teacher+IDM on seen and withheld tasks
7. ``leaderboard``    the tables, printed

A finished stage leaves ``OUT/.stages/<stage>.json`` with the command it ran; a
second run skips stages whose command is unchanged, and the training stages
resume from their last checkpoint if they were interrupted.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import yaml

from v2w_envs.benchmark import get_benchmark

DEFAULT_CONFIG = Path(__file__).resolve().parent / "quickstart.yaml"
# The study keys, their types and defaults (teacher_init, teacher_finetune, pretrain_demos_per_task,
# teacher_pretrain included) are StudyConfig's in v2w_policies/configs/schema.py (`v2w config show`).


def load_config(path: str | Path = DEFAULT_CONFIG) -> dict:
    """The study YAML at ``path``, checked against :class:`~v2w_policies.configs.schema.StudyConfig` (every
    key documented there, with its default), with the defaults filled in. Its training configs
    (``model_config``, ``idm_config``) and ``student_overrides`` are checked too, before any stage runs."""
    from v2w_policies.configs import apply_overrides
    from v2w_policies.configs import load_config as load_run_config
    from v2w_policies.configs.schema import ConfigError, StudyConfig, defaults_of, validate

    try:
        cfg = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ConfigError(f"{path}: not a readable study YAML ({e})") from None
    validate(StudyConfig, cfg, where=str(path))
    cfg = {**defaults_of(StudyConfig), **cfg}
    for key in ("model_config", "idm_config"):
        if cfg[key] is not None:
            run = load_run_config(cfg[key])
            if key == "model_config":
                apply_overrides(run, list(cfg["student_overrides"]))
                # the teacher's override lists are checked against the same config (a typo fails here)
                for overrides in ("teacher_finetune", "teacher_pretrain"):
                    apply_overrides(load_run_config(cfg[key]), list(cfg[overrides]))
    return cfg


def pretrain_task_ids(cfg: dict) -> list[int]:
    """The pretraining corpus's tasks: every task of the suite outside the study that the regime does not
    withhold (all of its split's withheld tasks stay out, not only the study's)."""
    from v2w_envs.data.builder import resolve_regime

    bench = get_benchmark(cfg["benchmark"])
    study = set(task_ids(cfg, cfg["seen_tasks"]) + task_ids(cfg, cfg["withheld_tasks"]))
    regime = resolve_regime(cfg["benchmark"], cfg["regime"], cfg["split"] if cfg["regime"] == "novel" else None)
    return [t for t in bench.task_ids(cfg["suite"]) if t not in study and not regime.is_novel(t)]


def teacher_stages(cfg: dict, regime: list[str], out: Path) -> list[tuple[str, list[str]]]:
    """The teacher's stages for ``teacher_init`` (see StudyConfig.teacher_init)."""
    init = cfg["teacher_init"]
    finetune = [x for kv in cfg["teacher_finetune"] for x in ("--set", kv)]
    stages = []
    if init == "shipped":
        from v2w_policies.pretrained import shipped

        split = cfg["split"] if cfg["regime"] == "novel" else None
        start = shipped("teacher", cfg["benchmark"], get_benchmark(cfg["benchmark"]).canonical_suite(cfg["suite"]),
                        cfg["regime"], split)
    elif init == "pretrain":
        corpus = str(out / "pretrain-data")
        start = str(out / "teacher-pretrain")
        data = regime[regime.index("--data") + 1]
        pre = [x for kv in cfg["teacher_pretrain"] for x in ("--set", kv)]
        no_tasks = regime[:regime.index("--tasks")] + regime[regime.index("--tasks") + 2:]
        no_tasks[no_tasks.index("--data") + 1:no_tasks.index("--data") + 2] = [corpus, data]
        stages += [
            ("pretrain-data", ["data", "collect", "--benchmark", cfg["benchmark"], "--suite", cfg["suite"],
                               "--tasks", ",".join(map(str, pretrain_task_ids(cfg))), "--demos-per-task",
                               str(cfg["pretrain_demos_per_task"]), "--image-size", str(cfg["image_size"]),
                               "--out", corpus]),
            ("teacher-pretrain", ["train", "teacher", "--pretrain", *no_tasks, *pre, "--out", start]),
        ]
    elif init == "scratch":
        return [("teacher", ["train", "teacher", *regime, "--out", str(out / "teacher")])]
    else:
        start = str(Path(init).resolve())
    return stages + [("teacher", ["train", "teacher", *regime, "--init-from", start, *finetune,
                                  "--out", str(out / "teacher")])]


def task_ids(cfg: dict, names: list) -> list[int]:
    """The study's task ``names`` (names or ids, as in its YAML) as task ids of its benchmark and suite."""
    return get_benchmark(cfg["benchmark"]).resolve_task_ids(cfg["suite"], names)


# Quickstart policy names that are a registered policy under another checkpoint and label.
POLICY_OF = {"vid2wam-oracle": "vid2wam"}
# The oracle-teacher student is an upper bound (simulator frames stand in for the teacher's), and says so.
ORACLE_LABEL = "vid2wam@oracle-upper-bound"


def plan(cfg: dict, out: Path) -> list[tuple[str, list[str]]]:
    """The study's stages in order, each ``(name, v2w argv)``, writing under ``out`` (``v2w quickstart``)."""
    seen, withheld = task_ids(cfg, cfg["seen_tasks"]), task_ids(cfg, cfg["withheld_tasks"])
    tasks = ",".join(str(t) for t in sorted(seen + withheld))
    data = str(out / "data")
    regime = ["--data", data, "--benchmark", cfg["benchmark"], "--suite", cfg["suite"], "--regime", cfg["regime"],
              *(["--split", cfg["split"]] if cfg["regime"] == "novel" else []),
              "--tasks", tasks, "--config", cfg["model_config"]]
    first_frames = ["--first-frame-trials", str(cfg["first_frame_trials"])]
    if cfg["first_frame_trial_start"]:
        first_frames += ["--first-frame-trial-start", str(cfg["first_frame_trial_start"])]
    seen_first = cfg["seen_first_frames"] or ("env" if cfg["regime"] == "low-data" else "demos")
    if seen_first != "demos":  # low-data: new init states; novel "none": withheld first frames only
        first_frames += ["--seen-first-frames", seen_first]
    student = [x for kv in cfg["student_overrides"] for x in ("--set", kv)]
    stages = [
        ("data", ["data", "collect", "--benchmark", cfg["benchmark"], "--suite", cfg["suite"],
                  "--tasks", ",".join(map(str, seen)), "--demos-per-task", str(cfg["demos_per_task"]),
                  "--image-size", str(cfg["image_size"]), "--out", data]),
        *idm_stages(cfg, regime, out / "idm"),
        *teacher_stages(cfg, regime, out),
        ("distill", ["distill", *regime, "--teacher", str(out / "teacher"), "--idm", str(out / "idm"),
                     *first_frames, "--out", str(out / "buffer")]),
        ("fastwam", ["train", "student", *regime, *student, "--variant", "fastwam", "--out", str(out / "fastwam")]),
        ("vid2wam", ["train", "student", *regime, *student, "--variant", "vid2wam", "--pseudo", str(out / "buffer"),
                     "--out", str(out / "vid2wam")]),
    ]
    if "vid2wam-oracle" in cfg["policies"]:
        # The upper bound on the teacher: the simulator renders the expert from the same first
        # frames, and the same IDM labels those frames (no true action enters the buffer).
        stages += [
            ("distill-oracle", ["distill", *regime, "--teacher", "oracle", "--idm", str(out / "idm"), *first_frames,
                                "--out", str(out / "buffer-oracle")]),
            ("vid2wam-oracle", ["train", "student", *regime, *student, "--variant", "vid2wam", "--pseudo",
                                str(out / "buffer-oracle"), "--out", str(out / "vid2wam-oracle")]),
        ]
    suite_file = out / "suite.yaml"
    db = str(out / "results.db")
    checkpoints = {"fastwam": ["--checkpoint", str(out / "fastwam")],
                   "vid2wam": ["--checkpoint", str(out / "vid2wam"), "--label", "vid2wam@learned"],
                   "vid2wam-oracle": ["--checkpoint", str(out / "vid2wam-oracle"), "--label", ORACLE_LABEL],
                   # The checkpoint hash identifies results: hash the teacher, pass the IDM beside it.
                   "teacher-idm": ["--checkpoint", str(out / "teacher"), "--policy-arg", f"idm={out / 'idm'}"],
                   "expert": [], "random": []}
    for name in cfg["policies"]:
        if name not in checkpoints:
            raise ValueError(f"quickstart policy {name!r} unknown; valid: {', '.join(checkpoints)}")
        stages.append(
            (
                f"eval-{name}",
                [
                    "eval",
                    str(suite_file),
                    "--policy",
                    POLICY_OF.get(name, name),
                    *checkpoints[name],
                    "--db",
                    db,
                    "--workers",
                    str(cfg["eval_workers"]),
                ],
            )
        )
    stages.append(("leaderboard", ["leaderboard", "--db", db, "--out", str(out / "leaderboard"), "--print",
                                   get_benchmark(cfg["benchmark"]).leaderboard_table + ",paired"]))
    return stages


def idm_stages(cfg: dict, regime: list[str], out: Path) -> list[tuple[str, list[str]]]:
    """The IDM stages: one ``train idm`` of both targets with ``model_config``; with ``idm_config``,
    the action IDM with that config and the state IDM with ``model_config`` (same folder)."""
    if not cfg["idm_config"] or cfg["idm_config"] == cfg["model_config"]:
        return [("idm", ["train", "idm", *regime, "--out", str(out)])]
    action = list(regime)
    action[action.index("--config") + 1] = cfg["idm_config"]
    return [("idm", ["train", "idm", *action, "--target", "action", "--out", str(out)]),
            ("idm-state", ["train", "idm", *regime, "--target", "state", "--out", str(out)])]


def write_suite(cfg: dict, out: Path) -> Path:
    """Write the study's eval suite (seen and withheld tasks, its trials) under ``out``; returns its path."""
    bm = get_benchmark(cfg["benchmark"])
    seen, withheld = task_ids(cfg, cfg["seen_tasks"]), task_ids(cfg, cfg["withheld_tasks"])
    suite = {
        "name": cfg["name"],
        "description": f"v2w quickstart: {cfg['benchmark']} {cfg['regime']} regime"
                       + (f", {cfg['split']} split" if cfg["regime"] == "novel" else "")
                       + f", {len(seen)} seen + {len(withheld)} withheld tasks",
        "benchmark": cfg["benchmark"],
        "regime": cfg["regime"],
        **({"split": cfg["split"]} if cfg["regime"] == "novel" else {}),
        **({"task_suites": [cfg["suite"]]} if bm.selectable_suites else {}),
        "tasks": [bm.task_key(cfg["suite"], t) for t in seen + withheld],
        "trials": cfg["eval_trials"],
        **({"trial_start": cfg["eval_trial_start"]} if cfg["eval_trial_start"] else {}),
        "image_size": cfg["image_size"],
        "min_episodes": cfg["eval_trials"] * (len(seen) + len(withheld)),
    }
    path = out / "suite.yaml"
    path.write_text(yaml.safe_dump(suite, sort_keys=False))
    return path


def run(config: str | Path = DEFAULT_CONFIG, out: str | Path = "runs/quickstart", force: bool = False,
        from_scratch: bool = False) -> int:
    from v2w_cli.main import main as v2w
    from v2w_policies.extras import require_models

    cfg = load_config(config)
    if from_scratch:
        cfg["teacher_init"] = "pretrain"
    require_models("v2w quickstart (it trains the IDM, the teacher and the students)")  # before any stage runs
    out = Path(out)
    (out / ".stages").mkdir(parents=True, exist_ok=True)
    write_suite(cfg, out)
    stages = plan(cfg, out)
    started = time.time()
    timings, reused = {}, {}
    for i, (name, argv) in enumerate(stages, 1):
        marker = out / ".stages" / f"{name}.json"
        done = json.loads(marker.read_text()) if marker.exists() else None
        print(f"\n[quickstart {i}/{len(stages)}] {name}: v2w {' '.join(argv)}", flush=True)
        if done and done.get("argv") == argv and not force:
            print(f"[quickstart] {name} already done ({done['seconds']:.0f} s, {done['finished']}); skipping")
            reused[name] = done["seconds"]
            continue
        t0 = time.time()
        code = v2w(argv)
        if code:
            print(f"[quickstart] stage {name!r} failed with exit code {code}; fix it and rerun `v2w quickstart` "
                  "(finished stages are kept)", file=sys.stderr)
            return code
        timings[name] = time.time() - t0
        marker.write_text(json.dumps({"argv": argv, "seconds": timings[name],
                                      "finished": time.strftime("%Y-%m-%d %H:%M:%S")}))
    total = time.time() - started
    print(f"\n[quickstart] done in {total / 60:.1f} min: " +
          ", ".join(f"{k} {v:.0f}s" for k, v in timings.items()))
    if reused:
        print(f"[quickstart] reused {len(reused)} finished stage(s) (their first run took "
              f"{sum(reused.values()) / 60:.1f} min): " + ", ".join(f"{k} {v:.0f}s" for k, v in reused.items()))
    for line in teacher_verdict(out):
        print(f"[quickstart] {line}")
    print(f"[quickstart] tables: {out / 'leaderboard' / 'tables'}/LEADERBOARD.md, "
          f"page: {out / 'leaderboard' / 'tables'}/index.html")
    return 0


def teacher_verdict(out: Path) -> list[str]:
    """The distill stage's quality gate on the learned teacher, for the summary (loud when it fails)."""
    from v2w_policies.training.quality import verdict_lines

    path = out / "buffer" / "quality.json"
    if not path.exists():
        return ["the learned teacher's quality gate did not run (no buffer/quality.json)"]
    return ["teacher quality gate: " + line for line in verdict_lines(json.loads(path.read_text())["summary"])]


def add_commands(subparsers) -> None:
    p = subparsers.add_parser("quickstart", help="the whole pipeline end to end at CPU scale, then the leaderboard",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default=str(DEFAULT_CONFIG), help="quickstart YAML (default: the embedded one)")
    p.add_argument("--out", default="runs/quickstart", help="working folder (default runs/quickstart)")
    p.add_argument("--force", action="store_true", help="rerun stages even if they finished before")
    p.add_argument("--from-scratch", action="store_true",
                   help="pretrain the teacher here (expert demos of every task outside the study that the regime "
                        "does not withhold, then `train teacher --pretrain`) instead of starting from the shipped "
                        "pretrained teacher; adds about an hour on 2 CPU cores")
    p.set_defaults(func=lambda a: run(a.config, a.out, a.force, a.from_scratch))
