"""Optics of the display and the eye, below the projection.

* :mod:`~vcsim.optics.geometric` -- geometric optics in millimetres: the thin-lens eye's blur
  (thesis Eq. 3.9), views in the pupil, Snell refraction in the spacer, bandwidths (Eqs. 6.2-6.4),
  disk / rectangle overlaps;
* :mod:`~vcsim.optics.wave` -- the pinholes' diffraction: the square hole's Wigner kernel and its
  closed forms (scalar, paraxial at the hole);
* :mod:`~vcsim.optics.regime` -- the ill-posed regimes a display is in (flags);
* :mod:`~vcsim.optics.datasheet` -- the figures ``vcsim info`` prints.

The geometric functions are importable from ``vcsim.optics`` directly.
"""

from vcsim.optics.datasheet import diffraction_report, geometry_report
from vcsim.optics.geometric import (
    JINC_FIRST_ZERO,
    bandwidths,
    blur_factor,
    circle_of_confusion_mm,
    cycles_per_degree,
    disk_rect_area,
    focus_for_blur,
    pinhole_area_mm2,
    refracted_offset,
    refracted_offset_slope,
    view_spacing_mm,
    viewing_zone_mm,
    views_in_pupil,
)

__all__ = ["JINC_FIRST_ZERO", "bandwidths", "blur_factor", "circle_of_confusion_mm", "cycles_per_degree",
           "diffraction_report", "disk_rect_area", "focus_for_blur", "geometry_report", "pinhole_area_mm2",
           "refracted_offset", "refracted_offset_slope", "view_spacing_mm", "viewing_zone_mm", "views_in_pupil"]
