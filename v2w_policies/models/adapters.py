"""Source-aware residual adapters (paper Eq. 2).

``Ada_d(x) = x + alpha * W_up(GELU(W_down(LN(x))))`` with ``W_up`` zero-initialised,
so every adapter is the identity at the start of training and the shared action
backbone stays the default path. One adapter per source (real / pseudo) and per
position (before / after the shared action backbone); deployment keeps only the
real one.
"""

from __future__ import annotations

import torch
from torch import nn

SOURCES = ("real", "pseudo")


def check_source(source: str) -> str:
    if source not in SOURCES:
        raise ValueError(f"unknown data source {source!r}; valid sources: {', '.join(SOURCES)}")
    return source


class ResidualAdapter(nn.Module):
    def __init__(self, dim: int, bottleneck: int = 128, alpha: float = 1.0, dropout: float = 0.0):
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.down = nn.Linear(dim, bottleneck)
        self.act = nn.GELU()
        self.dropout = nn.Dropout(dropout)
        self.up = nn.Linear(bottleneck, dim)
        self.alpha = alpha
        # Zero init: the adapter starts as the identity (paper, Sec. 3.2).
        nn.init.zeros_(self.up.weight)
        nn.init.zeros_(self.up.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.alpha * self.up(self.dropout(self.act(self.down(self.norm(x)))))


class SourceAdapters(nn.Module):
    """One adapter per source; ``forward(x, source)`` routes to the right one."""

    def __init__(self, dim: int, bottleneck: int = 128, alpha: float = 1.0, dropout: float = 0.0):
        super().__init__()
        self.real = ResidualAdapter(dim, bottleneck, alpha, dropout)
        self.pseudo = ResidualAdapter(dim, bottleneck, alpha, dropout)

    def forward(self, x: torch.Tensor, source: str) -> torch.Tensor:
        return getattr(self, check_source(source))(x)
