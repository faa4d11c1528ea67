"""A chromatic eye's projection: one operator per colour channel (:class:`ChannelProjection`).

The eye's longitudinal chromatic aberration focuses red, green and blue at different distances
(thin lens and Zernike eyes: the chromatic-eye defocus law, Thibos et al. 1992; the schematic
eye: its media's dispersion; :func:`vcsim.config.channel_configs`). Each channel of the panel
only lights its own channel of the perceived image, so the operator is three independent ones.
"""

from __future__ import annotations

import numpy as np

from vcsim.hardware import build_hardware
from vcsim.images.patterns import as_rgb
from vcsim.projection.operator import LightFieldProjection


class ChannelProjection:
    """Three :class:`~vcsim.projection.LightFieldProjection`, channel ``c`` seen by eye ``c``.

    ``apply`` maps an (H, W, 3) pattern to the (h, w, 3) perceived image (a grey pattern is shown
    in all three channels); ``interior`` is the cells interior for every channel's eye. ``source`` is
    the chromatic hardware (or its configuration, :attr:`cfg`); ``channels`` the monochromatic
    hardware of each channel (R, G, B, :meth:`vcsim.hardware.Hardware.channels`).
    """

    def __init__(self, source, **options):
        self.hardware = build_hardware(source)
        self.cfg = self.hardware.cfg
        self.channels = self.hardware.channels()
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


def projection_for(source):
    """The analytic operator of a display and eye: per colour channel for a chromatic eye.

    Parameters
    ----------
    source : Hardware or DisplayConfig
        The hardware (:func:`vcsim.hardware.build_hardware` builds one from a configuration).

    Returns
    -------
    LightFieldProjection or ChannelProjection
        One operator (thesis Eq. 7.4's P), or for ``eye.chromatic`` one per channel, each through
        the eye at that primary's wavelength.
    """
    hardware = build_hardware(source)
    return ChannelProjection(hardware) if hardware.cfg.eye.chromatic else LightFieldProjection(hardware)
