"""Can actions be recovered from states? Where the withheld-frame labels are lost.

Issue 16 lists "recovering actions from the state IDM's predictions" as a knob for the
pseudo-action labels. This study splits that route in two and measures each half on a
study's oracle buffers (``v2w quickstart`` / ``benchmarks/reproduce.py`` with the ``oracle``
and ``oracle-idm`` teachers, which start from the same first frames):

1. **states -> action**: a linear map from the state trajectory around step t (the state
   1, 2, 3 steps later minus the state at t, and the step before) to the action at t, fitted
   by least squares on the seen tasks' demonstrations only (the builder's ``idm`` consumer, so
   no withheld-task trajectory), clipped to the training actions' range; a dimension that only
   takes two values in training (LIBERO's gripper) is set to the nearer one. Scored
   leave-one-task-out on the demos and, on the buffers, from the simulator's true states
   (``oracle-idm`` buffer): the route's ceiling with a perfect state IDM.
2. **frames -> states**: the same map fed the state IDM's states on the same frames
   (``oracle`` buffer), beside the action IDM's own labels and the seen demos' per-step
   average action (the blind label the quality gate compares with), and the state IDM's
   error per state dimension.

    python benchmarks/state_recovery.py --config v2w_cli/studies/metaworld-novel-idm.yaml \\
        --base runs/metaworld-novel-idm --out leaderboards/tables/idm_state_recovery.md
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAGS = (1, 2, 3)  # future state differences the map reads, in recorded steps


def state_features(states: np.ndarray) -> np.ndarray:
    """(T, S) states -> (T, S * (len(LAGS) + 1) + 1) features: s[t+k] - s[t] for each lag, s[t] - s[t-1],
    and a constant (indices clamped at the episode's ends)."""
    s = np.asarray(states, np.float64)
    t = np.arange(len(s))
    cols = [s[np.minimum(t + k, len(s) - 1)] - s for k in LAGS]
    cols.append(s - s[np.maximum(t - 1, 0)])
    return np.concatenate([*cols, np.ones((len(s), 1))], axis=1)


class StateToAction:
    """The least-squares map from :func:`state_features` to actions, with the training range's
    clip and the binary dimensions' snap."""

    def __init__(self, states: list[np.ndarray], actions: list[np.ndarray]):
        if not states or len(states) != len(actions):
            raise ValueError("StateToAction needs one action sequence per state sequence, at least one")
        # the last step is left out: no state follows it (and a recorded episode's last action is padding)
        x = np.concatenate([state_features(s)[:-1] for s in states])
        y = np.concatenate([np.asarray(a, np.float64)[:-1] for a in actions])
        self.weights, *_ = np.linalg.lstsq(x, y, rcond=None)
        self.low, self.high = y.min(0), y.max(0)
        values = [np.unique(np.round(y[:, d], 6)).tolist() for d in range(y.shape[1])]
        self.binary = [v if len(v) == 2 else None for v in values]

    def __call__(self, states: np.ndarray) -> np.ndarray:
        a = np.clip(state_features(states) @ self.weights, self.low, self.high)
        for d, values in enumerate(self.binary):
            if values is not None:
                a[:, d] = np.where(np.abs(a[:, d] - values[0]) <= np.abs(a[:, d] - values[1]), values[0], values[1])
        return a


def l1(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.abs(np.asarray(pred, np.float64) - true).mean())


def buffer_pairs(base: Path, labelled: str, true: str):
    """``(meta, labelled rollout, true rollout)`` per rollout of the two buffers, matched on
    (task, trial, repeat)."""
    import h5py

    def read(path):
        with h5py.File(path, "r") as f:
            return json.loads(f.attrs["meta"]), {k: f[k][:] for k in ("actions", "states", "action_mask")}

    truths = {}
    for p in sorted((base / "study" / true).glob("rollout_*.h5")):
        meta, arrays = read(p)
        truths[(meta["task_id"], meta["trial"], meta.get("repeat", 0))] = arrays
    if not truths:
        raise SystemExit(f"no rollouts in {base / 'study' / true}: run the ladder's oracle-idm rung first")
    for p in sorted((base / "study" / labelled).glob("rollout_*.h5")):
        meta, arrays = read(p)
        key = (meta["task_id"], meta["trial"], meta.get("repeat", 0))
        if key in truths:
            yield meta, arrays, truths[key]


def study(cfg: dict, base: Path, labelled: str, true: str) -> dict:
    from idm_study import selection

    from v2w_policies.training.data import load_trajectories
    from v2w_policies.training.quality import stack_mean

    demos = load_trajectories("idm", **selection(cfg, base))  # seen tasks only (the builder's leak guard)
    seen_ids = sorted({int(e.task_id) for e in demos})
    out = {"demos": len(demos), "seen_task_ids": seen_ids, "held_out_task": {},
           # what the map differentiates: the state's mean change per recorded step, per dimension
           "state_step": np.concatenate([np.abs(np.diff(e.states, axis=0)) for e in demos]).mean(0).tolist()}
    for task in seen_ids:  # leave one task out: a new motion, as a withheld task is
        fit = StateToAction([e.states for e in demos if e.task_id != task],
                            [e.actions for e in demos if e.task_id != task])
        rest = [e for e in demos if e.task_id == task]
        out["held_out_task"][task] = l1(np.concatenate([fit(e.states) for e in rest]),
                                        np.concatenate([e.actions for e in rest]))
    fit = StateToAction([e.states for e in demos], [e.actions for e in demos])
    longest = max(e.length for e in demos)
    step_average = stack_mean([e.actions for e in demos], longest)
    rows = {"seen": [], "withheld": []}
    for meta, lab, tru in buffer_pairs(base, labelled, true):
        n = len(tru["actions"]) - 1  # the last action is padding
        truth = tru["actions"][:n].astype(np.float64)
        avg = step_average[np.minimum(np.arange(n), longest - 1)]
        rows["seen" if int(meta["task_id"]) in seen_ids else "withheld"].append({
            "from_true_states": l1(fit(tru["states"])[:n], truth),
            "from_state_idm": l1(fit(lab["states"])[:n], truth),
            "action_idm": l1(lab["actions"][:n], truth),
            "step_average": l1(avg, truth),
            "state_idm_error": np.abs(lab["states"].astype(np.float64) - tru["states"]).mean(0).tolist(),
        })
    out["buffers"] = {}
    for part, rs in rows.items():
        if rs:
            out["buffers"][part] = {"rollouts": len(rs), **{k: float(np.mean([r[k] for r in rs]))
                                                            for k in rs[0] if k != "state_idm_error"},
                                    "state_idm_error": np.mean([r["state_idm_error"] for r in rs], 0).tolist()}
    return out


def main() -> int:
    from leaderboards.study_tables import state_recovery_report
    from leaderboards.tables_api import write_json, write_markdown
    from v2w_cli.quickstart import load_config

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="the study's YAML (quickstart-style)")
    ap.add_argument("--base", required=True, help="the study's folder: data/ and study/buffer-*")
    ap.add_argument("--labelled", default="buffer-oracle-120f", help="buffer labelled by the IDMs (under study/)")
    ap.add_argument("--true", default="buffer-oracle-idm-120f", help="buffer with the true states and actions")
    ap.add_argument("--out", default=None, help="write the Markdown report here (default: print only)")
    ap.add_argument("--note", default="", help="a paragraph added to the report under the table (a reading)")
    args = ap.parse_args()
    res = study(load_config(args.config), Path(args.base), args.labelled, args.true)
    # The call's arguments the report quotes, kept in the JSON so the table rebuilds from it alone.
    res["meta"] = {"config": os.path.relpath(args.config, ROOT), "base": args.base, "labelled": args.labelled,
                   "true": args.true, "note": args.note}
    report = state_recovery_report(res)
    if args.out:
        write_json(res, Path(args.out).with_suffix(".json"), indent=2)
        write_markdown(report, args.out)
    print(report.to_markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
