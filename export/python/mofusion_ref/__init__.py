"""The PyTorch reference of the MoFusion denoiser: the definition checkpoints follow."""
from .config import named_config, CONFIG_FORMAT_VERSION
from .model import MoFusionUNet

__all__ = ["named_config", "CONFIG_FORMAT_VERSION", "MoFusionUNet"]
