"""Teacher ladder: degradations are controlled, deterministic and monotone."""

import numpy as np
import pytest

from v2w_policies.training.sim_teachers import DEGRADATIONS, degrade, parse_degradations


def _video(T=24, H=32, W=64, seed=0):
    # A textured scene with a moving square: every degradation has something to act on.
    rng = np.random.default_rng(seed)
    base = rng.integers(40, 200, size=(H, W, 3)).astype(np.float32)
    base = (base + np.roll(base, 1, 0) + np.roll(base, 1, 1)) / 3
    frames = np.repeat(base[None], T, 0)
    for t in range(T):
        x = 4 + 2 * t
        frames[t, 10:18, x % (W - 8):x % (W - 8) + 8] = [250, 30, 30]
    return frames.astype(np.uint8)


@pytest.mark.parametrize("name", DEGRADATIONS)
def test_strength_zero_is_identity_and_error_grows(name):
    video = _video()
    np.testing.assert_array_equal(degrade(video, {name: 0.0}, seed=3), video)
    errors = [np.abs(degrade(video, {name: s}, seed=3).astype(float) - video).mean() for s in (0.0, 0.25, 0.5, 1.0)]
    assert errors[0] == 0.0
    assert all(b > a for a, b in zip(errors, errors[1:])), errors


@pytest.mark.parametrize("name", DEGRADATIONS)
def test_deterministic_and_keeps_first_frame(name):
    video = _video()
    a, b = degrade(video, {name: 0.7}, seed=11), degrade(video, {name: 0.7}, seed=11)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[0], video[0])
    assert a.shape == video.shape and a.dtype == np.uint8


def test_parse_spec():
    assert parse_degradations("degraded:blur=0.5,stop=0.2") == {"blur": 0.5, "stop": 0.2}
    with pytest.raises(ValueError, match="unknown degradation 'fog'; valid degradations: blur, speckle"):
        parse_degradations("degraded:fog=0.1")
    with pytest.raises(ValueError, match=r"must be in \[0, 1\]"):
        parse_degradations("degraded:blur=1.5")
    with pytest.raises(ValueError, match="needs degradations"):
        parse_degradations("degraded:")


def test_idm_augmentation_changes_windows_within_range():
    import torch

    from v2w_policies.training.pipeline import augment_idm_windows

    x = torch.from_numpy(np.stack([_video(T=3)] * 4))  # (B, 3, H, W, 3)
    y = augment_idm_windows(x, 1.0, seed=0)
    assert y.shape == x.shape and y.dtype == torch.uint8
    assert (y.float() - x.float()).abs().mean() > 1.0
    torch.testing.assert_close(augment_idm_windows(x, 1.0, seed=0), y)  # seeded


def test_simulator_teachers_yield_the_buffer_format(tmp_path):
    """oracle, degraded, oracle-idm and oracle-idm with blur all write the same record format from a
    withheld task's first frame (Meta-World faucet-close), into the pseudo buffer only."""
    import os

    from v2w_envs.data.episode import Episode
    from v2w_envs.metaworld.tasks import TASK_IDS
    from v2w_policies.training import pipeline as P
    from v2w_policies.training.buffer import PseudoBuffer
    from v2w_policies.training.synthetic import make_episodes, micro_config
    from v2w_policies.training.teachers import make_teacher

    cfg = micro_config(**{"idm.train.steps": 1, "idm.train.eval_every": 1, "distill.num_frames": 9})
    P.train_idm(make_episodes(3, action_dim=4, state_dim=4, size=16), cfg, str(tmp_path / "idm"), "action")
    P.train_idm(make_episodes(3, action_dim=4, state_dim=4, size=16), cfg, str(tmp_path / "idm"), "state")
    idm_a, idm_s = P.load_idm(str(tmp_path / "idm"), "action"), P.load_idm(str(tmp_path / "idm"), "state")
    blank = np.zeros((1, 16, 16, 3), np.uint8)
    first = Episode("metaworld", "mt50", TASK_IDS["faucet-close-v3"], "turn the faucet handle to close the faucet",
                    blank, blank, np.zeros((1, 4), np.float32), None, trial=0)
    recs = {}
    for spec in ("oracle", "degraded:blur=0.5", "oracle-idm", "oracle-idm:blur=0.5"):
        teacher = make_teacher(spec, device="cpu", config=cfg)
        P.distill([first], teacher, idm_a, idm_s, cfg, str(tmp_path / "buf" / spec.replace(":", "_")), progress=False)
        recs[spec] = PseudoBuffer(str(tmp_path / "buf" / spec.replace(":", "_"))).read(0)
    keys = set(recs["oracle"])
    for spec, rec in recs.items():
        assert set(rec) == keys, spec
        assert rec["latents"].shape == recs["oracle"]["latents"].shape and rec["actions"].shape == (9, 4)
        assert np.array_equal(rec["first_frame"], recs["oracle"]["first_frame"])
        assert rec["task_id"] == first.task_id and rec["trial"] == 0
    assert [recs[s]["labels"] for s in recs] == ["idm", "idm", "true", "true"]
    assert not np.allclose(recs["degraded:blur=0.5"]["latents"], recs["oracle"]["latents"])  # the frames are blurred
    # true actions do not depend on the frames' degradation; IDM labels do
    assert np.array_equal(recs["oracle-idm"]["actions"], recs["oracle-idm:blur=0.5"]["actions"])
    assert not np.allclose(recs["oracle"]["actions"], recs["oracle-idm"]["actions"])
    # nothing but the pseudo buffers and the IDM was written: no real-data split gains the withheld task
    assert sorted(os.listdir(tmp_path)) == ["buf", "idm"]
    with pytest.raises(ValueError, match="move frames in time.*blur, speckle"):
        make_teacher("oracle-idm:jitter=0.5", device="cpu", config=cfg)
