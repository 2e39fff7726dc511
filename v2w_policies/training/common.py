"""Shared training machinery: distributed set-up, seeds, AdamW + cosine schedule,
gradient all-reduce, atomic checkpoints and resume.

Works unchanged under ``torchrun``: ``WORLD_SIZE`` > 1 initialises a process
group (gloo on CPU, nccl on CUDA); gradients are averaged by an explicit
all-reduce (not DDP's wrapper) because the student runs two forwards per update
(real, pseudo) that touch different parameters.
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist
from tqdm.auto import tqdm


@dataclass
class DistEnv:
    rank: int = 0
    world_size: int = 1
    device: str = "cpu"

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str = "cpu") -> DistEnv:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if device == "cpu" and "OMP_NUM_THREADS" not in os.environ:
        # Oversubscribed intra-op threads are catastrophic on a shared CPU (30x slower measured here).
        torch.set_num_threads(max(1, (os.cpu_count() or 2) // world - 1))
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("config asks for device 'cuda' but no CUDA device is available; pass --device cpu")
    if world > 1:
        if not dist.is_initialized():
            dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
        rank = dist.get_rank()
        if device.startswith("cuda"):
            local = int(os.environ.get("LOCAL_RANK", "0"))
            torch.cuda.set_device(local)
            device = f"cuda:{local}"
        return DistEnv(rank, world, device)
    return DistEnv(0, 1, device)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def make_optimizer(params, tcfg: dict) -> torch.optim.Optimizer:
    return torch.optim.AdamW(
        [p for p in params if p.requires_grad],
        lr=float(tcfg["lr"]),
        betas=tuple(tcfg.get("betas", (0.9, 0.999))),
        weight_decay=float(tcfg.get("weight_decay", 0.01)),
    )


def make_scheduler(opt, tcfg: dict, total_steps: int):
    """Linear warm-up then cosine decay to ``min_lr_ratio`` of the peak."""
    warm = int(tcfg.get("warmup_steps", round(float(tcfg.get("warmup_ratio", 0.0)) * total_steps)))
    floor = float(tcfg.get("min_lr_ratio", 0.0))

    def factor(step):
        if step < warm:
            return (step + 1) / max(1, warm)
        prog = (step - warm) / max(1, total_steps - warm)
        return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, prog)))

    return torch.optim.lr_scheduler.LambdaLR(opt, factor)


def broadcast_parameters(modules, env: DistEnv) -> None:
    if env.world_size > 1:
        for m in modules:
            for t in list(m.parameters()) + list(m.buffers()):
                dist.broadcast(t.data, 0)


def allreduce_gradients(params, env: DistEnv) -> None:
    if env.world_size == 1:
        return
    for p in params:
        if not p.requires_grad:
            continue
        if p.grad is None:  # unused on this rank this step: contributes zero
            p.grad = torch.zeros_like(p)
        dist.all_reduce(p.grad, op=dist.ReduceOp.SUM)
        p.grad.div_(env.world_size)


def step_generator(seed: int, step: int, rank: int) -> torch.Generator:
    """Per-step RNG so an interrupted-then-resumed run draws the same batches and noise."""
    return torch.Generator().manual_seed(seed * 1_000_003 + step * 7919 + rank * 104_729)


class Checkpointer:
    """``out/checkpoint-last/``: each model via ``save_pretrained`` (safetensors + config.json),
    optimizer / scheduler state and ``trainer_state.json``. Written to a temp folder and renamed, so an
    interruption mid-save never leaves a half checkpoint."""

    def __init__(self, out_dir: str):
        self.out = out_dir
        self.last = os.path.join(out_dir, "checkpoint-last")

    def exists(self) -> bool:
        return os.path.exists(os.path.join(self.last, "trainer_state.json"))

    def save(self, step: int, models: dict, opt, sched, extra: dict | None = None) -> None:
        tmp = self.last + ".tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        for name, m in models.items():
            m.save_pretrained(os.path.join(tmp, name))
        torch.save({"optimizer": opt.state_dict(), "scheduler": sched.state_dict()}, os.path.join(tmp, "optimizer.pt"))
        with open(os.path.join(tmp, "trainer_state.json"), "w") as f:
            json.dump({"step": step, "time": time.time(), **(extra or {})}, f, indent=2)
        old = self.last + ".old"
        shutil.rmtree(old, ignore_errors=True)
        if os.path.exists(self.last):
            os.replace(self.last, old)
        os.replace(tmp, self.last)
        shutil.rmtree(old, ignore_errors=True)

    def load(self, models: dict, opt, sched) -> dict:
        from safetensors.torch import load_file

        for name, m in models.items():
            sd = load_file(os.path.join(self.last, name, "diffusion_pytorch_model.safetensors"))
            m.load_state_dict(sd, strict=True)
        st = torch.load(os.path.join(self.last, "optimizer.pt"), map_location="cpu", weights_only=False)
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        with open(os.path.join(self.last, "trainer_state.json")) as f:
            return json.load(f)


def train_loop(
    *,
    step_fn,
    models: dict,
    tcfg: dict,
    out_dir: str,
    env: DistEnv,
    seed: int,
    desc: str,
    eval_fn=None,
    resume: bool = True,
    stop_after: int | None = None,
    extra_state: dict | None = None,
) -> dict:
    """Run ``tcfg["steps"]`` updates of ``step_fn(step, generator) -> (loss, logs)``.

    Resumes from ``out_dir/checkpoint-last`` when present. ``stop_after`` ends this invocation after that
    many updates (used to simulate an interruption). Returns the last logs and the step reached.
    """
    total = int(tcfg["steps"])
    params = [p for m in models.values() for p in m.parameters() if p.requires_grad]
    opt = make_optimizer(params, tcfg)
    sched = make_scheduler(opt, tcfg, total)
    ckpt = Checkpointer(out_dir)
    start = 0
    if resume and ckpt.exists():
        start = int(ckpt.load(models, opt, sched)["step"])
        if env.is_main:
            print(f"[{desc}] resuming from {ckpt.last} at step {start}/{total}")
    broadcast_parameters(models.values(), env)
    clip = float(tcfg.get("grad_clip", 0) or 0)
    dtype = str(tcfg.get("dtype", "float32"))
    if dtype not in ("float32", "bfloat16"):
        raise ValueError(f"train dtype must be float32 or bfloat16, got {dtype!r}")
    # BF16 autocast (paper precision) only on CUDA; fp32 master weights and optimizer state either way.
    use_bf16 = dtype == "bfloat16" and env.device.startswith("cuda")
    accum = max(1, int(tcfg.get("grad_accum", 1)))
    save_every = int(tcfg.get("save_every", max(1, total)))
    logs: dict = {}
    history = []
    bar = tqdm(total=total, initial=start, desc=desc, disable=not env.is_main, dynamic_ncols=True, mininterval=1.0)
    done_here = 0
    step = start
    for m in models.values():
        m.train()
    while step < total:
        if stop_after is not None and done_here >= stop_after:
            break
        torch.manual_seed(seed * 31 + step * 17 + env.rank)  # dropout etc. also replay on resume
        opt.zero_grad(set_to_none=True)
        for micro in range(accum):
            g = step_generator(seed, step * accum + micro, env.rank)
            with torch.autocast(env.device.split(":")[0], dtype=torch.bfloat16, enabled=use_bf16):
                loss, logs = step_fn(step, g)
            (loss / accum).backward()
        allreduce_gradients(params, env)
        if clip > 0:
            torch.nn.utils.clip_grad_norm_(params, clip)
        opt.step()
        sched.step()
        step += 1
        done_here += 1
        logs = {k: float(v) for k, v in logs.items()}
        history.append({"step": step, **logs})
        bar.update(1)
        bar.set_postfix({k: f"{v:.4f}" for k, v in list(logs.items())[:4]})
        if eval_fn is not None and (step % int(tcfg.get("eval_every", total)) == 0 or step == total):
            eval_fn(step)
            for m in models.values():
                m.train()
        if env.is_main and (step % save_every == 0 or step == total):
            ckpt.save(step, models, opt, sched, extra_state)
        if env.world_size > 1:
            dist.barrier()
    bar.close()
    res = {"step": step, "logs": logs, "history": history, "finished": step >= total}
    if len(history) >= 2:  # mean of the first / last tenth of this invocation's updates
        k = max(1, len(history) // 10)
        for name in history[0]:
            if name != "step" and all(name in h for h in history):
                res.setdefault("first_tenth", {})[name] = sum(h[name] for h in history[:k]) / k
                res.setdefault("last_tenth", {})[name] = sum(h[name] for h in history[-k:]) / k
    return res
