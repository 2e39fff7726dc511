"""The student's video expert as a generator: ``WAMTransformer.sample_video`` follows the training loss's
flow (noise at t=1, data at t=0, velocity = noise - data), and ``benchmarks/student_video_quality.py``'s
errors measure what they say."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

from v2w_policies.models.student import WAMTransformer
from v2w_policies.training.synthetic import MICRO_STUDENT

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("student_video_quality",
                                                  REPO / "benchmarks" / "student_video_quality.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sample_video_integrates_the_training_velocity_to_the_data(monkeypatch):
    """With the exact velocity of one straight path (noise - target), Euler from t=1 to 0 lands on the target
    whatever the schedule; the first latent is given to every call, clean."""
    torch.manual_seed(0)
    model = WAMTransformer(**MICRO_STUDENT).eval()
    b, c, h, w, future = 2, 12, 4, 8, 2
    first = torch.randn(b, c, 1, h, w)
    target = torch.randn(b, c, future, h, w)
    noise = torch.randn(b, c, future, h, w, generator=torch.Generator().manual_seed(5))
    seen_first, times = [], []

    def velocity(video, t, *args, **kwargs):
        seen_first.append(torch.equal(video[:, :, :1], first))
        times.append(float(t[0]))
        return noise - target, None

    monkeypatch.setattr(model, "forward", velocity)
    out = model.sample_video(first, torch.zeros(b, 8), torch.zeros(b, 1, 16), future, num_steps=6, shift=5.0,
                             generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(out, target, rtol=1e-5, atol=1e-5)
    assert all(seen_first) and len(times) == 6
    assert times[0] == pytest.approx(1.0) and all(a > b for a, b in zip(times, times[1:]))  # t runs 1 -> 0


def test_sample_video_shape_and_seed():
    torch.manual_seed(0)
    model = WAMTransformer(**MICRO_STUDENT).eval()
    first, state, text = torch.randn(1, 12, 1, 4, 8), torch.zeros(1, 8), torch.zeros(1, 1, 16)
    a = model.sample_video(first, state, text, 3, num_steps=2, generator=torch.Generator().manual_seed(1))
    b = model.sample_video(first, state, text, 3, num_steps=2, generator=torch.Generator().manual_seed(1))
    c = model.sample_video(first, state, text, 3, num_steps=2, generator=torch.Generator().manual_seed(2))
    assert a.shape == (1, 12, 3, 4, 8) and torch.equal(a, b) and not torch.equal(a, c)


def test_future_errors_measure_prediction_copy_first_and_each_view():
    mod = _script()
    rng = np.random.default_rng(0)
    ref = np.repeat(rng.integers(0, 256, (1, 8, 16, 3), dtype=np.uint8), 3, 0)
    ref[1:, 2:6, 1:5] = 255 - ref[1:, 2:6, 1:5]  # only the agentview half moves
    exact = mod.future_errors(ref, ref)
    assert exact["frame_mse"] == 0.0 and exact["agentview_mse"] == 0.0
    assert exact["wrist_mse"] is None and exact["wrist_copy_first_mse"] is None  # nothing moves there
    copy = mod.future_errors(np.repeat(ref[:1], 3, 0), ref)
    assert copy["frame_mse"] == pytest.approx(copy["frame_copy_first_mse"]) and copy["frame_mse"] > 0.05
    noisy = ref.copy()
    noisy[1:] = rng.integers(0, 256, noisy[1:].shape, dtype=np.uint8)
    worse = mod.future_errors(noisy, ref)
    assert worse["frame_mse"] > 0 and worse["frame_copy_first_mse"] == pytest.approx(copy["frame_copy_first_mse"])
    s = mod.summarise([exact, copy])
    assert s["rollouts"] == 2 and s["frame"]["ratio"] == pytest.approx(0.5) and s["wrist"] is None
    from leaderboards.study_tables import student_video_report

    args = {"data": "d", "student": ["x=ckpt"], "rollouts": 2, "trial_start": 20, "benchmark": "metaworld",
            "suite": "mt50", "regime": "novel", "split": "siblings", "tasks": "4"}
    meta = {"machine": "x86_64 CPU, 2 cores, no GPU", "date": "2026-01-01", "minutes": 1}
    table = student_video_report({"summary": [{"student": "x", "group": "seen", **s}], "args": args,
                                  "meta": meta}).to_markdown()
    assert "| x | seen | 2 |" in table and table.count("| 0.50x | 0.50x | - |") == 1


def test_a_trained_students_imagined_future_has_its_recorded_shape_and_first_frame(tmp_path):
    """``WAMPolicy.imagine``: 1 + video_frames frames at the student's size, frame 0 the given frame (the patch
    VAE is lossless), the fields in wam_config.json; a checkpoint without them falls back to its config's."""
    import json

    import v2w_policies
    from v2w_policies.training import pipeline as P
    from v2w_policies.training.synthetic import make_episodes, micro_config

    cfg = micro_config(**{"student.train.steps": 2})
    ckpt = tmp_path / "fastwam"
    P.train_student(make_episodes(4, length=16), None, cfg, str(ckpt), "fastwam")
    meta = json.loads((ckpt / "wam_config.json").read_text())
    assert meta["video_frames"] == cfg["student"]["video_frames"]
    assert meta["video_stride"] == cfg["student"]["video_stride"]
    policy = v2w_policies.registry.make("fastwam", checkpoint=str(ckpt))
    rng = np.random.default_rng(0)
    h, w = policy.view_size
    obs = {"agentview": rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
           "wrist": rng.integers(0, 255, (h, w, 3), dtype=np.uint8), "state": rng.standard_normal(8).astype(np.float32)}
    video = policy.imagine(obs, "open the drawer", generator=torch.Generator().manual_seed(0))
    assert video.shape == (1 + meta["video_frames"], h, 2 * w, 3) and video.dtype == np.uint8
    np.testing.assert_array_equal(video[0], np.concatenate([obs["agentview"], obs["wrist"]], 1))
    again = policy.imagine(obs, "open the drawer", generator=torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(video, again)
    for k in ("video_frames", "video_stride", "time_shift_video"):
        del meta[k]
    meta["config_name"] = "tiny"
    (ckpt / "wam_config.json").write_text(json.dumps(meta))
    old = v2w_policies.registry.make("fastwam", checkpoint=str(ckpt))
    assert old.video_meta()["video_stride"] == 4  # tiny's
