"""Scripted LIBERO experts (privileged state, closed loop) for all 40 tasks.

Imports are light: the simulator is only touched once an expert is bound to an env.
"""

from v2w_envs.experts.libero.expert import LiberoExpert

__all__ = ["LiberoExpert"]
