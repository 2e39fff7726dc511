"""The teacher quality board's bars and tables, from rows with known values (benchmarks/teacher_quality.py,
rendered by leaderboards/study_tables.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import teacher_quality as board  # noqa: E402

from leaderboards.study_tables import named_spec, teacher_quality_bars, teacher_quality_report  # noqa: E402

ARGS = {"data": "d", "idm": ["tiny=i"], "teacher": ["A=a"], "rollouts": 20, "frames": 48, "trial_start": 20,
        "benchmark": "metaworld", "suite": "mt50", "regime": "novel", "split": "siblings", "tasks": "4,18"}
META = {"machine": "x86_64 CPU, 2 cores, no GPU", "date": "2026-01-01", "minutes": 3}


def render(rows):
    return teacher_quality_report({"rows": rows, "args": ARGS, "meta": META}).to_markdown()


def row(teacher, group, idm, mse, copy, l1, blind, checkpoint="ckpt"):
    return {"teacher": teacher, "checkpoint": checkpoint, "idm": idm, "group": group, "n": 20,
            "teacher_mse": mse, "copy_first_mse": copy, "mean_future_mse": 0.01, "idm_l1": l1,
            "task_step_mean_l1": blind}


def rows_for(teacher, seen_mse, withheld_mse, l1_tiny, l1_broad):
    return [row(teacher, "seen", "tiny", seen_mse, 0.08, 0.3, 0.1),
            row(teacher, "withheld", "tiny", withheld_mse, 0.08, l1_tiny, 0.34),
            row(teacher, "seen", "broad", seen_mse, 0.08, 0.2, 0.1),
            row(teacher, "withheld", "broad", withheld_mse, 0.08, l1_broad, 0.34)]


ORACLE = [row("oracle (simulator)", g, i, 0.0, 0.08, l1, 0.34, checkpoint=None)
          for g in ("seen", "withheld") for i, l1 in (("tiny", 0.33), ("broad", 0.17))]


@pytest.mark.parametrize("seen_mse,withheld_mse,l1_tiny,l1_broad,verdicts", [
    (0.04, 0.03, 0.41, 0.30, ["met", "met", "missed", "met"]),     # 0.50x is at the seen bar
    (0.0401, 0.09, 0.30, 0.35, ["missed", "missed", "met", "missed"]),
    (0.16, 0.079, 0.34, 0.339, ["missed", "met", "missed", "met"]),  # L1 equal to blind is not below it
])
def test_bars_judge_each_teacher_on_each_bar_and_each_idm(seen_mse, withheld_mse, l1_tiny, l1_broad, verdicts):
    lines = teacher_quality_bars(ORACLE + rows_for("T", seen_mse, withheld_mse, l1_tiny, l1_broad))
    assert len(lines) == 1 and lines[0].startswith("- **T**")  # the oracle is not judged
    found = [part.split("(")[-1].split(",")[0].split(")")[0] for part in lines[0].split("; ")]
    assert found == verdicts
    assert f"seen {seen_mse / 0.08:.2f}x copy-first" in lines[0]
    assert f"`broad` L1 {l1_broad:.3f} vs blind 0.340" in lines[0]


def test_render_has_one_future_row_per_teacher_and_one_label_row_per_idm():
    rows = ORACLE + rows_for("A", 0.04, 0.03, 0.41, 0.30) + rows_for("B", 0.1, 0.1, 0.5, 0.5)
    md = render(rows)
    futures = md.split("## Futures")[1].split("## Labels")[0]
    labels = md.split("## Labels")[1].split("## Bars")[0]
    assert futures.count("| A | seen |") == 1 and futures.count("| B | withheld |") == 1
    assert "| A | seen | 20 | 0.0400 | 0.0800 | 0.50 | 0.0100 |" in futures
    assert labels.count("| A | withheld |") == 2
    # each label row carries its own IDM's L1 on the oracle's frames
    assert "| A | withheld | `broad` | 0.300 | – | 0.170 | 0.340 | – |" in labels
    assert "| A | withheld | `tiny` | 0.410 | – | 0.330 | 0.340 | – |" in labels
    rows[-1]["idm_l1_dims"], rows[-1]["task_step_mean_l1_dims"] = [0.1, 0.2, 0.05, 1.5], [0.1, 0.1, 0.1, 0.9]
    want = "| B | withheld | `broad` | 0.500 | 0.10 / 0.20 / 0.05 / 1.50 | 0.170 | 0.340 | 0.10 / 0.10 / 0.10 / 0.90 |"
    assert want in render(rows)
    assert md.count("- **") == 2


def test_named_specs():
    assert named_spec("broad=runs/x/idm") == ("broad", "runs/x/idm")
    assert named_spec("runs/x/idm-broad") == ("idm-broad", "runs/x/idm-broad")


def test_missing_folder_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        board.main(["--data", str(tmp_path), "--idm", str(tmp_path / "nope"), "--teacher", f"t={tmp_path}"])
    assert "no such folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        board.main(["--data", str(tmp_path), "--idm", str(tmp_path), "--teacher", str(tmp_path)])
    assert "expected NAME=CHECKPOINT" in capsys.readouterr().err
