"""The quickstart's plan and its stage reuse (the stages themselves are tested elsewhere)."""

import json

import pytest

import v2w_cli.main
from v2w_cli import quickstart


def test_plan_covers_the_pipeline_and_all_five_policies(tmp_path):
    cfg = quickstart.load_config()
    stages = dict(quickstart.plan(cfg, tmp_path))
    assert list(stages)[:8] == ["data", "idm", "teacher", "distill", "fastwam", "vid2wam", "distill-oracle",
                                "vid2wam-oracle"]
    assert {f"eval-{p}" for p in ("expert", "fastwam", "vid2wam", "vid2wam-oracle", "teacher-idm")} <= set(stages)
    # the oracle rung: simulator frames labelled by the same IDM (never true actions), named as the upper bound
    oracle = stages["distill-oracle"]
    assert oracle[oracle.index("--teacher") + 1] == "oracle" and oracle[oracle.index("--idm") + 1] == str(
        tmp_path / "idm"
    )
    ev = stages["eval-vid2wam-oracle"]
    assert ev[ev.index("--policy") + 1] == "vid2wam" and ev[ev.index("--label") + 1] == "vid2wam@oracle-upper-bound"
    assert ev[ev.index("--checkpoint") + 1] == str(tmp_path / "vid2wam-oracle")
    assert stages["eval-vid2wam"][stages["eval-vid2wam"].index("--label") + 1] == "vid2wam@learned"
    assert stages["leaderboard"][-1].endswith(",paired")  # the paired comparison is printed
    # Withheld tasks never get demos: the collector only records the seen tasks.
    seen = quickstart.task_ids(cfg, cfg["seen_tasks"])
    withheld = quickstart.task_ids(cfg, cfg["withheld_tasks"])
    collect = stages["data"]
    assert collect[collect.index("--tasks") + 1] == ",".join(map(str, seen))
    assert not set(withheld) & set(seen)
    assert "--pseudo" in stages["vid2wam"] and "--pseudo" not in stages["fastwam"]


def test_second_run_reuses_finished_stages(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(v2w_cli.main, "main", lambda argv: calls.append(argv) or 0)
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
    monkeypatch.setattr(v2w_cli.main, "main", lambda argv: 3 if argv[:2] == ["train", "idm"] else 0)
    assert quickstart.run(out=tmp_path) == 3
    assert (tmp_path / ".stages" / "data.json").exists()
    assert not (tmp_path / ".stages" / "idm.json").exists()


def test_bad_config_names_the_keys(tmp_path):
    bad = tmp_path / "q.yaml"
    bad.write_text("benchmark: metaworld\nsplits: x\n")
    with pytest.raises(ValueError, match="unknown config key `splits`"):
        quickstart.load_config(bad)


def test_low_data_study_config_holds_out_pseudo_and_eval_init_states(tmp_path):
    from pathlib import Path

    from suites.loader import load_suite

    cfg = quickstart.load_config(Path(quickstart.__file__).parent / "studies" / "metaworld-lowdata.yaml")
    stages = dict(quickstart.plan(cfg, tmp_path))
    assert "--split" not in stages["idm"] and stages["idm"][stages["idm"].index("--regime") + 1] == "low-data"
    distill = stages["distill"]
    # Teacher rollouts start at init states 10-19 of the seen tasks, never a demo's (0-9) ...
    assert distill[distill.index("--first-frame-trial-start") + 1] == "10"
    assert distill[distill.index("--seen-first-frames") + 1] == "env"
    # ... and evaluation at 20-29, held out from both.
    suite = load_suite(quickstart.write_suite(cfg, tmp_path))
    trials = {e.trial for e in suite.episodes()}
    assert trials == set(range(20, 30)) and not any(e.expected_novel for e in suite.episodes())
    assert suite.name == "study-metaworld-lowdata"


@pytest.mark.parametrize("study, action_idm", [("libero-goal-novel", "tiny"), ("libero-goal-novel-idm", "libero-idm")])
def test_libero_study_config_passes_student_overrides(tmp_path, study, action_idm):
    from pathlib import Path

    from suites.loader import load_suite

    cfg = quickstart.load_config(Path(quickstart.__file__).parent / "studies" / f"{study}.yaml")
    stages = dict(quickstart.plan(cfg, tmp_path))
    assert stages["idm"][stages["idm"].index("--config") + 1] == action_idm
    for name in ("fastwam", "vid2wam"):
        argv = stages[name]
        assert argv[argv.index("--set") + 1] == "student.train.steps=2000"
    distill = stages["distill"]  # the paper's novel regime: pseudo data from the withheld tasks only
    assert distill[distill.index("--seen-first-frames") + 1] == "none"
    assert "--seen-first-frames" not in dict(quickstart.plan(quickstart.load_config(), tmp_path))["distill"]
    suite = load_suite(quickstart.write_suite(cfg, tmp_path))
    novel = {e.task_id for e in suite.episodes() if e.expected_novel}
    assert novel == {8, 9} and {e.task_suite for e in suite.episodes()} == {"goal"}


def test_low_data_config_rejects_withheld_tasks(tmp_path):
    import yaml

    cfg = yaml.safe_load(open(quickstart.DEFAULT_CONFIG))
    cfg["regime"] = "low-data"
    path = tmp_path / "q.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match="withholds no task"):
        quickstart.load_config(path)
    cfg["regime"] = "few-shot"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match="'novel' or 'low-data'"):
        quickstart.load_config(path)


def test_idm_config_trains_the_action_idm_with_its_own_config(tmp_path):
    from pathlib import Path

    cfg = quickstart.load_config(Path(quickstart.__file__).parent / "studies" / "metaworld-novel-idm.yaml")
    stages = quickstart.plan(cfg, tmp_path)
    names = [n for n, _ in stages]
    assert names[:4] == ["data", "idm", "idm-state", "teacher"]
    byname = dict(stages)
    action, state = byname["idm"], byname["idm-state"]
    assert action[action.index("--config") + 1] == "tiny-idm" and action[action.index("--target") + 1] == "action"
    assert state[state.index("--config") + 1] == "tiny" and state[state.index("--target") + 1] == "state"
    assert action[action.index("--out") + 1] == state[state.index("--out") + 1] == str(tmp_path / "idm")
    # everything else keeps model_config, and distill reads the IDM folder both stages wrote
    for name in ("teacher", "distill", "fastwam", "vid2wam"):
        assert byname[name][byname[name].index("--config") + 1] == "tiny"
    assert byname["distill"][byname["distill"].index("--idm") + 1] == str(tmp_path / "idm")
    # without idm_config (the embedded default) one stage trains both IDMs with model_config
    default = dict(quickstart.plan(quickstart.load_config(), tmp_path))
    assert "idm-state" not in default and "--target" not in default["idm"]
    assert default["idm"][default["idm"].index("--config") + 1] == "tiny"
