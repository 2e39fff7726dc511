"""Outside checkpoints we claim to load compute the outside model's function.

Each test builds the outside model at a tiny random size with the outside library's own
class, loads it through our loader, and compares outputs on the same input.
"""

import torch

from v2w_policies.training.synthetic import perturb_

torch.set_num_threads(1)


def rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm())


def tiny_ti2v(seed=0):
    """A diffusers WanTransformer3DModel shaped like Wan2.2-TI2V-5B (no image branch, in = out channels)."""
    from diffusers import WanTransformer3DModel

    torch.manual_seed(seed)
    wan = WanTransformer3DModel(patch_size=(1, 2, 2), num_attention_heads=2, attention_head_dim=24, in_channels=12,
                                out_channels=12, text_dim=16, freq_dim=32, ffn_dim=64, num_layers=2,
                                cross_attn_norm=True, qk_norm="rms_norm_across_heads", eps=1e-6,
                                rope_max_seq_len=64).eval()
    perturb_(wan, std=0.05)  # zero-initialised pieces (biases, tables) must matter too
    return wan


def test_video_expert_equals_diffusers_wan_ti2v(tmp_path):
    from v2w_policies.models.student import WAMTransformer, load_wan_video_expert

    wan = tiny_ti2v()
    wan.save_pretrained(tmp_path / "wan" / "transformer")
    torch.manual_seed(1)
    ours = WAMTransformer(latent_channels=12, patch_size=(1, 2, 2), video_hidden_dim=48, video_ffn_dim=64,
                          action_hidden_dim=24, action_ffn_dim=48, num_layers=2, num_heads=2, head_dim=24,
                          text_dim=16, freq_dim=32, action_dim=7, state_dim=8, chunk_size=4,
                          first_frame_causal=False).eval()  # Wan attends bidirectionally
    info = load_wan_video_expert(ours, str(tmp_path / "wan"))
    assert not info["skipped"]
    g = torch.Generator().manual_seed(2)
    b, f, h, w = 2, 3, 6, 8
    z = torch.randn(b, 12, f, h, w, generator=g)
    text = torch.randn(b, 5, 16, generator=g)
    t = torch.rand(b, generator=g)
    # Wan2.2 TI2V timesteps: one per token, 0 on the (clean) first-frame tokens.
    per_frame = (h // 2) * (w // 2)
    tt = (t[:, None] * 1000.0).repeat(1, f * per_frame)
    tt[:, :per_frame] = 0.0
    with torch.no_grad():
        ref = wan(z, tt, text, return_dict=False)[0][:, :, 1:]
        got = ours(z, t, None, None, None, text)[0]
    err = rel_err(got, ref)
    print(f"video expert vs diffusers Wan (TI2V shape): relative L2 error {err:.2e}")
    assert got.shape == ref.shape and err <= 1e-4, err
