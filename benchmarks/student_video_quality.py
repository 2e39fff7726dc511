"""What the student's video expert predicts: its future frames against the simulator's, held-out init states.

A world action model learns actions jointly with future video latents; its video loss is only evidence that
those latents are a prediction if sampling them gives the future. For each student (``--student
NAME=CHECKPOINT``, repeatable) and each group (seen, withheld tasks) this samples the video expert's
``video_frames`` future frames (``video_stride`` recorded steps apart) from first frames at init states no
demo used, replays the scripted expert from the same init states, and reports the moving-pixel MSE of the
prediction beside copying the first frame (the metric of ``benchmarks/teacher_quality.py``; pixels in [0, 1],
over the pixels that move in the expert's future), for the whole frame and for each view.

Writes ``OUT/tables/student_video_quality.md`` / ``.json`` and ``OUT/figures/student_video_sheet.png``
(predicted vs real futures of 2 rollouts per student and group, captioned).

Usage::

    python benchmarks/student_video_quality.py --data runs/quickstart/data \\
        --student fastwam=runs/quickstart/fastwam --rollouts 20 --out leaderboards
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


def future_errors(pred, ref) -> dict:
    """Moving-pixel MSE of predicted frames ``pred`` against the simulator's ``ref`` (both uint8
    ``(1 + F, H, 2W, 3)``, frame 0 the shared current frame), and of copying frame 0; also per view
    (``agentview`` the left half, ``wrist`` the right). None where no pixel of that part moves."""
    import numpy as np

    from v2w_policies.training.quality import moving_mse, moving_pixels

    pred, ref = pred.astype(np.float32) / 255, ref.astype(np.float32) / 255
    moving = moving_pixels(ref)  # frame 0 never moves: the errors are the future frames'
    half = ref.shape[2] // 2
    out = {}
    for part, cols in (("frame", slice(None)), ("agentview", slice(0, half)), ("wrist", slice(half, None))):
        r, m = ref[:, :, cols], moving[:, :, cols]
        out[f"{part}_mse"] = moving_mse(r, pred[:, :, cols], m)
        out[f"{part}_copy_first_mse"] = moving_mse(r, r[:1], m)
    return out


def summarise(rows: list[dict]) -> dict:
    """Mean of each error over the rows that have it, and the ratio to copy-first of the means."""
    import numpy as np

    out = {"rollouts": len(rows)}
    for part in ("frame", "agentview", "wrist"):
        vals = [(r[f"{part}_mse"], r[f"{part}_copy_first_mse"]) for r in rows if r[f"{part}_mse"] is not None]
        if not vals:
            out[part] = None
            continue
        mse, copy = (float(np.mean(v)) for v in zip(*vals))
        out[part] = {"mse": mse, "copy_first_mse": copy, "ratio": mse / copy if copy > 0 else None}
    return out


def sheet(sheets: list, path: Path) -> None:
    """Simulator (row above) and predicted (row below) frames of each shown rollout, captioned."""
    from leaderboards.sheets import contact_sheet

    if not sheets:
        return
    contact_sheet([{"caption": f"{name}, {group} task {ep.task_id}: {ep.instruction} (init state {ep.trial})",
                    "top": list(ref), "bottom": list(pred), "times": [k * stride for k in range(len(ref))]}
                   for name, group, ep, ref, pred, stride in sheets], path,
                  "Student video expert: predicted futures under the simulator's; frame 0 is the given frame",
                  labels=("simulator", "predicted"), frame_width=2.2)


def main(argv=None) -> int:
    import torch

    from v2w_policies.training.data import regime_dataset
    from v2w_policies.training.quality import heldout_first_frames
    from v2w_policies.training.sim_teachers import OracleTeacher
    from v2w_policies.vid2wam import WAMPolicy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the study's demo folder (seen tasks)")
    ap.add_argument("--student", action="append", required=True, metavar="NAME=CHECKPOINT",
                    help="a `v2w train student` folder; repeatable")
    ap.add_argument("--rollouts", type=int, default=20, help="first frames per group (seen, withheld)")
    ap.add_argument("--trial-start", type=int, default=20, help="first held-out init state (demos use 0-9)")
    ap.add_argument("--out", default="leaderboards",
                    help="board folder: the report goes to OUT/tables/, the contact sheet to OUT/figures/")
    for k, v in QUICKSTART.items():
        ap.add_argument(f"--{k}", default=v)
    args = ap.parse_args(argv)
    students = []
    for spec in args.student:
        if "=" not in spec:
            ap.error(f"--student {spec!r}: expected NAME=CHECKPOINT")
        name, path = spec.split("=", 1)
        if not Path(path).exists():
            ap.error(f"--student {name}: no such folder {path}")
        students.append((name, path))
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    ds = regime_dataset(data=args.data, benchmark=args.benchmark, suite=args.suite, regime=args.regime,
                        split=args.split, tasks=args.tasks)
    groups = heldout_first_frames(ds, args.rollouts, args.trial_start)
    started, summary_rows, rows, sheets = time.time(), [], [], []
    for name, path in students:
        policy = WAMPolicy(path)
        oracle = OracleTeacher(view_size=policy.view_size)
        video = policy.video_meta()
        stride = int(video["video_stride"])
        n = 1 + int(video["video_frames"]) * stride
        for group, eps in groups.items():
            mine = []
            for ep in eps:
                frames, _, states = oracle.rollout(ep, n)
                if len(frames) < n:  # the expert finished early: no real future that far
                    continue
                g = torch.Generator().manual_seed(1000 * ep.trial + ep.task_id)
                pred = policy.imagine_from_frame(frames[0], states[0], ep.instruction, generator=g)
                ref = frames[::stride][: len(pred)]
                if sum(1 for sh in sheets if sh[:2] == (name, group)) < 2:
                    sheets.append((name, group, ep, ref, pred, stride))
                mine.append({"student": name, "group": group, "task_id": int(ep.task_id), "trial": int(ep.trial),
                             **future_errors(pred, ref)})
            rows += mine
            summary_rows.append({"student": name, "group": group, **summarise(mine)})
            f = summary_rows[-1]["frame"]
            print(f"[student video] {name}, {group}: " + (f"MSE {f['mse']:.4f} vs copy-first {f['copy_first_mse']:.4f}"
                                                        if f else "no moving pixels"), flush=True)
    from leaderboards.build import board_layout
    from leaderboards.study_tables import student_video_report
    from leaderboards.tables_api import write_json, write_markdown

    out, figures = board_layout(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # What the table needs of this run beyond its numbers (the command is rebuilt from args).
    meta = {"machine": f"{platform.machine()} CPU, {os.cpu_count()} cores, no GPU", "date": time.strftime("%Y-%m-%d"),
            "minutes": round((time.time() - started) / 60)}
    results = {"summary": summary_rows, "rows": rows, "args": vars(args), "meta": meta}
    write_json(results, out / "student_video_quality.json", indent=2)  # first: the numbers survive
    write_markdown(student_video_report(json.loads(json.dumps(results))), out / "student_video_quality.md")
    sheet(sheets, figures / "student_video_sheet.png")
    print(f"wrote {out / 'student_video_quality.md'} and {figures / 'student_video_sheet.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
