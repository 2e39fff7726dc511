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
    # `benchmark == "<name>"`, `task.benchmark != "<name>"`, `"<name>" if cfg["benchmark"] == ...`, `in ("a", "b")`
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
    first, last = benchmark_names()[0], benchmark_names()[-1]
    assert branch.search(f'if benchmark == "{first}":') and branch.search(f'e["benchmark"] == "{last}"')


def benchmark_folders() -> dict[str, str]:
    """Registered benchmark -> the ``v2w_envs`` folder its descriptor lives in (from the registry itself)."""
    out = {}
    for name in benchmark_names():
        entry = BENCHMARKS.entry(name)
        module = entry.split(":")[0] if isinstance(entry, str) else type(get_benchmark(name)).__module__
        parts = module.split(".")
        assert parts[0] == "v2w_envs" and len(parts) >= 3, (name, module)  # v2w_envs/<folder>/descriptor.py
        out[name] = parts[1]
    return out


# The generic layers: they reach a benchmark through the registry, never through its folder.
GENERIC = ("suites", "leaderboards", "v2w_envs/data", "v2w_policies")


def test_no_generic_layer_imports_a_benchmark_folder():
    folders = set(benchmark_folders().values())
    assert folders and all((ROOT / "v2w_envs" / f).is_dir() for f in folders)
    modules = re.compile(r"^v2w_envs\.(%s)(\.|:|$)" % "|".join(map(re.escape, sorted(folders))))
    found = []
    for package in GENERIC:
        for path in _sources(package):
            for line, names in _imported_modules(path):
                found += [f"{path.relative_to(ROOT)}:{line} imports {n}" for n in names if modules.match(n)]
            for node in ast.walk(ast.parse(path.read_text())):  # lazy "module:attr" / importlib strings
                if isinstance(node, ast.Constant) and isinstance(node.value, str) and modules.match(node.value):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} names {node.value}")
    assert found == [], "\n".join(found)
    assert modules.match("v2w_envs.%s.descriptor" % sorted(folders)[0])  # the rule can fail


def test_every_descriptor_registers_its_env_ids_and_serves_both_regimes():
    ids = []
    for name in benchmark_names():
        bm = get_benchmark(name)
        assert bm.name == name and bm.suites and bm.num_trials >= 1
        for regime in ("low-data", "novel"):
            env_id = bm.env_id(regime)
            assert env_id in gym.registry and env_id in bm.envs
            spec = gym.registry[env_id]
            assert spec.kwargs.get("regime", regime) == regime  # fixed by the id, else passed per episode
            assert bm.regime_env_kwargs(regime) == ({} if "regime" in spec.kwargs else {"regime": regime})
        ids += list(bm.envs)
    assert tuple(ids) == v2w_envs.ENV_IDS and len(set(ids)) == len(ids)
    with pytest.raises(ValueError, match=f"Unknown benchmark 'robotwin'. Valid benchmarks: "
                                         f"{re.escape(', '.join(benchmark_names()))}"):
        get_benchmark("robotwin")
    assert "robotwin" not in BENCHMARKS and all(n in BENCHMARKS for n in benchmark_names())


def test_every_benchmark_declares_its_leaderboard_tables():
    """Each benchmark's tables have unique ids and column keys, their columns select rows, and the
    leaderboard's table list is the registered benchmarks' (plus the generic ones)."""
    from leaderboards import build

    ids = []
    for name in benchmark_names():
        bm = get_benchmark(name)
        specs = bm.leaderboard_tables()
        assert specs and bm.leaderboard_table in bm.table_ids
        for spec in specs:
            keys = [c.key for c in spec.columns]
            assert len(keys) == len(set(keys)) and sum(c.total for c in spec.columns) <= 1, spec.id
            assert all(c.total or callable(c.select) for c in spec.columns), spec.id
            assert spec.sections in ("regime", "split", "")
            assert spec.episodes in ("all", "not-withheld-only", "withheld")
        ids += list(bm.table_ids)
    assert sorted(build.table_ids()) == sorted([*ids, *build.GENERIC_TABLES])


def test_the_readme_skeleton_adds_a_benchmark():
    """The docs' "Adding a benchmark" code block, run as written (in a fresh process: it registers)."""
    section = (ROOT / "docs" / "adding-a-benchmark.md").read_text()
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    expected = re.findall(r"^# (Toy/Novel-v0 .*|\| .*)$", code, re.M)
    assert len(expected) == 2 and out.stdout.strip().splitlines() == expected  # its table row is in the leaderboard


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


def test_the_study_scripts_import_the_installed_packages():
    """``benchmarks/`` runs against the installed package (``pip install -e .``, run.sh): no script edits
    ``sys.path`` to reach the checkout."""
    found = [f"{p.relative_to(ROOT)}:{node.lineno}" for p in sorted((ROOT / "benchmarks").glob("*.py"))
             for node in ast.walk(ast.parse(p.read_text()))
             if isinstance(node, ast.Attribute) and node.attr == "path" and getattr(node.value, "id", "") == "sys"]
    assert found == [], "\n".join(found)
    assert len(list((ROOT / "benchmarks").glob("*.py"))) >= 10


def test_every_test_file_keeps_a_test_in_the_quick_tier():
    """``bash run.sh quick`` (``-m "not slow"``) leaves out the slow tests, never a whole test file."""
    def slow(fn) -> bool:
        return any("slow" in ast.unparse(d) for d in fn.decorator_list)

    only_slow = []
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        tree = ast.parse(path.read_text())
        if any(isinstance(n, ast.Assign) and "pytestmark" in ast.unparse(n.targets[0]) and "slow" in ast.unparse(n)
               for n in tree.body):
            only_slow.append(path.name)
            continue
        tests = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.startswith("test")]
        if tests and all(slow(t) for t in tests):
            only_slow.append(path.name)
    # Every test of the core install needs its venv (a 73 s build), and the GPU check's one test is an end-to-end
    # run of benchmarks/gpu_check.py (not a package module): the full suite runs them.
    assert only_slow == ["test_core_install.py", "test_gpu_check.py"]
