"""A short GPU check of the paper-scale path: real widths, few layers, bf16, FSDP2 on one rank.

    python benchmarks/gpu_check.py                       # on one H100 / H200 (sized for < 8 min; not yet timed)
    python benchmarks/gpu_check.py --out leaderboards/tables/gpu_check.md
    python benchmarks/gpu_check.py --tiny --device cpu   # CI: narrow widths, seconds

What it runs, each on randomly initialised weights of the paper's widths (``--layers`` transformer
layers instead of 30 / 40, so it fits any 80 GB GPU and a few minutes):

1. student (Vid2WAM) training step: FSDP2 (one rank), bf16 compute with fp32 master weights,
   per-layer activation checkpointing, a real and a pseudo forward, backward, AdamW step;
2. teacher (Wan2.1-I2V layout) training step, sharded per block, checkpointed per block;
3. one teacher rollout chunk (the configured sampling steps, guidance passes included), decoded
   by the Wan2.1 VAE and labelled by the IDM: the teacher+IDM policy's chunk;
4. one KV-cached action chunk of Fast-WAM and of Vid2WAM (current frame through the Wan2.2 VAE,
   context cached, ``sample_steps`` denoising steps on the action tokens);
5. batched policy: the same chunk for 1, 2, 4 and 8 environments in one call (what
   ``act_batch`` and ``v2w eval --envs-per-worker N`` run), ms per call and per environment;
6. rendering: LIBERO-equal frames of our env (goal task 9, both cameras read every step) on this
   machine's EGL (the GPU's, on a GPU box), steps per second, and the frames' mean absolute error
   against the same episode rendered on the CPU (Mesa's llvmpipe), each in a fresh process.

It prints peak GPU memory of 1-2 beside ``v2w plan``'s estimate for the same reduced model, and
chunk latencies measured at two depths and extrapolated linearly to the paper's depth, beside the
paper's row (209.1 / 212.5 / 4894.5 ms for Fast-WAM / Vid2WAM / teacher policy, on an RTX 4090).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER_MS = {"fastwam": 209.1, "vid2wam": 212.5, "teacher+idm": 4894.5}


def _sync(device):
    import torch

    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _timed(device, fn, n: int):
    """Call ``fn()`` ``n`` times, the device synchronized around each: (the last result, each call's seconds)."""
    times = []
    for _ in range(n):
        _sync(device)
        t0 = time.perf_counter()
        out = fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return out, times


def _timed_train_steps(device, opt, loss_fn, n: int = 2):
    """``n`` optimizer steps on ``loss_fn()``: (the last loss, the last step's seconds). The last is the one
    to report: the first allocates the optimizer state."""

    def step():
        loss = loss_fn()
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        return loss

    loss, times = _timed(device, step, n)
    return loss, times[-1]


def _peak_reset(device):
    import torch

    if device.startswith("cuda"):
        torch.cuda.synchronize()
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()


def _peak(device) -> float | None:
    import torch

    return torch.cuda.max_memory_allocated() / 2**30 if device.startswith("cuda") else None


def reduced_config(tiny: bool, layers: int) -> dict:
    from v2w_policies.configs import load_config
    from v2w_policies.training.paper_path import narrow_paper_config

    cfg = narrow_paper_config() if tiny else copy.deepcopy(load_config("paper"))
    cfg["student"]["model"]["num_layers"] = layers
    cfg["teacher"]["transformer"]["num_layers"] = layers
    return cfg


def student_inputs(cfg, model, b, device, g):
    import torch

    h, w = cfg["view_size"]
    vae = cfg["student"]["vae"]["wan_config"]
    s = int(vae.get("scale_factor_spatial", 16))
    f = 1 + int(cfg["student"]["video_frames"])
    c = int(vae["z_dim"])
    te = cfg["text_encoder"]
    n_text = int(te.get("tokens") or 1)
    a = model.config.action_dim
    return {
        "latents": torch.randn(b, c, f, h // s, 2 * w // s, generator=g).to(device),
        "latent_mask": torch.ones(b, f, device=device),
        "actions": torch.randn(b, model.config.chunk_size, a, generator=g).to(device),
        "action_mask": torch.ones(b, model.config.chunk_size, device=device),
        "state": torch.randn(b, model.config.state_dim, generator=g).to(device),
        "text": torch.randn(b, n_text, int(te["dim"]), generator=g).to(device),
    }


def train_step_student(cfg, device, batch, bf16):
    import torch

    from v2w_policies.training.common import DistEnv, enable_activation_checkpointing, make_optimizer, shard_model
    from v2w_policies.training.pipeline import build_student

    env = DistEnv(device=device)
    z = int(cfg["student"]["vae"]["wan_config"]["z_dim"])
    model = build_student(cfg, "vid2wam", 7, 8, int(cfg["text_encoder"]["dim"]), z)
    n = sum(p.numel() for p in model.parameters())
    enable_activation_checkpointing(model)
    shard_model(model, env, bf16)
    opt = make_optimizer(model.parameters(), cfg["student"]["train"])
    g = torch.Generator().manual_seed(0)

    def loss_fn():
        with torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=bf16):
            inp = student_inputs(cfg, model, batch, device, g)
            real = model.flow_matching_losses(inp, "real", generator=g)
            pseudo = model.flow_matching_losses(inp, "pseudo", generator=g)
            return real["action"] + real["video"] + 0.25 * (pseudo["action"] + pseudo["video"])

    loss, seconds = _timed_train_steps(device, opt, loss_fn)
    assert torch.isfinite(loss).item(), "student loss is not finite"
    return {"params": n, "loss": float(loss), "step_s": round(seconds, 3)}


def build_teacher(cfg, device, dtype):
    import torch

    from v2w_policies.models.teacher import VideoTeacher, build_wan_transformer
    from v2w_policies.models.text import TextEncoder
    from v2w_policies.models.vae import VideoVAE

    tr = build_wan_transformer(cfg["teacher"]["transformer"], 16, int(cfg["text_encoder"]["dim"]))
    opts = {k: v for k, v in cfg["teacher"].items() if k in ("time_shift", "sample_steps", "cfg_language",
                                                             "cfg_history", "chunk_latent_frames")}
    text = TextEncoder(kind="hash", dim=int(cfg["text_encoder"]["dim"]), tokens=cfg["text_encoder"].get("tokens"))
    teacher = VideoTeacher(
        tr, VideoVAE.from_config(cfg["teacher"]["vae"]), text, opts, image_encoder=torch.nn.Identity()
    )
    teacher.vae.to(device, dtype)
    return teacher


def teacher_inputs(cfg, b, device, g, frames=None):
    import torch

    h, w = cfg["view_size"]
    f = frames or 1 + (int(cfg["teacher"]["clip_frames"]) - 1) // 4
    n_text = int(cfg["text_encoder"].get("tokens") or 1)
    img = int(cfg["teacher"]["transformer"].get("image_dim") or 0)
    z = torch.randn(b, 16, f, h // 8, 2 * w // 8, generator=g).to(device)
    text = torch.randn(b, n_text, int(cfg["text_encoder"]["dim"]), generator=g).to(device)
    image = torch.randn(b, 257, img, generator=g).to(device) if img else None
    return z, text, image


def train_step_teacher(cfg, device, batch, bf16):
    import torch

    from v2w_policies.training.common import DistEnv, enable_activation_checkpointing, make_optimizer, shard_model

    env = DistEnv(device=device)
    teacher = build_teacher(cfg, "cpu", torch.float32)
    n = sum(p.numel() for p in teacher.transformer.parameters())
    enable_activation_checkpointing(teacher.transformer)
    shard_model(teacher.transformer, env, bf16)
    opt = make_optimizer(teacher.transformer.parameters(), cfg["teacher"]["train"])
    g = torch.Generator().manual_seed(0)

    def loss_fn():
        z, text, image = teacher_inputs(cfg, batch, device, g)
        with torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=bf16):
            return teacher.training_loss(z, text, None, g, image=image)

    loss, seconds = _timed_train_steps(device, opt, loss_fn)
    assert torch.isfinite(loss).item(), "teacher loss is not finite"
    return {"params": n, "loss": float(loss), "step_s": round(seconds, 3)}


def teacher_chunk_latency(cfg, device, bf16, repeats=1):
    """One rollout chunk: denoise ``chunk_latent_frames`` latents, decode them, label the frames with the IDM."""
    import numpy as np
    import torch

    from v2w_policies.models.idm import IDMResNet

    dtype = torch.bfloat16 if bf16 else torch.float32
    teacher = build_teacher(cfg, "cpu", torch.float32)
    teacher.transformer.to(device, dtype).eval()
    teacher.vae.to(device, dtype)
    h, w = cfg["view_size"]
    idm = IDMResNet(out_dim=7, frame_offset=cfg["idm"]["frame_offset"], image_size=(h, 2 * w),
                    **cfg["idm"]["model"]).to(device).eval()
    g = torch.Generator().manual_seed(0)
    f = int(cfg["teacher"]["chunk_latent_frames"])
    z, text, image = teacher_inputs(cfg, 1, device, g, frames=f)

    def chunk():
        lat = teacher.sample_chunk(z[:, :, :1], f, text, generator=g, image=image)
        video = teacher.vae.decode(lat)[0].cpu().numpy()
        return idm.label_video(np.ascontiguousarray(video))

    with torch.no_grad(), torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=bf16):
        acts, times = _timed(device, chunk, repeats + 1)  # the first is warm-up
    assert np.isfinite(acts).all()
    return min(times[1:]) * 1000.0


def action_chunk_latency(cfg, device, variant, bf16, repeats=3, batch: int = 1):
    """One KV-cached action chunk (for ``batch`` environments at once): current frame through the student VAE,
    context cached, action denoising."""
    import numpy as np
    import torch

    from v2w_policies.models.vae import VideoVAE
    from v2w_policies.training.pipeline import build_student

    dtype = torch.bfloat16 if bf16 else torch.float32
    z = int(cfg["student"]["vae"]["wan_config"]["z_dim"])
    model = build_student(cfg, variant, 7, 8, int(cfg["text_encoder"]["dim"]), z).to(device, dtype).eval()
    vae = VideoVAE.from_config(cfg["student"]["vae"]).to(device, dtype)
    h, w = cfg["view_size"]
    frame = torch.from_numpy(np.random.default_rng(0).integers(0, 255, (batch, 1, h, 2 * w, 3), dtype=np.uint8))
    n_text = int(cfg["text_encoder"].get("tokens") or 1)
    text = torch.randn(batch, n_text, int(cfg["text_encoder"]["dim"])).to(device, dtype)
    state = torch.zeros(batch, 8, device=device, dtype=dtype)

    def chunk():
        lat = vae.encode(frame.to(device)).to(dtype)
        return model.sample_actions(lat, state, text, num_steps=int(cfg["student"]["sample_steps"]), use_cache=True)

    with torch.no_grad(), torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=bf16):
        y, times = _timed(device, chunk, repeats + 1)  # the first is warm-up
    assert torch.isfinite(y).all()
    return min(times[1:]) * 1000.0


BATCHES = (1, 2, 4, 8)


def batched_policy_latency(cfg, device, bf16) -> dict:
    """ms per batched chunk call at each batch size, and the speedup per environment over one at a time."""
    out = {}
    for variant in ("fastwam", "vid2wam"):
        ms = {b: action_chunk_latency(cfg, device, variant, bf16, repeats=2, batch=b) for b in BATCHES}
        out[variant] = {str(b): {"ms_per_call": round(ms[b], 1), "ms_per_env": round(ms[b] / b, 1),
                                 "x_vs_one_at_a_time": round(b * ms[1] / ms[b], 2)} for b in BATCHES}
    return out


MESA_EGL = "/usr/share/glvnd/egl_vendor.d/50_mesa.json"  # glvnd's Mesa vendor file: EGL on llvmpipe (CPU)


def rendering_stage(size: int, steps: int) -> dict:
    """Our env's LIBERO-equal loop on this machine's EGL and on Mesa's CPU EGL, in fresh processes."""
    import importlib.util

    # benchmarks/env_step.py by path (the scripts never edit the import path); its subprocesses find it
    # through the PYTHONPATH env_step.in_subprocess gives them
    spec = importlib.util.spec_from_file_location("env_step", ROOT / "benchmarks" / "env_step.py")
    env_step = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("env_step", env_step)
    spec.loader.exec_module(env_step)

    common = dict(suite="goal", task_id=9, size=size, steps=steps, quality="libero", read_every=1)
    here = env_step.in_subprocess("ours_loop", env_overrides={"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"},
                                  **common)
    cpu_env = {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    if os.path.exists(MESA_EGL):
        cpu_env["__EGL_VENDOR_LIBRARY_FILENAMES"] = MESA_EGL
    cpu = env_step.in_subprocess("ours_loop", env_overrides=cpu_env, **common)
    return {"image_size": size, "steps": steps, "cameras": 2,
            "egl": {"renderer": here["gl_renderer"], "steps_per_s": round(steps / here["seconds"], 2)},
            "cpu": {"renderer": cpu["gl_renderer"], "steps_per_s": round(steps / cpu["seconds"], 2)},
            "mae_vs_cpu": round(env_step.frame_error(here["frames"], cpu["frames"]), 4)}


def planned(cfg, stage: str, batch: int, gpu_mem: float) -> float:
    """The plan's per-GPU bytes for this stage, without the frozen modules (the check does not load them)."""
    from v2w_policies.training.memory_plan import plan

    s = {p.name.split(" (")[0]: p for p in plan(cfg, 1, gpu_mem)}[stage]
    return (s.fixed() - s.frozen_bytes + batch * s.act_per_sample) / 2**30


STAGES = ("train", "latency", "batched", "rendering")


def run(tiny: bool, device: str, layers: tuple[int, int], batch: int, log=print, render_size: int | None = None,
        render_steps: int = 48, stages: tuple[str, ...] = STAGES) -> dict:
    import torch

    bf16 = device.startswith("cuda")
    gpu_mem = torch.cuda.get_device_properties(0).total_memory / 2**30 if bf16 else 80.0
    report = {"device": torch.cuda.get_device_name(0) if bf16 else "cpu", "dtype": "bfloat16" if bf16 else "float32",
              "config": "paper-narrow" if tiny else "paper", "layers": list(layers), "batch": batch,
              "torch": torch.__version__, "train": {}, "latency_ms": {}}
    from v2w_policies.configs import load_config

    paper = load_config("paper")  # latencies are extrapolated to the paper's depths
    depth = {"student": int(paper["student"]["model"]["num_layers"]),
             "teacher": int(paper["teacher"]["transformer"]["num_layers"])}
    cfg = reduced_config(tiny, layers[0])
    for name, fn, stage in (("student", train_step_student, "student training"),
                            ("teacher", train_step_teacher, "teacher training")) if "train" in stages else ():
        _peak_reset(device)
        res = fn(cfg, device, batch, bf16)
        res["peak_gib"] = _peak(device)
        res["plan_gib"] = round(planned(cfg, stage, batch, gpu_mem), 4)
        report["train"][name] = res
        log(f"[gpu-check] {name} train step ({layers[0]} layers, batch {batch}): {res}")
    lat = {}
    for L in layers if "latency" in stages else ():
        cfg = reduced_config(tiny, L)
        lat[L] = {"fastwam": action_chunk_latency(cfg, device, "fastwam", bf16),
                  "vid2wam": action_chunk_latency(cfg, device, "vid2wam", bf16),
                  "teacher+idm": teacher_chunk_latency(cfg, device, bf16)}
        log(f"[gpu-check] chunk latency at {L} layers (ms): { {k: round(v, 1) for k, v in lat[L].items()} }")
    a, b = layers
    for k in PAPER_MS if lat else ():
        d = depth["teacher"] if k == "teacher+idm" else depth["student"]
        slope = (lat[b][k] - lat[a][k]) / (b - a)
        report["latency_ms"][k] = {"short": round(lat[a][k], 1), "long": round(lat[b][k], 1), "paper_depth": d,
                                   "extrapolated": round(lat[a][k] + slope * (d - a), 1),
                                   "paper_rtx4090": PAPER_MS[k]}
    if "batched" in stages:
        report["batched_ms"] = batched_policy_latency(reduced_config(tiny, layers[0]), device, bf16)
        log(f"[gpu-check] batched chunks at {layers[0]} layers: {report['batched_ms']}")
    if "rendering" in stages:
        report["rendering"] = rendering_stage(render_size or (32 if tiny else 128), render_steps)
        log(f"[gpu-check] rendering: {report['rendering']}")
    return report


def to_markdown(r: dict) -> str:
    from leaderboards.tables_api import Report, Table

    train = Table(["training step", "params", "peak GiB", "plan GiB", "step s"])
    for k, v in r["train"].items():
        train.add(k, f"{v['params'] / 1e9:.3f}B", "n/a" if v["peak_gib"] is None else f"{v['peak_gib']:.2f}",
                  f"{v['plan_gib']:.3g}", v["step_s"])
    a, b = r["layers"]
    latency = Table(["policy", f"{a} layers", f"{b} layers", "paper depth", "extrapolated", "paper (RTX 4090)"],
                    rows=[[k, *v.values()] for k, v in r["latency_ms"].items()])
    batched = Table(["policy", "N", "ms per call", "ms per env", "x one at a time"],
                    rows=[[k, n, v["ms_per_call"], v["ms_per_env"], v["x_vs_one_at_a_time"]]
                          for k, per in r.get("batched_ms", {}).items() for n, v in per.items()])
    lines = [f"# GPU check ({r['device']}, {r['dtype']}, torch {r['torch']})", "",
             f"Command: `python benchmarks/gpu_check.py --out leaderboards/tables/gpu_check.md` (config {r['config']}, "
             f"{r['layers'][0]} and {r['layers'][1]} transformer layers at "
             f"{'narrow widths' if r['config'] != 'paper' else 'the paper widths'}, random weights, micro-batch "
             f"{r['batch']}). Plan: `v2w plan` for the same reduced model on one GPU, frozen modules left out.", "",
             train, "",
             f"Chunk latency (ms): measured at {a} and {b} layers, extrapolated linearly to the paper's depth.", "",
             latency, "", f"Batched action chunks at {a} layers (one call for N environments; `act_batch`):", "",
             batched]
    g = r.get("rendering")
    if g is not None:
        lines += ["", f"Rendering: our LIBERO-equal frames, goal task 9, two {g['image_size']} px cameras read "
                  f"every step, {g['steps']} steps:", "",
                  Table(["GL", "renderer", "steps/s"], rows=[
                      ["EGL", g["egl"]["renderer"], g["egl"]["steps_per_s"]],
                      ["CPU (Mesa EGL)", g["cpu"]["renderer"], g["cpu"]["steps_per_s"]]]), "",
                  f"Frame MAE, EGL vs CPU (of 255): {g['mae_vs_cpu']}"]
    return Report(lines + [""]).to_markdown()


def main() -> int:
    import torch

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--tiny", action="store_true", help="narrow widths (CPU, CI)")
    ap.add_argument(
        "--layers", default="2,4", help="two depths for the latency fit (default 2,4; training uses the first)"
    )
    ap.add_argument("--batch", type=int, default=1, help="micro-batch of the training steps")
    ap.add_argument("--out", default=None, help="write a Markdown report (.md) or JSON here")
    ap.add_argument("--render-size", type=int, default=None, help="camera size of the rendering stage "
                    "(default 128; 32 with --tiny)")
    ap.add_argument("--render-steps", type=int, default=48, help="env steps of the rendering stage")
    ap.add_argument("--stages", default=",".join(STAGES), help=f"stages to run (default: all of {','.join(STAGES)})")
    args = ap.parse_args()
    stages = tuple(x for x in args.stages.split(",") if x)
    unknown = set(stages) - set(STAGES)
    if unknown:
        raise SystemExit(f"--stages: unknown {', '.join(sorted(unknown))}; valid: {', '.join(STAGES)}")
    layers = tuple(int(x) for x in args.layers.split(","))
    if len(layers) != 2 or layers[0] >= layers[1] or layers[0] < 1:
        raise SystemExit(f"--layers must be two increasing depths like 2,4; got {args.layers!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit("--device cuda but no CUDA device is available; pass --device cpu --tiny")
    t0 = time.time()
    report = run(args.tiny, args.device, layers, args.batch, render_size=args.render_size,
                 render_steps=args.render_steps, stages=stages)
    report["total_seconds"] = round(time.time() - t0, 1)
    print(json.dumps(report, indent=1))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(to_markdown(report) if args.out.endswith(".md") else json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
