"""FORTE's latent diffusion OGM predictor (paper Sec. IV-B).

Split the diffusers way: the denoiser ``LatentSequenceUNet.forward(x, t, cond)``
(``unet.py``, with temporal shift modules from ``temporal_shift.py``; or, for the VDT baseline,
``DiffusionTransformer`` in ``vdt.py``, picked by ``LDMConfig.denoiser``), pure schedule functions
(``schedule.py``), and a DDIM sampler with ``set_timesteps / step / add_noise``
(``sampler.py``). ``autoencoder.py`` holds the KL autoencoder E/D, ``conditioning.py`` the
ConvLSTM motion encoder and static-map encoder, ``model.py`` ties them together,
``checkpoint.py`` reads and writes safetensors + JSON, ``train.py`` trains (autoencoder,
denoiser, optional progressive distillation; its parts in ``ema.py``, ``logs.py``,
``optim.py``, ``train_state.py``, ``evaluate.py``, ``distill.py``, the training-side window
helpers in ``data.py``) and ``predictor.py`` is the Predictor.
Importing this package does not import torch-heavy submodules beyond what is used.
"""
from __future__ import annotations

from .checkpoint import DEFAULT_WEIGHTS, LDMWeightsError, load_model, save_model
from .config import (
    AutoencoderConfig,
    ConditionConfig,
    DiffusionConfig,
    LDMConfig,
    OccupancyLoss,
    UNetConfig,
    VDTConfig,
    ldm_config_from_dict,
    with_denoiser,
)
from .model import LatentDiffusionOGM
from .predictor import LDMPredictor, VDTPredictor, make_ldm_predictor, make_vdt_predictor
from .sampler import DDIMSampler

__all__ = [
    "DEFAULT_WEIGHTS",
    "AutoencoderConfig",
    "ConditionConfig",
    "DDIMSampler",
    "DiffusionConfig",
    "LDMConfig",
    "LDMPredictor",
    "LDMWeightsError",
    "LatentDiffusionOGM",
    "OccupancyLoss",
    "UNetConfig",
    "VDTConfig",
    "VDTPredictor",
    "ldm_config_from_dict",
    "load_model",
    "make_ldm_predictor",
    "make_vdt_predictor",
    "save_model",
    "with_denoiser",
]
