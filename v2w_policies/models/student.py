"""The student World Action Model: a Fast-WAM-style mixture of transformers.

Two experts with the same depth, number of heads and head dimension share one
joint attention per layer:

* the **video expert** (Wan-style DiT block: adaLN self-attention, text
  cross-attention, FFN) over patchified VAE latents ``[first frame, future...]``;
* the **action expert** (Fast-WAM's ActionDiT: same block, narrower hidden size) over the
  action chunk tokens, with 1D RoPE and one timestep per sample.

Positions: 3D RoPE on the video q/k exactly as diffusers' Wan (so Wan2.2-TI2V weights
compute Wan's function, ``tests/test_models_equivalence.py``), 1D RoPE on the action q/k
as Fast-WAM. Proprio ``e_0`` is projected to the text width and appended to the text
context of both experts, as Fast-WAM feeds it.

Attention mask (see :func:`joint_attention_mask`): video queries see video
keys; action queries see action keys and the *first-frame* video keys only.
First-frame video queries see only first-frame keys, so the first-frame K/V a
deployed policy caches from one pass over the current frame are exactly the ones
the action tokens saw in training (if they attended to the noisy future they
would differ at deployment, where no future exists).

Both streams are trained with flow matching, ``y_t = (1-t) y + t eps`` and
target ``eps - y``, with the time shift ``s t / (1 + (s-1) t)`` (s = 5).
Source-aware residual adapters wrap the action backbone (``use_adapters``);
``num_action_experts=2`` is the paper's *Dual Action DiT* ablation.
"""

from __future__ import annotations

import math
import os

import torch
import torch.nn.functional as F
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.modeling_utils import ModelMixin
from torch import nn

from v2w_policies.models.adapters import SourceAdapters, check_source


# ----------------------------------------------------------------------------- helpers
def shift_timesteps(t: torch.Tensor, shift: float) -> torch.Tensor:
    """Flow-matching time shift ``s t / (1 + (s - 1) t)``; s > 1 pushes samples to high noise."""
    return shift * t / (1.0 + (shift - 1.0) * t)


LOSS_WEIGHTINGS = ("fastwam", "uniform")


def fastwam_timestep_weight(t: torch.Tensor, shift: float, num_train_timesteps: int = 1000) -> torch.Tensor:
    """Fast-WAM's per-sample flow-matching loss weight at flow time ``t`` in [0, 1].

    A bell ``exp(-2 (t - 1/2)^2)`` minus its minimum over the shifted training grid, divided by
    its mean over that grid: about 0 at t = 0 and t = 1, mean 1 under the training distribution
    of t (the same construction as Fast-WAM's ``training_weight``).
    """
    u = torch.linspace(1.0, 0.0, num_train_timesteps + 1, dtype=torch.float64)[:-1]
    grid = torch.exp(-2.0 * (shift_timesteps(u, shift) - 0.5) ** 2)
    y_min = grid.min()
    norm = (grid - y_min).mean()
    y = torch.exp(-2.0 * (t.double() - 0.5) ** 2)
    return ((y - y_min) / (norm + 1e-10)).to(t.dtype)


def sinusoidal(x: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal features of ``x`` (any shape) -> ``x.shape + (dim,)``."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=x.device, dtype=torch.float32) / half)
    args = x.float()[..., None] * freqs
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = F.pad(emb, (0, 1))
    return emb


ROPE_THETA = 10000.0  # Wan (diffusers ``WanRotaryPosEmbed``) and Fast-WAM (``precompute_freqs_cis``)


def rope_angles(dim: int, positions: torch.Tensor, theta: float = ROPE_THETA) -> torch.Tensor:
    """Rotary angles ``(len(positions), dim // 2)``: one frequency per (even, odd) channel pair."""
    inv_freq = 1.0 / theta ** (torch.arange(0, dim, 2, dtype=torch.float64, device=positions.device)[: dim // 2] / dim)
    return positions.double()[:, None] * inv_freq


def video_rope(grid: tuple[int, int, int], head_dim: int, device=None):
    """3D RoPE of the video tokens, laid out as diffusers' Wan does it.

    The head dimension is split (frame, row, col) into ``head_dim - 4 (head_dim // 6)``,
    ``2 (head_dim // 6)``, ``2 (head_dim // 6)`` channels (44/42/42 for 128), each rotated by
    its own 1D RoPE over the token's frame / row / column index. Returns ``(cos, sin)``, each
    ``(f*h*w, head_dim // 2)`` float32, tokens in (frame, row, col) order.
    """
    f, h, w = grid
    hw_dim = 2 * (head_dim // 6)
    t_dim = head_dim - 2 * hw_dim
    ff, hh, ww = torch.meshgrid(
        torch.arange(f, device=device), torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij"
    )
    ang = torch.cat([rope_angles(t_dim, ff.flatten()), rope_angles(hw_dim, hh.flatten()),
                     rope_angles(hw_dim, ww.flatten())], dim=-1)
    return ang.cos().float(), ang.sin().float()


def action_rope(n: int, head_dim: int, device=None):
    """1D RoPE over the whole head dimension for ``n`` action tokens (Fast-WAM's ActionDiT)."""
    ang = rope_angles(head_dim, torch.arange(n, device=device))
    return ang.cos().float(), ang.sin().float()


def apply_rope(x: torch.Tensor, rope) -> torch.Tensor:
    """Rotate ``x (B, heads, N, head_dim)`` by ``rope = (cos, sin)`` of shape ``(N, head_dim // 2)``.

    Channels ``(2i, 2i+1)`` form one complex pair (the interleaved convention of Wan and Fast-WAM).
    """
    cos, sin = rope
    x1, x2 = x.float().unflatten(-1, (-1, 2)).unbind(-1)
    out = torch.stack([x1 * cos - x2 * sin, x1 * sin + x2 * cos], dim=-1).flatten(-2)
    return out.type_as(x)


def joint_attention_mask(
    n_first: int, n_future: int, n_action: int, first_frame_causal: bool = True, device=None
) -> torch.Tensor:
    """Boolean ``(N, N)`` mask over tokens ordered ``[first-frame video, future video, action]``.

    ``mask[q, k]`` is True when query ``q`` may attend to key ``k``.
    """
    nv = n_first + n_future
    n = nv + n_action
    m = torch.zeros(n, n, dtype=torch.bool, device=device)
    m[:nv, :nv] = True  # video -> video
    if first_frame_causal:
        m[:n_first, n_first:nv] = False  # first frame -> first frame only (cache-consistent)
    m[nv:, nv:] = True  # action -> action
    m[nv:, :n_first] = True  # action -> first-frame video
    return m


class RMSNorm(nn.Module):
    def __init__(self, dim: int, eps: float = 1e-6):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(dim))

    def forward(self, x):
        return x * torch.rsqrt(x.float().pow(2).mean(-1, keepdim=True) + self.eps).to(x.dtype) * self.weight


class GELUProj(nn.Module):
    def __init__(self, dim_in, dim_out):
        super().__init__()
        self.proj = nn.Linear(dim_in, dim_out)

    def forward(self, x):
        return F.gelu(self.proj(x), approximate="tanh")


class FeedForward(nn.Module):
    # Parameter names follow diffusers' FeedForward (``net.0.proj``, ``net.2``) so Wan weights map by name.
    def __init__(self, dim, ffn_dim):
        super().__init__()
        self.net = nn.ModuleList([GELUProj(dim, ffn_dim), nn.Identity(), nn.Linear(ffn_dim, dim)])

    def forward(self, x):
        for layer in self.net:
            x = layer(x)
        return x


class Projections(nn.Module):
    """q/k/v/out projections of one expert into the shared ``heads * head_dim`` attention space."""

    def __init__(self, dim, inner, kv_dim=None, eps=1e-6):
        super().__init__()
        kv_dim = kv_dim or dim
        self.to_q = nn.Linear(dim, inner)
        self.to_k = nn.Linear(kv_dim, inner)
        self.to_v = nn.Linear(kv_dim, inner)
        self.to_out = nn.ModuleList([nn.Linear(inner, dim)])
        self.norm_q = RMSNorm(inner, eps)
        self.norm_k = RMSNorm(inner, eps)


class ExpertBlock(nn.Module):
    """One expert's half of a mixture-of-transformers layer (Wan block layout)."""

    def __init__(self, dim, ffn_dim, inner, eps=1e-6):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=eps, elementwise_affine=False)
        self.attn1 = Projections(dim, inner, eps=eps)
        self.norm2 = nn.LayerNorm(dim, eps=eps, elementwise_affine=True)
        self.attn2 = Projections(dim, inner, eps=eps)
        self.norm3 = nn.LayerNorm(dim, eps=eps, elementwise_affine=False)
        self.ffn = FeedForward(dim, ffn_dim)
        self.scale_shift_table = nn.Parameter(torch.randn(1, 6, dim) / dim**0.5)

    def modulation(self, mod: torch.Tensor):
        # mod: (B, N, 6, dim) per-token timestep projection
        return (self.scale_shift_table.unsqueeze(0) + mod).unbind(2)


class Embedder(nn.Module):
    """Timestep and text embedding of one expert (Wan ``condition_embedder`` layout)."""

    def __init__(self, dim, text_dim, freq_dim):
        super().__init__()
        self.freq_dim = freq_dim
        self.time_embedder = nn.Sequential(nn.Linear(freq_dim, dim), nn.SiLU(), nn.Linear(dim, dim))
        self.time_proj = nn.Sequential(nn.SiLU(), nn.Linear(dim, 6 * dim))
        self.text_embedder = nn.Sequential(nn.Linear(text_dim, dim), nn.GELU(approximate="tanh"), nn.Linear(dim, dim))

    def time(self, t: torch.Tensor):
        """t: (B, K) in [0, 1] -> temb (B, K, dim), proj (B, K, 6, dim)."""
        temb = self.time_embedder(sinusoidal(t * 1000.0, self.freq_dim).to(self.time_embedder[0].weight.dtype))
        return temb, self.time_proj(temb).unflatten(-1, (6, -1))


class ActionStream(nn.Module):
    """Everything that belongs to one action expert (two of them in Dual Action DiT).

    Fast-WAM's ActionDiT layout: a linear action encoder, Wan-style blocks, a plain linear head.
    """

    def __init__(self, cfg):
        super().__init__()
        d, inner = cfg["action_hidden_dim"], cfg["num_heads"] * cfg["head_dim"]
        self.action_in = nn.Linear(cfg["action_dim"], d)
        self.embedder = Embedder(d, cfg["text_dim"], cfg["freq_dim"])
        self.blocks = nn.ModuleList([ExpertBlock(d, cfg["action_ffn_dim"], inner) for _ in range(cfg["num_layers"])])
        self.head = nn.Linear(d, cfg["action_dim"])


class WAMTransformer(ModelMixin, ConfigMixin):
    """The student WAM. See the module docstring for the architecture.

    Args:
        latent_channels (`int`): channels of the student VAE latents.
        patch_size (`list[int]`, defaults to `[1, 2, 2]`): (frame, row, col) patch of the video expert.
        video_hidden_dim, video_ffn_dim, action_hidden_dim, action_ffn_dim (`int`): expert widths.
        num_layers, num_heads, head_dim (`int`): shared by both experts (joint attention).
        text_dim (`int`): width of the text encoder's embeddings.
        action_dim, state_dim (`int`): robot action / proprio sizes (taken from the data).
        chunk_size (`int`): action chunk length H.
        use_adapters (`bool`): source-aware residual adapters around the action backbone.
        num_action_experts (`int`): 1, or 2 for the Dual Action DiT ablation (expert 0 real, 1 pseudo).
    """

    _supports_gradient_checkpointing = True  # per layer (enable_gradient_checkpointing)

    @register_to_config
    def __init__(
        self,
        latent_channels: int = 48,
        patch_size: tuple = (1, 2, 2),
        video_hidden_dim: int = 3072,
        video_ffn_dim: int = 14336,
        action_hidden_dim: int = 1024,
        action_ffn_dim: int = 4096,
        num_layers: int = 30,
        num_heads: int = 24,
        head_dim: int = 128,
        text_dim: int = 4096,
        freq_dim: int = 256,
        action_dim: int = 7,
        state_dim: int = 8,
        chunk_size: int = 16,
        use_adapters: bool = True,
        adapter_bottleneck: int = 128,
        adapter_alpha: float = 1.0,
        num_action_experts: int = 1,
        first_frame_causal: bool = True,
        eps: float = 1e-6,
    ):
        super().__init__()
        self.gradient_checkpointing = False
        if num_action_experts not in (1, 2):
            raise ValueError(f"num_action_experts must be 1 or 2 (2 = Dual Action DiT), got {num_action_experts}")
        inner = num_heads * head_dim
        cfg = dict(self.config)
        p = tuple(patch_size)
        self.patch_embedding = nn.Conv3d(latent_channels, video_hidden_dim, kernel_size=p, stride=p)
        self.condition_embedder = Embedder(video_hidden_dim, text_dim, freq_dim)
        self.blocks = nn.ModuleList(
            [ExpertBlock(video_hidden_dim, video_ffn_dim, inner, eps) for _ in range(num_layers)]
        )
        self.norm_out = nn.LayerNorm(video_hidden_dim, elementwise_affine=False)
        self.scale_shift_table = nn.Parameter(torch.randn(1, 2, video_hidden_dim) / video_hidden_dim**0.5)
        self.proj_out = nn.Linear(video_hidden_dim, latent_channels * p[0] * p[1] * p[2])
        self.action_streams = nn.ModuleList([ActionStream(cfg) for _ in range(num_action_experts)])
        # Fast-WAM: proprio -> one extra text-context token, seen by both experts' cross-attention.
        self.proprio_encoder = nn.Linear(state_dim, text_dim)
        if use_adapters:
            self.adapter_in = SourceAdapters(action_hidden_dim, adapter_bottleneck, adapter_alpha)
            self.adapter_out = SourceAdapters(action_hidden_dim, adapter_bottleneck, adapter_alpha)
        # Normalisation statistics travel with the weights (set from the training split).
        self.register_buffer("action_mean", torch.zeros(action_dim))
        self.register_buffer("action_std", torch.ones(action_dim))
        self.register_buffer("state_mean", torch.zeros(state_dim))
        self.register_buffer("state_std", torch.ones(state_dim))

    # ------------------------------------------------------------------ pieces
    def _stream(self, source: str) -> ActionStream:
        check_source(source)
        return self.action_streams[1 if (source == "pseudo" and len(self.action_streams) == 2) else 0]

    def _heads(self, x):
        return x.unflatten(-1, (self.config.num_heads, self.config.head_dim)).transpose(1, 2)  # B, H, N, hd

    def _qkv(self, proj: Projections, x, rope):
        """Self-attention q/k/v: q/k RMSNorm across heads, then RoPE on q and k (as Wan and Fast-WAM)."""
        q = apply_rope(self._heads(proj.norm_q(proj.to_q(x))), rope)
        k = apply_rope(self._heads(proj.norm_k(proj.to_k(x))), rope)
        return q, k, self._heads(proj.to_v(x))

    def _cross(self, blk: ExpertBlock, x, text, text_mask):
        p = blk.attn2
        q = self._heads(p.norm_q(p.to_q(blk.norm2(x))))
        k, v = self._heads(p.norm_k(p.to_k(text))), self._heads(p.to_v(text))
        mask = None if text_mask is None else text_mask[:, None, None, :].bool()
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return x + p.to_out[0](o.transpose(1, 2).flatten(2))

    def _ffn(self, blk, x, c_shift, c_scale, c_gate):
        return x + blk.ffn(blk.norm3(x) * (1 + c_scale) + c_shift) * c_gate

    def _patchify(self, z):
        x = self.patch_embedding(z)  # B, D, f, h, w
        b, d, f, h, w = x.shape
        # No additive position embedding: positions enter attention through 3D RoPE, as in Wan.
        return x.flatten(2).transpose(1, 2), (f, h, w)

    def _unpatchify(self, x, grid, c):
        pt, ph, pw = self.config.patch_size
        f, h, w = grid
        b = x.shape[0]
        x = x.reshape(b, f, h, w, pt, ph, pw, c).permute(0, 7, 1, 4, 2, 5, 3, 6)
        return x.reshape(b, c, f * pt, h * ph, w * pw)

    def _video_tokens(self, video_latents, video_t, text, video_mask):
        """Embed the video stream. Returns tokens, per-token modulation, temb, text, key mask, n_first, grid, rope."""
        x, grid = self._patchify(video_latents)
        f, h, w = grid
        per_frame = h * w
        n_first = per_frame  # first latent frame (patch_size[0] == 1)
        emb = self.condition_embedder
        ts = torch.stack([torch.zeros_like(video_t), video_t], dim=1)  # clean first frame, noisy future
        temb, tproj = emb.time(ts)
        idx = torch.ones(x.shape[1], dtype=torch.long, device=x.device)
        idx[:n_first] = 0
        mod, tok_temb = tproj[:, idx], temb[:, idx]
        key_mask = None
        if video_mask is not None:  # temporal latent mask (B, f) -> per-token
            key_mask = video_mask.bool().repeat_interleave(per_frame * 1, dim=1)[:, : x.shape[1]]
        rope = video_rope(grid, self.config.head_dim, x.device)
        return x, mod, tok_temb, emb.text_embedder(text), key_mask, n_first, grid, rope

    def _context(self, text, text_mask, state):
        """Text context of both experts: the instruction tokens, then the proprio token (Fast-WAM)."""
        if state is None:
            return text, text_mask
        tok = self.proprio_encoder(state.to(text.dtype))[:, None]
        if text_mask is not None:
            text_mask = torch.cat([text_mask, torch.ones_like(text_mask[:, :1])], dim=1)
        return torch.cat([text, tok], dim=1), text_mask

    def _action_tokens(self, stream, noisy_actions, action_t, text, source):
        x = stream.action_in(noisy_actions)
        if self.config.use_adapters:
            x = self.adapter_in(x, source)
        _, tproj = stream.embedder.time(action_t[:, None])  # one timestep for the whole chunk (Fast-WAM)
        rope = action_rope(x.shape[1], self.config.head_dim, x.device)  # 1D RoPE, as Fast-WAM's ActionDiT
        return x, tproj, stream.embedder.text_embedder(text), rope

    def _action_head(self, stream, x, source):
        if self.config.use_adapters:
            x = self.adapter_out(x, source)
        return stream.head(x)

    # ------------------------------------------------------------------ forward
    def _joint_layer(self, i, stream, xv, xa, mod_v, mod_a, rope_v, rope_a, mask, txt_v, txt_a, text_mask):
        """Layer ``i`` of the mixture of transformers: joint self-attention over video (and action) tokens,
        then each expert's cross-attention and FFN. ``stream`` None: video only."""
        use_action, nv = stream is not None, xv.shape[1]
        vblk = self.blocks[i]
        v_shift, v_scale, v_gate, vc_shift, vc_scale, vc_gate = vblk.modulation(mod_v)
        qv, kv, vv = self._qkv(vblk.attn1, vblk.norm1(xv) * (1 + v_scale) + v_shift, rope_v)
        q, k, v = qv, kv, vv
        if use_action:
            ablk = stream.blocks[i]
            a_shift, a_scale, a_gate, ac_shift, ac_scale, ac_gate = ablk.modulation(mod_a)
            qa, ka, va = self._qkv(ablk.attn1, ablk.norm1(xa) * (1 + a_scale) + a_shift, rope_a)
            q, k, v = torch.cat([qv, qa], 2), torch.cat([kv, ka], 2), torch.cat([vv, va], 2)
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=mask).transpose(1, 2).flatten(2)
        xv = xv + vblk.attn1.to_out[0](o[:, :nv]) * v_gate
        xv = self._ffn(vblk, self._cross(vblk, xv, txt_v, text_mask), vc_shift, vc_scale, vc_gate)
        if use_action:
            xa = xa + ablk.attn1.to_out[0](o[:, nv:]) * a_gate
            xa = self._ffn(ablk, self._cross(ablk, xa, txt_a, text_mask), ac_shift, ac_scale, ac_gate)
        return xv, xa

    def forward(
        self,
        video_latents: torch.Tensor,
        video_t: torch.Tensor,
        noisy_actions: torch.Tensor | None,
        action_t: torch.Tensor | None,
        state: torch.Tensor | None,
        text: torch.Tensor,
        text_mask: torch.Tensor | None = None,
        video_mask: torch.Tensor | None = None,
        source: str = "real",
        predict_video: bool = True,
    ):
        """Joint (uncached) forward.

        Args:
            video_latents: ``(B, C, F, h, w)``, latent frame 0 clean (the current frame), the rest noisy futures.
            video_t, action_t: ``(B,)`` flow times in [0, 1] of the noisy futures / actions.
            noisy_actions: ``(B, H, A)`` noisy normalised action chunk, or None to skip the action stream
                (video tokens never attend to action tokens, so the video output is unchanged).
            state: ``(B, S)`` normalised proprio. text: ``(B, L, text_dim)``.
            video_mask: ``(B, F)`` temporal latent mask (1 = valid frame) used as a key-padding mask.
        Returns:
            ``(video_velocity (B, C, F-1, h, w) or None, action_velocity (B, H, A) or None)``.
        """
        # 1. Embeddings
        text, text_mask = self._context(text, text_mask, state)
        xv, mod_v, temb_v, txt_v, key_mask_v, n_first, grid, rope_v = self._video_tokens(
            video_latents, video_t, text, video_mask)
        nv = xv.shape[1]
        use_action = noisy_actions is not None
        if use_action:
            stream = self._stream(source)
            xa, mod_a, txt_a, rope_a = self._action_tokens(stream, noisy_actions, action_t, text, source)
            na = xa.shape[1]
        else:
            na = 0
        b = xv.shape[0]
        # 2. Joint attention mask (structure + key padding)
        mask = joint_attention_mask(n_first, nv - n_first, na, self.config.first_frame_causal, xv.device)
        mask = mask[None].expand(b, -1, -1).clone()
        if key_mask_v is not None:
            mask[:, :, :nv] &= key_mask_v[:, None, :]
        mask = mask[:, None]
        # 3. Blocks (each layer recomputed in backward under activation checkpointing)
        checkpointed = self.gradient_checkpointing and torch.is_grad_enabled()
        for i in range(len(self.blocks)):
            args = (i, stream if use_action else None, xv, xa if use_action else None, mod_v,
                    mod_a if use_action else None, rope_v, rope_a if use_action else None, mask, txt_v,
                    txt_a if use_action else None, text_mask)
            if checkpointed:
                xv, xa = torch.utils.checkpoint.checkpoint(self._joint_layer, *args, use_reentrant=False)
            else:
                xv, xa = self._joint_layer(*args)
        # 4. Heads
        video_out = None
        if predict_video and nv > n_first:
            shift, scale = (self.scale_shift_table.unsqueeze(0) + temb_v.unsqueeze(2)).unbind(2)
            out = self.proj_out(self.norm_out(xv) * (1 + scale) + shift)
            full = self._unpatchify(out, grid, self.config.latent_channels)
            video_out = full[:, :, self.config.patch_size[0] :]
        action_out = self._action_head(stream, xa, source) if use_action else None
        return video_out, action_out

    # ------------------------------------------------------------------ cached inference
    @torch.no_grad()
    def encode_context(self, first_latent: torch.Tensor, text: torch.Tensor, text_mask=None, state=None):
        """One pass of the video expert over the current frame; returns per-layer first-frame K/V."""
        b = first_latent.shape[0]
        text, text_mask = self._context(text, text_mask, state)
        t0 = torch.zeros(b, device=first_latent.device, dtype=first_latent.dtype)
        xv, mod_v, _, txt_v, _, n_first, _, rope_v = self._video_tokens(first_latent, t0, text, None)
        cache = []
        for vblk in self.blocks:
            v_shift, v_scale, v_gate, vc_shift, vc_scale, vc_gate = vblk.modulation(mod_v)
            q, k, v = self._qkv(vblk.attn1, vblk.norm1(xv) * (1 + v_scale) + v_shift, rope_v)
            cache.append((k, v))
            o = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).flatten(2)
            xv = xv + vblk.attn1.to_out[0](o) * v_gate
            xv = self._ffn(vblk, self._cross(vblk, xv, txt_v, text_mask), vc_shift, vc_scale, vc_gate)
        return cache

    def action_velocity_cached(self, cache, noisy_actions, action_t, state, text, text_mask=None, source="real"):
        """Action-expert pass against cached first-frame K/V (no video tokens recomputed)."""
        stream = self._stream(source)
        text, text_mask = self._context(text, text_mask, state)
        xa, mod_a, txt_a, rope_a = self._action_tokens(stream, noisy_actions, action_t, text, source)
        for (kv, vv), ablk in zip(cache, stream.blocks):
            a_shift, a_scale, a_gate, ac_shift, ac_scale, ac_gate = ablk.modulation(mod_a)
            qa, ka, va = self._qkv(ablk.attn1, ablk.norm1(xa) * (1 + a_scale) + a_shift, rope_a)
            o = F.scaled_dot_product_attention(qa, torch.cat([kv, ka], 2), torch.cat([vv, va], 2))
            xa = xa + ablk.attn1.to_out[0](o.transpose(1, 2).flatten(2)) * a_gate
            xa = self._ffn(ablk, self._cross(ablk, xa, txt_a, text_mask), ac_shift, ac_scale, ac_gate)
        return self._action_head(stream, xa, source)

    @torch.no_grad()
    def sample_actions(
        self, first_latent, state, text, text_mask=None, num_steps: int = 10, shift: float = 5.0,
        generator=None, use_cache: bool = True, noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Denoise a normalised action chunk ``(B, H, A)`` from noise (Euler, shifted schedule).

        Deployment path: always the real source (only the real adapter / real action expert).
        ``noise`` (B, H, A) replaces the draw from ``generator`` (a batch whose rows have their own generators).
        """
        b = first_latent.shape[0]
        if noise is None:
            # Noise drawn on the CPU generator, then moved: same samples on every device.
            noise = torch.randn(b, self.config.chunk_size, self.config.action_dim, generator=generator)
        y = noise.to(first_latent.device, first_latent.dtype)
        ts = shift_timesteps(torch.linspace(1.0, 0.0, num_steps + 1, device=y.device), shift)
        cache = self.encode_context(first_latent, text, text_mask, state) if use_cache else None
        for i in range(num_steps):
            t = ts[i].expand(b).to(y.dtype)
            if use_cache:
                v = self.action_velocity_cached(cache, y, t, state, text, text_mask, "real")
            else:
                v = self.forward(first_latent, torch.zeros_like(t), y, t, state, text, text_mask, source="real",
                                 predict_video=False)[1]
            y = y + (ts[i + 1] - ts[i]) * v
        return y

    @torch.no_grad()
    def sample_video(
        self, first_latent, state, text, num_future: int, text_mask=None, num_steps: int = 10, shift: float = 5.0,
        generator=None,
    ) -> torch.Tensor:
        """Denoise ``num_future`` future latent frames ``(B, C, num_future, h, w)`` after ``first_latent``
        (Euler on the shifted schedule of the training loss, t from 1 to 0). Not the deployment path: it shows
        what the video expert, the part that makes the student a world action model, predicts."""
        b, c, pt, h, w = first_latent.shape
        noise = torch.randn(b, c, num_future * pt, h, w, generator=generator)
        y = noise.to(first_latent.device, first_latent.dtype)
        ts = shift_timesteps(torch.linspace(1.0, 0.0, num_steps + 1, device=y.device), shift)
        for i in range(num_steps):
            t = ts[i].expand(b).to(y.dtype)
            v = self.forward(torch.cat([first_latent, y], 2), t, None, None, state, text, text_mask)[0]
            y = y + (ts[i + 1] - ts[i]) * v
        return y

    # ------------------------------------------------------------------ training loss
    def flow_matching_losses(
        self, batch: dict, source: str, action_loss: bool = True, video_loss: bool = True,
        shift_video: float = 5.0, shift_action: float = 5.0, generator=None, loss_weighting: str = "fastwam",
    ) -> dict:
        """Per-stream flow-matching losses (paper Eq. 3-4) on one batch from one source.

        Each sample's loss is the mean over its valid latents / actions; the batch loss is the mean of
        those, each weighted by :func:`fastwam_timestep_weight` of its flow time (``loss_weighting=
        "fastwam"``; the paper gives no weighting, Fast-WAM weights) or by 1 (``"uniform"``).

        batch: ``latents (B,C,F,h,w)`` [frame 0 = condition], ``latent_mask (B,F)``, optional
        ``spatial_mask (B,h,w)``, ``actions (B,H,A)`` and ``action_mask (B,H)`` (normalised), ``state (B,S)``,
        ``text (B,L,D)``.
        """
        if loss_weighting not in LOSS_WEIGHTINGS:
            raise ValueError(f"unknown loss_weighting {loss_weighting!r}; valid: {', '.join(LOSS_WEIGHTINGS)}")
        z = batch["latents"]
        b = z.shape[0]
        dev, dt = z.device, z.dtype

        def rand(*shape):
            return torch.rand(*shape, generator=generator, device="cpu").to(dev, dt)

        def randn(*shape):
            return torch.randn(*shape, generator=generator, device="cpu").to(dev, dt)

        pt = self.config.patch_size[0]
        z0, zf = z[:, :, :pt], z[:, :, pt:]
        tv = shift_timesteps(rand(b), shift_video)
        ta = shift_timesteps(rand(b), shift_action)
        eps_v = randn(*zf.shape)
        zt = (1 - tv.view(b, 1, 1, 1, 1)) * zf + tv.view(b, 1, 1, 1, 1) * eps_v
        actions = batch.get("actions")
        use_a = action_loss and actions is not None
        if use_a:
            eps_a = randn(*actions.shape)
            at = (1 - ta.view(b, 1, 1)) * actions + ta.view(b, 1, 1) * eps_a
        # Without a video loss the future tokens cannot influence the actions (mask), so skip them.
        video_in = torch.cat([z0, zt], 2) if video_loss else z0
        vpred, apred = self.forward(
            video_in,
            tv,
            at if use_a else None,
            ta if use_a else None,
            batch.get("state"),
            batch["text"],
            batch.get("text_mask"),
            batch.get("latent_mask")
            if video_loss or batch.get("latent_mask") is None
            else batch["latent_mask"][:, :pt],
            source,
            predict_video=video_loss,
        )
        def weight(t, shift):
            return fastwam_timestep_weight(t, shift) if loss_weighting == "fastwam" else torch.ones_like(t)

        def per_sample(err, w):
            dims = tuple(range(1, err.ndim))
            return (err * w).sum(dims) / w.sum(dims).clamp_min(1.0)

        out = {}
        if video_loss:
            err = (vpred - (eps_v - zf)).pow(2).mean(1)  # B, F-1, h, w
            w = torch.ones_like(err)
            if batch.get("latent_mask") is not None:
                w = w * batch["latent_mask"][:, pt:, None, None].to(dt)
            if batch.get("spatial_mask") is not None:
                w = w * batch["spatial_mask"][:, None].to(dt)
            out["video"] = (per_sample(err, w) * weight(tv, shift_video)).mean()
        if use_a:
            err = (apred - (eps_a - actions)).pow(2).mean(-1)
            w = batch["action_mask"].to(dt) if batch.get("action_mask") is not None else torch.ones_like(err)
            out["action"] = (per_sample(err, w) * weight(ta, shift_action)).mean()
        return out

    def deployment_parameters(self):
        """Names of parameters used at inference (no pseudo adapter, no pseudo expert, no video head)."""
        names = []
        for n, _ in self.named_parameters():
            if ".pseudo." in n or n.startswith("action_streams.1.") or n.startswith(("proj_out", "scale_shift_table")):
                continue
            names.append(n)
        return names


def load_wan_video_expert(model: WAMTransformer, path: str, subfolder: str | None = "transformer") -> dict:
    """Copy a local diffusers Wan transformer's weights (e.g. Wan2.2-TI2V-5B) into the video expert.

    Parameter names of the video expert follow ``WanTransformer3DModel`` (``blocks.i.attn1.to_q``,
    ``blocks.i.ffn.net.0.proj``, ``condition_embedder.*``, ``patch_embedding``, ``proj_out``), so the copy
    is by name and shape. Returns ``{"loaded": [...], "skipped": [...]}``.
    """
    from diffusers import WanTransformer3DModel

    from v2w_policies.models.vae import load_diffusers_model

    sub = subfolder if subfolder and os.path.isdir(os.path.join(path, subfolder)) else None
    wan = load_diffusers_model(WanTransformer3DModel, path, sub)
    src = wan.state_dict()
    rename = {
        "condition_embedder.time_embedder.linear_1": "condition_embedder.time_embedder.0",
        "condition_embedder.time_embedder.linear_2": "condition_embedder.time_embedder.2",
        "condition_embedder.time_proj": "condition_embedder.time_proj.1",
        "condition_embedder.text_embedder.linear_1": "condition_embedder.text_embedder.0",
        "condition_embedder.text_embedder.linear_2": "condition_embedder.text_embedder.2",
    }
    dst = model.state_dict()
    loaded, skipped = [], []
    for name, tensor in src.items():
        target = name
        for a, b in rename.items():
            if target.startswith(a):
                target = b + target[len(a):]
        if target in dst and dst[target].shape == tensor.shape:
            dst[target].copy_(tensor)
            loaded.append(target)
        else:
            skipped.append(name)
    del wan
    return {"loaded": loaded, "skipped": skipped}


def _resize_linear(src: torch.Tensor, shape: tuple) -> torch.Tensor:
    """Resize ``src`` to ``shape`` one dimension at a time by 1D linear interpolation (corners aligned)."""
    out = src.float()
    for dim, size in enumerate(shape):
        if out.shape[dim] == size:
            continue
        moved = out.movedim(dim, -1)
        lead = moved.shape[:-1]
        res = F.interpolate(moved.reshape(-1, 1, moved.shape[-1]), size=size, mode="linear", align_corners=True)
        out = res.reshape(*lead, size).movedim(-1, dim)
    return out


@torch.no_grad()
def init_action_experts_from_video(model: WAMTransformer, alpha_scaling: bool = True) -> dict:
    """Initialise every action expert's backbone from the video expert by width interpolation.

    This is Fast-WAM's preprocessing of its ActionDiT from Wan2.2 (the paper is silent on the
    action expert's init): each backbone tensor (blocks, time and text embedders) is resized to
    the action width by linear interpolation along every dimension that differs; when the input
    (last) dimension shrinks, the tensor is multiplied by ``sqrt(d_video / d_action)`` so
    activations keep their scale. The action encoder and the head stay randomly initialised, and
    so do the adapters. Returns ``{"interpolated": [...], "copied": [...]}`` (action-stream names).
    """
    video = model.state_dict()
    done = {"interpolated": [], "copied": []}
    for i, stream in enumerate(model.action_streams):
        dst = stream.state_dict()
        for name, target in dst.items():
            if name.startswith("blocks."):
                src_name = name
            elif name.startswith("embedder."):
                src_name = "condition_embedder." + name[len("embedder."):]
            else:
                continue  # action_in, head: Fast-WAM keeps them random
            src = video[src_name]
            if src.shape == target.shape:
                target.copy_(src)
                done["copied"].append(f"action_streams.{i}.{name}")
                continue
            value = _resize_linear(src, tuple(target.shape))
            if alpha_scaling and src.ndim >= 2 and src.shape[-1] != target.shape[-1]:
                value = value * (src.shape[-1] / target.shape[-1]) ** 0.5
            target.copy_(value.to(target.dtype))
            done["interpolated"].append(f"action_streams.{i}.{name}")
    return done
