"""The policy protocol (:mod:`v2w_envs.chunks`), under the policies' own name."""

from v2w_envs.chunks import Policy, as_chunk

__all__ = ["Policy", "as_chunk"]
