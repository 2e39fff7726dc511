"""benchmarks/teacher_curves.py: the held-out flow-matching loss it plots, and its argument checks."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import teacher_curves as curves  # noqa: E402

from v2w_policies.training.synthetic import micro_teacher  # noqa: E402

torch.set_num_threads(1)


def clips(n=2, T=5, size=16, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.integers(0, 256, (T, size, 2 * size, 3), dtype=np.uint8), f"task {i}") for i in range(n)]


def test_heldout_loss_uses_the_same_draws_for_every_checkpoint():
    """The same teacher gives the same loss twice (fixed draws), so a change between checkpoints is the
    weights'; a teacher that outputs the exact velocity target would score 0, a perturbed one more."""
    data = clips()
    a = micro_teacher(clip_frames=5, chunk_latent_frames=5)
    first, again = curves.heldout_loss(a, data), curves.heldout_loss(a, data)
    assert first == again and first > 0
    b = micro_teacher(clip_frames=5, chunk_latent_frames=5)
    with torch.no_grad():
        for p in b.transformer.parameters():
            p.add_(0.5 * torch.randn_like(p))
    assert curves.heldout_loss(b, data) != first
    assert curves.heldout_loss(a, data, generator_seed=7) != first  # other draws, another estimate


def test_the_last_snapshot_must_be_the_last_step(tmp_path, capsys):
    with pytest.raises(SystemExit):
        curves.main(["--data", str(tmp_path), "--idm", str(tmp_path), "--work", str(tmp_path), "--steps", "3000",
                     "--snapshots", "100,300"])
    assert "the last snapshot must be the run's last step (3000)" in capsys.readouterr().err


def test_report_and_figure_show_each_checkpoint_against_its_baselines(tmp_path):
    from leaderboards.study_tables import teacher_curves_report

    def group(mse, sign, n=10):
        return {"n": n, "teacher_mse": mse, "copy_first_mse": 0.08, "idm_l1": 0.6, "task_step_mean_l1": 0.3,
                "idm_sign_agreement": sign, "task_step_mean_sign_agreement": 0.7}

    results = {"meta": {"command": "python benchmarks/teacher_curves.py --x", "machine": "m", "date": "d",
                        "minutes": 3, "load_average": [1.0, 2.0, 3.0]},
               "args": {"benchmark": "metaworld", "suite": "mt50", "regime": "novel", "split": "siblings",
                        "tasks": "4,18", "init_from": "ckpt", "steps": 300, "frames": 48, "trial_start": 20,
                        "idm": "idm"}, "clips": 19,
               "points": [{"step": 0, "heldout_loss": 0.05, "seen": group(0.04, 0.5), "withheld": group(0.02, 0.45)},
                          {"step": 300, "heldout_loss": 0.04, "seen": group(0.06, 0.62), "withheld": group(0.1, 0.5)}]}
    md = teacher_curves_report(results).to_markdown()
    assert "| 0 | 0.0500 | 0.50x | 0.25x | 0.600 vs 0.300 | 0.600 vs 0.300 | 0.50 vs 0.70 | 0.45 vs 0.70 |" in md
    assert "| 300 | 0.0400 | 0.75x | 1.25x |" in md
    assert "10 seen and 10 withheld rollouts" in md and "(19 clips" in md
    curves.plot(results["points"], tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 10_000
