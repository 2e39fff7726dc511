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


SYS_PATH_EDITS = {"insert", "append", "extend", "remove", "pop", "clear", "__setitem__", "__iadd__"}
# Calls that reach an attribute by a string: ``getattr(obj, "_x")``, ``timer.patch(name, obj, "_x")``,
# ``monkeypatch.setattr(obj, "_x", f)``, ``mock.patch.object(obj, "_x")``, ``mock.patch("m._x")``.
BY_NAME_BUILTINS = {"getattr", "setattr", "delattr", "hasattr"}
BY_NAME_METHODS = {"patch", "setattr", "delattr", "object", "wrap_method"}


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))  # dunders are public


def script_violations(source: str, where: str = "<script>") -> list[str]:
    """What a ``benchmarks/`` script must not do: edit ``sys.path`` (call a mutating method, assign, or
    ``site.addsitedir``), import a private name (``from m import _x``, ``import m._x``), read a private
    attribute of anything but its own ``self`` / ``cls`` (``module._x``, ``sibling(...)._x``, ``obj._x``), or
    name one in a string to ``getattr``/``setattr``-style and patch-style calls (``patch(obj, "_x")``)."""
    tree = ast.parse(source, where)
    sys_names, path_names = {"sys"}, set()
    for node in ast.walk(tree):  # what `sys` and `sys.path` are called in this file
        if isinstance(node, ast.Import):
            sys_names |= {a.asname or a.name for a in node.names if a.name == "sys"}
        elif isinstance(node, ast.ImportFrom) and node.module == "sys":
            path_names |= {a.asname or a.name for a in node.names if a.name == "path"}

    def is_sys_path(node) -> bool:
        if isinstance(node, ast.Subscript):
            return is_sys_path(node.value)
        return (isinstance(node, ast.Attribute) and node.attr == "path" and isinstance(node.value, ast.Name)
                and node.value.id in sys_names) or (isinstance(node, ast.Name) and node.id in path_names)

    found = []
    for node in ast.walk(tree):
        line = f"{where}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Attribute) and is_sys_path(node.value):
            path_names |= {t.id for t in node.targets if isinstance(t, ast.Name)}  # p = sys.path; p.insert(...)
        if isinstance(node, ast.Call) and (
                (isinstance(node.func, ast.Name) and node.func.id in BY_NAME_BUILTINS)
                or (isinstance(node.func, ast.Attribute) and node.func.attr in BY_NAME_METHODS)):
            args = node.args[1:2] if isinstance(node.func, ast.Name) else node.args  # getattr(obj, NAME, ...)
            named = [a.value for a in args if isinstance(a, ast.Constant) and isinstance(a.value, str)]
            found += [f"{line} names a private attribute in a string: {ast.unparse(node)}" for text in named
                      if any(_private(part) for part in text.split("."))]
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr in SYS_PATH_EDITS and is_sys_path(node.func.value):
                found.append(f"{line} edits sys.path: {ast.unparse(node)}")
            elif node.func.attr == "addsitedir":
                found.append(f"{line} edits sys.path: {ast.unparse(node)}")
        elif isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            found += [f"{line} edits sys.path: {ast.unparse(t)} = ..." for t in targets if is_sys_path(t)]
        elif isinstance(node, ast.ImportFrom):
            parts = (node.module or "").split(".")
            found += [f"{line} imports a private name: from {node.module} import {a.name}" for a in node.names
                      if _private(a.name)]
            if any(_private(p) for p in parts):
                found.append(f"{line} imports a private module: {node.module}")
        elif isinstance(node, ast.Import):
            found += [f"{line} imports a private module: {a.name}" for a in node.names
                      if any(_private(p) for p in a.name.split("."))]
        elif isinstance(node, ast.Attribute) and _private(node.attr):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                found.append(f"{line} uses a private name of another object: {ast.unparse(node)}")
    return sorted(set(found))


def test_the_study_scripts_use_only_public_names():
    """``benchmarks/`` reaches the packages through their public API: no ``sys.path`` edit, no private
    import, no ``x._name`` of another module or object (a benchmark needing one gets a public accessor)."""
    scripts = sorted((ROOT / "benchmarks").glob("*.py"))
    found = [v for p in scripts for v in script_violations(p.read_text(), str(p.relative_to(ROOT)))]
    assert found == [], "\n".join(found)
    assert len(scripts) >= 10
    bad = {  # each kind is caught (the rule can fail)
        "import sys\nsys.path.insert(0, 'x')": "edits sys.path",
        "import sys as s\ns.path.append('x')": "edits sys.path",
        "import sys\nsys.path = ['x']": "edits sys.path",
        "import sys\nsys.path[:0] = ['x']": "edits sys.path",
        "import sys\nsys.path += ['x']": "edits sys.path",
        "from sys import path\npath.insert(0, 'x')": "edits sys.path",
        "import site\nsite.addsitedir('x')": "edits sys.path",
        "from latency import _fresh_checkpoints": "imports a private name",
        "from mujoco import _functions": "imports a private name",
        "import mujoco._render": "imports a private module",
        "import latency\nlatency._fresh_checkpoints()": "private name of another object",
        "sibling('latency')._fresh_checkpoints": "private name of another object",
        "sim = Teacher()\nsim._env(0)": "private name of another object",
        "timer.patch('controller', domain, '_pre_action')": "private attribute in a string",
        "getattr(env, '_render_camera')": "private attribute in a string",
        "setattr(env, '_x', 1)": "private attribute in a string",
        "monkeypatch.setattr(env, '_x', f)": "private attribute in a string",
        "mock.patch('v2w_envs.libero.env._helper')": "private attribute in a string",
    }
    for source, kind in bad.items():
        assert any(kind in v for v in script_violations(source)), source
    ok = ("import sys\nprint(sys.path[0], mujoco.__version__)\n"
          "class T:\n    def f(self):\n        return self._x, self.__class__\n"
          "getattr(mujoco, 'mj_step')\ntimer.patch(piece, owner, method)\nsetattr(o, 'label', '_a value')")
    assert script_violations(ok) == []


# The board's folder: code and its hand-written inputs at the top, every generated file below.
BOARD = ROOT / "leaderboards"
# Hand-written inputs at the top: these, *.py and the expert scripts' *_causes.md notes (board_notes.md: `--notes`)
BOARD_INPUTS = {"reference.yaml", "REPRODUCTION.md", "board_notes.md"}
BOARD_FOLDERS = {"tables": {".md", ".csv", ".tex", ".json", ".html"}, "figures": {".png"}, "databases": {".db"}}


def board_misplaced(board: Path) -> list[str]:
    """Files of ``board`` outside the layout (:mod:`leaderboards`' docstring): at the top only code and inputs,
    in ``tables/`` only tables and pages, in ``figures/`` only images, in ``databases/`` only databases."""
    found = []
    for p in sorted(board.iterdir()):
        if p.is_dir():
            if p.name not in (*BOARD_FOLDERS, "__pycache__"):
                found.append(f"{p.name}/: not one of {', '.join(sorted(BOARD_FOLDERS))}")
        elif not (p.suffix == ".py" or p.name in BOARD_INPUTS or p.name.endswith("_causes.md")):
            found.append(f"{p.name}: a generated file at the top (belongs in tables/ or figures/)")
    for folder, suffixes in BOARD_FOLDERS.items():
        found += [f"{p.relative_to(board)}: not a {'/'.join(sorted(suffixes))} file"
                  for p in sorted((board / folder).rglob("*")) if p.is_file() and p.suffix not in suffixes]
    return found


def test_the_board_keeps_generated_files_apart_from_its_code(tmp_path):
    assert board_misplaced(BOARD) == []
    assert len(list((BOARD / "tables").glob("*.md"))) > 20 and list((BOARD / "figures").glob("*.png"))
    assert list((BOARD / "databases").glob("*.db"))
    # the rule can fail: a page written at the top, an image among the tables
    fake = tmp_path / "leaderboards"
    for folder in BOARD_FOLDERS:
        (fake / folder).mkdir(parents=True)
    (fake / "build.py").write_text("")
    (fake / "index.html").write_text("")
    (fake / "tables" / "libero.png").write_text("")
    assert board_misplaced(fake) == ["index.html: a generated file at the top (belongs in tables/ or figures/)",
                                     "tables/libero.png: not a .csv/.html/.json/.md/.tex file"]


def test_the_board_files_link_to_files_that_exist():
    """The pages' and tables' relative links (``<img src>``, ``<a href>``, ``![](...)``) resolve from where
    each file is (the pages in tables/ reach the figures as ../figures/)."""
    links, dead = 0, []
    for p in sorted((BOARD / "tables").iterdir()):
        text = p.read_text() if p.suffix in (".md", ".html") else ""
        targets = re.findall(r"(?:src|href)='([^'#][^']*)'", text) + re.findall(r"!?\[[^\]]*\]\(([^)#\s]+)\)", text)
        for target in targets:
            if re.match(r"[a-z]+:", target):  # http:, mailto:
                continue
            links += 1
            if not (p.parent / target).is_file():
                dead.append(f"{p.relative_to(ROOT)} -> {target}")
    assert dead == [], "\n".join(dead)
    assert links >= 10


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
