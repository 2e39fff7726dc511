"""Models of the Vid2WAM method: the student WAM, its adapters, the IDM, the
video teacher, and the VAE / text encoders they share.

Every model follows the diffusers convention: its config is its ``__init__``
signature (plain data), and ``from_config`` / ``save_pretrained(path)`` /
``from_pretrained(path)`` round-trip through safetensors plus ``config.json``.
"""

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

from v2w_policies.models.adapters import ResidualAdapter, SourceAdapters
from v2w_policies.models.idm import IDMResNet, spatial_softmax_keypoints
from v2w_policies.models.student import WAMTransformer, shift_timesteps
from v2w_policies.models.text import TextEncoder
from v2w_policies.models.vae import VideoVAE

__all__ = [
    "IDMResNet",
    "ResidualAdapter",
    "SourceAdapters",
    "TextEncoder",
    "VideoVAE",
    "WAMTransformer",
    "shift_timesteps",
    "spatial_softmax_keypoints",
]
