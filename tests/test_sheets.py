"""``leaderboards.sheets.contact_sheet``: one captioned pair of rows per rollout, in a PNG."""

import numpy as np
import pytest

from leaderboards.sheets import contact_sheet


def test_contact_sheet_writes_one_pair_per_rollout(tmp_path):
    from PIL import Image

    frames = np.random.default_rng(0).integers(0, 255, (3, 8, 16, 3), dtype=np.uint8)
    pair = {"caption": "withheld task 21: turn the faucet handle (init state 20)", "top": list(frames),
            "bottom": list(frames[::-1]), "times": [0, 4, 8]}
    contact_sheet([pair], tmp_path / "one.png", "title")
    contact_sheet([pair] * 3, tmp_path / "figures" / "three.png", "title", labels=("simulator", "predicted"))
    one, three = Image.open(tmp_path / "one.png"), Image.open(tmp_path / "figures" / "three.png")
    assert one.size[0] == three.size[0] and three.size[1] > 2.5 * one.size[1] * 0.8  # a band per pair
    with pytest.raises(ValueError, match="at least one pair"):
        contact_sheet([], tmp_path / "none.png", "title")
