"""Action-IDM study: validation accuracy and the error on withheld tasks' oracle frames.

For every variant (a name and ``--set``-style config overrides) it trains an IDM on the
study's seen-task demonstrations only (the regime builder's ``idm`` consumer: a withheld
task's trajectory never reaches it), then reports

* the paper's validation numbers on the held-out split (``N_val = min(floor(0.05 N), 2000)``):
  Smooth L1 in normalised space, ValAcc (every dimension within 0.05), L1;
* the same ValAcc and L1 on the withheld tasks' oracle frames: the simulator rolls the
  scripted expert out from each withheld first frame and the IDM labels those frames, where
  the pseudo buffer's ``oracle`` rung uses it (frames whose ``t + d`` lies past the rollout
  are left out, as in the buffer's action mask);
* two baselines on the same frames: the training-mean action and the task-and-step average
  action of the seen demos (the IDM should beat both).

Writes ``leaderboards/tables/idm.md`` (or ``--out``) and a JSON of every number. Usage::

    python benchmarks/idm_study.py --base runs/quickstart \\
        --variant "default:" --variant "d3-64px:idm.frame_offset=3,idm.view_size=[64,64]"

``--base`` must hold the quickstart's demonstrations (``data/``, from ``v2w quickstart`` or its
``data collect`` stage); ``--config`` a quickstart-style YAML (the tasks, split and model config).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]


def selection(cfg: dict, base: Path, data: str | None = None) -> dict:
    """The builder's selection the quickstart's ``train idm`` stage uses."""
    from v2w_cli.quickstart import task_ids

    tasks = sorted(task_ids(cfg, cfg["seen_tasks"]) + task_ids(cfg, cfg["withheld_tasks"]))
    return {"data": data or str(base / "data"), "benchmark": cfg["benchmark"], "suite": cfg["suite"],
            "regime": cfg["regime"], "split": cfg["split"] if cfg["regime"] == "novel" else None, "tasks": tasks}


def parse_variant(text: str) -> tuple[str, list[str]]:
    """``"name:key=v,key2=[1,2]"`` -> ("name", ["key=v", "key2=[1,2]"]) (commas inside brackets kept)."""
    name, _, body = text.partition(":")
    if not name:
        raise ValueError(f"variant {text!r} needs a name before ':'")
    items, depth, cur = [], 0, ""
    for ch in body:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
        else:
            cur += ch
    if cur:
        items.append(cur)
    return name, [i.strip() for i in items if i.strip()]


def oracle_rollouts(cfg: dict, sel: dict, view_size, trials: int, num_frames: int) -> list[dict]:
    """The withheld tasks' oracle frames at the IDM's view size, with the expert's true actions."""
    from v2w_policies.training.data import regime_dataset
    from v2w_policies.training.sim_teachers import OracleTeacher

    firsts = regime_dataset(**sel).first_frames(trials=range(trials), which="withheld")
    oracle = OracleTeacher(view_size=tuple(view_size), image_size=int(cfg["image_size"]))
    out = []
    for ep in firsts:
        frames, actions, _ = oracle.rollout(ep, num_frames)
        out.append({"task_id": int(ep.task_id), "trial": int(ep.trial), "frames": frames, "actions": actions})
    return out


def score(pred, true, mask, tol: float = 0.05) -> dict:
    import numpy as np

    from v2w_policies.models.idm import val_accuracy

    p, t = np.asarray(pred)[mask], np.asarray(true)[mask]
    return {"val_acc": val_accuracy(p, t, tol), "l1": float(np.abs(p - t).mean()), "n": int(len(t))}


def task_step_mean(episodes, rows=None):
    """{(task_id, t): mean action at step t over that task's demos} and the overall mean, over the
    ``(episode, t)`` ``rows`` (default: every step of every episode)."""
    import numpy as np

    if rows is None:
        rows = [(i, t) for i, e in enumerate(episodes) for t in range(len(e.actions))]
    acc: dict = {}
    for i, t in rows:
        acc.setdefault((int(episodes[i].task_id), int(t)), []).append(episodes[i].actions[t])
    return {k: np.mean(v, 0) for k, v in acc.items()}, np.mean([episodes[i].actions[t] for i, t in rows], 0)


def val_baselines(episodes, seed: int, tol: float = 0.05) -> dict:
    """ValAcc of blind predictors on the IDM's validation split (the same rows, ``idm_split``):

    * ``step_average``: the task-and-step average action of the training rows;
    * ``previous``: the action one recorded step earlier in the same episode;
    * ``neighbour_mean``: the mean of the actions one step before and after (what an IDM that
      recognises the frame and interpolates its neighbouring training frames would give).
    They show how far reading the motion has to go beyond recalling the training frames."""
    import numpy as np

    from v2w_policies.models.idm import val_accuracy
    from v2w_policies.training.data import idm_split

    _, val, train, _ = idm_split(episodes, seed)
    means, overall = task_step_mean(episodes, train)

    def at(i, t):
        return episodes[i].actions[int(np.clip(t, 0, episodes[i].length - 1))]

    truth = np.stack([episodes[i].actions[t] for i, t in val])
    step = np.stack([means.get((int(episodes[i].task_id), int(t)), overall) for i, t in val])
    prev = np.stack([at(i, t - 1) for i, t in val])
    nxt = np.stack([at(i, t + 1) for i, t in val])
    return {"step_average": val_accuracy(step, truth, tol), "previous": val_accuracy(prev, truth, tol),
            "neighbour_mean": val_accuracy((prev + nxt) / 2, truth, tol), "n": int(len(val)), "seed": int(seed)}


def project_trained(model, episodes, cfg: dict) -> dict:
    """A trained IDM without bounds, as ``idm.project`` would have built it: the bounds of its training
    actions (the same split, ``cfg``'s seed) set on ``model``; returns the validation ValAcc and L1 of the
    projected predictions (the validation loss is the raw output's, so it is unchanged)."""
    import torch

    from v2w_policies.models.idm import target_space, val_accuracy
    from v2w_policies.training.data import IDMSamples, make_frames
    from v2w_policies.training.pipeline import idm_view_size

    samples = IDMSamples(make_frames(episodes, cfg, idm_view_size(cfg)), "action", int(model.config.frame_offset),
                         int(cfg.get("seed", 0)))
    model.register_to_config(**target_space(samples.train_targets))
    x, y = samples.batch(samples.val)
    with torch.no_grad():
        p = torch.cat([model.predict(x[s : s + 64]) for s in range(0, len(x), 64)])
    return {"val_acc": val_accuracy(p, y), "val_l1": float((p - y).abs().mean()), "projected_after_training": True}


def run_variant(name, overrides, cfg_study, base: Path, trials: int, num_frames: int, log=print,
                trained: str | None = None, resume: bool = False) -> dict:
    """Train an IDM (or, with ``trained``, score an IDM a pipeline already trained there) and score it.
    ``resume``: go on from ``<base>/idm-study/<name>``'s last checkpoint (a stopped run of the same variant)."""
    import numpy as np
    import torch

    from v2w_policies.configs import apply_overrides, load_config
    from v2w_policies.training.data import load_trajectories
    from v2w_policies.training.pipeline import idm_view_size, load_idm, train_idm

    from v2w_cli.quickstart import task_ids
    from v2w_policies.training.play import idm_play

    cfg = apply_overrides(load_config(cfg_study["model_config"]), overrides)
    sel = selection(cfg_study, base)
    episodes = load_trajectories("idm", **sel)
    t0 = time.time()
    play = idm_play(cfg, sel, episodes, log=log)  # seen tasks' envs only (LeakError otherwise)
    play_seconds = time.time() - t0
    withheld_ids = set(task_ids(cfg_study, cfg_study["withheld_tasks"]))
    leaked = sorted({int(e.task_id) for e in episodes + play} & withheld_ids)
    if leaked:  # the builder and the play path guarantee it; the study checks it again before training
        raise RuntimeError(f"withheld tasks {leaked} reached the IDM's training data")
    if trained:  # the pipeline's own IDM: its best validation numbers and its wall time if recorded
        out = Path(trained)
        res = {"best": json.loads((out / "action" / "best.json").read_text())}
        stage = out.parent / ".stages" / "idm.json"
        seconds = json.loads(stage.read_text())["seconds"] if stage.exists() else float("nan")
    else:
        out = base / "idm-study" / name
        t0 = time.time()
        res = train_idm(episodes, cfg, str(out), "action", resume=resume, play=play)
        seconds = time.time() - t0
    model = load_idm(str(out), "action")
    if trained and cfg["idm"].get("project") and model.config.output_low is None:
        res["best"] = {**res["best"], **project_trained(model, episodes, cfg)}
    d = int(model.config.frame_offset)
    rolls = oracle_rollouts(cfg_study, sel, idm_view_size(cfg), trials, num_frames)
    means, overall = task_step_mean(episodes)
    preds, trues, masks, ts_base, mean_base = [], [], [], [], []
    with torch.no_grad():
        for r in rolls:
            T = len(r["frames"])
            preds.append(model.label_video(r["frames"]))
            trues.append(r["actions"])
            masks.append(np.arange(T) + d < T)
            # the withheld task's mirror is seen, but its own steps are not: the baseline uses all seen tasks' steps
            ts_base.append(np.stack([np.mean([v for (tid, s), v in means.items() if s == t] or [overall], 0)
                                     for t in range(T)]))
            mean_base.append(np.repeat(overall[None], T, 0))
    P, Y, M = (np.concatenate(x) for x in (preds, trues, masks))
    best = res["best"]
    row = {
        "name": name, "overrides": overrides, "seconds": seconds,
        "frame_offset": d, "view_size": list(idm_view_size(cfg)), "steps": int(cfg["idm"]["train"]["steps"]),
        "n_train": best.get("n_train"), "n_val": best.get("n_val"), "train_episodes": len(episodes),
        "train_tasks": sorted({int(e.task_id) for e in episodes}),
        "play_episodes": len(play), "play_steps": int(sum(e.length for e in play)),
        "play_tasks": sorted({int(e.task_id) for e in play}), "play_seconds": play_seconds,
        "val_loss": best["val_loss"], "val_acc": best["val_acc"], "val_l1": best["val_l1"], "best_step": best["step"],
        "withheld": score(P, Y, M),
        "withheld_step_mean": score(np.concatenate(ts_base), Y, M),
        "withheld_train_mean": score(np.concatenate(mean_base), Y, M),
        "withheld_rollouts": len(rolls), "withheld_tasks": sorted(withheld_ids),
        "val_baselines": val_baselines(episodes, int(cfg.get("seed", 0))),
        "finished_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "load_avg_1min": round(os.getloadavg()[0], 1),
    }
    log(f"[idm-study] {name}: ValAcc {row['val_acc']:.3f}, val L1 {row['val_l1']:.4f}; withheld oracle frames "
        f"ValAcc {row['withheld']['val_acc']:.3f}, L1 {row['withheld']['l1']:.4f} ({seconds:.0f} s)")
    return row


def write_report(rows: list[dict], path: Path, cfg_study: dict, config_path: str, note: str = "") -> None:
    """The study's table at ``path`` and, beside it, ``<stem>.meta.json``: what the table quotes of the
    study's config and the note, so ``python -m leaderboards.rebuild`` rebuilds it from the committed files."""
    from leaderboards.study_tables import idm_study_meta, idm_study_report
    from leaderboards.tables_api import write_json, write_markdown

    meta = idm_study_meta(cfg_study, config_path, note)
    write_json(meta, Path(path).with_suffix(".meta.json"), indent=2)
    write_markdown(idm_study_report(json.loads(json.dumps(rows, default=str)), meta), path)


def report_path(cfg_study: dict) -> Path:
    """The study's report: Meta-World's is ``idm.md`` (the first), the others ``idm_<benchmark>.md``."""
    bench = cfg_study["benchmark"]
    return ROOT / "leaderboards" / "tables" / ("idm.md" if bench == "metaworld" else f"idm_{bench}.md")


def merge_rows(earlier: list[dict], new: list[dict]) -> list[dict]:
    """The report's rows after a run: the earlier rows in their order, a row of the same variant name
    replaced by the new one in its place, the other new rows appended."""
    by_name = {r["name"]: r for r in new}
    merged = [by_name.pop(r["name"], r) for r in earlier]
    return merged + [r for r in new if r["name"] in by_name]


def main() -> int:
    from leaderboards.tables_api import write_json
    from v2w_cli.quickstart import DEFAULT_CONFIG, load_config

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(DEFAULT_CONFIG), help="quickstart-style study YAML")
    ap.add_argument("--base", default="runs/quickstart", help="folder holding data/ (the demonstrations)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=V,...",
                    help="an IDM to train: a name and config overrides (repeatable; default: the config as is)")
    ap.add_argument("--withheld-trials", type=int, default=10, help="withheld first frames (init states) per task")
    ap.add_argument("--num-frames", type=int, default=120, help="oracle rollout length (frames)")
    ap.add_argument("--out", default=None,
                    help="report path (default: leaderboards/tables/idm.md for a Meta-World study, "
                         "leaderboards/tables/idm_<benchmark>.md otherwise)")
    ap.add_argument("--note", default=None,
                    help="a paragraph added to the report under the table (default: the note of --out's "
                         "<stem>.meta.json, kept from the earlier call)")
    ap.add_argument("--trained", default=None, metavar="IDM_DIR",
                    help="score this already trained IDM (e.g. a study's --base/idm, trained with the config's "
                         "overrides) instead of training one; one --variant names it")
    ap.add_argument("--resume", action="store_true",
                    help="go on from the variant's last checkpoint under --base/idm-study/<name> (a stopped run); "
                         "its train time then counts this invocation only")
    ap.add_argument("--report-from", nargs="+", default=None, metavar="JSON",
                    help="only render the table from earlier runs' JSON files (their rows, in order)")
    ap.add_argument("--fresh", action="store_true",
                    help="a table of this run's rows only (default: add them to the rows already in --out's JSON, "
                         "replacing a row of the same variant name)")
    args = ap.parse_args()
    cfg_study = load_config(args.config)
    config_rel = os.path.relpath(args.config, ROOT)
    out = Path(args.out) if args.out else report_path(cfg_study)
    if args.report_from:
        rows = [r for p in args.report_from for r in json.loads(Path(p).read_text())]
        if Path(args.base, "data").is_dir() and any("val_baselines" not in r for r in rows):
            from v2w_policies.configs import apply_overrides, load_config as model_config
            from v2w_policies.training.data import load_trajectories

            episodes = load_trajectories("idm", **selection(cfg_study, Path(args.base)))
            for r in rows:  # rows from before the baselines existed: same data, the row's seed
                if "val_baselines" not in r:
                    seed = apply_overrides(model_config(cfg_study["model_config"]), r["overrides"]).get("seed", 0)
                    r["val_baselines"] = val_baselines(episodes, int(seed))
    else:
        base = Path(args.base)
        if not (base / "data").is_dir():
            raise SystemExit(f"{base / 'data'} is missing: run `v2w quickstart` (or its data stage) first")
        rows = []
        for v in args.variant or ["config:"]:
            row = run_variant(*parse_variant(v), cfg_study, base, args.withheld_trials, args.num_frames,
                              trained=args.trained, resume=args.resume)
            row["command"] = (f'python benchmarks/idm_study.py --config {config_rel} --variant "{v}" '
                              f"--withheld-trials {args.withheld_trials} --num-frames {args.num_frames}"
                              + (f" --base {args.base}" if args.base != ap.get_default("base") else "")
                              + (f" --trained {args.trained}" if args.trained else "")
                              + (" --resume" if args.resume else ""))
            rows.append(row)
        earlier = out.with_suffix(".json")
        if earlier.exists() and not args.fresh:
            kept = json.loads(earlier.read_text())
            rows = merge_rows(kept, rows)
            print(f"{earlier}: kept its {len(kept)} earlier row(s) beside this run's (--fresh: this run's only)")
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(rows, out.with_suffix(".json"), indent=2, default=str)  # first: the numbers survive
    earlier_meta = out.with_suffix(".meta.json")
    note = args.note if args.note is not None else (
        json.loads(earlier_meta.read_text()).get("note", "") if earlier_meta.exists() else "")
    write_report(rows, out, cfg_study, config_rel, note)
    print(out.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
