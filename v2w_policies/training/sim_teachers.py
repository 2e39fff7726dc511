"""Simulator teachers: teacher quality as a controlled variable (the teacher ladder).

A video model trained from scratch on a CPU has no large-scale prior, so the
learned teacher alone cannot tell us how good a teacher must be before
distillation pays. These teachers produce the same rollout format as
:class:`~v2w_policies.training.teachers.LearnedTeacher`:

``oracle``
    The simulator itself, reset to the first frame's initial state (benchmark,
    suite, task, trial) and driven by the scripted expert; frames rendered. It is
    what a perfect video model would generate. For withheld tasks it is an upper
    bound: its frames only ever enter the *pseudo* buffer (labelled by the IDM),
    never a real-data split.
``degraded:<name>=<s>[,<name>=<s>...]``
    The oracle's frames with named degradations that mimic generation errors,
    each with a strength ``s`` in [0, 1] (0 = the oracle exactly):
    ``blur`` (Gaussian, sigma up to 3 px), ``speckle`` (multiplicative noise),
    ``jitter`` (temporal jitter and frame drops), ``drift`` (the scene content
    slides progressively, up to 12% of the width by the last frame, like objects
    drifting in a generated video), ``stop`` (early stop: the video freezes after
    a fraction 1 - 0.8 s of the rollout, an incomplete task).
``oracle-idm`` / ``oracle-idm:<blur|speckle>=<s>``
    The oracle (or its blurred / speckled frames) with the expert's *true* actions
    attached (``last_actions``), used by ``v2w distill --teacher oracle-idm`` instead of
    IDM labels. A labelled upper bound on what the IDM could recover, never the default.
    Degradations that move frames in time (jitter, drift, stop) are refused: the true
    actions would no longer label the frames.
"""

from __future__ import annotations

import zlib

import numpy as np

from v2w_policies.models.frames import compose

DEGRADATIONS = ("blur", "speckle", "jitter", "drift", "stop")


def parse_degradations(spec: str) -> dict[str, float]:
    """``"degraded:blur=0.5,stop=0.2"`` (or without the prefix) -> ``{"blur": 0.5, "stop": 0.2}``."""
    body = spec.split(":", 1)[1] if spec.startswith("degraded") else spec
    if not body:
        raise ValueError(
            f"degraded teacher needs degradations, e.g. degraded:blur=0.5; valid: {', '.join(DEGRADATIONS)}"
        )
    out: dict[str, float] = {}
    for part in body.split(","):
        name, eq, value = part.partition("=")
        name = name.strip()
        if name not in DEGRADATIONS:
            raise ValueError(f"unknown degradation {name!r}; valid degradations: {', '.join(DEGRADATIONS)}")
        try:
            strength = float(value) if eq else 1.0
        except ValueError as err:
            raise ValueError(f"degradation strength must be a number in [0, 1], got {value!r}") from err
        if not 0.0 <= strength <= 1.0:
            raise ValueError(f"degradation strength must be in [0, 1], got {name}={strength}")
        out[name] = strength
    return out


def _gaussian_blur(frames: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return frames
    radius = max(1, int(np.ceil(3 * sigma)))
    x = np.arange(-radius, radius + 1)
    kernel = np.exp(-0.5 * (x / sigma) ** 2)
    kernel /= kernel.sum()
    out = frames.astype(np.float32)
    for axis in (1, 2):  # separable: rows then columns, edge-padded
        pad = [(0, 0)] * out.ndim
        pad[axis] = (radius, radius)
        padded = np.pad(out, pad, mode="edge")
        acc = np.zeros_like(out)
        for i, w in enumerate(kernel):
            sl = [slice(None)] * out.ndim
            sl[axis] = slice(i, i + out.shape[axis])
            acc += w * padded[tuple(sl)]
        out = acc
    return out


def degrade(frames: np.ndarray, degradations: dict[str, float], seed: int) -> np.ndarray:
    """Apply ``degradations`` to uint8 ``(T, H, W, 3)`` frames; frame 0 (the given
    observation) is never changed. Deterministic for a seed; strength 0 is the identity."""
    rng = np.random.default_rng(seed)
    video = frames.astype(np.float32)
    T, H, W = video.shape[:3]
    idx = np.arange(T)
    if degradations.get("stop", 0) > 0:
        cut = max(1, int(round(T * (1.0 - 0.8 * degradations["stop"]))))
        idx = np.minimum(idx, cut - 1)
    if degradations.get("jitter", 0) > 0:
        s = degradations["jitter"]
        jump = rng.integers(-2, 3, size=T) * (rng.random(T) < s)  # temporal jitter
        drop = rng.random(T) < 0.5 * s  # dropped frames repeat the previous one
        new = np.clip(idx + jump, 0, T - 1)
        for t in range(1, T):
            if drop[t]:
                new[t] = new[t - 1]
        new[0] = 0
        idx = new
    video = video[idx]
    if degradations.get("drift", 0) > 0:
        max_shift = 0.12 * W * degradations["drift"]
        direction = 1 if rng.random() < 0.5 else -1
        for t in range(1, T):
            shift = int(round(direction * max_shift * t / max(T - 1, 1)))
            if shift:
                video[t] = np.roll(video[t], shift, axis=1)
    if degradations.get("blur", 0) > 0:
        video[1:] = _gaussian_blur(video[1:], 3.0 * degradations["blur"])
    if degradations.get("speckle", 0) > 0:
        noise = rng.normal(0.0, 0.6 * degradations["speckle"], size=video[1:].shape).astype(np.float32)
        video[1:] = video[1:] * (1.0 + noise)
    video[0] = frames[0]
    return np.clip(np.rint(video), 0, 255).astype(np.uint8)


class OracleTeacher:
    """Renders the scripted expert's episode from the first frame's initial state."""

    name = "oracle"

    def __init__(self, view_size=(32, 32), image_size: int = 64, device: str = "cpu", with_actions: bool = False,
                 **_):
        self.view_size = tuple(view_size)
        self.image_size = int(image_size)
        self.with_actions = with_actions
        self.last_actions: np.ndarray | None = None
        self.last_states: np.ndarray | None = None
        self._envs: dict = {}

    def env_for(self, benchmark: str, suite: str, task_id: int):
        """The task's env this teacher renders in (made on first use, then kept: one per task), at its
        ``image_size``. Replaying a rollout in the teacher's own env gives the frames it would render."""
        from v2w_envs.factory import make_task_env

        key = (benchmark, suite, task_id)
        if key not in self._envs:
            self._envs[key] = make_task_env(benchmark, suite, task_id, self.image_size)
        return self._envs[key]

    def rollout(self, first_frame, num_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(frames (T, h, 2w, 3), actions (T, A), states (T, S)) of the expert from that init state."""
        import v2w_policies

        if first_frame.trial < 0:
            raise ValueError("the oracle teacher needs the first frame's trial (init-state index); got trial -1")
        env = self.env_for(first_frame.benchmark, first_frame.suite, first_frame.task_id)
        expert = v2w_policies.make("expert")
        expert.bind(env.unwrapped)
        obs, info = env.reset(options={"trial": int(first_frame.trial)})
        expert.reset(env.unwrapped.task)
        frames, actions, states = [compose(obs["agentview"], obs["wrist"], self.view_size)], [], [obs["state"]]
        done = False
        while len(frames) < num_frames and not done:
            chunk = np.asarray(expert.act(obs, env.unwrapped.instruction), dtype=np.float32).reshape(
                -1, env.action_space.shape[0]
            )
            for action in chunk:
                obs, _, terminated, truncated, info = env.step(np.clip(action, -1, 1))
                actions.append(action)
                frames.append(compose(obs["agentview"], obs["wrist"], self.view_size))
                states.append(obs["state"])
                done = terminated or truncated
                if done or len(frames) >= num_frames:
                    break
        actions.append(np.zeros_like(actions[-1]) if actions else np.zeros(env.action_space.shape, np.float32))
        return np.stack(frames), np.stack(actions), np.stack(states)

    def generate(self, first_frame, num_frames: int) -> np.ndarray:
        frames, actions, states = self.rollout(first_frame, num_frames)
        self.last_actions = actions if self.with_actions else None
        self.last_states = states if self.with_actions else None
        return frames


class DegradedTeacher(OracleTeacher):
    name = "degraded"

    def __init__(self, spec: str = "degraded:blur=0.5", seed: int = 0, **kwargs):
        super().__init__(**kwargs)
        self.degradations = parse_degradations(spec)
        self.spec = spec
        self.name = spec
        self.seed = seed

    def generate(self, first_frame, num_frames: int) -> np.ndarray:
        frames = super().generate(first_frame, num_frames)
        key = f"{self.seed}/{first_frame.benchmark}/{first_frame.suite}/{first_frame.task_id}/{first_frame.trial}"
        return degrade(frames, self.degradations, zlib.crc32(key.encode()))


# Degradations that leave every frame where it was in time, so the expert's actions still label them.
TRUE_ACTION_DEGRADATIONS = ("blur", "speckle")


def make_oracle_idm(spec: str = "oracle-idm", **kwargs) -> OracleTeacher:
    """``oracle-idm``: oracle frames + true actions; ``oracle-idm:blur=0.5``: degraded frames + true
    actions, the bound on how noisy frames may get when the labels are perfect."""
    body = spec.split(":", 1)[1] if ":" in spec else ""
    if body:
        degradations = parse_degradations(body)
        timing = sorted(set(degradations) - set(TRUE_ACTION_DEGRADATIONS))
        if timing:
            raise ValueError(
                f"oracle-idm:{body}: {', '.join(timing)} move frames in time, so the true actions no longer "
                f"label them; with true actions use {', '.join(TRUE_ACTION_DEGRADATIONS)}"
            )
        teacher = DegradedTeacher(spec="degraded:" + body, with_actions=True, **kwargs)
    else:
        teacher = OracleTeacher(with_actions=True, **kwargs)
    teacher.name = spec
    return teacher
