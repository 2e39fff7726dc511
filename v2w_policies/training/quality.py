"""Quality gates for a distillation buffer, printed by ``v2w distill``.

For a sample of rollouts, the scripted expert is replayed in the simulator from
the same initial state (benchmark, suite, task, trial) and compared with what the
teacher generated and what the IDM read from it:

* **teacher moving-pixel MSE**: mean squared error (pixels in [0, 1]) between the
  teacher's frames and the expert's frames at the same time step, over the pixels
  that move in the expert's future (|x_t - x_0| > 0.1 in any channel), beside two
  baselines: *copy first frame* (a video that never moves) and *mean future* (the
  time-aligned mean of the real demos of the task; of all real demos for a task
  without any, i.e. a withheld task).
* **IDM L1 on generated frames**: mean absolute error between the IDM's actions
  and the expert's actions at the same step (also per action dimension), beside the *task-and-step average*
  action of the real demos (a labeller that ignores the frames); and the paper's ValAcc
  (App. A: the share of steps whose every action dimension is within 0.05) of both, and the *sign
  agreement*: the share of the expert's clear moves (|a| > 0.1 on a dimension) whose label has the same
  sign, 0.5 for labels that carry no information about the frames' motion.

A teacher is only useful to distil from if it beats the baselines; numbers that
don't are printed as such rather than hidden.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from v2w_policies.models.frames import compose
from v2w_policies.models.idm import val_accuracy

MOVING_THRESHOLD = 0.1
CLEAR_MOVE = 0.1  # an expert action component this large is a move whose direction a label must get


def sign_agreement(labels: np.ndarray, expert: np.ndarray) -> float | None:
    """Share of the expert's clear moves (``|expert| > CLEAR_MOVE``, per step and dimension) whose label has
    the same sign; None when the expert makes none."""
    clear = np.abs(expert) > CLEAR_MOVE
    if not clear.any():
        return None
    return float((np.sign(labels) == np.sign(expert))[clear].mean())


def moving_pixels(ref: np.ndarray) -> np.ndarray:
    """Mask of the pixels of float frames ``ref`` (T, H, W, 3) in [0, 1] that differ from its first frame by
    more than :data:`MOVING_THRESHOLD` in any channel (broadcast over the channels)."""
    return np.broadcast_to(np.abs(ref - ref[:1]).max(-1, keepdims=True) > MOVING_THRESHOLD, ref.shape)


def moving_mse(ref: np.ndarray, video: np.ndarray, moving: np.ndarray | None = None) -> float | None:
    """Mean squared error of float frames ``video`` against ``ref`` (both in [0, 1]) over the pixels that move
    in ``ref`` (:func:`moving_pixels`, or the mask ``moving`` already made for it); ``video`` broadcasts, so
    ``ref[:1]`` gives the copy-first baseline. None when no pixel moves."""
    moving = moving_pixels(ref) if moving is None else moving
    if not moving.any():
        return None
    return float(((np.broadcast_to(video, ref.shape) - ref) ** 2)[moving].mean())


def heldout_first_frames(dataset, rollouts: int, trial_start: int) -> dict[str, list]:
    """The boards' held-out start states: per group (``seen``, ``withheld``), ``rollouts`` first frames from
    env resets at init states ``trial_start`` on (no demo's), as many states per task as the group needs."""
    out = {}
    for group, ids in (("seen", dataset.seen_task_ids), ("withheld", dataset.withheld_task_ids)):
        per_task = -(-rollouts // max(1, len(ids)))
        out[group] = dataset.first_frames(source="env", seen_source="env", which=group,
                                          trials=range(trial_start, trial_start + per_task))[:rollouts]
    return out


def stack_mean(arrays: list[np.ndarray], length: int) -> np.ndarray | None:
    """Time-aligned mean of sequences (each padded with its last element to ``length``)."""
    if not arrays:
        return None
    padded = [np.concatenate([a[:length], np.repeat(a[-1:], max(0, length - len(a)), 0)]) for a in arrays]
    return np.mean(np.stack(padded).astype(np.float32), axis=0)


class QualityGate:
    def __init__(self, real_episodes, max_rollouts: int = 12, image_size: int = 64):
        from v2w_policies.training.sim_teachers import OracleTeacher

        self.real = defaultdict(list)
        for ep in real_episodes:
            if ep.actions is not None:
                self.real[ep.task_id].append(ep)
        self.max_rollouts = int(max_rollouts)
        self.oracle = OracleTeacher(image_size=image_size)
        self.rows: list[dict] = []

    def __call__(self, ep, video: np.ndarray, actions: np.ndarray) -> None:
        # Half the sample from seen tasks, half from withheld ones (distill visits seen first).
        withheld = bool(ep.meta.get("withheld", False))
        if ep.trial < 0 or sum(r["withheld"] == withheld for r in self.rows) >= max(1, self.max_rollouts // 2):
            return
        T, H, W2 = video.shape[:3]
        self.oracle.view_size = (H, W2 // 2)
        expert_frames, expert_actions, _ = self.oracle.rollout(ep, T)
        n = min(T, len(expert_frames))
        gen = video[:n].astype(np.float32) / 255
        ref = expert_frames[:n].astype(np.float32) / 255
        moving = moving_pixels(ref)
        if not moving.any():
            return

        def mse(x):
            return moving_mse(ref, x, moving)

        # Leave-one-out: a seen task's first frame comes from a demo, whose own future must
        # not be part of the baseline it is compared against.
        task_eps = [e for e in self.real.get(ep.task_id, []) if e.trial != ep.trial] or \
            [e for eps in self.real.values() for e in eps if (e.task_id, e.trial) != (ep.task_id, ep.trial)]
        mean_future = stack_mean([compose(e.agentview, e.wrist, (H, W2 // 2)) for e in task_eps], n)
        mean_action = stack_mean([e.actions for e in task_eps], n)
        k = min(n, len(actions), len(expert_actions)) - 1  # the expert's last action is padding
        row = {
            "task_id": int(ep.task_id), "trial": int(ep.trial), "withheld": withheld,
            "frames": n, "moving_fraction": float(moving.mean()),
            "teacher_mse": mse(gen), "copy_first_mse": mse(ref[:1]),
            "mean_future_mse": mse(mean_future / 255) if mean_future is not None else None,
            "idm_l1": float(np.abs(actions[:k] - expert_actions[:k]).mean()) if k > 0 else None,
            # per action dimension: which one the labels get wrong (a flipped gripper costs 2 a step)
            "idm_l1_dims": np.abs(actions[:k] - expert_actions[:k]).mean(0).tolist() if k > 0 else None,
            "task_step_mean_l1_dims": (np.abs(mean_action[:k] - expert_actions[:k]).mean(0).tolist()
                                       if mean_action is not None and k > 0 else None),
            "task_step_mean_l1": (float(np.abs(mean_action[:k] - expert_actions[:k]).mean())
                                  if mean_action is not None and k > 0 else None),
            # the paper's ValAcc (App. A) on these frames: every action dimension within 0.05
            "idm_val_acc": val_accuracy(actions[:k], expert_actions[:k]) if k > 0 else None,
            "task_step_mean_val_acc": (val_accuracy(mean_action[:k], expert_actions[:k])
                                       if mean_action is not None and k > 0 else None),
            "idm_sign_agreement": sign_agreement(actions[:k], expert_actions[:k]) if k > 0 else None,
            "task_step_mean_sign_agreement": (sign_agreement(mean_action[:k], expert_actions[:k])
                                              if mean_action is not None and k > 0 else None),
        }
        self.rows.append(row)

    def summary(self) -> dict:
        keys = ("teacher_mse", "copy_first_mse", "mean_future_mse", "idm_l1", "task_step_mean_l1", "idm_val_acc",
                "task_step_mean_val_acc", "idm_sign_agreement", "task_step_mean_sign_agreement")
        out = {"rollouts": len(self.rows)}
        for part, rows in (("all", self.rows), ("seen", [r for r in self.rows if not r["withheld"]]),
                           ("withheld", [r for r in self.rows if r["withheld"]])):
            out[part] = {k: (float(np.mean([r[k] for r in rows if r[k] is not None]))
                             if any(r[k] is not None for r in rows) else None) for k in keys}
            for k in ("idm_l1_dims", "task_step_mean_l1_dims"):
                dims = [r[k] for r in rows if r.get(k) is not None]
                out[part][k] = np.mean(dims, axis=0).round(4).tolist() if dims else None
            out[part]["n"] = len(rows)
        return out

    def report(self, out_dir: str, teacher_name: str) -> str:
        summary = self.summary()
        summary["beats_copy_first"] = beats_copy_first(summary)
        Path(out_dir, "quality.json").write_text(json.dumps({"teacher": teacher_name, "summary": summary,
                                                             "rollouts": self.rows}, indent=2))
        lines = [f"quality gates for teacher {teacher_name!r} ({summary['rollouts']} rollouts vs the expert "
                 "from the same initial states)",
                 f"{'tasks':<10}{'n':>3}{'teacher':>10}{'copy-1st':>10}{'mean-fut':>10}   "
                 f"{'IDM L1':>8}{'task-step':>10}"]

        def fmt(v, width=10):
            return f"{v:{width}.4f}" if v is not None else f"{'-':>{width}}"

        for part in ("seen", "withheld", "all"):
            s = summary[part]
            if s["n"]:
                lines.append(f"{part:<10}{s['n']:>3}{fmt(s['teacher_mse'])}{fmt(s['copy_first_mse'])}"
                             f"{fmt(s['mean_future_mse'])}   {fmt(s['idm_l1'], 8)}{fmt(s['task_step_mean_l1'])}")
        lines += verdict_lines(summary)
        if s["n"] and s["idm_l1"] is not None and s["task_step_mean_l1"] is not None:
            lines.append("IDM beats the task-and-step average" if s["idm_l1"] < s["task_step_mean_l1"] else
                         "IDM does NOT beat the task-and-step average action on these frames")
        return "\n".join(lines)



def beats_copy_first(summary: dict) -> dict:
    """Per group: does the teacher's moving-pixel MSE beat copying the first frame (None: not measured)?"""
    out = {}
    for part in ("seen", "withheld", "all"):
        p = summary.get(part) or {}
        if p.get("n") and p.get("teacher_mse") is not None and p.get("copy_first_mse") is not None:
            out[part] = bool(p["teacher_mse"] < p["copy_first_mse"])
        else:
            out[part] = None
    return out


def verdict_lines(summary: dict) -> list[str]:
    """The loud part of the report: a teacher whose futures are worse than a still image teaches nothing.

    The mean real future is a reference, not a bar: a sharp sample is not expected to beat a blurred mean."""
    lines = []
    for part, ok in beats_copy_first(summary).items():
        if ok is None or part == "all":
            continue
        p = summary[part]
        if ok:
            lines.append(f"{part}: the teacher beats copying the first frame ({p['teacher_mse']:.4f} vs "
                         f"{p['copy_first_mse']:.4f} moving-pixel MSE)")
        else:
            lines.append(f"WARNING {part}: the teacher's rollouts do NOT beat copying the first frame "
                         f"({p['teacher_mse']:.4f} vs {p['copy_first_mse']:.4f} moving-pixel MSE): its pseudo data "
                         "shows less of the future than a still image (benchmarks/teacher_quality.py shows why)")
    return lines
