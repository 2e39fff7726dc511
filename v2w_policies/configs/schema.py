"""The schema of every config: typed sections, one documented field each, checked before anything runs.

Why dataclasses and not pydantic: the configs are read by torch-free code too (``v2w config show``, the
quickstart's plan, the study scripts), the core installs no validation library, and the checks we need are
few and specific (a "did you mean" over the whole key tree, bounds that say why a value would not train).
A field is ``setting(default, doc, ...)``; its type is its annotation; :func:`validate` walks a plain dict
(a YAML file after ``base:`` merging and ``--set``) against a section class and raises
:class:`ConfigError` naming the dotted key, what was expected and the nearest valid key.

The stages keep reading the plain dict (``cfg["student"]["train"]["steps"]``): the schema is what decides
whether that dict may run. A field without a default is required; an optional field's default is the value
the stage uses when the key is absent.

To add a field: one ``setting(...)`` line in its section below (the teacher's section is
:class:`TeacherConfig`). To add a section: a dataclass here and a field of that type in its parent.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from dataclasses import MISSING, dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

REQUIRED = MISSING
_UNIONS = (Union, types.UnionType)


class ConfigError(ValueError):
    """A config key or value that would not run, named by its dotted path."""


def setting(default: Any = REQUIRED, doc: str = "", *, ge: float | None = None, gt: float | None = None,
            le: float | None = None):
    """A config field: its default (``REQUIRED`` for none), a one-line doc and optional bounds.
    Bounds apply to a number and to every number of a list."""
    meta = {"doc": doc, "ge": ge, "gt": gt, "le": le}
    if default is REQUIRED:
        return field(metadata=meta)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: _copy(d), metadata=meta)
    if dataclasses.is_dataclass(default):
        return field(default_factory=lambda d=default: dataclasses.replace(d), metadata=meta)
    return field(default=default, metadata=meta)


def _copy(x):
    return [_copy(v) for v in x] if isinstance(x, list) else {k: _copy(v) for k, v in x.items()} \
        if isinstance(x, dict) else x


def section(cls):
    """A config section: a keyword-only dataclass."""
    return dataclass(kw_only=True)(cls)


# ============================================================================ the engine
def fields_of(cls) -> dict[str, tuple[Any, dataclasses.Field]]:
    """``{name: (type, field)}`` of a section, in declaration order."""
    hints = typing.get_type_hints(cls)
    return {f.name: (hints[f.name], f) for f in dataclasses.fields(cls)}


def _section_type(tp) -> type | None:
    """The section class inside ``tp`` (``Section`` or ``Section | None``), else None."""
    if dataclasses.is_dataclass(tp):
        return tp
    if typing.get_origin(tp) in _UNIONS:
        inner = [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
        return inner[0] if inner else None
    return None


def all_keys(cls, prefix: str = "") -> list[str]:
    """Every dotted key of a section tree (sections and leaves)."""
    out = []
    for name, (tp, _) in fields_of(cls).items():
        key = f"{prefix}{name}"
        out.append(key)
        sub = _section_type(tp)
        if sub is not None:
            out += all_keys(sub, key + ".")
    return out


def type_name(tp) -> str:
    if tp is type(None):
        return "null"
    if tp is Any:
        return "any value"
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Literal:
        return _one_of([repr(a) for a in args])
    if origin in _UNIONS:
        return _one_of([type_name(a) for a in args])
    if origin in (list, tuple):
        if origin is tuple and args and args[-1] is not Ellipsis:
            return f"a list of {len(args)} {_plural(args[0])}"
        return f"a list of {_plural(args[0])}" if args else "a list"
    if origin is dict:
        return "a mapping"
    if dataclasses.is_dataclass(tp):
        return "a section (a mapping of keys)"
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string"}.get(tp, str(tp))


def _plural(tp) -> str:
    if typing.get_origin(tp) in _UNIONS:
        return _one_of([_plural(a) for a in typing.get_args(tp)])
    return {int: "integers", float: "numbers", bool: "booleans", str: "strings"}.get(tp, f"({type_name(tp)})")


def _one_of(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def _matches(value, tp) -> bool:
    if tp is Any:
        return True
    if tp is type(None):
        return value is None
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Literal:
        return any(value == a and type(value) is type(a) for a in args)
    if origin in _UNIONS:
        return any(_matches(value, a) for a in args)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            return False
        if origin is tuple and args and args[-1] is not Ellipsis:
            return len(value) == len(args) and all(_matches(v, a) for v, a in zip(value, args))
        return all(_matches(v, args[0]) for v in value) if args else True
    if origin is dict:
        return isinstance(value, dict)
    if dataclasses.is_dataclass(tp):
        return isinstance(value, dict)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, tp)


def _numbers(value):
    if isinstance(value, bool):
        return []
    if isinstance(value, (int, float)):
        return [value]
    if isinstance(value, (list, tuple)):
        return [x for v in value for x in _numbers(v)]
    return []


def _check_bounds(key: str, value, meta, at: str = "") -> None:
    for x in _numbers(value):
        for bound, ok, word in (("ge", lambda a, b: a >= b, ">="), ("gt", lambda a, b: a > b, ">"),
                                ("le", lambda a, b: a <= b, "<=")):
            b = meta.get(bound)
            if b is not None and not ok(x, b):
                raise ConfigError(f"{at}config key `{key}` must be {word} {b}, got {value!r}")


def suggest(key: str, root) -> str:
    """`` (did you mean `x.y`?)`` for the nearest valid dotted key(s) of ``root``, or ``""``."""
    keys = all_keys(root)
    parent, _, leaf = key.rpartition(".")
    below = [k for k in keys if k.startswith(parent + "." if parent else "") and k.endswith("." + leaf)]
    siblings = [k for k in keys if k.rpartition(".")[0] == parent]
    near = below[:3] or difflib.get_close_matches(key, siblings, n=1, cutoff=0.6) or \
        difflib.get_close_matches(key, keys, n=1, cutoff=0.75)
    if not near:  # a misspelled section: fix the first unknown part, keep the rest
        parts = key.split(".")
        for i in range(len(parts)):
            head = ".".join(parts[: i + 1])
            if head not in keys:
                level = [k for k in keys if k.count(".") == i and k.startswith(".".join(parts[:i]))]
                fix = difflib.get_close_matches(head, level, n=1, cutoff=0.6)
                if fix:
                    cand = ".".join([fix[0], *parts[i + 1:]])
                    near = [cand if cand in keys else fix[0]]
                break
    return f" (did you mean {_one_of([f'`{k}`' for k in near])}?)" if near else ""


def validate(cls, data, prefix: str = "", root=None, where: str = ""):
    """``cls`` built from the plain dict ``data``; :class:`ConfigError` for the first unknown key, missing
    required key, wrong type or out-of-bounds value (named ``prefix``-dotted, ``where`` says the file)."""
    root = root or cls
    at = f"{where}: " if where else ""
    if not isinstance(data, dict):
        raise ConfigError(f"{at}config section `{prefix.rstrip('.') or '(top)'}` must be a mapping of keys, "
                          f"got {data!r}")
    spec = fields_of(cls)
    for k in data:
        if k not in spec:
            key = f"{prefix}{k}"
            retired = RETIRED.get(k)
            if retired:
                raise ConfigError(f"{at}config key `{key}` is no longer read: {retired}")
            raise ConfigError(f"{at}unknown config key `{key}`{suggest(key, root)}; valid keys here: "
                              f"{', '.join(spec)}")
    values = {}
    for name, (tp, f) in spec.items():
        key = f"{prefix}{name}"
        if name not in data:
            if f.default is MISSING and f.default_factory is MISSING:
                raise ConfigError(f"{at}config key `{key}` is missing ({f.metadata['doc']}; {type_name(tp)})")
            continue
        value = data[name]
        sub = _section_type(tp)
        if sub is not None and isinstance(value, dict):
            values[name] = validate(sub, value, key + ".", root, where)
            continue
        if not _matches(value, tp):
            raise ConfigError(f"{at}config key `{key}` must be {type_name(tp)}, got {value!r}")
        _check_bounds(key, value, f.metadata, at)
        values[name] = value
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        check(prefix, at)
    return obj


def field_at(root, key: str) -> tuple[Any, dataclasses.Field]:
    """The (type, field) of dotted ``key`` in ``root``; :class:`ConfigError` with a suggestion if unknown."""
    cls, parts = root, key.split(".")
    for i, p in enumerate(parts):
        spec = fields_of(cls) if cls is not None else {}
        if p not in spec:
            if p in RETIRED and i == len(parts) - 1:
                raise ConfigError(f"config key `{key}` is no longer read: {RETIRED[p]}")
            raise ConfigError(f"unknown config key `{key}`{suggest(key, root)}")
        tp, f = spec[p]
        if i == len(parts) - 1:
            return tp, f
        cls = _section_type(tp)
        if cls is None:
            raise ConfigError(f"config key `{'.'.join(parts[: i + 1])}` is a value, not a section: "
                              f"`{key}` does not exist")
    raise AssertionError


def default_of(f: dataclasses.Field):
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return REQUIRED


def defaults_of(cls) -> dict:
    """A section's defaults as a plain dict (required fields left out)."""
    out = {}
    for name, (_, f) in fields_of(cls).items():
        d = default_of(f)
        if d is not REQUIRED:
            out[name] = dataclasses.asdict(d) if dataclasses.is_dataclass(d) else d
    return out


# ============================================================================ the sections
# Keys that were read once and now fail with the reason (a silent no-op would change a run).
RETIRED = {
    "grad_accum": "batch_size is the global batch per update and accumulation follows from it, the world size "
                  "and micro_batch (the per-rank cap); drop grad_accum and set batch_size to the global batch",
}

DTYPES = Literal["float32", "bfloat16"]
AUTO = Literal["auto"]
Size2 = tuple[int, int]


@section
class TextEncoderConfig:
    kind: Literal["minilm", "umt5", "hash"] = setting("minilm", "minilm (bundled, 384-d), umt5 (Wan's, local path) "
                                                                "or hash (tests)")
    path: str | None = setting(None, "local folder of the umt5 encoder")
    dim: int | None = setting(None, "feature width (minilm: 384; umt5: 4096)", ge=1)
    tokens: int | None = setting(None, "per-token features, zero-padded to this length (null: one pooled vector)",
                                 ge=1)


@section
class DataConfig:
    stream: bool = setting(False, "read frames from the HDF5 files per sample instead of caching them in RAM")
    workers: int = setting(0, "DataLoader worker processes", ge=0)


@section
class WanVAEConfig:
    """diffusers ``AutoencoderKLWan`` arguments (the defaults are diffusers')."""

    base_dim: int = setting(96, "encoder base width", ge=1)
    decoder_base_dim: int | None = setting(None, "decoder base width (null: base_dim)", ge=1)
    z_dim: int = setting(16, "latent channels", ge=1)
    dim_mult: list[int] = setting([1, 2, 4, 4], "width multiplier per stage", ge=1)
    num_res_blocks: int = setting(2, "residual blocks per stage", ge=1)
    attn_scales: list[float] = setting([], "scales with attention")
    temperal_downsample: list[bool] = setting([False, True, True], "temporal downsampling per stage "
                                                                   "(diffusers' spelling)")
    dropout: float = setting(0.0, "dropout", ge=0, le=1)
    latents_mean: list[float] | None = setting(None, "per-channel latent mean (null: diffusers' default)")
    latents_std: list[float] | None = setting(None, "per-channel latent std (null: diffusers' default)")
    is_residual: bool = setting(False, "Wan2.2's residual VAE")
    in_channels: int = setting(3, "input channels (12 for Wan2.2's patchified input)", ge=1)
    out_channels: int = setting(3, "output channels", ge=1)
    patch_size: int | None = setting(None, "input patchification", ge=1)
    scale_factor_temporal: int | None = setting(4, "temporal compression", ge=1)
    scale_factor_spatial: int | None = setting(8, "spatial compression", ge=1)


@section
class VAEConfig:
    kind: Literal["patch", "wan"] = setting("patch", "patch (pixel patches, no weights) or wan (a Wan VAE)")
    patch: int = setting(4, "patch size of the patch VAE", ge=1)
    wan_path: str | None = setting(None, "diffusers Wan folder whose vae/ to load (kind wan)")
    wan_config: WanVAEConfig | None = setting(None, "the Wan VAE's architecture when built without wan_path")


@section
class TrainConfig:
    """One stage's optimisation (``idm.train``, ``teacher.train``, ``student.train``)."""

    steps: int = setting(REQUIRED, "optimizer updates", ge=1)
    batch_size: int = setting(REQUIRED, "global batch per update (split over ranks)", ge=1)
    lr: float = setting(REQUIRED, "peak learning rate (AdamW)", gt=0)
    betas: tuple[float, float] = setting((0.9, 0.999), "AdamW betas", ge=0, le=1)
    weight_decay: float = setting(0.01, "AdamW weight decay", ge=0)
    warmup_steps: int | None = setting(None, "linear warm-up updates (null: warmup_ratio of steps)", ge=0)
    warmup_ratio: float = setting(0.0, "warm-up as a share of steps when warmup_steps is not set", ge=0, le=1)
    min_lr_ratio: float = setting(0.0, "cosine floor as a share of lr", ge=0, le=1)
    grad_clip: float = setting(0.0, "gradient-norm clip (0: off)", ge=0)
    save_every: int | None = setting(None, "checkpoint every N updates (null: at the end)", ge=1)
    eval_every: int | None = setting(None, "validate every N updates (null: at the end; IDM only)", ge=1)
    micro_batch: int | AUTO | None = setting(None, "per-rank micro-batch cap (auto/null: the memory plan's "
                                                   "largest, else the per-rank share)", ge=1)
    dtype: DTYPES = setting("float32", "compute dtype (bfloat16 autocast on CUDA only)")
    shard: bool | AUTO = setting("auto", "FSDP2 sharding (auto: on several ranks or on a GPU)")
    cpu_offload: bool = setting(False, "sharded state in host RAM (FSDP2 CPU offload)")
    activation_checkpointing: bool | AUTO = setting("auto", "recompute blocks in backward (auto: with bf16 on GPU)")


@section
class IDMTrainConfig(TrainConfig):
    play_share: float | None = setting(None, "share of each batch drawn from play samples (null: all alike)",
                                       ge=0, le=1)
    augment: float = setting(0.0, "strength of generation-like artefacts added to the frames", ge=0)
    saturate: bool = setting(False, "no loss beyond the action bounds (needs idm.project)")
    reverse_prob: float = setting(0.0, "probability of a time-reversed window with negated motion", ge=0, le=1)


@section
class IDMModelConfig:
    """``IDMResNet`` architecture (the rest of its arguments come from the data)."""

    block: Literal["basic", "bottleneck"] = setting("bottleneck", "ResNet block")
    layers: list[int] = setting([3, 4, 6, 3], "blocks per stage", ge=1)
    width: int = setting(64, "stem width", ge=1)
    num_keypoints: int = setting(32, "spatial-softmax keypoints", ge=1)
    hidden_dim: int = setting(512, "MLP head width", ge=1)
    dropout: float = setting(0.1, "head dropout", ge=0, le=1)
    stem_pool: bool = setting(True, "max-pool after the stem (false: the stages see twice the resolution)")
    fusion: Literal["early", "late", "motion"] = setting("early", "early: 9-channel stack (paper); late: trunk "
                                                                  "per frame; motion: keypoint displacements only")
    views: Literal["both", "agentview"] = setting("both", "halves of [agentview | wrist] the IDM reads "
                                                          "(agentview: labels independent of the wrist camera)")


@section
class PlayConfig:
    """Noisy-expert play rollouts in the seen tasks' envs (IDM training samples only)."""

    episodes_per_task: int = setting(0, "rollouts per seen task (0: no play data)", ge=0)
    noise: float = setting(0.3, "Gaussian action noise", ge=0)
    hold: int = setting(5, "steps a noise sample is held", ge=1)
    random_prob: float = setting(0.05, "chance per step of a random-action segment", ge=0, le=1)
    random_len: int = setting(10, "length of a random-action segment", ge=1)
    max_steps: int = setting(80, "steps per rollout", ge=2)
    trial_start: int = setting(20, "first init state (after the demos')", ge=0)
    seed: int = setting(0, "play RNG seed", ge=0)
    other_tasks: Literal["all"] | list[str | int] = setting([], "also play in these tasks outside the study "
                                                                "('all': every one the regime does not withhold)")
    episodes_per_other_task: int = setting(5, "rollouts per other task", ge=0)


@section
class IDMConfig:
    view_size: Size2 | None = setting(None, "per-view (H, W) the IDM reads (null: the top-level view_size)", ge=1)
    frame_offset: int = setting(REQUIRED, "d in the (t-d, t, t+d) window, in recorded steps", ge=1)
    model: IDMModelConfig = setting(REQUIRED, "the network")
    pretrained: str | None = setting(None, "torchvision ResNet state dict to initialise the trunk")
    project: bool = setting(False, "clamp predictions to the training actions' range, snap binary dims")
    play: PlayConfig = setting(PlayConfig(), "play data")
    train: IDMTrainConfig = setting(REQUIRED, "optimisation")


@section
class WanTransformerConfig:
    """diffusers ``WanTransformer3DModel`` arguments; channels and text width follow from the VAE and
    text encoder when left out."""

    patch_size: tuple[int, int, int] = setting((1, 2, 2), "(t, h, w) patch", ge=1)
    num_attention_heads: int = setting(40, "attention heads", ge=1)
    attention_head_dim: int = setting(128, "width per head", ge=1)
    in_channels: int | None = setting(None, "input channels (null: 2 x latent channels + 4)", ge=1)
    out_channels: int | None = setting(None, "output channels (null: the latent channels)", ge=1)
    text_dim: int | None = setting(None, "text feature width (null: the text encoder's)", ge=1)
    freq_dim: int = setting(256, "timestep embedding width", ge=1)
    ffn_dim: int = setting(13824, "feed-forward width", ge=1)
    num_layers: int = setting(40, "transformer blocks", ge=1)
    cross_attn_norm: bool = setting(True, "norm before cross-attention")
    qk_norm: str | None = setting("rms_norm_across_heads", "query/key norm")
    eps: float = setting(1e-6, "norm epsilon", gt=0)
    image_dim: int | None = setting(None, "CLIP image-token width (I2V; null: no image tokens)", ge=1)
    added_kv_proj_dim: int | None = setting(None, "image-token key/value projection width", ge=1)
    rope_max_seq_len: int = setting(1024, "longest RoPE sequence", ge=1)
    pos_embed_seq_len: int | None = setting(None, "learned position embedding length", ge=1)


@section
class TeacherConfig:
    """The image-to-video flow-matching teacher. Add a teacher key here, once: ``name: type = setting(...)``."""

    vae: VAEConfig = setting(VAEConfig(), "the teacher's VAE")
    transformer_path: str | None = setting(None, "local diffusers Wan I2V folder (null: build `transformer`)")
    lvp_checkpoint: str | None = setting(None, "LVP's Lightning .ckpt, converted on load (replaces the "
                                               "transformer of transformer_path)")
    image_encoder_path: str | None = setting(None, "Wan2.1-I2V's CLIP vision tower (needed with image_dim)")
    transformer: WanTransformerConfig = setting(WanTransformerConfig(), "the Wan transformer")
    clip_frames: int = setting(REQUIRED, "training clip length in teacher frames", ge=1)
    frame_stride: int = setting(1, "recorded steps between teacher frames", ge=1)
    chunk_latent_frames: int = setting(8, "latent frames generated per chunk", ge=1)
    sampling_history_frames: int = setting(1, "latent history frames kept when sampling", ge=1)
    prediction: Literal["velocity", "sample"] = setting("velocity", "what the denoiser outputs: velocity (Wan, "
                                                                  "LVP) or sample (the clean latent; the velocity "
                                                                  "is derived from it)")
    time_shift: float = setting(3.0, "flow-time shift", gt=0)
    history_probs: list[float] = setting([0.9, 0.1], "probabilities of 1, 2, ... history frames in training",
                                         ge=0, le=1)
    clean_history_prob: float = setting(0.7, "chance the history is kept noise-free", ge=0, le=1)
    text_dropout: float = setting(0.1, "chance the instruction is dropped (CFG)", ge=0, le=1)
    history_dropout: float = setting(0.05, "chance the history is dropped (CFG)", ge=0, le=1)
    sample_steps: int = setting(10, "Euler steps per chunk", ge=1)
    cfg_language: float = setting(3.0, "classifier-free guidance on the instruction (0: off)", ge=0)
    cfg_history: float = setting(1.0, "guidance on the history", ge=0)
    cutoff_seconds: float = setting(8.0, "rollouts are cut at this many seconds", gt=0)
    fps: float = setting(20.0, "recording rate of the data (turns cutoff_seconds into frames)", gt=0)
    train: TrainConfig = setting(REQUIRED, "optimisation")


@section
class StudentModelConfig:
    """``WAMTransformer`` architecture (latent, text, action and state widths and the variant's adapters /
    experts come from the data and ``--variant``)."""

    patch_size: tuple[int, int, int] = setting((1, 2, 2), "(t, h, w) patch", ge=1)
    video_hidden_dim: int = setting(3072, "video expert width", ge=1)
    video_ffn_dim: int = setting(14336, "video expert feed-forward width", ge=1)
    action_hidden_dim: int = setting(1024, "action expert width", ge=1)
    action_ffn_dim: int = setting(4096, "action expert feed-forward width", ge=1)
    num_layers: int = setting(30, "blocks", ge=1)
    num_heads: int = setting(24, "attention heads", ge=1)
    head_dim: int = setting(128, "width per head", ge=1)
    freq_dim: int = setting(256, "timestep embedding width", ge=1)
    chunk_size: int = setting(16, "actions predicted per chunk", ge=1)
    adapter_bottleneck: int = setting(128, "adapter bottleneck width", ge=1)
    adapter_alpha: float = setting(1.0, "adapter residual scale")
    first_frame_causal: bool = setting(True, "the first latent frame attends only to itself")
    eps: float = setting(1e-6, "norm epsilon", gt=0)


@section
class StudentConfig:
    vae: VAEConfig = setting(VAEConfig(), "the student's VAE")
    video_expert_path: str | None = setting(None, "diffusers Wan folder whose transformer/ initialises the "
                                                  "video expert")
    model: StudentModelConfig = setting(REQUIRED, "the network")
    action_init_from_video: bool = setting(False, "initialise the action expert from the video expert")
    normalization: Literal["min/max", "mean/std"] = setting("min/max", "action / proprio normalisation")
    loss_weighting: Literal["fastwam", "uniform"] = setting("fastwam", "timestep weighting of the loss")
    video_frames: int = setting(REQUIRED, "future latent frames supervised per sample", ge=1)
    video_stride: int = setting(REQUIRED, "recorded steps between them", ge=1)
    beta: float = setting(REQUIRED, "weight of the video loss", ge=0)
    lambda_real: float = setting(REQUIRED, "weight of the real-data loss", ge=0)
    lambda_pseudo: float = setting(REQUIRED, "weight of the pseudo-data loss", ge=0)
    time_shift_video: float = setting(REQUIRED, "flow-time shift of the video", gt=0)
    time_shift_action: float = setting(REQUIRED, "flow-time shift of the actions", gt=0)
    sample_steps: int = setting(REQUIRED, "Euler steps per action chunk", ge=1)
    execute_steps: int = setting(REQUIRED, "actions of a chunk executed open-loop", ge=1)
    train: TrainConfig = setting(REQUIRED, "optimisation")


@section
class DistillConfig:
    num_frames: int = setting(48, "frames per teacher rollout (capped by the teacher's cutoff)", ge=2)
    rollouts_per_first_frame: int = setting(1, "rollouts from each first frame", ge=1)


@section
class RunConfig:
    """A training config (``v2w_policies/configs/*.yaml``): sizes and hyperparameters of every stage."""

    name: str = setting("custom", "the config's name (stored in checkpoints)")
    seed: int = setting(0, "seed of every stage")
    device: str = setting("cpu", "cpu, cuda or cuda:N")
    view_size: Size2 = setting(REQUIRED, "(H, W) of each camera view; models see [H, 2W]", ge=1)
    text_encoder: TextEncoderConfig = setting(TextEncoderConfig(), "the instruction encoder")
    data: DataConfig = setting(DataConfig(), "how frames are read")
    idm: IDMConfig = setting(REQUIRED, "the inverse dynamics models")
    teacher: TeacherConfig = setting(REQUIRED, "the video teacher")
    student: StudentConfig = setting(REQUIRED, "the student WAM")
    distill: DistillConfig = setting(DistillConfig(), "the pseudo-data buffer")


TEACHER_INITS = ("shipped", "pretrain", "scratch")  # StudyConfig.teacher_init


@section
class StudyConfig:
    """A study (``v2w quickstart --config``, ``v2w_cli/studies/*.yaml``): which data, which stages,
    which evaluation."""

    name: str = setting("quickstart", "the study's name")
    benchmark: str = setting(REQUIRED, "registered benchmark (metaworld, libero)")
    suite: str = setting(REQUIRED, "the benchmark's suite (mt50; spatial, object, goal, long)")
    split: str | None = setting(REQUIRED, "novel-task split (null in the low-data regime)")
    regime: Literal["novel", "low-data"] = setting("novel", "novel: withheld tasks are seen by the teacher's "
                                                            "first frames only; low-data: every task seen")
    seen_tasks: list[str | int] = setting(REQUIRED, "tasks with demonstrations (names or ids)")
    withheld_tasks: list[str | int] = setting(REQUIRED, "tasks without demonstrations ([] in low-data)")
    demos_per_task: int = setting(REQUIRED, "scripted-expert demos per seen task", ge=1)
    image_size: int = setting(REQUIRED, "camera resolution for demos and evaluation", ge=1)
    model_config: str = setting(REQUIRED, "training config name or path (v2w_policies/configs)")
    idm_config: str | None = setting(None, "the action IDM's training config (null: model_config)")
    first_frame_trials: int = setting(REQUIRED, "init states the teacher rolls out from", ge=1)
    first_frame_trial_start: int = setting(0, "first of those init states", ge=0)
    seen_first_frames: Literal["demos", "env", "none"] | None = setting(
        None, "seen tasks' first frames: demos, env resets, none (null: env in low-data, else demos)")
    eval_trials: int = setting(REQUIRED, "evaluation trials per task", ge=1)
    eval_trial_start: int = setting(0, "first evaluation init state", ge=0)
    eval_workers: int = setting(REQUIRED, "evaluation worker processes", ge=0)
    policies: list[str] = setting(REQUIRED, "policies evaluated (expert, fastwam, vid2wam, vid2wam-oracle, "
                                            "teacher-idm)")
    student_overrides: list[str] = setting([], "--set KEY=VALUE entries for the student stages")
    # The teacher (v2w_cli/quickstart.py, teacher_stages): where its weights start.
    teacher_init: str = setting("scratch", "shipped: fine-tune the pretrained teacher shipped for this benchmark, "
                                           "suite and split (v2w_policies/pretrained/); pretrain: pretrain on the "
                                           "tasks outside the study first; scratch: random weights; or a teacher "
                                           "checkpoint folder to fine-tune")
    teacher_finetune: list[str] = setting(["teacher.train.steps=300", "teacher.train.lr=3.0e-4",
                                           "teacher.train.warmup_steps=10"],
                                          "--set KEY=VALUE entries for fine-tuning a shipped or given teacher")
    pretrain_demos_per_task: int = setting(5, "teacher_init pretrain: expert demos per pretraining task", ge=1)
    teacher_pretrain: list[str] = setting(["teacher.train.steps=6000", "teacher.train.save_every=250",
                                           "teacher.train.warmup_steps=100"],
                                          "--set KEY=VALUE entries for teacher_init pretrain's pretraining")

    def check(self, prefix: str, at: str) -> None:
        if self.regime == "low-data" and self.withheld_tasks:
            raise ConfigError(f"{at}the low-data regime withholds no task; `withheld_tasks` must be empty")
        if self.teacher_init not in TEACHER_INITS and not Path(self.teacher_init).exists():
            raise ConfigError(f"{at}teacher_init {self.teacher_init!r} is neither one of {', '.join(TEACHER_INITS)} "
                              "nor an existing teacher checkpoint folder")
