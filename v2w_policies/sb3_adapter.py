"""``sb3``: any stable-baselines3 model (or anything with SB3's ``predict``) as a policy.

    >>> from stable_baselines3 import PPO                      # doctest: +SKIP
    >>> model = PPO.load("ppo_reach.zip")                      # doctest: +SKIP
    >>> policy = SB3Policy(model, obs_key="state")             # doctest: +SKIP

From the command line: ``v2w eval SUITE --policy sb3 --checkpoint ppo.zip
--policy-arg algo=PPO``. stable-baselines3 itself is not a dependency: the
adapter only calls ``model.predict(obs, state=..., episode_start=...,
deterministic=...)`` and reads ``model.observation_space`` when present.

An SB3 ``.zip`` is trusted code: SB3 unpickles parts of it, so loading a crafted
zip runs what it names. Load only zips you trained or trust.
"""

from __future__ import annotations

import importlib
from typing import Callable

import numpy as np


class SB3Policy:
    """Wrap an SB3-style model.

    Args:
        model: an object with ``predict``; or None and ``checkpoint`` + ``algo``.
        checkpoint (`str`): a saved model, loaded with ``<algo>.load``.
        algo (`str`): class name in ``stable_baselines3`` or ``sb3_contrib`` (``PPO``, ``SAC``...),
            or a ``"module:Class"`` path.
        obs_key (`str`, defaults to `None`): feed only this observation entry (e.g. ``"state"``).
            By default a Dict observation space gets its keys, a Box space the entry whose
            shape matches it.
        obs_fn (`callable`): ``obs -> model input``, overrides ``obs_key``.
        deterministic (`bool`, defaults to `True`).
    """

    def __init__(self, model=None, checkpoint: str | None = None, algo: str | None = None,
                 obs_key: str | None = None, obs_fn: Callable | None = None, deterministic: bool = True):
        if model is None:
            if checkpoint is None:
                raise ValueError("SB3Policy needs a model object, or checkpoint= and algo=")
            model = load_sb3_model(checkpoint, algo)
        if not callable(getattr(model, "predict", None)):
            raise ValueError(f"SB3Policy: {type(model).__name__} has no predict(); expected a stable-baselines3 model")
        self.model, self.obs_key, self.obs_fn, self.deterministic = model, obs_key, obs_fn, deterministic
        self._state = None
        self._episode_start = True

    def reset(self, task) -> None:
        self._state = None  # recurrent policies (RecurrentPPO) restart their hidden state
        self._episode_start = True

    def _model_input(self, obs):
        if self.obs_fn is not None:
            return self.obs_fn(obs)
        if self.obs_key is not None:
            if self.obs_key not in obs:
                raise ValueError(f"obs_key {self.obs_key!r} not in the observation; keys: {', '.join(obs)}")
            return np.asarray(obs[self.obs_key])
        space = getattr(self.model, "observation_space", None)
        if not isinstance(obs, dict):
            return obs
        spaces = getattr(space, "spaces", None)
        if isinstance(spaces, dict):
            missing = [k for k in spaces if k not in obs]
            if missing:
                raise ValueError(f"the model expects observation keys {missing} the env does not provide "
                                 f"(env keys: {', '.join(obs)}); pass obs_fn=")
            return {k: np.asarray(obs[k]) for k in spaces}
        shape = tuple(getattr(space, "shape", ()) or ())
        matches = [k for k in obs if np.shape(obs[k]) == shape] if shape else []
        if len(matches) == 1:
            return np.asarray(obs[matches[0]])
        raise ValueError(f"cannot tell which observation entry the model takes (model space shape {shape}, "
                         f"env entries {', '.join(f'{k}{np.shape(obs[k])}' for k in obs)}); pass obs_key=")

    def act(self, obs: dict, instruction: str) -> np.ndarray:
        action, self._state = self.model.predict(self._model_input(obs), state=self._state,
                                                 episode_start=np.array([self._episode_start]),
                                                 deterministic=self.deterministic)
        self._episode_start = False
        action = np.asarray(action, dtype=np.float32)
        return action.reshape(1, -1) if action.ndim <= 1 else action.reshape(-1, action.shape[-1])


def load_sb3_model(checkpoint: str, algo: str | None):
    if not algo:
        raise ValueError("loading an SB3 checkpoint needs algo= (e.g. --policy-arg algo=PPO)")
    if ":" in algo:
        module, _, name = algo.partition(":")
        return getattr(importlib.import_module(module), name).load(checkpoint)
    for module in ("stable_baselines3", "sb3_contrib"):
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        if hasattr(mod, algo):
            return getattr(mod, algo).load(checkpoint)
    raise ValueError(f"algorithm {algo!r} not found in stable_baselines3 or sb3_contrib (is stable-baselines3 "
                     "installed? pip install stable-baselines3), or give 'module:Class'")
