"""The quickstart's plan and its stage reuse (the stages themselves are tested elsewhere)."""

import json

import pytest

import suites.cli
from suites import quickstart


def test_plan_covers_the_pipeline_and_all_four_policies(tmp_path):
    cfg = quickstart.load_config()
    stages = dict(quickstart.plan(cfg, tmp_path))
    assert list(stages)[:6] == ["data", "idm", "teacher", "distill", "fastwam", "vid2wam"]
    assert {f"eval-{p}" for p in ("expert", "fastwam", "vid2wam", "teacher-idm")} <= set(stages)
    # Withheld tasks never get demos: the collector only records the seen tasks.
    seen = quickstart.task_ids(cfg, cfg["seen_tasks"])
    withheld = quickstart.task_ids(cfg, cfg["withheld_tasks"])
    collect = stages["data"]
    assert collect[collect.index("--tasks") + 1] == ",".join(map(str, seen))
    assert not set(withheld) & set(seen)
    assert "--pseudo" in stages["vid2wam"] and "--pseudo" not in stages["fastwam"]


def test_second_run_reuses_finished_stages(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(suites.cli, "main", lambda argv: calls.append(argv) or 0)
    assert quickstart.run(out=tmp_path) == 0
    n = len(calls)
    assert n == len(quickstart.plan(quickstart.load_config(), tmp_path))
    assert quickstart.run(out=tmp_path) == 0
    assert len(calls) == n  # nothing re-ran
    # A changed stage command (here: the marker's) re-runs just that stage.
    marker = tmp_path / ".stages" / "teacher.json"
    data = json.loads(marker.read_text())
    data["argv"] = data["argv"] + ["--seed", "1"]
    marker.write_text(json.dumps(data))
    assert quickstart.run(out=tmp_path) == 0
    assert len(calls) == n + 1 and calls[-1][:2] == ["train", "teacher"]


def test_failed_stage_stops_and_is_not_marked(tmp_path, monkeypatch):
    monkeypatch.setattr(suites.cli, "main", lambda argv: 3 if argv[:2] == ["train", "idm"] else 0)
    assert quickstart.run(out=tmp_path) == 3
    assert (tmp_path / ".stages" / "data.json").exists()
    assert not (tmp_path / ".stages" / "idm.json").exists()


def test_bad_config_names_the_keys(tmp_path):
    bad = tmp_path / "q.yaml"
    bad.write_text("benchmark: metaworld\nsplits: x\n")
    with pytest.raises(ValueError, match="unknown keys \\['splits'\\]"):
        quickstart.load_config(bad)
