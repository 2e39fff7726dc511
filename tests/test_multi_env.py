"""``--envs-per-worker N``: N environments per policy process, one batched call per round, same rows as one env."""

from __future__ import annotations

import copy
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from suites import db as results_db
from suites.loader import load_suite
from suites.runner import run_suite
from test_harness_fakes import CoinPushPolicy, fake_suite_yaml

FAKES = str(Path(__file__).resolve().parent / "test_harness_fakes.py")
REPO = Path(__file__).resolve().parents[1]
COMPARED = ("success", "steps", "act_calls", "error_type")


def _rows(db_path) -> dict:
    conn = sqlite3.connect(db_path)
    conn.row_factory = sqlite3.Row
    try:
        rows = [dict(r) for r in conn.execute("SELECT * FROM episodes ORDER BY id")]
    finally:
        conn.close()
    keyed = {tuple(r[c] for c in results_db.KEY_COLUMNS): tuple(r[c] for c in COMPARED) for r in rows}
    assert len(keyed) == len(rows), "an episode was recorded twice"
    return keyed


def _run(tmp_path, name, suite, policy, envs, workers=0, **kw):
    db = tmp_path / f"{name}.db"
    summary = run_suite(str(suite), policy, workers=workers, envs_per_worker=envs, db_path=str(db),
                        plugins=["test_harness_fakes"], progress=False, **kw)
    return summary, _rows(db)


def test_n_envs_record_the_same_rows_as_one(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=4)
    _, one = _run(tmp_path, "one", suite, "fake-coin", 1)
    assert len(one) == 12 and len({v[:2] for v in one.values()}) > 2  # outcomes differ with the episode's seed
    CoinPushPolicy.batch_sizes.clear()
    _, three = _run(tmp_path, "three", suite, "fake-coin", 3)
    assert three == one
    assert max(CoinPushPolicy.batch_sizes) == 3  # the policy answered three environments in one call
    _, spawned = _run(tmp_path, "spawned", suite, "fake-coin", 4, workers=2)
    assert spawned == one


def test_an_act_batch_without_slots_is_asked_per_slot(tmp_path):
    """``act_batch(observations, instructions)`` (no per-episode state) cannot serve several episodes at once:
    each slot's act is asked, and the rows stay the one-env rows."""
    suite = fake_suite_yaml(tmp_path, trials=2)
    _, one = _run(tmp_path, "one", suite, "fake-coin-server-style", 1)
    CoinPushPolicy.batch_sizes.clear()
    _, three = _run(tmp_path, "three", suite, "fake-coin-server-style", 3)
    assert three == one and CoinPushPolicy.batch_sizes == []


def test_a_policy_without_act_batch_and_a_failing_episode(tmp_path):
    """No act_batch: each slot's own act (its own bind/reset state); one episode's failure stays its own."""
    suite = fake_suite_yaml(tmp_path, trials=3)
    args = {"fail_task": 1, "fail_trial": 2}
    s1, one = _run(tmp_path, "one", suite, "fake-push", 1, policy_args=args)
    s4, four = _run(tmp_path, "four", suite, "fake-push", 4, policy_args=args)
    assert four == one and s4.errors == s1.errors and s4.errors["policy"] == 1
    assert sum(v[0] for v in four.values()) == 8


def test_bad_envs_per_worker_is_named(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=1)
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="envs_per_worker must be a positive integer"):
            run_suite(str(suite), "fake-push", workers=0, envs_per_worker=bad, db_path=str(tmp_path / "x.db"),
                      plugins=["test_harness_fakes"], progress=False)
    with pytest.raises(ValueError, match="executor ray"):
        run_suite(str(suite), "fake-push", executor="ray", envs_per_worker=2, db_path=str(tmp_path / "x.db"),
                  plugins=["test_harness_fakes"], progress=False)


def test_kill_9_with_several_envs_per_worker_resumes_without_loss_or_duplicates(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=6, extra="env_kwargs: {step_delay: 0.01}\n")
    db = tmp_path / "r.db"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(Path(__file__).parent),
                                                       os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "v2w_cli", "eval", str(suite), "--policy", "fake-coin", "--plugin", FAKES,
           "--policy-arg", "step_delay=0.05", "--workers", "1", "--envs-per-worker", "3", "--db", str(db),
           "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            try:
                if db.exists() and len(_rows(db)) >= 3:
                    break
            except sqlite3.OperationalError:
                pass
            time.sleep(0.1)
        else:
            pytest.fail("the run recorded no episodes: " + proc.stderr.read().decode()[-2000:])
        os.killpg(proc.pid, signal.SIGKILL)  # parent and worker, three episodes in flight
    finally:
        proc.wait(timeout=30)
    time.sleep(1.0)
    first = _rows(db)
    assert 3 <= len(first) < 18
    out = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    rows = _rows(db)
    identity = next(iter(first))[2]  # a plugin policy's source identity (src-<hash>), as recorded
    expected = {e.key("fake-coin", identity) for e in load_suite(str(suite)).episodes()}
    assert set(rows) == expected and all(rows[k] == v for k, v in first.items())
    _, reference = _run(tmp_path, "ref", suite, "fake-coin", 1)
    def unkeyed(table):  # the identity hashes how the plugin was named (file or module): compare the rest
        return {k[:2] + k[3:]: v for k, v in table.items()}

    assert unkeyed(rows) == unkeyed(reference)  # killed and resumed with 3 envs: an uninterrupted one-env run's rows


def test_learned_wrapper_act_batch_matches_act_and_rows_match(tmp_path):
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    import v2w_policies
    from v2w_policies.training import pipeline as P
    from v2w_policies.training.synthetic import make_episodes, micro_config

    ckpt = tmp_path / "fastwam"
    P.train_student(make_episodes(4, length=16), None, micro_config(**{"student.train.steps": 2}), str(ckpt),
                    "fastwam")
    policy = v2w_policies.registry.make("fastwam", checkpoint=str(ckpt))
    rng = np.random.default_rng(0)
    obs = [{"agentview": rng.integers(0, 255, (32, 32, 3), dtype=np.uint8),
            "wrist": rng.integers(0, 255, (32, 32, 3), dtype=np.uint8),
            "state": rng.standard_normal(8).astype(np.float32)} for _ in range(3)]
    texts = ["open the drawer", "put the bowl on the plate", "turn on the stove"]
    alone = []
    for i in range(3):
        policy.seed(10 + i)
        alone.append(policy.act(obs[i], texts[i]))
    slots = [copy.copy(policy) for _ in range(3)]
    for i, slot in enumerate(slots):
        slot.seed(10 + i)
    batched = policy.act_batch(obs, texts, slots)
    for a, b in zip(alone, batched):  # equal up to the rounding of a larger matrix product
        assert a.shape == b.shape and np.allclose(a, b, atol=1e-5)
    assert not np.allclose(alone[0], alone[1])
    policy.seed(10)  # slots=None (a policy server): this policy's own generator, request after request
    served = policy.act_batch(obs[:2], texts[:2])
    policy.seed(10)
    assert np.allclose(served[1], [policy.act(obs[0], texts[0]), policy.act(obs[1], texts[1])][1], atol=1e-5)

    suite = fake_suite_yaml(tmp_path, trials=2, tasks="{goal: [0]}")
    rows = [_run(tmp_path, f"n{n}", suite, "fastwam", n, checkpoint=str(ckpt), policy_args={"num_steps": 2})[1]
            for n in (1, 2)]
    assert rows[0] == rows[1] and len(rows[0]) == 2
