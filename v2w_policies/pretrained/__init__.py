"""Pretrained weights shipped with the package, as the paper ships its teacher from LVP's checkpoint.

Each subfolder is one checkpoint: ``model/`` (loaded by the usual loaders, e.g.
:meth:`~v2w_policies.models.teacher.VideoTeacher.from_pretrained`) and ``manifest.json``: what it is
(kind, benchmark, suite, regime, split, model config), the tasks it saw (``trained_on``), the commands
that regenerate it, the package version, and the sha256 of every file. :func:`shipped` verifies the
checksums before handing out a path, so a corrupted or edited file is refused by name.

``v2w quickstart`` starts its teacher from the shipped pretrained teacher of its split and fine-tunes it
on the seen demos; ``v2w quickstart --from-scratch`` regenerates the pretraining instead.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

HERE = Path(__file__).resolve().parent
MANIFEST = "manifest.json"


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def manifests() -> list[dict]:
    """Every shipped checkpoint's manifest (with its ``path``), sorted by name."""
    out = []
    for d in sorted(p for p in HERE.iterdir() if (p / MANIFEST).is_file()):
        m = json.loads((d / MANIFEST).read_text())
        out.append({**m, "path": str(d)})
    return out


def verify(folder: str | os.PathLike) -> dict:
    """The manifest of ``folder`` after checking every listed file's sha256 (and that none is missing)."""
    folder = Path(folder)
    m = json.loads((folder / MANIFEST).read_text())
    for rel, digest in m["files"].items():
        f = folder / rel
        if not f.is_file():
            raise FileNotFoundError(f"shipped checkpoint {folder.name}: {rel} is missing")
        if sha256(f) != digest:
            raise ValueError(f"shipped checkpoint {folder.name}: {rel} does not match its sha256 in {MANIFEST} "
                             "(edited or corrupted); restore it from git or regenerate it (its manifest's commands)")
    return {**m, "path": str(folder)}


def shipped(kind: str, benchmark: str, suite: str, regime: str, split: str | None) -> str:
    """The verified ``model/`` folder of the shipped ``kind`` checkpoint for this regime."""
    want = (kind, benchmark, suite, regime, split)
    found = [m for m in manifests() if (m["kind"], m["benchmark"], m["suite"], m["regime"], m.get("split")) == want]
    if not found:
        have = ", ".join(f"{m['name']} ({m['kind']}: {m['benchmark']}/{m['suite']} {m['regime']} "
                         f"{m.get('split') or ''})".replace(" )", ")") for m in manifests()) or "none"
        raise FileNotFoundError(f"no shipped {kind} for {benchmark}/{suite} {regime} {split or ''}; shipped: {have}. "
                                "Pretrain one (v2w quickstart --from-scratch, or v2w train teacher --pretrain)")
    return str(Path(verify(found[0]["path"])["path"]) / "model")


def write(checkpoint: str | os.PathLike, name: str, info: dict) -> Path:
    """Copy a trained checkpoint's ``model/`` into ``HERE/name`` and write its manifest (maintainers)."""
    from importlib.metadata import version

    src = Path(checkpoint)
    src = src / "model" if (src / "model").is_dir() else src
    dst = HERE / name
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst / "model")
    files = {str(p.relative_to(dst)): sha256(p) for p in sorted((dst / "model").rglob("*")) if p.is_file()}
    cfg = json.loads((dst / "model" / "teacher_config.json").read_text()) if info.get("kind") == "teacher" else {}
    manifest = {"name": name, **info, "trained_on": cfg.get("trained_on", info.get("trained_on")),
                "package_version": version("vid2wam"), "files": files,
                "size_bytes": sum((dst / f).stat().st_size for f in files)}
    (dst / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return dst
