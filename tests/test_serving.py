"""Policies served elsewhere: ``v2w serve``, the ``remote`` policy, our envs inside vla-eval.

The outside artifacts are the real packages from PyPI, each in a process of its own:
``openpi-client`` / ``openpi-server`` (they pin numpy<2, so they run from a venv this
module builds once under ``.cache/openpi-venv``), and ``vla-eval`` (installed with the
test extra: its own model server class, its own ``vla-eval run`` CLI). Every server runs
the same deterministic policy (``tests/serving_helpers.py``), so actions and episode
results are compared with the in-process run value for value.
"""

from __future__ import annotations

import asyncio
import json
import re
import os
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from suites import db as results_db
from suites.runner import run_suite
from v2w_policies import make
from v2w_policies.remote import (
    RemoteConnectionError,
    RemotePolicy,
    RemoteProtocolError,
    RemoteServerError,
    RemoteTimeoutError,
)
from v2w_policies.serve import PolicyServer

REPO = Path(__file__).resolve().parents[1]
HELPERS = REPO / "tests" / "serving_helpers.py"
sys.path.insert(0, str(HELPERS.parent))
import serving_helpers as helpers  # noqa: E402

OPENPI_VENV = REPO / ".cache" / "openpi-venv"
# openpi-client imports typing_extensions without declaring it
OPENPI_PINS = ("openpi-client==0.1.2", "openpi-server==0.1.0", "typing_extensions>=4")
TASK = "door-lock-v3"  # an ML45 test task: withheld in the novel regime
STEPS = 16  # 4 policy calls of 4-action chunks


def _env() -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    env["PYOPENGL_PLATFORM"] = env["MUJOCO_GL"]
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode}: {proc.stdout.read() if proc.stdout else ''}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on port {port} after {timeout} s")


class Server:
    """A server process on a fixed free port, stopped (by its own pid) on exit."""

    def __init__(self, argv: list[str]):
        self.port = _free_port()
        argv = [a.replace("{port}", str(self.port)) for a in argv]
        self.proc = subprocess.Popen(argv, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        _wait_port(self.port, self.proc)
        self.url = f"ws://127.0.0.1:{self.port}"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def v2w_serve(*args: str) -> Server:
    return Server([sys.executable, "-m", "v2w_cli", "serve", "--port", "{port}", *args])


@pytest.fixture(scope="session")
def openpi_python() -> Path:
    """The venv of the real openpi-client and openpi-server (numpy<2), built once from PyPI."""
    python = OPENPI_VENV / "bin" / "python"
    stamp = OPENPI_VENV / ".installed"
    if not stamp.exists() or stamp.read_text() != " ".join(OPENPI_PINS):
        base = getattr(sys, "_base_executable", None) or sys.executable
        subprocess.run([base, "-m", "venv", "--clear", str(OPENPI_VENV)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", *OPENPI_PINS], check=True,
                       stdout=subprocess.DEVNULL)
        stamp.write_text(" ".join(OPENPI_PINS))
    return python


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("suite") / "served-metaworld.yaml"
    path.write_text(f"description: served-policy tests\nbenchmark: metaworld\nregime: novel\nsplit: ml45\n"
                    f"tasks: [{TASK}]\ntrials: 3\nseeds: [7]\nimage_size: 32\nmax_steps: {STEPS}\n")
    return path


@pytest.fixture(scope="module")
def in_process(suite_file, tmp_path_factory) -> dict:
    """The reference: the deterministic policy in this process, trials 0-2."""
    db = tmp_path_factory.mktemp("ref") / "ref.db"
    run_suite(str(suite_file), "obs-fn", plugins=[str(HELPERS)], workers=0, db_path=str(db), progress=False)
    return {r["trial"]: r for r in _rows(db)}


def _rows(db) -> list[dict]:
    conn = results_db.connect(db, create=False)
    try:
        return results_db.rows(conn)
    finally:
        conn.close()


def _obs(seed: int, dim: int = 4) -> dict:
    rng = np.random.default_rng(seed)
    return {"agentview": rng.integers(0, 256, (32, 32, 3), dtype=np.uint8),
            "state": rng.normal(size=dim).astype(np.float32)}


# --------------------------------------------------------------------------- 1. openpi-client drives v2w serve
OPENPI_CLIENT_SCRIPT = r"""
import json, sys
import numpy as np
from openpi_client.websocket_client_policy import WebsocketClientPolicy
random_port, fn_port, obs_file, out_file = sys.argv[1:5]
obs = dict(np.load(obs_file))
out, meta = {}, {}
for name, port in (("random", random_port), ("fn", fn_port)):
    client = WebsocketClientPolicy(host="127.0.0.1", port=int(port))
    meta[name] = client.get_server_metadata()
    for i in range(3):
        element = {"observation/image": obs[f"image{i}"], "observation/wrist_image": obs[f"image{i}"],
                   "observation/state": obs[f"state{i}"], "prompt": "pick up the black bowl"}
        out[f"{name}{i}"] = client.infer(element)["actions"]
    if name == "fn":
        try:
            client.infer({"observation/image": "not an image", "prompt": "x"})
        except RuntimeError as err:
            meta["error"] = str(err)
        out["after_error"] = client.infer({"observation/image": obs["image0"], "observation/state": obs["state0"],
                                           "prompt": "x"})["actions"]
np.savez(out_file, **out)
open(out_file + ".json", "w").write(json.dumps(meta, default=str))
"""


def test_openpi_client_drives_v2w_serve(openpi_python, tmp_path):
    obs = {}
    for i in range(3):
        o = _obs(i, 7)
        obs[f"image{i}"], obs[f"state{i}"] = o["agentview"], o["state"]
    np.savez(tmp_path / "obs.npz", **obs)
    script = tmp_path / "client.py"
    script.write_text(OPENPI_CLIENT_SCRIPT)
    with v2w_serve("--policy", "random", "--policy-arg", "action_dim=7", "--policy-arg", "chunk_size=4",
                   "--policy-arg", "seed=3") as rnd, \
            v2w_serve("--plugin", str(HELPERS), "--policy", "obs-fn", "--policy-arg", "action_dim=7") as fn:
        subprocess.run([str(openpi_python), str(script), str(rnd.port), str(fn.port), str(tmp_path / "obs.npz"),
                        str(tmp_path / "out.npz")], check=True, timeout=120)
    got = dict(np.load(tmp_path / "out.npz"))
    meta = json.loads((tmp_path / "out.npz.json").read_text())
    assert meta["random"]["server"] == "vid2wam" and meta["fn"]["policy"] == "obs-fn"
    ref = make("random", action_dim=7, chunk_size=4, seed=3)
    ref.reset(None)
    for i in range(3):
        np.testing.assert_array_equal(got[f"random{i}"], ref.act({}, ""))  # the same RNG stream, call for call
        np.testing.assert_array_equal(got[f"fn{i}"], helpers.chunk_for(obs[f"image{i}"], obs[f"state{i}"], 7))
    # An error is a message (openpi's text frame), and the connection stays usable.
    assert "Error in inference server" in meta["error"] and "ValueError" in meta["error"]
    np.testing.assert_array_equal(got["after_error"], helpers.chunk_for(obs["image0"], obs["state0"], 7))


# --------------------------------------------------------------------------- 2. remote against outside servers
def _outside_server(kind: str, openpi_python: Path) -> Server:
    python = str(openpi_python) if kind == "openpi" else sys.executable
    name = "openpi-server" if kind == "openpi" else "vla-eval-server"
    return Server([python, str(HELPERS), name, "{port}", "4"])


@pytest.mark.parametrize("kind", ["openpi", "vla-eval"])
def test_remote_policy_scores_an_outside_server_like_in_process(kind, openpi_python, suite_file, in_process, tmp_path):
    other = "vla-eval" if kind == "openpi" else "openpi"
    with _outside_server(kind, openpi_python) as server:
        remote = RemotePolicy(server.url, protocol=kind)
        remote.reset(None)
        for i in range(3):
            o = _obs(10 + i)
            np.testing.assert_array_equal(remote.act(o, "open the door"), helpers.chunk_for(o["agentview"],
                                                                                              o["state"], 4))
        assert remote.last_timing["round_trip_s"] > 0
        remote.close()
        with pytest.raises(RemoteProtocolError, match=f"speaks {kind}"):
            RemotePolicy(server.url, protocol=other, connect_timeout=2)
        db = tmp_path / "remote.db"
        run_suite(str(suite_file), "remote", policy_args={"url": server.url, "protocol": kind}, trials=1, workers=0,
                  db_path=str(db), progress=False)
    (row,) = _rows(db)
    ref = in_process[0]
    assert (row["success"], row["steps"], row["act_calls"], row["error"]) == (
        ref["success"], ref["steps"], ref["act_calls"], None)
    latency = json.loads(row["latency"])
    assert latency["act_ms"]["n"] == row["act_calls"] == STEPS // helpers.CHUNK
    assert latency["round_trip_ms"]["n"] == row["act_calls"]
    if kind == "openpi":  # openpi's server reports its compute (server_timing.infer_ms); vla-eval's does not
        assert latency["server_ms"]["p50"] <= latency["round_trip_ms"]["p50"]
    prov = json.loads(row["provenance"])
    assert prov["render_quality"] == "fast" and prov["image_size"] == 32 and prov["mujoco"] == "3.3.0"


# --------------------------------------------------------------------------- bad servers
class ScriptedOpenpiServer:
    """An openpi server that misbehaves on cue: per episode start (in order), what to do.

    ``drop@N``: answer N observations, then close the connection; ``nan``: NaN actions;
    ``ok``: the deterministic policy.
    """

    def __init__(self, script: list[str]):
        self.script, self.starts, self.observations = list(script), 0, 0
        self.port = _free_port()
        self._ready = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()
        assert self._ready.wait(20)
        self.url = f"ws://127.0.0.1:{self.port}"

    def _run(self):
        asyncio.run(self._serve())

    async def _serve(self):
        from websockets.asyncio.server import serve

        from v2w_policies import wire

        async def handler(ws):
            await ws.send(wire.pack_openpi({"server": "vid2wam"}))
            mode, answered = "ok", 0
            async for frame in ws:
                element = wire.unpack_openpi(frame)
                if wire.OPENPI_EPISODE_KEY in element:
                    mode = self.script[self.starts] if self.starts < len(self.script) else "ok"
                    self.starts, answered = self.starts + 1, 0
                if mode.startswith("drop@") and answered >= int(mode[5:]):
                    await ws.close()
                    return
                self.observations += 1
                answered += 1
                actions = helpers.chunk_for(element.get("observation/image"), element.get("observation/state"), 4)
                if mode == "nan":
                    actions[1, 2] = np.nan
                await ws.send(wire.pack_openpi({"actions": actions}))

        async with serve(handler, "127.0.0.1", self.port):
            self._ready.set()
            await asyncio.Future()


def test_a_dropped_connection_reruns_the_episode_and_bad_replies_are_named(suite_file, in_process, tmp_path):
    # trial 0: dropped after 2 replies, then a clean re-run; trial 1: NaN actions; trial 2: dropped on every try.
    server = ScriptedOpenpiServer(["drop@2", "ok", "nan", "drop@1", "drop@1", "drop@1"])
    db = tmp_path / "bad.db"
    summary = run_suite(str(suite_file), "remote", policy_args={"url": server.url, "connect_timeout": 5},
                        workers=0, db_path=str(db), progress=False)
    rows = {r["trial"]: r for r in _rows(db)}
    assert sorted(rows) == [0, 1, 2] and summary.ran == 3
    # The interrupted episode is not recorded: its row is the clean re-run, equal to the in-process one.
    ok = rows[0]
    assert (ok["error"], ok["steps"], ok["act_calls"], ok["success"]) == (
        None, in_process[0]["steps"], in_process[0]["act_calls"], in_process[0]["success"])
    assert rows[1]["error_type"] == "chunk" and "NaN" in rows[1]["error"]
    assert rows[2]["error_type"] == "remote" and "RemoteConnectionError" in rows[2]["error"]
    assert "remote" in results_db.INFRA_ERROR_TYPES  # left out of success rates, re-run by --retry-errors
    assert server.starts == 6  # 2 + 1 + 3 (the first try and episode_retries=2 re-runs)


def test_remote_errors_are_named(tmp_path):
    with pytest.raises(RemoteConnectionError, match="cannot reach the policy server at ws://127.0.0.1:9 after 2"):
        RemotePolicy("127.0.0.1:9", connect_retries=2, connect_timeout=1)
    db = tmp_path / "none.db"
    with pytest.raises(RemoteConnectionError):  # before any episode: the database gets no row
        run_suite("smoke-metaworld", "remote", policy_args={"url": "ws://127.0.0.1:9", "connect_retries": 1},
                  workers=0, db_path=str(db), progress=False)
    assert not db.exists() or _rows(db) == []
    with pytest.raises(ValueError, match="protocol"):
        RemotePolicy("ws://127.0.0.1:9", protocol="grpc")

    class Slow:
        def reset(self, task):
            pass

        def act(self, obs, instruction):
            if instruction == "slow":
                time.sleep(3.0)
            if instruction == "boom":
                raise RuntimeError("the model fell over")
            return np.zeros((2, 3) if instruction == "wrong" else (2, 4), np.float32)

    for protocol in ("openpi", "vla-eval"):
        server = PolicyServer(Slow(), protocol=protocol, port=0)
        port = server.start_in_thread()
        try:
            remote = RemotePolicy(f"ws://127.0.0.1:{port}", protocol=protocol, timeout=1.5)
            remote.reset(None)
            assert remote.act(_obs(0), "fine").shape in ((2, 4), (4,))
            remote.reset(None)  # a new episode: vla-eval's server drops the rest of the last chunk
            with pytest.raises(RemoteServerError, match="the model fell over"):
                remote.act(_obs(0), "boom")  # an error message; the connection is still usable
            remote.reset(None)
            assert np.asarray(remote.act(_obs(0), "wrong")).shape[-1] == 3  # the harness names the shape (chunk)
            remote.reset(None)
            with pytest.raises(RemoteTimeoutError, match="did not answer within 1.5 s"):
                remote.act(_obs(0), "slow")
            with pytest.raises(RemoteConnectionError):  # the late reply is never taken for the next one
                remote.act(_obs(0), "fine")
        finally:
            server.stop()


# --------------------------------------------------------------------------- 4. batching
@pytest.mark.parametrize("policy_name", ["obs-fn-batch", "obs-fn"])
def test_concurrent_clients_are_batched_and_get_their_own_actions(policy_name):
    policy = make(policy_name, action_dim=4)
    server = PolicyServer(policy, protocol="openpi", port=0, max_batch_size=4, max_wait_ms=1000)
    port = server.start_in_thread()
    n = 4
    clients = [RemotePolicy(f"ws://127.0.0.1:{port}") for _ in range(n)]
    for c in clients:  # one call each first: every connection's episode start is behind it
        c.reset(None)
        c.act(_obs(0), "x")
    server.batches.clear()
    replies: dict[int, np.ndarray] = {}
    barrier = threading.Barrier(n)

    def one(i):
        barrier.wait()
        replies[i] = clients[i].act(_obs(100 + i), "x")

    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    server.stop()
    for i in range(n):  # each client gets the actions of its own observation, as from n separate calls
        o = _obs(100 + i)
        np.testing.assert_array_equal(replies[i], helpers.chunk_for(o["agentview"], o["state"], 4))
    assert max(server.batches) > 1 and sum(server.batches) == n
    if policy_name == "obs-fn-batch":
        assert policy.batch_sizes[-len(server.batches):] == server.batches  # act_batch got them, not act per request


# --------------------------------------------------------------------------- 3. our envs inside vla-eval's CLI
def test_vla_eval_cli_runs_our_env_like_v2w_eval(in_process, tmp_path):
    config = tmp_path / "vla-eval.yaml"
    with v2w_serve("--protocol", "vla-eval", "--plugin", str(HELPERS), "--policy", "obs-fn") as server:
        config.write_text(
            f'server: {{url: "{server.url}"}}\noutput_dir: {tmp_path / "out"}\nbenchmarks:\n'
            '  - benchmark: "v2w_envs.interop.vla_eval:Vid2WAMBenchmark"\n    episodes_per_task: 2\n'
            f'    params: {{env_id: "Vid2WAM/MetaWorldNovel-v0", tasks: [{TASK}], split: ml45, image_size: 32, '
            f"max_steps: {STEPS}, seed: 7}}\n")
        vla_eval = Path(sys.executable).with_name("vla-eval")
        proc = subprocess.run([str(vla_eval), "run", "--no-docker", "--config", str(config)], env=_env(),
                              capture_output=True, text=True, timeout=400, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (aggregate,) = (tmp_path / "out").glob("*_aggregate.json")
    (task,) = json.loads(aggregate.read_text())["tasks"]
    assert task["task"] == TASK
    episodes = sorted(task["episodes"], key=lambda e: e["episode_idx"])
    assert [e["episode_idx"] for e in episodes] == [0, 1]
    for e in episodes:  # episode k is our trial k: the same steps and outcome as `v2w eval`
        ref = in_process[e["episode_idx"]]
        assert (e["metrics"]["env_steps"], bool(e["metrics"]["success"])) == (ref["steps"], bool(ref["success"]))
        assert e["metrics"]["is_novel"] is True and e["action_dim"] == 4


# --------------------------------------------------------------------------- 5-6. latency and provenance on the board
def _board_db(tmp_path: Path, in_process: dict) -> Path:
    db = tmp_path / "board.db"
    conn = results_db.connect(db)
    for trial, row in in_process.items():
        row = {k: v for k, v in row.items() if k != "id"}
        results_db.insert_episode(conn, row)
        remote = dict(row, policy="served", policy_name="remote", latency=json.dumps({
            "act_ms": {"n": 4, "p50": 9.0 + trial, "p95": 12.0, "max": 14.0},
            "round_trip_ms": {"n": 4, "p50": 8.0, "p95": 11.0, "max": 13.0},
            "server_ms": {"n": 4, "p50": 2.0, "p95": 3.0, "max": 4.0}}))
        results_db.insert_episode(conn, remote)
    conn.close()
    return db


def test_leaderboard_has_latency_and_provenance_and_refuses_mixed_settings(in_process, tmp_path, capsys):
    from leaderboards import build as lb
    from v2w_cli.main import main

    db = _board_db(tmp_path, in_process)
    res = lb.build(db, tmp_path / "out", latency_path=None, figures=False)
    tables = {t.id: t for t in res["tables"]}
    # A plugin policy's rows carry its source identity in the label ("served @src:1a2b3c"): compare without it.
    lat = {re.sub(r" (@src:[0-9a-f]{6}|v\d[^ ]*)", "", r.labels[0]): r.cells for r in tables["latency"].rows}
    assert lat["served"]["p50"] == "10.00" and lat["served (round trip)"]["p50"] == "8.00"
    assert lat["served (server compute)"]["p95"] == "3.00" and lat["served (server compute)"]["n"] == "12"
    assert float(lat["obs-fn"]["p50"]) >= 0
    prov = {re.sub(r" (@src:[0-9a-f]{6}|v\d[^ ]*)", "", r.labels[1]): r.cells for r in tables["provenance"].rows}
    assert prov["obs-fn"]["render_quality"] == "fast" and prov["obs-fn"]["mujoco"] == "3.3.0"
    page = (tmp_path / "out" / "tables" / "index.html").read_text()
    assert "Provenance" in page and "server compute" in page
    latency = (tmp_path / "out" / "tables" / "latency.md").read_text()
    assert re.search(r"\| served( @src:[0-9a-f]{6})? \(round trip\) \|", latency)

    # One episode recorded with another render quality: the board will not pool it, and says why.
    conn = sqlite3.connect(db)
    prov_json = json.loads(conn.execute("SELECT provenance FROM episodes WHERE trial=1 AND policy='obs-fn'")
                           .fetchone()[0])
    conn.execute("UPDATE episodes SET provenance=? WHERE trial=1 AND policy='obs-fn'",
                 (json.dumps(dict(prov_json, render_quality="metaworld")),))
    conn.commit()
    conn.close()
    (tmp_path / "none.json").write_text('{"results": []}')  # --latency must name an existing file now
    assert main(["leaderboard", "--db", str(db), "--out", str(tmp_path / "out2"), "--no-figures",
                 "--latency", str(tmp_path / "none.json")]) == 2
    err = capsys.readouterr().err
    assert "render_quality differs (fast, metaworld)" in err and "obs-fn" in err and "--allow-mixed-provenance" in err
    assert not (tmp_path / "out2").exists()
    assert main(["leaderboard", "--db", str(db), "--out", str(tmp_path / "out2"), "--no-figures",
                 "--latency", str(tmp_path / "none.json"), "--allow-mixed-provenance", "--print", "none"]) == 0
    assert "fast / metaworld" in (tmp_path / "out2" / "tables" / "provenance.md").read_text()


def test_older_databases_gain_the_new_columns_and_merge(tmp_path):
    old = tmp_path / "old.db"
    cols = [(n, k) for n, k in results_db.COLUMNS if n not in ("latency", "provenance")]
    conn = sqlite3.connect(old)
    conn.execute("CREATE TABLE episodes (id INTEGER PRIMARY KEY AUTOINCREMENT, "
                 + ", ".join(f"{n} {k}" for n, k in cols) + ")")
    row = {n: 0 for n, _ in cols} | {"suite": "s", "benchmark": "metaworld", "task_suite": "mt50", "task_name": "t",
                                      "task_key": "t", "regime": "novel", "policy": "p", "policy_name": "p",
                                      "checkpoint_hash": "none", "run_id": "r", "error": None, "error_type": None,
                                      "video": None}
    conn.execute(f"INSERT INTO episodes ({', '.join(row)}) VALUES ({', '.join('?' * len(row))})", list(row.values()))
    conn.commit()
    conn.close()
    stats = results_db.merge([old], tmp_path / "new.db")  # a source without the columns merges
    assert stats["inserted"] == 1 and _rows(tmp_path / "new.db")[0]["provenance"] == ""
    results_db.connect(old).close()  # the next writer adds them in place
    (migrated,) = _rows(old)
    assert migrated["latency"] == "" and migrated["provenance"] == "" and migrated["suite"] == "s"


def test_serve_refuses_bad_arguments(capsys):
    from v2w_cli.main import main

    assert main(["serve", "--policy", "remote"]) == 2
    assert "serve the policy itself" in capsys.readouterr().err
    assert main(["serve", "--policy", "randon"]) == 2
    assert "random" in capsys.readouterr().err  # the registry's "did you mean"
    assert main(["serve", "--policy", "random", "--port", "70000"]) == 2
    assert "--port must be 0-65535" in capsys.readouterr().err
    with pytest.raises(ValueError, match="max_batch_size"):
        PolicyServer(make("random", action_dim=4), max_batch_size=0)


def test_vla_eval_benchmark_lists_the_regimes_tasks_for_libero():
    # In a process of its own: LIBERO's simulator stays out of this one (one EGL context per process).
    code = ("import json; from v2w_envs.interop.vla_eval import Vid2WAMBenchmark as B\n"
            "novel = B(env_id='Vid2WAM/LiberoNovel-v0', tasks='novel', split='8/9', image_size=64).get_tasks()\n"
            "seen = B(env_id='Vid2WAM/LiberoNovel-v0', tasks='seen', split='8/9', suites=['goal'])\n"
            "seen = [u.task_id for u in seen.descriptor.task_units(seen.suites, seen.tasks, seen.split)]\n"
            "print(json.dumps({'novel': [[t['suite'], t['task_id'], t['is_novel'], t['action_dim']] for t in novel],"
            " 'seen': seen}))")
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["novel"] == [[s, i, True, 7] for s in ("spatial", "object", "goal", "long") for i in (8, 9)]
    assert got["seen"] == list(range(8))
    with pytest.raises(ValueError, match="unknown env_id 'Vid2WAM/Nope-v0'; valid: .*Vid2WAM/MetaWorldNovel-v0"):
        from v2w_envs.interop.vla_eval import Vid2WAMBenchmark

        Vid2WAMBenchmark(env_id="Vid2WAM/Nope-v0")


def test_save_predicted_writes_the_imagined_future_beside_the_rollout(suite_file, tmp_path):
    import imageio.v2 as imageio

    with pytest.raises(ValueError, match="--save-predicted needs --video-dir"):
        run_suite(str(suite_file), "imagining", plugins=[str(HELPERS)], save_predicted=True, workers=0,
                  db_path=str(tmp_path / "x.db"), progress=False)
    run_suite(str(suite_file), "imagining", plugins=[str(HELPERS)], trials=1, workers=0, db_path=str(tmp_path / "p.db"),
              video_dir=str(tmp_path / "videos"), save_predicted=True, progress=False)
    (row,) = _rows(tmp_path / "p.db")
    rollout = Path(row["video"])
    side = rollout.with_name(rollout.stem + "__predicted.mp4")
    plain = [np.asarray(f) for f in imageio.mimread(rollout)]
    pairs = [np.asarray(f) for f in imageio.mimread(side)]
    assert len(pairs) == len(plain) == row["steps"] + 1  # the first frame, then one per executed action
    h, w = plain[0].shape[:2]
    assert pairs[0].shape[:2] == (h, w + h)
    np.testing.assert_allclose(pairs[3][:, :w].astype(float).mean(), plain[3].astype(float).mean(), atol=3)
    right = [float(p[:, w:].mean()) for p in pairs]
    assert right[0] < 10  # nothing was predicted for the reset frame
    for step in range(1, len(pairs)):  # step s is action (s-1) % 4 of its chunk: grey 100 + 40 * k
        assert abs(right[step] - (100 + 40 * ((step - 1) % helpers.CHUNK))) < 6, (step, right[step])
