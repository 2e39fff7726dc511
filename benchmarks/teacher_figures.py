"""Teacher and IDM quality figures (the paper's IDM table and rollout figure, at CPU scale).

From a finished ``v2w quickstart`` run folder (``--run``, default runs/quickstart):

* ``leaderboards/idm.md``: best validation loss, ValAcc (all dims within 0.05) and
  L1 of the action and state IDMs, beside the paper's LIBERO numbers;
* ``leaderboards/figures/teacher_rollouts.png``: for seen and withheld tasks, the
  expert's future (simulator, same initial state) above the learned teacher's
  rollout, frames left to right;
* ``leaderboards/teacher_quality.md``: frame-level moving-pixel error of generated
  futures against the expert's, beside copy-first-frame and mean-future baselines,
  and the IDM's action error on generated frames beside the task-and-step average
  (see :mod:`v2w_policies.training.quality`).

Usage: python benchmarks/teacher_figures.py [--run runs/quickstart] [--rollouts 6] [--frames 48]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]

PAPER_IDM = {"action": (0.0054, 85.8, 0.0112), "state": (0.0000, 100.0, 0.0020)}  # LIBERO, tab:idm_results


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from v2w_cli.quickstart import load_config, plan
    from v2w_policies.training.quality import QualityGate
    from v2w_policies.training.sim_teachers import OracleTeacher
    from v2w_policies.training.teachers import make_teacher
    from v2w_envs.data.builder import RegimeDataset
    from v2w_policies.configs import load_config as load_model_config
    from v2w_policies.training.pipeline import load_idm
    from v2w_policies.models.frames import resize_uint8

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", default="runs/quickstart")
    ap.add_argument("--rollouts", type=int, default=6, help="rollouts per group (seen, withheld) for the error table")
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--out", default=str(ROOT / "leaderboards"))
    args = ap.parse_args()
    run, out = Path(args.run), Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    machine = f"{platform.machine()} CPU, {os.cpu_count()} cores, no GPU"

    # 1. IDM table.
    lines = ["# IDM validation (best checkpoint by validation Smooth L1)", "",
             f"Run: `v2w quickstart` ({run}/idm); machine: {machine}. Paper rows: LIBERO / LIBERO-Plus "
             "(tab:idm_results), ResNet-50 at 224x448 for 200k steps; ours: the tiny config on Meta-World.", "",
             "| model | target | val loss | ValAcc (all dims within 0.05) | val L1 | train / val samples |",
             "|---|---|---:|---:|---:|---|"]
    for target in ("action", "state"):
        best = json.loads((run / "idm" / target / "best.json").read_text())
        lines.append(f"| ours (tiny, Meta-World) | {target} | {best['val_loss']:.4f} | {100 * best['val_acc']:.1f}% | "
                     f"{best['val_l1']:.4f} | {best['n_train']} / {best['n_val']} |")
    for target, (loss, acc, l1) in PAPER_IDM.items():
        lines.append(f"| paper (LIBERO) | {target} | {loss:.4f} | {acc:.1f}% | {l1:.4f} | – |")
    (out / "idm.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    # 2. First frames of seen and withheld tasks, through the regime builder (no withheld trajectories).
    cfg = load_config()
    stage = dict(plan(cfg, run))["distill"]
    get = lambda flag: stage[stage.index(flag) + 1]  # noqa: E731
    ds = RegimeDataset(get("--data"), benchmark=get("--benchmark"), suite=get("--suite"), regime="novel",
                       split=get("--split"), tasks=[int(t) for t in get("--tasks").split(",")])
    firsts = ds.first_frames(trials=range(args.rollouts))
    seen = [f for f in firsts if not f.meta.get("withheld")]
    withheld = [f for f in firsts if f.meta.get("withheld")]
    model_cfg = load_model_config(cfg["model_config"])
    teacher = make_teacher("learned", checkpoint=str(run / "teacher"), config=model_cfg)
    idm = load_idm(str(run / "idm"), "action")
    gate = QualityGate(ds.trajectories(consumer="student"), max_rollouts=2 * args.rollouts)
    strips = []
    for group, eps in (("seen", seen), ("withheld", withheld)):
        picked = {}
        for ep in eps:
            picked.setdefault(ep.task_id, ep)
        for i, ep in enumerate(eps[: args.rollouts]):
            video = teacher.generate(ep, args.frames)
            acts = idm.label_video(resize_uint8(video, tuple(idm.config.image_size)))
            gate(ep, video, acts)
            if ep is picked.get(ep.task_id):
                oracle = OracleTeacher(view_size=video.shape[1:2] + (video.shape[2] // 2,))
                expert, _, _ = oracle.rollout(ep, len(video))
                strips.append((group, ep, expert, video))
    print(gate.report(str(out), "learned"))
    (out / "quality.json").rename(out / "teacher_quality.json")
    s = gate.summary()
    rows = [
        "# Teacher quality: generated futures vs the expert's from the same initial state",
        "",
        f"Run: `python benchmarks/teacher_figures.py --run {run} --rollouts {args.rollouts} --frames {args.frames}`; "
        f"machine: {machine}. Moving-pixel MSE over pixels that move in the expert's future (pixels in [0, 1]); "
        "IDM L1 against the expert's actions. Baselines: copy-first-frame, leave-one-out mean of the task's "
        "real futures (of all tasks for withheld ones), task-and-step average action.",
        "",
        "| tasks | rollouts | teacher MSE | copy-first MSE | mean-future MSE | IDM L1 (generated frames) "
        "| task-step-average L1 |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    f = lambda v: f"{v:.4f}" if v is not None else "–"  # noqa: E731
    for part in ("seen", "withheld", "all"):
        p = s[part]
        rows.append(f"| {part} | {p['n']} | {f(p['teacher_mse'])} | {f(p['copy_first_mse'])} | "
                    f"{f(p['mean_future_mse'])} | {f(p['idm_l1'])} | {f(p['task_step_mean_l1'])} |")
    (out / "teacher_quality.md").write_text("\n".join(rows) + "\n")

    # 3. Rollout strips: expert above teacher, 8 frames per row.
    cols = 8
    fig, axes = plt.subplots(2 * len(strips), cols, figsize=(cols * 1.6, 2 * len(strips) * 0.95))
    axes = np.atleast_2d(axes)
    for r, (group, ep, expert, video) in enumerate(strips):
        for k, (name, frames) in enumerate((("expert (sim)", expert), ("teacher", video))):
            idx = np.linspace(0, len(frames) - 1, cols).round().astype(int)
            for c, t in enumerate(idx):
                ax = axes[2 * r + k, c]
                ax.imshow(frames[t])
                ax.set_xticks([])
                ax.set_yticks([])
                if c == 0:
                    ax.set_ylabel(f"{name}", fontsize=6)
                if k == 0 and c == 0:
                    ax.set_title(f"{group}: {ep.instruction} (trial {ep.trial})", fontsize=7, loc="left")
    fig.tight_layout()
    fig.suptitle("Each pair of rows: the real future (the scripted expert in the simulator, from the same initial "
                 "state) above the learned teacher's generated rollout, frames left to right; "
                 f"moving-pixel MSE in teacher_quality.md ({machine})", fontsize=7, y=1.0, va="bottom", wrap=True)
    fig.savefig(out / "figures" / "teacher_rollouts.png", dpi=110, bbox_inches="tight")
    print(f"wrote {out / 'idm.md'}, {out / 'teacher_quality.md'}, {out / 'figures' / 'teacher_rollouts.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
