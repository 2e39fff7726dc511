"""The paper-scale code path at narrow width: same structure as the paper config, every stage runs."""

import numpy as np
import pytest
import torch

from v2w_policies.configs import load_config
from v2w_policies.training.paper_path import (
    NARROW,
    narrow_paper_config,
    point_at_weights,
    run_paper_path,
    write_local_weights,
)
from v2w_policies.training.synthetic import make_episodes

torch.set_num_threads(1)


def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        out.update(_flatten(v, key + ".") if isinstance(v, dict) else {key: v})
    return out


def test_narrowing_changes_sizes_only():
    paper, narrow = _flatten(load_config("paper")), _flatten(narrow_paper_config())
    assert set(paper) == set(narrow)
    allowed = set()
    for key, val in NARROW.items():
        allowed |= {f"{key}.{k}" for k in val} if isinstance(val, dict) else {key}
    changed = {k for k in paper if paper[k] != narrow[k]} - {"name"}
    assert changed <= allowed, changed - allowed
    # the structural choices the check is about
    for key in (
        "student.vae.wan_config.z_dim",
        "student.vae.wan_config.is_residual",
        "student.vae.wan_config.patch_size",
        "teacher.vae.wan_config.z_dim",
        "teacher.transformer.in_channels",
        "student.model.chunk_size",
        "student.model.patch_size",
        "text_encoder.kind",
        "text_encoder.tokens",
        "idm.model.block",
        "student.train.dtype",
        "teacher.train.dtype",
        "teacher.cfg_language",
        "student.lambda_pseudo",
    ):
        assert narrow[key] == paper[key], key
    with pytest.raises(ValueError, match="not keys of the paper config"):
        narrow_paper_config(**{"student.model": {"hidden": 3}})


def test_missing_weights_folder_names_the_layout(tmp_path):
    with pytest.raises(FileNotFoundError, match="Wan2.2-TI2V-5B-Diffusers"):
        point_at_weights(load_config("paper"), str(tmp_path))


def test_paper_code_path_runs_every_stage_at_narrow_width(tmp_path):
    eps = make_episodes(3, length=40, size=32)
    cfg = narrow_paper_config()
    paths = write_local_weights(cfg, str(tmp_path / "weights"), [e.instruction for e in eps])
    assert cfg["student"]["video_expert_path"] == paths["student"] and cfg["text_encoder"]["path"] == paths["teacher"]
    rep = run_paper_path(cfg, str(tmp_path / "work"), eps, "cpu", log=lambda *_: None)
    st = rep["stages"]
    # Wan2.1-I2V shape: 16 noisy + 4 mask + 16 condition input channels (zero in LVP's diffusion-forcing mode),
    # 16-channel latents, CLIP image tokens on
    assert st["teacher"]["in_channels"] == 36 and st["teacher"]["vae_latent_channels"] == 16
    assert st["teacher"]["image_tokens"] and np.isfinite(st["teacher"]["loss"])
    # the student sees the 48-channel TI2V latents (4x temporal): 17 frames -> 5 latent frames
    assert st["student"]["latent_channels"] == 48 and st["distill"]["latents"][:2] == [48, 5]
    assert st["distill"]["actions"] == [17, 7]
    assert st["distill"]["teacher_released"]  # not kept on the device through the student stage
    # executes 10 of its 32-action chunk (paper silent; Fast-WAM's LIBERO replan_steps 10)
    assert st["policies"]["chunk"] == {"vid2wam": [10, 7], "teacher-idm": [8, 7]}
    # the student's video expert started from the Wan folder's weights
    from safetensors.torch import load_file

    wan = load_file(str(tmp_path / "weights" / "Wan2.2-TI2V-5B-Diffusers" / "transformer" /
                        "diffusion_pytorch_model.safetensors"))
    ckpt = load_file(str(tmp_path / "work" / "student" / "model" / "diffusion_pytorch_model.safetensors"))
    w0, w1 = wan["blocks.0.attn1.to_q.weight"], ckpt["blocks.0.attn1.to_q.weight"]
    assert w0.shape == w1.shape and (w0 - w1).abs().max() < 0.05  # 2 small updates from the loaded weights


def test_cli_weights_root_fills_the_paper_paths(tmp_path):
    import argparse

    from v2w_cli.train import _setup

    for sub in ("Wan2.2-TI2V-5B-Diffusers", "Wan2.1-I2V-14B-Diffusers"):
        (tmp_path / sub).mkdir()
    args = argparse.Namespace(config="paper", weights_root=str(tmp_path), overrides=["student.train.steps=3"],
                              seed=None, device="cpu", data=None)
    cfg, _ = _setup(args)
    assert cfg["teacher"]["transformer_path"] == str(tmp_path / "Wan2.1-I2V-14B-Diffusers")
    assert (
        cfg["student"]["video_expert_path"]
        == cfg["student"]["vae"]["wan_path"]
        == str(tmp_path / "Wan2.2-TI2V-5B-Diffusers")
    )
    assert cfg["text_encoder"]["path"] == cfg["teacher"]["image_encoder_path"] and cfg["student"]["train"]["steps"] == 3
    # the IDM starts from ImageNet at paper scale, BF16 on GPU (paper App. A, tab:idm_hparams)
    assert cfg["idm"]["pretrained"] == str(tmp_path / "resnet50-0676ba61.pth")
    assert cfg["idm"]["train"]["dtype"] == "bfloat16"
