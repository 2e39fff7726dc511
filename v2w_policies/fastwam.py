"""``fastwam``: the student WAM trained on real demonstrations only (the paper's baseline)."""

from __future__ import annotations


def make_fastwam_policy(checkpoint: str | None = None, device: str = "cpu", **kw):
    """Load a ``v2w train student --variant fastwam`` checkpoint folder."""
    from v2w_policies.vid2wam import WAMPolicy

    return WAMPolicy(checkpoint, device=device, expect_variant="fastwam", **kw)
