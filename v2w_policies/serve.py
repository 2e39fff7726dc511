"""Serve one policy over a WebSocket in openpi's or vla-eval's wire format (``v2w serve``).

    server = PolicyServer(make("random", action_dim=7), protocol="openpi", port=8000)
    server.serve_forever()          # openpi-client's WebsocketClientPolicy can drive it

The policy lives on one thread; every request (observation, episode start) goes
through one queue, so a policy that is not thread-safe is safe here. Concurrent
observations are batched: the batcher takes what arrived within ``max_wait_ms`` of
the first, up to ``max_batch_size``, and calls the policy's ``act_batch(observations,
instructions)`` when it has one, else ``act`` once per request. Errors go back as
messages (openpi: a text frame; vla-eval: an ``error`` message) and the connection
stays open. Every reply carries the server's own compute time (openpi:
``server_timing.infer_ms``, as openpi's server; vla-eval: ``server_timing`` in the action
payload), so a remote client can tell it from the network's share of a round trip.

openpi has no reset message: a vid2wam client adds ``"v2w/episode": {"seed", "task"}``
to the first observation of an episode (only for a server whose metadata says
``"server": "vid2wam"``); plain openpi clients get a policy reset once per connection.
vla-eval's ``episode_start`` resets the policy; its clients take one action per
observation, so the server keeps each connection's chunk and hands it out one row at a
time, asking the policy again when it is used up.

One policy object serves every connection: a policy that keeps per-episode state (an RNG,
a history) should be served to one client at a time, or keep that state per call; the
stateless and batched cases are what concurrent clients are for.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field
from http import HTTPStatus
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from v2w_envs.chunks import as_chunk
from v2w_policies import wire

logger = logging.getLogger(__name__)

DEFAULT_PORT = 8000


def make_task(fields: dict | None, action_dim: int | None):
    """A task for ``policy.reset`` from a client's plain task fields (a TaskSpec when complete)."""
    from dataclasses import MISSING
    from dataclasses import fields as dc_fields

    from v2w_envs.protocol import TaskSpec

    data = dict(fields or {})
    if action_dim is not None:
        data.setdefault("action_dim", int(action_dim))
    names = {f.name for f in dc_fields(TaskSpec)}
    required = {f.name for f in dc_fields(TaskSpec) if f.default is MISSING and f.default_factory is MISSING}
    if required <= set(data):
        return TaskSpec(**{k: v for k, v in data.items() if k in names})
    data.setdefault("instruction", "")
    return SimpleNamespace(**data)


@dataclass
class _Request:
    kind: str  # "act" | "reset"
    session: str
    obs: Any = None
    instruction: str = ""
    task: Any = None
    seed: int | None = None
    future: asyncio.Future | None = None
    compute_s: float = 0.0


@dataclass
class _Session:
    id: str = field(default_factory=lambda: uuid.uuid4().hex[:12])
    chunk: np.ndarray | None = None  # vla-eval: the rest of the current chunk
    reset_done: bool = False


class PolicyServer:
    """A WebSocket server for one policy.

    Args:
        policy: anything with ``reset(task)`` and ``act(obs, instruction)`` (optionally
            ``seed(int)`` and ``act_batch(observations, instructions)``).
        protocol (`str`, defaults to `"openpi"`): ``"openpi"`` or ``"vla-eval"``.
        host, port: where to listen (``port=0`` picks a free port; see :attr:`port` once serving).
        max_batch_size (`int`, defaults to `1`): most observations per policy call.
        max_wait_ms (`float`, defaults to `5.0`): how long the first observation of a batch
            waits for others.
        action_dim (`int`, optional): the action size for a policy reset by a plain openpi
            client (which sends no task); default 7 (LIBERO).
        metadata (`dict`, optional): extra fields for openpi's metadata / vla-eval's hello reply.
    """

    def __init__(self, policy, *, protocol: str = "openpi", host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 max_batch_size: int = 1, max_wait_ms: float = 5.0, action_dim: int | None = None,
                 metadata: dict | None = None, name: str = ""):
        from v2w_envs.protocol import choose

        choose("protocol", protocol, wire.PROTOCOLS)
        if isinstance(max_batch_size, bool) or not isinstance(max_batch_size, int) or max_batch_size < 1:
            raise ValueError(f"max_batch_size must be a positive integer, got {max_batch_size!r}")
        if not max_wait_ms >= 0:
            raise ValueError(f"max_wait_ms must be >= 0, got {max_wait_ms!r}")
        self.policy, self.protocol, self.host, self.port = policy, protocol, host, int(port)
        self.max_batch_size, self.max_wait_ms = max_batch_size, float(max_wait_ms)
        self.action_dim = action_dim
        self.name = name or type(policy).__name__
        self.metadata = {"server": "vid2wam", "protocol": protocol, "policy": self.name,
                         "max_batch_size": max_batch_size, **(metadata or {})}
        try:
            from importlib.metadata import version

            self.metadata.setdefault("version", version("vid2wam"))
        except Exception:  # noqa: BLE001 - an uninstalled checkout has no version
            pass
        self.batches: list[int] = []  # size of every policy call, for tests and logs
        self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="v2w-policy")
        self._queue: asyncio.Queue | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    # ------------------------------------------------------------------ running
    def serve_forever(self, on_ready: Callable[[int], None] | None = None) -> None:
        asyncio.run(self.serve(on_ready))

    def start_in_thread(self) -> int:
        """Serve from a daemon thread (tests, notebooks); returns the bound port."""
        thread = threading.Thread(target=self.serve_forever, name="v2w-serve", daemon=True)
        thread.start()
        if not self._ready.wait(30):
            raise RuntimeError("the policy server did not start within 30 s")
        return self.port

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)

    async def serve(self, on_ready: Callable[[int], None] | None = None) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._queue, self._stop = asyncio.Queue(), asyncio.Event()
        batcher = asyncio.create_task(self._batcher())
        async with serve(self._handle, self.host, self.port, compression=None, max_size=None, ping_interval=None,
                         process_request=self._http) as server:
            self.port = server.sockets[0].getsockname()[1]
            logger.info("serving %s (%s protocol) on ws://%s:%d", self.name, self.protocol, self.host, self.port)
            self._ready.set()
            if on_ready is not None:
                on_ready(self.port)
            await self._stop.wait()
        batcher.cancel()

    def _http(self, connection, request):
        # Both harnesses' health checks: openpi's /healthz, vla-eval's /health.
        if request.path.split("?")[0] in ("/health", "/healthz"):
            return connection.respond(HTTPStatus.OK, '{"status": "ok"}\n')
        return None

    # ------------------------------------------------------------------ the policy thread
    async def _submit(self, req: _Request):
        req.future = asyncio.get_running_loop().create_future()
        await self._queue.put(req)
        return await req.future

    async def _batcher(self):
        loop = asyncio.get_running_loop()
        while True:
            first = await self._queue.get()
            batch = [first]
            if first.kind == "act" and self.max_batch_size > 1:
                deadline = loop.time() + self.max_wait_ms / 1000.0
                while len(batch) < self.max_batch_size:
                    try:
                        left = deadline - loop.time()
                        nxt = self._queue.get_nowait() if left <= 0 else await asyncio.wait_for(self._queue.get(), left)
                    except (asyncio.TimeoutError, asyncio.QueueEmpty):
                        break
                    if nxt.kind != "act":  # another client's episode start: run it now, keep gathering
                        await self._run([nxt], loop)
                        continue
                    batch.append(nxt)
            await self._run(batch, loop)

    async def _run(self, batch: list[_Request], loop):
        try:
            results = await loop.run_in_executor(self._pool, self._call_policy, batch)
        except Exception as err:  # noqa: BLE001 - reported to every waiting client
            for req in batch:
                if not req.future.done():
                    req.future.set_exception(err)
            return
        for req, res in zip(batch, results):
            if req.future.done():
                continue
            if isinstance(res, BaseException):
                req.future.set_exception(res)
            else:
                req.future.set_result(res)

    def _call_policy(self, batch: list[_Request]) -> list:
        """On the policy thread: one reset, or one batch of observations."""
        if batch[0].kind == "reset":
            req = batch[0]
            t = time.perf_counter()
            try:
                if req.seed is not None and hasattr(self.policy, "seed"):
                    self.policy.seed(int(req.seed))
                self.policy.reset(req.task)
            except Exception as err:  # noqa: BLE001 - sent to the client as an error message
                return [err]
            req.compute_s = time.perf_counter() - t
            return [None]
        self.batches.append(len(batch))
        act_batch = getattr(self.policy, "act_batch", None)
        t = time.perf_counter()
        if len(batch) > 1 and callable(act_batch):
            try:
                out = list(act_batch([r.obs for r in batch], [r.instruction for r in batch]))
                if len(out) != len(batch):
                    raise ValueError(f"act_batch returned {len(out)} chunks for {len(batch)} observations")
            except Exception as err:  # noqa: BLE001
                out = [err] * len(batch)
            each = (time.perf_counter() - t) / len(batch)
            for r in batch:
                r.compute_s = each
            return out
        out = []
        for r in batch:
            t = time.perf_counter()
            try:
                out.append(self.policy.act(r.obs, r.instruction))
            except Exception as err:  # noqa: BLE001
                out.append(err)
            r.compute_s = time.perf_counter() - t
        return out

    async def _reset(self, session: _Session, task_fields: dict | None, seed) -> float:
        req = _Request("reset", session.id, task=make_task(task_fields, self.action_dim or 7),
                       seed=None if seed is None else int(seed))
        await self._submit(req)
        session.chunk, session.reset_done = None, True
        return req.compute_s

    async def _act(self, session: _Session, obs: dict, instruction: str) -> tuple[np.ndarray, float]:
        req = _Request("act", session.id, obs=obs, instruction=instruction)
        raw = await self._submit(req)
        return np.asarray(raw, dtype=np.float32), req.compute_s

    # ------------------------------------------------------------------ connections
    async def _handle(self, ws):
        session = _Session()
        try:
            if self.protocol == "openpi":
                await self._openpi(ws, session)
            else:
                await self._vla_eval(ws, session)
        except Exception as err:  # noqa: BLE001 - a closed connection ends the session, not the server
            from websockets.exceptions import ConnectionClosed

            if not isinstance(err, ConnectionClosed):
                logger.exception("session %s ended by an error", session.id)

    async def _openpi(self, ws, session: _Session):
        from websockets.exceptions import ConnectionClosed

        await ws.send(wire.pack_openpi(self.metadata))
        while True:
            try:
                frame = await ws.recv()
            except ConnectionClosed:
                return
            try:
                if isinstance(frame, str):
                    raise wire.WireFormatError("expected a binary msgpack observation, got a text frame")
                element = wire.unpack_openpi(frame)
                if wire.looks_vla_eval(element):
                    raise wire.WireFormatError("got a vla-eval message; this server speaks openpi "
                                               "(start it with --protocol vla-eval)")
                obs, instruction = wire.from_openpi(element)
                episode = element.get(wire.OPENPI_EPISODE_KEY) if isinstance(element, dict) else None
                reset_s = 0.0
                if isinstance(episode, dict):
                    reset_s = await self._reset(session, episode.get("task"), episode.get("seed"))
                elif not session.reset_done:
                    reset_s = await self._reset(session, {"instruction": instruction}, None)
                actions, compute_s = await self._act(session, obs, instruction)
                await ws.send(wire.pack_openpi({"actions": actions,
                                                "server_timing": {"infer_ms": 1000.0 * compute_s,
                                                                  "reset_ms": 1000.0 * reset_s}}))
            except ConnectionClosed:
                return
            except Exception as err:  # noqa: BLE001 - openpi's convention: an error is a text frame
                await ws.send(f"{type(err).__name__}: {err}\n" + "".join(traceback.format_exception(err)[-4:]))

    async def _vla_eval(self, ws, session: _Session):
        from websockets.exceptions import ConnectionClosed

        while True:
            try:
                frame = await ws.recv()
            except ConnectionClosed:
                return
            seq = 0
            try:
                msg = wire.unpack_message(frame)
                seq, kind, payload = msg["seq"], msg["type"], msg["payload"] or {}
                if kind == "hello":
                    await ws.send(wire.pack_message("hello", {
                        "protocol_version": wire.VLA_EVAL_PROTOCOL_VERSION, "model_server": self.name,
                        "capabilities": {}, **self.metadata}, seq))
                elif kind == "episode_start":
                    task = dict(payload.get("task") or {})
                    await self._reset(session, task.get("v2w_task") or task, task.get("v2w_seed"))
                elif kind == "observation":
                    obs, instruction = wire.from_vla_eval(payload)
                    t = time.perf_counter()
                    if not session.reset_done:
                        await self._reset(session, {"instruction": instruction}, None)
                    compute_s = 0.0
                    if session.chunk is None or not len(session.chunk):
                        raw, compute_s = await self._act(session, obs, instruction)
                        dim = raw.shape[-1] if raw.ndim else 1
                        session.chunk = as_chunk(raw, dim, who=f"policy {self.name!r}")
                    action, session.chunk = session.chunk[0], session.chunk[1:]
                    await ws.send(wire.pack_message("action", {
                        "actions": action, "server_timing": {"infer_ms": 1000.0 * compute_s,
                                                             "total_ms": 1000.0 * (time.perf_counter() - t)}}, seq))
                elif kind == "episode_end":
                    session.chunk = None
            except ConnectionClosed:
                return
            except Exception as err:  # noqa: BLE001 - vla-eval's convention: an error message, connection kept
                await ws.send(wire.pack_message("error", {"error": f"{type(err).__name__}: {err}"}, seq))
