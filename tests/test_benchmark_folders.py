"""A benchmark is one folder plus one registration line: the proof for FrankaKitchen and LIBERO-PRO.

Every Python module of the package (and the scripts in ``benchmarks/``) is tokenised, comments
dropped; a module *names* a benchmark when its code or strings hold one of the benchmark's
markers (its folder's import path, its gym ids, its env/expert class names, its registry key).
The modules that do must all sit in the benchmark's folder, except the one registration line in
``v2w_envs/benchmark.py``; the tests are not scanned.
"""

import io
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("v2w_envs", "v2w_policies", "suites", "leaderboards", "v2w_cli", "benchmarks")
REGISTRY = "v2w_envs/benchmark.py"

MARKERS = {
    "kitchen": ("v2w_envs/kitchen", re.compile(
        r"v2w_envs[./]kitchen|Kitchen(LowData|Novel|Env|Expert|Benchmark)|gymnasium_robotics|FrankaKitchen"
        r"|^[\"']kitchen[\"']$|\bKITCHEN\b")),
    "libero-pro": ("v2w_envs/liberopro", re.compile(
        r"v2w_envs[./]liberopro|LiberoPro|LIBERO-PRO|LIBERO_PRO|^[\"']libero-pro[\"']$")),
}


def _code_tokens(path: Path):
    """(line number, text) of every non-comment token of a module."""
    src = path.read_text()
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type in (tokenize.NAME, tokenize.STRING, tokenize.OP, getattr(tokenize, "FSTRING_MIDDLE", -1)):
            yield tok.start[0], tok.string


def modules_naming(benchmark: str) -> dict[str, list[int]]:
    """``{module path: [line numbers]}`` of the scanned modules that name ``benchmark``."""
    _, pattern = MARKERS[benchmark]
    found: dict[str, list[int]] = {}
    for top in SCANNED:
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            tokens = list(_code_tokens(path))
            joined: dict[int, str] = {}  # each line's tokens without spaces: "v2w_envs.kitchen" from 3 tokens
            for line, text in tokens:
                joined[line] = joined.get(line, "") + text
            lines = sorted({line for line, text in tokens if pattern.search(text)}
                           | {line for line, text in joined.items() if pattern.search(text)})
            if lines:
                found[rel] = lines
    return found


@pytest.mark.parametrize("benchmark", sorted(MARKERS))
def test_only_its_folder_and_the_registration_line_name_the_benchmark(benchmark):
    folder, _ = MARKERS[benchmark]
    found = modules_naming(benchmark)
    inside = {m for m in found if m.startswith(folder + "/")}
    assert {f"{folder}/descriptor.py", f"{folder}/env.py"} <= inside  # the scan does see the folder
    outside = {m: lines for m, lines in found.items() if m not in inside}
    registry_lines = outside.pop(REGISTRY, [])
    assert not outside, f"modules outside {folder}/ name {benchmark}: {outside}"
    assert len(registry_lines) == 1, f"{REGISTRY} names {benchmark} on lines {registry_lines}; expected one"
    line = (ROOT / REGISTRY).read_text().splitlines()[registry_lines[0] - 1]
    assert re.fullmatch(rf'\s*"{benchmark}": "{folder.replace("/", ".")}\.descriptor:\w+",', line), line


def test_the_scan_finds_a_planted_name(tmp_path, monkeypatch):
    """The scan is no empty check: a module outside the folder that imports the benchmark is reported."""
    planted = ROOT / "suites" / "_planted_kitchen_probe.py"
    planted.write_text("# v2w_envs.kitchen in a comment does not count\nfrom v2w_envs.kitchen import tasks\n")
    try:
        found = modules_naming("kitchen")
        assert found.get("suites/_planted_kitchen_probe.py") == [2]
    finally:
        planted.unlink()
