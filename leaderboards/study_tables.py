"""The study scripts' tables, as :class:`~leaderboards.tables_api.Report` objects built from their result files.

Each ``*_report`` function takes what its script writes beside the table (the JSON results, and the facts
of the run that cannot be recomputed: the command, machine, date and duration, stored as ``meta``) and returns
the report; the script writes it with :func:`~leaderboards.tables_api.write_markdown`, and
``python -m leaderboards.rebuild`` rebuilds the committed tables from the committed result files with the
same functions. Keeping the rendering here, not in ``benchmarks/``, is what lets one command rebuild every
table without running a study.
"""

from __future__ import annotations

import shlex
from pathlib import Path

from leaderboards.tables_api import Report, Table

FIGURES_LINK = "../figures/"


# --------------------------------------------------------------------------- teacher quality
SEEN_BAR = 0.5  # a seen-task teacher's MSE at most this times copy-first's (issue 30's bar)


def teacher_quality_bars(rows: list[dict]) -> list[str]:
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


def named_spec(spec: str) -> tuple[str, str]:
    """``NAME=PATH`` or ``PATH`` (then named by the folder's name)."""
    name, sep, path = spec.partition("=")
    return (name, path) if sep else (Path(spec).name, spec)


def teacher_quality_report(results: dict) -> Report:
    """``teacher_quality.md`` from ``teacher_quality.json``: ``rows`` (one per teacher, IDM and group),
    ``args`` (the call's arguments) and ``meta`` (``machine``, ``date``, ``minutes``)."""
    rows, args, meta = results["rows"], results["args"], results["meta"]

    def f(v, d=4):
        return "–" if v is None else f"{v:.{d}f}"

    def dims(v):
        return "–" if not v else " / ".join(f"{x:.2f}" for x in v)

    idm_specs = [named_spec(s) for s in args["idm"]]
    teachers = [t.split("=", 1) for t in args["teacher"]]
    command = (f"python benchmarks/teacher_quality.py --data {args['data']} "
               + " ".join(f"--idm {shlex.quote(f'{n}={p}')}" for n, p in idm_specs) + " "
               + " ".join(f"--teacher {shlex.quote(f'{n}={c}')}" for n, c in teachers)
               + f" --rollouts {args['rollouts']} --frames {args['frames']} --trial-start {args['trial_start']}")
    header = (
        f"Command: `{command}`; machine: {meta['machine']}, {meta['date']}, {meta['minutes']} min with other jobs "
        f"on the cores. Regime: {args['benchmark']}/{args['suite']} {args['regime']} {args['split']}, tasks "
        f"{args['tasks']}; first frames at init states {args['trial_start']} on (no demo's). Moving-pixel MSE over "
        "the pixels that move in the expert's future (pixels in [0, 1]). IDM L1: the action L1 of each IDM's "
        "labels against the expert's actions; blind label: the task-and-step average action of the real demos "
        "(of all tasks for a withheld one). The mean-future column is a reference, not a target: a sharp sample "
        "is not expected to beat a blurred mean in MSE.")
    idms = list(dict.fromkeys(r["idm"] for r in rows))
    oracle_l1 = {(r["idm"], r["group"]): r["idm_l1"] for r in rows if r["checkpoint"] is None}
    futures = Table(["teacher", "tasks", "rollouts", "teacher MSE", "copy-first MSE", "teacher / copy-first",
                     "mean-future MSE"], align="llrrrrr", title="Futures", level=2)
    for r in rows:
        if r["idm"] != idms[0]:
            continue  # the frames, hence the MSEs, are the same whichever IDM labels them
        ratio = (r["teacher_mse"] / r["copy_first_mse"]) if r["teacher_mse"] is not None else None
        futures.add(r["teacher"], r["group"], r["n"], f(r["teacher_mse"]), f(r["copy_first_mse"]), f(ratio, 2),
                    f(r["mean_future_mse"]))
    labels = Table(["teacher", "tasks", "IDM", "IDM L1 (teacher frames)", "per action dim", "IDM L1 (oracle frames)",
                    "blind label L1", "blind, per action dim"], align="lllrlrrl",
                   title="Labels: each IDM's action L1 on the teacher's frames", level=2)
    for r in sorted(rows, key=lambda r: idms.index(r["idm"])):
        labels.add(r["teacher"], r["group"], f"`{r['idm']}`", f(r["idm_l1"], 3), dims(r.get("idm_l1_dims")),
                   f(oracle_l1.get((r["idm"], r["group"])), 3), f(r["task_step_mean_l1"], 3),
                   dims(r.get("task_step_mean_l1_dims")))
    return Report([
        "# Teacher quality: generated futures against the simulator's, from held-out init states", "", header, "",
        futures, "", labels, "", "## Bars (issue 30)", "",
        "Seen teacher MSE at most half of copy-first; withheld teacher MSE below copy-first; an IDM's L1 "
        "on the withheld teacher frames below the blind label (shown beside its L1 on the oracle's own "
        "frames, what a perfect teacher would get).", "", *teacher_quality_bars(rows), "",
        f"![generated vs real]({FIGURES_LINK}teacher_quality_sheet.png)", ""])


# --------------------------------------------------------------------------- the student's video
def student_video_report(results: dict) -> Report:
    """``student_video_quality.md`` from ``student_video_quality.json``: ``summary`` (one row per student and
    group), ``args`` and ``meta`` (``machine``, ``date``, ``minutes``)."""
    args, meta = results["args"], results["meta"]
    students = [s.split("=", 1) for s in args["student"]]

    def ratio(part):
        return f"{part['ratio']:.2f}x" if part and part["ratio"] is not None else "-"

    table = Table(["student", "group", "rollouts", "frame MSE", "copy-first", "ratio", "agentview ratio",
                   "wrist ratio"], align="llrrrrrr")
    for r in results["summary"]:
        f = r["frame"]
        table.add(r["student"], r["group"], r["rollouts"], *((f"{f['mse']:.4f}", f"{f['copy_first_mse']:.4f}")
                                                             if f else ("-", "-")),
                  ratio(f), ratio(r["agentview"]), ratio(r["wrist"]))
    return Report([
        "# The student's video expert: predicted futures against the simulator's, held-out init states", "",
        "Command: `python benchmarks/student_video_quality.py --data " + args["data"] + " "
        + " ".join(f"--student {shlex.quote(f'{n}={p}')}" for n, p in students)
        + f" --rollouts {args['rollouts']} --trial-start {args['trial_start']}`; machine: {meta['machine']}, "
          f"{meta['date']}, {meta['minutes']} min with other jobs on the cores. "
          f"Regime: {args['benchmark']}/{args['suite']} {args['regime']} {args['split']}, tasks {args['tasks']}.", "",
        f"![predicted vs real]({FIGURES_LINK}student_video_sheet.png)", "",
        table, "",
        "ratio: the prediction's moving-pixel MSE over copy-first's (a video that never moves); below 1, "
        "the video expert predicts where the scene moves. Per view: the same over the agentview (left) and "
        "wrist (right) halves.", ""])


# --------------------------------------------------------------------------- state recovery
def state_recovery_report(results: dict) -> Report:
    """``idm_state_recovery.md`` from ``idm_state_recovery.json`` (``meta``: the call's ``config``, ``base``,
    ``labelled`` and ``true`` buffers, and ``note``: a reading of the numbers added under the table)."""
    res, meta = results, results["meta"]
    table = Table(["rollouts", "n", "map from true states", "map from state-IDM states", "action IDM",
                   "seen demos' per-step average", "state IDM error per state dimension"], align="lrrrrrl")
    for part, r in res["buffers"].items():
        table.add(part, r["rollouts"], f"{r['from_true_states']:.3f}", f"{r['from_state_idm']:.3f}",
                  f"{r['action_idm']:.3f}", f"{r['step_average']:.3f}",
                  ", ".join(f"{v:.4f}" for v in r["state_idm_error"]))
    return Report([
        "# Actions from states: the two halves of the state-IDM route",
        "",
        f"Produced by `python benchmarks/state_recovery.py --config {meta['config']} --base {meta['base']}` (its "
        f"docstring says what each column is); buffers `{meta['labelled']}` (state and action IDM labels) and "
        f"`{meta['true']}` (the simulator's states and the expert's actions, same first frames); machine: 2-core "
        "x86_64 CPU, no GPU. Action L1 against the expert's actions, the last (padding) step left out.",
        "",
        f"Seen-task demos the map is fitted on: {res['demos']} (tasks {', '.join(map(str, res['seen_task_ids']))}). "
        "Leave-one-task-out L1 of the map on the demos (true states): "
        + ", ".join(f"task {t} {v:.3f}" for t, v in res["held_out_task"].items()) + ". The demos' mean "
        "state change per step, per state dimension (what the map differentiates): "
        + ", ".join(f"{v:.4f}" for v in res["state_step"]) + ".",
        "",
        table,
        *(["", meta["note"]] if meta.get("note") else []),
        ""])


# --------------------------------------------------------------------------- the action IDM study
def idm_variant_command(row: dict, config_path: str) -> str:
    """The command that produced a row (older JSON files lack it: rebuilt from the overrides)."""
    if row.get("command"):
        return row["command"]
    trials = row["withheld_rollouts"] // max(len(row["withheld_tasks"]), 1)
    return (f'python benchmarks/idm_study.py --config {config_path} --variant "{row["name"]}:'
            f'{",".join(row["overrides"])}" --withheld-trials {trials} --num-frames 120')


def _play_note(row: dict) -> str:
    return f" (incl. {row['play_steps']} play)" if row.get("play_steps") else ""


def _finished(row: dict) -> str:
    if not row.get("finished_utc"):
        return ""
    load = f", 1-min load average {row['load_avg_1min']} on the 2 cores" if row.get("load_avg_1min") else ""
    return f" (finished {row['finished_utc']}{load})"


def idm_study_report(rows: list[dict], meta: dict) -> Report:
    """``idm.md`` / ``idm_<benchmark>.md`` from the study's rows (``idm*.json``) and ``meta``: ``study`` (the
    config's ``benchmark``, ``regime``, ``seen_tasks``, ``withheld_tasks``, ``demos_per_task``), ``config``
    (its path as the commands quote it) and ``note`` (paragraphs added under the table)."""
    cfg_study, config_path, note = meta["study"], meta["config"], meta.get("note", "")
    table = Table(["variant", "δ", "view (px)", "steps", "train / val samples", "val loss", "ValAcc", "val L1",
                   "withheld oracle: ValAcc", "L1", "step-average L1", "train mean L1", "train time"],
                  align="lrrrlrrrrrrrr")
    for r in rows:
        w = r["withheld"]
        table.add(r["name"], r["frame_offset"], r["view_size"][0], r["steps"],
                  f"{r['n_train']}{_play_note(r)} / {r['n_val']}", f"{r['val_loss']:.4f}",
                  f"{100 * r['val_acc']:.1f}%", f"{r['val_l1']:.4f}", f"{100 * w['val_acc']:.1f}% (n={w['n']})",
                  f"{w['l1']:.4f}", f"{r['withheld_step_mean']['l1']:.4f}", f"{r['withheld_train_mean']['l1']:.4f}",
                  f"{r['seconds'] / 60:.1f} min")
    lines: list = [
        "# Action IDM: validation and withheld-task oracle frames", "",
        "Produced by `benchmarks/idm_study.py` (one command per row, listed below the table) on the "
        "study's demonstrations (`v2w quickstart`'s or the study's data stage); machine: 2-core x86_64 CPU, "
        "no GPU, shared with other jobs. Study: "
        f"{cfg_study['benchmark']} {cfg_study['regime']} regime ({config_path}); seen tasks "
        f"{', '.join(map(str, cfg_study['seen_tasks']))} ({cfg_study['demos_per_task']} demos each), withheld "
        f"{', '.join(map(str, cfg_study['withheld_tasks'])) or 'none'}. The IDM trains on the seen tasks' "
        "demonstrations only (the regime builder's `idm` consumer; the study re-checks that no withheld task is "
        "among them).",
        "",
        "ValAcc is the paper's (App. A): the share of samples whose every action dimension is within 0.05 of the "
        "truth; the validation split is the paper's (min(floor(0.05 N), 2000) random frame-level samples). "
        "*Withheld oracle* = the simulator's frames of the scripted expert on the withheld tasks from their "
        "first frames (what the `oracle` rung of the ladder labels), scored against the expert's actions; "
        "baselines on the same frames: the seen demos' per-step average action, and the training mean. "
        "Train time is wall clock, so it grows with the shared machine's load."
        + (" *Play* rows add `idm.play` rollouts (v2w_policies/training/play.py: the scripted expert of a "
           "seen task with noise on its motion and stretches of random motion, in that seen task's env; never "
           "a withheld task) as training samples only: their validation split is the demos' own, the same as "
           "the other rows'. Play generation time is not in the train time." if any(
               r.get("play_steps") for r in rows) else "")
        + (" Rows with `idm.play.other_tasks` add play in the envs of the suite's tasks outside the study "
           "(`all`: every one the regime's split does not withhold; the split's other withheld tasks are "
           "excluded too, and naming one raises `LeakError`)." if any(
               "idm.play.other_tasks" in o for r in rows for o in r["overrides"]) else ""),
        "",
        table]
    if any("reverse_prob" in o for r in rows for o in r["overrides"]):
        lines += ["", "`reverse_prob` rows train on time-reversed windows too (`(t+d, t, t-d)` with the motion "
                  "dimensions of the label negated, the gripper kept; `pipeline.reverse_sign`), seen tasks' "
                  "demos only. On the siblings split every withheld task is the mirror of a seen one "
                  "(faucet-close / faucet-open, window-close / window-open), so a reversed seen window resembles "
                  "a withheld one: the gain on the withheld frames is that pairing's, and a split without "
                  "mirror pairs would not get it from reversal."]
    seen_seeds: dict = {}
    for r in rows:  # one line per validation split (the seed draws it)
        b = r.get("val_baselines")
        if b and b["seed"] not in seen_seeds:
            seen_seeds[b["seed"]] = (f"seed {b['seed']} (n={b['n']}): task-and-step average "
                                     f"{100 * b['step_average']:.1f}%, previous step's action "
                                     f"{100 * b['previous']:.1f}%, mean of the two neighbouring steps' actions "
                                     f"{100 * b['neighbour_mean']:.1f}%")
    if seen_seeds:
        lines += ["", "Blind ValAcc on the same validation samples (no frames read; `val_baselines`): "
                  + "; ".join(seen_seeds.values()) + ". The last is what recalling the neighbouring training "
                  "frames gives: an IDM above it reads the motion."]
    if any("idm.project=true" in o for r in rows for o in r["overrides"]):
        lines += ["", "`idm.project=true` rows clamp every prediction to the range of the training actions and "
                  "set each binary dimension (LIBERO's gripper command, -1 or +1) to the nearer of its two "
                  "values (`IDMResNet.project`, `models.idm.target_space`); the ValAcc, L1 and withheld columns "
                  "score those projected predictions, which is what `label_video` hands the pseudo buffer."]
    beats = [r["name"] for r in rows if r["withheld"]["l1"] < r["withheld_step_mean"]["l1"]]
    lines += ["", "On the withheld tasks' oracle frames, the IDM beats the seen demos' per-step average action in: "
              + (", ".join(f"`{b}`" for b in beats) if beats else "no variant") + ". Validation frames are random "
              "frames of the training episodes, so ValAcc rewards interpolating between neighbouring training "
              "frames; the withheld columns measure what the pseudo buffer gets.",
              ] + (["", note] if note else []) + [
              "", "Commands:", ""] + [f"- `{r['name']}`: `{idm_variant_command(r, config_path)}`{_finished(r)}"
                                      for r in rows] + ["",
              "Paper (tab:idm_results, LIBERO, ResNet-50 at 224x448, 200k steps): action ValAcc 85.8%, val L1 0.0112; "
              "state ValAcc 100.0%, val L1 0.0020.", ""]
    return Report(lines)


def idm_study_meta(cfg_study: dict, config_path: str, note: str = "") -> dict:
    """What :func:`idm_study_report` needs of the study's config, kept beside the rows (``idm*.meta.json``)
    so the table rebuilds from the committed files alone."""
    return {"study": {k: cfg_study[k] for k in ("benchmark", "regime", "seen_tasks", "withheld_tasks",
                                                 "demos_per_task")},
            "config": config_path, "note": note}
