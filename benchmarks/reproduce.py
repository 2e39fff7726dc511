"""Reproduction study at CPU scale, with teacher quality as a controlled variable.

Builds on the quickstart's stages (same demos, IDM and learned teacher in
``--base``, default ``runs/quickstart``), then for every teacher of the ladder

    learned                      the video diffusion teacher trained from scratch here
    degraded:<name>=<s>          the simulator oracle with a named generation error
    oracle                       the simulator + scripted expert (upper bound: its frames only
                                 ever enter the pseudo buffer, labelled by the IDM)

builds a pseudo buffer (``v2w distill``), trains each student variant on real +
pseudo data (``v2w train student``) and evaluates it on the seen and withheld tasks
(``v2w eval --label <variant>@<teacher>``). Fast-WAM (real data only) and the
expert come from the quickstart's database. Everything lands in one results
database; ``v2w leaderboard`` then renders the tables, and this script also
writes ``leaderboards/tables/teacher_ladder.md, leaderboards/figures/teacher_ladder.png``: success vs teacher with 95%
Wilson intervals.

Usage::

    python benchmarks/reproduce.py [--config v2w_cli/quickstart.yaml] [--base runs/quickstart] [--trials 10]
        [--teachers learned,degraded:blur=0.5,oracle] [--variants vid2wam,no-adapter]
        [--set student.lambda_pseudo=1.0 --tag lp1]

``--config v2w_cli/studies/metaworld-lowdata.yaml`` runs the same ladder in the
low-data regime (its own demos, IDM and teacher under ``runs/<name>``);
``--set`` trains the students of this call with config overrides, labelled
``variant@teacher[tag]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from leaderboards.paired import (REFERENCE_POLICY, PairedCounts, pair_outcomes, parse_label,  # noqa: E402
                                 pooled_over_seeds, reference_label, split_seed)

ROOT = Path(__file__).resolve().parents[1]


def teacher_slug(spec: str) -> str:
    return (
        spec.replace(":", "-").replace("=", "").replace(",", "+").replace(".", "").replace("/", "-").replace(" ", "-")
    )


def main() -> int:
    from v2w_cli.main import main as v2w
    from v2w_cli.quickstart import load_config, plan, write_suite

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default=None, help="working folder (default: runs/quickstart for the embedded "
                                                  "config, runs/<config name> otherwise)")
    ap.add_argument("--config", default=str(ROOT / "v2w_cli" / "quickstart.yaml"),
                    help="a quickstart-style YAML: the tasks, regime and trials of the study")
    ap.add_argument("--trials", type=int, default=10, help="evaluation trials per task")
    ap.add_argument("--teachers", default="learned,degraded:blur=0.5,oracle")
    ap.add_argument("--variants", default="vid2wam")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="student config override for these runs, e.g. student.lambda_pseudo=1.0 (repeatable)")
    ap.add_argument("--tag", default=None, help="label suffix for runs with --set (default: the overrides)")
    ap.add_argument("--num-frames", type=int, default=None,
                    help="frames per pseudo rollout (default: the config's distill.num_frames); teachers are "
                         "then labelled <spec>/<N>f and get their own buffers")
    ap.add_argument("--out", default=str(ROOT / "leaderboards"),
                    help="board folder: the ladder table goes to OUT/tables/, its figure to OUT/figures/")
    ap.add_argument("--report-only", action="store_true", help="only rewrite the ladder table/figure from the database")
    args = ap.parse_args()

    cfg = load_config(args.config)
    cfg["eval_trials"] = args.trials
    cfg["_path"] = os.path.relpath(args.config, ROOT)
    base = Path(args.base or ("runs/quickstart" if cfg["name"] == "quickstart" else f"runs/{cfg['name']}"))
    stages = dict(plan(cfg, base))
    (base / ".stages").mkdir(parents=True, exist_ok=True)
    for name in shared_stages(stages, args.teachers.split(",")):  # resume or reuse the quickstart's
        if not (base / ".stages" / f"{name}.json").exists():
            print(f"[reproduce] running shared stage {name}", flush=True)
            t0 = time.time()
            if v2w(stages[name]):
                return 1
            (base / ".stages" / f"{name}.json").write_text(json.dumps(
                {"argv": stages[name], "seconds": time.time() - t0, "finished": time.strftime("%F %T")}))
    (base / "study").mkdir(parents=True, exist_ok=True)
    suite = write_suite(cfg, base / "study")
    db = str(base / "study" / "results.db")
    tag = args.tag if args.tag is not None else ",".join(args.overrides)
    variants = args.variants.split(",")
    if "fastwam" in variants and not tag:
        raise SystemExit("--variants fastwam retrains the baseline; only useful with --set/--tag "
                         "(the untagged Fast-WAM is the quickstart's)")
    if args.report_only:
        write_ladder(db, Path(args.out), cfg, base, float("nan"), command=call_command())
        return 0
    train_argv = stages["fastwam"][: stages["fastwam"].index("--variant")]  # train student + regime + config
    distill_argv = stages["distill"]
    started = time.time()
    workers = ["--workers", str(cfg["eval_workers"])]
    runs = [["eval", str(suite), "--policy", "fastwam", "--checkpoint", str(base / "fastwam"),
             "--db", db, *workers, "--label", "fastwam"],
            ["eval", str(suite), "--policy", "expert", "--db", db, *workers]]
    if not (base / "fastwam" / "model").exists() and v2w(stages["fastwam"]):
        return 1
    overrides = [x for kv in args.overrides for x in ("--set", kv)]
    if "fastwam" in variants:  # real data only, so one per call whatever the teachers
        ckpt = base / "study" / f"fastwam-{teacher_slug(tag)}"
        if not (ckpt / "model").exists() and v2w([*train_argv, *overrides, "--variant", "fastwam", "--out", str(ckpt)]):
            return 1
        runs.append(["eval", str(suite), "--policy", "fastwam", "--checkpoint", str(ckpt), "--db", db, *workers,
                     "--label", f"fastwam[{tag}]"])
    for spec in args.teachers.split(","):
        teacher = str(base / "teacher") if spec == "learned" else spec
        if args.num_frames:
            spec = f"{spec}/{args.num_frames}f"
        slug = teacher_slug(spec)
        buf = base / "study" / f"buffer-{slug}"
        argv = list(distill_argv)
        argv[argv.index("--teacher") + 1] = teacher
        argv[argv.index("--out") + 1] = str(buf)
        if args.num_frames:
            argv += ["--num-frames", str(args.num_frames)]
        if v2w(argv):
            return 1
        for variant in variants:
            if variant == "fastwam":
                continue
            ckpt = base / "study" / (f"{variant}-{slug}" + (f"-{teacher_slug(tag)}" if tag else ""))
            argv = [*train_argv, *overrides, "--variant", variant, "--pseudo", str(buf), "--out", str(ckpt)]
            if not (ckpt / "model").exists() and v2w(argv):
                return 1
            runs.append(["eval", str(suite), "--policy", "vid2wam", "--checkpoint", str(ckpt), "--db", db, *workers,
                         "--label", f"{variant}@{spec}" + (f"[{tag}]" if tag else "")])
    for argv in runs:
        if v2w(argv):
            return 1
    v2w(["leaderboard", "--db", db, "--out", str(base / "study" / "leaderboard"), "--print", cfg["benchmark"]])
    write_ladder(db, Path(args.out), cfg, base, time.time() - started, command=call_command())
    return 0


def shared_stages(stages: dict, teachers: list[str]) -> list[str]:
    """The shared stages this call needs, in order: the demos and the IDM always (idm-state only with the
    config's idm_config), the learned teacher (and its pretraining) only when the ladder has the
    ``learned`` rung: an oracle-only study (e.g. kitchen-novel) would otherwise train a teacher it never uses."""
    learned = any(t == "learned" for t in teachers)
    wanted = ["data", "idm", "idm-state"] + (["pretrain-data", "teacher-pretrain", "teacher"] if learned else [])
    return [name for name in wanted if name in stages]


def teacher_quality(base: Path, spec: str, part: str = "all") -> dict | None:
    """The distill quality gate of a teacher's buffer (``part``: all, seen or withheld rollouts), or None."""
    q = base / "study" / f"buffer-{teacher_slug(spec)}" / "quality.json"
    if not q.exists():
        return None
    s = json.loads(q.read_text())["summary"].get(part)
    return s if s and s.get("n") else None


def baseline_quality(labels, base: Path) -> dict | None:
    """The quality gate the ladder takes its video baselines from: the first rung (in ``labels``' order) whose
    buffer has one; a buffer relabelled by another IDM (``v2w distill --relabel-from``) has none of its own."""
    for label in labels:
        spec = parse_label(label)[1]
        q = teacher_quality(base, spec) if spec else None
        if q:
            return q
    return None


def idm_cell(q: dict | None) -> str:
    """The IDM's L1 on a quality gate's rollouts, its ValAcc there in brackets."""
    if not q or q.get("idm_l1") is None:
        return "–"
    return f"{q['idm_l1']:.3f}" + (f" ({100 * q['idm_val_acc']:.1f}%)" if q.get("idm_val_acc") is not None else "")


def withheld_idm_cell(q: dict | None) -> str:
    """:func:`idm_cell` on the withheld tasks' rollouts beside the seen demos' per-step average
    action on the same frames: the labels the withheld part of the buffer gets, against a blind prior."""
    blind = q.get("task_step_mean_l1") if q else None
    return idm_cell(q) + (f" vs {blind:.3f}" if blind is not None and q.get("idm_l1") is not None else "")


def paired_cell(c: PairedCounts | None) -> str:
    if c is None or not c.n:
        return "–"
    return f"{100 * c.difference:+.1f} ({c.only_policy}/{c.only_reference} of {c.n}), p = {c.p_value:.4f}"


def table_head(lead: tuple[str, ...], align: str, parts: tuple, part_header: str, paired_header: str) -> list[str]:
    """A Markdown header: the ``lead`` columns (``align``: their ``|---|`` row), one column a part, and the
    last part's paired comparison with Fast-WAM."""
    return ["| " + " | ".join((*lead, *(f"{p}: {part_header}" for p in parts),
                               f"{parts[-1]} vs Fast-WAM, paired{paired_header}")) + " |",
            align + "---|" * len(parts) + "---|"]


def seed_groups(stats: dict) -> dict[tuple, dict[int, str]]:
    """``{(variant, teacher, tag without the seed): {seed: label}}``: the runs that differ only in the seed."""
    groups: dict[tuple, dict[int, str]] = {}
    for label in stats:
        variant, spec, tag = parse_label(label)
        base_tag, seed = split_seed(tag)
        groups.setdefault((variant, spec, base_tag), {})[seed] = label
    return groups


def seed_table(stats: dict, parts: tuple, outcome_maps: dict) -> list[str]:
    """Runs that differ only in the training seed, pooled, each paired episode by episode
    with Fast-WAM trained with the same seed and text (exact McNemar test on the pooled
    matched table; the last part: withheld in the novel regime). ``outcome_maps`` is
    ``{(label, part): {episode key: success}}``."""
    from leaderboards.build import wilson_interval

    groups = seed_groups(stats)

    def true_action_rung(variant: str, spec: str | None, base_tag: str) -> dict[int, str]:
        """The same frames with the expert's true actions: an IDM-labelled rung's upper bound."""
        if variant == REFERENCE_POLICY or not spec or spec.startswith("oracle-idm") or "/" not in spec:
            return {}
        return groups.get((variant, f"oracle-idm/{spec.rsplit('/', 1)[1]}", base_tag), {})

    with_bound = any(len(b) >= 2 and true_action_rung(*k) for k, b in groups.items())
    rows = []
    for (variant, spec, base_tag), by_seed in sorted(
        groups.items(), key=lambda kv: (kv[0][0], kv[0][1] or "", kv[0][2])
    ):
        if len(by_seed) < 2:
            continue
        seeds = sorted(by_seed)
        ref = groups.get((REFERENCE_POLICY, None, base_tag), {})

        def pooled(labels: dict[int, str], part: str) -> tuple[int, int]:
            counts = [stats[labels[s]].get(part, (0, 0)) for s in seeds]
            return sum(k for k, _ in counts), sum(n for _, n in counts)

        cells = []
        for part in parts:
            k, n = pooled(by_seed, part)
            lo, hi = wilson_interval(k, n)
            cells.append(f"{k}/{n} = {100 * k / n:.1f}% [{100 * lo:.0f}, {100 * hi:.0f}]" if n else "–")
        p_cell = "–"
        if variant != REFERENCE_POLICY:
            maps = {lab: outcome_maps.get((lab, parts[-1]), {}) for lab in (*by_seed.values(), *ref.values())}
            p_cell = paired_cell(pooled_over_seeds(by_seed, ref, maps))
        bound_cell = ""
        if with_bound:
            bound = true_action_rung(variant, spec, base_tag)
            maps = {lab: outcome_maps.get((lab, parts[-1]), {}) for lab in (*by_seed.values(), *bound.values())}
            bound_cell = f" {paired_cell(pooled_over_seeds(by_seed, bound, maps)) if bound else '–'} |"
        name = f"{variant}@{spec}" if spec else variant
        rows.append(f"| {name}" + (f"[{base_tag}]" if base_tag else "") + f" | {', '.join(map(str, seeds))} | "
                    + " | ".join(cells) + f" | {p_cell} |" + bound_cell)
    if not rows:
        return []
    head = table_head(("policy", "seeds"), "|---|---|", parts, "k/n [95% CI]", "")
    if with_bound:
        head = [head[0] + f" {parts[-1]} vs the same frames with true actions (oracle-idm), paired |", head[1] + "---|"]
    return [
        "",
        f"Pooled over training seeds, paired with Fast-WAM trained with the same text and seed on the same "
        f"{parts[-1]}-task episodes (task, init state, seed): Δ points (episodes only the policy / only Fast-WAM "
        "solved, of the matched ones), two-sided exact McNemar p"
        + ("; an IDM-labelled rung is also paired, the same way, with the rung of the same frames labelled with "
           "the expert's true actions (`oracle-idm`), its upper bound" if with_bound else "") + ":",
        "",
        *head,
        *rows,
    ]


def per_seed_table(stats: dict, parts: tuple, outcome_maps: dict, task_names: dict | None = None) -> list[str]:
    """One row per training seed of every run :func:`seed_table` pools: the parts' counts, the
    last part (withheld in the novel regime) per task, and that part paired episode by episode
    with Fast-WAM trained with the same text and seed (exact McNemar). What the pooled row is made of.
    ``task_names`` maps task keys to the names the header shows."""
    groups = seed_groups(stats)
    last = parts[-1]
    tasks = sorted({key[0] for (lab, part), m in outcome_maps.items() if part == last and lab in stats for key in m})

    def count(label: str, part: str, task: str | None = None) -> str:
        m = outcome_maps.get((label, part), {})
        oks = [ok for key, ok in m.items() if task is None or key[0] == task]
        return f"{sum(oks)}/{len(oks)}" if oks else "–"

    rows = []
    for (variant, spec, base_tag), by_seed in sorted(
        groups.items(), key=lambda kv: (kv[0][0] != REFERENCE_POLICY, kv[0][0], kv[0][1] or "", kv[0][2])
    ):
        if len(by_seed) < 2:
            continue
        ref = groups.get((REFERENCE_POLICY, None, base_tag), {})
        name = (f"{variant}@{spec}" if spec else variant) + (f"[{base_tag}]" if base_tag else "")
        for seed in sorted(by_seed):
            label = by_seed[seed]
            p_cell = "–"
            if variant != REFERENCE_POLICY and seed in ref:
                c = pair_outcomes(outcome_maps.get((label, last), {}), outcome_maps.get((ref[seed], last), {}))
                p_cell = f"{c.only_policy} / {c.only_reference} of {c.n}, p = {c.p_value:.4f}" if c.n else "–"
            rows.append(f"| {name} | {seed} | " + " | ".join(count(label, p) for p in parts) + " | "
                        + "".join(f"{count(label, last, t)} | " for t in tasks) + f"{p_cell} |")
    if not rows:
        return []
    return [
        "",
        f"Per training seed (the rows pooled above; {last} episodes also per task), paired with Fast-WAM of the "
        f"same text and seed on the same {last}-task episodes (only policy / only Fast-WAM of the matched ones, "
        "two-sided exact McNemar p):",
        "",
        "| " + " | ".join(("policy", "seed", *parts, *(f"{last} {(task_names or {}).get(t, t)}" for t in tasks),
                          f"{last} vs Fast-WAM (same seed), paired")) + " |",
        "|---|---:|" + "---:|" * (len(parts) + len(tasks)) + "---|",
        *rows,
    ]


def load_outcomes(con: sqlite3.Connection) -> dict:
    """``{(label, part): {episode key: success}}`` of the counted episodes, part in
    all/seen/withheld (a label evaluated twice keeps its latest episode per key)."""
    maps: dict = {}
    for label, task, trial, factor, variant, seed, novel, ok in con.execute(
            "SELECT policy, task_key, trial, factor, variant, seed, is_novel, success FROM episodes "
            "WHERE error_type IS NULL OR error_type IN ('policy', 'chunk') ORDER BY finished_at"):
        key = (task, trial, factor, variant, seed)
        for part in ("all", "withheld" if novel else "seen"):
            maps.setdefault((label, part), {})[key] = bool(ok)
    return maps


def call_command() -> str:
    """This call's command line, as the table's header quotes it."""
    import shlex

    return "python benchmarks/reproduce.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def sizes_line(cfg: dict) -> str:
    """The study's sizes, from its config: what a reader needs to weigh the counts."""
    overrides = ", ".join(cfg.get("student_overrides") or []) or "none"
    return (f"Sizes: {cfg['demos_per_task']} demos per seen task, {cfg['image_size']} px images; teacher "
            f"rollouts from {cfg['first_frame_trials']} init states per "
            + ("withheld task" if cfg.get("seen_first_frames") == "none" else "task")
            + f" (from {cfg.get('first_frame_trial_start', 0)}); `{cfg['model_config']}` models (student overrides: "
            f"{overrides}); {cfg['eval_trials']} evaluation trials per task.")


def fastwam_baselines(stats: dict, part: str, tags: set[str]) -> list[tuple[str, int, int]]:
    """``(legend name, successes, episodes)`` of the Fast-WAM runs a ladder figure's series are compared with:
    for each student tag among the series (``[text tokens,2000 steps]``, seed aside), Fast-WAM with that tag,
    its seeds pooled, so a 2000-step Vid2WAM is drawn against a 2000-step Fast-WAM, not the 300-step one."""
    out = []
    for tag in sorted(tags):
        labels = [lab for lab in stats if parse_label(lab)[0] == REFERENCE_POLICY and parse_label(lab)[1] is None
                  and split_seed(parse_label(lab)[2])[0] == tag and part in stats[lab]]
        if not labels:
            continue
        k, n = (sum(stats[lab][part][i] for lab in labels) for i in (0, 1))
        name = REFERENCE_POLICY + (f"[{tag}]" if tag else "") + (f", {len(labels)} seeds pooled" if len(labels) > 1
                                                                 else "")
        out.append((name, k, n))
    return out


def write_ladder(db: str, out: Path, cfg: dict, base: Path, seconds: float, command: str | None = None) -> None:
    """Table and figure of success against teacher quality (moving-pixel MSE of the
    teacher's rollouts against the expert's from the same initial states), into the board ``out``'s
    tables/ and figures/. ``command``: the call that wrote it, quoted in the header with the study's sizes,
    the machine's load and the date."""
    import matplotlib

    from leaderboards.build import board_layout, wilson_interval

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    con = sqlite3.connect(db)
    rows = con.execute("SELECT policy, is_novel, SUM(success), COUNT(*) FROM episodes "
                       "WHERE error_type IS NULL OR error_type IN ('policy', 'chunk') "
                       "GROUP BY policy, is_novel").fetchall()
    stats: dict[str, dict[str, tuple[int, int]]] = {}
    for label, novel, k, n in rows:
        stats.setdefault(label, {})["withheld" if novel else "seen"] = (int(k), int(n))
    outcome_maps = load_outcomes(con)
    task_names = dict(con.execute("SELECT DISTINCT task_key, task_name FROM episodes"))
    con.close()
    novel = cfg["regime"] == "novel"
    parts = ("seen", "withheld") if novel else ("seen",)
    name = "teacher_ladder" if cfg["name"] == "quickstart" else f"teacher_ladder-{cfg['name']}"
    where = (f"{cfg['benchmark']} {cfg['regime']} regime" + (f", {cfg['split']} split" if novel else ""))
    lines = [
        f"# Teacher ladder ({where}, tiny models, CPU)",
        "",
        f"Produced by `python benchmarks/reproduce.py --config {Path(cfg.get('_path', 'v2w_cli/quickstart.yaml'))}` "
        "runs (commands in leaderboards/REPRODUCTION.md); machine: 2-core x86_64 CPU, no GPU; "
        + (f"last study call {seconds / 60:.1f} min." if seconds == seconds else "table rebuilt from the database."),
        "",
        *([f"This table: `{command}`; load average {' / '.join(f'{x:.1f}' for x in os.getloadavg())} "
           f"(1 / 5 / 15 min) when it was written, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", ""]
          if command else []),
        sizes_line(cfg),
        "",
        f"Tasks: {', '.join(map(str, cfg['seen_tasks']))}"
        + (f"; withheld: {', '.join(map(str, cfg['withheld_tasks']))}" if novel else "")
        + f"; evaluation init states {cfg['eval_trial_start']}-{cfg['eval_trial_start'] + cfg['eval_trials'] - 1}. "
        "`oracle` is an upper bound (simulator frames, IDM labels), never a source of real trajectories for "
        "Fast-WAM; `oracle-idm` adds the expert's true actions (an upper bound on the IDM). Teacher MSE: "
        "moving-pixel MSE of the teacher's rollouts against the expert's from the same initial states "
        "(distill's quality gate); IDM L1: the IDM's action error on those frames (in brackets its ValAcc there: "
        "the share of steps with every action dimension within 0.05)"
        + ("; IDM L1 withheld: the same on the withheld tasks' rollouts only, beside (vs) the seen demos' per-step "
           "average action on those frames, a blind label" if novel else "")
        + ". `[...]` marks runs with student overrides.",
        "",
        *table_head(("policy", "teacher MSE", "IDM L1", *(("IDM L1 withheld",) if novel else ())),
                    "|---|---:|---:|" + ("---:|" if novel else ""), parts, "success [95% CI] (n)",
                    ": Δ pts (only policy/only Fast-WAM of matched), McNemar p"),
    ]
    references = [lab for lab in stats if parse_label(lab)[0] == REFERENCE_POLICY]
    # runs that differ only in the training seed are pooled into one point
    points: dict[tuple[str, str], dict[str, list]] = {}
    series_tags: dict[str, set[str]] = {}  # per part: the student overrides ([tag], seed aside) the points have
    for label in sorted(stats):
        variant, spec, tag = parse_label(label)
        q = teacher_quality(base, spec) if spec else None
        cells = []
        for part in parts:
            k, n = stats[label].get(part, (0, 0))
            lo, hi = wilson_interval(k, n)
            cells.append(f"{100 * k / n:.1f}% [{100 * lo:.0f}, {100 * hi:.0f}] ({n})" if n else "–")
            if q is not None and n:
                frames = spec.split("/")[1] if "/" in spec else ""
                base_tag, seed = split_seed(tag)
                series = (variant + (" + true actions" if spec.startswith("oracle-idm") else "")
                          + (f", {frames} rollouts" if frames else "")) + (f"[{base_tag}]" if base_tag else "")
                series_tags.setdefault(part, set()).add(base_tag)
                pt = points.setdefault((series, part), {}).setdefault(spec, [q["teacher_mse"], 0, 0, set()])
                pt[1] += k
                pt[2] += n
                pt[3].add(seed)
        qcells = [f"{q['teacher_mse']:.4f}" if q and q.get("teacher_mse") is not None else "–", idm_cell(q)]
        if novel:
            qcells.append(withheld_idm_cell(teacher_quality(base, spec, "withheld") if spec else None))
        ref = reference_label(label, references) if variant != REFERENCE_POLICY else None
        pcell = paired_cell(pair_outcomes(outcome_maps.get((label, parts[-1]), {}),
                                          outcome_maps.get((ref, parts[-1]), {}))) if ref else "–"
        lines.append(f"| {label} | {' | '.join(qcells)} | {' | '.join(cells)} | {pcell} |")
    lines += seed_table(stats, parts, outcome_maps)
    lines += per_seed_table(stats, parts, outcome_maps, task_names)
    any_q = baseline_quality(stats, base)
    if any_q:
        lines += ["", f"Video baselines from the same gates: copy-first-frame MSE {any_q['copy_first_mse']:.4f}, "
                      f"mean training future {any_q['mean_future_mse']:.4f}; task-and-step average action L1 "
                      f"{any_q['task_step_mean_l1']:.3f}"
                      + (f" (ValAcc {100 * any_q['task_step_mean_val_acc']:.1f}%)"
                         if any_q.get("task_step_mean_val_acc") is not None else "") + "."]
    out, figures = board_layout(out)
    out.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.md").write_text("\n".join(lines) + "\n")

    fig, axes = plt.subplots(1, len(parts), figsize=(5.2 * len(parts), 3.8), squeeze=False)
    for ax, part in zip(axes[0], parts):
        ax.set_prop_cycle(color=plt.cm.tab20.colors)  # more series than tab10 has colours
        if part in stats.get("expert", {}):
            k, n = stats["expert"][part]
            ax.axhline(k / n, ls="--", lw=1, color="g", label="expert (no teacher)")
        # Each series against Fast-WAM trained the same way: one baseline per student tag the points have
        for i, (ref_name, k, n) in enumerate(fastwam_baselines(stats, part, series_tags.get(part, set()))):
            lo, hi = wilson_interval(k, n)
            shade = ("k", "0.45", "0.65")[min(i, 2)]
            ax.axhline(k / n, ls=("--", ":", "-.")[i % 3], lw=1, color=shade, label=f"{ref_name} (no teacher)")
            ax.axhspan(lo, hi, color=shade, alpha=0.08)
        for (series, p), by_spec in sorted(points.items()):
            if p != part:
                continue
            pts = sorted((x, k / n, *wilson_interval(k, n)) for x, k, n, _ in by_spec.values())
            xs = [max(x, 1e-4) for x, *_ in pts]
            ys = [y for _, y, *_ in pts]
            err = [[y - lo for _, y, lo, _ in pts], [hi - y for _, y, _, hi in pts]]
            most = max(len(seeds) for *_, seeds in by_spec.values())
            ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, lw=1,
                        label=series + (f" (up to {most} seeds pooled)" if most > 1 else ""))
        if any_q:
            ax.axvline(any_q["copy_first_mse"], color="gray", lw=0.8, ls=":")
            ax.text(any_q["copy_first_mse"], 0.98, " copy first frame", fontsize=7, va="top", color="gray")
        ax.set_xscale("log")
        ax.set_xlabel("teacher moving-pixel MSE vs expert\n(log scale; oracle plotted at 1e-4)", fontsize=8)
        ax.set_ylabel(f"success, {part} tasks")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"{part} (95% Wilson)", fontsize=9)
    axes[0][-1].legend(fontsize=6, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.suptitle(f"Student success vs teacher quality: {where}", fontsize=10)
    fig.tight_layout()
    fig.savefig(figures / f"{name}.png", dpi=120)
    print((out / f"{name}.md").read_text())


if __name__ == "__main__":
    sys.exit(main())
