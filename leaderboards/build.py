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

Outputs under ``out``: ``<table>.md``, ``<table>.tex``, ``<table>.csv`` (long
format: one line per cell), ``figures/<table>.png``, ``LEADERBOARD.md`` (every
table) and ``index.html`` (every table and figure).
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import yaml

from leaderboards import paired
from suites import db as results_db
from v2w_envs.libero.descriptor import LIBERO
from v2w_envs.liberoplus.descriptor import LIBERO_PLUS
from v2w_envs.metaworld.descriptor import METAWORLD

Z95 = 1.959963984540054  # two-sided 95% normal quantile
REFERENCE_PATH = Path(__file__).resolve().parent / "reference.yaml"
DEFAULT_LATENCY_JSON = Path("benchmarks") / "latency.json"
DEFAULT_MIN_EPISODES = 50
FEW_MARK = "†"

# Column ids and headers come from the benchmarks' descriptors.
LIBERO_SUITES = LIBERO.suite_columns
PLUS_FACTORS = LIBERO_PLUS.factor_columns
METAWORLD_COLUMNS = METAWORLD.leaderboard_columns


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


def _counted(ep: dict) -> bool:
    return ep["error_type"] not in results_db.INFRA_ERROR_TYPES


def _row_key(ep: dict) -> tuple:
    return (ep["suite"], ep["policy"], ep["checkpoint_hash"])


def _model_label(policy: str, ckpt: str) -> str:
    return policy if ckpt in ("", "none") else f"{policy} @{ckpt[:8]}"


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


def _suite_dims(plus: bool = False) -> dict:
    dims = {s: (lambda e, s=s: e["task_suite"] == s) for s, _ in LIBERO_SUITES}
    if plus:
        dims.update({f: (lambda e, f=f: e["factor"] == f) for f, _ in PLUS_FACTORS})
    return dims


PAPER_PLUS_CATALOG = "official (10,030)"  # the paper's rows: every official LIBERO-Plus variant


def plus_catalog(suite: str) -> str:
    """The LIBERO-Plus catalog a suite's episodes are on: ``official`` (its ids), ``procedural`` (ours), or
    ``unknown`` when ``suites/<suite>.yaml`` is not there to say."""
    from suites.loader import DEFAULT_CATALOG, OFFICIAL_CATALOG, load_suite

    try:
        catalog = load_suite(suite).variants.get("catalog", DEFAULT_CATALOG)
    except (ValueError, OSError):
        return "unknown"
    return "official" if catalog == OFFICIAL_CATALOG else "procedural"


# --------------------------------------------------------------------------- tables
def _libero_like(table_id: str, title: str, ref: dict, episodes: list[dict], *, plus: bool, m: int,
                 by: str, withheld: bool = False) -> Table:
    """LIBERO / LIBERO-Plus tables, sectioned ``by`` regime (main tables) or split (sensitivity)."""
    benchmark = (LIBERO_PLUS if plus else LIBERO).name
    total = "overall" if plus and not withheld else "avg"
    columns = list(LIBERO_SUITES) + (list(PLUS_FACTORS) if plus and not withheld else [])
    columns.append((total, "Overall" if total == "overall" else "Avg."))
    first = "Regime" if by == "regime" else "Novel IDs"
    t = Table(table_id, title, ref.get("caption", ""), [first, "Model", "Protocol"] + (["Catalog"] if plus else []),
              columns, source=ref.get("source", ""))
    catalog = (lambda suite: [plus_catalog(suite)]) if plus else (lambda suite: [])
    dims = _suite_dims(plus and not withheld)
    eps = [e for e in episodes if e["benchmark"] == benchmark]
    if by == "split":
        eps = [e for e in eps if e["regime"] == "novel"]
    groups = _group(eps, _row_key)
    sections: dict[str, list[Row]] = {}
    for rec in ref.get("rows", []):
        if by == "regime":
            sec = rec["regime"] if rec["regime"] == "low-data" else f"novel {rec.get('split', '8/9')}"
        else:
            sec = rec["split"]
        sections.setdefault(sec, []).append(_ref_row([sec, f"{rec['method']} (paper)", "paper"]
                                                     + ([PAPER_PLUS_CATALOG] if plus else []), rec, columns))
    for (suite, policy, ckpt), g in sorted(groups.items()):
        if withheld:
            g = [e for e in g if e["is_novel"]]
            if not g:
                continue
        elif _withheld_only(g):
            continue  # reported in the withheld-only tables
        regime, split = g[0]["regime"], g[0]["split"]
        if by == "regime":
            if regime == "novel" and split != "8/9" and not table_id.startswith("ablation"):
                continue  # other splits: the split-sensitivity tables
            sec = "low-data" if regime == "low-data" else f"novel {split}"
        else:
            sec = split
        sections.setdefault(sec, []).append(
            Row([sec, _model_label(policy, ckpt), suite] + catalog(suite), _cells(g, columns, dims, total, m)))
    order = sorted(sections, key=lambda s: (s != "low-data", s))
    for sec in order:
        t.rows.extend(sections[sec])
    return t


def _ablation(ref: dict, episodes: list[dict], m: int) -> Table:
    columns = list(LIBERO_SUITES) + [("avg", "Avg.")]
    t = Table("ablation", "Ablations (LIBERO, low-data regime)", ref.get("caption", ""), ["Model", "Protocol"],
              columns, source=ref.get("source", ""))
    for rec in ref.get("rows", []):
        t.rows.append(_ref_row([f"{rec['method']} (paper)", "paper"], rec, columns))
    eps = [e for e in episodes if e["benchmark"] == LIBERO.name and e["regime"] == "low-data"]
    for (suite, policy, ckpt), g in sorted(_group(eps, _row_key).items()):
        t.rows.append(Row([_model_label(policy, ckpt), suite], _cells(g, columns, _suite_dims(), "avg", m)))
    return t


def _metaworld(episodes: list[dict], m: int) -> Table:
    columns = list(METAWORLD_COLUMNS)
    t = Table("metaworld", "Meta-World (MT50)",
              "Success rates (%) on Meta-World by difficulty bucket (Seo et al. 2022) and seen/novel tasks. "
              "The paper reports no Meta-World numbers, so there are no reference rows.",
              ["Regime", "Model", "Protocol"], columns)
    groups = sorted(set(METAWORLD.task_groups.values()), key=[c for c, _ in columns].index)
    dims = {d: (lambda e, d=d: METAWORLD.task_groups.get(e["task_name"]) == d) for d in groups}
    dims["seen"] = lambda e: not e["is_novel"]
    dims["novel"] = lambda e: bool(e["is_novel"])
    eps = [e for e in episodes if e["benchmark"] == METAWORLD.name]
    for (suite, policy, ckpt), g in sorted(_group(eps, _row_key).items(), key=lambda kv: (kv[1][0]["regime"], kv[0])):
        sec = g[0]["regime"] + (f" {g[0]['split']}" if g[0]["split"] else "")
        t.rows.append(Row([sec, _model_label(policy, ckpt), suite], _cells(g, columns, dims, "overall", m)))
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
               ("n", "Calls"), ("device", "Device")]
    t = Table("latency", "Inference latency (ms per policy call)",
              ref.get("caption", "") + " Benchmark rows come from benchmarks/latency.py; eval rows are the time "
              "spent in policy.act during recorded episodes (min/max/std over per-episode means).",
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
        t.rows.append(Row([_model_label(policy, ckpt), "eval episodes"], {
            "params": "", "mean": f"{mean:.2f}", "std": f"{sd:.2f}", "min": f"{min(per_ep):.2f}",
            "max": f"{max(per_ep):.2f}", "n": str(calls), "device": "eval workers"}))
    return t


# The tables build_tables() returns, in its order (what `v2w leaderboard --print` may name).
TABLE_IDS = ("summary", "libero", "libero_plus", "libero_split_sensitivity", "libero_withheld",
             "libero_plus_split_sensitivity", "libero_plus_withheld", "ablation", "latency", "metaworld", "paired")


def check_table_ids(names) -> list[str]:
    """``names`` (ids, or a comma-separated string of them), checked against :data:`TABLE_IDS`."""
    names = [n.strip() for n in names.split(",")] if isinstance(names, str) else list(names)
    bad = [n for n in names if n not in TABLE_IDS]
    if bad or not names:
        raise ValueError(f"Unknown table {', '.join(map(repr, bad or ['']))}. Valid tables: {', '.join(TABLE_IDS)}.")
    return names


def build_tables(episodes: list[dict], reference: dict | None = None, latency: dict | None = None,
                 min_episodes: int = DEFAULT_MIN_EPISODES) -> list[Table]:
    ref = reference if reference is not None else load_reference()
    m = min_episodes
    tables = [
        _summary(episodes, m),
        _libero_like("libero", "LIBERO (per suite)", ref["libero"], episodes, plus=False, m=m, by="regime"),
        _libero_like("libero_plus", "LIBERO-Plus (suite x perturbation)", ref["libero_plus"], episodes, plus=True,
                     m=m, by="regime"),
        _libero_like("libero_split_sensitivity", "LIBERO split sensitivity (full benchmark)",
                     ref["libero_split_sensitivity"], episodes, plus=False, m=m, by="split"),
        _libero_like("libero_withheld", "LIBERO withheld tasks only", ref["libero_withheld"], episodes, plus=False,
                     m=m, by="split", withheld=True),
        _libero_like("libero_plus_split_sensitivity", "LIBERO-Plus split sensitivity (full benchmark)",
                     ref["libero_plus_split_sensitivity"], episodes, plus=True, m=m, by="split"),
        _libero_like("libero_plus_withheld", "LIBERO-Plus withheld tasks only", ref["libero_plus_withheld"], episodes,
                     plus=True, m=m, by="split", withheld=True),
        _ablation(ref["ablation"], episodes, m),
        _latency(ref["latency"], latency, episodes),
        _metaworld(episodes, m),
        _paired(episodes),
    ]
    assert tuple(t.id for t in tables) == TABLE_IDS, "TABLE_IDS lists the tables built here"
    return tables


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


def _md_escape(s: str) -> str:
    return str(s).replace("|", "\\|")


def _legend(t: Table) -> str:
    if t.legend:
        return t.legend
    if not t.success_table:
        return "Reference rows (paper) are the paper's numbers."
    return (f"Cells: success % [95% Wilson interval] n=episodes; {FEW_MARK} = fewer than the minimum episode count "
            "(wide interval); rows marked (paper) are the paper's reported numbers.")


def to_markdown(t: Table) -> str:
    lines = [f"### {t.title}", "", t.caption + (f" (paper: `{t.source}`)" if t.source else ""), "",
             "| " + " | ".join(_md_escape(h) for h in t.headers()) + " |",
             "|" + "|".join(["---"] * len(t.label_headers) + ["---:"] * len(t.columns)) + "|"]
    for r in t.rows:
        labels = [f"*{_md_escape(x)}*" if r.reference else _md_escape(x) for x in r.labels]
        lines.append(
            "| " + " | ".join(labels + [_md_escape(cell_text(r.cells.get(k), "md")) for k, _ in t.columns]) + " |"
        )
    if not t.rows:
        lines.append("| " + " | ".join(["(no rows)"] + [""] * (len(t.headers()) - 1)) + " |")
    lines += ["", _legend(t), ""]
    return "\n".join(lines)


def to_latex(t: Table) -> str:
    spec = "l" * len(t.label_headers) + "|" + "r" * len(t.columns)
    out = [f"% Generated by `v2w leaderboard` from the results database. {_legend(t)}",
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


def to_html(tables: list[Table], figures: dict[str, str], meta: dict) -> str:
    css = ("body{font-family:system-ui,sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse;"
           "margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:3px 7px;font-size:13px}td.n{text-align:right;"
           "white-space:nowrap}tr.ref td{color:#555;font-style:italic;background:#f6f6f6}small{color:#777}"
           ".few{color:#c00;font-weight:bold}img{max-width:100%;border:1px solid #eee}")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>Vid2WAM leaderboard</title><style>{css}</style>"
             "</head><body><h1>Vid2WAM leaderboard</h1>",
             f"<p>Generated {html.escape(meta['generated'])} from <code>{html.escape(meta['db'])}</code> "
             f"({meta['episodes']} episodes). Cells: success % [95% Wilson interval] n=episodes; "
             f"<span class=few>{FEW_MARK}</span> marks cells with fewer than {meta['min_episodes']} episodes; "
             "grey italic rows are the paper's reported numbers.</p><ul>"]
    parts += [f"<li><a href='#{t.id}'>{html.escape(t.title)}</a></li>" for t in tables]
    parts.append("</ul>")
    for t in tables:
        parts.append(f"<h2 id='{t.id}'>{html.escape(t.title)}</h2><p>{html.escape(t.caption)}"
                     + (f" <small>(paper: {html.escape(t.source)})</small>" if t.source else "") + "</p><table><tr>"
                     + "".join(f"<th>{html.escape(h)}</th>" for h in t.headers()) + "</tr>")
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
    parts.append("</body></html>")
    return "\n".join(parts)


def plot_table(t: Table, path: Path) -> bool:
    """Grouped bar chart (one panel per section), like the paper's novel-task figure."""
    if not t.success_table or not t.rows or t.figure_sections < 0:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sections: dict[str, list[Row]] = {}
    for r in t.rows:
        sections.setdefault(r.labels[0] if len(t.label_headers) > 2 else "", []).append(r)
    cols = t.columns
    wide = len(cols) > 6  # many columns: panels stacked vertically, like the paper's two-panel figure
    n = len(sections)
    nrows, ncols = (n, 1) if wide else (1, n)
    width_in = max(8.0, 0.9 * len(cols)) if wide else max(6.0, 1.2 * len(cols)) * n ** 0.8
    fig, axes = plt.subplots(nrows, ncols, figsize=(width_in, 3.8 * nrows), squeeze=False)
    for ax, (sec, rows) in zip(axes.flat, sections.items()):
        width = 0.8 / max(len(rows), 1)
        for j, r in enumerate(rows):
            xs, ys, lo, hi = [], [], [], []
            for i, (k, _) in enumerate(cols):
                c = r.cells.get(k)
                if isinstance(c, Rate):
                    a, b = c.ci
                    xs.append(i), ys.append(c.rate), lo.append(max(0.0, c.rate - a)), hi.append(max(0.0, b - c.rate))
                elif isinstance(c, Ref) and isinstance(c.value, (int, float)):
                    xs.append(i), ys.append(c.value / 100.0), lo.append(0.0), hi.append(0.0)
            if not xs:
                continue
            pos = [x - 0.4 + width * (j + 0.5) for x in xs]
            name = r.labels[1] if len(r.labels) > 1 and len(t.label_headers) > 2 else r.labels[0]
            if not r.reference and len(r.labels) > 2:
                name += f" [{r.labels[2]}]"
            bars = ax.bar(pos, ys, width * 0.95, label=name, hatch="//" if r.reference else None,
                          alpha=0.55 if r.reference else 0.95, edgecolor="black", linewidth=0.4,
                          yerr=None if r.reference else [lo, hi], capsize=2)
            if len(rows) <= 4:  # value labels only while they stay readable
                for b, y in zip(bars, ys):
                    ax.text(b.get_x() + b.get_width() / 2, y + 0.02, f"{y:.2f}", ha="center", va="bottom", fontsize=6)
        ax.set_xticks(range(len(cols)), [h for _, h in cols], fontsize=8)
        ax.set_ylim(0, 1.12)
        ax.set_ylabel("Success rate")
        ax.grid(axis="y", color="#ddd", linewidth=0.5)
        ax.set_axisbelow(True)
        if sec:
            ax.set_title(f"{t.label_headers[0]}: {sec}", fontsize=10, fontweight="bold")
        ax.legend(fontsize=6, loc="upper right", ncol=2)
    fig.suptitle(t.title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def build(db_path: str | os.PathLike = "results.db", out_dir: str | os.PathLike = "leaderboards",
          min_episodes: int = DEFAULT_MIN_EPISODES, latency_path: str | os.PathLike | None = DEFAULT_LATENCY_JSON,
          figures: bool = True, reference_path: str | os.PathLike = REFERENCE_PATH) -> dict:
    """Write every table and figure; returns ``{"tables": [...], "files": [...]}``."""
    if isinstance(min_episodes, bool) or not isinstance(min_episodes, int) or min_episodes < 1:
        raise ValueError(f"min_episodes must be a positive integer, got {min_episodes!r}")
    episodes = load_episodes(db_path)
    tables = build_tables(episodes, load_reference(reference_path), load_latency(latency_path), min_episodes)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    figs: dict[str, str] = {}
    for t in tables:
        for ext, text in (("md", to_markdown(t)), ("tex", to_latex(t))):
            p = out / f"{t.id}.{ext}"
            p.write_text(text)
            files.append(p)
        p = out / f"{t.id}.csv"
        with open(p, "w", newline="") as f:
            w = csv.DictWriter(f, CSV_FIELDS)
            w.writeheader()
            w.writerows(csv_rows(t))
        files.append(p)
        if figures and plot_table(t, out / "figures" / f"{t.id}.png"):
            figs[t.id] = f"figures/{t.id}.png"
            files.append(out / figs[t.id])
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
    meta = {"generated": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "db": str(db_path),
            "episodes": len(episodes), "min_episodes": min_episodes}
    p = out / "LEADERBOARD.md"
    p.write_text(f"# Vid2WAM leaderboard\n\nGenerated {meta['generated']} from `{db_path}` ({len(episodes)} episodes) "
                 "by `v2w leaderboard`.\n\n" + "\n".join(to_markdown(t) for t in tables))
    files.append(p)
    p = out / "index.html"
    p.write_text(to_html(tables, figs, meta))
    files.append(p)
    return {"tables": tables, "files": files, "episodes": len(episodes)}
