"""A small deterministic policy, the same in every process and NumPy version, and the outside servers
that host it (tests/test_serving.py).

``chunk_for`` uses only integer sums and Python's ``math``, so numpy 1.26 (openpi's venv)
and numpy 2 (ours) give bit-identical actions. Run as a script it serves the policy:

    python serving_helpers.py openpi-server PORT      # openpi-server's WebsocketPolicyServer
    python serving_helpers.py vla-eval-server PORT    # a vla-eval PredictModelServer

Imported as a ``--plugin`` it registers ``obs-fn`` (the policy in our protocol) and
``obs-fn-batch`` (the same with ``act_batch``).
"""

from __future__ import annotations

import math
import sys

import numpy as np

CHUNK = 4


def chunk_for(image, state, action_dim: int, chunk: int = CHUNK) -> np.ndarray:
    pixels = 0.0
    if image is not None:
        img = np.asarray(image)
        pixels = int(img.astype(np.int64).sum()) / max(img.size, 1) / 255.0
    s = [float(x) for x in np.asarray(state if state is not None else [], dtype=np.float32).ravel()]
    total = math.fsum(s)
    out = [[round(0.8 * math.sin(7.0 * pixels + 3.0 * total + 0.9 * k + 1.7 * d), 4) for d in range(action_dim)]
           for k in range(chunk)]
    return np.asarray(out, dtype=np.float32)


class ObsFnPolicy:
    """Our policy protocol: actions are a function of this observation only."""

    def __init__(self, action_dim: int | None = None, chunk: int = CHUNK):
        self.action_dim, self.chunk = action_dim, chunk

    def reset(self, task) -> None:
        if self.action_dim is None:
            self.action_dim = int(getattr(task, "action_dim", 0) or 4)

    def act(self, obs, instruction):
        return chunk_for(obs.get("agentview"), obs.get("state"), self.action_dim or 4, self.chunk)


class BatchedObsFnPolicy(ObsFnPolicy):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.batch_sizes: list[int] = []

    def act_batch(self, observations, instructions):
        self.batch_sizes.append(len(observations))
        return [self.act(o, i) for o, i in zip(observations, instructions)]


class ImaginingPolicy(ObsFnPolicy):
    """A world-model stand-in: with each chunk it "imagines" one frame per action (uniform grey levels)."""

    def act(self, obs, instruction):
        chunk = super().act(obs, instruction)
        self.predicted_frames = np.stack([np.full((16, 16, 3), 100 + 40 * k, np.uint8) for k in range(len(chunk))])
        return chunk


try:  # as a v2w plugin
    from v2w_policies import register

    register("obs-fn", ObsFnPolicy, overwrite=True)
    register("obs-fn-batch", BatchedObsFnPolicy, overwrite=True)
    register("imagining", ImaginingPolicy, overwrite=True)
except ImportError:  # openpi's venv: no vid2wam there
    pass


def serve_openpi(port: int, action_dim: int) -> None:
    from openpi_server import WebsocketPolicyServer

    class Policy:  # openpi's BasePolicy interface: infer(obs) -> dict
        def infer(self, obs):
            return {"actions": chunk_for(obs.get("observation/image"), obs.get("observation/state"), action_dim)}

        def reset(self):
            pass

    WebsocketPolicyServer(Policy(), host="127.0.0.1", port=port, metadata={"who": "openpi-server"}).serve_forever()


def serve_vla_eval(port: int, action_dim: int) -> None:
    from vla_eval.model_servers.predict import PredictModelServer
    from vla_eval.model_servers.serve import serve

    class Server(PredictModelServer):
        def predict(self, obs, ctx):
            image = (obs.get("images") or {}).get("agentview")
            return {"actions": chunk_for(image, obs.get("states"), action_dim)}

    serve(Server(), host="127.0.0.1", port=port)


if __name__ == "__main__":
    kind, port = sys.argv[1], int(sys.argv[2])
    dim = int(sys.argv[3]) if len(sys.argv) > 3 else 4
    {"openpi-server": serve_openpi, "vla-eval-server": serve_vla_eval}[kind](port, dim)
