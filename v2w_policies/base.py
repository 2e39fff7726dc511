"""The policy protocol (:mod:`v2w_envs.chunks`), under the policies' own name."""

from v2w_envs.chunks import BatchPolicy, Policy, act_each, as_chunk

__all__ = ["BatchPolicy", "Policy", "act_each", "as_chunk"]
