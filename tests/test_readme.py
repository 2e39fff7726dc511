"""The README and the documentation site, executed as a new user would follow them.

Every fenced ``bash`` and ``python`` block of README.md and of every page of the
docs site (``mkdocs.yml``'s nav, in its order) runs, in order, in one scratch
directory outside the repository, with ``v2w`` on PATH (a shim equal to
the installed console script) and the repository importable (as after
``pip install -e .``):

- a ``python`` block whose first line is ``# NAME.py`` is a file the reader
  saves: it is written to the scratch directory, not run;
- the other ``python`` blocks run one after another in one interpreter (later
  blocks use names of earlier ones, as in a REPL); an expression line whose
  comment starts with a literal (``# True``, ``# 'pick up ...'``) must evaluate
  to that literal;
- each ``bash`` block runs under ``bash -e``.

Blocks or lines that must not run here carry a visible marker in the README
itself: ``# not run in CI: REASON`` as a block's first line skips the block, and
a trailing ``# not run in CI: REASON`` skips one line. Every such marker must
give a reason. Sizes are cut down by :data:`SMALL` (each substitution must
match, so a README edit that drops a command fails here instead of silently
running less).
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MARKER = "# not run in CI:"

# (README text, what runs instead): fewer demos, training steps and pixels; 2 eval workers
# for the plugin example (the "works with 2 workers").
SMALL = [
    ("image_size=224", "image_size=64"),
    ("--demos-per-task 10 --out data/libero",
     "--demos-per-task 1 --max-trials 5 --image-size 64 --workers 2 --out data/libero"),
    ("--demos-per-task 10 --out data/metaworld", "--demos-per-task 1 --image-size 64 --out data/metaworld"),
    ("v2w plus sheet --out plus_sheet.png", "v2w plus sheet --out plus_sheet.png --suite goal --size 48"),
    ("v2w train idm     $D", "v2w train idm $D --set idm.train.steps=4 --set idm.train.save_every=4"),
    ("v2w train teacher $D", "v2w train teacher $D --set teacher.train.steps=4 --set teacher.train.save_every=4"),
    ("v2w distill       $D", "v2w distill $D --limit 2 --quality-rollouts 0"),
    ("v2w train student $D --variant fastwam",
     "v2w train student $D --set student.train.steps=4 --set student.train.save_every=4 --variant fastwam"),
    ("v2w train student $D --variant vid2wam",
     "v2w train student $D --set student.train.steps=4 --set student.train.save_every=4 --variant vid2wam"),
    ("--play-cache runs/play.npz --out", "--play-cache runs/play.npz --set idm.train.steps=4 --set "
                                          "idm.train.save_every=4 --out"),
    ("v2w eval smoke --plugin my_policy.py --policy mine",
     "v2w eval smoke --plugin my_policy.py --policy mine --workers 2"),
]


def pages() -> list[Path]:
    """README.md, then the docs site's pages in the order of mkdocs.yml's nav."""
    import yaml

    def walk(nav):
        for item in nav:
            value = next(iter(item.values())) if isinstance(item, dict) else item
            if isinstance(value, list):
                yield from walk(value)
            else:
                yield value

    config = yaml.safe_load((REPO / "mkdocs.yml").read_text())
    return [README] + [REPO / config.get("docs_dir", "docs") / page for page in walk(config["nav"])]


def blocks(text: str) -> list[tuple[str, str, int]]:
    """(language, code, line number) of every fenced block."""
    out = []
    for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M):
        out.append((m.group(1), m.group(2), text[: m.start()].count("\n") + 1))
    return out


def runnable(code: str) -> str | None:
    """The block without its marked lines; None when the whole block is marked."""
    lines = code.splitlines()
    first = next((line for line in lines if line.strip()), "")
    if first.strip().startswith(MARKER):
        assert first.strip()[len(MARKER):].strip(), f"marker without a reason: {first!r}"
        return None
    kept = []
    for line in lines:
        if MARKER in line:
            assert line.split(MARKER, 1)[1].strip(), f"marker without a reason: {line!r}"
            continue
        kept.append(line)
    return "\n".join(kept) + "\n"


def literal_checks(code: str) -> str:
    """``expr  # 'value' ...`` -> ``assert (expr) == 'value'`` (only where the comment starts with a literal)."""
    out = []
    for line in code.splitlines():
        m = re.match(r"^(\S[^#]*?)\s+#\s*('[^']*'|True|False)(?=[\s:,.]|$)", line)
        if m and "=" not in m.group(1).replace("==", ""):
            expr, value = m.group(1).strip(), m.group(2)
            try:
                ast.parse(expr, mode="eval")
            except SyntaxError:
                out.append(line)
                continue
            out.append(f"assert ({expr}) == {value}, ({expr!r}, {expr})")
        else:
            out.append(line)
    return "\n".join(out) + "\n"


def small(text: str) -> str:
    for readme, instead in SMALL:
        assert readme in text, f"README/docs no longer contain {readme!r}: update tests/test_readme.py SMALL"
        text = text.replace(readme, instead)
    return text


def small_pages(texts: dict[str, str]) -> dict[str, str]:
    """:func:`small` over several pages: each substitution must match on at least one of them."""
    for readme, instead in SMALL:
        assert any(readme in t for t in texts.values()), (
            f"README/docs no longer contain {readme!r}: update tests/test_readme.py SMALL")
        texts = {name: t.replace(readme, instead) for name, t in texts.items()}
    return texts


def test_extractor_reads_markers_and_literals():
    code = "# not run in CI: needs a GPU\npython x.py\n"
    assert runnable(code) is None
    assert runnable("a  # not run in CI: slow\nb\n") == "b\n"
    with pytest.raises(AssertionError, match="without a reason"):
        runnable("# not run in CI:\nx\n")
    assert literal_checks("env.flag   # True: because\n").startswith("assert (env.flag) == True")
    assert literal_checks("obs, info = env.reset()   # 'x'\n") == "obs, info = env.reset()   # 'x'\n"
    found = blocks("text\n```bash\nv2w eval\n```\n```python\nx = 1\n```\n")
    assert [(lang, code) for lang, code, _ in found] == [("bash", "v2w eval\n"), ("python", "x = 1\n")]


@pytest.mark.slow
def test_readme_runs_as_written(tmp_path_factory):
    scratch = tmp_path_factory.mktemp("readme-user")
    assert REPO not in scratch.parents
    bindir = scratch / ".bin"
    bindir.mkdir()
    shim = bindir / "v2w"  # what `pip install` writes for [project.scripts] v2w = "v2w_cli.main:main"
    shim.write_text(f"#!{sys.executable}\nimport sys\nfrom v2w_cli.main import main\n"
                    "if __name__ == '__main__':\n    sys.exit(main())\n")
    shim.chmod(0o755)
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(bindir), str(Path(sys.executable).parent), env.get("PATH", "")])
    env["PYTHONPATH"] = str(REPO)
    env.setdefault("MUJOCO_GL", "egl")

    texts = small_pages({page.relative_to(REPO).as_posix(): page.read_text() for page in pages()})
    python_blocks, bash_blocks = [], []
    found = [(lang, code, f"{name}:{line}") for name, text in texts.items() for lang, code, line in blocks(text)]
    for lang, code, line in found:
        code = runnable(code) if lang in ("bash", "python") else None
        if code is None:
            continue
        first = code.strip().splitlines()[0]
        if lang == "python" and re.fullmatch(r"#\s*[\w.-]+\.py", first):
            (scratch / first.lstrip("#").strip()).write_text(code)  # a file the reader saves
        elif lang == "python":
            python_blocks.append((line, code))
        else:
            bash_blocks.append((line, code))

    def start(cmd):
        return subprocess.Popen(cmd, cwd=scratch, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def finish(proc, line, code):
        try:
            stdout, stderr = proc.communicate(timeout=1500)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
        assert proc.returncode == 0, (
            f"block at {line} failed:\n{code}\n{stdout[-3000:]}\n{stderr[-3000:]}")

    # The python blocks build on each other (a session the reader keeps open): one interpreter. It
    # reads and writes nothing the bash blocks touch, so it runs beside them (2 cores).
    script = "".join(f"print('block at {line}', flush=True)\n" + literal_checks(code)
                     for line, code in python_blocks)
    (scratch / "readme_session.py").write_text(script)
    session = start([sys.executable, "readme_session.py"])
    try:
        for line, code in bash_blocks:
            finish(start(["bash", "-e", "-c", code]), line, code)
    finally:
        finish(session, [line for line, _ in python_blocks], script)
    ran = [line for line, _ in python_blocks + bash_blocks]
    assert len(ran) >= 8, ran
    # What the README promises these commands leave behind.
    assert (scratch / "results.db").exists() and (scratch / "leaderboards" / "tables" / "index.html").exists()
    assert (scratch / "plus_sheet.png").exists()
    assert list((scratch / "data" / "metaworld").glob("*.hdf5"))
    assert (scratch / "runs" / "vid2wam" / "wam_config.json").exists()
