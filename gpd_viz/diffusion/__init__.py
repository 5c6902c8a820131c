"""The learned prior: DDPM schedule, temporal UNet, data, training, checkpoints, unguided sampling."""

from .checkpoint import load_checkpoint, save_checkpoint, write_model_card
from .dataset import Normalisation, TrainingData, load_dataset, load_training_arrays
from .denoiser import SPACES, ModelConfig, TemporalUNet, default_config, parameter_count
from .prior import PriorStep, denoise_step, fix_endpoints, prior_steps, sample_prior
from .schedule import Schedule, cosine_schedule

__all__ = [
    "SPACES",
    "ModelConfig",
    "Normalisation",
    "PriorStep",
    "Schedule",
    "TemporalUNet",
    "TrainingData",
    "cosine_schedule",
    "default_config",
    "denoise_step",
    "fix_endpoints",
    "load_checkpoint",
    "load_dataset",
    "load_training_arrays",
    "parameter_count",
    "prior_steps",
    "sample_prior",
    "save_checkpoint",
    "write_model_card",
]
