"""The training loops run unchanged under torchrun: 2 CPU processes, gloo backend."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    import torch
    from v2w_policies.training.common import init_distributed
    from v2w_policies.training.pipeline import train_idm
    from v2w_policies.training.synthetic import make_episodes, micro_config

    out = sys.argv[1]
    env = init_distributed("cpu")
    assert env.world_size == 2 and torch.distributed.get_backend() == "gloo"
    cfg = micro_config(**{"idm.train.steps": 6, "idm.train.eval_every": 3, "idm.train.save_every": 3})
    res = train_idm(make_episodes(4, length=12, seed=env.rank), cfg, out, "action", env)  # different data per rank
    checksum = {n: float(p.detach().double().sum()) for n, p in res["model"].named_parameters()}
    with open(os.path.join(out, f"rank{env.rank}.json"), "w") as f:
        json.dump({"step": res["step"], "finished": res["finished"], "logs": res["logs"], "params": checksum}, f)
    torch.distributed.destroy_process_group()
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_torchrun_two_processes_gloo(tmp_path):
    script = tmp_path / "ddp_idm.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.getcwd() + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
           "--master_port", str(_free_port()), str(script), str(tmp_path / "out")]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    ranks = [json.load(open(tmp_path / "out" / f"rank{r}.json")) for r in (0, 1)]
    assert all(r["finished"] and r["step"] == 6 for r in ranks)
    # Different data per rank, different local losses, but one shared set of weights (gradients all-reduced).
    assert ranks[0]["logs"]["loss"] != pytest.approx(ranks[1]["logs"]["loss"])
    assert ranks[0]["params"] == ranks[1]["params"]
    assert (tmp_path / "out" / "action" / "model" / "diffusion_pytorch_model.safetensors").exists()
    state = json.load(open(tmp_path / "out" / "action" / "checkpoint-last" / "trainer_state.json"))
    assert state["step"] == 6
