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
    from leaderboards.build import figure_link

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
    # Boards measured before the gate had sign agreement keep their columns as they were.
    signs = any(r.get("idm_sign_agreement") is not None for r in rows)
    labels = Table(["teacher", "tasks", "IDM", "IDM L1 (teacher frames)", "per action dim", "IDM L1 (oracle frames)",
                    "blind label L1", "blind, per action dim"]
                   + (["sign agreement (teacher frames)", "sign agreement (oracle frames)", "blind sign agreement"]
                      if signs else []), align="lllrlrrl" + ("rrr" if signs else ""),
                   title="Labels: each IDM's action L1 on the teacher's frames", level=2)
    oracle_sign = {(r["idm"], r["group"]): r.get("idm_sign_agreement") for r in rows if r["checkpoint"] is None}
    for r in sorted(rows, key=lambda r: idms.index(r["idm"])):
        labels.add(r["teacher"], r["group"], f"`{r['idm']}`", f(r["idm_l1"], 3), dims(r.get("idm_l1_dims")),
                   f(oracle_l1.get((r["idm"], r["group"])), 3), f(r["task_step_mean_l1"], 3),
                   dims(r.get("task_step_mean_l1_dims")),
                   *((f(r.get("idm_sign_agreement"), 2), f(oracle_sign.get((r["idm"], r["group"])), 2),
                      f(r.get("task_step_mean_sign_agreement"), 2)) if signs else ()))
    return Report([
        "# Teacher quality: generated futures against the simulator's, from held-out init states", "", header, "",
        futures, "", labels, "", "## Bars (issue 30)", "",
        "Seen teacher MSE at most half of copy-first; withheld teacher MSE below copy-first; an IDM's L1 "
        "on the withheld teacher frames below the blind label (shown beside its L1 on the oracle's own "
        "frames, what a perfect teacher would get)."
        + (" Sign agreement: the share of the expert's clear moves (|a| > 0.1) whose label points the same way; "
           "0.5 is a label that carries nothing about the frames." if signs else ""),
        "", *teacher_quality_bars(rows), "",
        f"![generated vs real]({figure_link('teacher_quality_sheet.png')})", ""])


# --------------------------------------------------------------------------- the student's video
def student_video_report(results: dict) -> Report:
    """``student_video_quality.md`` from ``student_video_quality.json``: ``summary`` (one row per student and
    group), ``args`` and ``meta`` (``machine``, ``date``, ``minutes``)."""
    from leaderboards.build import figure_link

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
        f"![predicted vs real]({figure_link('student_video_sheet.png')})", "",
        table, "",
        "ratio: the prediction's moving-pixel MSE over copy-first's (a video that never moves); below 1, "
        "the video expert predicts where the scene moves. Per view: the same over the agentview (left) and "
        "wrist (right) halves.", ""])


# --------------------------------------------------------------------------- teacher learning curves
def teacher_curves_report(results: dict) -> Report:
    """``teacher_curves.md`` from ``teacher_curves.json`` (``benchmarks/teacher_curves.py``): ``points`` (one per
    scored checkpoint: ``step``, ``heldout_loss``, per group the gate's means), ``args``, ``clips`` and ``meta``."""
    from leaderboards.build import figure_link

    args, meta = results["args"], results["meta"]

    def ratio(g):
        return f"{g['teacher_mse'] / g['copy_first_mse']:.2f}x" if g["teacher_mse"] is not None else "-"

    def versus(g, key, blind, digits):
        if g[key] is None:
            return "-"
        return f"{g[key]:.{digits}f} vs {g[blind]:.{digits}f}" if g[blind] is not None else f"{g[key]:.{digits}f}"

    table = Table(["updates", "held-out loss", "seen: future / copy-first", "withheld: future / copy-first",
                   "seen: label L1 vs blind", "withheld: label L1 vs blind", "seen: sign agreement vs blind",
                   "withheld: sign agreement vs blind"], align="rrrrrrrr")
    for p in results["points"]:
        s, w = p["seen"], p["withheld"]
        table.add(p["step"], f"{p['heldout_loss']:.4f}", ratio(s), ratio(w),
                  versus(s, "idm_l1", "task_step_mean_l1", 3), versus(w, "idm_l1", "task_step_mean_l1", 3),
                  versus(s, "idm_sign_agreement", "task_step_mean_sign_agreement", 2),
                  versus(w, "idm_sign_agreement", "task_step_mean_sign_agreement", 2))
    n = results["points"][0]["seen"]["n"], results["points"][0]["withheld"]["n"]
    return Report([
        "# Teacher learning curves: one fine-tuning run scored after each snapshot, held-out init states", "",
        f"Command: `{meta['command']}`; machine: {meta['machine']}, {meta['date']}, {meta['minutes']} min with "
        f"other jobs on the cores (load average {' / '.join(str(x) for x in meta['load_average'])} at the end). "
        f"Regime: {args['benchmark']}/{args['suite']} {args['regime']} {args['split']}, tasks {args['tasks']}; "
        f"start checkpoint {args['init_from'] or 'random weights'}, {args['steps']} updates in all (the "
        f"learning-rate schedule is the whole run's: warm-up, then cosine); {n[0]} seen and {n[1]} withheld "
        f"rollouts of {args['frames']} frames from init states {args['trial_start']} on (no demo's), against the "
        f"scripted expert from the same states; labels by `{args['idm']}`.", "",
        table, "",
        "Held-out loss: the teacher's flow-matching loss on the expert's own clips from those init states "
        f"({results['clips']} clips, the same noise draws for every row). Future / copy-first: moving-pixel "
        "MSE of the generated futures over that of a video that never moves (below 1: it shows where the "
        "scene moves). Sign agreement: the share of the expert's clear moves (|a| > 0.1) whose label points "
        "the same way; 0.5 is a label that carries nothing about the frames; blind: the seen demos' "
        "task-and-step average action.", "",
        f"![teacher learning curves]({figure_link('teacher_curves.png')})", ""])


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


# --------------------------------------------------------------------------- scripted experts (any benchmark)
EXPERT_GROUPS = {"task": "task_name", "task_suite": "task_suite", "factor": "factor", "variant": "variant"}


def expert_table_report(episodes: list[dict], by: list[str], meta: dict) -> Report:
    """A scripted expert's success table: one row per group (``by``: keys of :data:`EXPERT_GROUPS`) of the
    recorded episodes (rows of ``leaderboards.build.load_episodes``), then an ``all`` row. ``meta``: the
    ``command``, ``machine`` and ``built`` stamp of the call, and ``notes`` (lines under the header)."""
    from leaderboards.build import wilson_interval

    keys = [EXPERT_GROUPS[b] for b in by]
    groups: dict[tuple, list[dict]] = {}
    for e in episodes:
        groups.setdefault(tuple(e[k] for k in keys), []).append(e)
    bench = sorted({e["benchmark"] for e in episodes})
    table = Table([b.replace("_", " ") for b in by] + ["success", "95% CI", "episodes", "mean steps (successes)",
                                                       "raised", "trials"])
    total_k = total_n = 0
    for key in sorted(groups, key=lambda k: tuple(str(x) for x in k)):
        eps = groups[key]
        k, n = sum(int(e["success"]) for e in eps), len(eps)
        total_k, total_n = total_k + k, total_n + n
        lo, hi = wilson_interval(k, n)
        steps = [e["steps"] for e in eps if e["success"]]
        trials = sorted({e["trial"] for e in eps})
        table.add(*map(str, key), f"{k}/{n} ({100 * k / n:.0f}%)", f"{100 * lo:.0f}-{100 * hi:.0f}%", n,
                  f"{sum(steps) / len(steps):.0f}" if steps else "-", sum(1 for e in eps if e["error"]),
                  f"{trials[0]}-{trials[-1]}" if len(trials) > 1 else trials[0])
    table.add("**all**", *[""] * (len(by) - 1), f"{total_k}/{total_n} ({100 * total_k / max(total_n, 1):.0f}%)",
              *[""] * 5)
    return Report([f"# Scripted expert: {', '.join(bench)}", "",
                   f"- Command: `{meta['command']}`",
                   f"- Episodes: {len(episodes)} from `{sorted({e['suite'] for e in episodes})}`",
                   f"- Machine: {meta['machine']}; built {meta['built']}", *(f"- {n}" for n in meta["notes"]), "",
                   table, ""])


# --------------------------------------------------------------------------- LIBERO's scripted experts
LIBERO_EXPERT_SUITE = "experts-libero"


def libero_expert_rows(episodes: list[dict]) -> list[dict]:
    """One row per LIBERO task of the expert's episodes (``suite``, ``task_id``, ``trial``, ``success``,
    ``steps``, ``error``), in LIBERO's suite order."""
    from v2w_envs.protocol import LIBERO_TASKS

    rows = []
    keys = sorted({(e["suite"], e["task_id"]) for e in episodes},
                  key=lambda k: (list(LIBERO_TASKS).index(k[0]), k[1]))
    for suite, tid in keys:
        eps = [e for e in episodes if (e["suite"], e["task_id"]) == (suite, tid)]
        ok = [e["steps"] for e in eps if e["success"]]
        rows.append(dict(suite=suite, task_id=tid, instruction=LIBERO_TASKS[suite][tid],
                         successes=len(ok), trials=len(eps), mean_steps=(sum(ok) / len(ok)) if ok else None,
                         failed_trials=sorted(e["trial"] for e in eps if not e["success"]),
                         errors=sorted({e["error"] for e in eps if e.get("error")})))
    return rows


def libero_expert_totals(rows: list[dict]) -> tuple[int, int, int]:
    """(successes, trials, tasks at >= 90%) over the table's rows."""
    return (sum(r["successes"] for r in rows), sum(r["trials"] for r in rows),
            sum(r["successes"] >= 0.9 * r["trials"] for r in rows))


def libero_expert_cells(r: dict, *extra: str) -> list[str]:
    """``suite, id, instruction, *extra, success, rate, mean steps, failed`` of a task row."""
    mean = f"{r['mean_steps']:.0f}" if r["mean_steps"] is not None else "-"
    fails = ", ".join(map(str, r["failed_trials"])) or "-"
    return [r["suite"], str(r["task_id"]), r["instruction"], *extra, f"{r['successes']}/{r['trials']}",
            f"{100 * r['successes'] / max(r['trials'], 1):.0f}%", mean, fails]


def libero_expert_raised(rows: list[dict], limit: int | None = None) -> list[str]:
    errs = [(r, e) for r in rows for e in r["errors"]]
    if not errs:
        return []
    return ["", "Episodes that raised: " + "; ".join(f"{r['suite']} {r['task_id']}: {e[:limit]}" for r, e in errs)]


def id_ranges(ids) -> str:
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7-8'."""
    ids = sorted(set(ids))
    out, start = [], None
    for i, k in enumerate(ids):
        if start is None:
            start = k
        if i + 1 == len(ids) or ids[i + 1] != k + 1:
            out.append(f"{start}" if start == k else f"{start}-{k}")
            start = None
    return ", ".join(out) or "-"


def read_causes(path: str | Path) -> dict[str, str]:
    """The hand-written notes kept under an expert table: one ``- **task**: cause`` line each, in file order.

    A ``- **`` line whose key is not closed by ``**:`` is an error (it would render as a stray ``**:``)."""
    causes = {}
    for n, line in enumerate(Path(path).read_text().splitlines(), 1):
        if line.startswith("- **"):
            key, sep, text = line[4:].partition("**:")
            if not sep or "**" in key:
                raise ValueError(f"{path}:{n}: a note line must read '- **task**: cause' (the key closed by "
                                 f"'**:'), got {line[:80]!r}")
            causes[key] = text.strip()
    return causes


def libero_expert_report(episodes: list[dict], meta: dict, causes: dict | None = None) -> Report:
    """``experts_libero.md`` from the expert episodes of ``experts_libero.db`` (also ``started`` and
    ``seconds``); ``meta``: ``command``, ``machine`` and ``versions`` (a line) of the call; ``causes``: the
    hand-written failure causes (:func:`read_causes`)."""
    import time

    from v2w_envs.protocol import LIBERO_TASKS, STEP_LIMITS

    rows = libero_expert_rows(episodes)
    for r in rows:
        eps = [e for e in episodes if (e["suite"], e["task_id"]) == (r["suite"], r["task_id"])]
        r["covered"] = id_ranges(e["trial"] for e in eps)
        days = sorted({time.strftime("%Y-%m-%d", time.gmtime(e["started"])) for e in eps if e.get("started")})
        r["recorded"] = days[0] if len(days) == 1 else (f"{days[0]} to {days[-1]}" if days else "-")
    total, n, at90 = libero_expert_totals(rows)
    wall = sum(e["seconds"] or 0.0 for e in episodes)
    steps = sum(max(e["steps"], 0) for e in episodes)
    table = Table(["suite", "id", "instruction", "init states", "success", "rate", "mean steps (successes)",
                   "failed init states", "recorded"], align="lrllrrrll")
    for r in rows:
        table.add(*libero_expert_cells(r, r["covered"]), r["recorded"])
    lines: list = [
        "# LIBERO scripted experts: success per task",
        "",
        "`v2w_envs.experts.libero.LiberoExpert` (closed loop on privileged simulator state: object, "
        "fixture and BDDL region poses; no recorded actions) through the evaluation harness "
        f"(`--policy expert`, suite `suites/{LIBERO_EXPERT_SUITE}.yaml`, env `Vid2WAM/LiberoLowData-v0`), "
        f"step limits {STEP_LIMITS['openvla']} (after 10 settle steps). Success = LIBERO's BDDL goal "
        "(`info['is_success']`, the episode terminates). Built from every expert episode in the results "
        "database; the *init states* column says exactly which official init states each row covers, and "
        "*recorded* the UTC day its episodes ran (the expert code of that day: `git log` on "
        "`v2w_envs/experts/libero`; a row is re-measured after a change with `--rerun`).",
        "",
        f"- Command: `{meta['command']}`; episodes recorded by `python benchmarks/expert_success.py --benchmark libero "
        "--db leaderboards/databases/experts_libero.db --tasks SUITE:ID --trials 50` (or "
        "`v2w eval experts-libero --policy expert --db leaderboards/databases/experts_libero.db` for all of them).",
        f"- Machine: {meta['machine']}, niced and shared with other jobs; {len(episodes)} episodes, {steps} env "
        f"steps, {wall:.0f} s of episode wall time ({60 * len(episodes) / max(wall, 1e-9):.1f} episodes/min, "
        f"{steps / max(wall, 1e-9):.0f} steps/s in one process). The episodes render no image: observations "
        "render lazily and the expert reads only simulator state, so a run is physics bound.",
        meta["versions"],
        f"- Overall (measured rows only): **{total}/{n} = {100 * total / max(n, 1):.1f}%**; {at90}/{len(rows)} "
        f"measured tasks at >= 90%; {len(rows)}/{sum(map(len, LIBERO_TASKS.values()))} tasks measured.",
        "",
        table,
    ]
    measured = {(r["suite"], r["task_id"]) for r in rows}
    missing = [f"{s} {i}" for s in LIBERO_TASKS for i in range(len(LIBERO_TASKS[s])) if (s, i) not in measured]
    if missing:
        lines += ["", f"Not in the database yet: {', '.join(missing)}."]
    lines += libero_expert_raised(rows, limit=200)
    if causes:
        lines += ["", "## Failure causes", ""]
        lines += [f"- **{k}**: {v}" for k, v in causes.items()]
    return Report(lines + [""])


def libero_expert_episodes(db_path: str | Path, label: str = "expert") -> list[dict]:
    """Every expert episode of the LIBERO experts suite recorded in ``db_path`` (the newest row per key)."""
    from suites import db as results_db

    conn = results_db.open_readonly(db_path)  # a mistyped path is an error, not a new empty database
    rows = conn.execute(
        "SELECT task_suite, task_id, trial, success, steps, error, wall_time_s, started_at FROM episodes "
        "WHERE suite = ? AND policy = ? ORDER BY id", (LIBERO_EXPERT_SUITE, label)).fetchall()
    conn.close()
    latest = {}
    for r in rows:
        latest[(r["task_suite"], r["task_id"], r["trial"])] = dict(
            suite=r["task_suite"], task_id=r["task_id"], trial=r["trial"], success=bool(r["success"]),
            steps=r["steps"], error=r["error"], seconds=r["wall_time_s"], started=r["started_at"])
    return list(latest.values())


# --------------------------------------------------------------------------- LIBERO-Plus's official ids
LIBERO_PLUS_EXPERT_SUITE = "experts-liberoplus"
LIBERO_PLUS_CATEGORIES = ("camera", "robot", "language", "noise", "layout", "background")
LIBERO_PLUS_RUN_KEY = "expert_liberoplus_run"  # the meta row where --run records how the episodes ran


def liberoplus_expert_episodes(db: str | Path, suite: str) -> list[dict]:
    """The newest expert episode per (task suite, task, trial, factor, variant) of ``suite`` in ``db``."""
    from suites import db as results_db

    conn = results_db.open_readonly(db)  # leaves no -wal/-shm beside a committed database
    rows = results_db.rows(conn, "suite = ? AND policy = 'expert'", (suite,))
    conn.close()
    latest = {(r["task_suite"], r["task_id"], r["trial"], r["factor"], r["variant"]): r for r in rows}
    return list(latest.values())


def liberoplus_causes(path: str | Path) -> dict[str, str]:
    """``{"suite id": cause}`` of the hand-written ``- **suite id**: cause`` lines (none when no file)."""
    out = {}
    if Path(path).exists():
        for line in Path(path).read_text().splitlines():
            if line.startswith("- **"):
                key, _, text = line[4:].partition("**:")
                out[key.strip()] = text.strip()
    return out


def rate_cell(k: int, n: int) -> str:
    """``k/n = p% [lo, hi]`` with the 95% Wilson interval; ``–`` for no episodes."""
    from leaderboards.build import wilson_interval

    if not n:
        return "–"
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} = {100 * k / n:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def _liberoplus_reading(eps: list[dict], base: dict) -> str:
    """One line: how many failures the plain task shares (from the same init state), which it does not."""
    fails = [e for e in eps if not e["success"]]
    known = [e for e in fails if (e["task_suite"], e["task_id"]) in base]
    shared = [e for e in known if not base[(e["task_suite"], e["task_id"])]["success"]]
    own = [e for e in known if base[(e["task_suite"], e["task_id"])]["success"]]
    return (f"- Reading: {len(shared)} of the {len(fails)} failures are tasks the expert also fails on plain LIBERO "
            f"from init state 0 ({len(fails) - len(known)} not checked); the perturbation itself caused "
            + (", ".join(f"{e['task_suite']} {e['variant']} ({e['factor']})" for e in own) or "none")
            + " (causes below).")


def liberoplus_run_conditions(db: str | Path) -> str:
    """How the episodes ran (workers, niceness, load), as ``--run`` recorded them in the database's meta."""
    import json
    import sqlite3

    from suites.db import open_readonly

    conn = open_readonly(db)
    try:
        row = conn.execute("SELECT value FROM meta WHERE key = ?", (LIBERO_PLUS_RUN_KEY,)).fetchone()
    except sqlite3.OperationalError:  # no meta table: an older database
        row = None
    finally:
        conn.close()
    if row is None:  # episodes recorded by `v2w eval` directly, not through --run
        return "run conditions (workers, load) not recorded in this database"
    info = json.loads(row[0])
    workers = f"{info['workers']} worker process{'es' if info['workers'] != 1 else ''}"
    return (f"{workers} at nice {info['nice']}, run on {info['day']}; 1-minute load average "
            f"{info['load_before']} before and {info['load_after']} after, on {info['cores']} cores")


def liberoplus_expert_report(db: str | Path, meta: dict, causes: dict[str, str]) -> Report:
    """``experts_liberoplus.md`` from ``experts_liberoplus.db``; ``meta``: the call's ``command``, ``machine``
    and ``versions`` (the packages line); ``causes``: :func:`liberoplus_causes` of the hand-written file."""
    from leaderboards import build as lb
    from v2w_envs import protocol
    from v2w_envs.benchmark import get_benchmark

    suite = LIBERO_PLUS_EXPERT_SUITE
    suite_order = list(protocol.LIBERO_TASKS)
    eps = liberoplus_expert_episodes(db, suite)
    base = {(e["task_suite"], e["task_id"]): e for e in liberoplus_expert_episodes(db, LIBERO_EXPERT_SUITE)
            if e["trial"] == 0}
    # the perturbation in words, from the episodes' own benchmark (its descriptor knows its catalog)
    described = {(e["task_suite"], e["variant"]): get_benchmark(e["benchmark"]).describe_variant(e["task_suite"],
                                                                                                e["variant"])
                 for e in eps}
    wall = sum(e["wall_time_s"] or 0.0 for e in eps)
    steps = sum(max(e["steps"], 0) for e in eps)
    ok = sum(e["success"] for e in eps)
    errors = [e for e in eps if e["error"]]
    per_category = Table(["category", "catalog", "variants (suites)", "success [95% CI]", "mean steps (successes)",
                          "failed variants", "of them, base task also fails from init 0"], align="lllrrll",
                         title="Per category", level=2)
    for cat in LIBERO_PLUS_CATEGORIES:
        ce = [e for e in eps if e["factor"] == cat]
        if not ce:
            continue
        k = sum(e["success"] for e in ce)
        succ = [e["steps"] for e in ce if e["success"]]
        fails = [e for e in ce if not e["success"]]
        suites = sorted({e["task_suite"] for e in ce}, key=suite_order.index)
        also = [e for e in fails if (b := base.get((e["task_suite"], e["task_id"]))) is not None and not b["success"]]
        known = [e for e in fails if (e["task_suite"], e["task_id"]) in base]
        per_category.add(cat, "official", f"{len(ce)} ({', '.join(suites)})", rate_cell(k, len(ce)),
                         f"{sum(succ) / len(succ):.0f}" if succ else "–",
                         ", ".join(f"{e['task_suite']} {e['variant']}" for e in fails) or "–",
                         f"{len(also)}/{len(known)}" if known else "–")
    per_suite = Table(["suite", *LIBERO_PLUS_CATEGORIES, "all"], align="l" + "r" * (len(LIBERO_PLUS_CATEGORIES) + 1))
    for s in protocol.LIBERO_TASKS:
        cells = []
        for cat in LIBERO_PLUS_CATEGORIES:
            ce = [e for e in eps if e["task_suite"] == s and e["factor"] == cat]
            cells.append(f"{sum(e['success'] for e in ce)}/{len(ce)}" if ce else "–")
        se = [e for e in eps if e["task_suite"] == s]
        per_suite.add(s, *cells, f"{sum(e['success'] for e in se)}/{len(se)}")
    # The leaderboard's LIBERO-Plus table on these episodes: the paper's rows beside the expert's.
    board = lb.build_table("libero_plus", [e for e in lb.load_episodes(db) if e["suite"] == suite])
    fails = [e for e in eps if not e["success"]]
    failed = Table(["suite", "id", "category", "task", "perturbation", "steps", "base task from init 0", "cause"],
                   align="lrlllrll", title="Failed variants and their causes", level=2)
    for e in sorted(fails, key=lambda e: (LIBERO_PLUS_CATEGORIES.index(e["factor"]), suite_order.index(
            e["task_suite"]), e["variant"])):
        b = base.get((e["task_suite"], e["task_id"]))
        cause = causes.get(f"{e['task_suite']} {e['variant']}", "not yet looked at")
        if e["error"]:
            cause = f"raised: {e['error'].splitlines()[0][:160]}. " + cause
        failed.add(e["task_suite"], e["variant"], e["factor"], f"{e['task_id']}: {e['task_name']}",
                   described[(e["task_suite"], e["variant"])], e["steps"],
                   "–" if b is None else ("succeeds" if b["success"] else f"fails ({b['steps']} steps)"), cause)
    every = Table(["suite", "id", "category", "task", "perturbation", "success", "steps"], align="lrlrllr",
                  title="Every variant", level=2)
    for e in sorted(eps, key=lambda e: (suite_order.index(e["task_suite"]), LIBERO_PLUS_CATEGORIES.index(e["factor"]),
                                        e["variant"])):
        every.add(e["task_suite"], e["variant"], e["factor"], e["task_id"],
                  described[(e["task_suite"], e["variant"])],
                  "yes" if e["success"] else "no", e["steps"])
    return Report([
        "# LIBERO scripted experts on the official LIBERO-Plus ids: success per category",
        "",
        "`v2w_envs.experts.libero.LiberoExpert` (closed loop on privileged simulator state; no image) through the "
        f"evaluation harness (`--policy expert`, suite `suites/{suite}.yaml`, env `Vid2WAM/LiberoPlus-v0`). "
        "**Catalog: official** — every episode is an official LIBERO-Plus id (`catalog='official'`), a seeded "
        "subsample (`variants: {catalog: liberoplus/official, per_factor: 3, seed: 0}`: 3 per category per suite) "
        "of the 7,045 ids that run with LIBERO's assets; light has none offline and background only object's 62. "
        "One episode per variant from its own init state (LIBERO-Plus's protocol: the base task's state 0, a "
        "layout variant's own state), OpenVLA step limits "
        f"{protocol.STEP_LIMITS['openvla']}, success = the BDDL goal.",
        "",
        f"- Command: `{meta['command']}`; episodes recorded by `python benchmarks/expert_liberoplus.py --run "
        f"--baseline` (= `v2w eval {suite} --policy expert --db leaderboards/databases/experts_liberoplus.db`, then "
        "the plain LIBERO tasks of the failed variants from init state 0, suite `experts-libero`, trial 0).",
        f"- Machine: {meta['machine']}, {liberoplus_run_conditions(db)}; "
        f"{len(eps)} episodes, {steps} env steps, {wall:.0f} s of episode wall time "
        f"({steps / max(wall, 1e-9):.0f} steps/s, scene build included). No frame is rendered: the expert reads "
        "state, observations render lazily and the suite turns the env checker off "
        "(`tests/test_liberoplus_official.py::test_expert_episode_on_an_official_id_renders_nothing`).",
        meta["versions"],
        f"- Overall: **{rate_cell(ok, len(eps))}** (95% Wilson interval); episodes that raised: {len(errors)}.",
        _liberoplus_reading(eps, base),
        "",
        per_category,
        "",
        "Per suite (successes/variants):",
        "",
        per_suite,
        "",
        "## In the leaderboard's LIBERO-Plus table",
        "",
        "The same episodes as a row of the leaderboard's LIBERO-Plus table (`leaderboards/build.py`, "
        "`v2w leaderboard --db leaderboards/databases/experts_liberoplus.db --out OUT`), beside the paper's rows "
        "(catalog: all 10,030 official ids; the expert's row: the official-id subsample above). "
        "A privileged expert is not a learned policy: the row says what the perturbations do to the task "
        "itself, not to perception.",
        "",
        lb.to_markdown(board).split("\n", 2)[2].strip(),
        "",
        failed,
        "",
        every,
        ""])
