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
Wilson intervals. The table (:mod:`leaderboards.ladder`) keeps a ``.meta.json`` sidecar (the config values it
quotes, the rungs' quality gates, the call's stamp): with a copy of the study's ``results.db`` in
``leaderboards/databases/studies/``, ``v2w leaderboard --rebuild-studies`` rebuilds it.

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
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from leaderboards.ladder import baseline_quality, teacher_slug  # noqa: E402
from leaderboards.paired import REFERENCE_POLICY, parse_label, split_seed  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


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


def call_command() -> str:
    """This call's command line, as the table's header quotes it."""
    import shlex

    return "python benchmarks/reproduce.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])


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
    the machine's load and the date. The table (:mod:`leaderboards.ladder`) keeps a sidecar
    ``<name>.meta.json`` (config values, quality gates, stamp) from which ``python -m leaderboards.rebuild``
    rebuilds it with a copy of ``db``."""
    import matplotlib

    from leaderboards.build import board_layout, wilson_interval
    from leaderboards.ladder import ladder_meta, load_runs, read_gates, table_name, write_ladder_table

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = load_runs(db).stats
    gates = read_gates(base, dict.fromkeys(spec for lab in stats if (spec := parse_label(lab)[1])))
    tables, figures = board_layout(out)
    figures.mkdir(parents=True, exist_ok=True)
    table, points = write_ladder_table(db, ladder_meta(cfg, gates, seconds, command), tables)
    name = table_name(cfg)
    parts = ("seen", "withheld") if cfg["regime"] == "novel" else ("seen",)
    where = (f"{cfg['benchmark']} {cfg['regime']} regime" + (f", {cfg['split']} split" if len(parts) == 2 else ""))
    any_q = baseline_quality(stats, gates)
    series_tags: dict[str, set[str]] = {}  # per part: the student tags ([...], seed aside) of the plotted series
    for series, part in points:
        series_tags.setdefault(part, set()).add(series[series.rindex("[") + 1:-1] if series.endswith("]") else "")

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
    print(table.read_text())


if __name__ == "__main__":
    sys.exit(main())
