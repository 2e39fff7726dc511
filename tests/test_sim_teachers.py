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
