"""Policy protocol, registry and built-in wrappers.

    >>> import v2w_policies
    >>> policy = v2w_policies.make("random", action_dim=7, chunk_size=4, seed=0)
"""

from v2w_policies.base import Policy, as_chunk
from v2w_policies.registry import available, make, register

__all__ = ["Policy", "as_chunk", "available", "make", "register"]
