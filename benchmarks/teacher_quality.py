"""Teacher quality board: generated futures of several teachers against the simulator's, held-out init states.

For each teacher (``--teacher NAME=CHECKPOINT``, repeatable) and each group (seen tasks, withheld tasks) it
rolls out ``--rollouts`` futures from first frames at init states no demo used (``--trial-start`` on), replays
the scripted expert from the same init states in the simulator, and reports (see
:mod:`v2w_policies.training.quality`):

* moving-pixel MSE of the teacher's frames, beside copying the first frame and the task's mean real future
  (a reference, not a target: a sharp sample is not expected to beat a blurred mean in MSE);
* the IDM's action L1 on the teacher's frames, beside the blind per-step label (the task-and-step average
  action of the real demos) and the IDM's L1 on the oracle's own frames.

Writes ``OUT/teacher_quality.md`` / ``.json`` and ``OUT/figures/teacher_quality_sheet.png`` (generated vs
real futures of 2 seen and 2 withheld tasks per teacher, captioned).

Usage::

    python benchmarks/teacher_quality.py --data runs/quickstart/data --idm runs/quickstart/idm \\
        --teacher fine-tuned=runs/quickstart/teacher --rollouts 20 --out leaderboards
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

QUICKSTART = dict(benchmark="metaworld", suite="mt50", regime="novel", split="siblings", tasks="4,18,20,21,48,49")


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    from v2w_policies.models.frames import resize_uint8
    from v2w_policies.training.data import load_trajectories, regime_dataset
    from v2w_policies.training.pipeline import load_idm
    from v2w_policies.training.quality import QualityGate
    from v2w_policies.training.sim_teachers import OracleTeacher
    from v2w_policies.training.teachers import make_teacher

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the study's demo folder (seen tasks)")
    ap.add_argument("--idm", required=True, help="IDM folder (from `v2w train idm`) that labels every teacher's frames")
    ap.add_argument("--idm-name", default=None, help="how the table names the IDM (default: the folder)")
    ap.add_argument("--teacher", action="append", required=True, metavar="NAME=CHECKPOINT")
    ap.add_argument("--rollouts", type=int, default=20, help="rollouts per group (seen, withheld)")
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--trial-start", type=int, default=20, help="first held-out init state (demos use 0-9)")
    ap.add_argument("--out", default="leaderboards")
    for k, v in QUICKSTART.items():
        ap.add_argument(f"--{k}", default=v)
    args = ap.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    out = Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    sel = dict(data=args.data, benchmark=args.benchmark, suite=args.suite, regime=args.regime, split=args.split,
               tasks=args.tasks)
    ds = regime_dataset(**sel)
    n_seen, n_withheld = len(ds.seen_task_ids), len(ds.withheld_task_ids)
    per_seen = -(-args.rollouts // max(1, n_seen))
    per_withheld = -(-args.rollouts // max(1, n_withheld))
    seen = ds.first_frames(trials=range(args.trial_start, args.trial_start + per_seen), which="seen",
                           seen_source="env")[: args.rollouts]
    withheld = ds.first_frames(source="env", trials=range(args.trial_start, args.trial_start + per_withheld),
                               which="withheld")[: args.rollouts]
    real = load_trajectories("student", **sel)
    idm = load_idm(args.idm, "action")
    teachers = [t.split("=", 1) for t in args.teacher]
    rows, sheets, started = [], [], time.time()
    # The oracle's own frames through the same IDM: the label error a perfect teacher would get.
    oracle_gate = QualityGate(real, max_rollouts=2 * args.rollouts)
    oracle = OracleTeacher(view_size=make_teacher("learned", checkpoint=teachers[0][1]).view_size)
    for name, ckpt in [("oracle (simulator)", None)] + teachers:
        teacher = oracle if ckpt is None else make_teacher("learned", checkpoint=ckpt)
        gate = oracle_gate if ckpt is None else QualityGate(real, max_rollouts=2 * args.rollouts)
        t0 = time.time()
        for group, eps in (("seen", seen), ("withheld", withheld)):
            shown = set()
            for ep in eps:
                video = np.asarray(teacher.generate(ep, args.frames))
                acts = idm.label_video(resize_uint8(video, tuple(idm.config.image_size)))
                gate(ep, video, acts)
                if ckpt is not None and ep.task_id not in shown and len(shown) < 2:
                    shown.add(ep.task_id)
                    expert, _, _ = oracle.rollout(ep, len(video))
                    sheets.append((name, group, ep, expert, video))
        s = gate.summary()
        for group in ("seen", "withheld"):
            rows.append({"teacher": name, "checkpoint": ckpt, "group": group, **s[group],
                         "seconds": round(time.time() - t0)})
        print(f"[board] {name}: " + ", ".join(f"{g} MSE {s[g]['teacher_mse']:.4f} (copy {s[g]['copy_first_mse']:.4f})"
                                               f" IDM L1 {s[g]['idm_l1']:.3f} (blind {s[g]['task_step_mean_l1']:.3f})"
                                               for g in ("seen", "withheld")), flush=True)
    oracle_l1 = {r["group"]: r["idm_l1"] for r in rows if r["checkpoint"] is None}

    machine = f"{platform.machine()} CPU, {os.cpu_count()} cores, no GPU"
    idm_name = args.idm_name or args.idm
    lines = [
        "# Teacher quality: generated futures against the simulator's, from held-out init states", "",
        f"Command: `python benchmarks/teacher_quality.py --data {args.data} --idm {args.idm} "
        + " ".join(f"--teacher {n}={c}" for n, c in teachers)
        + f" --rollouts {args.rollouts} --frames {args.frames} --trial-start {args.trial_start}`; machine: {machine}, "
          f"{time.strftime('%Y-%m-%d')}, {round((time.time() - started) / 60)} min with other jobs on the cores. "
          f"Regime: {args.benchmark}/{args.suite} {args.regime} {args.split}, tasks {args.tasks}; first frames at "
          f"init states {args.trial_start} on (no demo's). Moving-pixel MSE over the pixels that move in the "
          "expert's future (pixels in [0, 1]). IDM: "
          f"`{idm_name}`, its action L1 against the expert's actions; blind label: the task-and-step average "
          "action of the real demos (of all tasks for a withheld one). The mean-future column is a reference, "
          "not a target.", "",
        "| teacher | tasks | rollouts | teacher MSE | copy-first MSE | teacher / copy-first | mean-future MSE "
        "| IDM L1 (teacher frames) | IDM L1 (oracle frames) | blind label L1 |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def f(v, d=4):
        return "–" if v is None else f"{v:.{d}f}"

    for r in rows:
        ratio = (r["teacher_mse"] / r["copy_first_mse"]) if r["teacher_mse"] is not None else None
        lines.append(f"| {r['teacher']} | {r['group']} | {r['n']} | {f(r['teacher_mse'])} | {f(r['copy_first_mse'])} "
                     f"| {f(ratio, 2)} | {f(r['mean_future_mse'])} | {f(r['idm_l1'], 3)} | "
                     f"{f(oracle_l1.get(r['group']), 3)} | {f(r['task_step_mean_l1'], 3)} |")
    lines += ["", "Bars (issue 30): seen teacher MSE at most half of copy-first; withheld teacher MSE below "
              "copy-first; the IDM's L1 on the withheld teacher frames below the blind label.", "",
              "![generated vs real](figures/teacher_quality_sheet.png)", ""]
    (out / "teacher_quality.md").write_text("\n".join(lines))
    (out / "teacher_quality.json").write_text(json.dumps({"rows": rows, "args": vars(args)}, indent=2, default=str))

    cols = 8
    fig, axes = plt.subplots(2 * len(sheets), cols, figsize=(cols * 1.3, 2 * len(sheets) * 0.78 + 0.5),
                             gridspec_kw={"hspace": 0.35, "wspace": 0.04})
    axes = np.atleast_2d(axes)
    for r, (name, group, ep, expert, video) in enumerate(sheets):
        for k, (label, frames) in enumerate((("simulator", expert), (name, video))):
            idx = np.linspace(0, len(frames) - 1, cols).round().astype(int)
            for c, t in enumerate(idx):
                ax = axes[2 * r + k, c]
                ax.imshow(frames[min(t, len(frames) - 1)])
                ax.set_xticks([])
                ax.set_yticks([])
                if c == 0:
                    ax.set_ylabel(label, fontsize=6)
                if k == 1:
                    ax.set_xlabel(f"t={t}", fontsize=5)
            if k == 0:
                axes[2 * r, 0].set_title(f"{group} task {ep.task_id}: {ep.instruction} (init state {ep.trial})",
                                         fontsize=7, loc="left")
    fig.suptitle("Generated futures (each teacher's row) under the simulator's (row above), same first frame; "
                 "[agentview | wrist] at 32 px", fontsize=8)
    fig.savefig(out / "figures" / "teacher_quality_sheet.png", dpi=110, bbox_inches="tight")
    print(f"wrote {out / 'teacher_quality.md'} and {out / 'figures' / 'teacher_quality_sheet.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
