"""``v2w serve``: one registered policy behind a WebSocket, in openpi's or vla-eval's wire format.

Usage::

    v2w serve --policy random --policy-arg action_dim=7 --port 8000       # openpi-client can drive it
    v2w serve --policy fastwam --checkpoint ck.pt --protocol vla-eval --max-batch-size 8
    v2w eval smoke --policy remote --policy-arg url=ws://localhost:8000   # score it from elsewhere
"""

from __future__ import annotations

import sys


def add_commands(subparsers) -> None:
    from v2w_policies import registry
    from v2w_policies.serve import DEFAULT_PORT
    from v2w_policies.wire import PROTOCOLS

    p = subparsers.add_parser(
        "serve", help="serve a registered policy over a WebSocket (openpi's or vla-eval's wire format)",
        description="Serve one policy so that openpi-client, vla-eval or `v2w eval --policy remote` can score it "
                    "from another process or machine. Errors go back as messages; the connection stays open.")
    p.add_argument("--policy", required=True,
                   help=f"registered policy name: {', '.join(n for n in registry.available() if n != 'remote')}, "
                        "or one a --plugin registers")
    p.add_argument("--checkpoint", help="checkpoint file or directory")
    p.add_argument("--policy-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="keyword argument for the policy factory (repeatable; values parsed as YAML)")
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import this module (dotted name or .py path) first, e.g. to register a policy (repeatable)")
    p.add_argument("--protocol", default="openpi", choices=PROTOCOLS, help="wire format (default openpi)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; 0.0.0.0 for all)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0 picks a free one)")
    p.add_argument("--max-batch-size", type=int, default=1,
                   help="most concurrent observations per policy call (default 1: no batching)")
    p.add_argument("--max-wait-ms", type=float, default=5.0,
                   help="how long a batch's first observation waits for more (default 5 ms)")
    p.add_argument("--action-dim", type=int, default=None,
                   help="action size for clients that send no task (plain openpi clients; default 7, LIBERO's)")
    p.set_defaults(func=_cmd_serve)


def _cmd_serve(args) -> int:
    import logging
    from pathlib import Path

    from suites.plugins import import_plugin, parse_policy_args, resolve_plugin
    from v2w_policies import registry
    from v2w_policies.serve import PolicyServer

    if args.policy == "remote":
        raise ValueError("--policy remote forwards to another server; serve the policy itself instead")
    for plugin in args.plugin:
        import_plugin(resolve_plugin(plugin))
    kwargs = parse_policy_args(args.policy_arg)
    if args.checkpoint:
        if not Path(args.checkpoint).exists():
            raise FileNotFoundError(f"checkpoint {args.checkpoint!r} does not exist")
        kwargs["checkpoint"] = args.checkpoint
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be 0-65535, got {args.port}")
    policy = registry.make(args.policy, **kwargs)
    server = PolicyServer(policy, protocol=args.protocol, host=args.host, port=args.port,
                          max_batch_size=args.max_batch_size, max_wait_ms=args.max_wait_ms,
                          action_dim=args.action_dim, name=args.policy,
                          metadata={"checkpoint": args.checkpoint or ""})
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(levelname)s %(name)s: %(message)s")

    def ready(port: int) -> None:
        print(f"v2w serve: {args.policy} ({args.protocol} protocol) on ws://{args.host}:{port}", flush=True)

    try:
        server.serve_forever(ready)
    except OSError as err:
        print(f"v2w serve: error: cannot listen on {args.host}:{args.port}: {err}", file=sys.stderr)
        return 2
    return 0
