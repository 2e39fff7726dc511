"""Concurrent writers of one demo file never duplicate or lose work.

A ``DemoWriter`` holds an exclusive lock on its file: a second writer waits, then reads what the
first committed. Two ``v2w data collect`` processes of one task (started together) store each trial
once, and both finish with rc 0.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from test_data_hdf5 import make_episode
from v2w_envs.data import hdf5

REPO = Path(__file__).resolve().parents[1]


def test_a_second_writer_waits_for_the_first_and_sees_its_demos(tmp_path):
    path = str(tmp_path / "libero_goal_task09_demo.hdf5")
    first = hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=9,
                            instruction=make_episode().instruction)
    first.append(make_episode(trial=0))
    seen = {}

    def second():
        with hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=9,
                             instruction=make_episode().instruction) as w:
            seen["attempted"] = set(w.attempted_trials)
            seen["at"] = time.time()
            w.append(make_episode(trial=2, seed=2))

    t = threading.Thread(target=second)
    t.start()
    time.sleep(0.8)
    assert "at" not in seen, "the second writer did not wait for the first"
    first.append(make_episode(trial=1, seed=1))  # still the first's turn
    released = time.time()
    first.close()
    t.join(timeout=30)
    assert seen["at"] >= released and seen["attempted"] == {0, 1}  # it read both of the first's demos
    assert [d.trial for d in hdf5.inspect(path).demos] == [0, 1, 2]  # none lost, none twice


def test_two_concurrent_collects_of_one_task_record_each_trial_once(tmp_path):
    out = tmp_path / "demos"
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "v2w_cli", "data", "collect", "--benchmark", "metaworld", "--tasks", "20",
           "--demos-per-task", "2", "--image-size", "16", "--out", str(out), "--no-progress"]
    procs = [subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    trials = [d.trial for d in hdf5.inspect(str(out / "metaworld_mt50_task20_demo.hdf5")).demos]
    assert sorted(trials) == [0, 1], trials  # each trial once (the old code wrote [0, 0, 1, 1])
    news = sorted(int(o.split("(")[1].split(" new")[0]) for o, _ in results)
    assert news == [0, 2], results  # one recorded both demos, the other found them done
