"""Check the paper-scale code path: every stage once, on a CPU or a GPU.

    python benchmarks/paper_path.py                          # narrow widths, random local weights (seconds, CPU)
    python benchmarks/paper_path.py --device cuda --out runs/paper_path.json
    python benchmarks/paper_path.py --meta                   # parameter counts of the real sizes (meta device)
    python benchmarks/paper_path.py --weights-root /models --device cuda   # the real sizes, bf16

Without ``--weights-root`` the ``paper`` config is narrowed (``narrow_paper_config``:
sizes cut, every structural choice kept) and random weights are written in the layouts
of the paper's checkpoints. With it, ``/models`` must hold the diffusers-format folders
``Wan2.2-TI2V-5B-Diffusers/`` and ``Wan2.1-I2V-14B-Diffusers/`` (with ``image_encoder/``,
``text_encoder/``, ``tokenizer/``); the real sizes then train one step each at batch 1 in
bf16 with fp32 master weights and AdamW (FSDP2 on one rank). The plan for the GPU is printed
first, and a stage whose weights, gradients and AdamW state do not fit (the 6B student needs
about 96 GB of them, the 16.4B teacher about 262 GB) trains with FSDP2 CPU offload, which needs
that much host RAM instead; the trained teacher is loaded in bf16 for the rollouts and released
before the student stage.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def meta_counts() -> dict:
    from v2w_policies.configs import load_config
    from v2w_policies.models.teacher import build_wan_transformer
    from v2w_policies.training.pipeline import build_student

    cfg = load_config("paper")
    z = int(cfg["student"]["vae"]["wan_config"]["z_dim"])
    student = build_student(cfg, "vid2wam", 7, 8, int(cfg["text_encoder"]["dim"]), z, meta=True)
    teacher = build_wan_transformer(cfg["teacher"]["transformer"], 16, int(cfg["text_encoder"]["dim"]), meta=True)
    return {"student_params": sum(p.numel() for p in student.parameters()),
            "adapter_params": sum(p.numel() for n, p in student.named_parameters() if n.startswith("adapter")),
            "teacher_params": sum(p.numel() for p in teacher.parameters())}


def offload_what_does_not_fit(cfg: dict, device: str) -> None:
    """Print ``v2w plan`` for this GPU and turn on FSDP2 CPU offload for each training stage that does not fit."""
    import torch

    from v2w_policies.training.memory_plan import format_plan, plan

    if not device.startswith("cuda"):
        return
    mem = torch.cuda.get_device_properties(0).total_memory / 2**30
    stages = plan(cfg, 1, mem)
    print(format_plan(stages, 1, mem, cfg["name"], False))
    names = {"IDM training": "idm", "teacher training": "teacher", "student training": "student"}
    for s in stages:
        key = names.get(s.name.split(" (")[0])
        if key and s.largest_micro_batch(mem) < 1:
            cfg[key]["train"]["cpu_offload"] = True
            print(f"[paper-path] {s.name} does not fit {mem:.0f} GiB: {key}.train.cpu_offload=true")


def main() -> int:
    import torch

    from v2w_policies.configs import apply_overrides, load_config
    from v2w_policies.training.paper_path import (
        narrow_paper_config,
        point_at_weights,
        run_paper_path,
        write_local_weights,
    )
    from v2w_policies.training.synthetic import make_episodes

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--weights-root", default=None, help="folder with the two paper checkpoints (real sizes)")
    ap.add_argument("--meta", action="store_true", help="only print the real sizes' parameter counts")
    ap.add_argument("--workdir", default=None, help="where stages write (default: a temporary folder)")
    ap.add_argument("--out", default=None, help="write the report as JSON here")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    if args.meta:
        print(json.dumps(meta_counts(), indent=1))
        return 0
    work = args.workdir or tempfile.mkdtemp(prefix="v2w-paper-path-")
    if args.weights_root:
        cfg = load_config("paper")
        point_at_weights(cfg, args.weights_root)
        apply_overrides(cfg, ["idm.train.steps=2", "idm.train.eval_every=2", "idm.train.batch_size=2",
                              "teacher.train.steps=1", "teacher.train.batch_size=1", "teacher.train.micro_batch=1",
                              "teacher.sample_steps=2", "student.train.steps=1", "student.train.batch_size=1",
                              "student.sample_steps=2", "distill.num_frames=49"])
        offload_what_does_not_fit(cfg, args.device)
    else:
        cfg = narrow_paper_config()
    apply_overrides(cfg, args.overrides)
    cfg["device"] = args.device
    h, w = cfg["view_size"]
    episodes = make_episodes(3, length=64, size=int(h))
    t0 = time.time()
    if not args.weights_root:
        write_local_weights(cfg, os.path.join(work, "weights"), [e.instruction for e in episodes])
    report = run_paper_path(cfg, work, episodes, device=args.device)
    report.update(config=cfg["name"], view_size=[h, w], total_seconds=round(time.time() - t0, 2),
                  torch=torch.__version__,
                  gpu=torch.cuda.get_device_name(0) if args.device.startswith("cuda") else None)
    if args.device.startswith("cuda"):
        report["peak_gpu_memory_gb"] = round(torch.cuda.max_memory_allocated() / 2**30, 2)
    print(json.dumps(report, indent=1))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
