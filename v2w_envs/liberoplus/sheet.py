"""A contact sheet of the LIBERO-Plus factors: each suite's scene unperturbed and under one variant per factor."""

from __future__ import annotations

from v2w_envs.libero import paper
from v2w_envs import protocol
from v2w_envs.liberoplus import catalog


def _label(tile, lines, size):
    from PIL import ImageDraw

    draw = ImageDraw.Draw(tile)
    h = 11 * len(lines) + 4
    draw.rectangle([0, 0, size, h], fill=(0, 0, 0))
    for i, line in enumerate(lines):
        draw.text((3, 2 + 11 * i), line, fill=(255, 255, 255))


def _wrap(text: str, width: int) -> list[str]:
    words, lines, cur = text.split(), [], ""
    for w in words:
        if len(cur) + len(w) + 1 > width and cur:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}".strip()
    return lines + ([cur] if cur else [])


def render_sheet(out: str, variant: int = 0, task_id: int | None = None, trial: int = 0, size: int = 160,
                 suites=None, log=print) -> str:
    """Rows: suites; columns: the unperturbed scene, then one variant of each factor (same task and trial)."""
    from PIL import Image

    from v2w_envs.libero.env import LiberoEnv
    from v2w_envs.liberoplus.env import LiberoPlusEnv

    suites = [protocol.canonical_suite(s) for s in (suites or paper.LIBERO_TASKS)]
    cols = ("none",) + catalog.FACTORS
    sheet = Image.new("RGB", (size * len(cols), size * len(suites)), (40, 40, 40))
    for row, suite in enumerate(suites):
        tid = task_id if task_id is not None else catalog.lookup(suite, "light", variant)["task_id"]
        for col, factor in enumerate(cols):
            if factor == "none":
                env = LiberoEnv(suite=suite, task_id=tid, image_size=size)
            else:
                env = LiberoPlusEnv(suite=suite, task_id=tid, catalog="procedural", factor=factor, variant=variant,
                                   image_size=size)
            try:
                obs, _ = env.reset(options={"trial": trial})
                tile = Image.fromarray(obs["agentview"])
                if factor == "none":
                    lines = [f"{suite}/{tid} trial {trial}", "unperturbed"]
                else:
                    lines = [f"{factor} #{variant}", f"strength {env.strength:g}"]
                if factor in ("none", "language"):
                    lines += _wrap(env.instruction, size // 6)[:4]
                _label(tile, lines, size)
                sheet.paste(tile, (col * size, row * size))
                log(f"  {suite}/{tid} {factor}: done")
            finally:
                env.close()
    sheet.save(out)
    return out
