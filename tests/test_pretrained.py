"""The shipped pretrained weights: checksums, loading, their task lists, and the quickstart's use of them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from v2w_cli import quickstart
from v2w_envs.data.builder import resolve_regime
from v2w_policies.pretrained import manifests, shipped, verify

SHIPPED = manifests()


def test_something_is_shipped_and_stays_small():
    assert SHIPPED, "no shipped checkpoint"
    assert sum(m["size_bytes"] for m in SHIPPED) <= 50 * 2**20


@pytest.mark.parametrize("m", SHIPPED, ids=[m["name"] for m in SHIPPED])
def test_each_shipped_checkpoint_verifies_loads_and_never_saw_a_withheld_task(m):
    from v2w_policies.models.teacher import VideoTeacher

    assert verify(m["path"])["files"] == m["files"]
    assert m["commands"] and m["package_version"]
    model = Path(m["path"]) / "model"
    if m["kind"] == "teacher":
        teacher = VideoTeacher.from_pretrained(str(model))
        cfg = json.loads((model / "teacher_config.json").read_text())
        assert cfg["trained_on"] == m["trained_on"]
        assert teacher.transformer.config.num_attention_heads * teacher.transformer.config.attention_head_dim >= 256
    else:
        from v2w_policies.models.idm import load_idm

        idm = load_idm(m["path"])  # the action IDM (teacher_quality.py's --idm, teacher-idm's idm=)
        assert idm.config.target == "action" and sum(p.numel() for p in idm.parameters()) > 0
        with pytest.raises(FileNotFoundError, match="holds the action IDM"):
            load_idm(m["path"], "state")  # never an action model where a state IDM is asked for
    withheld = set(resolve_regime(m["benchmark"], m["regime"], m.get("split")).novel_task_ids)
    seen = {t for g in m["trained_on"] if (g["benchmark"], g["suite"]) == (m["benchmark"], m["suite"])
            for t in g["task_ids"]}
    assert seen and not seen & withheld


def test_an_edited_or_missing_file_is_refused_by_name(tmp_path):
    m = SHIPPED[0]
    copy = tmp_path / m["name"]
    shutil.copytree(m["path"], copy)
    rel = next(r for r in m["files"] if r.endswith(".safetensors"))
    data = bytearray((copy / rel).read_bytes())
    data[-1] ^= 0xFF
    (copy / rel).write_bytes(bytes(data))
    with pytest.raises(ValueError, match=f"{rel} does not match its sha256"):
        verify(copy)
    (copy / rel).unlink()
    with pytest.raises(FileNotFoundError, match=f"{rel} is missing"):
        verify(copy)


def test_no_shipped_checkpoint_for_another_split_names_what_is_shipped():
    with pytest.raises(FileNotFoundError, match=r"no shipped teacher for metaworld/mt50 novel ml10; shipped: "):
        shipped("teacher", "metaworld", "mt50", "novel", "ml10")


def test_the_quickstart_fine_tunes_the_shipped_teacher(tmp_path):
    cfg = quickstart.load_config()
    stages = dict(quickstart.plan(cfg, tmp_path))
    teacher = stages["teacher"]
    start = teacher[teacher.index("--init-from") + 1]
    assert start == shipped("teacher", "metaworld", "mt50", "novel", "siblings")
    assert "teacher.train.steps=300" in teacher and "teacher-pretrain" not in stages


def test_from_scratch_pretrains_on_every_task_outside_the_study_the_split_does_not_withhold(tmp_path):
    cfg = quickstart.load_config()
    cfg["teacher_init"] = "pretrain"
    stages = dict(quickstart.plan(cfg, tmp_path))
    data = stages["pretrain-data"]
    tasks = [int(t) for t in data[data.index("--tasks") + 1].split(",")]
    regime = resolve_regime("metaworld", "novel", "siblings")
    study = set(quickstart.task_ids(cfg, cfg["seen_tasks"] + cfg["withheld_tasks"]))
    assert len(tasks) == 41 and not set(tasks) & (set(regime.novel_task_ids) | study)
    pre = stages["teacher-pretrain"]
    assert "--pretrain" in pre and "--tasks" not in pre
    assert pre[pre.index("--data") + 1: pre.index("--data") + 3] == [str(tmp_path / "pretrain-data"),
                                                                       str(tmp_path / "data")]
    assert stages["teacher"][stages["teacher"].index("--init-from") + 1] == str(tmp_path / "teacher-pretrain")
    with pytest.raises(ValueError, match="teacher_init 'nope' is neither one of shipped, pretrain, scratch"):
        bad = tmp_path / "bad.yaml"
        text = Path(quickstart.DEFAULT_CONFIG).read_text() + "teacher_init: nope\n"
        bad.write_text(text)
        quickstart.load_config(bad)
