"""Teacher learning curves: what one fine-tuning run's teacher generates after 0, 100, 300, 1000, ... updates.

Issue 30 asks for the teacher's budget to be chosen from measured curves, not from the ``tiny`` budget. This
trains (or resumes) one teacher run with ``v2w train teacher --snapshots`` and scores its start checkpoint and
every snapshot on the same held-out init states (no demo's) with the distill quality gate
(:class:`~v2w_policies.training.quality.QualityGate`), against the scripted expert from the same states:

* moving-pixel MSE of the generated futures over copying the first frame (seen and withheld tasks);
* the IDM's labels on those frames: action L1 against the blind per-step label, and the sign agreement (the
  share of the expert's clear moves whose label points the same way: 0.5 carries no information);
* the held-out flow-matching loss: the teacher's training loss on the expert's own clips from those init
  states, averaged over fixed noise draws (the same draws for every checkpoint).

The learning-rate schedule is the whole run's (warm-up, then cosine to ``min_lr_ratio`` at the last step), so
the point at step 300 of a 3000-step run is not a 300-step run's end. Writes ``OUT/tables/teacher_curves.json``
and ``teacher_curves.md`` (rendered from the JSON by ``leaderboards/study_tables.py``, so
``v2w leaderboard --rebuild-studies`` rebuilds it) and ``OUT/figures/teacher_curves.png``.

Usage::

    python benchmarks/teacher_curves.py --data runs/quickstart/data --idm runs/idm-broad \\
        --init-from v2w_policies/pretrained/teacher-metaworld-siblings/model --steps 3000 \\
        --snapshots 100,300,1000,3000 --work runs/curves --out leaderboards
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

QUICKSTART = dict(benchmark="metaworld", suite="mt50", regime="novel", split="siblings", tasks="4,18,20,21,48,49")
LOSS_DRAWS = 8  # fixed noise draws per held-out clip for the flow-matching loss


def train(args) -> Path:
    """Run (or resume) the fine-tuning with its snapshots; a finished run is left as it is."""
    out = Path(args.work)
    if (out / "model" / "teacher_config.json").exists():
        return out
    cmd = [sys.executable, "-m", "v2w_cli", "train", "teacher", "--data", args.data, "--benchmark", args.benchmark,
           "--suite", args.suite, "--regime", args.regime, "--split", args.split, "--tasks", args.tasks,
           "--config", args.config, "--set", f"teacher.train.steps={args.steps}",
           "--snapshots", args.snapshots, "--out", str(out)]
    if args.init_from:
        cmd += ["--init-from", args.init_from]
    for s in args.set or []:
        cmd += ["--set", s]
    print("[curves] " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    return out


def heldout_loss(teacher, clips, generator_seed: int = 0) -> float:
    """Mean flow-matching loss of ``teacher`` on uint8 composite clips ``[(T, H, W, 3)]`` with their
    instructions, over :data:`LOSS_DRAWS` fixed noise draws each."""
    import numpy as np
    import torch

    losses = []
    with torch.no_grad():
        for i, (frames, instruction) in enumerate(clips):
            z = teacher.vae.encode(torch.from_numpy(np.ascontiguousarray(frames))[None])
            text = teacher.text_encoder.encode([instruction])
            for k in range(LOSS_DRAWS):
                g = torch.Generator().manual_seed(generator_seed + 1000 * i + k)
                losses.append(float(teacher.training_loss(z, text, generator=g)))
    return float(np.mean(losses))


def main(argv=None) -> int:
    import numpy as np
    import torch

    from leaderboards.build import board_layout
    from leaderboards.study_tables import teacher_curves_report
    from leaderboards.tables_api import write_json, write_markdown
    from v2w_policies.models.frames import resize_uint8
    from v2w_policies.models.teacher import VideoTeacher, checkpoint_dir
    from v2w_policies.training.data import load_trajectories, regime_dataset
    from v2w_policies.training.pipeline import load_idm
    from v2w_policies.training.quality import QualityGate, heldout_first_frames
    from v2w_policies.training.sim_teachers import OracleTeacher
    from v2w_policies.training.teachers import make_teacher

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the study's demo folder (seen tasks)")
    ap.add_argument("--idm", required=True, help="IDM folder (from `v2w train idm`) that labels the frames")
    ap.add_argument("--init-from", default=None, help="start checkpoint (default: random weights)")
    ap.add_argument("--config", default="tiny")
    ap.add_argument("--steps", type=int, default=3000, help="updates of the run")
    ap.add_argument("--snapshots", default="100,300,1000,3000", help="updates after which the model is scored")
    ap.add_argument("--set", action="append", help="more config overrides for the run (KEY=VALUE)")
    ap.add_argument("--work", required=True, help="the run's output folder (resumed when it exists; a finished "
                                                   "run is scored as it is)")
    ap.add_argument("--rollouts", type=int, default=10, help="rollouts per group (seen, withheld)")
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--trial-start", type=int, default=20, help="first held-out init state (demos use 0-9)")
    ap.add_argument("--out", default="leaderboards", help="board folder: OUT/tables/, OUT/figures/")
    for k, v in QUICKSTART.items():
        ap.add_argument(f"--{k}", default=v)
    args = ap.parse_args(argv)
    steps = sorted(int(s) for s in args.snapshots.split(","))
    if steps[-1] != args.steps:
        ap.error(f"--snapshots {args.snapshots}: the last snapshot must be the run's last step ({args.steps})")
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    started = time.time()
    run = train(args)
    checkpoints = ([(0, checkpoint_dir(args.init_from))] if args.init_from else []) + [
        (s, str(run / "snapshots" / f"step-{s:06d}")) for s in steps]

    sel = dict(data=args.data, benchmark=args.benchmark, suite=args.suite, regime=args.regime, split=args.split,
               tasks=args.tasks)
    ds = regime_dataset(**sel)
    starts = heldout_first_frames(ds, args.rollouts, args.trial_start)
    eps = starts["seen"] + starts["withheld"]
    real = load_trajectories("student", **sel)
    idm = load_idm(args.idm, "action")
    first = VideoTeacher.from_pretrained(checkpoints[0][1])
    oracle = OracleTeacher(view_size=tuple(first.options["view_size"]))
    clip_len = int(first.options["chunk_latent_frames"])
    clips = [(oracle.rollout(ep, clip_len)[0], ep.instruction) for ep in eps]
    clips = [(c, i) for c, i in clips if len(c) == clip_len]  # an expert done before the clip ends is left out

    points = []
    for step, path in checkpoints:
        t0 = time.time()
        teacher = make_teacher("learned", checkpoint=path)  # sampled as distill and the quality board sample
        gate = QualityGate(real, max_rollouts=2 * args.rollouts)
        for ep in eps:
            video = np.asarray(teacher.generate(ep, args.frames))
            gate(ep, video, idm.label_video(resize_uint8(video, tuple(idm.config.image_size))))
        s = gate.summary()
        point = {"step": step, "checkpoint": path, "heldout_loss": heldout_loss(teacher.model, clips),
                 "seconds": round(time.time() - t0)}
        for group in ("seen", "withheld"):
            point[group] = {k: s[group][k] for k in ("n", "teacher_mse", "copy_first_mse", "idm_l1",
                                                      "task_step_mean_l1", "idm_sign_agreement",
                                                      "task_step_mean_sign_agreement")}
        points.append(point)
        print(f"[curves] step {step}: held-out loss {point['heldout_loss']:.4f}, " + ", ".join(
            f"{g} MSE/copy {point[g]['teacher_mse'] / point[g]['copy_first_mse']:.2f} "
            f"sign {point[g]['idm_sign_agreement']:.2f} (blind {point[g]['task_step_mean_sign_agreement']:.2f})"
            for g in ("seen", "withheld")), flush=True)

    tables, figures = board_layout(args.out)
    meta = {"machine": f"{platform.machine()} CPU, {os.cpu_count()} cores, no GPU", "date": time.strftime("%Y-%m-%d"),
            "minutes": round((time.time() - started) / 60),
            "load_average": [round(x, 1) for x in os.getloadavg()],
            "command": "python benchmarks/teacher_curves.py " + " ".join(argv if argv is not None else sys.argv[1:])}
    result = {"meta": meta, "args": vars(args), "clips": len(clips), "points": points}
    write_json(result, tables / "teacher_curves.json", indent=2)
    write_markdown(teacher_curves_report(result), tables / "teacher_curves.md")
    plot(points, figures / "teacher_curves.png")
    print(f"wrote {tables / 'teacher_curves.md'}, its .json and {figures / 'teacher_curves.png'}")
    return 0


def plot(points: list[dict], path: Path) -> None:
    """Three panels against updates: futures over copy-first, label sign agreement, held-out loss."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [max(p["step"], 1) for p in points]  # the start checkpoint at 1 on the log axis
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
    colors = {"seen": "tab:blue", "withheld": "tab:orange"}
    for group, c in colors.items():
        axes[0].plot(x, [p[group]["teacher_mse"] / p[group]["copy_first_mse"] for p in points], "o-", color=c,
                     label=f"{group} tasks")
        axes[1].plot(x, [p[group]["idm_sign_agreement"] for p in points], "o-", color=c, label=f"{group}: IDM labels")
        axes[1].plot(x, [p[group]["task_step_mean_sign_agreement"] for p in points], "--", color=c, alpha=0.6,
                     label=f"{group}: blind label")
    axes[0].axhline(1.0, color="grey", lw=0.8)
    axes[0].set_title("generated future / copy-first (moving-pixel MSE)")
    axes[1].axhline(0.5, color="grey", lw=0.8)
    axes[1].set_title("labels' sign agreement with the expert")
    axes[2].plot(x, [p["heldout_loss"] for p in points], "o-", color="black")
    axes[2].set_title("held-out flow-matching loss (expert clips)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("fine-tuning updates (start checkpoint at 1)")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
