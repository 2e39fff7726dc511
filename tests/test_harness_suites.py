"""Suites as data (loader, validation, expansion) and the model-free policy wrappers."""

from __future__ import annotations

import collections

import numpy as np
import pytest

import v2w_policies
from suites.loader import available_suites, load_suite, parse_suite
from suites.runner import parse_policy_args
from v2w_envs import protocol
from v2w_policies.sb3_adapter import SB3Policy

TASK = protocol.TaskSpec("libero", "goal", 3, 3, "put the bowl on the plate", False, 7)


def test_every_repo_suite_loads_and_expands_to_the_paper_protocol():
    names = available_suites()
    for want in ("smoke", "smoke-metaworld", "libero-lowdata", "libero-novel-0-1", "libero-novel-3-6",
                 "libero-novel-8-9", "libero-withheld-0-1", "libero-withheld-8-9", "liberoplus-lowdata",
                 "liberoplus-novel-8-9", "liberoplus-withheld-3-6", "metaworld-lowdata", "metaworld-novel"):
        assert want in names
    counts = {n: len(load_suite(n).episodes()) for n in names}
    assert counts["libero-lowdata"] == 4 * 10 * 50  # 50 trials per task
    assert counts["libero-novel-3-6"] == 2000 and counts["libero-withheld-3-6"] == 4 * 2 * 50
    assert counts["liberoplus-lowdata"] == 4 * 500  # 500 variants per suite, one trial each
    assert counts["metaworld-lowdata"] == 50 * 50
    assert counts["smoke"] == 2


def test_libero_episodes_follow_the_protocol():
    s = load_suite("libero-novel-3-6")
    eps = s.episodes()
    assert eps == s.episodes()  # deterministic order
    assert {e.trial for e in eps} == set(range(50)) and {e.seed for e in eps} == {7}
    assert {e.task_id for e in eps if e.expected_novel} == {3, 6}
    kw = eps[0].kwargs()
    assert kw == {"suite": "spatial", "task_id": 0, "split": "3/6", "image_size": 224, "step_protocol": "openvla"}
    withheld = load_suite("libero-withheld-8-9").episodes()
    assert {(e.task_suite, e.task_id) for e in withheld} == {(s, t) for s in protocol.LIBERO_TASKS for t in (8, 9)}
    assert all(e.expected_novel for e in withheld)
    assert len({e.key("p", "none") for e in eps}) == len(eps)
    assert len(s.episodes(trials=3)) == 40 * 3


def test_libero_plus_suite_spreads_variants_over_factors():
    eps = load_suite("liberoplus-novel-8-9").episodes()
    per_suite = collections.Counter(e.task_suite for e in eps)
    assert per_suite == {"spatial": 500, "object": 500, "goal": 500, "long": 500}
    per_factor = collections.Counter(e.factor for e in eps if e.task_suite == "goal")
    assert set(per_factor) == {"camera", "robot", "language", "light", "background", "noise", "layout"}
    assert max(per_factor.values()) - min(per_factor.values()) <= 1
    kw = eps[0].kwargs()
    assert kw["factor"] == eps[0].factor and kw["variant"] == eps[0].variant and kw["regime"] == "novel"
    assert len({(e.task_suite, e.factor, e.variant) for e in eps}) == 2000


def test_metaworld_suite():
    eps = load_suite("metaworld-novel").episodes()
    novel = {e.task_name for e in eps if e.expected_novel}
    assert novel == {"bin-picking-v3", "box-close-v3", "hand-insert-v3", "door-lock-v3", "door-unlock-v3"}
    smoke = load_suite("smoke-metaworld").episodes()
    assert [e.task_name for e in smoke] == ["reach-v3", "button-press-topdown-v3"]
    assert smoke[0].kwargs()["task"] == "reach-v3" and "split" not in smoke[0].kwargs()


@pytest.mark.parametrize(
    "data,match",
    [
        (
            {"benchmark": "libero", "regime": "low-data", "trails": 5},
            r"unknown keys 'trails' \(did you mean 'trials'\?\).*Valid keys:",
        ),
        (
            {"benchmark": "robotwin", "regime": "low-data"},
            r"Unknown benchmark 'robotwin'. Valid benchmarks: kitchen, libero, libero-plus, libero-pro, metaworld",
        ),
        ({"benchmark": "libero", "regime": "novle"}, r"Unknown regime 'novle'.*Did you mean 'novel'"),
        (
            {"benchmark": "libero", "regime": "novel", "split": "2/3"},
            r"Unknown split '2/3'. Valid splits: 0/1, 3/6, 8/9",
        ),
        ({"benchmark": "libero", "regime": "low-data", "split": "8/9"}, r"low-data regime has no withheld tasks"),
        (
            {"benchmark": "libero", "regime": "low-data", "trials": 51},
            r"exceed the benchmark's 50 fixed initial states",
        ),
        (
            {"benchmark": "libero", "regime": "low-data", "task_suites": ["spacial"]},
            r"Unknown suite 'spacial'.*Did you mean 'spatial'",
        ),
        ({"benchmark": "libero", "regime": "low-data", "tasks": [12]}, r"Unknown task_id 12"),
        ({"benchmark": "libero", "regime": "low-data", "tasks": "novel"}, r"needs a novel split"),
        (
            {"benchmark": "libero", "regime": "low-data", "step_protocol": "openpi"},
            r"Valid step_protocols: openvla, lerobot",
        ),
        (
            {"benchmark": "metaworld", "regime": "novel", "split": "8/9"},
            r"Valid splits: ml45, ml10, siblings, very-hard",
        ),
        (
            {"benchmark": "metaworld", "regime": "low-data", "tasks": ["reech-v3"]},
            r"Unknown Meta-World task 'reech-v3'.*Did you mean 'reach-v3'",
        ),
        (
            {"benchmark": "libero-plus", "regime": "novel", "variants": {"factors": ["lighting"]}},
            r"Unknown factor 'lighting'.*Did you mean 'light'",
        ),
        ({"benchmark": "libero-plus", "regime": "novel", "variants": {"count": 3}}, r"variants: unknown keys 'count'"),
        ({"benchmark": "libero", "regime": "low-data", "seeds": [7, 7]}, r"seeds has duplicates"),
        ({"regime": "low-data"}, r"missing required key 'benchmark'"),
    ],
)
def test_suite_validation_names_the_problem_and_the_valid_choices(data, match):
    with pytest.raises(ValueError, match=match):
        parse_suite(data)


def test_unknown_suite_name_lists_the_suites():
    with pytest.raises(ValueError, match=r"Unknown suite 'smok'. Valid suites: .*smoke.*Did you mean 'smoke'"):
        load_suite("smok")
    with pytest.raises(FileNotFoundError):
        load_suite("/nonexistent/suite.yaml")


def test_policy_args_parse_as_yaml_scalars():
    assert parse_policy_args(["chunk_size=4", "temp=0.5", "greedy=true", "ids=[1, 2]", "name=abc"]) == {
        "chunk_size": 4, "temp": 0.5, "greedy": True, "ids": [1, 2], "name": "abc"}
    with pytest.raises(ValueError, match="key=value"):
        parse_policy_args(["oops"])


def test_random_policy():
    p = v2w_policies.make("random", chunk_size=5, seed=1)
    p.reset(TASK)  # action_dim from the task
    a = p.act({}, "")
    assert a.shape == (5, 7) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    p.seed(3)
    b = p.act({}, "")
    p.seed(3)
    assert np.array_equal(b, p.act({}, "")) and not np.array_equal(a, b)
    assert v2w_policies.make("random", action_dim=4, chunk_size=2).act({}, "").shape == (2, 4)
    with pytest.raises(ValueError, match="chunk_size must be a positive integer"):
        v2w_policies.make("random", chunk_size=0)


def test_expert_dispatches_on_the_benchmark():
    p = v2w_policies.make("expert")
    with pytest.raises(RuntimeError, match="call bind"):
        p.reset(TASK)
    p.bind(object())
    bad = protocol.TaskSpec("robotwin", "x", 0, 0, "y", False, 14)
    # every benchmark with an expert, LIBERO-Plus too (its envs report task.benchmark "libero-plus")
    with pytest.raises(ValueError, match="no scripted expert for benchmark 'robotwin'; experts exist for: "
                                         "kitchen, libero, libero-plus, libero-pro, metaworld"):
        p.reset(bad)
    with pytest.raises(RuntimeError, match="reset"):
        v2w_policies.make("expert").act({}, "")


class _FakeBox:
    def __init__(self, shape):
        self.shape = shape


class _FakeSB3Model:
    """Duck-typed stable-baselines3 model: predict(obs, state, episode_start, deterministic)."""

    def __init__(self):
        self.observation_space = _FakeBox((8,))
        self.calls = []

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        self.calls.append((np.array(observation), state, bool(episode_start[0]), deterministic))
        step = 0 if state is None else state + 1
        return np.tanh(np.asarray(observation[:7], np.float32) + step), step


def test_sb3_adapter_wraps_predict():
    model = _FakeSB3Model()
    p = v2w_policies.make("sb3", model=model)
    obs = {"agentview": np.zeros((16, 16, 3), np.uint8), "state": np.arange(8, dtype=np.float32) / 10}
    p.reset(TASK)
    a1 = p.act(obs, "x")
    a2 = p.act(obs, "x")
    assert a1.shape == (1, 7) and np.allclose(a1[0], np.tanh(obs["state"][:7]))
    assert np.allclose(a2[0], np.tanh(obs["state"][:7] + 1))  # recurrent state carried within an episode
    assert [c[2] for c in model.calls] == [True, False] and all(c[3] for c in model.calls)
    assert np.array_equal(model.calls[0][0], obs["state"])  # picked the entry matching the model's space
    p.reset(TASK)
    p.act(obs, "x")
    assert model.calls[-1][1] is None and model.calls[-1][2] is True
    with pytest.raises(ValueError, match="obs_key 'pixels' not in the observation"):
        SB3Policy(model, obs_key="pixels").act(obs, "x")
    with pytest.raises(ValueError, match="has no predict"):
        SB3Policy(object())
    with pytest.raises(ValueError, match="needs algo"):
        SB3Policy(checkpoint="model.zip")


def test_protocol_warning_ignores_the_episode_selection_but_not_the_protocol(tmp_path):
    """Runs of one suite on other tasks or init states (a --tasks subset, --trials) share its
    results database silently; a run that would play episodes differently is warned about."""
    import warnings

    from suites import db as results_db
    from suites.runner import _check_fingerprint

    base = {"name": "probe", "benchmark": "libero", "regime": "low-data", "task_suites": ["goal"], "tasks": [0],
            "trials": 2}
    conn = results_db.connect(tmp_path / "r.db")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _check_fingerprint(conn, parse_suite(base))
        _check_fingerprint(conn, parse_suite({**base, "task_suites": ["spatial"], "tasks": {"spatial": [9]}}))
        _check_fingerprint(conn, parse_suite({**base, "trials": 5, "trial_start": 10}))
    with pytest.warns(UserWarning, match=r"suite 'probe' was recorded in this database with a different protocol"):
        _check_fingerprint(conn, parse_suite({**base, "image_size": 64}))
    conn.close()
