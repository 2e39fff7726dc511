"""IDM fusion (``idm.model.fusion``): early stays the paper's model, late / motion read each frame alone,
round-trip through a saved IDM, load torchvision weights, train in the pipeline, and read motion on a new scene."""

import json

import numpy as np
import pytest
import torch

from v2w_policies.models.idm import FUSIONS, IDMResNet, ResNetTrunk, load_idm
from v2w_policies.models.vae import load_diffusers_model
from v2w_policies.training.pipeline import train_idm
from v2w_policies.training.synthetic import make_episodes, micro_config

torch.set_num_threads(1)
KW = dict(out_dim=7, block="basic", layers=[1, 1], width=8, num_keypoints=4, hidden_dim=16, image_size=[32, 64])


def frames(n=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (n, 3, 32, 64, 3), dtype=torch.uint8, generator=g)


def test_early_is_the_default_and_an_idm_saved_before_the_knob_loads_unchanged(tmp_path):
    torch.manual_seed(0)
    default = IDMResNet(**KW)
    torch.manual_seed(0)
    early = IDMResNet(**KW, fusion="early")
    assert default.config.fusion == "early" and default.backbone.conv1.in_channels == 9
    assert default.head[0].in_features == 2 * KW["num_keypoints"]
    assert {k: v.shape for k, v in default.state_dict().items()} == {k: v.shape for k, v in early.state_dict().items()}
    assert all(torch.equal(v, early.state_dict()[k]) for k, v in default.state_dict().items())
    default.save_pretrained(tmp_path / "old")
    cfg = json.loads((tmp_path / "old" / "config.json").read_text())
    assert cfg.pop("fusion") == "early"
    (tmp_path / "old" / "config.json").write_text(json.dumps(cfg))  # a checkpoint from before the knob
    old = load_diffusers_model(IDMResNet, str(tmp_path / "old")).eval()
    assert old.config.fusion == "early"
    with torch.no_grad():
        assert torch.equal(old(frames()), default.eval()(frames()))


@pytest.mark.parametrize("fusion", ["late", "motion"])
def test_late_fusion_round_trips_through_a_saved_idm(tmp_path, fusion):
    torch.manual_seed(0)
    m = IDMResNet(**KW, fusion=fusion).eval()
    assert m.backbone.conv1.in_channels == 3  # one RGB frame per trunk pass: torchvision's conv1 layout
    assert m.head[0].in_features == 2 * KW["num_keypoints"] * (3 if fusion == "late" else 2)
    m.save_pretrained(tmp_path / "m" / "action" / "model")
    assert json.loads((tmp_path / "m" / "action" / "model" / "config.json").read_text())["fusion"] == fusion
    back = load_idm(str(tmp_path / "m"), "action")
    assert back.config.fusion == fusion and back.fusion == fusion
    with torch.no_grad():
        assert torch.equal(back(frames()), m(frames()))
    video = frames(1)[0, 0].numpy()[None].repeat(9, 0)
    assert back.label_video(video, batch_size=4).shape == (9, 7)


@pytest.mark.parametrize("saved, asked", [("state", "action"), ("action", "state")])
def test_a_single_model_folder_of_the_other_target_is_refused(tmp_path, saved, asked):
    IDMResNet(**KW, target=saved).save_pretrained(tmp_path / "model")
    assert load_idm(str(tmp_path), saved).config.target == saved
    with pytest.raises(FileNotFoundError, match=f"no {asked} IDM under .*holds the {saved} IDM"):
        load_idm(str(tmp_path), asked)


def test_bad_fusion_names_the_valid_choices():
    with pytest.raises(ValueError, match="early, late, motion"):
        IDMResNet(**KW, fusion="middle")
    assert FUSIONS == ("early", "late", "motion")


def test_late_fusion_loads_torchvision_conv1_as_it_is():
    torch.manual_seed(0)
    src = ResNetTrunk("basic", [1, 1], 8)
    torch.nn.init.normal_(src.conv1.weight)
    sd = {**src.state_dict(), "fc.weight": torch.zeros(10, 16), "fc.bias": torch.zeros(10)}
    early, late = IDMResNet(**KW), IDMResNet(**KW, fusion="late")
    for m in (early, late):
        info = m.load_torchvision_weights(sd)
        assert info["missing"] == [] and info["unexpected"] == []
    assert torch.equal(late.backbone.conv1.weight, src.conv1.weight)
    assert torch.allclose(early.backbone.conv1.weight[:, 3:6], src.conv1.weight / 3)


def test_late_fusion_features_are_keypoint_displacements_in_pixels():
    """A static clip has zero displacement, so a motion-only IDM gives the same output for any static scene;
    a frame shifted by whole pixels moves the keypoints of a shift-equivariant map by about that many pixels."""
    torch.manual_seed(0)
    m = IDMResNet(**KW, fusion="motion").eval()
    a, b = frames(1, 1)[:, :1].repeat(1, 3, 1, 1, 1), frames(1, 2)[:, :1].repeat(1, 3, 1, 1, 1)
    with torch.no_grad():
        feats = m.motion_features(m._prep(a))
        assert feats.shape == (1, 4 * KW["num_keypoints"]) and torch.equal(feats, torch.zeros_like(feats))
        assert torch.allclose(m(a), m(b))
        late = IDMResNet(**KW, fusion="late").eval()
        tail = late.motion_features(late._prep(a))[:, 4 * KW["num_keypoints"]:]  # the centre frame's keypoints
        assert tail.abs().max() <= 1.0 and tail.abs().max() > 0


def test_pipeline_trains_a_late_fusion_idm(tmp_path):
    eps = make_episodes(4, length=8)
    cfg = micro_config(**{"idm.train.steps": 2, "idm.train.eval_every": 2, "idm.model.fusion": "late"})
    res = train_idm(eps, cfg, str(tmp_path), "action")
    assert np.isfinite(res["best"]["val_loss"]) and res["model"].config.fusion == "late"
    assert load_idm(str(tmp_path), "action").backbone.conv1.in_channels == 3


# -- behaviour: a blob moving over one background; read on another ----------------------------------------------
S = 24


def background(seed):
    r = np.random.default_rng(seed)
    return np.kron(r.uniform(40, 200, (6, 6, 3)), np.ones((4, 4, 1))) + r.normal(0, 10, (S, S, 3))


def blob_windows(bg, n, rng):
    """``n`` windows (t-d, t, t+d) of a red Gaussian blob moving by ``v`` pixels per frame over ``bg``; target v."""
    v, p = rng.uniform(-2, 2, (n, 2)), rng.uniform(6, S - 7, (n, 2))
    yy, xx = np.mgrid[0:S, 0:S]
    out = np.empty((n, 3, S, S, 3), np.float32)
    for k, c in enumerate((p - v, p, p + v)):
        a = np.exp(-((xx[None] - c[:, 0, None, None]) ** 2 + (yy[None] - c[:, 1, None, None]) ** 2) / 4.5)[..., None]
        out[:, k] = bg[None] * (1 - a) + np.array([255.0, 0, 0]) * a
    return torch.from_numpy(np.clip(out, 0, 255).astype(np.uint8)), torch.from_numpy(v.astype(np.float32))


def train_blob_idm(fusion, steps=200, seed=1):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    m = IDMResNet(out_dim=2, block="basic", layers=[1, 1], width=8, num_keypoints=8, hidden_dim=64, dropout=0.0,
                  stem_pool=False, image_size=[S, S], fusion=fusion)
    m.target_std.fill_(1.2)  # v ~ U[-2, 2]: std 1.15
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    bg = background(1)
    for _ in range(steps):
        x, y = blob_windows(bg, 32, rng)
        loss = m.loss(x, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    m.eval()
    return {name: float((m.predict(x) - y).abs().mean()) for name, (x, y) in
            (("seen", blob_windows(bg, 256, np.random.default_rng(99))),
             ("new", blob_windows(background(2), 256, np.random.default_rng(99))))}


def test_late_fusion_reads_the_motion_on_a_new_background_where_early_fusion_does_not():
    """Both fusions learn the blob's displacement on the training background (L1 well under the constant
    predictor's ~0.99 px); on a background never seen, late fusion keeps most of it (measured 0.34 px) while
    early fusion, whose first conv mixes the three frames with the scene, is near the constant (0.85 px)."""
    const = float(blob_windows(background(2), 256, np.random.default_rng(99))[1].abs().mean())
    late, early = train_blob_idm("late"), train_blob_idm("early")
    assert late["seen"] < 0.1 * const and early["seen"] < 0.2 * const
    assert late["new"] < 0.5 * const
    assert late["new"] < 0.6 * early["new"]


def test_memory_plan_counts_the_late_fusion_trunk_three_times():
    """Late fusion runs the trunk on each of the three frames: the plan counts three times the activations."""
    import copy

    from v2w_policies.configs import load_config
    from v2w_policies.training.memory_plan import plan

    cfg = load_config("paper")
    late = copy.deepcopy(cfg)
    late["idm"]["model"]["fusion"] = "late"
    early_s, late_s = ({s.name.split(" (")[0]: s for s in plan(c, 8, 80)}["IDM training"] for c in (cfg, late))
    assert late_s.act_per_sample == pytest.approx(3 * early_s.act_per_sample)


def test_agentview_idm_reads_only_the_left_half():
    """``idm.model.views: agentview``: the wrist half of ``[agentview | wrist]`` does not change a label;
    with ``both`` it does. Unknown views name the valid ones, in the model and in the config schema."""
    torch.manual_seed(0)
    x = torch.randint(0, 256, (2, 3, 32, 64, 3), dtype=torch.uint8)
    other_wrist = x.clone()
    other_wrist[..., 32:, :] = torch.randint(0, 256, other_wrist[..., 32:, :].shape, dtype=torch.uint8)
    other_agentview = x.clone()
    other_agentview[..., :32, :] = 255 - other_agentview[..., :32, :]
    for views, wrist_matters in (("agentview", False), ("both", True)):
        m = IDMResNet(**{**KW, "image_size": (32, 64)}, views=views).eval()
        with torch.no_grad():
            y, y_wrist, y_agent = m(x), m(other_wrist), m(other_agentview)
        assert torch.allclose(y, y_wrist) is not wrist_matters, views
        assert not torch.allclose(y, y_agent), views
    with pytest.raises(ValueError, match="valid: both, agentview"):
        IDMResNet(**KW, views="wrist")
    from v2w_policies.configs import apply_overrides, load_config

    cfg = apply_overrides(load_config("tiny"), ["idm.model.views=agentview"])
    assert cfg["idm"]["model"]["views"] == "agentview"
    with pytest.raises(ValueError, match="views"):
        apply_overrides(load_config("tiny"), ["idm.model.views=wrist"])
