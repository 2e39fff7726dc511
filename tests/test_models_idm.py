"""IDM: torchvision-compatible ResNet, 3->9 channel expansion, validation rules, learns synthetic motion."""

import numpy as np
import pytest
import torch

from v2w_policies.models.idm import (
    IDMResNet,
    ResNetTrunk,
    spatial_softmax_keypoints,
    target_space,
    val_accuracy,
    val_split_size,
    window_indices,
)
from v2w_policies.models.frames import episode_frames
from v2w_policies.training.pipeline import train_idm
from v2w_policies.training.synthetic import make_episodes, micro_config

torch.set_num_threads(1)


def count(m):
    return sum(p.numel() for p in m.parameters())


def test_trunk_matches_torchvision_resnet50_and_18():
    with torch.device("meta"):
        r50 = ResNetTrunk("bottleneck", [3, 4, 6, 3], 64)
        r18 = ResNetTrunk("basic", [2, 2, 2, 2], 64)
    # torchvision resnet50 / resnet18 parameter counts minus their fc layers (2048*1000+1000, 512*1000+1000).
    assert count(r50) == 25_557_032 - 2_049_000
    assert count(r18) == 11_689_512 - 513_000
    keys = set(r50.state_dict())
    for k in ("conv1.weight", "bn1.running_mean", "layer1.0.downsample.0.weight", "layer1.0.conv3.weight",
              "layer4.2.bn3.num_batches_tracked", "layer3.5.conv2.weight"):
        assert k in keys
    assert r50.state_dict()["layer1.0.conv1.weight"].shape == (64, 64, 1, 1)


def test_first_conv_expanded_from_pretrained():
    torch.manual_seed(0)
    src = ResNetTrunk("basic", [1, 1], 8)
    torch.nn.init.normal_(src.conv1.weight)
    sd = {**src.state_dict(), "fc.weight": torch.zeros(10, 16), "fc.bias": torch.zeros(10)}
    idm = IDMResNet(
        out_dim=7, block="basic", layers=[1, 1], width=8, num_keypoints=4, hidden_dim=16, image_size=[16, 32]
    )
    info = idm.load_torchvision_weights(sd)
    assert info["missing"] == [] and info["unexpected"] == []
    w = idm.backbone.conv1.weight
    assert w.shape == (8, 9, 7, 7)
    for k in range(3):
        assert torch.allclose(w[:, 3 * k : 3 * k + 3], src.conv1.weight / 3)
    # A static clip (three identical frames) gives the pretrained first-layer response.
    x = torch.randn(1, 3, 16, 32)
    with torch.no_grad():
        assert torch.allclose(idm.backbone.conv1(x.repeat(1, 3, 1, 1)), src.conv1(x), rtol=1e-4, atol=1e-4)


def test_spatial_softmax_finds_peak():
    f = torch.full((1, 1, 5, 7), -10.0)
    f[0, 0, 4, 6] = 10.0  # bottom-right
    kp = spatial_softmax_keypoints(f, torch.tensor(0.1))
    assert torch.allclose(kp, torch.tensor([[1.0, 1.0]]), atol=1e-3)


def test_validation_rules():
    assert val_split_size(10) == 1 and val_split_size(100) == 5 and val_split_size(10**6) == 2000
    with pytest.raises(ValueError):
        val_split_size(1)
    pred = torch.tensor([[0.0, 0.0], [0.0, 0.06]])
    assert val_accuracy(pred, torch.zeros(2, 2)) == 0.5
    assert window_indices(4, 1).tolist() == [[0, 0, 1], [0, 1, 2], [1, 2, 3], [2, 3, 3]]


def test_idm_learns_synthetic_motion(tmp_path):
    eps = make_episodes(12, length=20)
    cfg = micro_config(**{"idm.train.steps": 150, "idm.train.eval_every": 50, "idm.train.lr": 2e-3,
                          "idm.train.warmup_steps": 10})
    res = train_idm(eps, cfg, str(tmp_path), "action")
    best = res["best"]
    # Baseline: predict the training mean. Its Smooth L1 in normalised space is ~0.4 on this data.
    assert best["val_loss"] < 0.6 * 0.4, best
    model = IDMResNet.from_pretrained(tmp_path / "action" / "model")  # best-by-val-loss checkpoint
    assert model.config.out_dim == 7 and model.target_std.shape == (7,)
    frames = episode_frames(eps[0], (16, 16))  # 32 px views resized to the config's 16 px
    pred = model.label_video(frames)
    err = np.abs(pred[:, :2] - eps[0].actions[:, :2]).mean()
    base = np.abs(eps[0].actions[:, :2] - eps[0].actions[:, :2].mean(0)).mean()
    assert err < 0.6 * base, (err, base)


def test_target_space_clamps_and_snaps_the_binary_gripper(tmp_path):
    """idm.project: bounds and binary dims come from the training targets; predict() returns them."""
    y = np.array([[0.5, -1.0, 1.0], [-0.2, 1.0, -1.0], [1.0, 0.3, 1.0]])  # dim 2 is a +-1 gripper
    space = target_space(y)
    assert space == {"output_low": [-0.2, -1.0, -1.0], "output_high": [1.0, 1.0, 1.0], "binary_dims": [2]}
    model = IDMResNet(out_dim=3, frame_offset=1, block="basic", layers=[1], width=4, num_keypoints=2,
                      hidden_dim=4, image_size=[8, 16], **space)
    raw = torch.tensor([[1.3, 0.2, 0.1], [-0.5, -2.0, -0.01], [0.4, 0.9, 0.0]])
    want = torch.tensor([[1.0, 0.2, 1.0], [-0.2, -1.0, -1.0], [0.4, 0.9, 1.0]])
    assert torch.allclose(model.project(raw), want)
    with pytest.raises(ValueError, match="together"):
        IDMResNet(out_dim=3, output_low=[0.0] * 3)
    model.save_pretrained(tmp_path / "m")  # the bounds travel with the weights
    loaded = IDMResNet.from_pretrained(tmp_path / "m")
    assert loaded.config.binary_dims == [2] and loaded.project(raw).tolist() == model.project(raw).tolist()
    frames = np.random.default_rng(0).integers(0, 256, (5, 8, 16, 3), dtype=np.uint8)
    assert set(np.unique(loaded.label_video(frames)[:, 2])) <= {-1.0, 1.0}
    assert IDMResNet(out_dim=3).project(raw) is raw  # no bounds: unchanged (the default, `tiny`)


def test_train_idm_project_records_the_action_space(tmp_path):
    eps = make_episodes(4, length=8)
    for e in eps:  # a +-1 gripper command, as LIBERO's
        e.actions[:, -1] = np.where(np.arange(e.length) % 3 == 0, 1.0, -1.0)
    cfg = micro_config(**{"idm.train.steps": 2, "idm.train.eval_every": 2, "idm.project": True})
    train_idm(eps, cfg, str(tmp_path), "action")
    model = IDMResNet.from_pretrained(tmp_path / "action" / "model")
    acts = np.concatenate([e.actions for e in eps])
    assert model.config.binary_dims == [6]
    assert np.all(np.asarray(model.config.output_high) <= acts.max(0) + 1e-6)
    labels = model.label_video(episode_frames(eps[0], (16, 16)))
    assert set(np.unique(labels[:, 6])) <= {-1.0, 1.0} and labels.max() <= acts.max() + 1e-6


@pytest.mark.parametrize("layer_type,depths,width", [("bottleneck", [2, 1, 2], 8), ("basic", [1, 2], 8)])
def test_trunk_computes_transformers_resnet(layer_type, depths, width, tmp_path):
    """An outside ResNet (transformers' ResNetModel, the layout of microsoft/resnet-50) at a tiny
    random size, renamed to torchvision's layout, loads into the trunk and gives the same features."""
    from transformers import ResNetConfig, ResNetModel

    from v2w_policies.models.idm import torchvision_layout_from_transformers

    torch.manual_seed(0)
    mult = 4 if layer_type == "bottleneck" else 1
    hf = ResNetModel(ResNetConfig(num_channels=3, embedding_size=width, depths=depths, layer_type=layer_type,
                                  hidden_sizes=[width * 2**i * mult for i in range(len(depths))])).eval()
    with torch.no_grad():  # non-trivial batch-norm statistics, so a swapped bn would show
        for m in hf.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5), m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5), m.bias.uniform_(-0.2, 0.2)
    sd = torchvision_layout_from_transformers(hf.state_dict())
    ours = ResNetTrunk(layer_type, depths, width).eval()
    res = ours.load_state_dict(sd, strict=True)
    assert not res.missing_keys and not res.unexpected_keys
    x = torch.randn(2, 3, 40, 56)
    with torch.no_grad():
        ref = hf(pixel_values=x).last_hidden_state
        got = ours(x)
    assert got.shape == ref.shape
    assert float((got - ref).norm() / ref.norm()) < 1e-5
    # the IDM reads the same dict from a file (classifier-prefixed keys included) and a static clip
    # through its 9-channel first conv gives the outside model's features
    torch.save({f"resnet.{k}": v for k, v in hf.state_dict().items()}, tmp_path / "rn.pth")
    idm = IDMResNet(out_dim=4, block=layer_type, layers=depths, width=width, num_keypoints=4, hidden_dim=16).eval()
    info = idm.load_torchvision_weights(str(tmp_path / "rn.pth"))
    assert info == {"missing": [], "unexpected": []}
    with torch.no_grad():
        static = idm.backbone(x.repeat(1, 3, 1, 1))
    assert float((static - ref).norm() / ref.norm()) < 1e-4


def test_missing_pretrained_weights_name_the_path(tmp_path):
    idm = IDMResNet(out_dim=4, block="basic", layers=[1], width=8, num_keypoints=4, hidden_dim=16)
    with pytest.raises(FileNotFoundError, match="nowhere/resnet50.pth"):
        idm.load_torchvision_weights(str(tmp_path / "nowhere" / "resnet50.pth"))


def test_saturated_loss_ignores_overshoot_of_a_clipped_target(tmp_path):
    """idm.train.saturate: an output beyond the bound its target sits at costs nothing (project() clamps it
    there); short of the bound, and for targets inside the range, the loss is the plain one."""
    space = {"output_low": [-1.0, -1.0], "output_high": [1.0, 1.0], "binary_dims": [1]}
    model = IDMResNet(out_dim=2, frame_offset=1, block="basic", layers=[1], width=4, num_keypoints=2,
                      hidden_dim=4, image_size=[8, 16], **space)
    model.target_mean.copy_(torch.tensor([0.0, 0.0]))
    model.target_std.copy_(torch.tensor([0.5, 1.0]))  # bounds in normalised space: dim 0 +-2, dim 1 +-1
    target = torch.tensor([[1.0, -1.0], [0.3, 1.0], [-1.0, 1.0]])
    out = torch.tensor([[2.6, -1.7], [2.6, 0.4], [-1.5, 3.0]])
    want = torch.tensor([[2.0, -1.0], [2.6, 0.4], [-1.5, 1.0]])  # overshoot cut to the bound; the rest kept
    assert torch.allclose(model.saturated(out, target), want)
    with pytest.raises(ValueError, match="idm.project"):
        IDMResNet(out_dim=2).saturated(out, target)
    eps = make_episodes(4, length=8)
    cfg = micro_config(**{"idm.train.steps": 2, "idm.train.eval_every": 2, "idm.train.saturate": True})
    with pytest.raises(ValueError, match="idm.project=true"):
        train_idm(eps, cfg, str(tmp_path / "a"), "action")
    cfg = micro_config(**{"idm.train.steps": 2, "idm.train.eval_every": 2, "idm.train.saturate": True,
                          "idm.project": True})
    res = train_idm(eps, cfg, str(tmp_path / "b"), "action")
    assert np.isfinite(res["best"]["val_loss"]) and res["best"]["step"] == 2


def test_stem_without_max_pool_doubles_the_feature_map_and_keeps_torchvision_weights():
    """``stem_pool=False`` (``idm.model.stem_pool``) drops the stem's max-pool: the stages see twice the
    resolution; the parameters, and so the torchvision-named weights a pooled trunk loads, are the same."""
    torch.manual_seed(0)
    pooled = ResNetTrunk("basic", [1, 1], 8)
    flat = ResNetTrunk("basic", [1, 1], 8, stem_pool=False)
    assert isinstance(pooled.maxpool, torch.nn.MaxPool2d) and not isinstance(flat.maxpool, torch.nn.MaxPool2d)
    x = torch.randn(2, 3, 32, 64)
    assert pooled(x).shape == (2, 16, 4, 8)
    assert flat(x).shape == (2, 16, 8, 16)
    assert list(pooled.state_dict()) == list(flat.state_dict())
    sd = {**pooled.state_dict(), "fc.weight": torch.zeros(10, 16), "fc.bias": torch.zeros(10)}
    kw = dict(out_dim=7, block="basic", layers=[1, 1], width=8, num_keypoints=4, hidden_dim=16, image_size=[32, 64])
    default, nopool = IDMResNet(**kw), IDMResNet(**kw, stem_pool=False)
    assert default.config.stem_pool is True and nopool.config.stem_pool is False
    for idm in (default, nopool):
        info = idm.load_torchvision_weights(sd)
        assert info["missing"] == [] and info["unexpected"] == []
        for k, v in pooled.state_dict().items():
            if k != "conv1.weight":
                assert torch.equal(idm.backbone.state_dict()[k], v)
    # same weights, different architecture: the keypoints read a finer map, so the outputs differ
    nopool.load_state_dict(default.state_dict())
    frames = torch.randint(0, 256, (2, 3, 32, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        default.eval(), nopool.eval()
        assert not torch.allclose(default(frames), nopool(frames))


def test_stem_pool_round_trips_through_a_saved_idm(tmp_path):
    """The knob is part of the saved config, so a loaded IDM rebuilds the trunk it was trained with; an IDM
    saved before the knob existed (no ``stem_pool`` in its config) loads with the max-pool."""
    import json

    from v2w_policies.models.vae import load_diffusers_model

    kw = dict(out_dim=7, block="basic", layers=[1, 1], width=8, num_keypoints=4, hidden_dim=16, image_size=[32, 64])
    IDMResNet(**kw, stem_pool=False).save_pretrained(tmp_path / "nopool")
    assert not isinstance(load_diffusers_model(IDMResNet, str(tmp_path / "nopool")).backbone.maxpool,
                          torch.nn.MaxPool2d)
    IDMResNet(**kw).save_pretrained(tmp_path / "old")
    cfg = json.loads((tmp_path / "old" / "config.json").read_text())
    cfg.pop("stem_pool")
    (tmp_path / "old" / "config.json").write_text(json.dumps(cfg))
    assert isinstance(load_diffusers_model(IDMResNet, str(tmp_path / "old")).backbone.maxpool, torch.nn.MaxPool2d)
