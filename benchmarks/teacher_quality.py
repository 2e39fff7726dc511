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
import shlex
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

QUICKSTART = dict(benchmark="metaworld", suite="mt50", regime="novel", split="siblings", tasks="4,18,20,21,48,49")


SEEN_BAR = 0.5  # issue 30: seen teacher MSE at most half of copy-first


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


def bars(rows: list[dict]) -> list[str]:
    """Each learned teacher's verdict on the board's three bars, from its rows (``bar`` lines of the board).

    Seen MSE at most half of copy-first; withheld MSE below copy-first; for every IDM, its L1 on the withheld
    teacher frames below the blind label."""
    out = []
    for teacher in dict.fromkeys(r["teacher"] for r in rows if r["checkpoint"] is not None):
        mine = [r for r in rows if r["teacher"] == teacher]
        first_idm = mine[0]["idm"]
        by_group = {r["group"]: r for r in mine if r["idm"] == first_idm}
        checks = []
        seen, withheld = by_group.get("seen"), by_group.get("withheld")
        if seen and seen["teacher_mse"] is not None:
            ratio = seen["teacher_mse"] / seen["copy_first_mse"]
            checks.append(f"seen {ratio:.2f}x copy-first ({'met' if ratio <= SEEN_BAR else 'missed'}, "
                          f"bar {SEEN_BAR:g}x)")
        if withheld and withheld["teacher_mse"] is not None:
            ratio = withheld["teacher_mse"] / withheld["copy_first_mse"]
            checks.append(f"withheld {ratio:.2f}x copy-first ({'met' if ratio < 1 else 'missed'}, bar < 1x)")
        for r in mine:
            if r["group"] == "withheld" and r["idm_l1"] is not None and r["task_step_mean_l1"] is not None:
                ok = r["idm_l1"] < r["task_step_mean_l1"]
                checks.append(f"`{r['idm']}` L1 {r['idm_l1']:.3f} vs blind {r['task_step_mean_l1']:.3f} on the "
                              f"withheld frames ({'met' if ok else 'missed'})")
        out.append(f"- **{teacher}**: " + "; ".join(checks))
    return out


def render(rows: list[dict], header: str) -> str:
    """The board's markdown: futures (one row per teacher and group), labels (one per IDM too), bars."""

    def f(v, d=4):
        return "–" if v is None else f"{v:.{d}f}"

    idms = list(dict.fromkeys(r["idm"] for r in rows))
    oracle_l1 = {(r["idm"], r["group"]): r["idm_l1"] for r in rows if r["checkpoint"] is None}
    lines = [header, "", "## Futures", "",
             "| teacher | tasks | rollouts | teacher MSE | copy-first MSE | teacher / copy-first | mean-future MSE |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r["idm"] != idms[0]:
            continue  # the frames, hence the MSEs, are the same whichever IDM labels them
        ratio = (r["teacher_mse"] / r["copy_first_mse"]) if r["teacher_mse"] is not None else None
        lines.append(f"| {r['teacher']} | {r['group']} | {r['n']} | {f(r['teacher_mse'])} | "
                     f"{f(r['copy_first_mse'])} | {f(ratio, 2)} | {f(r['mean_future_mse'])} |")
    lines += ["", "## Labels: each IDM's action L1 on the teacher's frames", "",
              "| teacher | tasks | IDM | IDM L1 (teacher frames) | per action dim | IDM L1 (oracle frames) "
              "| blind label L1 | blind, per action dim |",
              "|---|---|---|---:|---|---:|---:|---|"]

    def dims(v):
        return "–" if not v else " / ".join(f"{x:.2f}" for x in v)

    for r in sorted(rows, key=lambda r: idms.index(r["idm"])):
        lines.append(f"| {r['teacher']} | {r['group']} | `{r['idm']}` | {f(r['idm_l1'], 3)} | "
                     f"{dims(r.get('idm_l1_dims'))} | {f(oracle_l1.get((r['idm'], r['group'])), 3)} | "
                     f"{f(r['task_step_mean_l1'], 3)} | {dims(r.get('task_step_mean_l1_dims'))} |")
    lines += ["", "## Bars (issue 30)", "",
              "Seen teacher MSE at most half of copy-first; withheld teacher MSE below copy-first; an IDM's L1 "
              "on the withheld teacher frames below the blind label (shown beside its L1 on the oracle's own "
              "frames, what a perfect teacher would get).", "", *bars(rows), "",
              "![generated vs real](../figures/teacher_quality_sheet.png)", ""]
    return "\n".join(lines)


def named(spec: str) -> tuple[str, str]:
    """``NAME=PATH`` or ``PATH`` (then named by the folder's name)."""
    name, sep, path = spec.partition("=")
    return (name, path) if sep else (Path(spec).name, spec)


def main(argv=None) -> int:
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
    idm_specs = [named(s) for s in args.idm]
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
    n_seen, n_withheld = len(ds.seen_task_ids), len(ds.withheld_task_ids)
    per_seen = -(-args.rollouts // max(1, n_seen))
    per_withheld = -(-args.rollouts // max(1, n_withheld))
    seen = ds.first_frames(trials=range(args.trial_start, args.trial_start + per_seen), which="seen",
                           seen_source="env")[: args.rollouts]
    withheld = ds.first_frames(source="env", trials=range(args.trial_start, args.trial_start + per_withheld),
                               which="withheld")[: args.rollouts]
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

    machine = f"{platform.machine()} CPU, {os.cpu_count()} cores, no GPU"
    header = "\n".join([
        "# Teacher quality: generated futures against the simulator's, from held-out init states", "",
        f"Command: `python benchmarks/teacher_quality.py --data {args.data} "
        + " ".join(f"--idm {shlex.quote(f'{n}={p}')}" for n, p in idm_specs) + " "
        + " ".join(f"--teacher {shlex.quote(f'{n}={c}')}" for n, c in teachers)
        + f" --rollouts {args.rollouts} --frames {args.frames} --trial-start {args.trial_start}`; machine: {machine}, "
          f"{time.strftime('%Y-%m-%d')}, {round((time.time() - started) / 60)} min with other jobs on the cores. "
          f"Regime: {args.benchmark}/{args.suite} {args.regime} {args.split}, tasks {args.tasks}; first frames at "
          f"init states {args.trial_start} on (no demo's). Moving-pixel MSE over the pixels that move in the "
          "expert's future (pixels in [0, 1]). IDM L1: the action L1 of each IDM's labels against the expert's "
          "actions; blind label: the task-and-step average action of the real demos (of all tasks for a withheld "
          "one). The mean-future column is a reference, not a target: a sharp sample is not expected to beat a "
          "blurred mean in MSE."])
    (out / "teacher_quality.md").write_text(render(rows, header))
    (out / "teacher_quality.json").write_text(json.dumps({"rows": rows, "args": vars(args)}, indent=2, default=str))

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
