"""The teacher ladder's table: student success against teacher quality, from a study's results database.

``benchmarks/reproduce.py`` runs the ladder and calls :func:`write_ladder_table`; ``python -m
leaderboards.rebuild`` calls it again on the committed copy of the study's database
(``leaderboards/databases/``) and the table's sidecar ``<table>.meta.json``, which keeps what the
database does not hold: the study's config (the values the header quotes), each rung's distill quality gate
(``buffer-*/quality.json`` summaries, by teacher spec) and the call's stamp (command, load average, date).
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from dataclasses import dataclass, field
from pathlib import Path

from leaderboards.build import wilson_interval
from leaderboards.paired import (REFERENCE_POLICY, PairedCounts, pair_outcomes, parse_label, pooled_over_seeds,
                                 reference_label, split_seed)
from leaderboards.tables_api import Report, Table, write_json, write_markdown

# The config values the table quotes: kept in the sidecar so a later edit of the YAML cannot change a table
# that was made with the old values.
CONFIG_KEYS = ("name", "benchmark", "regime", "split", "_path", "demos_per_task", "image_size", "first_frame_trials",
               "seen_first_frames", "first_frame_trial_start", "model_config", "student_overrides", "eval_trials",
               "seen_tasks", "withheld_tasks", "eval_trial_start")
PARTS_OF_A_GATE = ("all", "seen", "withheld")


@dataclass
class LadderRuns:
    """What the table counts, read from the results database."""

    stats: dict  # {label: {part: (successes, episodes)}}
    outcome_maps: dict  # {(label, part): {episode key: success}}
    task_names: dict = field(default_factory=dict)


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


def load_runs(db: str | os.PathLike) -> LadderRuns:
    from suites.db import open_readonly

    con = open_readonly(db)  # leaves no -wal/-shm beside a committed copy
    try:
        rows = con.execute("SELECT policy, is_novel, SUM(success), COUNT(*) FROM episodes "
                           "WHERE error_type IS NULL OR error_type IN ('policy', 'chunk') "
                           "GROUP BY policy, is_novel").fetchall()
        stats: dict[str, dict[str, tuple[int, int]]] = {}
        for label, novel, k, n in rows:
            stats.setdefault(label, {})["withheld" if novel else "seen"] = (int(k), int(n))
        names = dict(con.execute("SELECT DISTINCT task_key, task_name FROM episodes"))
        return LadderRuns(stats, load_outcomes(con), names)
    finally:
        con.close()


def teacher_slug(spec: str) -> str:
    """A teacher spec as the study's folder names spell it (``buffer-<slug>``)."""
    return (
        spec.replace(":", "-").replace("=", "").replace(",", "+").replace(".", "").replace("/", "-").replace(" ", "-")
    )


def read_gates(base: Path, specs) -> dict:
    """``{spec: {part: summary}}`` of the distill quality gates under ``base/study/buffer-<slug>/quality.json``
    (specs without one are left out: a relabelled buffer has none of its own)."""
    out = {}
    for spec in specs:
        q = base / "study" / f"buffer-{teacher_slug(spec)}" / "quality.json"
        if q.exists():
            summary = json.loads(q.read_text())["summary"]
            out[spec] = {p: summary[p] for p in PARTS_OF_A_GATE if summary.get(p)}
    return out


def gate(gates: dict, spec: str | None, part: str = "all") -> dict | None:
    """The quality gate of a teacher's buffer (``part``: all, seen or withheld rollouts), or None."""
    s = gates.get(spec, {}).get(part) if spec else None
    return s if s and s.get("n") else None


def baseline_quality(labels, gates: dict) -> dict | None:
    """The quality gate the ladder takes its video baselines from: the first rung (in ``labels``' order) whose
    buffer has one; a buffer relabelled by another IDM (``v2w distill --relabel-from``) has none of its own."""
    for label in labels:
        q = gate(gates, parse_label(label)[1])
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


def part_headers(lead: tuple[str, ...], parts: tuple, part_header: str, paired_header: str) -> list[str]:
    """The ``lead`` columns, one column a part, and the last part's paired comparison with Fast-WAM."""
    return [*lead, *(f"{p}: {part_header}" for p in parts), f"{parts[-1]} vs Fast-WAM, paired{paired_header}"]


def seed_groups(stats: dict) -> dict[tuple, dict[int, str]]:
    """``{(variant, teacher, tag without the seed): {seed: label}}``: the runs that differ only in the seed."""
    groups: dict[tuple, dict[int, str]] = {}
    for label in stats:
        variant, spec, tag = parse_label(label)
        base_tag, seed = split_seed(tag)
        groups.setdefault((variant, spec, base_tag), {})[seed] = label
    return groups


def seed_table(stats: dict, parts: tuple, outcome_maps: dict) -> list:
    """Runs that differ only in the training seed, pooled, each paired episode by episode
    with Fast-WAM trained with the same seed and text (exact McNemar test on the pooled
    matched table; the last part: withheld in the novel regime). ``outcome_maps`` is
    ``{(label, part): {episode key: success}}``."""
    groups = seed_groups(stats)

    def true_action_rung(variant: str, spec: str | None, base_tag: str) -> dict[int, str]:
        """The same frames with the expert's true actions: an IDM-labelled rung's upper bound."""
        if variant == REFERENCE_POLICY or not spec or spec.startswith("oracle-idm") or "/" not in spec:
            return {}
        return groups.get((variant, f"oracle-idm/{spec.rsplit('/', 1)[1]}", base_tag), {})

    with_bound = any(len(b) >= 2 and true_action_rung(*k) for k, b in groups.items())
    headers = part_headers(("policy", "seeds"), parts, "k/n [95% CI]", "")
    if with_bound:
        headers.append(f"{parts[-1]} vs the same frames with true actions (oracle-idm), paired")
    table = Table(headers, align="l" * len(headers))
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
        bound_cells = []
        if with_bound:
            bound = true_action_rung(variant, spec, base_tag)
            maps = {lab: outcome_maps.get((lab, parts[-1]), {}) for lab in (*by_seed.values(), *bound.values())}
            bound_cells = [paired_cell(pooled_over_seeds(by_seed, bound, maps)) if bound else "–"]
        name = (f"{variant}@{spec}" if spec else variant) + (f"[{base_tag}]" if base_tag else "")
        table.add(name, ", ".join(map(str, seeds)), *cells, p_cell, *bound_cells)
    if not table.rows:
        return []
    return [
        "",
        f"Pooled over training seeds, paired with Fast-WAM trained with the same text and seed on the same "
        f"{parts[-1]}-task episodes (task, init state, seed): Δ points (episodes only the policy / only Fast-WAM "
        "solved, of the matched ones), two-sided exact McNemar p"
        + ("; an IDM-labelled rung is also paired, the same way, with the rung of the same frames labelled with "
           "the expert's true actions (`oracle-idm`), its upper bound" if with_bound else "") + ":",
        "",
        table,
    ]


def per_seed_table(stats: dict, parts: tuple, outcome_maps: dict, task_names: dict | None = None) -> list:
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

    table = Table(["policy", "seed", *parts, *(f"{last} {(task_names or {}).get(t, t)}" for t in tasks),
                   f"{last} vs Fast-WAM (same seed), paired"], align="lr" + "r" * (len(parts) + len(tasks)) + "l")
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
            table.add(name, seed, *(count(label, p) for p in parts), *(count(label, last, t) for t in tasks), p_cell)
    if not table.rows:
        return []
    return [
        "",
        f"Per training seed (the rows pooled above; {last} episodes also per task), paired with Fast-WAM of the "
        f"same text and seed on the same {last}-task episodes (only policy / only Fast-WAM of the matched ones, "
        "two-sided exact McNemar p):",
        "",
        table,
    ]


def sizes_line(cfg: dict) -> str:
    """The study's sizes, from its config: what a reader needs to weigh the counts."""
    overrides = ", ".join(cfg.get("student_overrides") or []) or "none"
    return (f"Sizes: {cfg['demos_per_task']} demos per seen task, {cfg['image_size']} px images; teacher "
            f"rollouts from {cfg['first_frame_trials']} init states per "
            + ("withheld task" if cfg.get("seen_first_frames") == "none" else "task")
            + f" (from {cfg.get('first_frame_trial_start', 0)}); `{cfg['model_config']}` models (student overrides: "
            f"{overrides}); {cfg['eval_trials']} evaluation trials per task.")


def table_name(cfg: dict) -> str:
    """``teacher_ladder`` for the quickstart's study, ``teacher_ladder-<config name>`` otherwise."""
    return "teacher_ladder" if cfg["name"] == "quickstart" else f"teacher_ladder-{cfg['name']}"


def ladder_meta(cfg: dict, gates: dict, seconds: float | None, command: str | None) -> dict:
    """The sidecar of a ladder table: the config values it quotes, the rungs' quality gates and the stamp of
    this call (its command, the machine's load average and the date; ``seconds``: the study call's time,
    None for a table rebuilt from the database)."""
    return {"config": {k: cfg[k] for k in CONFIG_KEYS if k in cfg}, "gates": gates,
            "seconds": seconds if seconds == seconds else None, "command": command,
            "load_average": list(os.getloadavg()), "written": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def ladder_report(runs: LadderRuns, meta: dict) -> tuple[Report, dict]:
    """The table (a :class:`Report`) and the figure's points ``{(series, part): {spec: [mse, k, n, seeds]}}``."""
    cfg, gates, seconds, command = meta["config"], meta["gates"], meta["seconds"], meta["command"]
    stats, outcome_maps = runs.stats, runs.outcome_maps
    novel = cfg["regime"] == "novel"
    parts = ("seen", "withheld") if novel else ("seen",)
    where = (f"{cfg['benchmark']} {cfg['regime']} regime" + (f", {cfg['split']} split" if novel else ""))
    lines: list = [
        f"# Teacher ladder ({where}, tiny models, CPU)",
        "",
        f"Produced by `python benchmarks/reproduce.py --config {Path(cfg.get('_path', 'v2w_cli/quickstart.yaml'))}` "
        "runs (commands in leaderboards/REPRODUCTION.md); machine: 2-core x86_64 CPU, no GPU; "
        + (f"last study call {seconds / 60:.1f} min." if seconds is not None else "table rebuilt from the database."),
        "",
        *([f"This table: `{command}`; load average {' / '.join(f'{x:.1f}' for x in meta['load_average'])} "
           f"(1 / 5 / 15 min) when it was written, {meta['written']}.", ""] if command else []),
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
    ]
    lead = ("policy", "teacher MSE", "IDM L1", *(("IDM L1 withheld",) if novel else ()))
    main = Table(part_headers(lead, parts, "success [95% CI] (n)",
                              ": Δ pts (only policy/only Fast-WAM of matched), McNemar p"),
                 align="l" + "r" * (len(lead) - 1) + "l" * (len(parts) + 1))
    references = [lab for lab in stats if parse_label(lab)[0] == REFERENCE_POLICY]
    # runs that differ only in the training seed are pooled into one point
    points: dict[tuple[str, str], dict[str, list]] = {}
    for label in sorted(stats):
        variant, spec, tag = parse_label(label)
        q = gate(gates, spec)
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
                pt = points.setdefault((series, part), {}).setdefault(spec, [q["teacher_mse"], 0, 0, set()])
                pt[1] += k
                pt[2] += n
                pt[3].add(seed)
        qcells = [f"{q['teacher_mse']:.4f}" if q and q.get("teacher_mse") is not None else "–", idm_cell(q)]
        if novel:
            qcells.append(withheld_idm_cell(gate(gates, spec, "withheld")))
        ref = reference_label(label, references) if variant != REFERENCE_POLICY else None
        pcell = paired_cell(pair_outcomes(outcome_maps.get((label, parts[-1]), {}),
                                          outcome_maps.get((ref, parts[-1]), {}))) if ref else "–"
        main.add(label, *qcells, *cells, pcell)
    lines.append(main)
    lines += seed_table(stats, parts, outcome_maps)
    lines += per_seed_table(stats, parts, outcome_maps, runs.task_names)
    any_q = baseline_quality(stats, gates)
    if any_q:
        lines += ["", f"Video baselines from the same gates: copy-first-frame MSE {any_q['copy_first_mse']:.4f}, "
                      f"mean training future {any_q['mean_future_mse']:.4f}; task-and-step average action L1 "
                      f"{any_q['task_step_mean_l1']:.3f}"
                      + (f" (ValAcc {100 * any_q['task_step_mean_val_acc']:.1f}%)"
                         if any_q.get("task_step_mean_val_acc") is not None else "") + "."]
    lines.append("")
    return Report(lines), points


def write_ladder_table(db: str | os.PathLike, meta: dict, tables: Path) -> tuple[Path, dict]:
    """``tables/<name>.md`` and its sidecar ``<name>.meta.json``; returns the table's path and the points."""
    report, points = ladder_report(load_runs(db), meta)
    name = table_name(meta["config"])
    write_json(meta, tables / f"{name}.meta.json", indent=2)
    return write_markdown(report, tables / f"{name}.md"), points
