"""The layout's rules: imports run down the layers, benchmarks are known only through their descriptors."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import v2w_envs
from v2w_envs.benchmark import BENCHMARKS, benchmark_names, get_benchmark

ROOT = Path(__file__).resolve().parents[1]
# Bottom to top: a package may import the ones before it, never one after it.
LAYERS = ("v2w_envs", "v2w_policies", "suites", "leaderboards", "v2w_cli")


def _sources(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def _imported_modules(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield node.lineno, [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, [node.module]


def test_imports_only_run_down_the_layers():
    upward = []
    for i, package in enumerate(LAYERS):
        above = set(LAYERS[i + 1:])
        for path in _sources(package):
            for line, names in _imported_modules(path):
                upward += [f"{path.relative_to(ROOT)}:{line} imports {n}" for n in names if n.split(".")[0] in above]
            text = path.read_text()  # lazy "module:attr" entry points count too
            upward += (
                [
                    f"{path.relative_to(ROOT)}: names {m}"
                    for m in re.findall(r"[\"']((?:%s)\.[\w.]+:\w+)" % "|".join(above), text)
                ]
                if above
                else []
            )
    assert upward == [], "\n".join(upward)
    assert sum(1 for p in LAYERS for _ in _sources(p)) > 50  # the walk saw the code


def test_only_the_top_floor_parses_command_lines():
    """Libraries take values: argparse and ``__main__`` blocks live in v2w_cli only."""
    found = []
    for package in LAYERS[:-1]:
        for path in _sources(package):
            text = path.read_text()
            if "__main__" in text or any("argparse" in names for _, names in _imported_modules(path)):
                found.append(str(path.relative_to(ROOT)))
    assert found == []
    assert any("argparse" in names for _, names in _imported_modules(ROOT / "v2w_cli" / "main.py"))


def test_deployed_policies_need_nothing_from_training():
    """A policy loads its models from v2w_policies.models; training/ is only for making them."""
    policies = [p for p in (ROOT / "v2w_policies").glob("*.py")]
    assert len(policies) >= 6
    uses = [f"{p.name}:{line} imports {n}" for p in policies for line, names in _imported_modules(p)
            for n in names if n.startswith("v2w_policies.training")]
    assert uses == [], "\n".join(uses)


def test_no_branch_on_a_benchmark_name_outside_the_descriptors():
    names = "|".join(re.escape(n) for n in benchmark_names())
    literal = rf"[\"'](?:{names})[\"']"
    # `benchmark == "libero"`, `task.benchmark != "metaworld"`, `"libero" if cfg["benchmark"] == ...`, `in ("a", "b")`
    branch = re.compile(
        rf"benchmark\W*\s*(?:==|!=|\bin\b|\bnot in\b)\s*[(\[{{]?\s*{literal}|{literal}\s*(?:==|!=)\s*\w*benchmark"
    )
    hits = []
    for package in LAYERS:
        for path in _sources(package):
            if path.name in ("descriptor.py", "benchmark.py"):
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if branch.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert hits == [], "\n".join(hits)
    assert branch.search('if benchmark == "libero":') and branch.search('e["benchmark"] == "metaworld"')


def test_every_descriptor_registers_its_env_ids_and_serves_both_regimes():
    assert benchmark_names() == ("libero", "libero-plus", "metaworld")
    ids = []
    for name in benchmark_names():
        bm = get_benchmark(name)
        assert bm.name == name and bm.suites and bm.num_trials == 50
        for regime in ("low-data", "novel"):
            env_id = bm.env_id(regime)
            assert env_id in gym.registry and env_id in bm.envs
            spec = gym.registry[env_id]
            assert spec.kwargs.get("regime", regime) == regime  # fixed by the id, else passed per episode
            assert bm.regime_env_kwargs(regime) == ({} if "regime" in spec.kwargs else {"regime": regime})
        ids += list(bm.envs)
    assert tuple(ids) == v2w_envs.ENV_IDS and len(set(ids)) == 5
    assert get_benchmark("libero").env_id("novel") == "Vid2WAM/LiberoNovel-v0"
    assert get_benchmark("libero-plus").env_id("novel") == "Vid2WAM/LiberoPlus-v0"
    assert get_benchmark("metaworld").env_id("low-data") == "Vid2WAM/MetaWorldLowData-v0"
    with pytest.raises(
        ValueError, match="Unknown benchmark 'robotwin'. Valid benchmarks: libero, libero-plus, metaworld"
    ):
        get_benchmark("robotwin")
    assert "libero" in BENCHMARKS and "robotwin" not in BENCHMARKS


def test_the_factor_list_and_the_leaderboard_columns_have_one_source():
    from leaderboards import build
    from v2w_envs.liberoplus import catalog

    plus = get_benchmark("libero-plus")
    assert plus.factors is catalog.FACTORS and len(plus.factors) == 7
    assert tuple(f for f, _ in build.PLUS_FACTORS) == plus.factors
    assert tuple(s for s, _ in build.LIBERO_SUITES) == get_benchmark("libero").suites
    mw = get_benchmark("metaworld")
    assert set(mw.task_groups.values()) <= {c for c, _ in build.METAWORLD_COLUMNS}
    # LIBERO-Plus is LIBERO's tasks: same ids, instructions and splits.
    assert plus.instruction("goal", 9) == get_benchmark("libero").instruction("goal", 9) == "turn on the stove"
    assert mw.resolve_task_ids("mt50", ["assembly-v3", "door-open-v3"]) == [0, 15]
    with pytest.raises(ValueError, match="unknown Meta-World tasks"):
        mw.resolve_task_ids("mt50", ["no-such-task"])


def test_the_readme_skeleton_adds_a_benchmark():
    """The README's "Adding a benchmark" code block, run as written (in a fresh process: it registers)."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("### Adding a benchmark"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    expected = re.search(r"# (Toy/Novel-v0 .*)", code).group(1)
    assert out.stdout.strip() == expected


def test_a_half_written_benchmark_fails_at_instantiation():
    """``task_ids`` and ``instruction`` are abstract: leaving one out is a TypeError naming it, not a
    NotImplementedError deep inside a suite."""
    from v2w_envs.benchmark import Benchmark

    class NoInstructions(Benchmark):
        name = "half"

        def task_ids(self, suite):
            return (0, 1)

    with pytest.raises(TypeError, match="abstract method.*instruction"):
        NoInstructions()
    with pytest.raises(TypeError, match="abstract method") as err:
        type("Bare", (Benchmark,), {})()
    assert "instruction" in str(err.value) and "task_ids" in str(err.value)

    class Whole(NoInstructions):
        def instruction(self, suite, task_id):
            return f"task {task_id}"

    assert Whole().task_name("main", 1) == "task 1"
