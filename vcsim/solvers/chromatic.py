"""A chromatic eye: one projection per colour channel, solved channel by channel.

The eye's longitudinal chromatic aberration focuses red, green and blue at different distances
(thin lens and Zernike eyes: the chromatic-eye defocus law, Thibos et al. 1992; the schematic
eye: its media's dispersion; :func:`vcsim.config.channel_configs`). Each channel of the panel
only lights its own channel of the perceived image, so Eq. 7.4 splits into three independent
problems, one per channel with that channel's operator. A *chromatic-blind* solve uses one
operator (the eye at its reference wavelength) for all channels; a *chromatic-aware* solve uses
:class:`ChannelProjection`.
"""

from __future__ import annotations

import time

import numpy as np

from vcsim.config import DisplayConfig, channel_configs
from vcsim.errors import VcsimError
from vcsim.projection import LightFieldProjection


def as_rgb(image) -> np.ndarray:
    """An (h, w, 3) image: a grey one shown alike in R, G and B; anything else refused in one line."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3:
        raise VcsimError(f"a chromatic eye sees colour: expected an RGB image, got shape {image.shape}")
    return image


class ChannelProjection:
    """Three :class:`~vcsim.projection.LightFieldProjection`, channel ``c`` seen by eye ``c``.

    ``apply`` maps an (H, W, 3) pattern to the (h, w, 3) perceived image (a grey pattern is shown
    in all three channels); ``interior`` is the cells interior for every channel's eye. ``cfg`` is
    the chromatic configuration; ``channels`` the monochromatic ones (R, G, B).
    """

    def __init__(self, cfg: DisplayConfig, **options):
        self.cfg = cfg
        self.channels = channel_configs(cfg)
        self.projections = [LightFieldProjection(c, **options) for c in self.channels]
        self.pattern_shape = self.projections[0].pattern_shape
        self.perceived_shape = self.projections[0].perceived_shape

    def apply(self, pattern: np.ndarray) -> np.ndarray:
        """The perceived RGB image: channel c of the pattern through eye c."""
        rgb = as_rgb(pattern)
        return np.stack([P.apply(rgb[..., c]) for c, P in enumerate(self.projections)], axis=2)

    def adjoint(self, perceived: np.ndarray) -> np.ndarray:
        """P^T y per channel."""
        rgb = as_rgb(perceived)
        return np.stack([P.adjoint(rgb[..., c]) for c, P in enumerate(self.projections)], axis=2)

    def interior(self) -> np.ndarray:
        """Cells in the interior of every channel's eye."""
        return np.logical_and.reduce([P.interior() for P in self.projections])


def solve_channels(P: ChannelProjection, target: np.ndarray, solve_one, **options):
    """Eq. 7.4 per channel with that channel's operator; returns one RGB :class:`SolveResult`.

    ``solve_one(P_c, target_c, **options)`` solves one grey channel (:func:`vcsim.solvers.solve`).
    A grey target is the same image in every channel.
    """
    from vcsim.solvers.lightfield import SolveResult
    start = time.perf_counter()
    rgb = as_rgb(np.asarray(target, dtype=np.float64))
    results = [solve_one(P_c, rgb[..., c], **options) for c, P_c in enumerate(P.projections)]
    stack = {name: np.stack([getattr(r, name) for r in results], axis=2) for name in ("pattern", "perceived", "goal")}
    objective = float(np.mean((stack["perceived"] - stack["goal"]) ** 2))
    return SolveResult(stack["pattern"], stack["perceived"], stack["goal"], objective,
                       max(r.iterations for r in results), time.perf_counter() - start, results[0].method)


def colour_target(cfg: DisplayConfig, target: np.ndarray) -> np.ndarray:
    """A chromatic eye judges colour: a grey target becomes the same image in R, G and B."""
    return as_rgb(target) if cfg.eye.chromatic else np.asarray(target)


def projection_for(cfg: DisplayConfig):
    """The operator of ``cfg``: a :class:`ChannelProjection` for a chromatic eye, else one projection."""
    return ChannelProjection(cfg) if cfg.eye.chromatic else LightFieldProjection(cfg)
