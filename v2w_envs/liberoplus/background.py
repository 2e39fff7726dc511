"""Background factor: the table, floor and wall textures replaced by procedural ones.

The arena's surfaces are the visual geoms of the world body (floor, walls) and
of the table bodies. Each surface group (floor, walls, table) gets its own
seeded pattern (checker, stripes, smooth noise, wood grain, a flat colour, or one
of LIBERO's own texture images: floors, plasters, woods) in seeded colours,
alpha-blended over the original texture with weight ``0.4 + 0.6 s`` for unit
strength ``s`` (0, 1]; untextured surfaces get their colour (material or geom)
blended the same way. Textures are edited in the MjModel before the renderer
uploads them.
"""

from __future__ import annotations

import colorsys
from pathlib import Path

import mujoco
import numpy as np

PATTERNS = ("checker", "stripes", "noise", "wood", "flat", "libero")  # libero: one of LIBERO's own texture images


def _libero_textures() -> list[Path]:
    from libero.libero import get_libero_path

    folder = Path(get_libero_path("assets")) / "textures"
    return sorted(folder.glob("*.png"))


DRAWN_GROUPS = (0, 1, 2)  # geom groups MuJoCo's default scene option draws


def _group_of(model, g: int) -> str | None:
    """floor / walls / table for an arena surface geom, None for everything else.

    Arenas differ (kitchen, living room, study, floor-only), but all name their floor
    geom ``floor`` (material ``floorplane``), their walls ``wall_*`` and their table body
    ``*table*``; the world body's other meshes (room backdrops, shelves, plants) count as walls.
    """
    if model.geom_group[g] not in DRAWN_GROUPS or model.geom_rgba[g][3] == 0:
        return None
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
    body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g])) or ""
    mat = int(model.geom_matid[g])
    mat_name = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MATERIAL, mat) or "") if mat >= 0 else ""
    if body.startswith(("robot0_", "gripper0_", "mount0_")):
        return None
    if name == "floor" or mat_name == "floorplane":
        return "floor"
    if name.startswith("wall_") or mat_name == "walls_mat" or model.geom_bodyid[g] == 0:
        return "walls"
    if "table" in body and body.split("_")[-1] in ("table", "col"):
        return "table"
    return None


def _surfaces(model) -> dict[str, tuple[set[int], set[int]]]:
    """Per surface group: (material ids, ids of drawn geoms without a material)."""
    groups: dict[str, tuple[set[int], set[int]]] = {k: (set(), set()) for k in ("floor", "walls", "table")}
    for g in range(model.ngeom):
        group = _group_of(model, g)
        if group is None:
            continue
        mat = int(model.geom_matid[g])
        if mat >= 0:
            groups[group][0].add(mat)
        else:  # e.g. the living room's table, drawn in its plain collision colour
            groups[group][1].add(g)
    return groups


def _colour(rng) -> np.ndarray:
    h, sat, val = rng.uniform(0, 1), rng.uniform(0.25, 0.9), rng.uniform(0.3, 0.95)
    return np.array(colorsys.hsv_to_rgb(h, sat, val)) * 255.0


def _pattern(rng, kind: str, h: int, w: int) -> np.ndarray:
    """A (h, w, 3) float image in 0-255."""
    a, b = _colour(rng), _colour(rng)
    if kind == "libero":
        from PIL import Image

        files = _libero_textures()
        if files:
            img = Image.open(files[int(rng.integers(len(files)))]).convert("RGB").resize((w, h), Image.BILINEAR)
            return np.asarray(img, dtype=np.float32)
        kind = "noise"  # assets missing: fall back to a procedural pattern
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    if kind == "checker":
        cells = int(rng.integers(4, 16))
        mask = ((x * cells // w).astype(int) + (y * cells // h).astype(int)) % 2
    elif kind == "stripes":
        ang = rng.uniform(0, np.pi)
        period = rng.uniform(0.05, 0.2) * max(h, w)
        mask = (np.sin(2 * np.pi * (x * np.cos(ang) + y * np.sin(ang)) / period) > 0).astype(np.float32)
    elif kind == "noise":
        coarse = rng.uniform(0, 1, (8, 8)).astype(np.float32)
        iy = np.clip((y / h * 7).astype(int), 0, 6)
        ix = np.clip((x / w * 7).astype(int), 0, 6)
        fy, fx = y / h * 7 - iy, x / w * 7 - ix
        top = coarse[iy, ix] * (1 - fx) + coarse[iy, ix + 1] * fx
        bot = coarse[iy + 1, ix] * (1 - fx) + coarse[iy + 1, ix + 1] * fx
        mask = top * (1 - fy) + bot * fy
    elif kind == "wood":
        freq = rng.uniform(20, 60)
        mask = 0.5 + 0.5 * np.sin(freq * y / h * 2 * np.pi + 3.0 * np.sin(x / w * 2 * np.pi * rng.uniform(1, 4)))
    else:
        mask = np.zeros((h, w), np.float32)
    return a * (1 - mask[..., None]) + b * mask[..., None]


def parameters(seed: int, strength: float) -> dict:
    rng = np.random.default_rng([seed, 5])
    return {"alpha": float(0.4 + 0.6 * float(strength)),
            "patterns": {g: str(rng.choice(PATTERNS)) for g in ("floor", "walls", "table")}}


def apply(model, seed: int, strength: float) -> dict:
    p = parameters(seed, strength)
    alpha = p["alpha"]
    done_tex: set[int] = set()
    for gi, (group, (mats, bare)) in enumerate(sorted(_surfaces(model).items())):
        bare_rgb = _colour(np.random.default_rng([seed, 5, gi, 1_000_000])) / 255.0  # apart from any material id
        for g in sorted(bare):
            model.geom_rgba[g, :3] = (1 - alpha) * model.geom_rgba[g, :3] + alpha * bare_rgb
        for mat in sorted(mats):
            rng = np.random.default_rng([seed, 5, gi, mat])
            tex = int(model.mat_texid[mat][mujoco.mjtTextureRole.mjTEXROLE_RGB])
            if tex < 0:
                rgb = _colour(rng) / 255.0
                model.mat_rgba[mat, :3] = (1 - alpha) * model.mat_rgba[mat, :3] + alpha * rgb
                continue
            if tex in done_tex:
                continue
            done_tex.add(tex)
            h, w, nc = int(model.tex_height[tex]), int(model.tex_width[tex]), int(model.tex_nchannel[tex])
            adr = int(model.tex_adr[tex])
            view = model.tex_data[adr:adr + h * w * nc].reshape(h, w, nc)
            new = _pattern(rng, p["patterns"][group], h, w)
            view[..., :3] = np.clip((1 - alpha) * view[..., :3] + alpha * new, 0, 255).astype(np.uint8)
            # A texture's rgba multiplies it: keep it white so the pattern shows as drawn.
            model.mat_rgba[mat, :3] = 1.0
    return p
