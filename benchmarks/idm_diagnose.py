"""Where a trained action IDM's error on the withheld tasks' oracle frames lies.

Rolls the scripted expert out on the withheld tasks from their first frames (the frames the
ladder's `oracle` rung labels, ``idm_study.oracle_rollouts``), labels them with a trained IDM
(``--trained <dir>`` holding ``action/``) and breaks the error down by action dimension, by task,
by phase of the episode (thirds of the labelled steps) and by whether the true value is saturated
(``|a| >= 0.99``, the scripted expert's command clipped to the action box) or not. For every cell:
the mean L1, the share within 0.05 (the paper's tolerance, per dimension) and the share with the
right sign. Writes JSON (``--out``) and prints a Markdown table.

    python benchmarks/idm_diagnose.py --config v2w_cli/quickstart.yaml --base /work/runs/h17-mwplay/base \
        --trained /work/runs/h17-mwplay/base/idm-study/w32-play-20k --withheld-trials 5 --num-frames 120
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


SAT = 0.99


def cell(pred: np.ndarray, true: np.ndarray, tol: float = 0.05) -> dict:
    """L1, share within ``tol`` and share with the true sign (zero counts as either) of flat arrays."""
    pred, true = np.asarray(pred, float).ravel(), np.asarray(true, float).ravel()
    if len(true) == 0:
        return {"n": 0, "l1": float("nan"), "within": float("nan"), "sign": float("nan")}
    err = np.abs(pred - true)
    sign = (np.sign(pred) == np.sign(true)) | (true == 0)
    return {"n": int(len(true)), "l1": float(err.mean()), "within": float((err <= tol).mean()),
            "sign": float(sign.mean())}


def breakdown(P: np.ndarray, Y: np.ndarray, task: np.ndarray, phase: np.ndarray, motion_dims: int) -> dict:
    """The error of predictions ``P`` against ``Y`` (rows of labelled steps) per dimension, per task
    and dimension, per phase and dimension, and saturated against unsaturated truth (motion dims)."""
    out = {"dims": [cell(P[:, j], Y[:, j]) for j in range(Y.shape[1])],
           "all_within": float((np.abs(P - Y) <= 0.05).all(1).mean()), "n": int(len(Y))}
    out["by_task"] = {int(t): [cell(P[task == t, j], Y[task == t, j]) for j in range(Y.shape[1])]
                      for t in np.unique(task)}
    out["by_phase"] = {int(k): [cell(P[phase == k, j], Y[phase == k, j]) for j in range(Y.shape[1])]
                       for k in np.unique(phase)}
    m = slice(0, motion_dims)
    sat = np.abs(Y[:, m]) >= SAT
    out["saturated"] = {"share": float(sat.mean()), "sat": cell(P[:, m][sat], Y[:, m][sat]),
                        "unsat": cell(P[:, m][~sat], Y[:, m][~sat])}
    return out


def fmt(c: dict) -> str:
    return f"{c['l1']:.3f} / {100 * c['within']:.0f}% / {100 * c['sign']:.0f}%"


def table(d: dict, names: list[str]) -> list[str]:
    from leaderboards.tables_api import Table

    rows = [["all", d["n"], *map(fmt, d["dims"])]]
    rows += [[f"task {t}", cs[0]["n"], *map(fmt, cs)] for t, cs in d["by_task"].items()]
    rows += [[f"phase {k + 1}/3", cs[0]["n"], *map(fmt, cs)] for k, cs in d["by_phase"].items()]
    lines = Table(["rows", "n", *names], align="lr" + "l" * len(names), rows=rows).pipe_lines()
    s = d["saturated"]
    lines += ["", f"Every dimension within 0.05: {100 * d['all_within']:.1f}%. Motion-dimension truth saturated "
              f"(|a| >= {SAT}): {100 * s['share']:.0f}% of values; L1 / within 0.05 / right sign there "
              f"{fmt(s['sat'])}, elsewhere {fmt(s['unsat'])}."]
    return lines


def reversed_labels(model, video: np.ndarray) -> np.ndarray:
    """The IDM's labels from the time-reversed windows ``(t+d, t, t-d)`` with the motion dimensions
    negated back (``pipeline.reverse_sign``): a second reading of each step's motion, which an IDM
    trained with ``idm.train.reverse_prob`` has seen. ``(T, out_dim)``. The window of step ``t`` in
    the reversed video is the reversed window of step ``t`` here (the clamping at the ends is
    symmetric), so ``label_video`` on the reversed video, read backwards, gives them."""
    pred = model.label_video(np.ascontiguousarray(video[::-1]))[::-1].copy()
    pred[:, :-1] *= -1.0
    return pred


def labelled_steps(model, rollouts, reverse: bool = False) -> list[np.ndarray]:
    """The IDM's labels ``P`` (and with ``reverse`` its reversed reading ``R``, else an empty
    column), the true actions ``Y``, the task id and the phase (thirds) of every step that has a
    ``t+d`` frame, over ``rollouts`` of ``(frames, actions, task_id)``: ``[P, R, Y, task, phase]``."""
    import torch

    d = int(model.config.frame_offset)
    rows = []
    with torch.no_grad():
        for frames, actions, task_id in rollouts:
            keep = np.arange(len(frames)) + d < len(frames)
            n = int(keep.sum())
            P = model.label_video(frames)[keep]
            R = reversed_labels(model, frames)[keep] if reverse else np.zeros((n, 0), np.float32)
            rows.append((P, R, np.asarray(actions)[keep], np.full(n, task_id), np.minimum(3 * np.arange(n) // n, 2)))
    return [np.concatenate(c) for c in zip(*rows)]


def seen_holdout(model, cfg: dict, sel: dict, image_size: int, view_size, episodes: int, trial_start: int,
                 play: dict) -> dict:
    """Score the IDM on fresh rollouts in the SEEN tasks' envs from init states no training episode
    used (``trial_start`` on; play seed 1, training's is 0): ``play`` gives ``idm.play``'s motion
    parameters (noise 0 and random_prob 0 = the scripted expert). Tells reading motion in a seen
    scene apart from reading it in a withheld one."""
    from v2w_policies.training.data import episode_frames, regime_dataset
    from v2w_policies.training.play import play_episodes

    p = {**(cfg["idm"].get("play") or {}), **play, "episodes_per_task": int(episodes), "other_tasks": [],
         "trial_start": int(trial_start), "seed": 1}
    eps = play_episodes(regime_dataset(**sel), {"play": p}, int(image_size))
    P, _, Y, task, phase = labelled_steps(model, ((episode_frames(e, tuple(view_size)), e.actions, e.task_id)
                                                  for e in eps))
    return {"play": p, **breakdown(P, Y, task, phase, Y.shape[1] - 1)}


def main() -> int:
    from idm_study import oracle_rollouts, selection

    from v2w_cli.quickstart import load_config as study_config

    from v2w_policies.configs import apply_overrides, load_config
    from v2w_policies.training.pipeline import idm_view_size, load_idm

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="study yaml (e.g. v2w_cli/quickstart.yaml)")
    ap.add_argument("--base", required=True, help="folder whose data/ holds the study's demos")
    ap.add_argument("--trained", required=True, help="folder holding a trained action/ IDM")
    ap.add_argument("--set", action="append", default=[], help="model-config override the IDM was trained with")
    ap.add_argument("--withheld-trials", type=int, default=5)
    ap.add_argument("--num-frames", type=int, default=120)
    ap.add_argument("--seen-holdout", type=int, default=0, metavar="N",
                    help="also score N fresh rollouts per seen task from unused init states: the expert's and "
                         "the config's play motion (0: off)")
    ap.add_argument("--holdout-trial-start", type=int, default=40)
    ap.add_argument("--out", default=None, help="JSON output (default <trained>/diagnose.json)")
    args = ap.parse_args()
    cfg_study = study_config(args.config)
    if not (Path(args.trained) / "action").is_dir():
        raise SystemExit(f"--trained {args.trained!r} has no action/ folder (a trained IDM's output dir)")
    cfg = apply_overrides(load_config(cfg_study["model_config"]), args.set)
    model = load_idm(args.trained, "action")
    d = int(model.config.frame_offset)
    sel = selection(cfg_study, Path(args.base))
    rolls = oracle_rollouts(cfg_study, sel, idm_view_size(cfg), args.withheld_trials, args.num_frames)
    P, R, Y, task, phase = labelled_steps(model, ((r["frames"], r["actions"], r["task_id"]) for r in rolls),
                                          reverse=True)
    d_out = breakdown(P, Y, task, phase, Y.shape[1] - 1)
    d_out["reversed"] = {"reversed": cell(R, Y), "average": cell((P + R) / 2, Y),
                         "average_all_within": float((np.abs((P + R) / 2 - Y) <= 0.05).all(1).mean())}
    names = [f"{n} (L1 / within 0.05 / sign)" for n in ("x", "y", "z", "gripper")[: Y.shape[1]]]
    print("\n".join(table(d_out, names)))
    rv = d_out["reversed"]
    print(f"Reversed windows (motion negated back), all dimensions: {fmt(rv['reversed'])}; mean of the two "
          f"readings: {fmt(rv['average'])}, every dimension within 0.05 {100 * rv['average_all_within']:.1f}%.")
    if args.seen_holdout:
        for name, play in (("seen_expert", {"noise": 0.0, "random_prob": 0.0}), ("seen_play", {})):
            d_out[name] = seen_holdout(model, cfg, sel, int(cfg_study["image_size"]), idm_view_size(cfg),
                                       args.seen_holdout, args.holdout_trial_start, play)
            print(f"\n{name} (fresh init states from {args.holdout_trial_start}, {args.seen_holdout} per seen task):")
            print("\n".join(table(d_out[name], names)))
    out = Path(args.out or Path(args.trained) / "diagnose.json")
    out.write_text(json.dumps({"trained": args.trained, "frame_offset": d, "rollouts": len(rolls), **d_out}, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
