"""stable-baselines3 for real: a tiny PPO trained on a Meta-World state observation,
saved, and evaluated through ``v2w eval --policy sb3`` (the optional ``sb3`` extra)."""

from __future__ import annotations

import sqlite3

import gymnasium as gym
import numpy as np
import pytest

import v2w_envs  # noqa: F401

sb3 = pytest.importorskip("stable_baselines3", reason="the optional extra: pip install 'vid2wam[sb3]'")


class StateOnly(gym.ObservationWrapper):
    """The env's ``state`` entry as the whole observation (hand xyz + gripper), as an SB3 MLP takes it.
    Images are rendered only when read, so training never renders."""

    def __init__(self, env):
        super().__init__(env)
        self.observation_space = env.observation_space["state"]

    def observation(self, obs):
        return np.asarray(obs["state"], np.float32)


def test_ppo_trained_on_metaworld_state_runs_through_v2w_eval(tmp_path, capsys, monkeypatch):
    import torch

    torch.manual_seed(0)
    env = StateOnly(gym.make("Vid2WAM/MetaWorldLowData-v0", task="reach-v3", image_size=8, max_steps=60))
    model = sb3.PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [32, 32]})
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    changed = [k for k, v in model.policy.state_dict().items() if not torch.equal(v, before[k])]
    assert changed, "training updated no parameter"
    path = tmp_path / "ppo_reach.zip"
    model.save(path)
    env.close()

    # The deployed policy is the saved model: its first action equals the model's own prediction.
    from v2w_policies import make

    policy = make("sb3", checkpoint=str(path), algo="PPO")
    probe = gym.make("Vid2WAM/MetaWorldLowData-v0", task="reach-v3", image_size=64)
    obs, _ = probe.reset(options={"trial": 0})
    policy.reset(probe.unwrapped.task)
    expected, _ = sb3.PPO.load(path).predict(np.asarray(obs["state"]), deterministic=True)
    np.testing.assert_allclose(policy.act(obs, probe.unwrapped.instruction)[0], expected, rtol=0, atol=1e-6)
    probe.close()

    from v2w_cli.main import main

    monkeypatch.chdir(tmp_path)
    db = tmp_path / "r.db"
    rc = main(["eval", "smoke-metaworld", "--policy", "sb3", "--checkpoint", str(path), "--policy-arg", "algo=PPO",
               "--workers", "0", "--no-progress", "--db", str(db)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "ran 2, skipped 0" in out
    conn = sqlite3.connect(db)
    rows = conn.execute("SELECT task_name, steps, error, policy_name, checkpoint_hash FROM episodes").fetchall()
    conn.close()
    assert sorted(r[0] for r in rows) == ["button-press-topdown-v3", "reach-v3"]
    for name, steps, error, policy_name, ckpt in rows:
        assert error is None and policy_name == "sb3" and len(ckpt) == 64
        assert 1 <= steps <= 60  # ran to success or the suite's 60-step cap, one action per call
