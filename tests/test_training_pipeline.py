"""Training pipeline: buffer round trip, resume after interruption, end to end to the policy wrappers, CLI."""

import argparse
import json

import numpy as np
import pytest
import torch

from v2w_policies.training import pipeline as P
from v2w_policies.training.buffer import PseudoBuffer
from v2w_policies.training.common import make_scheduler
from v2w_policies.training.synthetic import first_frame, make_episodes, micro_config

torch.set_num_threads(1)


def test_buffer_round_trip(tmp_path):
    buf = PseudoBuffer(str(tmp_path / "buf"))
    rec = {
        "first_frame": np.random.default_rng(0).integers(0, 255, (16, 32, 3), dtype=np.uint8),
        "latents": np.random.default_rng(1).standard_normal((12, 4, 8, 16)).astype(np.float32),
        "latent_mask": np.array([1, 1, 1, 0], np.uint8),
        "actions": np.random.default_rng(2).standard_normal((13, 7)).astype(np.float32),
        "states": np.random.default_rng(3).standard_normal((13, 8)).astype(np.float32),
        "action_mask": np.ones(13, np.uint8),
        "instruction": "put the bowl on the plate", "task_id": 3, "trial": 7, "teacher": "learned",
    }
    buf.write(5, rec)
    assert buf.has(5) and not buf.has(4) and len(buf) == 1 and buf.indices() == [5]
    back = buf.read(5)
    for k in ("first_frame", "latent_mask", "actions", "states", "action_mask"):
        assert np.array_equal(back[k], rec[k]), k
    assert np.allclose(back["latents"], rec["latents"], atol=2e-3)  # stored as float16
    assert back["instruction"] == rec["instruction"] and back["task_id"] == 3 and back["teacher"] == "learned"
    assert "frames" not in back  # optional: only written when given
    frames = np.random.default_rng(4).integers(0, 255, (13, 16, 32, 3), dtype=np.uint8)
    buf.write(7, dict(rec, frames=frames))
    assert np.array_equal(buf.read(7)["frames"], frames)
    with pytest.raises(ValueError, match="missing"):
        buf.write(6, {"instruction": "x"})
    with pytest.raises(ValueError, match="empty"):
        PseudoBuffer(str(tmp_path / "empty")).load_all()


def test_cosine_schedule_with_warmup():
    opt = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    sch = make_scheduler(opt, {"warmup_ratio": 0.1, "min_lr_ratio": 0.01}, 100)
    lrs = []
    for _ in range(100):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sch.step()
    assert lrs[0] == pytest.approx(0.1) and lrs[9] == pytest.approx(1.0)
    assert lrs[-1] == pytest.approx(0.01, abs=1e-3) and all(a >= b for a, b in zip(lrs[10:], lrs[11:]))


def test_resume_after_interruption_continues_from_saved_step(tmp_path):
    eps = make_episodes(4, length=16)
    cfg = micro_config(**{"student.train.steps": 8, "student.train.save_every": 3})
    # Interrupted after 5 updates: the last checkpoint is at step 3.
    r1 = P.train_student(eps, None, cfg, str(tmp_path / "a"), "fastwam", stop_after=5)
    assert not r1["finished"]
    state = json.load(open(tmp_path / "a" / "checkpoint-last" / "trainer_state.json"))
    assert state["step"] == 3 and (tmp_path / "a" / "checkpoint-last" / "state" / ".metadata").exists()
    assert not (tmp_path / "a" / "model").exists()
    r2 = P.train_student(eps, None, cfg, str(tmp_path / "a"), "fastwam")
    assert r2["finished"] and r2["history"][0]["step"] == 4 and len(r2["history"]) == 5
    # Same result as never being interrupted (per-step RNG, optimizer and schedule state restored).
    r3 = P.train_student(eps, None, cfg, str(tmp_path / "b"), "fastwam")
    sa, sb = r2["model"].state_dict(), r3["model"].state_dict()
    assert all(torch.allclose(sa[k], sb[k], atol=1e-6) for k in sa)


def test_student_with_per_token_text_trains_and_reads_the_instruction(tmp_path):
    """text_encoder.tokens: the student trains on (B, N, dim) text, saves the setting, and the
    deployed policy's actions change when one word of the instruction changes."""
    import v2w_policies

    eps = make_episodes(4, length=16)
    cfg = micro_config(**{"student.train.steps": 4, "text_encoder.tokens": 6})
    P.train_student(eps, None, cfg, str(tmp_path / "s"), "fastwam")
    meta = json.load(open(tmp_path / "s" / "wam_config.json"))
    assert meta["text_encoder"]["tokens"] == 6
    pol = v2w_policies.registry.make("fastwam", checkpoint=str(tmp_path / "s"))
    assert pol.text.encode(["open the drawer"]).shape == (1, 6, 16)
    obs = {"agentview": np.zeros((64, 64, 3), np.uint8), "wrist": np.zeros((64, 64, 3), np.uint8),
           "state": np.zeros(8, np.float32)}
    pol.seed(0)
    a = pol.act(obs, "open the drawer")
    pol.seed(0)
    b = pol.act(obs, "close the drawer")
    assert a.shape == b.shape and not np.allclose(a, b)


def test_end_to_end_pipeline_to_policies(tmp_path):
    import v2w_policies

    eps = make_episodes(6, length=16)
    cfg = micro_config(**{"idm.train.steps": 20, "idm.train.eval_every": 10, "teacher.train.steps": 6,
                          "student.train.steps": 12, "distill.num_frames": 12})
    P.train_idm(eps, cfg, str(tmp_path / "idm"), "action")
    P.train_idm(eps, cfg, str(tmp_path / "idm"), "state")
    assert (tmp_path / "idm" / "state" / "model" / "config.json").exists()
    P.train_teacher(eps, cfg, str(tmp_path / "teacher"))
    from v2w_policies.training.teachers import LearnedTeacher

    teacher = LearnedTeacher(str(tmp_path / "teacher"))
    firsts = [first_frame(e) for e in eps[:2]]
    idm_a, idm_s = P.load_idm(str(tmp_path / "idm"), "action"), P.load_idm(str(tmp_path / "idm"), "state")
    res = P.distill(firsts, teacher, idm_a, idm_s, cfg, str(tmp_path / "buf"), progress=False)
    assert res == {"written": 2, "skipped": 0, "total": 2}
    res = P.distill(firsts, teacher, idm_a, idm_s, cfg, str(tmp_path / "buf"), progress=False)  # resumable
    assert res["written"] == 0 and res["skipped"] == 2
    recs = PseudoBuffer(str(tmp_path / "buf")).load_all()
    r = recs[0]
    assert r["actions"].shape == (12, 7) and r["states"].shape == (12, 8)
    assert r["latents"].shape == (12, 3, 8, 16)  # frames 0, 4, 8 re-encoded by the student VAE
    assert np.array_equal(r["first_frame"][:, :16], np.asarray(
        __import__("v2w_policies.models.frames", fromlist=["x"]).resize_uint8(eps[0].agentview[0], (16, 16))))
    out = P.train_student(eps, recs, cfg, str(tmp_path / "vid2wam"), "vid2wam")
    assert {"pseudo_action", "pseudo_video", "real_action", "real_video"} <= set(out["logs"])
    P.train_student(eps, None, cfg, str(tmp_path / "fastwam"), "fastwam")
    fl = P.train_student(eps, recs, cfg, str(tmp_path / "fl"), "future-latent-only")["logs"]
    assert "pseudo_action" not in fl and "pseudo_video" in fl
    pa = P.train_student(eps, recs, cfg, str(tmp_path / "pa"), "pseudo-action-only")["logs"]
    assert "pseudo_video" not in pa and "pseudo_action" in pa
    with pytest.raises(ValueError, match="pseudo"):
        P.train_student(eps, None, cfg, str(tmp_path / "x"), "vid2wam")

    obs = {"agentview": np.zeros((64, 64, 3), np.uint8), "wrist": np.zeros((64, 64, 3), np.uint8),
           "state": np.zeros(8, np.float32)}
    for name, ckpt in (("vid2wam", "vid2wam"), ("fastwam", "fastwam")):
        pol = v2w_policies.registry.make(name, checkpoint=str(tmp_path / ckpt))
        pol.reset(None)
        chunk = pol.act(obs, eps[0].instruction)
        assert chunk.shape == (min(cfg["student"]["execute_steps"], 6), 7) and np.isfinite(chunk).all()
    pol = v2w_policies.registry.make("teacher-idm", checkpoint=str(tmp_path / "teacher"), idm=str(tmp_path / "idm"),
                                     execute_steps=4)
    assert pol.act(obs, eps[0].instruction).shape == (4, 7)
    with pytest.raises(FileNotFoundError):
        v2w_policies.registry.make("vid2wam", checkpoint=str(tmp_path / "nothing"))


def test_cli_commands_register():
    from v2w_cli.train import add_commands, cmd_distill

    parser = argparse.ArgumentParser()
    add_commands(parser.add_subparsers(dest="command"))
    for argv in (["train", "idm"], ["train", "teacher"], ["train", "student", "--variant", "fastwam"]):
        a = parser.parse_args(argv + ["--data", "d.h5", "--out", "o"])
        assert callable(a.func)
    a = parser.parse_args(["distill", "--data", "d.h5", "--out", "o", "--idm", "i"])
    assert a.func is cmd_distill
    with pytest.raises(ValueError, match="--teacher is required"):
        a.func(a)
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "student", "--variant", "bogus", "--data", "d", "--out", "o"])
    with pytest.raises(ValueError, match="valid variants"):
        P.check_variant("bogus")


class _FakeTeacher:
    """A plug-in teacher: replays the episode's own frames (and, like oracle-idm, its true actions)."""

    name = "replay"
    view_size = (16, 16)

    def __init__(self, episodes, true_actions=False, **_):
        self.by_trial = {e.trial: e for e in episodes}
        self.true_actions = true_actions
        self.last_actions = self.last_states = None

    def generate(self, first_frame, num_frames):
        from v2w_policies.models.frames import episode_frames

        ep = self.by_trial[first_frame.trial]
        if self.true_actions:
            self.last_actions, self.last_states = ep.actions[:num_frames], ep.states[:num_frames]
        return episode_frames(ep, self.view_size)[:num_frames]


def test_pluggable_teachers_feed_the_buffer(tmp_path):
    from v2w_policies.models.idm import IDMResNet
    from v2w_policies.training.teachers import available_teachers, make_teacher, register_teacher

    eps = make_episodes(2, length=10)
    cfg = micro_config(**{"distill.num_frames": 8})
    idm = {t: IDMResNet(out_dim=d, target=t, block="basic", layers=[1], width=8, num_keypoints=4, hidden_dim=8,
                        image_size=[16, 32]).eval() for t, d in (("action", 7), ("state", 8))}
    register_teacher(
        "replay-test",
        lambda **kw: _FakeTeacher(eps, **{k: v for k, v in kw.items() if k == "true_actions"}),
        overwrite=True,
    )
    assert {"learned", "oracle", "degraded", "oracle-idm", "replay-test"} <= set(available_teachers())
    firsts = [first_frame(e) for e in eps]
    P.distill(firsts, make_teacher("replay-test", config=cfg), idm["action"], idm["state"], cfg, str(tmp_path / "idm"),
              progress=False)
    P.distill(firsts, make_teacher("replay-test", config=cfg, true_actions=True), idm["action"], idm["state"], cfg,
              str(tmp_path / "true"), progress=False)
    a, b = PseudoBuffer(str(tmp_path / "idm")).read(0), PseudoBuffer(str(tmp_path / "true")).read(0)
    assert a["labels"] == "idm" and b["labels"] == "true"
    assert np.allclose(b["actions"], eps[0].actions[:8]) and not np.allclose(a["actions"], eps[0].actions[:8])
    assert a["action_mask"][-1] == 0 and b["action_mask"].all()  # IDM has no t+d frame at the end
    with pytest.raises(ValueError, match="registered teachers"):
        make_teacher("nope")


def test_latency_benchmark_runs(capsys, tmp_path):
    import importlib.util
    import json
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "latency.py")
    spec = importlib.util.spec_from_file_location("v2w_latency", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--repeats", "2", "--teacher-repeats", "1", "--warmup", "1", "--set", "text_encoder.kind=hash",
                     "--set", "teacher.sample_steps=1", "--set", "teacher.chunk_latent_frames=3",
                     "--json", str(tmp_path / "latency.json")]) == 0  # not into the repo's benchmarks/
    out = capsys.readouterr().out
    assert "ratio Vid2WAM / Fast-WAM" in out and "Teacher+IDM" in out
    written = json.loads((tmp_path / "latency.json").read_text())
    assert written["schema"] == "vid2wam-latency/1"
    assert {r["method"] for r in written["results"]} == {"Fast-WAM", "Vid2WAM", "Teacher+IDM"}
    assert all(r["n"] >= 1 and r["mean_ms"] > 0 for r in written["results"])


def test_pseudo_windows_start_anywhere_with_a_temporal_vae():
    """Paper scale: 4x temporal VAE, 32-action / 33-frame windows, 120-frame rollouts (8 s cut)."""
    from v2w_policies.training.data import sample_pseudo_frame_batch

    T, d = 120, 2
    frames = np.broadcast_to(np.arange(T, dtype=np.uint8)[:, None, None, None], (T, 4, 8, 3)).copy()
    rec = {"frames": frames, "actions": np.arange(T, dtype=np.float32)[:, None].repeat(7, 1),
           "states": np.arange(T, dtype=np.float32)[:, None].repeat(8, 1),
           "action_mask": (np.arange(T) + d < T).astype(np.uint8), "instruction": "x"}
    out = sample_pseudo_frame_batch([rec], 4000, 32, 1, 32, torch.Generator().manual_seed(0))
    starts = np.array(out["t0"])
    assert starts.min() == 0 and starts.max() == T - d - 1
    assert len(np.unique(starts)) == T - d  # every valid start is drawn
    assert abs(np.median(starts) - (T - d) / 2) < 5  # uniform over the valid part, not the rollout start
    for i in range(50):  # each window is the rollout from its start, padded past the end
        t0 = starts[i]
        assert out["frames"][i][0, 0, 0, 0] == t0 and out["state"][i][0] == t0 and out["actions"][i][0, 0] == t0
        assert np.array_equal(out["latent_mask"][i], t0 + np.arange(33) < T)
        assert out["action_mask"][i].sum() == min(32, T - d - t0)
    with pytest.raises(ValueError, match="re-run `v2w distill`"):
        sample_pseudo_frame_batch([{k: v for k, v in rec.items() if k != "frames"}], 1, 32, 1, 32,
                                  torch.Generator())


def test_temporal_latent_mask_ignores_a_latent_only_when_all_its_frames_are_padding():
    from v2w_policies.training.data import latent_validity

    valid = torch.zeros(2, 17)
    valid[0, :11] = 1  # frames 0..10 real: latent 3 covers frames 9..12, two of them real
    valid[1, :13] = 1  # frames 0..12: latent 3 fully real, latent 4 (13..16) all padding
    assert latent_validity(valid, 4).tolist() == [[1, 1, 1, 1, 0], [1, 1, 1, 1, 0]]
    valid[1, 13] = 1
    assert latent_validity(valid, 4)[1].tolist() == [1, 1, 1, 1, 1]
    assert torch.equal(latent_validity(valid, 1), valid)
    with pytest.raises(ValueError, match="1 \\+ 4k"):
        latent_validity(torch.ones(1, 16), 4)
