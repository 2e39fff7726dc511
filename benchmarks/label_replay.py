"""Are a pseudo buffer's labels the motion its video shows? Replay them open-loop in the simulator.

For each withheld-task rollout of a ``v2w distill`` buffer (``--buffer``, repeatable), the env is reset to the
rollout's own init state and the IDM's labels are executed as they are. It reports how many replays solve the
task, and the moving-pixel MSE between the replayed frames and the buffer's frames (pixels that move in the
buffer's video), beside holding the buffer's first frame. Labels that are the video's motion replay close to it;
labels of an oracle (simulator) buffer are the reference. Open-loop replay drifts, so even good labels need not
solve the task.

Usage::

    python benchmarks/label_replay.py --data runs/quickstart/data --buffer runs/x/study/buffer-learned-120f \\
        --buffer runs/x/study/buffer-oracle-120f
"""

from __future__ import annotations

import argparse
import glob
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

QUICKSTART = dict(benchmark="metaworld", suite="mt50", regime="novel", split="siblings", tasks="4,18,20,21,48,49")


def replay(buffer: str, firsts: dict, sim) -> dict:
    """Replay every withheld rollout of ``buffer`` (one in ``firsts``, keyed by (task, trial)) in ``sim``'s envs."""
    import numpy as np

    from v2w_policies.models.frames import compose
    from v2w_policies.training.buffer import PseudoBuffer
    from v2w_policies.training.quality import moving_mse, moving_pixels

    buf = PseudoBuffer(buffer)
    solved, mse, still = [], [], []
    for index in buf.indices():
        rec = buf.read(index)
        first = firsts.get((rec["task_id"], rec["trial"]))
        if first is None:  # a seen task's rollout, or an init state outside --trials
            continue
        actions, video = rec["actions"], rec["frames"]
        view = (video.shape[1], video.shape[2] // 2)  # the composite is [agentview | wrist]
        env = sim.env_for(first.benchmark, first.suite, first.task_id)
        obs, info = env.reset(options={"trial": int(first.trial)})
        frames, ok = [compose(obs["agentview"], obs["wrist"], view)], False
        for a in actions[:-1]:  # the last label is padding
            obs, _, terminated, truncated, info = env.step(np.clip(a, -1, 1))
            frames.append(compose(obs["agentview"], obs["wrist"], view))
            ok = ok or bool(info.get("success", False))
            if terminated or truncated:
                break
        n = min(len(frames), len(video))
        rep, gen = np.stack(frames[:n]).astype(np.float32) / 255, video[:n].astype(np.float32) / 255
        moving = moving_pixels(gen)  # the pixels that move in the buffer's video
        if moving.any():
            mse.append(moving_mse(gen, rep, moving))
            still.append(moving_mse(gen, gen[:1], moving))
        solved.append(ok)
    if not solved:
        raise SystemExit(f"{buffer}: no withheld-task rollout with a first frame in --trials")
    return {"buffer": buffer, "rollouts": len(solved), "solved": int(sum(solved)),
            "replay_mse": float(np.mean(mse)), "still_mse": float(np.mean(still))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the study's demo folder")
    ap.add_argument("--buffer", action="append", required=True, help="a v2w distill output folder (repeatable)")
    ap.add_argument("--trials", type=int, default=10, help="withheld init states 0..N-1")
    for k, v in QUICKSTART.items():
        ap.add_argument(f"--{k}", default=v)
    args = ap.parse_args(argv)
    for b in args.buffer:
        if not glob.glob(os.path.join(b, "rollout_*.h5")):
            ap.error(f"--buffer {b}: no rollout_*.h5 there (a `v2w distill --out` folder)")

    from v2w_envs.data.builder import RegimeDataset
    from v2w_policies.training.sim_teachers import OracleTeacher

    ds = RegimeDataset(args.data, benchmark=args.benchmark, suite=args.suite, regime=args.regime, split=args.split,
                       tasks=[int(t) for t in args.tasks.split(",")])
    firsts = {(f.task_id, f.trial): f for f in ds.first_frames(source="env", trials=range(args.trials),
                                                               which="withheld")}
    sim = OracleTeacher()  # its envs, cached per task; no expert runs here
    for b in args.buffer:
        r = replay(b, firsts, sim)
        print(f"{Path(b).name}: {r['rollouts']} withheld rollouts; labels replayed open-loop solve {r['solved']}; "
              f"replayed vs buffer frames, moving-pixel MSE {r['replay_mse']:.4f} (buffer's first frame held: "
              f"{r['still_mse']:.4f}, ratio {r['replay_mse'] / r['still_mse']:.2f})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
