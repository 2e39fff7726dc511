"""LIBERO-Plus: LIBERO tasks under seven procedurally generated perturbation factors.

One module per factor (:mod:`camera`, :mod:`robot`, :mod:`language`, :mod:`light`,
:mod:`background`, :mod:`noise`, :mod:`layout`), the stored variant catalog
(:mod:`catalog`), the env (:mod:`env`) and the ``v2w plus`` commands (:mod:`cli`).
Nothing here imports a simulator at package import time.
"""

from v2w_envs.liberoplus.catalog import FACTORS

__all__ = ["FACTORS"]
