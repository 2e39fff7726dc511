"""``v2w distill --relabel-from``: the same teacher rollouts, labelled by another IDM."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from v2w_policies.models.idm import IDMResNet
from v2w_policies.training.buffer import PseudoBuffer
from v2w_policies.training.pipeline import relabel

torch.set_num_threads(1)
KW = dict(block="basic", layers=[1, 1], width=8, num_keypoints=4, hidden_dim=16, image_size=[16, 32],
          frame_offset=2)


def _record(seed: int, labels: str) -> dict:
    rng = np.random.default_rng(seed)
    T = 10
    return {"first_frame": rng.integers(0, 256, (16, 32, 3), dtype=np.uint8),
            "latents": rng.normal(size=(4, 3, 2, 4)).astype(np.float32), "latent_mask": np.ones(3, np.uint8),
            "frames": rng.integers(0, 256, (T, 16, 32, 3), dtype=np.uint8),
            "actions": np.full((T, 4), 7.0, np.float32), "states": np.full((T, 5), 7.0, np.float32),
            "action_mask": np.ones(T, np.uint8), "labels": labels, "instruction": f"task {seed}",
            "task_id": seed, "trial": 0, "teacher": "learned", "benchmark": "metaworld", "suite": "mt50"}


def test_relabel_writes_the_new_idms_labels_on_the_same_videos(tmp_path):
    src = PseudoBuffer(str(tmp_path / "src"))
    src.write(0, _record(0, "idm"))
    src.write(1, _record(1, "true"))  # the oracle's own actions: kept
    torch.manual_seed(0)
    act, state = IDMResNet(out_dim=4, **KW).eval(), IDMResNet(out_dim=5, target="state", **KW).eval()
    res = relabel(src.root, act, state, str(tmp_path / "new"), progress=False)
    assert res == {"written": 2, "skipped": 0, "total": 2}
    new = PseudoBuffer(str(tmp_path / "new"))
    a, b = new.read(0), new.read(1)
    frames = _record(0, "idm")["frames"]
    np.testing.assert_allclose(a["actions"], act.label_video(frames), rtol=1e-6)
    np.testing.assert_allclose(a["states"], state.label_video(frames), rtol=1e-6)
    assert not np.allclose(a["actions"], 7.0)
    np.testing.assert_array_equal(a["action_mask"], (np.arange(10) + 2 < 10).astype(np.uint8))
    np.testing.assert_array_equal(a["frames"], frames)  # the teacher's video, unchanged
    np.testing.assert_allclose(a["latents"], src.read(0)["latents"])
    assert a["relabelled_from"] == src.root and a["task_id"] == 0 and a["instruction"] == "task 0"
    np.testing.assert_array_equal(b["actions"], np.full((10, 4), 7.0, np.float32))  # true labels stay
    np.testing.assert_array_equal(src.read(0)["actions"], np.full((10, 4), 7.0, np.float32))  # source stays
    again = relabel(src.root, act, state, str(tmp_path / "new"), progress=False)
    assert again == {"written": 0, "skipped": 2, "total": 2}  # resumable: done rollouts are kept


def test_relabel_refuses_its_own_source_and_an_empty_buffer(tmp_path):
    act, state = IDMResNet(out_dim=4, **KW), IDMResNet(out_dim=5, target="state", **KW)
    src = PseudoBuffer(str(tmp_path / "src"))
    with pytest.raises(ValueError, match="empty"):
        relabel(src.root, act, state, str(tmp_path / "new"), progress=False)
    src.write(0, _record(0, "idm"))
    with pytest.raises(ValueError, match="the same folder"):
        relabel(src.root, act, state, src.root, progress=False)


def test_distill_cli_relabel_refuses_a_teacher(tmp_path, capsys):
    from v2w_cli.main import main

    rc = main(["distill", "--data", str(tmp_path), "--idm", str(tmp_path), "--relabel-from", str(tmp_path),
               "--teacher", "oracle", "--out", str(tmp_path / "o")])
    assert rc != 0 and "leave out --teacher" in capsys.readouterr().err


def test_relabel_hands_each_relabelled_rollout_to_the_quality_gate(tmp_path):
    """``--relabel-from`` runs distill's quality gate on the new labels: ``on_rollout`` gets each relabelled
    rollout once, with its task, init state, instruction and withheld flag rebuilt from the record, the
    stored frames and the new actions; true-label rollouts and resumed ones are not handed over."""
    src = PseudoBuffer(str(tmp_path / "src"))
    for i in range(3):
        rec = _record(i, "true" if i == 2 else "idm")
        rec["trial"] = 20 + i
        src.write(i, rec)
    torch.manual_seed(0)
    act, state = IDMResNet(out_dim=4, **KW).eval(), IDMResNet(out_dim=5, target="state", **KW).eval()
    seen = []
    relabel(src.root, act, state, str(tmp_path / "new"), progress=False,
            on_rollout=lambda ep, video, actions: seen.append((ep, video, actions)), withheld_task_ids=(1,))
    assert [(ep.task_id, ep.trial, ep.meta["withheld"], ep.instruction) for ep, _, _ in seen] == [
        (0, 20, False, "task 0"), (1, 21, True, "task 1")]
    ep, video, actions = seen[1]
    frames = _record(1, "idm")["frames"]
    assert (ep.benchmark, ep.suite, ep.actions) == ("metaworld", "mt50", None)
    np.testing.assert_array_equal(ep.agentview[0], frames[0, :, :16])
    np.testing.assert_array_equal(ep.wrist[0], frames[0, :, 16:])
    np.testing.assert_array_equal(video, frames)
    np.testing.assert_allclose(actions, act.label_video(frames), rtol=1e-6)
    seen.clear()
    relabel(src.root, act, state, str(tmp_path / "new"), progress=False, on_rollout=lambda *a: seen.append(a))
    assert seen == []  # resumed: nothing relabelled, nothing gated twice
