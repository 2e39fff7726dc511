"""``v2w quickstart``: the main job, end to end, on the embedded default.

Stages (each one a ``v2w`` command, printed before it runs, so you can rerun or
vary any of them by hand):

1. ``data collect``   scripted-expert demos of the seen tasks
2. ``train idm``      inverse dynamics models (action and state)
3. ``train teacher``  the image-to-video flow-matching teacher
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
CONFIG_KEYS = {"benchmark", "suite", "split", "seen_tasks", "withheld_tasks", "demos_per_task", "image_size",
               "model_config", "first_frame_trials", "eval_trials", "eval_workers", "policies"}
# Optional keys and their defaults. The low-data regime has no withheld task: the
# teacher rolls out from `first_frame_trials` init states starting at
# `first_frame_trial_start` (none of them a demo's), and evaluation can start at
# `eval_trial_start` so it is held out from both. `idm_config` (default: `model_config`) is the
# action IDM's config, e.g. `tiny-idm` (the recipe at the paper's ValAcc bar, leaderboards/idm.md);
# when set, the state IDM trains in its own stage (`idm-state`) with `model_config`.
OPTIONAL_KEYS = {"name": "quickstart", "regime": "novel", "first_frame_trial_start": 0, "eval_trial_start": 0,
                 "student_overrides": [], "seen_first_frames": None, "idm_config": None}


def load_config(path: str | Path = DEFAULT_CONFIG) -> dict:
    cfg = yaml.safe_load(Path(path).read_text())
    unknown = set(cfg) - CONFIG_KEYS - set(OPTIONAL_KEYS)
    missing = CONFIG_KEYS - set(cfg)
    if unknown or missing:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}; "
                         f"valid keys: {', '.join(sorted(CONFIG_KEYS | set(OPTIONAL_KEYS)))}")
    cfg = {**OPTIONAL_KEYS, **cfg}
    if cfg["seen_first_frames"] not in (None, "demos", "env", "none"):
        raise ValueError(f"{path}: seen_first_frames {cfg['seen_first_frames']!r} unknown; valid: demos, env, none")
    if cfg["regime"] not in ("novel", "low-data"):
        raise ValueError(f"{path}: regime {cfg['regime']!r} unknown; valid: novel, low-data")
    if cfg["regime"] == "low-data" and cfg["withheld_tasks"]:
        raise ValueError(f"{path}: the low-data regime withholds no task; withheld_tasks must be empty")
    return cfg


def task_ids(cfg: dict, names: list) -> list[int]:
    return get_benchmark(cfg["benchmark"]).resolve_task_ids(cfg["suite"], names)


# Quickstart policy names that are a registered policy under another checkpoint and label.
POLICY_OF = {"vid2wam-oracle": "vid2wam"}
# The oracle-teacher student is an upper bound (simulator frames stand in for the teacher's), and says so.
ORACLE_LABEL = "vid2wam@oracle-upper-bound"


def plan(cfg: dict, out: Path) -> list[tuple[str, list[str]]]:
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
        ("teacher", ["train", "teacher", *regime, "--out", str(out / "teacher")]),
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


def run(config: str | Path = DEFAULT_CONFIG, out: str | Path = "runs/quickstart", force: bool = False) -> int:
    from v2w_cli.main import main as v2w
    from v2w_policies.extras import require_models

    cfg = load_config(config)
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
    print(f"[quickstart] tables: {out / 'leaderboard'}/LEADERBOARD.md, page: {out / 'leaderboard'}/index.html")
    return 0


def add_commands(subparsers) -> None:
    p = subparsers.add_parser("quickstart", help="the whole pipeline end to end at CPU scale, then the leaderboard",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default=str(DEFAULT_CONFIG), help="quickstart YAML (default: the embedded one)")
    p.add_argument("--out", default="runs/quickstart", help="working folder (default runs/quickstart)")
    p.add_argument("--force", action="store_true", help="rerun stages even if they finished before")
    p.set_defaults(func=lambda a: run(a.config, a.out, a.force))
