"""Meta-World envs (``Vid2WAM/MetaWorldLowData-v0``, ``Vid2WAM/MetaWorldNovel-v0``).

Importing this package does not import Meta-World or MuJoCo; ``tasks`` is pure data
and ``env`` imports the simulator only at the first ``reset``.
"""
