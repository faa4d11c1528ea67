"""Pattern helpers: what a target becomes before a solve, and a panel pattern shown as is."""

from __future__ import annotations

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError


def scaled_target(target: np.ndarray, bias: float) -> np.ndarray:
    """(i + b) / (1 + b): the target lifted by the bias b >= 0 (thesis Eq. 7.4)."""
    if bias < 0 or not np.isfinite(bias):
        raise VcsimError(f"the bias must be a finite number >= 0 (got {bias})")
    return (np.asarray(target, dtype=np.float64) + bias) / (1.0 + bias)


def uncorrected_pattern(image: np.ndarray, pixels_per_pinhole: int) -> np.ndarray:
    """The image shown as is: every pinhole's k x k pixels all show its value."""
    k, image = pixels_per_pinhole, np.asarray(image)
    h, w = image.shape[:2]
    blocks = np.empty((h, k, w, k) + image.shape[2:], dtype=image.dtype)
    blocks[...] = image[:, None, :, None]                           # one pass, a new array
    return blocks.reshape((h * k, w * k) + image.shape[2:])


def as_rgb(image) -> np.ndarray:
    """An (h, w, 3) image: a grey one shown alike in R, G and B; anything else refused in one line."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3:
        raise VcsimError(f"a chromatic eye sees colour: expected an RGB image, got shape {image.shape}")
    return image


def colour_target(cfg: DisplayConfig, target: np.ndarray) -> np.ndarray:
    """A chromatic eye judges colour: a grey target becomes the same image in R, G and B."""
    return as_rgb(target) if cfg.eye.chromatic else np.asarray(target)
