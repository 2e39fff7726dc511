"""Student WAM: adapters, attention mask, KV cache, losses, variants, diffusers save/load."""

import pytest
import torch

from v2w_policies.models.adapters import ResidualAdapter, SourceAdapters
from v2w_policies.models.student import WAMTransformer, joint_attention_mask, shift_timesteps
from v2w_policies.training.synthetic import MICRO_STUDENT, perturb_

torch.set_num_threads(1)
B = 3


def make(**kw):
    torch.manual_seed(0)
    return WAMTransformer(**{**MICRO_STUDENT, **kw}).eval()


def inputs(seed=0, future=2):
    g = torch.Generator().manual_seed(seed)
    return dict(
        z=torch.randn(B, 12, 1 + future, 4, 8, generator=g),
        a=torch.randn(B, 6, 7, generator=g),
        s=torch.randn(B, 8, generator=g),
        text=torch.randn(B, 1, 16, generator=g),
        t=torch.rand(B, generator=g),
    )


def test_adapter_identity_at_init_and_zero_up():
    ad = ResidualAdapter(24, bottleneck=128)
    x = torch.randn(5, 7, 24)
    assert torch.equal(ad(x), x)
    assert ad.up.weight.abs().sum() == 0 and ad.down.out_features == 128
    both = SourceAdapters(24)
    assert torch.equal(both(x, "real"), x) and torch.equal(both(x, "pseudo"), x)
    with pytest.raises(ValueError, match="valid sources"):
        both(x, "fake")


def test_adapters_identity_in_model_and_only_real_at_inference():
    m = make()
    x = inputs()
    with torch.no_grad():
        perturb_(m.action_streams)  # non-trivial action head
        r = m(x["z"], x["t"], x["a"], x["t"], x["s"], x["text"], source="real")[1]
        p = m(x["z"], x["t"], x["a"], x["t"], x["s"], x["text"], source="pseudo")[1]
    assert torch.allclose(r, p)  # both adapters are the identity at init
    first = x["z"][:, :, :1]
    ref = m.sample_actions(first, x["s"], x["text"], num_steps=3, generator=torch.Generator().manual_seed(1))
    perturb_(m.adapter_in.pseudo, std=0.5)
    perturb_(m.adapter_out.pseudo, std=0.5)
    same = m.sample_actions(first, x["s"], x["text"], num_steps=3, generator=torch.Generator().manual_seed(1))
    assert torch.equal(ref, same)  # pseudo adapters never run at inference
    perturb_(m.adapter_out.real, std=0.5)
    diff = m.sample_actions(first, x["s"], x["text"], num_steps=3, generator=torch.Generator().manual_seed(1))
    assert not torch.allclose(ref, diff)  # the real one does


def test_dual_action_dit_uses_real_expert_at_inference():
    m = make(use_adapters=False, num_action_experts=2)
    perturb_(m.action_streams[0])
    x = inputs()
    first = x["z"][:, :, :1]
    ref = m.sample_actions(first, x["s"], x["text"], num_steps=2, generator=torch.Generator().manual_seed(1))
    perturb_(m.action_streams[1], std=0.5)
    assert torch.equal(ref, m.sample_actions(first, x["s"], x["text"], num_steps=2,
                                             generator=torch.Generator().manual_seed(1)))
    assert not hasattr(m, "adapter_in")


def test_attention_mask_structure():
    m = joint_attention_mask(n_first=2, n_future=3, n_action=2)
    v, f, a = slice(0, 5), slice(2, 5), slice(5, 7)
    assert m[2:5, 0:5].all()  # future video -> all video
    assert m[0:2, 0:2].all() and not m[0:2, 2:5].any()  # first frame -> first frame only
    assert not m[v, a].any()  # video never sees actions
    assert m[a, a].all() and m[a, 0:2].all()  # actions -> actions + first frame
    assert not m[a, f].any()  # ...never the future video


def test_attention_mask_behaviour():
    m = make()
    perturb_(m)
    x = inputs()
    with torch.no_grad():
        v0, a0 = m(x["z"], x["t"], x["a"], x["t"], x["s"], x["text"])
        z2 = x["z"].clone()
        z2[:, :, 1:] += 1.0  # change the future video
        v1, a1 = m(z2, x["t"], x["a"], x["t"], x["s"], x["text"])
        v2, a2 = m(x["z"], x["t"], x["a"] + 1.0, x["t"], x["s"], x["text"])  # change the actions
        z3 = x["z"].clone()
        z3[:, :, :1] += 1.0  # change the first frame
        v3, a3 = m(z3, x["t"], x["a"], x["t"], x["s"], x["text"])
    assert torch.allclose(a0, a1, atol=1e-6)  # actions don't see the future
    assert not torch.allclose(v0, v1)
    assert torch.allclose(v0, v2, atol=1e-6)  # video doesn't see actions
    assert not torch.allclose(a0, a3) and not torch.allclose(v0, v3)


def test_kv_cached_inference_equals_uncached():
    m = make()
    perturb_(m)
    x = inputs()
    first = x["z"][:, :, :1]
    with torch.no_grad():
        cache = m.encode_context(first, x["text"], state=x["s"])  # proprio is a context token of both experts
        cached = m.action_velocity_cached(cache, x["a"], x["t"], x["s"], x["text"])
        full = m(first, torch.zeros(B), x["a"], x["t"], x["s"], x["text"], predict_video=False)[1]
        with_future = m(x["z"], x["t"], x["a"], x["t"], x["s"], x["text"])[1]
    assert torch.allclose(cached, full, atol=1e-5)
    assert torch.allclose(cached, with_future, atol=1e-5)  # future tokens present or not: same action output
    a1 = m.sample_actions(first, x["s"], x["text"], num_steps=4, generator=torch.Generator().manual_seed(3))
    a2 = m.sample_actions(first, x["s"], x["text"], num_steps=4, generator=torch.Generator().manual_seed(3),
                          use_cache=False)
    assert a1.shape == (B, 6, 7) and torch.allclose(a1, a2, atol=1e-5) and a1.std() > 0


def test_time_shift():
    t = torch.tensor([0.0, 0.5, 1.0])
    assert torch.allclose(shift_timesteps(t, 5.0), torch.tensor([0.0, 5 * 0.5 / (1 + 4 * 0.5), 1.0]))


def batch(seed=0):
    x = inputs(seed)
    mask = torch.ones(B, 3)
    mask[0, 2] = 0  # a padded future frame
    am = torch.ones(B, 6)
    am[1, 4:] = 0
    return {"latents": x["z"], "latent_mask": mask, "actions": x["a"], "action_mask": am, "state": x["s"],
            "text": x["text"]}


@pytest.mark.parametrize("variant", [dict(), dict(use_adapters=False, num_action_experts=2)])
def test_few_steps_reduce_each_loss(variant):
    m = make(**variant).train()
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    real, pseudo = batch(0), batch(1)

    def losses():
        g = torch.Generator().manual_seed(123)
        # Uniform weighting: with 3 samples the time weighting can leave one loss nearly unweighted.
        lr = m.flow_matching_losses(real, "real", generator=g, loss_weighting="uniform")
        lp = m.flow_matching_losses(pseudo, "pseudo", generator=g, loss_weighting="uniform")
        return {"ra": lr["action"], "rv": lr["video"], "pa": lp["action"], "pv": lp["video"]}

    with torch.no_grad():
        before = {k: float(v) for k, v in losses().items()}
    for _ in range(40):
        opt.zero_grad()
        ls = losses()
        (ls["ra"] + ls["rv"] + 0.25 * (ls["pa"] + ls["pv"])).backward()
        opt.step()
    with torch.no_grad():
        after = {k: float(v) for k, v in losses().items()}
    for k in before:
        assert after[k] < 0.8 * before[k], (k, before[k], after[k])


def test_masked_frames_do_not_count():
    m = make()
    perturb_(m)
    b = batch()
    b["latent_mask"] = torch.ones(B, 3)
    b["latent_mask"][:, 2] = 0
    g = lambda: torch.Generator().manual_seed(5)  # noqa: E731
    l1 = m.flow_matching_losses(b, "real", generator=g())["video"]
    b2 = dict(b, latents=b["latents"].clone())
    b2["latents"][:, :, 2] = 100.0  # garbage in a masked frame: only reachable through attention keys (masked too)
    l2 = m.flow_matching_losses(b2, "real", generator=g())["video"]
    assert torch.allclose(l1, l2, atol=1e-5)


def test_save_and_load_diffusers_format(tmp_path):
    m = make()
    perturb_(m)
    m.action_mean.fill_(0.3)
    m.save_pretrained(tmp_path / "wam")
    files = {p.name for p in (tmp_path / "wam").iterdir()}
    assert {"config.json", "diffusion_pytorch_model.safetensors"} <= files
    m2 = WAMTransformer.from_pretrained(tmp_path / "wam").eval()
    x = inputs()
    with torch.no_grad():
        o1 = m(x["z"], x["t"], x["a"], x["t"], x["s"], x["text"])
        o2 = m2(x["z"], x["t"], x["a"], x["t"], x["s"], x["text"])
    assert torch.equal(o1[0], o2[0]) and torch.equal(o1[1], o2[1])
    assert torch.all(m2.action_mean == 0.3)
    m3 = WAMTransformer.from_config(m2.config)
    assert sum(p.numel() for p in m3.parameters()) == sum(p.numel() for p in m.parameters())


def test_invalid_expert_count():
    with pytest.raises(ValueError, match="Dual Action DiT"):
        make(num_action_experts=3)


def test_fastwam_timestep_weight_shape():
    from v2w_policies.models.student import fastwam_timestep_weight

    w = fastwam_timestep_weight(torch.tensor([0.0, 0.5, 1.0]), shift=5.0)
    assert w[0] < 0.01 and w[2] < 0.01 and w[1] > 1.0  # about 0 at both ends, peak mid-way
    u = torch.rand(200_000, generator=torch.Generator().manual_seed(0))
    mean = fastwam_timestep_weight(shift_timesteps(u, 5.0), shift=5.0).mean()
    assert abs(float(mean) - 1.0) < 0.01  # mean 1 under the training distribution of t
    m = make()
    with pytest.raises(ValueError, match="valid: fastwam, uniform"):
        m.flow_matching_losses(batch(), "real", loss_weighting="bell")


def test_proprio_reaches_both_experts_through_the_context():
    m = make()
    perturb_(m)
    x = inputs()
    with torch.no_grad():
        v0, a0 = m(x["z"], x["t"], x["a"], x["t"], x["s"], x["text"])
        v1, a1 = m(x["z"], x["t"], x["a"], x["t"], x["s"] + 1.0, x["text"])
    assert not torch.allclose(a0, a1) and not torch.allclose(v0, v1)


def test_action_init_from_video_interpolates_width():
    from v2w_policies.models.student import init_action_experts_from_video

    m = make()
    perturb_(m)
    info = init_action_experts_from_video(m)
    sd = m.state_dict()
    # q projection: (inner 16, video 32) -> (inner 16, action 24), input dim shrunk -> alpha sqrt(32/24)
    src, dst = sd["blocks.0.attn1.to_q.weight"], sd["action_streams.0.blocks.0.attn1.to_q.weight"]
    assert dst.shape == (16, 24)
    assert torch.allclose(dst[:, 0], src[:, 0] * (32 / 24) ** 0.5) and torch.allclose(
        dst[:, -1], src[:, -1] * (32 / 24) ** 0.5
    )
    # output projection: only the output dim shrinks -> no alpha; corner rows are the video's corner rows
    src, dst = sd["blocks.1.attn1.to_out.0.weight"], sd["action_streams.0.blocks.1.attn1.to_out.0.weight"]
    assert torch.allclose(dst[0], src[0]) and torch.allclose(dst[-1], src[-1])
    # q/k RMSNorm lives in the shared 16-wide attention space: copied as is
    assert torch.equal(sd["action_streams.0.blocks.0.attn1.norm_q.weight"], sd["blocks.0.attn1.norm_q.weight"])
    assert "action_streams.0.blocks.0.attn1.norm_q.weight" in info["copied"]
    assert "action_streams.0.embedder.time_embedder.0.weight" in info["interpolated"]
    assert not any(n.split(".")[2] in ("action_in", "head") for n in info["copied"] + info["interpolated"])
