"""``remote``: a policy served elsewhere, reached over a WebSocket (openpi's or vla-eval's wire format).

    v2w serve --policy random --policy-arg action_dim=7 --port 8000 &
    v2w eval smoke --policy remote --policy-arg url=ws://localhost:8000 --policy-arg protocol=openpi

Any openpi ``serve_policy.py`` server, any vla-eval model server and ``v2w serve`` can
be scored this way. Our observations go out in the server's format
(:mod:`v2w_policies.wire`) and its replies come back as action chunks, which the
harness checks (shape, NaN, range) as any policy's.

Failures have names (all :class:`RemoteError`):

- :class:`RemoteConnectionError`: the server is unreachable (after ``connect_retries``
  tries, ``connect_timeout`` each) or closed the connection. A connection that drops
  mid-episode makes the harness re-run the whole episode on a new connection (the
  half-played episode is never recorded); an episode that still cannot finish is
  recorded as a ``remote`` error, which success rates leave out (as simulator crashes)
  and ``--retry-errors`` re-runs.
- :class:`RemoteTimeoutError`: no reply within ``timeout`` seconds (a policy error: too slow).
- :class:`RemoteProtocolError`: the server speaks the other wire format, or neither.
- :class:`RemoteServerError`: the server answered with an error message.
"""

from __future__ import annotations

import time

import numpy as np

from v2w_policies import wire


def _legacy_kwargs() -> dict:
    # websockets >= 17 wants a connection held outside a `with` block to say so.
    import inspect

    from websockets.sync.client import connect

    return {"legacy": True} if "legacy" in inspect.signature(connect).parameters else {}


_LEGACY = _legacy_kwargs()


class RemoteError(RuntimeError):
    """A remote policy failed; ``error_type`` is the kind the harness records it under."""

    error_type = "policy"
    restart_episode = False


class RemoteConnectionError(RemoteError):
    error_type = "remote"
    restart_episode = True


class RemoteTimeoutError(RemoteError):
    pass


class RemoteProtocolError(RemoteError, ValueError):
    pass


class RemoteServerError(RemoteError):
    pass


class RemotePolicy:
    """A policy behind a WebSocket.

    Args:
        url (`str`): ``ws://HOST:PORT`` (``HOST:PORT`` is accepted too).
        protocol (`str`, defaults to `"openpi"`): ``"openpi"`` or ``"vla-eval"``.
        connect_timeout (`float`, defaults to `10.0`): seconds for each connection attempt
            (and for openpi's metadata / vla-eval's hello reply).
        connect_retries (`int`, defaults to `3`): connection attempts before
            :class:`RemoteConnectionError`.
        timeout (`float`, defaults to `60.0`): seconds to wait for one action reply.
        episode_retries (`int`, defaults to `2`): times the harness re-runs an episode whose
            connection dropped.
    """

    def __init__(self, url: str, protocol: str = "openpi", connect_timeout: float = 10.0, connect_retries: int = 3,
                 timeout: float = 60.0, episode_retries: int = 2):
        from v2w_envs.protocol import choose

        choose("protocol", protocol, wire.PROTOCOLS)
        url = str(url)
        if not url.startswith(("ws://", "wss://")):
            if "://" in url:
                raise ValueError(f"url must start with ws:// or wss://, got {url!r}")
            url = "ws://" + url
        for name, value in (("connect_timeout", connect_timeout), ("timeout", timeout)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
        for name, value in (("connect_retries", connect_retries), ("episode_retries", episode_retries)):
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "connect_retries" else 0):
                raise ValueError(f"{name} must be an integer >= {1 if name == 'connect_retries' else 0}, got {value!r}")
        self.url, self.protocol = url, protocol
        self.connect_timeout, self.connect_retries = float(connect_timeout), connect_retries
        self.timeout, self.episode_retries = float(timeout), episode_retries
        self.server_info: dict = {}
        self.last_timing: dict = {}
        self._ws = None
        self._seq = 0
        self._seed: int | None = None
        self._episode: dict | None = None  # openpi: sent with the episode's first observation
        self._in_episode = False
        self._connect()  # an unreachable or foreign server is named before any episode runs

    # ------------------------------------------------------------------ connection
    def _connect(self) -> None:
        from websockets.sync.client import connect

        self.close()
        last = None
        for attempt in range(self.connect_retries):
            try:
                ws = connect(self.url, open_timeout=self.connect_timeout, compression=None, max_size=None,
                             close_timeout=1, **_LEGACY)
                break
            except (OSError, TimeoutError) as err:
                last = err
            except Exception as err:  # noqa: BLE001 - websockets' handshake errors (InvalidURI, InvalidStatus)
                if type(err).__name__ == "InvalidURI":
                    raise ValueError(f"url {self.url!r} is not a WebSocket URL: {err}") from None
                last = err
            if attempt + 1 < self.connect_retries:
                time.sleep(min(0.5 * 2 ** attempt, 5.0))
        else:
            raise RemoteConnectionError(
                f"cannot reach the policy server at {self.url} after {self.connect_retries} tries "
                f"(connect_timeout={self.connect_timeout:g} s): {type(last).__name__}: {last}")
        self._ws = ws
        try:
            self.server_info = self._handshake()
        except BaseException:
            self.close()
            raise

    def _handshake(self) -> dict:
        if self.protocol == "openpi":
            try:
                frame = self._ws.recv(timeout=self.connect_timeout)
            except TimeoutError:
                if self._probe_vla_eval():
                    raise RemoteProtocolError(f"{self.url} speaks vla-eval's protocol, not openpi's: "
                                              "use --policy-arg protocol=vla-eval") from None
                raise RemoteProtocolError(f"{self.url} sent no openpi metadata within {self.connect_timeout:g} s "
                                          "(an openpi server sends it on connect)") from None
            except Exception as err:  # noqa: BLE001 - closed during the handshake
                raise RemoteConnectionError(f"{self.url} closed the connection during the handshake: {err}") from None
            if isinstance(frame, str):
                raise RemoteServerError(f"{self.url} sent an error instead of openpi metadata: {frame.strip()[:500]}")
            meta = wire.unpack_openpi(frame)
            if wire.looks_vla_eval(meta) or not isinstance(meta, dict):
                what = "a vla-eval message" if wire.looks_vla_eval(meta) else f"a {type(meta).__name__}"
                raise RemoteProtocolError(f"{self.url} does not speak openpi's protocol (its first frame is {what}): "
                                          "use --policy-arg protocol=vla-eval")
            return {(k.decode() if isinstance(k, bytes) else str(k)): v for k, v in meta.items()}
        self._send_message("hello", {"protocol_version": wire.VLA_EVAL_PROTOCOL_VERSION, "client": "vid2wam"})
        frame = self._recv(self.connect_timeout, during="the hello handshake")
        if not isinstance(frame, str):
            try:
                decoded = wire.unpack_openpi(frame)
            except wire.WireFormatError:
                decoded = None
            if decoded is not None and not wire.looks_vla_eval(decoded):
                raise RemoteProtocolError(f"{self.url} speaks openpi's protocol (it sent openpi metadata on connect), "
                                          "not vla-eval's: use --policy-arg protocol=openpi")
        msg = self._decode_message(frame)
        if msg["type"] != "hello":
            raise RemoteProtocolError(f"{self.url} answered the hello with a {msg['type']!r} message")
        return dict(msg["payload"] or {})

    def _probe_vla_eval(self) -> bool:
        try:
            self._ws.send(wire.pack_message("hello", {"protocol_version": wire.VLA_EVAL_PROTOCOL_VERSION}))
            return wire.looks_vla_eval(wire.unpack_message(self._ws.recv(timeout=self.connect_timeout)))
        except Exception:  # noqa: BLE001 - only a probe
            return False

    def close(self) -> None:
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:  # noqa: BLE001 - already closed
                pass
        self._ws = None
        self._in_episode = False

    # ------------------------------------------------------------------ frames
    def _send(self, data) -> None:
        from websockets.exceptions import ConnectionClosed

        if self._ws is None:
            self._connect()
        try:
            self._ws.send(data)
        except ConnectionClosed as err:
            self.close()
            raise RemoteConnectionError(f"{self.url} closed the connection: {err}") from None

    def _recv(self, timeout: float, during: str = "an action reply"):
        from websockets.exceptions import ConnectionClosed

        try:
            return self._ws.recv(timeout=timeout)
        except TimeoutError:
            self.close()  # a late reply would be read as the next one: start over on a new connection
            raise RemoteTimeoutError(f"{self.url} did not answer within {timeout:g} s ({during}; "
                                     "raise it with --policy-arg timeout=SECONDS)") from None
        except ConnectionClosed as err:
            self.close()
            raise RemoteConnectionError(f"{self.url} closed the connection while this client waited for "
                                        f"{during}: {err}") from None

    def _send_message(self, kind: str, payload: dict) -> int:
        self._seq += 1
        self._send(wire.pack_message(kind, payload, self._seq))
        return self._seq

    def _decode_message(self, frame) -> dict:
        try:
            return wire.unpack_message(frame)
        except wire.WireFormatError as err:
            raise RemoteProtocolError(f"{self.url}: {err}") from None

    # ------------------------------------------------------------------ the policy protocol
    def seed(self, seed: int) -> None:
        self._seed = int(seed)

    def reset(self, task) -> None:
        if self._ws is None:
            self._connect()
        fields = wire.task_payload(task)
        if self.protocol == "openpi":
            self._episode = {"task": fields, "seed": self._seed}
            return
        if self._in_episode:
            self._send_message("episode_end", {})
        info = {"name": fields.get("instruction", ""), "suite": fields.get("suite", ""),
                "task_id": fields.get("task_id", -1), "v2w_task": fields, "v2w_seed": self._seed}
        self._send_message("episode_start", {"task": info})
        self._in_episode = True

    def act(self, obs: dict, instruction: str) -> np.ndarray:
        if self._ws is None:
            raise RemoteConnectionError(f"no connection to {self.url} (it closed earlier in this episode)")
        if self.protocol == "openpi":
            element = wire.to_openpi(obs, instruction)
            if self._episode is not None and self.server_info.get("server") == "vid2wam":
                element[wire.OPENPI_EPISODE_KEY] = self._episode
            self._episode = None
            data = wire.pack_openpi(element)  # reads (renders) the images: before the round trip starts
            t0 = time.perf_counter()
            self._send(data)
            frame = self._recv(self.timeout)
            if isinstance(frame, str):
                raise RemoteServerError(f"{self.url} answered with an error: {frame.strip()[-1000:]}")
            reply = wire.unpack_openpi(frame)
            if wire.looks_vla_eval(reply):
                raise RemoteProtocolError(f"{self.url} answered with a vla-eval message: use protocol=vla-eval")
        else:
            payload = wire.to_vla_eval(obs, instruction)
            t0 = time.perf_counter()
            seq = self._send_message("observation", payload)
            msg = self._decode_message(self._recv(self.timeout))
            if msg["type"] == "error":
                raise RemoteServerError(f"{self.url} answered with an error: {msg['payload']}")
            if msg["type"] != "action":
                raise RemoteProtocolError(f"{self.url} answered an observation with a {msg['type']!r} message")
            if msg["seq"] != seq:
                raise RemoteProtocolError(f"{self.url} answered observation {seq} with the reply to {msg['seq']}")
            reply = msg["payload"]
        if not isinstance(reply, dict) or "actions" not in {str(k) for k in reply}:
            keys = sorted(str(k) for k in reply) if isinstance(reply, dict) else type(reply).__name__
            raise RemoteProtocolError(f"{self.url} replied without 'actions' (got {keys})")
        actions = reply.get("actions", reply.get(b"actions"))
        timing = reply.get("server_timing") or {}
        server_ms = timing.get("infer_ms") if isinstance(timing, dict) else None
        self.last_timing = {"round_trip_s": time.perf_counter() - t0,
                            "server_s": None if server_ms is None else float(server_ms) / 1000.0}
        return np.asarray(actions, dtype=np.float32)
