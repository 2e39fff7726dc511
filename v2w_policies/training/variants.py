"""The student variants (paper Table "ablation implementation"), listed once: ``v2w train student
--variant``, ``v2w plan --variant``, the pipeline and the memory plan read this table. Torch-free.

``pseudo``: the variant trains on the distillation buffer at all.
"""

from __future__ import annotations

VARIANTS = {
    "vid2wam": dict(use_adapters=True, num_action_experts=1, pseudo=True, pseudo_action=True, pseudo_video=True),
    "no-adapter": dict(use_adapters=False, num_action_experts=1, pseudo=True, pseudo_action=True, pseudo_video=True),
    "dual-action-dit": dict(
        use_adapters=False, num_action_experts=2, pseudo=True, pseudo_action=True, pseudo_video=True
    ),
    "pseudo-action-only": dict(
        use_adapters=True, num_action_experts=1, pseudo=True, pseudo_action=True, pseudo_video=False
    ),
    "future-latent-only": dict(
        use_adapters=True, num_action_experts=1, pseudo=True, pseudo_action=False, pseudo_video=True
    ),
    "fastwam": dict(use_adapters=False, num_action_experts=1, pseudo=False, pseudo_action=False, pseudo_video=False),
}


def check_variant(variant: str) -> dict:
    if variant not in VARIANTS:
        raise ValueError(f"unknown student variant {variant!r}; valid variants: {', '.join(VARIANTS)}")
    return VARIANTS[variant]
