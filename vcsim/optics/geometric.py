"""Geometric optics of the eye and the pinhole light-field display (millimetres throughout).

Approximations: geometric optics (no diffraction), a thin-lens eye with a uniformly weighted
circular pupil. Figures labelled *paraxial* use the small-angle form of Snell's law; the forward
model (:mod:`vcsim.projection`) uses the exact form, :func:`refracted_offset`.
"""

from __future__ import annotations

import math

import numpy as np

from vcsim.config import DisplayConfig, EyeConfig, MaskConfig
from vcsim.errors import VcsimError

JINC_FIRST_ZERO = 1.2196698912665045  # first zero of 2 J1(pi x) / (pi x), in units of 1/diameter


def pinhole_area_mm2(mask: MaskConfig) -> float:
    """Open area of one pinhole: s^2 (square) or pi s^2 / 4 (circle of diameter s)."""
    s = mask.pinhole_size_mm
    return s * s if mask.pinhole_shape == "square" else math.pi * s * s / 4


def blur_factor(eye: EyeConfig) -> float:
    """beta = 1 - d_o / d_f: a pupil point at offset A maps a display point X to X - A beta.

    Thin-lens imaging (thesis Eq. 3.1) expressed in display-plane coordinates; 0 in focus.
    """
    return 1.0 - eye.distance_mm / eye.focus_mm


def circle_of_confusion_mm(eye: EyeConfig) -> float:
    """Diameter of the defocus blur disk on the display plane, a |1 - d_o/d_f| (thesis Eq. 3.9)."""
    return eye.pupil_mm * abs(blur_factor(eye))


def focus_for_blur(cfg: DisplayConfig, blur_px: float, *, myopic: bool = False,
                   pitch_mm: float | None = None) -> float:
    """Focus distance at which the eye of ``cfg`` sees a defocus blur of ``blur_px`` pixels.

    Inverts the circle of confusion on the display plane (thesis Eq. 3.9,
    :func:`circle_of_confusion_mm`) for the focus distance d_f::

        c = a |1 - d_o / d_f|,   c = blur_px x pitch,   beta = c / a

        d_f = d_o / (1 - beta)    focus behind the display (hyperopic; needs beta <= 1)
        d_f = d_o / (1 + beta)    focus in front of it (myopic; any beta)

    with a the pupil diameter and d_o the eye's distance to the display.

    Parameters
    ----------
    cfg : DisplayConfig
        The display and eye: its pupil and distance are used, its focus is not.
    blur_px : float
        The wanted diameter of the blur disk, >= 0, in pixels of ``pitch_mm``.
    myopic : bool, optional
        Take the root in front of the display (d_f < d_o) instead of the one behind it.
    pitch_mm : float, optional
        The pixel pitch ``blur_px`` counts in; by default the light-field (pinhole) pitch k p, as
        :func:`vcsim.solvers.singlelayer.blur_diameter_px`, its forward counterpart.

    Returns
    -------
    float
        d_f in mm: d_o for no blur, ``inf`` when the root behind the display is at beta = 1.

    Raises
    ------
    VcsimError
        For a negative or non-finite blur or pitch, or a blur behind the display wider than the
        pupil (beta > 1: the focus would lie beyond infinity).

    Examples
    --------
    >>> from vcsim.config import load_config
    >>> cfg = load_config("ipod-touch4")        # d_o = 250 mm, a = 6 mm, k p = 0.39 mm
    >>> round(focus_for_blur(cfg, 6.0), 3), round(focus_for_blur(cfg, 6.0, myopic=True), 3)
    (409.836, 179.856)
    """
    pitch = cfg.pinhole_pitch_mm if pitch_mm is None else pitch_mm
    if not (math.isfinite(pitch) and pitch > 0):
        raise VcsimError(f"pixel pitch must be a finite number > 0 mm (got {pitch})")
    if not (math.isfinite(blur_px) and blur_px >= 0):
        raise VcsimError(f"blur must be a finite number >= 0 px (got {blur_px})")
    beta = blur_px * pitch / cfg.eye.pupil_mm
    if myopic:
        return cfg.eye.distance_mm / (1.0 + beta)
    if beta > 1:
        raise VcsimError(f"a blur of {blur_px:g} px ({blur_px * pitch:g} mm) is wider than the "
                         f"{cfg.eye.pupil_mm:g} mm pupil: no focus behind the display gives it "
                         f"(at most {cfg.eye.pupil_mm / pitch:g} px; a myopic focus can)")
    return math.inf if beta == 1 else cfg.eye.distance_mm / (1.0 - beta)


def refracted_offset(slope, gap_mm: float, index: float):
    """Lateral travel across a gap of index n of a ray arriving with slope t = tan(theta).

    Exact Snell's law: ``gap * tan(theta')`` with ``sin(theta') = sin(theta) / n``, which is
    ``gap * t / sqrt(n^2 + (n^2 - 1) t^2)``; paraxially ``gap * t / n``.
    """
    n2 = index * index
    return gap_mm * slope / np.sqrt(n2 + (n2 - 1.0) * slope * slope)


def refracted_offset_slope(slope, gap_mm: float, index: float):
    """d(refracted_offset)/d(slope) = gap n^2 / (n^2 + (n^2 - 1) t^2)^(3/2)."""
    n2 = index * index
    return gap_mm * n2 / (n2 + (n2 - 1.0) * slope * slope) ** 1.5


def view_spacing_mm(cfg: DisplayConfig) -> float:
    """Distance at the pupil between the rays of two neighbouring pixels through one pinhole.

    Paraxial: p n d_o / g (the gap's optical thickness is g / n).
    """
    return cfg.panel.pitch_mm * cfg.spacer.index * cfg.eye.distance_mm / cfg.spacer.gap_mm


def views_in_pupil(cfg: DisplayConfig) -> float:
    """Number of views entering the pupil along one axis, a / view spacing (paraxial)."""
    return cfg.eye.pupil_mm / view_spacing_mm(cfg)


def viewing_zone_mm(cfg: DisplayConfig) -> float:
    """Period at the viewer of the repeating viewing zones, k x view spacing (paraxial)."""
    return cfg.mask.pixels_per_pinhole * view_spacing_mm(cfg)


def cycles_per_degree(cycles_per_mm: float, distance_mm: float) -> float:
    """Convert a spatial frequency on a plane at ``distance_mm`` from the eye to cycles/degree."""
    return cycles_per_mm * distance_mm * math.pi / 180.0


def bandwidths(cfg: DisplayConfig) -> dict[str, float]:
    """Spatial bandwidth limits (cycles/mm on the display plane; thesis Eqs. 6.2-6.4).

    * conventional display (Eq. 6.2): the panel's Nyquist limit 1/(2p), cut at the first zero
      of the defocus disk's MTF, 1.22 / c for a circle of confusion of diameter c;
    * virtual image plane at the eye's focus (Eq. 6.3): a light field sampled at the pinhole
      pitch kp with angular step p n / g reproduces a plane at depth dz = d_f - d_o behind the
      display up to 1 / (2 max(kp, |dz| p n / g)) in that plane, i.e. that times d_f / d_o on
      the display plane (the plane is seen d_f / d_o times smaller);
    * light-field prefiltering (Eq. 6.4): the retinal image is sampled once per pinhole, so its
      limit is the pinhole Nyquist frequency 1 / (2 kp), whatever the defocus.
    """
    p, kp = cfg.panel.pitch_mm, cfg.pinhole_pitch_mm
    coc = circle_of_confusion_mm(cfg.eye)
    conventional = 1.0 / (2.0 * p)
    if coc > 0:
        conventional = min(conventional, JINC_FIRST_ZERO / coc)
    d_o, d_f = cfg.eye.distance_mm, cfg.eye.focus_mm
    angular_step = p * cfg.spacer.index / cfg.spacer.gap_mm
    if math.isinf(d_f):
        virtual = 0.0
    else:
        virtual = d_f / d_o / (2.0 * max(kp, abs(d_f - d_o) * angular_step))
    lightfield = 1.0 / (2.0 * kp)
    return {"conventional": conventional, "virtual_plane": virtual, "lightfield": lightfield}


def disk_rect_area(radius, x0, x1, y0, y1):
    """Exact area of the disk |(x, y)| <= radius intersected with [x0, x1] x [y0, y1].

    Closed form: inclusion-exclusion over the rectangle's corners of the area of the disk in
    the quadrant box [0, x] x [0, y], itself a circular-segment integral. Broadcasts.
    """
    r = radius

    def quadrant(x, y):
        sign = np.sign(x) * np.sign(y)
        x = np.minimum(np.abs(x), r)
        y = np.minimum(np.abs(y), r)
        x_meet = np.sqrt(np.maximum(r * r - y * y, 0.0))  # where the circle's height equals y
        x_flat = np.minimum(x, x_meet)

        def segment(u):  # integral of sqrt(r^2 - t^2) dt from 0 to u
            return 0.5 * (u * np.sqrt(np.maximum(r * r - u * u, 0.0)) + r * r * np.arcsin(u / r))

        return sign * (y * x_flat + segment(x) - segment(x_flat))

    return quadrant(x1, y1) - quadrant(x0, y1) - quadrant(x1, y0) + quadrant(x0, y0)
