"""Contact sheets: a generated (or predicted) video under the simulator's, pair after pair, each captioned.

Used by ``benchmarks/teacher_quality.py`` (the teacher's futures) and ``benchmarks/student_video_quality.py``
(the student's video expert). Each pair is a subfigure with its own caption, so a long caption neither widens
a column nor overlaps the frames of the pair above.
"""

from __future__ import annotations

from pathlib import Path


def contact_sheet(pairs: list[dict], path: str | Path, title: str, labels: tuple[str, str] = ("simulator", "generated"),
                  frame_width: float = 1.3) -> None:
    """Write ``pairs`` to ``path`` (PNG).

    Each pair: ``{"caption": str, "top": frames, "bottom": frames, "times": [int, ...]}``, the frames a sequence
    of ``(H, W, 3)`` uint8 images of equal length (the columns), ``times`` the step shown under each column.
    ``labels``: the two rows' names (short: the caption says the rest)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not pairs:
        raise ValueError("contact_sheet needs at least one pair")
    cols = max(len(p["top"]) for p in pairs)
    width = max(6.5, cols * frame_width)
    row_h = width / cols * 0.62  # the frames are [agentview | wrist]: twice as wide as high, plus labels
    fig = plt.figure(figsize=(width, len(pairs) * (2 * row_h + 0.3) + 0.35), layout="constrained")
    fig.suptitle(title, fontsize=8)
    for sub, pair in zip(fig.subfigures(len(pairs), 1, squeeze=False)[:, 0], pairs):
        sub.suptitle(pair["caption"], fontsize=7, x=0.01, ha="left")
        axes = sub.subplots(2, cols, squeeze=False)
        for k, (label, frames) in enumerate(zip(labels, (pair["top"], pair["bottom"]))):
            for c in range(cols):
                ax = axes[k, c]
                ax.set_xticks([])
                ax.set_yticks([])
                if c < len(frames):
                    ax.imshow(frames[c])
                else:
                    ax.set_axis_off()
                if c == 0:
                    ax.set_ylabel(label, fontsize=6)
                if k == 1 and c < len(pair["times"]):
                    ax.set_xlabel(f"t={pair['times'][c]}", fontsize=5)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
