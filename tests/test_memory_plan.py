"""``v2w plan``: closed-form parameter counts against the models built on the meta device, and the
paper config's verdicts (fits eight 80 GB GPUs for every stage; one needs optimizer offload)."""

import subprocess
import sys

import pytest

from v2w_policies.configs import load_config
from v2w_policies.training.memory_plan import plan, student_params, wan_params


@pytest.fixture(scope="module")
def meta():
    sys.path.insert(0, "benchmarks")
    from paper_path import meta_counts

    return meta_counts()


def test_parameter_counts_match_the_meta_device_models(meta):
    cfg = load_config("paper")
    st = student_params(cfg["student"]["model"], 48, 4096)
    assert st["total"] == meta["student_params"] and st["adapters"] == meta["adapter_params"]
    assert wan_params(cfg["teacher"]["transformer"], 16, 4096)["transformer"] == meta["teacher_params"]
    stages = {s.name.split(" (")[0]: s for s in plan(cfg, 8, 80)}
    assert stages["student training"].trainable == meta["student_params"]
    assert stages["teacher training"].trainable == meta["teacher_params"]


@pytest.mark.parametrize("variant,adapters,experts", [("fastwam", False, 1), ("dual-action-dit", False, 2)])
def test_variant_counts_match_meta(variant, adapters, experts):
    from v2w_policies.training.pipeline import build_student

    cfg = load_config("paper")
    m = build_student(cfg, variant, 7, 8, 4096, 48, meta=True)
    want = sum(p.numel() for p in m.parameters())
    assert student_params(cfg["student"]["model"], 48, 4096, use_adapters=adapters,
                          num_action_experts=experts)["total"] == want


def test_paper_config_fits_eight_80gb_gpus_and_says_what_one_needs():
    cfg = load_config("paper")
    eight = plan(cfg, 8, 80)
    assert len(eight) == 5 and all(s.largest_micro_batch(80) >= 1 for s in eight)
    one = {s.name.split(" (")[0]: s for s in plan(cfg, 1, 80)}
    assert one["teacher training"].largest_micro_batch(80) == 0  # 16.4B x 16 bytes of state
    assert one["student training"].largest_micro_batch(80) == 0
    offload = {s.name.split(" (")[0]: s for s in plan(cfg, 1, 80, cpu_offload=True)}
    assert offload["teacher training"].largest_micro_batch(80) >= 1
    assert offload["teacher training"].host_bytes == pytest.approx(16 * one["teacher training"].trainable)
    # Sharding divides the state: 8 GPUs hold an eighth of the weights, gradients and AdamW moments each.
    t8 = {s.name.split(" (")[0]: s for s in eight}["teacher training"]
    assert t8.optim_bytes * 8 == pytest.approx(one["teacher training"].optim_bytes)


def test_v2w_plan_command_prints_every_stage():
    out = subprocess.run(
        [sys.executable, "-m", "v2w_cli", "plan", "--config", "paper", "--gpus", "8", "--gpu-mem", "80"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    for stage in ("IDM training", "teacher training", "teacher rollouts", "student training", "evaluation"):
        assert stage in out.stdout
    assert " NO" not in out.stdout and "6.02B" in out.stdout and "16.39B" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "v2w_cli", "plan", "--gpus", "0"], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode != 0 and "--gpus must be >= 1" in bad.stderr


def test_tiny_config_counts_match_the_models():
    from v2w_policies.training.pipeline import build_student, build_teacher

    cfg = load_config("tiny")
    z = 3 * cfg["student"]["vae"]["patch"] ** 2
    m = build_student(cfg, "vid2wam", 7, 8, 384, z, meta=True)
    assert student_params(cfg["student"]["model"], z, 384)["total"] == sum(p.numel() for p in m.parameters())
    t = build_teacher(cfg).transformer
    zt = 3 * cfg["teacher"]["vae"]["patch"] ** 2
    assert wan_params(cfg["teacher"]["transformer"], zt, 384)["transformer"] == sum(p.numel() for p in t.parameters())
    assert len(plan(cfg, 1, 16)) == 5


def test_idm_estimate_follows_the_stem_pool_as_the_real_trunk_does():
    """``idm.model.stem_pool: false`` grows the IDM's activations by what the real ResNet-50 trunk shows."""
    import copy

    import torch

    from v2w_policies.models.idm import ResNetTrunk

    cfg = load_config("paper")
    no_pool = copy.deepcopy(cfg)
    no_pool["idm"]["model"]["stem_pool"] = False
    idm_act = [{s.name.split(" (")[0]: s for s in plan(c, 8, 80)}["IDM training"].act_per_sample
               for c in (cfg, no_pool)]

    def activation_elements(stem_pool):  # every module output of the trunk on one 9-channel sample
        trunk, total = ResNetTrunk("bottleneck", [3, 4, 6, 3], 64, in_channels=9, stem_pool=stem_pool), []
        for m in trunk.modules():
            if not list(m.children()):
                m.register_forward_hook(lambda _m, _i, out: total.append(out.numel()))
        with torch.no_grad():
            trunk(torch.zeros(1, 9, 112, 224))  # half the paper's 224 x 448: the ratio does not depend on it
        return sum(total)

    real = activation_elements(False) / activation_elements(True)
    assert 3.0 < real < 4.0  # 3.75 (the plan says 4: the stages dominate)
    assert idm_act[1] / idm_act[0] == pytest.approx(real, rel=0.25)
