"""Rebuild the paper's tables and figures from the results database.

Every number in a generated table is counted from recorded episodes: a cell is
``successes / episodes`` with a 95% Wilson score interval; a cell with fewer
than ``min_episodes`` episodes is marked with a dagger, never hidden. The
paper's own numbers (``reference.yaml``) are added as rows marked "(paper)".

A table row is one ``(suite, policy label, checkpoint)``: results of different
protocols (a 40-step smoke suite vs the full one) are never pooled. Averages
("Avg." / "Overall") pool all episodes of the row, which equals the mean of the
suite columns when, as in the paper, every suite has the same episode count.

Infrastructure errors (the simulator or a worker crashed) are left out of the
counts and reported in the summary table; a policy that raised or returned a
malformed chunk failed its episode and counts as a failure.

Outputs under ``out`` (:func:`board_layout`): ``tables/<table>.md``, ``.tex``,
``.csv`` (long format: one line per cell), ``tables/tasks.csv``,
``tables/LEADERBOARD.md`` (every table), ``tables/index.html`` (every table and
figure) and ``tables/runs.html``; ``figures/<table>.png``.
"""

from __future__ import annotations

import csv
import functools
import html
import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import yaml

from leaderboards import paired
from leaderboards.tables_api import Table as PipeTable
from suites import db as results_db
from v2w_envs.benchmark import Benchmark, LeaderboardTable, benchmark_names, get_benchmark

Z95 = 1.959963984540054  # two-sided 95% normal quantile
REFERENCE_PATH = Path(__file__).resolve().parent / "reference.yaml"
DEFAULT_LATENCY_JSON = Path("benchmarks") / "latency.json"
# A board folder keeps what is generated apart from anything else in it (the committed board's code):
# tables and pages in tables/, images in figures/. The pages link to the figures as ../figures/.
TABLES_DIR = "tables"
FIGURES_DIR = "figures"
# The committed databases (inputs of --with-shipped, never written by a build) beside the code.
DATABASES_DIR = Path(__file__).resolve().parent / "databases"


def board_layout(board: str | os.PathLike) -> tuple[Path, Path]:
    """``(tables folder, figures folder)`` of the board at ``board``."""
    return Path(board) / TABLES_DIR, Path(board) / FIGURES_DIR


def figure_link(name: str) -> str:
    """A figure's link as written in the pages (which live in ``tables/``)."""
    return f"../{FIGURES_DIR}/{name}"
DEFAULT_MIN_EPISODES = 50
FEW_MARK = "†"


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95% Wilson score interval for a binomial proportion (as fractions)."""
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes}/{n}")
    p = successes / n
    z2 = z * z
    denom = 1 + z2 / n
    center = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # Exact ends at 0/n and n/n (the formula gives them up to float round-off).
    lo = 0.0 if successes == 0 else max(0.0, center - half)
    hi = 1.0 if successes == n else min(1.0, center + half)
    return (lo, hi)


def fisher_exact(k1: int, n1: int, k2: int, n2: int) -> float:
    """Two-sided Fisher exact test p-value for k1/n1 vs k2/n2 successes (sum of the tables
    with the same margins that are no more likely than the observed one)."""
    if not (0 <= k1 <= n1 and 0 <= k2 <= n2):
        raise ValueError(f"need 0 <= k <= n, got {k1}/{n1} and {k2}/{n2}")
    total = k1 + k2
    denom = math.comb(n1 + n2, total)

    def prob(a):
        return math.comb(n1, a) * math.comb(n2, total - a) / denom

    observed = prob(k1)
    lo, hi = max(0, total - n2), min(n1, total)
    return min(1.0, sum(p for a in range(lo, hi + 1) if (p := prob(a)) <= observed * (1 + 1e-9)))


@dataclass
class Rate:
    """A measured success-rate cell."""

    successes: int
    n: int
    min_episodes: int = DEFAULT_MIN_EPISODES

    @property
    def rate(self) -> float:
        return self.successes / self.n if self.n else float("nan")

    @property
    def ci(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.n)

    @property
    def few(self) -> bool:
        return self.n < self.min_episodes


@dataclass
class Ref:
    """A number copied from the paper."""

    value: float | str


Cell = Rate | Ref | str | None


@dataclass
class Row:
    labels: list[str]
    cells: dict[str, Cell]
    reference: bool = False


@dataclass
class Table:
    id: str
    title: str
    caption: str
    label_headers: list[str]
    columns: list[tuple[str, str]]  # (key, header)
    rows: list[Row] = field(default_factory=list)
    source: str = ""  # paper label the reference rows come from
    figure_sections: int = 0  # label column that splits the figure into panels (0: first)
    success_table: bool = True
    legend: str = ""  # replaces the default legend line when set

    def headers(self) -> list[str]:
        return self.label_headers + [h for _, h in self.columns]


# --------------------------------------------------------------------------- data
def load_reference(path: str | os.PathLike = REFERENCE_PATH) -> dict:
    return yaml.safe_load(Path(path).read_text())


def load_episodes(db_path: str | os.PathLike) -> list[dict]:
    conn = results_db.connect(db_path, create=False)
    try:
        return results_db.rows(conn)
    finally:
        conn.close()


# The databases committed in databases/ beside this module (the shipped board's measured rows that are not study runs).
SHIPPED_MARK = " (shipped)"


def shipped_databases() -> list[Path]:
    return sorted(DATABASES_DIR.glob("*.db"))


def load_shipped(exclude: str | os.PathLike | None = None) -> list[dict]:
    """The committed databases' episodes, each policy label marked ``(shipped)`` so they never merge
    with (or resume into) the user's rows of the same name."""
    skip = Path(exclude).resolve() if exclude else None
    out, seen = [], set()
    for db in shipped_databases():
        if db == skip:
            continue
        for ep in load_episodes(db):
            key = results_db.episode_key(ep)
            if key in seen:  # an episode recorded in two of the shipped databases counts once
                continue
            seen.add(key)
            ep["policy"] += SHIPPED_MARK
            out.append(ep)
    return out


def _counted(ep: dict) -> bool:
    return ep["error_type"] not in results_db.INFRA_ERROR_TYPES


def _row_key(ep: dict) -> tuple:
    return (ep["suite"], ep["policy"], ep["checkpoint_hash"])


def _model_label(policy: str, ckpt: str) -> str:
    # src-<hash>: a checkpoint-less policy's code; v<version>: a built-in's (suites.plugins.policy_identity)
    if ckpt in ("", "none"):
        return policy
    if ckpt.startswith("src-"):
        return f"{policy} @src:{ckpt[4:10]}"
    if ckpt.startswith("v") and not ckpt[1:2].isalpha():
        return f"{policy} {ckpt}"
    return f"{policy} @{ckpt[:8]}"


def _group(episodes: Iterable[dict], key) -> dict:
    out: dict = {}
    for ep in episodes:
        out.setdefault(key(ep), []).append(ep)
    return out


def _rate(eps: list[dict], min_episodes: int) -> Rate | None:
    eps = [e for e in eps if _counted(e)]
    if not eps:
        return None
    return Rate(sum(int(e["success"]) for e in eps), len(eps), min_episodes)


def _withheld_only(eps: list[dict]) -> bool:
    """A novel-regime row whose episodes are all on withheld tasks (a ``tasks: novel`` suite)."""
    return bool(eps) and eps[0]["regime"] == "novel" and all(e["is_novel"] for e in eps)


def _cells(eps: list[dict], columns: list[tuple[str, str]], dims: dict, total_key: str | None, m: int) -> dict:
    cells: dict[str, Cell] = {}
    for key, _ in columns:
        if key == total_key:
            cells[key] = _rate(eps, m)
        elif key in dims:
            cells[key] = _rate([e for e in eps if dims[key](e)], m)
    return cells


def _ref_row(labels: list[str], rec: dict, columns) -> Row:
    return Row(labels, {k: Ref(rec[k]) if k in rec else None for k, _ in columns}, reference=True)


def catalog_of(ep: dict, bm: Benchmark) -> str:
    """The catalog label a results row recorded; rows of databases written before the ``catalog`` column
    existed are labelled from their suite file (``unknown`` when it is not there to say)."""
    if ep.get("catalog"):
        return ep["catalog"]
    return _legacy_catalog(ep["suite"], bm.name)


@functools.lru_cache(maxsize=256)
def _legacy_catalog(suite: str, benchmark: str) -> str:
    from suites.loader import load_suite

    try:
        variants = load_suite(suite).variants
    except (ValueError, OSError):
        return "unknown"
    return get_benchmark(benchmark).catalog_label(variants) or "unknown"


# --------------------------------------------------------------------------- tables
def _section(spec: LeaderboardTable, regime: str, split: str) -> str:
    if not spec.sections:
        return ""
    if spec.sections == "split":
        return split
    return regime if regime == "low-data" or not split else f"{regime} {split}"


def benchmark_table(bm: Benchmark, spec: LeaderboardTable, reference: dict, episodes: list[dict],
                    m: int) -> Table:
    """One table a benchmark declares (:class:`~v2w_envs.benchmark.LeaderboardTable`), filled from the
    results rows of that benchmark, with the paper rows of ``reference[spec.reference]`` beside them."""
    ref = reference.get(spec.reference, {}) if spec.reference else {}
    columns = [(c.key, c.header) for c in spec.columns]
    total = next((c.key for c in spec.columns if c.total), None)
    dims = {c.key: c.select for c in spec.columns if not c.total}
    first = {"regime": ["Regime"], "split": ["Novel IDs"]}.get(spec.sections, [])
    t = Table(spec.id, spec.title, ref.get("caption", "") or spec.caption,
              first + ["Model", "Protocol"] + (["Catalog"] if spec.catalog else []), columns,
              source=ref.get("source", ""))
    paper_catalog = [spec.reference_catalog] if spec.catalog else []
    eps = [e for e in episodes if e["benchmark"] == bm.name]
    if spec.regimes:
        eps = [e for e in eps if e["regime"] in spec.regimes]
    if spec.policies:
        eps = [e for e in eps if e.get("policy_name") in spec.policies]
    if spec.sections == "split":
        eps = [e for e in eps if e["regime"] == "novel"]
    sections: dict[str, list[Row]] = {}
    for rec in ref.get("rows", []):
        if spec.sections == "regime":
            sec = rec["regime"] if rec["regime"] == "low-data" else f"novel {rec.get('split', spec.main_split)}"
        else:
            sec = rec["split"] if first else ""
        labels = [f"{rec['method']} (paper)", "paper"] + paper_catalog
        sections.setdefault(sec, []).append(_ref_row(([sec] if first else []) + labels, rec, columns))
    for (suite, policy, ckpt), g in sorted(_group(eps, _row_key).items()):
        if spec.episodes == "withheld":
            g = [e for e in g if e["is_novel"]]
            if not g:
                continue
        elif spec.episodes == "not-withheld-only" and _withheld_only(g):
            continue  # reported in the withheld-only tables
        regime, split = g[0]["regime"], g[0]["split"]
        if spec.sections == "regime" and spec.main_split and regime == "novel" and split != spec.main_split:
            continue  # other splits: the split-sensitivity tables
        sec = _section(spec, regime, split)
        labels = [_model_label(policy, ckpt), suite] + ([catalog_of(g[0], bm)] if spec.catalog else [])
        sections.setdefault(sec, []).append(Row(([sec] if first else []) + labels, _cells(g, columns, dims, total, m)))
    for sec in sorted(sections, key=lambda s: (s != "low-data", s)):
        t.rows.extend(sections[sec])
    return t


def _summary(episodes: list[dict], m: int) -> Table:
    columns = [("success", "Success"), ("episodes", "Episodes"), ("errors", "Errors"), ("steps", "Mean steps")]
    t = Table("summary", "All recorded runs",
              "Every (suite, policy, checkpoint) in the database. Errors: episodes the policy raised in or "
              "returned a malformed chunk (counted as failures) / simulator or worker crashes (not counted).",
              ["Suite", "Model", "Benchmark"], columns, figure_sections=-1)
    for (suite, policy, ckpt), g in sorted(_group(episodes, _row_key).items()):
        counted = [e for e in g if _counted(e)]
        pol_err = sum(1 for e in g if e["error_type"] in results_db.POLICY_ERROR_TYPES)
        infra = len(g) - len(counted)
        steps = sum(e["steps"] for e in counted) / len(counted) if counted else float("nan")
        t.rows.append(Row([suite, _model_label(policy, ckpt), g[0]["benchmark"]], {
            "success": _rate(counted, m), "episodes": str(len(g)), "errors": f"{pol_err} / {infra}",
            "steps": f"{steps:.1f}"}))
    return t


PAIRED_LEGEND = ("Paired against Fast-WAM on the same episodes (task, trial, perturbation variant, seed): "
                 "Δ = paired success difference in points; discordant = episodes only the policy solved / only "
                 "Fast-WAM solved; p = two-sided exact McNemar test. Seed-pooled rows add the matched tables of "
                 "each training seed against Fast-WAM trained with the same seed.")


def _paired_cells(c: paired.PairedCounts) -> dict:
    if not c.n:
        return {"n": "0", "policy": "–", "reference": "–", "discordant": "–", "diff": "–", "p": "–"}
    return {"n": str(c.n), "policy": f"{c.policy_successes}/{c.n}", "reference": f"{c.reference_successes}/{c.n}",
            "discordant": f"{c.only_policy} / {c.only_reference}", "diff": f"{100 * c.difference:+.1f}",
            "p": f"{c.p_value:.4f}" if c.p_value >= 1e-4 else f"{c.p_value:.1e}"}  # 16 vs 0 is 3.1e-05, not 0


def _paired(episodes: list[dict]) -> Table:
    """Every policy of a suite against Fast-WAM on the matched episodes of that suite."""
    columns = [("n", "Matched"), ("policy", "Policy k/n"), ("reference", "Fast-WAM k/n"),
               ("discordant", "Discordant"), ("diff", "Δ pts"), ("p", "McNemar p")]
    t = Table("paired", "Paired comparisons against Fast-WAM",
              "Each policy against Fast-WAM evaluated on the same suite, matched episode by episode.",
              ["Suite", "Model", "Fast-WAM", "Tasks"], columns, success_table=False, legend=PAIRED_LEGEND)
    counted = [e for e in episodes if _counted(e)]
    for suite, eps in sorted(_group(counted, lambda e: e["suite"]).items()):
        by_label = _group(eps, lambda e: e["policy"])
        refs = sorted(label for label, g in by_label.items() if g[0]["policy_name"] == paired.REFERENCE_POLICY)
        parts = [("all", lambda e: True)]
        if any(e["is_novel"] for e in eps) and not all(e["is_novel"] for e in eps):
            parts += [("seen", lambda e: not e["is_novel"]), ("withheld", lambda e: bool(e["is_novel"]))]
        maps: dict[tuple[str, str], dict] = {}

        def outcome_map(label: str, part: str) -> dict:
            if (label, part) not in maps:
                keep = dict(parts)[part]
                # one checkpoint per label: the latest one if a label was evaluated twice
                g = by_label[label]
                latest = max(g, key=lambda e: e["finished_at"])["checkpoint_hash"]
                maps[label, part] = paired.outcomes(e for e in g if keep(e) and e["checkpoint_hash"] == latest)
            return maps[label, part]

        seeds: dict[tuple, dict[int, str]] = {}
        for label in sorted(by_label):
            if label in refs:
                continue
            ref = paired.reference_label(label, refs)
            if ref is None:
                continue
            variant, teacher, tag = paired.parse_label(label)
            base_tag, seed = paired.split_seed(tag)
            seeds.setdefault((variant, teacher, base_tag), {})[seed] = label
            for part, _ in parts:
                c = paired.pair_outcomes(outcome_map(label, part), outcome_map(ref, part))
                t.rows.append(Row([suite, label, ref, part], _paired_cells(c)))
        ref_by_seed: dict[str, dict[int, str]] = {}
        for r in refs:
            base_tag, seed = paired.split_seed(paired.parse_label(r)[2])
            ref_by_seed.setdefault(base_tag, {})[seed] = r
        for (variant, teacher, base_tag), labels in sorted(seeds.items(), key=lambda kv: repr(kv[0])):
            if len(labels) < 2:
                continue
            name = (f"{variant}@{teacher}" if teacher else variant) + (f"[{base_tag}]" if base_tag else "")
            for part, _ in parts:
                maps_part = {
                    label: outcome_map(label, part)
                    for label in (*labels.values(), *ref_by_seed.get(base_tag, {}).values())
                }
                c = paired.pooled_over_seeds(labels, ref_by_seed.get(base_tag, {}), maps_part)
                if c is None:
                    continue
                t.rows.append(Row([suite, f"{name} (seeds {', '.join(map(str, sorted(labels)))} pooled)",
                                   "fastwam, same seeds", part], _paired_cells(c)))
    return t


def load_latency(path: str | os.PathLike | None) -> dict | None:
    """Read ``benchmarks/latency.py``'s JSON (see :data:`LATENCY_FORMAT`); None if absent."""
    if path is None or not Path(path).is_file():
        return None
    data = json.loads(Path(path).read_text())
    results = data.get("results") if isinstance(data, dict) else None
    if not isinstance(results, list):
        raise ValueError(f"{path}: expected {{'results': [...]}} as described in leaderboards.build.LATENCY_FORMAT")
    for i, r in enumerate(results):
        missing = {"method", "mean_ms"} - set(r)
        if missing:
            raise ValueError(f"{path}: results[{i}] lacks {sorted(missing)}")
    return data


LATENCY_FORMAT = """\
{"schema": "vid2wam-latency/1",
 "device": "NVIDIA H100 80GB HBM3",          # default device for every result
 "results": [
   {"method": "vid2wam",                      # required: row label
    "mean_ms": 212.5,                          # required: mean wall time of one policy call (act -> chunk)
    "std_ms": 11.7, "min_ms": 199.0, "max_ms": 227.8,
    "n": 50,                                   # timed calls (after warm-up)
    "params": 5000000000,                      # parameter count (int) or a string like "5B"
    "checkpoint": "ckpt/vid2wam", "config": "tiny", "device": "...", "image_size": 224, "chunk_size": 16}
 ]}"""


def _fmt_params(p) -> str:
    if p in (None, ""):
        return ""
    if isinstance(p, str):
        return p
    for div, suffix in ((1e9, "B"), (1e6, "M"), (1e3, "K")):
        if p >= div:
            return f"{p / div:.1f}{suffix}"
    return str(p)


def _fmt_ms(v) -> str:
    return "" if v in (None, "") else f"{float(v):.1f}"


def _latency(ref: dict, latency: dict | None, episodes: list[dict]) -> Table:
    columns = [("params", "Params"), ("mean", "Mean"), ("std", "Std."), ("min", "Min"), ("max", "Max"),
               ("p50", "P50"), ("p95", "P95"), ("n", "Calls"), ("device", "Device")]
    # The paper's rows ran on its GPU; measured rows ran where their command did (the Device column).
    t = Table("latency", "Inference latency (ms per policy call)",
              f"Paper rows: {ref.get('caption', '').rstrip('.')} ({ref.get('device', 'the paper')}). Measured rows "
              "ran on the machine in their Device column: benchmarks/latency.py rows on the device it names; eval "
              "rows are the time spent in policy.act during recorded episodes on the eval workers' hosts "
              "(min/max/std over per-episode means, under whatever load those runs shared; P50/P95: medians "
              "over episodes of each episode's per-call percentiles). A remote policy adds two rows: the network "
              "round trip and the server's own compute.",
              ["Model", "Source"], columns, source=ref.get("source", ""), success_table=False)
    for rec in ref.get("rows", []):
        t.rows.append(Row([f"{rec['method']} (paper)", "paper"], {
            "params": Ref(rec.get("params", "")), "mean": Ref(rec["mean_ms"]), "std": Ref(rec["std_ms"]),
            "min": Ref(rec["min_ms"]), "max": Ref(rec["max_ms"]), "n": None, "device": Ref(ref.get("device", ""))},
            reference=True))
    if latency:
        for r in latency["results"]:
            t.rows.append(Row([r["method"] + (f" @{Path(str(r['checkpoint'])).name}" if r.get("checkpoint") else ""),
                               "benchmarks/latency.py"], {
                "params": _fmt_params(r.get("params")), "mean": _fmt_ms(r["mean_ms"]), "std": _fmt_ms(r.get("std_ms")),
                "min": _fmt_ms(r.get("min_ms")), "max": _fmt_ms(r.get("max_ms")), "n": str(r.get("n", "")),
                "device": str(r.get("device", latency.get("device", "")))}))
    by_policy = _group([e for e in episodes if e["act_calls"]], lambda e: (e["policy"], e["checkpoint_hash"]))
    for (policy, ckpt), g in sorted(by_policy.items()):
        calls = sum(e["act_calls"] for e in g)
        per_ep = [1000.0 * e["act_time_s"] / e["act_calls"] for e in g]
        mean = 1000.0 * sum(e["act_time_s"] for e in g) / calls
        sd = (
            (sum((x - sum(per_ep) / len(per_ep)) ** 2 for x in per_ep) / (len(per_ep) - 1)) ** 0.5
            if len(per_ep) > 1
            else 0.0
        )
        pct = _episode_percentiles(g, "act_ms")
        hosts = sorted({str(e.get("worker") or "").rsplit(":", 1)[0] for e in g} - {""})
        machines = sorted({_machine(e) for e in g} - {""})
        t.rows.append(Row([_model_label(policy, ckpt), "eval episodes"], {
            "params": "", "mean": f"{mean:.2f}", "std": f"{sd:.2f}", "min": f"{min(per_ep):.2f}",
            "max": f"{max(per_ep):.2f}", "p50": pct.get("p50", ""), "p95": pct.get("p95", ""), "n": str(calls),
            "device": "eval workers" + (f" ({', '.join(hosts)})" if hosts else "")
            + (f": {'; '.join(machines)}" if machines else "")}))
        for part, what in (("round_trip_ms", "round trip"), ("server_ms", "server compute")):
            pct = _episode_percentiles(g, part)
            if pct:
                t.rows.append(Row([f"{_model_label(policy, ckpt)} ({what})", "eval episodes (remote)"], {
                    "params": "", "mean": "", "std": "", "min": "", "max": pct["max"], "p50": pct["p50"],
                    "p95": pct["p95"], "n": pct["n"], "device": "policy server" if part == "server_ms" else "network"}))
    return t


def _machine(ep: dict) -> str:
    """Where an episode's policy ran: its ``device`` policy argument and the host's CPU (provenance ``machine``,
    recorded since 2026-12-25), each when recorded."""
    try:
        args = json.loads(ep.get("policy_args") or "{}")
    except (TypeError, ValueError):
        args = {}
    try:
        host = json.loads(ep.get("provenance") or "{}").get("machine", "")
    except (TypeError, ValueError, AttributeError):
        host = ""
    device = args.get("device") if isinstance(args, dict) else None
    return ", ".join(str(x) for x in ((f"device={device}" if device else ""), host) if x)


def _episode_percentiles(episodes: list[dict], part: str) -> dict:
    """Medians over episodes of the per-call p50 / p95 in their ``latency`` JSON, the largest max, the calls."""
    import json
    import statistics

    stats = []
    for e in episodes:
        try:
            rec = json.loads(e.get("latency") or "{}").get(part)
        except (TypeError, ValueError, AttributeError):
            rec = None
        if isinstance(rec, dict) and rec.get("n"):
            stats.append(rec)
    if not stats:
        return {}
    return {"p50": f"{statistics.median(r['p50'] for r in stats):.2f}",
            "p95": f"{statistics.median(r['p95'] for r in stats):.2f}",
            "max": f"{max(r['max'] for r in stats):.2f}", "n": str(sum(int(r["n"]) for r in stats))}


# The provenance table's columns: the result-changing fields first, then what is only recorded.
PROVENANCE_COLUMNS = (("render_quality", "Render"), ("image_size", "Image"), ("step_protocol", "Steps"),
                      ("control_freq", "Hz"), ("mujoco", "MuJoCo"), ("robosuite", "robosuite"), ("libero", "LIBERO"),
                      ("metaworld", "Meta-World"), ("mujoco_gl", "GL"), ("vid2wam", "vid2wam"),
                      ("git_commit", "Commit"))


def _provenance(episodes: list[dict]) -> Table:
    from suites import provenance

    t = Table("provenance", "Provenance (what each row was produced with)",
              "From each episode's recorded provenance: simulator versions, render and step settings, the package "
              "and commit. `v2w leaderboard` refuses to pool rows that differ in a result-changing field ("
              + ", ".join(provenance.RESULT_FIELDS) + ") unless given --allow-mixed-provenance; a cell with "
              "several values lists them.", ["Suite", "Model"], list(PROVENANCE_COLUMNS), success_table=False)
    for (suite, policy, ckpt), g in sorted(_group(episodes, _row_key).items()):
        provs = [p for p in (provenance.parse(e.get("provenance")) for e in g) if p]
        if not provs:
            continue
        cells = {}
        for key, _ in PROVENANCE_COLUMNS:
            values = sorted({str(p.get(key, "")) for p in provs})
            if key == "git_commit":
                values = [v[:12] + ("+dirty" if v.endswith("+dirty") else "") for v in values]
            cells[key] = " / ".join(values)
        t.rows.append(Row([suite, _model_label(policy, ckpt)], cells))
    return t


def check_provenance(episodes: list[dict]) -> None:
    """Refuse to pool rows whose result-changing provenance differs (names the field and its values)."""
    from suites import provenance

    problems = []
    for (suite, policy, ckpt), g in sorted(_group(episodes, _row_key).items()):
        for fld, values in provenance.mixed_fields(g).items():
            problems.append(f"suite {suite!r}, {_model_label(policy, ckpt)}: {fld} differs "
                            f"({', '.join(map(str, values))})")
    if problems:
        raise ValueError("refusing to pool episodes recorded with different settings: " + "; ".join(problems[:5])
                         + (f"; and {len(problems) - 5} more" if len(problems) > 5 else "")
                         + ". Re-run them under one setting, or pass --allow-mixed-provenance to pool them anyway.")


# The tables every database gets, with their places among the benchmarks' (LeaderboardTable.position).
GENERIC_TABLES = {"summary": 0, "latency": 80, "paired": 100, "provenance": 110}


def benchmark_tables() -> list[tuple[Benchmark, LeaderboardTable]]:
    """Every registered benchmark's declared tables."""
    out = []
    for name in benchmark_names():
        bm = get_benchmark(name)
        out += [(bm, spec) for spec in bm.leaderboard_tables()]
    return out


def table_ids() -> tuple[str, ...]:
    """The ids of the tables :func:`build_tables` returns, in its order (what ``--print`` may name)."""
    placed = [(pos, i, tid) for i, (tid, pos) in enumerate(GENERIC_TABLES.items())]
    placed += [(spec.position, len(placed) + i, spec.id) for i, (_, spec) in enumerate(benchmark_tables())]
    ids = [tid for _, _, tid in sorted(placed)]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"leaderboard table ids declared twice: {', '.join(dup)} (LeaderboardTable.id must be "
                         "unique over the registered benchmarks)")
    return tuple(ids)


def __getattr__(name: str):
    if name == "TABLE_IDS":  # computed: a benchmark registered at run time adds its tables
        return table_ids()
    raise AttributeError(name)


def check_table_ids(names) -> list[str]:
    """``names`` (ids, or a comma-separated string of them), checked against :func:`table_ids`."""
    names = [n.strip() for n in names.split(",")] if isinstance(names, str) else list(names)
    valid = table_ids()
    bad = [n for n in names if n not in valid]
    if bad or not names:
        raise ValueError(f"Unknown table {', '.join(map(repr, bad or ['']))}. Valid tables: {', '.join(valid)}.")
    return names


def build_tables(episodes: list[dict], reference: dict | None = None, latency: dict | None = None,
                 min_episodes: int = DEFAULT_MIN_EPISODES) -> list[Table]:
    ref = reference if reference is not None else load_reference()
    m = min_episodes
    built = {"summary": _summary(episodes, m), "latency": _latency(ref["latency"], latency, episodes),
             "paired": _paired(episodes), "provenance": _provenance(episodes)}
    for bm, spec in benchmark_tables():
        built[spec.id] = benchmark_table(bm, spec, ref, episodes, m)
    return [built[tid] for tid in table_ids()]


def build_table(table_id: str, episodes: list[dict], reference: dict | None = None, latency: dict | None = None,
                min_episodes: int = DEFAULT_MIN_EPISODES) -> Table:
    """The one table ``table_id`` of :func:`build_tables` (e.g. a benchmark's table on a subset of rows)."""
    check_table_ids([table_id])
    ref = reference if reference is not None else load_reference()
    for bm, spec in benchmark_tables():
        if spec.id == table_id:
            return benchmark_table(bm, spec, ref, episodes, min_episodes)
    return next(t for t in build_tables(episodes, ref, latency, min_episodes) if t.id == table_id)


# --------------------------------------------------------------------------- rendering
def _pct(x: float) -> str:
    return f"{100.0 * x:.1f}"


def cell_text(cell: Cell, style: str = "md") -> str:
    if cell is None:
        return "–" if style != "tex" else "--"
    if isinstance(cell, str):
        return cell if style != "tex" else _tex_escape(cell)
    if isinstance(cell, Ref):
        v = cell.value
        s = f"{v:.1f}" if isinstance(v, (int, float)) else str(v)
        return s if style != "tex" else _tex_escape(s)
    lo, hi = cell.ci
    few = FEW_MARK if cell.few else ""
    if style == "tex":
        return (f"{_pct(cell.rate)}{{\\scriptsize\\,[{_pct(lo)}, {_pct(hi)}] n={cell.n}}}"
                + ("$^\\dagger$" if cell.few else ""))
    if style == "html":
        return (f"{_pct(cell.rate)} <small>[{_pct(lo)}, {_pct(hi)}] n={cell.n}</small>"
                + (f"<span class=few title='fewer than {cell.min_episodes} episodes'>{FEW_MARK}</span>" if few else ""))
    return f"{_pct(cell.rate)} [{_pct(lo)}, {_pct(hi)}] n={cell.n}{few}"


_TEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "†": r"$^\dagger$",
                "–": "--", "Δ": r"$\Delta$"}


def _tex_escape(s: str) -> str:
    return "".join(_TEX_SPECIAL.get(c, c) for c in str(s))


def _legend(t: Table) -> str:
    if t.legend:
        return t.legend
    if not t.success_table:
        return "Reference rows (paper) are the paper's numbers."
    return (f"Cells: success % [95% Wilson interval] n=episodes; {FEW_MARK} = fewer than the minimum episode count "
            "(wide interval); rows marked (paper) are the paper's reported numbers.")


def to_markdown(t: Table) -> str:
    # The pipe table is the shared writer's (tables_api escapes the cells); reference labels in italics.
    rows = [[f"*{x}*" if r.reference else x for x in r.labels] + [cell_text(r.cells.get(k), "md") for k, _ in t.columns]
            for r in t.rows] or [["(no rows)"] + [""] * (len(t.headers()) - 1)]
    pipe = PipeTable(t.headers(), rows=rows, align="l" * len(t.label_headers) + "r" * len(t.columns))
    return "\n".join([f"### {t.title}", "", t.caption + (f" (paper: `{t.source}`)" if t.source else ""), "",
                      *pipe.pipe_lines(), "", _legend(t), ""])


def to_latex(t: Table, source: str = "") -> str:
    spec = "l" * len(t.label_headers) + "|" + "r" * len(t.columns)
    out = [f"% Generated by `v2w leaderboard` from the results database. {_legend(t)}"
           + (f" {source}" if source else ""),
           "\\begin{table}[t]", "\\centering", "\\small", f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
           " & ".join(_tex_escape(h) for h in t.headers()) + " \\\\", "\\midrule"]
    prev = None
    for r in t.rows:
        if prev is not None and r.labels[0] != prev and len(t.label_headers) > 1 and t.figure_sections == 0:
            out.append("\\midrule")
        prev = r.labels[0]
        labels = [f"\\textit{{{_tex_escape(x)}}}" if r.reference else _tex_escape(x) for x in r.labels]
        out.append(" & ".join(labels + [cell_text(r.cells.get(k), "tex") for k, _ in t.columns]) + " \\\\")
    if not t.rows:
        out.append(" & ".join(["(no rows)"] + [""] * (len(t.headers()) - 1)) + " \\\\")
    out += ["\\bottomrule", "\\end{tabular}",
            f"\\caption{{{_tex_escape(t.caption)}}}", f"\\label{{tab:leaderboard_{t.id}}}", "\\end{table}", ""]
    return "\n".join(out)


CSV_FIELDS = ["table", "row", "reference", "labels", "column", "successes", "episodes", "rate", "ci_low", "ci_high",
              "few_episodes", "value"]


def csv_rows(t: Table) -> list[dict]:
    out = []
    for i, r in enumerate(t.rows):
        for k, _ in t.columns:
            c = r.cells.get(k)
            rec = {"table": t.id, "row": i, "reference": int(r.reference), "labels": " / ".join(r.labels),
                   "column": k, "successes": "", "episodes": "", "rate": "", "ci_low": "", "ci_high": "",
                   "few_episodes": "", "value": ""}
            if isinstance(c, Rate):
                lo, hi = c.ci
                rec.update(successes=c.successes, episodes=c.n, rate=f"{c.rate:.6f}", ci_low=f"{lo:.6f}",
                           ci_high=f"{hi:.6f}", few_episodes=int(c.few))
            elif isinstance(c, Ref):
                rec["value"] = c.value
            elif isinstance(c, str):
                rec["value"] = c
            out.append(rec)
    return out


def _html_cell(cell) -> str:
    return cell_text(cell, "html") if isinstance(cell, Rate) else html.escape(cell_text(cell, "md"))


CSS = ("body{font-family:system-ui,sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse;"
       "margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:3px 7px;font-size:13px}td.n{text-align:right;"
       "white-space:nowrap}tr.ref td{color:#555;font-style:italic;background:#f6f6f6}small{color:#777}"
       ".few{color:#c00;font-weight:bold}img{max-width:100%;border:1px solid #eee}p.src{font-size:12px;color:#555}"
       "video{width:160px;margin:2px}")
# Tables on their own page (run-by-run dumps, not the paper's tables).
DUMP_TABLES = ("summary",)


def board_order(tables):
    """The board's reading order: the paper's tables and comparisons first, the run-by-run dumps last
    (``tables``: Table objects or table ids)."""
    def tid(t):
        return t if isinstance(t, str) else t.id

    return [t for t in tables if tid(t) not in DUMP_TABLES] + [t for t in tables if tid(t) in DUMP_TABLES]
# Figures of the board written by other commands (in figures/), shown with a caption when present.
EXTRA_FIGURES = {
    "teacher_quality_sheet.png": (
        "The video teachers against the real future (benchmarks/teacher_quality.py, "
        "leaderboards/tables/teacher_quality.md): for 2 seen and 2 withheld tasks, the scripted expert's future in "
        "the simulator from a held-out initial state (upper row of each pair) and a learned teacher's generated "
        "rollout from the same first frame and instruction (lower row), frames left to right, one pair per "
        "teacher: the former 64-wide teacher (noise), the 256-wide teacher trained on the seen demos only, and "
        "the pretrained + fine-tuned one."),
}


def _html_table(t: Table, figures: dict[str, str], meta: dict) -> list[str]:
    parts = [f"<h2 id='{t.id}'>{html.escape(t.title)}</h2><p>{html.escape(t.caption)}"
             + (f" <small>(paper: {html.escape(t.source)})</small>" if t.source else "") + "</p>",
             f"<p class=src>Measured rows from <code>{html.escape(meta['db'])}</code>, built by "
             f"<code>{html.escape(meta['command'])}</code>"
             + ("; the paper's rows from <code>leaderboards/reference.yaml</code>" if any(r.reference for r in t.rows)
                else "") + ".</p><table><tr>"
             + "".join(f"<th>{html.escape(h)}</th>" for h in t.headers()) + "</tr>"]
    for r in t.rows:
        parts.append(
            f"<tr{' class=ref' if r.reference else ''}>"
            + "".join(f"<td>{html.escape(x)}</td>" for x in r.labels)
            + "".join(f"<td class=n>{_html_cell(r.cells.get(k))}</td>" for k, _ in t.columns)
            + "</tr>"
        )
    parts.append("</table>")
    if t.id in figures:
        parts.append(f"<img src='{html.escape(figures[t.id])}' alt='{html.escape(t.title)}'>")
    return parts


def _html_head(title: str, meta: dict) -> list[str]:
    return ([f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1>",
            f"<p>Generated {html.escape(meta['generated'])} from <code>{html.escape(meta['db'])}</code> "
            f"({meta['episodes']} episodes) by <code>{html.escape(meta['command'])}</code>. Cells: success % "
            f"[95% Wilson interval] n=episodes; <span class=few>{FEW_MARK}</span> marks cells with fewer than "
            f"{meta['min_episodes']} episodes; grey italic rows are the paper's reported numbers.</p>"]
            + [f"<p class=note>{_inline_html(n)}</p>" for n in meta.get("notes", [])])


def _inline_html(text: str) -> str:
    """A Markdown paragraph of a notes file as HTML: escaped, with its `code` spans kept."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(" ".join(text.split()), quote=False))


def load_notes(path: str | os.PathLike | None) -> list[str]:
    """The paragraphs (separated by blank lines) of a board's notes file (``v2w leaderboard --notes``): what the
    tables alone do not say, e.g. which rows a regenerated board no longer has and the command that measures them."""
    if path is None:
        return []
    text = Path(path).read_text()
    return [p.strip() for p in re.split(r"\n\s*\n", text) if p.strip() and not p.lstrip().startswith("<!--")]


def source_line(meta: dict) -> str:
    """The line under every generated table that names its source database and command."""
    return f"Source: measured rows from `{meta['db']}`, built by `{meta['command']}`."


def _html_videos(videos: list[dict]) -> list[str]:
    """Per-episode rollout videos (``v2w eval --video-dir``), grouped by model and suite."""
    if not videos:
        return []
    parts = ["<h2 id='videos'>Episode videos</h2><p>The rollouts recorded with <code>v2w eval --video-dir</code> "
             "(which episodes: <code>--video-episodes</code>); each links to its MP4.</p>"]
    groups: dict[tuple, list[dict]] = {}
    for v in videos:
        groups.setdefault((v["model"], v["suite"]), []).append(v)
    for (model, suite), vs in sorted(groups.items()):
        parts.append(f"<h3>{html.escape(model)} / {html.escape(suite)}</h3><p>")
        for v in vs:
            what = f"{v['task']} trial {v['trial']}: {'success' if v['success'] else 'failure'}"
            parts.append(f"<a href='{html.escape(v['href'])}' title='{html.escape(what)}'>"
                         f"<video src='{html.escape(v['href'])}' muted preload='metadata'></video></a>")
        parts.append("</p><ul>" + "".join(
            f"<li><a href='{html.escape(v['href'])}'>{html.escape(v['task'])} trial {v['trial']}</a>: "
            f"{'success' if v['success'] else 'failure'}</li>" for v in vs) + "</ul>")
    return parts


def to_html(tables: list[Table], figures: dict[str, str], meta: dict) -> str:
    """The front page: the paper's tables with the measured rows, the paired comparisons, the latency
    table and the episode videos. The run-by-run dump (:data:`DUMP_TABLES`) is :func:`runs_html`."""
    meta = {"command": "v2w leaderboard", "videos": [], **meta}
    front = [t for t in tables if t.id not in DUMP_TABLES]
    parts = _html_head("Vid2WAM leaderboard", meta)
    parts.append("<ul>" + "".join(f"<li><a href='#{t.id}'>{html.escape(t.title)}</a></li>" for t in front)
                 + ("<li><a href='#videos'>Episode videos</a></li>" if meta["videos"] else "")
                 + ("<li><a href='#figures'>Other figures</a></li>" if meta.get("board") and any(
                     (Path(meta["board"]) / FIGURES_DIR / src).is_file() for src in EXTRA_FIGURES) else "")
                 + "<li><a href='runs.html'>Every recorded run (all suites, policies and checkpoints)</a></li></ul>")
    for t in front:
        parts += _html_table(t, figures, meta)
    extra = [(src, caption) for src, caption in EXTRA_FIGURES.items()
             if meta.get("board") and (Path(meta["board"]) / FIGURES_DIR / src).is_file()]
    if extra:
        parts.append("<h2 id='figures'>Other figures</h2>")
        parts += [f"<figure><img src='{html.escape(figure_link(src))}' alt='{html.escape(caption[:80])}'><figcaption>"
                  f"{html.escape(caption)}</figcaption></figure>" for src, caption in extra]
    parts += _html_videos(meta["videos"])
    parts.append("</body></html>")
    return "\n".join(parts)


def runs_html(tables: list[Table], figures: dict[str, str], meta: dict) -> str:
    """``runs.html``: every (suite, policy, checkpoint) the database holds, study runs included."""
    meta = {"command": "v2w leaderboard", **meta}
    parts = _html_head("Vid2WAM leaderboard: every recorded run", meta)
    parts.append("<p><a href='index.html'>Back to the leaderboard</a></p>")
    for t in tables:
        if t.id in DUMP_TABLES:
            parts += _html_table(t, figures, meta)
    parts.append("</body></html>")
    return "\n".join(parts)


MAX_SERIES = 8  # bars per panel; more rows are split over further panels


def _series_name(t: Table, r: Row) -> str:
    name = r.labels[1] if len(r.labels) > 1 and len(t.label_headers) > 2 else r.labels[0]
    if not r.reference and len(r.labels) > 2:
        name += f" [{r.labels[2]}]"
    return name


def _family(name: str) -> str:
    """A model's family: its policy or variant name before any ``@teacher``, ``[tag]`` or ``@checkpoint``."""
    return re.split(r"[@\[ ]", name, maxsplit=1)[0] or name


def series_colours(tables: list[Table]) -> dict[str, tuple]:
    """One colour per model across every figure, so a policy keeps its colour from chart to chart:
    a hue per family (``vid2wam``, ``fastwam``, ``expert``, ...), a shade per member of the family
    in order of appearance; the paper's rows are greys."""
    import matplotlib
    from matplotlib.colors import to_rgb

    hues = [matplotlib.colormaps["tab10"](i) for i in (0, 1, 2, 3, 4, 5, 6, 8, 9)]
    families: dict[str, list[str]] = {}
    refs: list[str] = []
    for t in tables:
        for r in t.rows:
            key = _series_name(t, r).split(" [")[0]
            if r.reference:
                if key not in refs:
                    refs.append(key)
            elif key not in families.setdefault(_family(key), []):
                families[_family(key)].append(key)
    out: dict[str, tuple] = {}
    for i, (fam, members) in enumerate(families.items()):
        base = to_rgb(hues[i % len(hues)])
        for j, key in enumerate(members):
            # shades from the hue towards black and white, alternating: 0, +1, -1, +2, ...
            step = ((j + 1) // 2) * (1 if j % 2 else -1) * 0.14
            step = max(-0.7, min(0.7, step))
            target = (1.0, 1.0, 1.0) if step > 0 else (0.0, 0.0, 0.0)
            out[key] = tuple(c + abs(step) * (tc - c) for c, tc in zip(base, target))
    for i, key in enumerate(refs):
        out[key] = matplotlib.colormaps["Greys"](0.3 + 0.6 * i / max(len(refs) - 1, 1))
    return out


def _bar_value(c):
    """(rate, lower whisker, upper whisker) of a cell a bar can show, else None."""
    if isinstance(c, Rate):
        a, b = c.ci
        return c.rate, max(0.0, c.rate - a), max(0.0, b - c.rate)
    if isinstance(c, Ref) and isinstance(c.value, (int, float)):
        return c.value / 100.0, 0.0, 0.0
    return None


def _protocol(t: Table, r: Row) -> str:
    """A measured row's protocol (its suite: the ``Protocol`` label column, else the third, which
    :func:`_series_name` brackets); empty for the paper's rows."""
    if r.reference:
        return ""
    i = t.label_headers.index("Protocol") if "Protocol" in t.label_headers else 2 if len(t.label_headers) > 2 else -1
    return r.labels[i] if 0 <= i < len(r.labels) else ""


def figure_panels(t: Table) -> list[tuple[str, list[Row], list[tuple[str, str]]]]:
    """(title, rows, columns) of each panel of :func:`plot_table`: one section (the first label column)
    split by protocol (runs of different suites, with their own trials and sizes, never share a panel),
    then into chunks of at most :data:`MAX_SERIES` rows; the paper's rows go first, in the section's first
    panel, and the models are grouped by family; each panel has only the columns where one of its rows
    has a value."""
    sections: dict[str, list[Row]] = {}
    for r in t.rows:
        if any(_bar_value(r.cells.get(k)) for k, _ in t.columns):
            sections.setdefault(r.labels[0] if len(t.label_headers) > 2 else "", []).append(r)
    panels = []
    for sec, rows in sections.items():
        refs = [r for r in rows if r.reference]
        by_protocol: dict[str, list[Row]] = {}
        for r in sorted((r for r in rows if not r.reference),
                        key=lambda r: (_protocol(t, r), _family(_series_name(t, r)), _series_name(t, r))):
            by_protocol.setdefault(_protocol(t, r), []).append(r)
        groups = list(by_protocol.values()) or [[]]
        groups[0] = refs + groups[0]
        chunks = []
        for group in groups:
            size = -(-len(group) // -(-len(group) // MAX_SERIES))  # balanced: 9 rows are 5 + 4, not 8 + 1
            chunks += [group[i:i + size] for i in range(0, len(group), size)]
        for i, chunk in enumerate(chunks):
            cols = [(k, h) for k, h in t.columns if any(_bar_value(r.cells.get(k)) for r in chunk)]
            panels.append((sec + (f" ({i + 1}/{len(chunks)})" if len(chunks) > 1 else ""), chunk, cols))
    return panels


LEGEND_FONT = 6.5  # points
STUB = 0.012  # the height a 0% bar is drawn with, so that it stays visible


def _legend_inches(labels: list[str]) -> float:
    """Width of a legend column holding ``labels`` at :data:`LEGEND_FONT` (0.62 em a character, and the handle)."""
    return 0.55 + 0.66 * LEGEND_FONT / 72 * max((len(x) for x in labels), default=0)


def panel_protocol(t: Table, rows: list[Row]) -> str:
    """The protocol (suite) every measured row of a panel shares, named once in its title instead of in each
    legend entry; empty when they differ (each entry keeps its own)."""
    suites = {_protocol(t, r) for r in rows if not r.reference}
    return next(iter(suites)) if len(suites) == 1 and len(t.label_headers) > 2 else ""


def table_figure(t: Table, colours: dict | None = None):
    """The grouped bar charts of :func:`plot_table` as a matplotlib figure (None when the table has none):
    one row per panel, the bars on the left and the legend in a column of its own on the right, as wide as
    its longest entry, so it never covers the data or squeezes the bars."""
    if not t.success_table or not t.rows or t.figure_sections < 0:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = colours or series_colours([t])
    panels = figure_panels(t)
    if not panels:
        return None
    names = {}
    for _, rows, _ in panels:
        shared = panel_protocol(t, rows)
        for r in rows:
            name = _series_name(t, r)
            names[id(r)] = name.replace(f" [{shared}]", "") if shared else name
    n = len(panels)
    bars_in = max(4.5, 0.75 * max(len(c) for _, _, c in panels) + 1.0)
    legend_in = _legend_inches(list(names.values()))
    fig, axes = plt.subplots(n, 2, figsize=(bars_in + legend_in, 3.0 * n + 0.6), squeeze=False,
                             gridspec_kw={"width_ratios": [bars_in, legend_in], "wspace": 0.02})
    for (ax, lax), (sec, rows, cols) in zip(axes, panels):
        width = 0.8 / max(len(rows), 1)
        for j, r in enumerate(rows):
            xs, ys, lo, hi = [], [], [], []
            for i, (k, _) in enumerate(cols):
                v = _bar_value(r.cells.get(k))
                if v:
                    xs.append(i), ys.append(v[0]), lo.append(v[1]), hi.append(v[2])
            if not xs:
                continue
            pos = [x - 0.4 + width * (j + 0.5) for x in xs]
            colour = colours.get(_series_name(t, r).split(" [")[0], "C0")
            shown = [max(y, STUB) for y in ys]  # a 0% bar keeps a visible stub
            ax.bar(pos, shown, width * 0.92, label=names[id(r)], color=colour, hatch="//" if r.reference else None,
                   edgecolor="black", linewidth=0.4, yerr=None if r.reference else [lo, hi], capsize=2,
                   error_kw={"elinewidth": 0.7, "ecolor": "#333"})
            for x, y, up in zip(pos, ys, hi if not r.reference else [0.0] * len(ys)):
                if y == 0 or len(rows) <= 4:  # every zero is labelled; other values while they stay readable
                    top = max(y, STUB) + (up if y > 0 else 0.0)  # above the whisker, not on it
                    ax.text(x, top + 0.015, f"{100 * y:.0f}", ha="center", va="bottom",
                            fontsize=5.5, rotation=90 if len(rows) > 4 else 0)
        ax.set_xticks(range(len(cols)), [h for _, h in cols], fontsize=8)
        ax.set_xlim(-0.5, len(cols) - 0.5)
        ax.set_ylim(0, 1.15)
        ax.set_ylabel("Success rate")
        ax.grid(axis="y", color="#ddd", linewidth=0.5)
        ax.set_axisbelow(True)
        shared = panel_protocol(t, rows)
        title = (f"{t.label_headers[0]}: {sec}" if t.label_headers and sec else sec)
        if shared:
            title = (title + "; " if title else "") + f"measured rows: {shared}"
        elif all(r.reference for r in rows):
            title = (title + "; " if title else "") + "the paper's numbers only (no measured row)"
        if title:
            ax.set_title(title, fontsize=9, fontweight="bold")
        lax.axis("off")
        handles, labels = ax.get_legend_handles_labels()
        lax.legend(handles, labels, fontsize=LEGEND_FONT, loc="upper left", frameon=False, borderaxespad=0)
    fig.suptitle(t.title + "\n(bars: success rate; whiskers: 95% Wilson interval; hatched: the paper's numbers; "
                 "a stub and 0: no success)", fontsize=9, y=1.0, va="bottom")
    fig.subplots_adjust(left=0.6 / (bars_in + legend_in), right=0.99, top=1 - 0.3 / (3.0 * n + 0.6),
                        bottom=0.35 / (3.0 * n + 0.6), hspace=0.35)
    return fig


def plot_table(t: Table, path: Path, colours: dict | None = None) -> bool:
    """Grouped bar charts, like the paper's novel-task figure (:func:`table_figure`): one panel per section and
    per :data:`MAX_SERIES` models, the legend beside the data, a visible stub and label for a 0% bar, and
    only the columns that have a value. False when the table has no figure."""
    fig = table_figure(t, colours)
    if fig is None:
        return False
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return True


def _videos(episodes: list[dict], out: Path) -> list[dict]:
    """The episodes' recorded videos that exist, as links relative to the pages' folder ``out``."""
    found = []
    for e in episodes:
        if not e.get("video") or not Path(e["video"]).is_file():
            continue
        found.append({"model": _model_label(e["policy"], e["checkpoint_hash"]), "suite": e["suite"],
                      "task": e.get("task_name") or e["task_key"], "trial": e["trial"], "success": bool(e["success"]),
                      "href": os.path.relpath(Path(e["video"]).resolve(), out.resolve())})
    return sorted(found, key=lambda v: (v["model"], v["suite"], v["task"], v["trial"]))


def board_episodes(db_path: str | os.PathLike, shipped: bool = False, allow_mixed_provenance: bool = False,
                   label: str | None = None) -> tuple[list[dict], str]:
    """A build's episodes (``db_path``'s, and the shipped databases' when ``shipped``) and the source as its
    pages name it (``label``, default ``db_path``, then the shipped databases and their episode count)."""
    episodes = load_episodes(db_path)
    if not allow_mixed_provenance:
        check_provenance(episodes)
    source = str(label or db_path)
    if shipped:
        extra = load_shipped(exclude=db_path)
        if not allow_mixed_provenance:
            check_provenance(extra)
        episodes += extra
        names = sorted({p.name for p in shipped_databases() if p.resolve() != Path(db_path).resolve()})
        source += f" + the shipped {', '.join(names)} ({len(extra)} episodes, marked{SHIPPED_MARK})"
    return episodes, source


def table_file_text(t: Table, source: str, command: str) -> str:
    """A table's Markdown file as :func:`build` writes it: the table, then its :func:`source_line`."""
    return to_markdown(t) + "\n" + source_line({"db": source, "command": command}) + "\n"


def build(db_path: str | os.PathLike = "results.db", out_dir: str | os.PathLike = "leaderboards",
          min_episodes: int = DEFAULT_MIN_EPISODES, latency_path: str | os.PathLike | None = DEFAULT_LATENCY_JSON,
          figures: bool = True, reference_path: str | os.PathLike = REFERENCE_PATH, shipped: bool = False,
          command: str | None = None, allow_mixed_provenance: bool = False,
          notes: str | os.PathLike | None = None) -> dict:
    """Write every table and figure; returns ``{"tables": [...], "files": [...]}``.

    ``notes``: a Markdown file whose paragraphs (:func:`load_notes`) go under the pages' first line (what the
    tables alone do not say: rows a regenerated board no longer has, and the command that measures them).
    Every table's Markdown and LaTeX names its source database and the command (:func:`source_line`).

    ``shipped``: add the committed databases' rows (:func:`load_shipped`, marked ``(shipped)``)
    beside ``db_path``'s. Refuses (``ValueError`` naming the field) to pool rows of one suite, policy
    and checkpoint whose result-changing provenance differs, unless ``allow_mixed_provenance``.
    """
    if isinstance(min_episodes, bool) or not isinstance(min_episodes, int) or min_episodes < 1:
        raise ValueError(f"min_episodes must be a positive integer, got {min_episodes!r}")
    episodes, source = board_episodes(db_path, shipped, allow_mixed_provenance)
    tables = build_tables(episodes, load_reference(reference_path), load_latency(latency_path), min_episodes)
    note_paras = load_notes(notes)
    command = command or (f"v2w leaderboard --db {db_path} --out {out_dir}" + (" --with-shipped" if shipped else "")
                          + (f" --notes {notes}" if notes else ""))
    src = source_line({"db": source, "command": command})
    out, fig_dir = board_layout(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    figs: dict[str, str] = {}
    colours = series_colours(tables) if figures else {}
    for t in tables:
        for ext, text in (("md", table_file_text(t, source, command)), ("tex", to_latex(t, src))):
            p = out / f"{t.id}.{ext}"
            p.write_text(text)
            files.append(p)
        p = out / f"{t.id}.csv"
        with open(p, "w", newline="") as f:
            w = csv.DictWriter(f, CSV_FIELDS)
            w.writeheader()
            w.writerows(csv_rows(t))
        files.append(p)
        if figures and plot_table(t, fig_dir / f"{t.id}.png", colours):
            figs[t.id] = figure_link(f"{t.id}.png")
            files.append(fig_dir / f"{t.id}.png")
    # Per-task counts: the level below the suite columns (lerobot PR#4628 asks for task-level numbers).
    p = out / "tasks.csv"
    with open(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["suite", "policy", "checkpoint_hash", "task_key", "task_name", "factor", "successes", "episodes",
                    "rate", "ci_low", "ci_high"])
        groups = _group(
            [e for e in episodes if _counted(e)],
            lambda e: (e["suite"], e["policy"], e["checkpoint_hash"], e["task_key"], e["task_name"], e["factor"]),
        )
        for key, g in sorted(groups.items()):
            k, n = sum(int(e["success"]) for e in g), len(g)
            lo, hi = wilson_interval(k, n)
            w.writerow(list(key) + [k, n, f"{k / n:.6f}", f"{lo:.6f}", f"{hi:.6f}"])
    files.append(p)
    meta = {"generated": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "db": source,
            "episodes": len(episodes), "min_episodes": min_episodes,
            "command": command, "notes": note_paras, "videos": _videos(episodes, out), "board": str(out_dir)}
    p = out / "LEADERBOARD.md"
    p.write_text(f"# Vid2WAM leaderboard\n\nGenerated {meta['generated']} from `{source}` ({len(episodes)} episodes) "
                 f"by `{command}`.\n\n" + "".join(n + "\n\n" for n in note_paras)
                 + "\n".join(to_markdown(t) + "\n" + src + "\n" for t in board_order(tables)))
    files.append(p)
    p = out / "index.html"
    p.write_text(to_html(tables, figs, meta))
    files.append(p)
    p = out / "runs.html"
    p.write_text(runs_html(tables, figs, meta))
    files.append(p)
    return {"tables": tables, "files": files, "episodes": len(episodes)}
