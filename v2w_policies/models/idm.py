"""Inverse dynamics model (paper App. A): ``a_t = q(I_{t-d}, I_t, I_{t+d})``.

Three RGB frames stacked to 9 channels go through a ResNet (written here with
torchvision's parameter names, so a real torchvision ResNet state dict loads;
ResNet-50 at paper scale, width/depth configurable), a learnable spatial
softmax and an MLP head (``fusion="early"``, the paper's architecture). With
``fusion="late"`` the same trunk (a 3-channel stem) reads each frame on its own
and the head reads the keypoints' displacements between the frames (plus the
centre frame's keypoints); ``fusion="motion"`` reads the displacements only.
Targets are normalised with training-split mean/std (buffers saved with the
weights); the loss is Smooth L1 in normalised space.
One model per target (``target="action"`` or ``"state"``).
"""

from __future__ import annotations

import os

import numpy as np
import torch
import torch.nn.functional as F
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.modeling_utils import ModelMixin
from torch import nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
BLOCKS = ("basic", "bottleneck")
# early: 9-channel stack -> trunk -> keypoints -> MLP (the paper's IDM). late: trunk + keypoints per frame, the
# MLP reads kp_t - kp_{t-d}, kp_{t+d} - kp_t and kp_t. motion: the two displacements only.
FUSIONS = ("early", "late", "motion")
VIEWS = ("both", "agentview")  # the halves of the side-by-side frames an IDM reads


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, inplanes, planes, stride=1, downsample=None, base_width=64):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x):
        idt = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(out)) + idt)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, inplanes, planes, stride=1, downsample=None, base_width=64):
        super().__init__()
        width = int(planes * base_width / 64)
        self.conv1 = nn.Conv2d(inplanes, width, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, stride, 1, bias=False)  # stride on the 3x3 (ResNet v1.5)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3 = nn.Conv2d(width, planes * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x):
        idt = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        return self.relu(self.bn3(self.conv3(out)) + idt)


class ResNetTrunk(nn.Module):
    """torchvision-compatible ResNet trunk (``conv1 bn1 layer1..layerN``), no pooling / fc.

    ``stem_pool=False`` drops the stem's 3x3 stride-2 max-pool (the max-pool has no parameters, so the
    state dict and torchvision's weights are unchanged): the stages then see twice the resolution, which
    matters for a small input (a 32 px view leaves a 4x4 map per view after a two-stage trunk with it)."""

    def __init__(self, block: str, layers, width: int = 64, in_channels: int = 3, stem_pool: bool = True):
        super().__init__()
        if block not in BLOCKS:
            raise ValueError(f"unknown ResNet block {block!r}; valid: {', '.join(BLOCKS)}")
        if not 1 <= len(layers) <= 4:
            raise ValueError(f"layers must list 1 to 4 stage depths, got {list(layers)}")
        blk = BasicBlock if block == "basic" else Bottleneck
        self.inplanes = width
        self.conv1 = nn.Conv2d(in_channels, width, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1) if stem_pool else nn.Identity()
        for i, n in enumerate(layers):
            setattr(self, f"layer{i + 1}", self._make(blk, width * 2**i, n, 1 if i == 0 else 2))
        self.num_stages = len(layers)
        self.out_channels = self.inplanes

    def _make(self, blk, planes, n, stride):
        down = None
        if stride != 1 or self.inplanes != planes * blk.expansion:
            down = nn.Sequential(
                nn.Conv2d(self.inplanes, planes * blk.expansion, 1, stride, bias=False),
                nn.BatchNorm2d(planes * blk.expansion),
            )
        mods = [blk(self.inplanes, planes, stride, down)]
        self.inplanes = planes * blk.expansion
        mods += [blk(self.inplanes, planes) for _ in range(1, n)]
        return nn.Sequential(*mods)

    def forward(self, x):
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        for i in range(self.num_stages):
            x = getattr(self, f"layer{i + 1}")(x)
        return x


def spatial_softmax_keypoints(features: torch.Tensor, temperature: torch.Tensor) -> torch.Tensor:
    """``(B, K, h, w)`` -> expected ``(x, y)`` per channel under a softmax over positions, ``(B, 2K)``."""
    b, k, h, w = features.shape
    ys = torch.linspace(-1, 1, h, device=features.device, dtype=features.dtype)
    xs = torch.linspace(-1, 1, w, device=features.device, dtype=features.dtype)
    attn = torch.softmax(features.flatten(2) / temperature, dim=-1).view(b, k, h, w)
    ex = (attn.sum(2) * xs).sum(-1)
    ey = (attn.sum(3) * ys).sum(-1)
    return torch.stack([ex, ey], -1).flatten(1)


class SpatialSoftmax(nn.Module):
    def __init__(self, in_channels: int, num_keypoints: int):
        super().__init__()
        self.keypoints = nn.Conv2d(in_channels, num_keypoints, 1)
        self.log_temperature = nn.Parameter(torch.zeros(1))  # learnable temperature

    def forward(self, x):
        return spatial_softmax_keypoints(self.keypoints(x), self.log_temperature.exp())


class IDMResNet(ModelMixin, ConfigMixin):
    """The IDM. ``forward`` takes ``(B, 3, H, W, 3)`` uint8 or float frames (t-d, t, t+d) and returns
    the *normalised* target; :meth:`predict` returns it in the original units.

    Args:
        out_dim (`int`): action or state dimension. target (`str`): "action" or "state".
        frame_offset (`int`): the stride d between the three frames (in recorded steps).
        block (`str`), layers (`list[int]`), width (`int`): ResNet shape (bottleneck, [3,4,6,3], 64 = ResNet-50).
        stem_pool (`bool`): keep the stem's max-pool (torchvision's layout, the default); False doubles the
            resolution every stage sees (same parameters, about 4x the trunk's compute).
        output_low, output_high (`list[float]`, optional): per-dimension bounds of the target space; when set,
            :meth:`predict` clamps to them (:meth:`project`). binary_dims (`list[int]`): dimensions whose target
            takes only its two bounds (LIBERO's gripper command is -1 or +1): predicted as the nearer bound.
            :func:`target_space` finds all three in the training targets (``idm.project``).
        fusion (`str`): where the three frames meet (``idm.model.fusion``). ``"early"`` (the default, the
            paper's IDM): stacked to 9 channels before the trunk. ``"late"``: the trunk (3-channel stem, the
            torchvision layout) and the spatial softmax run on each frame alone; the head reads the keypoints'
            displacements ``kp_t - kp_{t-d}`` and ``kp_{t+d} - kp_t`` in input pixels (so a sub-pixel move is
            not lost at the MLP's init) and the centre frame's keypoints. ``"motion"``: the displacements only.
            Late fusion cannot recognise a trajectory from the stacked channels: the head sees what moved.
        views (`str`): which half of the side-by-side ``[agentview | wrist]`` frames the IDM reads
            (``idm.model.views``). ``"both"`` (the default, the paper's input); ``"agentview"``: the left
            half only, so the labels do not depend on the wrist camera, the view a small video teacher
            generates worst (its wrist half decays into patch-sized blocks, leaderboards/teacher_quality.md).
    """

    @register_to_config
    def __init__(
        self,
        out_dim: int = 7,
        target: str = "action",
        frame_offset: int = 1,
        block: str = "bottleneck",
        layers: tuple = (3, 4, 6, 3),
        width: int = 64,
        num_keypoints: int = 32,
        hidden_dim: int = 512,
        dropout: float = 0.1,
        stem_pool: bool = True,
        image_size: tuple = (224, 448),
        output_low: list | None = None,
        output_high: list | None = None,
        binary_dims: tuple = (),
        fusion: str = "early",
        views: str = "both",
    ):
        super().__init__()
        if views not in VIEWS:
            raise ValueError(f"unknown IDM views {views!r} (idm.model.views); valid: {', '.join(VIEWS)}")
        if fusion not in FUSIONS:
            raise ValueError(f"unknown IDM fusion {fusion!r} (idm.model.fusion); valid: {', '.join(FUSIONS)}")
        if (output_low is None) != (output_high is None):
            raise ValueError("output_low and output_high must be given together")
        if output_low is not None and not len(output_low) == len(output_high) == out_dim:
            raise ValueError(f"output_low / output_high need {out_dim} values each")
        if binary_dims and output_low is None:
            raise ValueError("binary_dims need output_low / output_high (the two values)")
        if target not in ("action", "state"):
            raise ValueError(f"IDM target must be 'action' or 'state', got {target!r}")
        self.fusion = fusion
        in_channels = 9 if fusion == "early" else 3
        self.backbone = ResNetTrunk(block, list(layers), width, in_channels=in_channels, stem_pool=bool(stem_pool))
        self.pool = SpatialSoftmax(self.backbone.out_channels, num_keypoints)
        head_in = 2 * num_keypoints * {"early": 1, "late": 3, "motion": 2}[fusion]
        self.head = nn.Sequential(
            nn.Linear(head_in, hidden_dim), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden_dim, out_dim)
        )
        self.register_buffer("target_mean", torch.zeros(out_dim))
        self.register_buffer("target_std", torch.ones(out_dim))
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN * 3).view(1, 9, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD * 3).view(1, 9, 1, 1), persistent=False)

    def _prep(self, frames: torch.Tensor) -> torch.Tensor:
        if frames.dim() != 5 or frames.shape[1] != 3 or frames.shape[-1] != 3:
            raise ValueError(f"IDM expects frames of shape (B, 3, H, W, 3), got {tuple(frames.shape)}")
        if self.config.views == "agentview":  # the left half of [agentview | wrist]
            frames = frames[:, :, :, : frames.shape[3] // 2]
        x = frames.float() / 255.0 if frames.dtype == torch.uint8 else frames.float()
        x = x.permute(0, 1, 4, 2, 3).flatten(1, 2)  # B, 9, H, W
        return ((x - self.pixel_mean) / self.pixel_std).to(self.dtype)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        x = self._prep(frames)
        if self.fusion == "early":
            return self.head(self.pool(self.backbone(x)))
        return self.head(self.motion_features(x))

    def frame_keypoints(self, x: torch.Tensor) -> torch.Tensor:
        """Late fusion: normalised ``(B, 9, H, W)`` -> each frame's keypoints ``(B, 3, K, 2)``, ``(x, y)`` in
        the spatial softmax's [-1, 1] coordinates; the trunk reads the three frames as one batch of 3B."""
        b, _, h, w = x.shape
        return self.pool(self.backbone(x.reshape(b * 3, 3, h, w))).view(b, 3, -1, 2)

    def motion_features(self, x: torch.Tensor) -> torch.Tensor:
        """The late-fusion head's input: ``kp_t - kp_{t-d}`` and ``kp_{t+d} - kp_t`` in input pixels ([-1, 1]
        times half the input's width / height: a one-pixel move is 1), then ``kp_t`` for ``fusion="late"``."""
        kp = self.frame_keypoints(x)
        px = torch.tensor([x.shape[-1] / 2.0, x.shape[-2] / 2.0], dtype=kp.dtype, device=kp.device)
        parts = [(kp[:, 1] - kp[:, 0]) * px, (kp[:, 2] - kp[:, 1]) * px]
        if self.fusion == "late":
            parts.append(kp[:, 1])
        return torch.cat([p.flatten(1) for p in parts], 1)

    def normalize(self, y):
        return (y - self.target_mean) / self.target_std

    def denormalize(self, y):
        return y * self.target_std + self.target_mean

    def loss(self, frames, target, saturate: bool = False):
        out = self(frames)
        return F.smooth_l1_loss(self.saturated(out, target) if saturate else out, self.normalize(target))

    def saturated(self, out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Normalised outputs ``out`` as the loss sees them under ``idm.train.saturate``: where the target
        sits at a bound of the target space (a clipped command, or a binary gripper), an output beyond
        that bound counts as the bound, since :meth:`project` clamps it there anyway; so the loss only
        pulls a saturated command's output up to the bound, never back from beyond it. Needs the bounds."""
        if self.config.output_low is None:
            raise ValueError("idm.train.saturate needs the target space's bounds: set idm.project=true")
        lo = self.normalize(torch.tensor(self.config.output_low, dtype=out.dtype, device=out.device))
        hi = self.normalize(torch.tensor(self.config.output_high, dtype=out.dtype, device=out.device))
        t_lo = target <= torch.tensor(self.config.output_low, dtype=target.dtype, device=target.device)
        t_hi = target >= torch.tensor(self.config.output_high, dtype=target.dtype, device=target.device)
        return torch.where(t_hi, torch.minimum(out, hi), torch.where(t_lo, torch.maximum(out, lo), out))

    def project(self, y: torch.Tensor) -> torch.Tensor:
        """Denormalised predictions onto the target space (``output_low`` / ``output_high`` clamp, binary
        dimensions to the nearer bound); unchanged when the model has no bounds."""
        if self.config.output_low is None:
            return y
        lo = torch.tensor(self.config.output_low, dtype=y.dtype, device=y.device)
        hi = torch.tensor(self.config.output_high, dtype=y.dtype, device=y.device)
        y = torch.minimum(torch.maximum(y, lo), hi)
        binary = torch.zeros(len(lo), dtype=torch.bool, device=y.device)
        binary[list(self.config.binary_dims)] = True
        return torch.where(binary, torch.where(y >= (lo + hi) / 2, hi, lo), y)

    @torch.no_grad()
    def predict(self, frames: torch.Tensor) -> torch.Tensor:
        return self.project(self.denormalize(self(frames)))

    @torch.no_grad()
    def label_video(self, video: np.ndarray, batch_size: int = 64) -> np.ndarray:
        """Label every frame of a uint8 video ``(T, H, W, 3)`` -> ``(T, out_dim)`` float32."""
        was = self.training
        self.eval()
        idx = window_indices(len(video), self.config.frame_offset)
        dev = next(self.parameters()).device
        out = []
        for s in range(0, len(video), batch_size):
            w = torch.from_numpy(video[idx[s : s + batch_size]]).to(dev)
            out.append(self.predict(w).float().cpu())
        self.train(was)
        return torch.cat(out).numpy()

    def load_torchvision_weights(self, state_dict_or_path) -> dict:
        """Load an ImageNet torchvision ResNet state dict (or a transformers ``ResNetModel`` one,
        renamed by :func:`torchvision_layout_from_transformers`) into the trunk.

        With ``fusion="early"`` the first conv's pretrained 3-channel filters are repeated over the three
        frames and divided by 3 (so a static clip gives the pretrained response); with ``"late"`` / ``"motion"``
        the trunk reads one RGB frame, so the 3-channel conv1 loads as it is. ``fc.*`` is dropped. Returns
        missing/unexpected keys.
        """
        sd = state_dict_or_path
        if isinstance(sd, (str, os.PathLike)):
            sd = os.fspath(sd)
            if not os.path.isfile(sd):
                raise FileNotFoundError(
                    f"IDM pretrained weights {sd!r} not found: idm.pretrained must be a local torchvision-layout "
                    "ResNet state dict (.pth or .safetensors, e.g. torchvision's resnet50-0676ba61.pth), or null "
                    "to train from scratch")
            if sd.endswith(".safetensors"):
                from safetensors.torch import load_file

                sd = load_file(sd)
            else:
                sd = torch.load(sd, map_location="cpu", weights_only=True)
        if any(k.startswith(("embedder.", "resnet.embedder.")) for k in sd):
            sd = torchvision_layout_from_transformers(sd)
        sd = {k: v for k, v in sd.items() if not k.startswith("fc.")}
        w = sd.get("conv1.weight")
        if w is not None and w.shape[1] == 3 and self.backbone.conv1.in_channels == 9:
            sd["conv1.weight"] = w.repeat(1, 3, 1, 1) / 3.0
        res = self.backbone.load_state_dict(sd, strict=False)
        return {"missing": list(res.missing_keys), "unexpected": list(res.unexpected_keys)}


def torchvision_layout_from_transformers(state_dict: dict) -> dict:
    """Rename a transformers ``ResNetModel`` / ``ResNetForImageClassification`` state dict (the
    layout of e.g. ``microsoft/resnet-50``) to torchvision's ResNet names, which the trunk uses.

    ``embedder.embedder.{convolution,normalization}`` -> ``conv1`` / ``bn1``;
    ``encoder.stages.i.layers.j.layer.k.{convolution,normalization}`` -> ``layer{i+1}.j.conv{k+1}`` /
    ``bn{k+1}``; ``...shortcut.{convolution,normalization}`` -> ``...downsample.{0,1}``; the
    classifier is dropped. transformers' default ``downsample_in_bottleneck=False`` puts the stride
    on the 3x3 convolution, as torchvision (ResNet v1.5) and the trunk do.
    """
    import re

    out = {}
    for key, value in state_dict.items():
        k = key[len("resnet."):] if key.startswith("resnet.") else key
        if k.startswith("classifier.") or k.startswith("pooler."):
            continue
        m = re.fullmatch(r"embedder\.embedder\.(convolution|normalization)\.(\w+)", k)
        if m:
            out[("conv1." if m.group(1) == "convolution" else "bn1.") + m.group(2)] = value
            continue
        m = re.fullmatch(
            r"encoder\.stages\.(\d+)\.layers\.(\d+)\.(?:layer\.(\d+)|shortcut)\.(convolution|normalization)\.(\w+)", k
        )
        if not m:
            raise ValueError(f"unexpected key {key!r} in a transformers ResNet state dict")
        stage, block, conv, kind, param = m.groups()
        prefix = f"layer{int(stage) + 1}.{block}."
        if conv is None:
            out[prefix + ("downsample.0." if kind == "convolution" else "downsample.1.") + param] = value
        else:
            out[prefix + (f"conv{int(conv) + 1}." if kind == "convolution" else f"bn{int(conv) + 1}.") + param] = value
    return out


def window_indices(length: int, offset: int) -> np.ndarray:
    """``(T, 3)`` frame indices (t-d, t, t+d), clamped to the episode."""
    t = np.arange(length)
    return np.stack([np.clip(t - offset, 0, length - 1), t, np.clip(t + offset, 0, length - 1)], 1)


def val_accuracy(pred, target, tol: float = 0.05) -> float:
    """Paper ValAcc: fraction of samples whose every dimension is within ``tol`` (absolute, original units).
    ``pred`` / ``target``: tensors or arrays (the quality gate and the IDM study score NumPy actions)."""
    pred, target = torch.as_tensor(pred), torch.as_tensor(target)
    return float(((pred - target).abs() < tol).all(-1).float().mean())


def target_space(targets) -> dict:
    """``output_low`` / ``output_high`` / ``binary_dims`` of :class:`IDMResNet` from training targets ``(N, D)``:
    each dimension's min and max, and the dimensions that take exactly those two values."""
    y = np.asarray(targets, dtype=np.float64)
    lo, hi = y.min(0), y.max(0)
    binary = [j for j in range(y.shape[1]) if lo[j] < hi[j] and np.all((y[:, j] == lo[j]) | (y[:, j] == hi[j]))]
    return {"output_low": lo.tolist(), "output_high": hi.tolist(), "binary_dims": binary}


def val_split_size(n: int) -> int:
    """Paper rule: ``N_val = min(floor(0.05 N), 2000)``, at least 1."""
    if n < 2:
        raise ValueError(f"need at least 2 IDM samples to hold one out for validation, got {n}")
    return max(1, min(int(0.05 * n), 2000))


def load_idm(path: str, target: str = "action", device: str = "cpu") -> "IDMResNet":
    """The trained ``target`` IDM under ``path`` (``v2w train idm --out``: ``path/<target>/model``)."""
    import os

    from v2w_policies.models.vae import load_diffusers_model

    import json

    for cand in (os.path.join(path, target, "model"), os.path.join(path, "model"), path):
        config = os.path.join(cand, "config.json")
        if os.path.exists(config):
            # A folder holding one model (a shipped IDM, a model/ dir) may be the other target's: refuse it
            # rather than label states with an action model (both have 4 dims on Meta-World).
            found = json.loads(open(config).read()).get("target", "action")
            if found != target:
                raise FileNotFoundError(f"no {target} IDM under {path}: {cand} holds the {found} IDM (a "
                                        f"`v2w train idm --out` folder has action/ and state/; train the {target} "
                                        f"one with `v2w train idm --target {target}`)")
            return load_diffusers_model(IDMResNet, cand).to(device).eval()
    raise FileNotFoundError(f"no {target} IDM under {path} (expected {path}/{target}/model/config.json)")
