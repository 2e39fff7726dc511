"""The top floor: every entry point of vid2wam.

The ``v2w`` command (:mod:`v2w_cli.main`) and its subcommands, one module per
command group (``eval``/``results``, ``leaderboard``, ``data``, ``plus``,
``train``/``distill``, ``quickstart``), the quickstart's pipeline config and the
study configs (``studies/``). Nothing below this package imports it: the
libraries take plain values, and only these modules know about argparse.
"""
