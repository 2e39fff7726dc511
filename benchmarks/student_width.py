"""Can the student's video expert carry its tokens? Memorise two real clips' future latents at two widths.

The teacher generated per-pixel noise while its stream (64 wide) was narrower than the 192 values a token
carries (48 patch-VAE channels x 1 x 2 x 2); the `tiny` student's video expert has the same ratio. This trains
the student's video loss alone on two demo clips (frame t and t+4, t+8, as `tiny` supervises them) at each
width, samples the futures back from the first latent (:meth:`WAMTransformer.sample_video`) and prints their
moving-pixel MSE beside copying the first frame (pixels in [0, 1]). A stream that can carry its tokens
regenerates the clips; one that cannot stays noise, whatever its loss.

Usage::

    python benchmarks/student_width.py --data runs/quickstart/data --steps 300
"""

from __future__ import annotations

import argparse
import os
import time

QUICKSTART = dict(benchmark="metaworld", suite="mt50", regime="novel", split="siblings", tasks="4,18,20,21,48,49")
WIDTHS = {64: (2, 32, 128), 256: (4, 64, 512)}  # video_hidden_dim: (heads, head_dim, ffn_dim)


def main(argv=None) -> int:
    import numpy as np
    import torch

    from v2w_policies.models.frames import compose
    from v2w_policies.models.student import WAMTransformer
    from v2w_policies.models.vae import VideoVAE
    from v2w_policies.training.data import load_trajectories
    from v2w_policies.training.quality import moving_mse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="a demo folder (e.g. the quickstart's)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--start", type=int, default=20, help="the clips' first step")
    for k, v in QUICKSTART.items():
        ap.add_argument(f"--{k}", default=v)
    args = ap.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    eps = load_trajectories("student", data=args.data, benchmark=args.benchmark, suite=args.suite,
                            regime=args.regime, split=args.split, tasks=args.tasks)
    eps = [eps[0], eps[len(eps) // 2]]  # two tasks
    steps = (args.start, args.start + 4, args.start + 8)
    clips = np.stack([np.stack([compose(e.agentview[t], e.wrist[t], (32, 32)) for t in steps]) for e in eps])
    vae = VideoVAE.from_config({"kind": "patch", "patch": 4})
    z = vae.encode(torch.from_numpy(clips))
    for width, (heads, head_dim, ffn) in WIDTHS.items():
        torch.manual_seed(0)
        model = WAMTransformer(latent_channels=z.shape[1], patch_size=(1, 2, 2), video_hidden_dim=width,
                               video_ffn_dim=ffn, action_hidden_dim=32, action_ffn_dim=64, num_layers=2,
                               num_heads=heads, head_dim=head_dim, text_dim=16, freq_dim=64, action_dim=4,
                               state_dim=4, chunk_size=8, adapter_bottleneck=16)
        opt = torch.optim.AdamW(model.parameters(), lr=1e-3, betas=(0.9, 0.95))
        g = torch.Generator().manual_seed(0)
        batch = {"latents": z.repeat(4, 1, 1, 1, 1), "text": torch.zeros(8, 1, 16), "state": torch.zeros(8, 4)}
        started = time.time()
        for _ in range(args.steps):
            loss = model.flow_matching_losses(batch, "real", action_loss=False, generator=g)["video"]
            opt.zero_grad()
            loss.backward()
            opt.step()
        model.eval()
        future = model.sample_video(z[:, :, :1], torch.zeros(2, 4), torch.zeros(2, 1, 16), 2, num_steps=10,
                                    shift=5.0, generator=torch.Generator().manual_seed(0))
        video = vae.decode(torch.cat([z[:, :, :1], future], 2)).numpy()
        for i in range(len(eps)):
            ref, pred = clips[i].astype(np.float32) / 255, video[i].astype(np.float32) / 255
            err, copy = moving_mse(ref, pred), moving_mse(ref, ref[:1])
            print(f"video {width} wide: loss {loss.item():.3f} after {args.steps} steps "
                  f"({time.time() - started:.0f} s); clip {i} (task {eps[i].task_id}): predicted MSE {err:.4f}, "
                  f"copy-first {copy:.4f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
