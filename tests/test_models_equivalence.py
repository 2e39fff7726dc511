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


# ----------------------------------------------------------------------------- teacher: Wan2.1-I2V
I2V = dict(patch_size=(1, 2, 2), num_attention_heads=2, attention_head_dim=8, in_channels=36, out_channels=16,
           text_dim=16, freq_dim=16, ffn_dim=32, num_layers=2, cross_attn_norm=True, qk_norm="rms_norm_across_heads",
           eps=1e-6, image_dim=1280, added_kv_proj_dim=16, rope_max_seq_len=64)


def i2v_inputs(seed=3):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(2, 36, 3, 4, 6, generator=g)
    t = torch.rand(2, generator=g) * 1000
    text = torch.randn(2, 512, 16, generator=g)  # Wan splits image tokens off after 512 text tokens
    image = torch.randn(2, 7, 1280, generator=g)
    return x, t, text, image


def test_teacher_loader_gives_the_diffusers_wan_i2v_function(tmp_path):
    from diffusers import WanTransformer3DModel

    from v2w_policies.models.teacher import build_wan_transformer

    torch.manual_seed(0)
    wan = WanTransformer3DModel(**I2V).eval()
    perturb_(wan, std=0.05)
    wan.save_pretrained(tmp_path / "i2v" / "transformer")
    ours = build_wan_transformer({}, 16, 16, path=str(tmp_path / "i2v")).eval()
    x, t, text, image = i2v_inputs()
    with torch.no_grad():
        ref = wan(x, t, text, encoder_hidden_states_image=image, return_dict=False)[0]
        got = ours(x, t, text, encoder_hidden_states_image=image, return_dict=False)[0]
    err = rel_err(got, ref)
    print(f"teacher loader vs diffusers Wan2.1-I2V: relative L2 error {err:.2e}")
    assert err <= 1e-6


def original_wan_i2v_state_dict(dim=16, ffn=32, layers=2, in_dim=36, out_dim=16, text_dim=16, freq_dim=16, seed=0):
    """Random tensors under the names and shapes of the original Wan2.1 ``WanModel`` (LVP's teacher class,
    ``algorithms/wan/modules/model.py``), model type i2v, patch (1, 2, 2)."""
    g = torch.Generator().manual_seed(seed)
    shapes = {
        "patch_embedding.weight": (dim, in_dim, 1, 2, 2), "patch_embedding.bias": (dim,),
        "text_embedding.0.weight": (dim, text_dim), "text_embedding.0.bias": (dim,),
        "text_embedding.2.weight": (dim, dim), "text_embedding.2.bias": (dim,),
        "time_embedding.0.weight": (dim, freq_dim), "time_embedding.0.bias": (dim,),
        "time_embedding.2.weight": (dim, dim), "time_embedding.2.bias": (dim,),
        "time_projection.1.weight": (6 * dim, dim), "time_projection.1.bias": (6 * dim,),
        "head.head.weight": (out_dim * 4, dim), "head.head.bias": (out_dim * 4,), "head.modulation": (1, 2, dim),
        "img_emb.proj.0.weight": (1280,), "img_emb.proj.0.bias": (1280,),
        "img_emb.proj.1.weight": (1280, 1280), "img_emb.proj.1.bias": (1280,),
        "img_emb.proj.3.weight": (dim, 1280), "img_emb.proj.3.bias": (dim,),
        "img_emb.proj.4.weight": (dim,), "img_emb.proj.4.bias": (dim,),
    }
    for i in range(layers):
        b = f"blocks.{i}."
        for attn in ("self_attn", "cross_attn"):
            for p in ("q", "k", "v", "o"):
                shapes[f"{b}{attn}.{p}.weight"], shapes[f"{b}{attn}.{p}.bias"] = (dim, dim), (dim,)
            shapes[f"{b}{attn}.norm_q.weight"] = shapes[f"{b}{attn}.norm_k.weight"] = (dim,)
        for p in ("k_img", "v_img"):
            shapes[f"{b}cross_attn.{p}.weight"], shapes[f"{b}cross_attn.{p}.bias"] = (dim, dim), (dim,)
        shapes[f"{b}cross_attn.norm_k_img.weight"] = (dim,)
        shapes[f"{b}norm3.weight"] = shapes[f"{b}norm3.bias"] = (dim,)
        shapes[f"{b}ffn.0.weight"], shapes[f"{b}ffn.0.bias"] = (ffn, dim), (ffn,)
        shapes[f"{b}ffn.2.weight"], shapes[f"{b}ffn.2.bias"] = (dim, ffn), (dim,)
        shapes[f"{b}modulation"] = (1, 6, dim)
    sd = {}
    for k, s in shapes.items():
        v = torch.randn(*s, generator=g) * 0.1
        sd[k] = v + 1.0 if k.endswith(("norm_q.weight", "norm_k.weight", "norm_k_img.weight", "norm3.weight")) else v
    return sd


def test_lvp_checkpoint_converts_to_the_wan_function(tmp_path):
    """LVP's Lightning checkpoint (``state_dict`` of ``model.``-prefixed original-layout tensors, as its
    ``_load_tuned_state_dict`` reads it) -> our teacher, compared with diffusers' own converter of the
    original Wan layout (``convert_wan_transformer_to_diffusers``, used by ``from_single_file``)."""
    from diffusers import WanTransformer3DModel
    from diffusers.loaders.single_file_utils import convert_wan_transformer_to_diffusers

    from v2w_policies.models.teacher import convert_lvp_checkpoint, load_lvp_transformer

    original = original_wan_i2v_state_dict()
    ckpt = {"state_dict": {**{f"model.{k}": v for k, v in original.items()},
                           "vae.encoder.conv1.weight": torch.zeros(1)},  # other modules of the Lightning module
            "epoch": 3, "global_step": 1200}
    torch.save(ckpt, tmp_path / "lvp.ckpt")
    ours = load_lvp_transformer({k: v for k, v in I2V.items()}, 16, 16, str(tmp_path / "lvp.ckpt")).eval()
    ref = WanTransformer3DModel(**I2V).eval()
    converted = convert_wan_transformer_to_diffusers({k: v.clone() for k, v in original.items()})
    ref.load_state_dict(converted, strict=True)
    assert set(convert_lvp_checkpoint(ckpt)) == set(converted)
    x, t, text, image = i2v_inputs()
    with torch.no_grad():
        a = ours(x, t, text, encoder_hidden_states_image=image, return_dict=False)[0]
        b = ref(x, t, text, encoder_hidden_states_image=image, return_dict=False)[0]
    err = rel_err(a, b)
    print(f"LVP converter vs diffusers' original-Wan converter: relative L2 error {err:.2e}")
    assert err <= 1e-6
    import pytest

    with pytest.raises(ValueError, match="no diffusers counterpart"):
        convert_lvp_checkpoint({"model.blocks.0.self_attn.qkv.weight": torch.zeros(1)})
    with pytest.raises(FileNotFoundError, match="no LVP checkpoint"):
        convert_lvp_checkpoint(str(tmp_path / "missing.ckpt"))


# ----------------------------------------------------------------------------- encoders
def test_umt5_text_features_equal_the_wan_pipelines(tmp_path):
    """Our per-token UMT5 features == diffusers' Wan pipeline text embedding (trimmed, zero-padded)."""
    from types import SimpleNamespace

    from diffusers import WanImageToVideoPipeline
    from transformers import UMT5Config, UMT5EncoderModel

    from v2w_policies.models.text import TextEncoder
    from v2w_policies.training.paper_path import _word_tokenizer

    texts = ["pick up the black bowl and place it on the plate", "open the top drawer"]
    tok = _word_tokenizer(" ".join(texts).split())
    tok.save_pretrained(tmp_path / "wan" / "tokenizer")
    torch.manual_seed(0)
    enc = UMT5EncoderModel(UMT5Config(vocab_size=len(tok), d_model=32, d_kv=8, d_ff=64, num_layers=2, num_heads=4,
                                      relative_attention_num_buckets=8, pad_token_id=0, eos_token_id=1,
                                      decoder_start_token_id=0)).eval()
    enc.save_pretrained(tmp_path / "wan" / "text_encoder")
    ours = TextEncoder("umt5", dim=32, path=str(tmp_path / "wan"), tokens=16).encode(texts)
    pipe = SimpleNamespace(tokenizer=tok, text_encoder=enc, _execution_device=torch.device("cpu"))
    with torch.no_grad():
        ref = WanImageToVideoPipeline._get_t5_prompt_embeds(pipe, texts, max_sequence_length=16,
                                                            device=torch.device("cpu"), dtype=torch.float32)
    err = rel_err(ours, ref)
    print(f"UMT5 text features vs diffusers Wan pipeline: relative L2 error {err:.2e}")
    assert ours.shape == ref.shape == (2, 16, 32) and err <= 1e-5
    assert ours[1, 5:].abs().max() == 0  # zero padding after the 4 words


def test_clip_image_tokens_equal_the_wan_i2v_pipelines(tmp_path):
    """Our CLIP image tokens == diffusers' Wan I2V ``encode_image`` (CLIPImageProcessor + penultimate layer)."""
    from types import SimpleNamespace

    import numpy as np
    from diffusers import WanImageToVideoPipeline
    from transformers import CLIPImageProcessor, CLIPVisionConfig, CLIPVisionModel

    from v2w_policies.models.teacher import VideoTeacher

    torch.manual_seed(0)
    clip = CLIPVisionModel(CLIPVisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=3,
                                            num_attention_heads=2, image_size=32, patch_size=8,
                                            projection_dim=16)).eval()
    teacher = VideoTeacher.__new__(VideoTeacher)  # only the image path: no transformer / VAE needed
    torch.nn.Module.__init__(teacher)
    teacher.image_encoder, teacher.uses_image = clip, True
    teacher.transformer = torch.nn.Linear(1, 1)  # device lookup
    frame = np.random.default_rng(0).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)  # already CLIP-sized
    ours = teacher.image_tokens(torch.from_numpy(frame))
    proc = CLIPImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32})
    pipe = SimpleNamespace(image_processor=proc, image_encoder=clip, _execution_device=torch.device("cpu"))
    with torch.no_grad():
        ref = WanImageToVideoPipeline.encode_image(pipe, list(frame), device=torch.device("cpu"))
    err = rel_err(ours, ref)
    print(f"CLIP image tokens vs diffusers Wan I2V encode_image: relative L2 error {err:.2e}")
    assert ours.shape == ref.shape and err <= 1e-4
