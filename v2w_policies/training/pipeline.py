"""The four stages of the method, as functions over Episode lists.

``train_idm`` -> ``train_teacher`` -> ``distill`` -> ``train_student``. The CLI
(:mod:`v2w_cli.train`) only loads data and calls these; tests call
them directly with synthetic episodes.

Output layout of each stage's ``out`` folder:

* IDM: ``out/{action,state}/model/`` (best-by-val-loss weights), ``metrics.json``, ``checkpoint-last/``
* teacher: ``out/model/`` (``transformer/``, ``vae/``, ``teacher_config.json``), ``checkpoint-last/``
* student: ``out/model/``, ``out/vae/``, ``out/wam_config.json``, ``checkpoint-last/``
* distill: ``out/rollout_XXXXXX.h5`` (see :mod:`v2w_policies.training.buffer`)
"""

from __future__ import annotations

import json
import math
import os
import shutil

from v2w_envs.data.episode import Episode
from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import numpy as np
import torch

from v2w_policies.models.frames import resize_uint8
from v2w_policies.models.idm import IDMResNet, load_idm, target_space, val_accuracy  # noqa: F401  (load_idm: the stages' API)
from v2w_policies.models.student import WAMTransformer, init_action_experts_from_video, load_wan_video_expert
from v2w_policies.models.teacher import VideoTeacher
from v2w_policies.models.text import TextEncoder
from v2w_policies.models.vae import VideoVAE, build_model
from v2w_policies.training.buffer import PseudoBuffer
from v2w_policies.training.common import DistEnv, agree, save_model, seed_everything, train_loop, wants_sharding
from v2w_policies.training.data import (
    IDMSamples,
    dims_of,
    latent_validity,
    make_frames,
    sample_pseudo_batch,
    sample_pseudo_frame_batch,
    sample_real_batch,
    sample_teacher_batch,
)
from v2w_policies.training.text_cache import cache_text_features
from v2w_policies.training.variants import VARIANTS, check_variant  # noqa: F401  (re-exported)



def frame_size(cfg) -> tuple[int, int]:
    h, w = cfg["view_size"]
    return int(h), 2 * int(w)


def data_workers(cfg: dict) -> int:
    """``data.workers``: DataLoader processes that read and compose the samples (0: the training process)."""
    n = cfg.get("data", {}).get("workers", 0)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"data.workers must be a non-negative integer, got {n!r}")
    return n


def auto_micro_batch(cfg: dict, stage: str, env: DistEnv) -> int | None:
    """``micro_batch: auto`` on a GPU: the memory plan's largest micro-batch for this GPU (None on the CPU)."""
    if not env.device.startswith("cuda"):
        return None
    from v2w_policies.training.memory_plan import max_micro_batch

    mem = torch.cuda.get_device_properties(torch.device(env.device)).total_memory / 2**30
    return max(1, max_micro_batch(cfg, stage, env.world_size, mem))


# ============================================================================ IDM
def idm_view_size(cfg) -> tuple[int, int]:
    """Per-view (H, W) the IDM reads: ``idm.view_size`` when set (the IDM may see finer frames
    than the student: at 32 px a Meta-World hand moves a fraction of a pixel per step), else the
    config's ``view_size``."""
    h, w = cfg["idm"].get("view_size") or cfg["view_size"]
    return int(h), int(w)


def train_idm(episodes, cfg: dict, out: str, target: str = "action", env: DistEnv | None = None,
              resume: bool = True, stop_after: int | None = None, play=()) -> dict:
    """Train the ``target`` IDM on `episodes` (the demonstrations: split into train and the paper's
    validation samples) and `play` (extra training-only episodes, e.g.
    :func:`~v2w_policies.training.play.play_episodes`; never in the validation split)."""
    env = env or DistEnv()
    seed = int(cfg.get("seed", 0))
    seed_everything(seed)
    icfg, tcfg = cfg["idm"], cfg["idm"]["train"]
    out_t = os.path.join(out, target)
    os.makedirs(out_t, exist_ok=True)
    view = idm_view_size(cfg)
    play = list(play or ())
    cache = make_frames(list(episodes) + play, cfg, view)
    samples = IDMSamples(cache, target, int(icfg["frame_offset"]), seed, split_episodes=len(episodes),
                         play_share=tcfg.get("play_share"))
    a_dim, s_dim = dims_of(episodes)
    # idm.project: predictions clamped to the training actions' range, binary dims (a +-1 gripper) snapped
    space = target_space(samples.train_targets) if (icfg.get("project") and target == "action") else {}
    model = IDMResNet(out_dim=a_dim if target == "action" else s_dim, target=target,
                      frame_offset=int(icfg["frame_offset"]), image_size=[view[0], 2 * view[1]], **icfg["model"],
                      **space)
    if icfg.get("pretrained"):
        info = model.load_torchvision_weights(icfg["pretrained"])
        if env.is_main:
            print(f"[idm/{target}] loaded torchvision weights; missing {len(info['missing'])} keys")
    model.target_mean.copy_(torch.from_numpy(samples.mean))
    model.target_std.copy_(torch.from_numpy(samples.std))
    best_path = os.path.join(out_t, "best.json")
    best = json.load(open(best_path)) if (resume and os.path.exists(best_path)) else {"val_loss": math.inf}

    augment = float(tcfg.get("augment", 0.0))
    saturate = bool(tcfg.get("saturate", False))  # clipped targets: no loss beyond the bound (IDMResNet.saturated)
    if saturate and not space:
        raise ValueError("idm.train.saturate needs idm.project=true and the action target (the bounds it saturates at)")
    reverse = reverse_sign(tcfg.get("reverse_prob", 0.0), target, model.config.out_dim)

    def sample_fn(g, bs):  # in a DataLoader worker
        x, y, sources = samples.sample(bs, g)
        if reverse is not None:  # time reversal: (t+d, t, t-d) shows the opposite motion
            flip = torch.rand(len(x), generator=g) < float(tcfg["reverse_prob"])
            x = torch.where(flip[:, None, None, None, None], x.flip(1), x)
            y = torch.where(flip[:, None], y * reverse, y)
        if augment > 0:  # generation-like artefacts, so the IDM copes with teacher frames
            x = augment_idm_windows(x, augment, int(torch.randint(2**31, (1,), generator=g)))
        return x, y, sources  # the sources name the demos in a NaN-loss error

    def step_fn(step, g, bs, batch):
        x, y, _ = batch
        loss = model.loss(x.to(env.device), y.to(env.device), saturate=saturate)
        return loss, {"loss": loss.detach()}

    @torch.no_grad()
    def evaluate(step):
        model.eval()
        preds, ys = [], []
        for s in range(0, len(samples.val), 64):
            x, y = samples.batch(samples.val[s : s + 64])
            preds.append(model(x.to(env.device)).float().cpu())
            ys.append(y)
        p, y = torch.cat(preds), torch.cat(ys)
        yn = (y - model.target_mean.cpu()) / model.target_std.cpu()
        pa = model.project(model.denormalize(p.to(env.device))).cpu()  # what predict() returns
        metrics = {
            "step": step,
            # the training loss's own form, so best-checkpoint selection matches what is optimised
            "val_loss": float(torch.nn.functional.smooth_l1_loss(
                model.saturated(p.to(env.device), y.to(env.device)).cpu() if saturate else p, yn)),
            "val_acc": val_accuracy(pa, y),
            "val_l1": float((pa - y).abs().mean()),
            "n_train": int(len(samples.train)),
            "n_val": int(len(samples.val)),
            "n_play": int(samples.n_extra),
        }
        if env.is_main:
            print(f"[idm/{target}] step {step}: val_loss {metrics['val_loss']:.4f} val_acc {metrics['val_acc']:.3f} "
                  f"val_l1 {metrics['val_l1']:.4f}")
        if agree(metrics["val_loss"] < best["val_loss"], env):  # best-checkpoint selection by validation loss
            best.update(metrics)
            save_model(model, os.path.join(out_t, "model"), env)  # collective when sharded
            if env.is_main:
                json.dump(best, open(best_path, "w"), indent=2)
        evaluate.last = metrics

    evaluate.last = {}
    res = train_loop(step_fn=step_fn, models={"model": model}, tcfg=tcfg, out_dir=out_t, env=env, seed=seed,
                     desc=f"idm/{target}", eval_fn=evaluate, resume=resume, stop_after=stop_after,
                     max_micro=auto_micro_batch(cfg, "idm", env), sample_fn=sample_fn, workers=data_workers(cfg))
    res.update({"best": best, "last_eval": evaluate.last, "model": res["models"]["model"]})
    return res


def reverse_sign(prob, target: str, out_dim: int) -> torch.Tensor | None:
    """Label multiplier of a time-reversed window, or None when reversal is off.

    Played backwards, a delta-position arm moves against its command: the action's motion
    dimensions change sign, the gripper command (the last dimension) does not. The centre
    frame stays, so a state label is unchanged. This gives the IDM windows in which the same
    scene goes both ways, so it has to read the motion rather than the scene."""
    prob = float(prob or 0.0)
    if not 0.0 <= prob <= 1.0:
        raise ValueError(f"idm.train.reverse_prob must be in [0, 1], got {prob!r}")
    if prob == 0.0:
        return None
    sign = torch.ones(out_dim)
    if target == "action":
        sign[:-1] = -1.0
    return sign


def augment_idm_windows(x: torch.Tensor, strength: float, seed: int) -> torch.Tensor:
    """Blur and speckle uint8 IDM windows ``(B, 3, H, W, 3)``, each sample with its own random
    amount up to ``strength`` (1.0: blur sigma 1.5 px, multiplicative noise std 0.3)."""
    from v2w_policies.training.sim_teachers import _gaussian_blur

    rng = np.random.default_rng(seed)
    arr = x.numpy().astype(np.float32)
    for i in range(arr.shape[0]):
        sigma = rng.uniform(0, 1.5 * strength)
        if sigma > 0.2:
            arr[i] = _gaussian_blur(arr[i], sigma)
        arr[i] *= 1.0 + rng.normal(0.0, rng.uniform(0, 0.3 * strength), size=arr[i].shape).astype(np.float32)
    return torch.from_numpy(np.clip(np.rint(arr), 0, 255).astype(np.uint8))


# ============================================================================ teacher
def build_teacher(cfg: dict, device: str = "cpu") -> VideoTeacher:
    tc = dict(cfg["teacher"])
    tc["text_encoder"] = cfg["text_encoder"]
    tc["view_size"] = list(cfg["view_size"])
    return VideoTeacher.from_config(tc, device=device)


def train_teacher(episodes, cfg: dict, out: str, env: DistEnv | None = None, resume: bool = True,
                  stop_after: int | None = None, init_from: str | None = None, withheld: tuple | None = None,
                  snapshot_steps=()) -> dict:
    """Fine-tune (or pretrain) the video teacher on ``episodes``.

    ``init_from``: a teacher checkpoint to start from (the pretrained teacher; its architecture must be
    ``cfg``'s). ``withheld``: ``(benchmark, suite, task_ids)`` of the regime; a start checkpoint trained on
    any of them raises :class:`LeakError`. The saved model records ``trained_on``: these episodes' tasks
    plus the start checkpoint's. ``snapshot_steps``: also save the model as ``out/snapshots/step-NNNNNN``
    after each of these updates (one run's learning curve: the learning-rate schedule is that of the whole
    run); a resumed run keeps the snapshots already written.
    """
    from v2w_policies.training.lineage import merge, read_trained_on, refuse_leak, tasks_of

    env = env or DistEnv()
    seed = int(cfg.get("seed", 0))
    seed_everything(seed)
    tc, tcfg = cfg["teacher"], cfg["teacher"]["train"]
    teacher = build_teacher(cfg, "cpu")  # the transformer goes to the device in train_loop (sharded or not)
    trained_on, lineage = tasks_of(episodes), {}
    if init_from:
        start = read_trained_on(init_from)
        if withheld is not None:
            refuse_leak(start, *withheld, what=f"the start checkpoint {init_from}")
        load_teacher_weights(teacher, init_from)
        trained_on = merge(trained_on, start)
        lineage = {"init_from": os.path.abspath(init_from), "init_trained_on": start}
    teacher.vae.to(env.device)
    if teacher.image_encoder is not None:
        teacher.image_encoder.to(env.device)
    teacher.text_encoder.device = env.device
    cache = make_frames(episodes, cfg)
    ts = teacher.vae.temporal_stride
    length = int(tc["clip_frames"])
    if (length - 1) % ts:
        raise ValueError(f"teacher.clip_frames must be 1 + {ts}k for this VAE, got {length}")
    cache_text_features(teacher.text_encoder, {e.instruction for e in episodes}, out, env)

    def sample_fn(g, bs):
        return sample_teacher_batch(cache, bs, length, int(tc.get("frame_stride", 1)), g)

    def step_fn(step, g, bs, batch):
        clips, valid, texts, _ = batch  # the fourth item names the demos in a NaN-loss error
        z = teacher.vae.encode(clips.to(env.device))
        image = teacher.image_tokens(clips[:, 0]) if teacher.uses_image else None
        loss = teacher.training_loss(z, teacher.text_encoder.encode(texts).to(env.device),
                                     latent_validity(valid, ts).to(env.device), g,
                                     image=image)
        return loss, {"loss": loss.detach()}

    snapshots = sorted({int(k) for k in snapshot_steps})
    if snapshots and (snapshots[0] < 1 or snapshots[-1] > int(tcfg["steps"])):
        raise ValueError(f"snapshot steps {snapshots} must lie in 1..teacher.train.steps ({tcfg['steps']})")
    if snapshots and (wants_sharding(tcfg, env) or tcfg.get("cpu_offload")):
        raise ValueError("teacher snapshots are written from one process's weights; train unsharded for them")

    def snapshot(step):
        if step in snapshots and env.is_main:
            path = os.path.join(out, "snapshots", f"step-{step:06d}")
            teacher.save_pretrained(path + ".tmp", extra={"trained_on": trained_on, "step": step, **lineage})
            if os.path.isdir(path):
                shutil.rmtree(path)
            os.replace(path + ".tmp", path)

    if snapshots:
        tcfg = {**tcfg, "eval_every": 1}  # the hook sees every step and saves only at the snapshot steps
    res = train_loop(step_fn=step_fn, models={"transformer": teacher.transformer}, tcfg=tcfg, out_dir=out, env=env,
                     seed=seed, desc="teacher", resume=resume, stop_after=stop_after,
                     max_micro=auto_micro_batch(cfg, "teacher", env), sample_fn=sample_fn, workers=data_workers(cfg),
                     eval_fn=snapshot if snapshots else None)
    if env.is_main and res["finished"]:
        teacher.transformer = res["models"]["transformer"]  # unsharded
        teacher.save_pretrained(os.path.join(out, "model"), extra={"trained_on": trained_on, **lineage})
    return res


def load_teacher_weights(teacher: VideoTeacher, checkpoint: str) -> None:
    """Copy a saved teacher's transformer weights into ``teacher`` (same architecture and latent space)."""
    from v2w_policies.models.teacher import checkpoint_dir

    src = VideoTeacher.from_pretrained(checkpoint_dir(checkpoint))
    if src.vae.to_config() != teacher.vae.to_config():
        raise ValueError(f"teacher checkpoint {checkpoint} has VAE {src.vae.to_config()}, the config asks for "
                         f"{teacher.vae.to_config()}")
    def plain(cfg):  # tuples and lists compare alike (a JSON round trip turns one into the other)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dict(cfg).items()}

    ours, theirs = plain(teacher.transformer.config), plain(src.transformer.config)
    diff = sorted(k for k in set(ours) | set(theirs)
                  if not k.startswith("_") and ours.get(k) != theirs.get(k))
    if diff:
        raise ValueError(f"teacher checkpoint {checkpoint} does not fit teacher.transformer: "
                         + ", ".join(f"{k}={theirs.get(k)!r} (config: {ours.get(k)!r})" for k in diff))
    if src.text_encoder.to_config() != teacher.text_encoder.to_config():
        raise ValueError(f"teacher checkpoint {checkpoint} was trained with text encoder "
                         f"{src.text_encoder.to_config()}, the config asks for {teacher.text_encoder.to_config()}")
    teacher.transformer.load_state_dict(src.transformer.state_dict(), strict=True)


# ============================================================================ distillation
def distill(first_frames, teacher, idm_action: IDMResNet, idm_state: IDMResNet, cfg: dict, out: str,
            env: DistEnv | None = None, num_frames: int | None = None, progress: bool = True,
            on_rollout=None) -> dict:
    """Generate, label and store one pseudo rollout per (first frame, repeat). Resumable: existing files are kept.

    ``on_rollout(ep, video, actions)`` is called for every new rollout (quality gates)."""
    from tqdm.auto import tqdm

    env = env or DistEnv()
    sc, dc = cfg["student"], cfg.get("distill", {})
    buf = PseudoBuffer(out)
    vae = VideoVAE.from_config(sc["vae"])
    size = frame_size(cfg)
    idm_size = tuple(idm_action.config.image_size)
    num_frames = int(num_frames or dc.get("num_frames", 48))
    reps = int(dc.get("rollouts_per_first_frame", 1))
    stride = int(sc["video_stride"]) if vae.temporal_stride == 1 else 1
    jobs = [(i * reps + r, ep, r) for i, ep in enumerate(first_frames) for r in range(reps)]
    mine = [j for j in jobs if j[0] % env.world_size == env.rank]
    written = skipped = 0
    for idx, ep, r in tqdm(mine, desc="distill", disable=not (progress and env.is_main)):
        if buf.has(idx):
            skipped += 1
            continue
        g = torch.Generator().manual_seed(int(cfg.get("seed", 0)) * 7 + idx)
        video = np.asarray(teacher.generate(ep, num_frames, generator=g) if _takes_generator(teacher)
                           else teacher.generate(ep, num_frames))
        if video.ndim != 4 or video.dtype != np.uint8:
            raise ValueError(f"teacher {getattr(teacher, 'name', teacher)} returned {video.shape} {video.dtype}; "
                             "expected uint8 (T, H, W, 3)")
        # Teacher frames -> RGB at the student's size -> student VAE (the paper re-encodes, never reuses
        # teacher latents).
        vs = resize_uint8(video, size)
        vi = resize_uint8(video, idm_size)
        T = len(video)
        true_a, true_s = getattr(teacher, "last_actions", None), getattr(teacher, "last_states", None)
        if true_a is not None:  # oracle-idm: the expert's actions, a labelled upper bound, never the default
            acts = np.asarray(true_a, np.float32)[:T]
            states = np.asarray(true_s, np.float32)[:T] if true_s is not None else idm_state.label_video(vi)
            labels, amask = "true", np.ones(T, np.uint8)
        else:
            acts, states, amask = idm_labels(idm_action, idm_state, vi)
            labels = "idm"
        if on_rollout is not None:
            on_rollout(ep, video, acts)
        if vae.temporal_stride == 1:
            lat_frames = vs[::stride]
        else:
            n = 1 + (T - 1) // vae.temporal_stride * vae.temporal_stride
            lat_frames = vs[:n]
        z = vae.encode(torch.from_numpy(np.ascontiguousarray(lat_frames))[None])[0].numpy()
        buf.write(idx, {
            "first_frame": vs[0], "latents": z, "latent_mask": np.ones(z.shape[1], np.uint8),
            # The whole (cut) rollout at the student's size: a temporal student VAE encodes windows from it.
            "frames": vs,
            "actions": acts, "states": states, "action_mask": amask, "labels": labels,
            "instruction": ep.instruction, "task_id": int(ep.task_id), "trial": int(ep.trial), "repeat": r,
            "teacher": getattr(teacher, "name", type(teacher).__name__), "latent_stride": stride,
            "benchmark": ep.benchmark, "suite": ep.suite,
        })
        written += 1
    return {"written": written, "skipped": skipped, "total": len(buf)}


def idm_labels(idm_action: IDMResNet, idm_state: IDMResNet, video: np.ndarray) -> tuple:
    """Pseudo-actions and states of a uint8 video at the IDMs' size, and the action mask: 1 where the IDM saw
    a true future frame t+d (the last d frames' windows are padded)."""
    n, d = len(video), int(idm_action.config.frame_offset)
    return idm_action.label_video(video), idm_state.label_video(video), (np.arange(n) + d < n).astype(np.uint8)


def relabel(source: str, idm_action: IDMResNet, idm_state: IDMResNet, out: str, progress: bool = True,
            on_rollout=None, withheld_task_ids=()) -> dict:
    """A copy of the distillation buffer ``source`` with every IDM-labelled rollout labelled again by these
    IDMs: the same teacher videos (and latents), new pseudo-actions and states. Lets one compare IDMs on the
    very rollouts a student learns from without generating them again. Rollouts with the oracle's true labels
    (``labels == "true"``) are copied unchanged. Resumable: rollouts already in ``out`` are kept.

    ``on_rollout(ep, video, actions)`` is called for every newly relabelled rollout, as :func:`distill` calls
    it (the quality gate), with ``ep`` rebuilt from the record (``withheld_task_ids`` marks
    ``ep.meta["withheld"]``) and ``video`` the stored frames at the student's size."""
    from tqdm.auto import tqdm

    if os.path.abspath(source) == os.path.abspath(out):
        raise ValueError(f"--relabel-from {source} and --out are the same folder; the source stays as it is")
    src, buf = PseudoBuffer(source), PseudoBuffer(out)
    indices = src.indices()
    if not indices:
        raise ValueError(f"the pseudo-data buffer at {source} is empty; nothing to relabel")
    idm_size = tuple(idm_action.config.image_size)
    written = skipped = 0
    for idx in tqdm(indices, desc="relabel", disable=not progress):
        if buf.has(idx):
            skipped += 1
            continue
        rec = src.read(idx)
        if rec.get("frames") is None:
            raise ValueError(f"{src.path(idx)} has no frames (written before buffers kept them); distill again")
        if rec.get("labels") != "true":
            vi = resize_uint8(np.asarray(rec["frames"]), idm_size)
            rec["actions"], rec["states"], rec["action_mask"] = idm_labels(idm_action, idm_state, vi)
            rec["relabelled_from"] = os.path.abspath(source)
            if on_rollout is not None:
                on_rollout(record_episode(rec, withheld_task_ids), np.asarray(rec["frames"]), rec["actions"])
        buf.write(idx, rec)
        written += 1
    return {"written": written, "skipped": skipped, "total": len(buf)}


def record_episode(rec: dict, withheld_task_ids=()) -> Episode:
    """The first-frame episode a buffer record was generated from (task, init state, instruction, frame 0)."""
    first = np.asarray(rec["frames"])[:1]
    half = first.shape[2] // 2
    return Episode(benchmark=str(rec["benchmark"]), suite=str(rec["suite"]), task_id=int(rec["task_id"]),
                   instruction=str(rec["instruction"]), agentview=first[:, :, :half], wrist=first[:, :, half:],
                   states=np.zeros((1, 0), np.float32), actions=None, trial=int(rec["trial"]),
                   meta={"withheld": int(rec["task_id"]) in set(withheld_task_ids), "first_frame_source": "buffer"})


def _takes_generator(teacher) -> bool:
    import inspect

    try:
        return "generator" in inspect.signature(teacher.generate).parameters
    except (TypeError, ValueError):
        return False


# ============================================================================ student
def build_student(cfg: dict, variant: str, action_dim: int, state_dim: int, text_dim: int, latent_channels: int,
                  meta: bool = False) -> WAMTransformer:
    v = check_variant(variant)
    kw = dict(cfg["student"]["model"])
    kw.update(latent_channels=latent_channels, text_dim=text_dim, action_dim=action_dim, state_dim=state_dim,
              use_adapters=v["use_adapters"], num_action_experts=v["num_action_experts"])
    return build_model(WAMTransformer, kw, meta)


def _student_batch(model, vae, text, raw, device, from_frames: bool):
    z = vae.encode(torch.from_numpy(np.stack(raw["frames"])).to(device)) if from_frames else \
        torch.from_numpy(np.stack(raw["latents"])).float().to(device)
    lm = torch.from_numpy(np.stack(raw["latent_mask"])).float()
    if from_frames:
        lm = latent_validity(lm, vae.temporal_stride)
    a = torch.from_numpy(np.stack(raw["actions"]).astype(np.float32)).to(device)
    s = torch.from_numpy(np.stack(raw["state"]).astype(np.float32)).to(device)
    return {
        "latents": z,
        "latent_mask": lm.to(device),
        "actions": (a - model.action_mean) / model.action_std,
        "action_mask": torch.from_numpy(np.stack(raw["action_mask"])).float().to(device),
        "state": (s - model.state_mean) / model.state_std,
        "text": text.encode(raw["instr"]).to(device),
    }


NORMALIZATIONS = ("min/max", "mean/std")


def set_normalization(model: WAMTransformer, actions: np.ndarray, states: np.ndarray, mode: str = "min/max") -> None:
    """Set the model's action / proprio normalisation ``(x - mean) / std`` from the real training data.

    ``min/max`` (Fast-WAM's ``norm_default_mode``, the paper is silent) maps each dimension's
    [min, max] to [-1, 1]; a dimension whose range is below 1e-4 is only shifted (x - min), as
    Fast-WAM's normaliser does. ``mean/std`` standardises, with a 1e-2 floor on std.
    """
    if mode not in NORMALIZATIONS:
        raise ValueError(f"unknown student.normalization {mode!r}; valid: {', '.join(NORMALIZATIONS)}")
    for x, mean_buf, std_buf in ((actions, model.action_mean, model.action_std),
                                 (states, model.state_mean, model.state_std)):
        x = np.asarray(x, np.float64)
        if mode == "min/max":
            lo, hi = x.min(0), x.max(0)
            flat = hi - lo < 1e-4
            mean, std = np.where(flat, lo, (hi + lo) / 2), np.where(flat, 1.0, (hi - lo) / 2)
        else:
            # Floor on std: a dim constant in the demos must not blow up a slightly different input at deployment.
            mean, std = x.mean(0), np.maximum(x.std(0), 1e-2)
        mean_buf.copy_(torch.from_numpy(mean.astype(np.float32)))
        std_buf.copy_(torch.from_numpy(std.astype(np.float32)))


def train_student(real_episodes, pseudo_records, cfg: dict, out: str, variant: str = "vid2wam",
                  env: DistEnv | None = None, resume: bool = True, stop_after: int | None = None) -> dict:
    env = env or DistEnv()
    v = check_variant(variant)
    seed = int(cfg.get("seed", 0))
    seed_everything(seed)
    sc, tcfg = cfg["student"], cfg["student"]["train"]
    if v["pseudo"] and not pseudo_records:
        raise ValueError(f"variant {variant!r} trains on pseudo data: pass a non-empty distillation buffer (--pseudo)")
    vae = VideoVAE.from_config(sc["vae"]).to(env.device)
    text = TextEncoder.from_config(cfg["text_encoder"], device=env.device)
    a_dim, s_dim = dims_of(real_episodes)
    model = build_student(cfg, variant, a_dim, s_dim, text.dim, vae.latent_channels)  # to the device in train_loop
    if sc.get("video_expert_path"):
        info = load_wan_video_expert(model, sc["video_expert_path"])
        if env.is_main:
            print(f"[student] video expert: {len(info['loaded'])} tensors from Wan, {len(info['skipped'])} skipped")
    if sc.get("action_init_from_video", False):  # Fast-WAM's width-interpolated ActionDiT init
        info = init_action_experts_from_video(model)
        if env.is_main:
            print(f"[student] action expert from the video expert: {len(info['interpolated'])} tensors interpolated, "
                  f"{len(info['copied'])} copied")
    acts = np.concatenate([e.actions for e in real_episodes])
    sts = np.concatenate([e.states for e in real_episodes])
    set_normalization(model, acts, sts, sc.get("normalization", "min/max"))
    cache = make_frames(real_episodes, cfg)
    ts = vae.temporal_stride
    n_future = int(sc["video_frames"])
    # Real windows: F latents every `video_stride` steps (or contiguous 1 + ts*F frames for a temporal VAE).
    r_frames, r_stride = (n_future, int(sc["video_stride"])) if ts == 1 else (n_future * ts, 1)
    chunk = int(model.config.chunk_size)
    cache_text_features(
        text, {e.instruction for e in real_episodes} | {r["instruction"] for r in (pseudo_records or [])}, out, env
    )
    beta, lr_, lp_ = float(sc["beta"]), float(sc["lambda_real"]), float(sc["lambda_pseudo"])
    shifts = dict(shift_video=float(sc["time_shift_video"]), shift_action=float(sc["time_shift_action"]),
                  loss_weighting=sc.get("loss_weighting", "fastwam"))
    per_frame = ts == 1  # without temporal compression, buffer latents can be windowed directly

    p_stride = int(pseudo_records[0].get("latent_stride", 1)) if v["pseudo"] else 1

    def sample_fn(g, bs):  # one real and (for the pseudo variants) one pseudo micro-batch per update
        raw, rawp = sample_real_batch(cache, bs, r_frames, r_stride, chunk, g), None
        if v["pseudo"] and per_frame:
            rawp = sample_pseudo_batch(pseudo_records, bs, n_future, p_stride, chunk, g)
        elif v["pseudo"]:  # windows anywhere in the rollout, encoded from its frames like the real ones
            rawp = sample_pseudo_frame_batch(pseudo_records, bs, r_frames, r_stride, chunk, g)
        return raw, rawp

    def step_fn(step, g, bs, batch):
        raw, rawp = batch
        lr_losses = model.flow_matching_losses(_student_batch(model, vae, text, raw, env.device, True), "real",
                                               generator=g, **shifts)
        loss = lr_ * (lr_losses["action"] + beta * lr_losses["video"])
        logs = {
            "loss": loss.detach(),
            "real_action": lr_losses["action"].detach(),
            "real_video": lr_losses["video"].detach(),
        }
        if v["pseudo"]:
            pl = model.flow_matching_losses(_student_batch(model, vae, text, rawp, env.device, not per_frame),
                                            "pseudo",
                                            action_loss=v["pseudo_action"], video_loss=v["pseudo_video"],
                                            generator=g, **shifts)
            l_pseudo = pl.get("action", 0.0) + beta * pl.get("video", 0.0)
            loss = loss + lp_ * l_pseudo
            logs["loss"] = loss.detach()
            logs.update({f"pseudo_{k}": val.detach() for k, val in pl.items()})
        return loss, logs

    res = train_loop(step_fn=step_fn, models={"model": model}, tcfg=tcfg, out_dir=out, env=env, seed=seed,
                     desc=f"student/{variant}", resume=resume, stop_after=stop_after,
                     max_micro=auto_micro_batch(cfg, "student", env), sample_fn=sample_fn, workers=data_workers(cfg))
    model = res["models"]["model"]  # unsharded (None on ranks > 0 of a sharded run)
    if env.is_main and res["finished"]:
        save_student(out, model, vae, cfg, variant, action_range=(acts.min(0).tolist(), acts.max(0).tolist()))
    res["model"] = model
    return res


def save_student(out: str, model: WAMTransformer, vae: VideoVAE, cfg: dict, variant: str,
                 action_range: tuple | None = None) -> None:
    model.save_pretrained(os.path.join(out, "model"))
    vae.save_pretrained(os.path.join(out, "vae"))
    sc = cfg["student"]
    meta = {"variant": variant, "view_size": list(cfg["view_size"]), "text_encoder": cfg["text_encoder"],
            "sample_steps": sc["sample_steps"], "execute_steps": sc["execute_steps"],
            "time_shift_action": sc["time_shift_action"], "config_name": cfg.get("name"),
            # what the video expert predicts: video_frames future latents, video_stride recorded steps apart
            "video_frames": int(sc["video_frames"]), "video_stride": int(sc["video_stride"]),
            "time_shift_video": float(sc["time_shift_video"])}
    if action_range is not None:  # sampled chunks are clipped to the demonstrated range (flow samples can overshoot)
        meta["action_low"], meta["action_high"] = [list(map(float, r)) for r in action_range]
    with open(os.path.join(out, "wam_config.json"), "w") as f:
        json.dump(meta, f, indent=2)


def untrained_checkpoints(cfg: dict, root: str, action_dim: int, state_dim: int, seed: int = 0) -> dict:
    """Freshly initialised Fast-WAM and Vid2WAM students, a teacher and an action IDM at ``cfg``'s sizes,
    saved under ``root`` as trained ones are: ``{"fastwam", "vid2wam", "teacher", "idm": folder}``. For
    measurements that do not depend on the weights (latency, eval throughput)."""
    torch.manual_seed(seed)
    paths = {}
    text_dim = TextEncoder.from_config(cfg["text_encoder"]).dim
    for variant in ("fastwam", "vid2wam"):
        vae = VideoVAE.from_config(cfg["student"]["vae"])
        model = build_student(cfg, variant, action_dim, state_dim, text_dim, vae.latent_channels)
        save_student(os.path.join(root, variant), model, vae, cfg, variant)
        paths[variant] = os.path.join(root, variant)
    build_teacher(cfg).save_pretrained(os.path.join(root, "teacher", "model"))
    paths["teacher"] = os.path.join(root, "teacher")
    icfg = cfg["idm"]
    IDMResNet(out_dim=action_dim, frame_offset=int(icfg["frame_offset"]), image_size=list(frame_size(cfg)),
              **icfg["model"]).save_pretrained(os.path.join(root, "idm", "action", "model"))
    paths["idm"] = os.path.join(root, "idm")
    return paths
