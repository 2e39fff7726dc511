"""The leaderboard is a web page: a headless Chromium loads it, and every link, image and video on it
resolves (no broken image, no missing video, no dead relative link).

Runs on the committed board (``leaderboards/tables/index.html``) and on a board built here from a database
whose episodes recorded a real MP4. Chromium is Debian's ``chromium`` package (run.sh installs it).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

# A probe page: loads the board in an iframe, then checks what the board refers to from inside it.
PROBE = """<!doctype html><html><body><pre id=out>pending</pre>
<iframe id=f src="%(page)s" style="width:1200px;height:800px"></iframe>
<script>
function probe(url) {
  return new Promise(done => {
    const x = new XMLHttpRequest();
    x.onload = () => done(x.response && x.response.byteLength > 0);
    x.onerror = () => done(false);
    x.open("GET", url); x.responseType = "arraybuffer"; x.send();
  });
}
document.getElementById("f").onload = async () => {
  const doc = document.getElementById("f").contentDocument;
  const result = {title: doc.title, images: [], videos: [], links: []};
  for (const img of doc.images) {
    if (!img.complete) await new Promise(r => { img.onload = img.onerror = r; });
    result.images.push([img.getAttribute("src"), img.naturalWidth]);
  }
  for (const v of doc.querySelectorAll("video")) {
    if (v.readyState < 1 && !v.error) await new Promise(r => { v.onloadedmetadata = v.onerror = r; v.load(); });
    result.videos.push([v.getAttribute("src"), v.readyState, v.error ? v.error.code : 0, v.videoWidth]);
  }
  for (const a of doc.querySelectorAll("a[href]")) {
    const href = a.getAttribute("href");
    if (href.startsWith("#")) { result.links.push([href, !!doc.getElementById(href.slice(1))]); continue; }
    if (/^[a-z]+:/.test(href)) continue;  // outside links are not followed offline
    result.links.push([href, await probe(new URL(href, doc.baseURI).href)]);
  }
  document.getElementById("out").textContent = "RESULT" + JSON.stringify(result) + "END";
};
</script></body></html>"""


def _chromium() -> str | None:
    return next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)


def load_in_browser(page: Path, tmp_path: Path) -> dict:
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium on PATH (run.sh installs Debian's chromium)")
    probe = page.parent / f".probe-{os.getpid()}.html"
    probe.write_text(PROBE % {"page": page.name})
    try:
        out = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files",
                              "--autoplay-policy=no-user-gesture-required", f"--user-data-dir={tmp_path / 'profile'}",
                              "--virtual-time-budget=20000", "--dump-dom", probe.as_uri()],
                             capture_output=True, text=True, timeout=180)
    finally:
        probe.unlink()
    m = re.search(r"RESULT(.*?)END", out.stdout, re.S)
    assert m, f"the page did not finish loading: {out.stdout[-2000:]} {out.stderr[-2000:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def _assert_nothing_broken(result: dict, *, images: bool = True, videos: int = 0):
    broken_images = [src for src, width in result["images"] if not width]
    assert (result["images"] or not images) and not broken_images, broken_images
    dead = [href for href, ok in result["links"] if not ok]
    assert not dead, dead
    assert len(result["videos"]) >= videos
    bad_videos = [v for v in result["videos"] if v[1] < 1 or v[2] or not v[3]]
    assert not bad_videos, bad_videos


def test_the_committed_board_has_no_broken_link_or_image(tmp_path):
    board = tmp_path / "board"
    shutil.copytree(REPO / "leaderboards", board, ignore=shutil.ignore_patterns("*.db", "*.py", "__pycache__"))
    for page in ("index.html", "runs.html"):  # the pages in tables/, their images in figures/
        result = load_in_browser(board / "tables" / page, tmp_path)
        assert result["title"].startswith("Vid2WAM leaderboard")
        _assert_nothing_broken(result, images=page == "index.html")
        assert len(result["links"]) >= (10 if page == "index.html" else 1)
    index = (board / "tables" / "index.html").read_text()
    assert "runs.html" in index and "id='summary'" not in index  # the run-by-run dump has its own page


def test_a_built_board_links_its_episode_videos(tmp_path, monkeypatch):
    from suites import db as results_db
    from suites.video import write_video
    from v2w_cli.main import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "videos").mkdir()
    conn = results_db.connect(tmp_path / "results.db")
    rng = np.random.default_rng(0)
    for trial in range(2):
        video = tmp_path / "videos" / f"goal_9_trial{trial}.mp4"
        write_video(video, [rng.integers(0, 255, (64, 64, 3), dtype=np.uint8) for _ in range(8)])
        results_db.insert_episode(conn, {
            "suite": "smoke", "policy": "mine", "checkpoint_hash": "src-0123456789abcdef", "benchmark": "libero",
            "task_suite": "goal", "task_key": "goal/9", "task_id": 9, "task_name": "turn on the stove",
            "trial": trial, "factor": "", "variant": -1, "seed": 7, "regime": "low-data", "split": "",
            "is_novel": 0, "policy_name": "mine", "success": trial, "steps": 8, "wall_time_s": 1.0, "run_id": "r",
            "started_at": 0.0, "finished_at": 1.0, "video": f"videos/{video.name}"})
    conn.close()
    assert main(["leaderboard", "--db", "results.db", "--out", "board", "--print", "none"]) == 0
    page = (tmp_path / "board" / "tables" / "index.html").read_text()
    assert page.count("<video ") == 2 and "../../videos/goal_9_trial1.mp4" in page
    _assert_nothing_broken(load_in_browser(tmp_path / "board" / "tables" / "index.html", tmp_path), videos=2)


def test_figures_stay_readable_with_many_rows(tmp_path):
    """At most 8 series a panel, empty columns dropped, one colour per model in every figure."""
    from leaderboards import build as lb

    columns = [("easy", "Easy"), ("hard", "Hard"), ("novel", "Novel")]
    t = lb.Table("metaworld", "Meta-World", "", ["Regime", "Model", "Suite"], columns)
    for i in range(20):
        family = ("vid2wam", "fastwam", "no-adapter")[i % 3]
        cells = {"easy": lb.Rate(i % 4, 10), "novel": lb.Rate(0, 10)}
        t.rows.append(lb.Row(["novel", f"{family}@rung{i}", "s"], cells))
    panels = lb.figure_panels(t)
    assert len(panels) == 3 and all(len(rows) <= lb.MAX_SERIES for _, rows, _ in panels)
    assert sum(len(rows) for _, rows, _ in panels) == 20
    assert all([k for k, _ in cols] == ["easy", "novel"] for _, _, cols in panels)  # "hard" has no value
    names = [lb._series_name(t, r) for _, rows, _ in panels for r in rows]
    assert [lb._family(n) for n in names] == sorted(lb._family(n) for n in names)  # a family stays together
    colours = lb.series_colours([t])
    for _, rows, _ in panels:  # distinct within a panel
        shown = [colours[lb._series_name(t, r).split(" [")[0]] for r in rows]
        assert len(set(shown)) == len(shown)
    other = lb.Table("libero", "LIBERO", "", ["Regime", "Model", "Suite"], columns, rows=t.rows[:3])
    assert lb.series_colours([t, other]) == colours  # the same in every figure
    assert lb.plot_table(t, tmp_path / "m.png", colours) and (tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"
    # Two suites (the quickstart's 5 trials, a study's 10) never share a panel; the paper's rows lead the first
    t.rows[5].labels[2] = t.rows[11].labels[2] = "quickstart"
    t.rows.insert(0, lb.Row(["novel", "Vid2WAM (paper)", "paper"], {"easy": lb.Ref(50.0)}, reference=True))
    panels = lb.figure_panels(t)
    protocols = [{lb._protocol(t, r) for r in rows} - {""} for _, rows, _ in panels]
    assert all(len(p) == 1 for p in protocols) and {"quickstart"} in protocols
    assert panels[0][1][0].reference and sum(r.reference for _, rows, _ in panels for r in rows) == 1
    assert sum(len(rows) for _, rows, _ in panels) == 21 and all(len(rows) <= lb.MAX_SERIES for _, rows, _ in panels)


def test_a_figure_keeps_its_legend_beside_the_bars_and_shows_zero_bars():
    """The legend has a column of its own (no overlap with the bars, however long the labels), a 0% bar is
    a visible stub labelled 0, a value sits above its whisker, and a protocol shared by a panel's rows is
    named once in its title, not in every legend entry."""
    from leaderboards import build as lb

    columns = [("easy", "Easy"), ("novel", "Novel")]
    t = lb.Table("metaworld", "Meta-World", "", ["Regime", "Model", "Suite"], columns)
    long = "vid2wam@learned/120f+agentview-idm[text tokens,2000 steps,video 256 wide] @1f6a5031"
    t.rows.append(lb.Row(["novel", long, "metaworld-novel-pretrained"],
                         {"easy": lb.Rate(6, 10), "novel": lb.Rate(0, 10)}))
    t.rows.append(lb.Row(["novel", "fastwam @c70a6cd7", "metaworld-novel-pretrained"],
                         {"easy": lb.Rate(3, 10), "novel": lb.Rate(1, 10)}))
    fig = lb.table_figure(t)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    bars, side = fig.axes  # one panel: its bars, its legend column
    legend = side.get_legend()
    assert sorted(x.get_text() for x in legend.get_texts()) == ["fastwam @c70a6cd7", long]  # no [protocol]
    assert "metaworld-novel-pretrained" in bars.get_title()
    box, lbox = bars.get_window_extent(renderer), legend.get_window_extent(renderer)
    assert lbox.x0 >= box.x1 and lbox.x1 <= fig.bbox.x1 + 1  # beside the bars, inside the figure
    assert box.width / fig.dpi >= 4.0  # the bars keep their width whatever the labels' length
    heights = {round(b.get_x() + b.get_width() / 2, 3): b.get_height() for b in bars.patches}
    assert min(heights.values()) == lb.STUB  # the 0/10 bar: a stub, not nothing
    texts = {x.get_text(): x.get_position() for x in bars.texts}
    assert "0" in texts and texts["60"][1] > 0.6 + (lb.Rate(6, 10).ci[1] - 0.6)  # above the whisker's top
    import matplotlib.pyplot as plt

    plt.close(fig)
    paper = lb.Table("libero", "LIBERO", "", ["Regime", "Model", "Suite"], columns,
                     rows=[lb.Row(["novel", "Vid2WAM (paper)", "paper"], {"easy": lb.Ref(2.0)}, reference=True)])
    fig = lb.table_figure(paper)
    assert "the paper's numbers only" in fig.axes[0].get_title()
    plt.close(fig)


def test_ablations_hold_only_the_students_and_latency_names_its_machines():
    from leaderboards import build as lb
    from test_leaderboard import _row

    eps = [_row("smoke", "libero", "mine", "goal", 9, 0, 1, act=(2, 0.01)),
           {**_row("libero-lowdata", "libero", "no-adapter@oracle", "goal", 1, 0, 1), "policy_name": "vid2wam"}]
    eps[0]["worker"] = "hostA:123"
    tables = {t.id: t for t in lb.build_tables(eps, lb.load_reference())}
    ablation = {r.labels[0] for r in tables["ablation"].rows if not r.reference}
    assert ablation == {"no-adapter@oracle"}  # the plain plugin policy is in the LIBERO table only
    assert "mine" in {r.labels[1] for r in tables["libero"].rows}
    latency = tables["latency"]
    assert "RTX 4090" in latency.caption and "Device column" in latency.caption
    (mine,) = [r for r in latency.rows if r.labels[0] == "mine"]
    assert mine.cells["device"] == "eval workers (hostA)"
