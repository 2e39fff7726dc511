"""Teacher quality board: generated futures of several teachers against the simulator's, held-out init states.

For each teacher (``--teacher NAME=CHECKPOINT``, repeatable) and each group (seen tasks, withheld tasks) it
rolls out ``--rollouts`` futures from first frames at init states no demo used (``--trial-start`` on), replays
the scripted expert from the same init states in the simulator, and reports (see
:mod:`v2w_policies.training.quality`):

* moving-pixel MSE of the teacher's frames, beside copying the first frame and the task's mean real future
  (a reference, not a target: a sharp sample is not expected to beat a blurred mean in MSE);
* each IDM's action L1 on the teacher's frames (``--idm``, repeatable), beside the blind per-step label (the
  task-and-step average action of the real demos) and that IDM's L1 on the oracle's own frames;
* each learned teacher's verdict on the three bars of issue 30.

Writes ``OUT/tables/teacher_quality.md`` / ``.json`` and ``OUT/figures/teacher_quality_sheet.png`` (generated vs
real futures of 2 seen and 2 withheld tasks per teacher, captioned).

Usage::

    python benchmarks/teacher_quality.py --data runs/quickstart/data --idm runs/quickstart/idm \\
        --teacher fine-tuned=runs/quickstart/teacher --rollouts 20 --out leaderboards

``benchmarks/teacher_board.sh`` trains every checkpoint of the committed board and runs this on them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from leaderboards.study_tables import named_spec, teacher_quality_report  # noqa: E402
from leaderboards.tables_api import write_json, write_markdown  # noqa: E402

QUICKSTART = dict(benchmark="metaworld", suite="mt50", regime="novel", split="siblings", tasks="4,18,20,21,48,49")


def generated(teacher, checkpoint: str | None, ep, frames: int, cache: str | None):
    """``teacher.generate(ep, frames)``, read from / written to ``cache`` for a learned teacher. The file name
    holds what the video depends on: the checkpoint's weights (path, size, mtime), the task, the init state,
    the length; sampling is seeded per first frame, so a cached video is the one a new call would generate."""
    import hashlib

    import numpy as np

    if cache is None or checkpoint is None:
        return np.asarray(teacher.generate(ep, frames))
    weights = sorted(Path(checkpoint).rglob("*.safetensors")) or [Path(checkpoint)]
    stamp = [(str(w.resolve()), w.stat().st_size, w.stat().st_mtime_ns) for w in weights]
    digest = hashlib.sha1(json.dumps(stamp).encode()).hexdigest()[:12]
    path = Path(cache) / f"{digest}-{ep.benchmark}-{ep.suite}-task{ep.task_id}-trial{ep.trial}-{frames}f.npy"
    if path.exists():
        return np.load(path)
    video = np.asarray(teacher.generate(ep, frames))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}.npy")
    np.save(tmp, video)
    os.replace(tmp, path)
    return video


def main(argv=None) -> int:
    import numpy as np
    import torch

    from v2w_policies.models.frames import resize_uint8
    from v2w_policies.training.data import load_trajectories, regime_dataset
    from v2w_policies.training.pipeline import load_idm
    from v2w_policies.training.quality import QualityGate, heldout_first_frames
    from v2w_policies.training.sim_teachers import OracleTeacher
    from v2w_policies.training.teachers import make_teacher

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the study's demo folder (seen tasks)")
    ap.add_argument("--idm", action="append", required=True, metavar="[NAME=]FOLDER",
                    help="IDM folder (from `v2w train idm`) that labels every teacher's frames; repeatable, one "
                         "label table row per IDM")
    ap.add_argument("--teacher", action="append", required=True, metavar="NAME=CHECKPOINT")
    ap.add_argument("--rollouts", type=int, default=20, help="rollouts per group (seen, withheld)")
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--trial-start", type=int, default=20, help="first held-out init state (demos use 0-9)")
    ap.add_argument("--out", default="leaderboards",
                    help="board folder: the report goes to OUT/tables/, the contact sheet to OUT/figures/")
    ap.add_argument("--video-cache", default=None, metavar="DIR",
                    help="keep each learned teacher's generated videos in DIR and reuse them on the next call (same "
                         "checkpoint file, first frame and length), so comparing IDMs does not generate again")
    for k, v in QUICKSTART.items():
        ap.add_argument(f"--{k}", default=v)
    args = ap.parse_args(argv)
    teachers = [t.split("=", 1) for t in args.teacher]
    for spec in args.teacher:
        if "=" not in spec:
            ap.error(f"--teacher {spec!r}: expected NAME=CHECKPOINT")
    idm_specs = [named_spec(s) for s in args.idm]
    for name, path in idm_specs + [(n, c) for n, c in teachers]:
        if not Path(path).exists():
            ap.error(f"{name}: no such folder {path}")
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    from leaderboards.build import board_layout

    out, figures = board_layout(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    sel = dict(data=args.data, benchmark=args.benchmark, suite=args.suite, regime=args.regime, split=args.split,
               tasks=args.tasks)
    ds = regime_dataset(**sel)
    starts = heldout_first_frames(ds, args.rollouts, args.trial_start)
    seen, withheld = starts["seen"], starts["withheld"]
    real = load_trajectories("student", **sel)
    idms = [(name, load_idm(path, "action")) for name, path in idm_specs]
    rows, sheets, started = [], [], time.time()
    # The oracle's own frames through the same IDMs: the label error a perfect teacher would get.
    oracle = OracleTeacher(view_size=make_teacher("learned", checkpoint=teachers[0][1]).view_size)
    for name, ckpt in [("oracle (simulator)", None)] + teachers:
        teacher = oracle if ckpt is None else make_teacher("learned", checkpoint=ckpt)
        gates = {idm_name: QualityGate(real, max_rollouts=2 * args.rollouts) for idm_name, _ in idms}
        t0 = time.time()
        for group, eps in (("seen", seen), ("withheld", withheld)):
            shown = set()
            for ep in eps:
                video = generated(teacher, ckpt, ep, args.frames, args.video_cache)
                for idm_name, idm in idms:
                    gates[idm_name](ep, video, idm.label_video(resize_uint8(video, tuple(idm.config.image_size))))
                if ckpt is not None and ep.task_id not in shown and len(shown) < 2:
                    shown.add(ep.task_id)
                    expert, _, _ = oracle.rollout(ep, len(video))
                    sheets.append((name, group, ep, expert, video))
        for idm_name, gate in gates.items():
            s = gate.summary()
            for group in ("seen", "withheld"):
                rows.append({"teacher": name, "checkpoint": ckpt, "idm": idm_name, "group": group, **s[group],
                             "seconds": round(time.time() - t0)})
            print(f"[board] {name}, {idm_name}: "
                  + ", ".join(f"{g} MSE {s[g]['teacher_mse']:.4f} (copy {s[g]['copy_first_mse']:.4f})"
                              f" IDM L1 {s[g]['idm_l1']:.3f} (blind {s[g]['task_step_mean_l1']:.3f})"
                              for g in ("seen", "withheld")), flush=True)

    # What the table needs of this run beyond its numbers (the command is rebuilt from args).
    meta = {"machine": f"{platform.machine()} CPU, {os.cpu_count()} cores, no GPU", "date": time.strftime("%Y-%m-%d"),
            "minutes": round((time.time() - started) / 60)}
    results = {"rows": rows, "args": vars(args), "meta": meta}
    write_json(results, out / "teacher_quality.json", indent=2, default=str)  # first: the numbers survive
    write_markdown(teacher_quality_report(json.loads(json.dumps(results, default=str))), out / "teacher_quality.md")

    from leaderboards.sheets import contact_sheet

    cols = 8
    pairs = []
    for name, group, ep, expert, video in sheets:
        idx = np.linspace(0, len(video) - 1, cols).round().astype(int)
        pairs.append({"caption": f"{name}, {group} task {ep.task_id}: {ep.instruction} (init state {ep.trial})",
                      "top": [expert[min(t, len(expert) - 1)] for t in idx], "bottom": [video[t] for t in idx],
                      "times": [int(t) for t in idx]})
    if pairs:
        contact_sheet(pairs, figures / "teacher_quality_sheet.png",
                      "Generated futures under the simulator's (row above), same first frame; [agentview | wrist] "
                      "at 32 px")
    print(f"wrote {out / 'teacher_quality.md'} and {figures / 'teacher_quality_sheet.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
