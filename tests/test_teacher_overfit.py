"""The teacher generates video: trained to memorise two clips, it regenerates them from their first frame.

The check a loss curve cannot make: a denoiser that cannot carry its input through (hidden width below
the values each token holds) still lowers the loss, yet every generated frame after the first stays
per-pixel noise. Here the moving-pixel error of the regenerated clip must be far below copying the first
frame, and the structural rule behind it holds for every shipped config.
"""

import numpy as np
import pytest
import torch

from v2w_policies.configs import BUNDLED, load_config
from v2w_policies.training.synthetic import make_episodes, micro_config

torch.set_num_threads(1)


def moving_mse(gen: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """The board's moving-pixel MSE of ``gen`` and of copying the first frame, against ``ref`` (uint8)."""
    from v2w_policies.training import quality

    ref, gen = ref.astype(np.float32) / 255, gen.astype(np.float32) / 255
    return quality.moving_mse(ref, gen), quality.moving_mse(ref, ref[:1])


def test_a_teacher_trained_on_two_clips_regenerates_them():
    from v2w_policies.models.frames import compose
    from v2w_policies.training.pipeline import build_teacher

    cfg = micro_config()
    # 4 heads x 16 = 64 wide for tokens of 12 latent channels x 2 x 2 = 48 values
    cfg["teacher"]["transformer"].update(num_attention_heads=4, attention_head_dim=16, ffn_dim=256, num_layers=2)
    cfg["teacher"].update(clip_frames=5, chunk_latent_frames=5, sample_steps=8, cfg_language=0.0, cfg_history=0.0,
                          text_dropout=0.0, history_dropout=0.0, clean_history_prob=1.0)
    torch.manual_seed(0)
    teacher = build_teacher(cfg)
    eps = make_episodes(2, seed=3, length=5, size=16)
    clips = [np.stack([compose(e.agentview[t], e.wrist[t], (16, 16)) for t in range(5)]) for e in eps]
    z = teacher.vae.encode(torch.from_numpy(np.stack(clips))).repeat(4, 1, 1, 1, 1)
    text = teacher.text_encoder.encode([e.instruction for e in eps] * 4)
    opt = torch.optim.AdamW(teacher.transformer.parameters(), lr=3e-3, betas=(0.9, 0.95), weight_decay=0.0)
    g = torch.Generator().manual_seed(0)
    for _ in range(250):
        loss = teacher.training_loss(z, text, generator=g)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(teacher.transformer.parameters(), 1.0)
        opt.step()
    teacher.eval()
    for i, (ep, real) in enumerate(zip(eps, clips)):
        video = teacher.generate_from_frame(real[0], ep.instruction, 5, generator=torch.Generator().manual_seed(i))
        err, copy_first = moving_mse(video, real)
        assert err < 0.15 * copy_first, (i, err, copy_first)
        # Not per-pixel noise: the static background changes by a few grey levels from frame to frame
        # (a noise teacher's frames change by about 0.37 of the range, ~95 levels).
        static = np.abs(real.astype(int) - real[:1]).max((0, -1)) == 0
        assert np.abs(np.diff(video.astype(int), axis=0)).max(-1)[:, static].mean() < 40, i


def token_values(vae_cfg: dict, patch_size) -> int:
    """Values one transformer token carries: latent channels x the patch volume."""
    if vae_cfg.get("kind", "patch") != "patch":
        return None
    return 3 * int(vae_cfg.get("patch", 4)) ** 2 * int(np.prod(patch_size))


@pytest.mark.parametrize("name", BUNDLED)
def test_teacher_width_exceeds_the_values_a_token_carries(name):
    """The cause of the noise rollouts: a token of 192 values squeezed through a 64-wide stream cannot
    pass its noise on to be removed. Each shipped config's teacher is wider than the values per token
    (the paper's Wan: 64 values into 1,536-5,120)."""
    cfg = load_config(name)
    tr = cfg["teacher"]["transformer"]
    if cfg["teacher"].get("transformer_path") or cfg["teacher"]["vae"].get("kind") != "patch":
        pytest.skip("Wan VAE latents: the width is the pretrained checkpoint's")
    values = token_values(cfg["teacher"]["vae"], tr["patch_size"])
    assert tr["num_attention_heads"] * tr["attention_head_dim"] >= 1.3 * values
