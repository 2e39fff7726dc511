"""Instruction features computed once per stage and kept on disk.

The paper's text encoder (UMT5-XXL, about 22.7 GB in fp32) is frozen, and a run
only ever sees a few hundred instructions, so each stage encodes them once
(rank 0), writes ``OUT/text_features.safetensors`` and drops the encoder from
memory; the other ranks, and a resumed run, read the file instead of loading
the encoder at all.
"""

from __future__ import annotations

import hashlib
import json
import os

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import torch
import torch.distributed as dist

FILE = "text_features.safetensors"


def _key(text: str) -> str:
    return hashlib.sha1(text.encode()).hexdigest()


def _signature(encoder) -> str:
    return json.dumps({k: encoder.to_config()[k] for k in ("kind", "dim", "path", "tokens")}, sort_keys=True)


def _read(path: str, encoder, texts: list[str]) -> dict | None:
    from safetensors import safe_open

    if not os.path.exists(path):
        return None
    with safe_open(path, "pt") as f:
        if (f.metadata() or {}).get("encoder") != _signature(encoder):
            return None  # written by another encoder configuration
        keys = set(f.keys())
        if not all(_key(t) in keys for t in texts):
            return None
        return {t: f.get_tensor(_key(t)) for t in texts}


def cache_text_features(encoder, texts, out_dir: str, env=None) -> str:
    """Fill ``encoder``'s per-instruction cache for ``texts`` from ``out_dir/text_features.safetensors``,
    encoding (on rank 0) and writing it first when it is missing or incomplete; then release the encoder's
    weights. Returns the file's path."""
    from safetensors.torch import save_file

    texts = sorted(set(texts))
    path = os.path.join(out_dir, FILE)
    world = env.world_size if env is not None else 1
    main = env is None or env.is_main
    feats = _read(path, encoder, texts)
    if feats is None and main:
        os.makedirs(out_dir, exist_ok=True)
        encoded = encoder.encode(texts)
        feats = {t: e for t, e in zip(texts, encoded if encoder.tokens else encoded[:, 0])}
        tmp = path + ".tmp"
        save_file({_key(t): v.contiguous() for t, v in feats.items()}, tmp,
                  metadata={"encoder": _signature(encoder), "texts": json.dumps(texts)})
        os.replace(tmp, path)
    if world > 1:
        dist.barrier()
    if feats is None:
        feats = _read(path, encoder, texts)
        if feats is None:
            raise RuntimeError(f"{path} does not hold the features of this run's {len(texts)} instructions")
    encoder._cache.update(feats)  # encode() now answers from the cache without its model
    encoder._model = encoder._tok = None
    if torch.cuda.is_available():
        torch.cuda.empty_cache()
    return path
