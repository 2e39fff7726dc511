"""The teacher's sampler against diffusers' flow-matching scheduler, and its training conventions.

The teacher trains ``x_t = (1 - t) z + t eps`` with the velocity target ``eps - z`` (t = 1 is noise) and
samples by Euler from t = 1 to 0 on the shifted grid ``s t / (1 + (s - 1) t)``. These tests pin each
convention against an outside reference (diffusers' ``FlowMatchEulerDiscreteScheduler``) or a hand-computed
case, so a sign, a direction of t or a shift that disagrees between training and sampling fails here.
"""

import numpy as np
import pytest
import torch

from v2w_policies.models.student import shift_timesteps
from v2w_policies.training.synthetic import micro_teacher

torch.set_num_threads(1)




def affine_velocity(x, t_frames, hist_mask, text, image=None):
    """A known velocity field ``v(x, t) = 0.3 x - 0.7 t`` (t per frame), independent of the network."""
    return 0.3 * x - 0.7 * t_frames[:, None, :, None, None]


@pytest.mark.parametrize("steps,shift", [(4, 3.0), (8, 1.0), (10, 5.0)])
def test_sampler_matches_diffusers_flow_match_euler(monkeypatch, steps, shift):
    from diffusers import FlowMatchEulerDiscreteScheduler

    t = micro_teacher(sample_steps=steps, time_shift=shift, cfg_language=0.0, cfg_history=0.0)
    monkeypatch.setattr(t, "velocity", affine_velocity)
    g = torch.Generator().manual_seed(3)
    hist = torch.randn(2, 12, 1, 8, 16, generator=g)
    ours = t.sample_chunk(hist, 4, torch.zeros(2, 1, 16), generator=torch.Generator().manual_seed(5))

    # The same start noise, stepped by diffusers' scheduler with our unshifted grid 1 .. 1/steps.
    x = torch.randn(2, 12, 4, 8, 16, generator=torch.Generator().manual_seed(5))
    x[:, :, :1] = hist
    sched = FlowMatchEulerDiscreteScheduler(num_train_timesteps=1000, shift=shift)
    sched.set_timesteps(sigmas=np.linspace(1.0, 0.0, steps + 1)[:-1].tolist())
    assert np.allclose(sched.sigmas.numpy(), shift_timesteps(torch.linspace(1, 0, steps + 1), shift).numpy(),
                       atol=1e-6)
    for ts in sched.timesteps:
        sigma = float(ts) / 1000.0
        tf = torch.full((2, 4), sigma)
        tf[:, :1] = 0.0
        v = affine_velocity(x, tf, None, None)
        x[:, :, 1:] = sched.step(v[:, :, 1:], ts, x[:, :, 1:]).prev_sample
    assert torch.allclose(ours, x, atol=1e-5), (ours - x).abs().max()
    assert torch.equal(ours[:, :, :1], hist)  # the history is never stepped


def test_the_exact_velocity_recovers_the_clean_latent():
    """Training target and sampler agree on the sign of v and the direction of t: integrating the
    velocity that training asks for (``eps - z``, constant along the straight path) lands on ``z``."""
    t = micro_teacher(sample_steps=3, time_shift=3.0, cfg_language=0.0, cfg_history=0.0)
    g = torch.Generator().manual_seed(1)
    z = torch.randn(1, 12, 3, 8, 16, generator=g)
    eps = torch.randn(1, 12, 3, 8, 16, generator=torch.Generator().manual_seed(9))

    def oracle(x, t_frames, hist_mask, text, image=None):
        return eps - z

    t.velocity = oracle
    out = t.sample_chunk(z[:, :, :1], 3, torch.zeros(1, 1, 16), generator=torch.Generator().manual_seed(9))
    assert torch.allclose(out, z, atol=1e-5)
    # And the training loss of a model that outputs exactly eps - z is zero.
    t2 = micro_teacher(text_dropout=0.0, history_dropout=0.0)
    captured = {}

    def perfect(x, t_frames, hist_mask, text, image=None):
        tf = t_frames[:, None, :, None, None]
        captured["tf"] = tf
        # x = (1 - t) z + t eps  =>  eps - z = (x - z) / t  where t > 0
        return torch.where(tf > 0, (x - zz) / tf.clamp_min(1e-8), torch.zeros_like(x))

    zz = torch.randn(2, 12, 4, 8, 16, generator=torch.Generator().manual_seed(2))
    t2.velocity = perfect
    loss = t2.training_loss(zz, t2.null_text(2), generator=torch.Generator().manual_seed(4))
    assert float(loss) < 1e-8


def test_guidance_combines_three_calls_by_hand():
    """LVP's guidance ``(1 + l_l + l_h) v(c) - l_l v(no text) - l_h v(no history)`` on a one-step case."""
    t = micro_teacher(sample_steps=1, time_shift=1.0, cfg_language=2.0, cfg_history=0.5)
    calls = []

    def fake(x, t_frames, hist_mask, text, image=None):
        no_text = bool((text == t.null_text(x.shape[0])).all())
        no_hist = bool((t_frames[:, 0] == 1.0).all())
        calls.append((no_text, no_hist))
        return torch.full_like(x, 1.0 if not (no_text or no_hist) else (10.0 if no_text else 100.0))

    t.velocity = fake
    hist = torch.zeros(1, 12, 1, 8, 16)
    text = torch.randn(1, 1, t.null_text(1).shape[-1])
    x0 = torch.randn(1, 12, 2, 8, 16, generator=torch.Generator().manual_seed(0))
    out = t.sample_chunk(hist, 2, text, generator=torch.Generator().manual_seed(0))
    assert sorted(calls) == [(False, False), (False, True), (True, False)]
    v = (1 + 2.0 + 0.5) * 1.0 - 2.0 * 10.0 - 0.5 * 100.0
    assert torch.allclose(out[:, :, 1:], x0[:, :, 1:] + (0.0 - 1.0) * v, atol=1e-5)


class CleanLatentNet(torch.nn.Module):
    """Stands in for the Wan transformer of a ``prediction: sample`` teacher: it outputs a fixed clean latent
    ``z`` whatever its input (the network's answer when it has learned ``z`` exactly)."""

    def __init__(self, z, config):
        super().__init__()
        self.z, self.config, self.dtype = z, config, torch.float32
        self.anchor = torch.nn.Parameter(torch.zeros(1))  # a device to read

    def forward(self, inp, timestep, text, return_dict=False, **kw):
        return (self.z,)


def test_sample_prediction_gives_the_flow_velocity_and_lands_on_the_clean_latent():
    """``prediction: sample``: the denoiser names ``z``; ``velocity`` returns ``(x_t - z) / t``, which on the
    path ``x_t = (1 - t) z + t eps`` is exactly the velocity target ``eps - z``, so training and the Euler
    sampler are unchanged. Sampling from it lands on ``z`` (and the history is kept)."""
    g = torch.Generator().manual_seed(0)
    z = torch.randn(2, 12, 4, 8, 16, generator=g)
    eps = torch.randn(2, 12, 4, 8, 16, generator=g)
    t = micro_teacher(prediction="sample", sample_steps=4, cfg_language=0.0, cfg_history=0.0)
    t.transformer = CleanLatentNet(z, t.transformer.config)
    for level in (0.05, 0.3, 0.9):
        tf = torch.full((2, 4), level)
        x = (1 - level) * z + level * eps
        v = t.velocity(x, tf, None, torch.zeros(2, 1, 16))
        assert torch.allclose(v, eps - z, atol=1e-4), (level, (v - (eps - z)).abs().max())
    out = t.sample_chunk(z[:, :, :1], 4, torch.zeros(2, 1, 16), generator=torch.Generator().manual_seed(1))
    assert torch.allclose(out, z, atol=1e-4)
    # The default stays the velocity parametrisation of Wan and LVP checkpoints.
    assert micro_teacher().options["prediction"] == "velocity"
    with pytest.raises(ValueError, match="valid choices are velocity, sample"):
        micro_teacher(prediction="x0")

