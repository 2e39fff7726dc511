"""Does a trained student listen to the instruction? A probe for the novel regime.

For each task's initial states, a student's first action chunk is sampled three
ways with the same noise seed or a second one:

* ``own``: the task's own instruction;
* ``swap``: the instruction of another task given with the same frame (e.g. the
  seen sibling's for a withheld task);
* ``reseed``: own instruction, a different noise seed (the sampling spread).

``lang`` = mean |own - swap| and ``noise`` = mean |own - reseed| (action units
in [-1, 1]); ``expert`` = mean |own - the scripted expert's first chunk|.
A student whose ``lang`` is no larger than ``noise`` acts the same whatever it
is told, so no pseudo data can teach it a task that differs only in the
instruction. Also prints the cosine similarity of the two instruction embeddings.

Usage::

    python benchmarks/language_probe.py --checkpoints runs/quickstart/fastwam runs/quickstart/study/vid2wam-oracle \\
        --pairs faucet-close-v3:faucet-open-v3,window-close-v3:window-open-v3 --trials 5
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    import numpy as np

    import v2w_policies
    from v2w_envs.factory import make_task_env
    from v2w_envs.metaworld.tasks import INSTRUCTIONS, TASK_IDS
    from leaderboards.tables_api import Report, Table, write_markdown
    from v2w_policies.vid2wam import WAMPolicy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoints", nargs="+", required=True, help="student folders (from `v2w train student`)")
    ap.add_argument("--pairs", default="faucet-close-v3:faucet-open-v3,window-close-v3:window-open-v3",
                    help="TASK:OTHER pairs (Meta-World names): frames of TASK, instruction of OTHER for `swap`")
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--out", default=None, help="also write the table as Markdown to this file")
    args = ap.parse_args()
    table = Table(["checkpoint", "task", "lang", "noise", "expert", "cos(text)"], align="llrrrr")

    pairs = [p.split(":") for p in args.pairs.split(",")]
    for task, other in pairs:
        for name in (task, other):
            if name not in TASK_IDS:
                raise SystemExit(f"unknown Meta-World task {name!r}; valid: {', '.join(TASK_IDS)}")
    # First observations and the expert's first chunk, shared by every checkpoint.
    starts = {}
    for task, _ in pairs:
        env = make_task_env("metaworld", "mt50", TASK_IDS[task], args.image_size)
        expert = v2w_policies.make("expert")
        expert.bind(env.unwrapped)
        rows = []
        for k in range(args.trials):
            obs, _ = env.reset(options={"trial": k})
            expert.reset(env.unwrapped.task)
            obs = {key: np.asarray(obs[key]) for key in ("agentview", "wrist", "state")}
            rows.append((obs, np.asarray(expert.act(obs, INSTRUCTIONS[task]), np.float32)))
        starts[task] = rows
        env.close()
    print(f"{'checkpoint':<48}{'task':<18}{'lang':>8}{'noise':>8}{'expert':>8}{'cos(text)':>10}")
    for ckpt in args.checkpoints:
        pol = WAMPolicy(ckpt)
        for task, other in pairs:
            emb = pol.text.encode([INSTRUCTIONS[task], INSTRUCTIONS[other]]).float()
            emb = emb.reshape(2, -1)
            cos = float((emb[0] @ emb[1]) / (emb[0].norm() * emb[1].norm()))
            lang, noise, err = [], [], []
            for obs, expert_chunk in starts[task]:
                def sample(instruction, seed):
                    pol.seed(seed)
                    return np.asarray(pol.act(obs, instruction), np.float32)
                own = sample(INSTRUCTIONS[task], 0)
                lang.append(np.abs(own - sample(INSTRUCTIONS[other], 0)).mean())
                noise.append(np.abs(own - sample(INSTRUCTIONS[task], 1)).mean())
                n = min(len(own), len(expert_chunk))
                err.append(np.abs(own[:n] - expert_chunk[:n]).mean())
            print(f"{os.path.relpath(ckpt):<48}{task:<18}{np.mean(lang):8.3f}{np.mean(noise):8.3f}"
                  f"{np.mean(err):8.3f}{cos:10.3f}")
            table.add(f"`{os.path.relpath(ckpt)}`", task, f"{np.mean(lang):.3f}", f"{np.mean(noise):.3f}",
                      f"{np.mean(err):.3f}", f"{cos:.3f}")
    if args.out:
        head = ["# Language probe: does the student's action depend on the instruction?", "",
                f"Command: `python benchmarks/language_probe.py --trials {args.trials} --pairs {args.pairs} "
                f"--checkpoints ...`; machine: 2-core x86_64 CPU, no GPU. Mean |action difference| of the first "
                "chunk (action units in [-1, 1]) over the task's first init states: `lang` = own vs the other "
                "task's instruction (same noise seed), `noise` = own instruction, another noise seed, `expert` = "
                "vs the scripted expert's first chunk; `cos` = cosine of the two instruction embeddings.", ""]
        write_markdown(Report(head + [table, ""]), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
