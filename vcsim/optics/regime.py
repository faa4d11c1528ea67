"""Name the regimes where light-field prefiltering is ill-posed, instead of printing a bare number.

Each flag is one line a person can act on. The thresholds, and where they come from:

* ``VIEWS_ILL = 1.1`` views in the pupil (along one axis): below it the problem is
  *ill-conditioned*. The thesis' Fig. 7.2 shows the condition number of P dropping sharply as
  the views entering the pupil pass ~1.1-1.3 and only slow gains past ~1.7-1.9; with fewer than
  one view some pupil positions see a single ray per pinhole, so there is too little angular
  variety to undo the blur. ``VIEWS_MARGINAL = 1.3``: between the two the solve is *marginal*.
  (Our own ``vcsim figure conditioning`` finds the condition number falling smoothly with the
  views, without the thesis' knee; the thresholds are the thesis'.)
* a pupil smaller than the view spacing (paraxially the same as < 1 view, named separately
  because it is the designer's knob: the pupil, or the gap / pitch / distance that set the spacing).
* ``KERNEL_HUGE_FRACTION = 0.25``: *huge defocus* when the blur kernel (the circle of
  confusion, in light-field pixels) exceeds a quarter of the display's short side: the cells a
  kernel's width from the edges (where the image darkens and is judged out) then cover most of
  the display, and the interior the metrics judge is small or empty.
* *misaligned eye*: an eye evaluated away from the position the pattern was solved for. The
  error is periodic in the viewing-zone period Z = k x view spacing (moving by Z shows the
  neighbouring pinhole's views, the image shifted by one cell); flagged when the eye is more than
  ``MISALIGNED_VIEW_FRACTION = 0.5`` of a view spacing from every solved position (rays then land
  on a neighbouring pixel), with the offset as a fraction of Z.
* ``DIFFRACTION_VIEW_FRACTION = 0.5``: *diffraction blurs views* when a pinhole's diffraction angle
  λ/s exceeds half the angle a view spans, n p / g (:func:`vcsim.optics.diffraction_report`): the
  views then blur into their neighbours by more than half their width, and the geometric model
  (both halves of vcsim) over-states the angular selectivity the prefilter relies on. Geometric
  agreement of render and model says nothing about such hardware. (The iPod prototype in air:
  0.51; with its acrylic spacer: 0.34.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from vcsim.config import DisplayConfig
from vcsim.optics.datasheet import diffraction_report
from vcsim.optics.geometric import circle_of_confusion_mm, view_spacing_mm, viewing_zone_mm, views_in_pupil

VIEWS_ILL = 1.1
VIEWS_MARGINAL = 1.3
KERNEL_HUGE_FRACTION = 0.25
MISALIGNED_VIEW_FRACTION = 0.5
DIFFRACTION_VIEW_FRACTION = 0.5


def regime_flags(cfg: DisplayConfig) -> list[str]:
    """The ill-posed regimes ``cfg`` (display + eye) is in; empty when none."""
    flags = []
    views = views_in_pupil(cfg)
    spacing = view_spacing_mm(cfg)
    if views < VIEWS_ILL:
        flags.append(f"ill-conditioned: {views:.2f} views in pupil (thesis Fig. 7.2: conditioning "
                     f"collapses below ~{VIEWS_ILL})")
    elif views < VIEWS_MARGINAL:
        flags.append(f"marginal conditioning: {views:.2f} views in pupil (thesis Fig. 7.2: "
                     f"conditioning improves sharply up to ~{VIEWS_MARGINAL})")
    if cfg.eye.pupil_mm < spacing:
        flags.append(f"pupil smaller than the view spacing: {cfg.eye.pupil_mm:.2f} mm < {spacing:.2f} mm")
    kernel = circle_of_confusion_mm(cfg.eye) / cfg.pinhole_pitch_mm
    short = min(cfg.lightfield_width, cfg.lightfield_height)
    if kernel > KERNEL_HUGE_FRACTION * short:
        flags.append(f"huge defocus: blur kernel {kernel:.1f} light-field px exceeds a quarter of the "
                     f"display's {short} px short side")
    d = diffraction_report(cfg)
    if d["diffraction_to_view_ratio"] > DIFFRACTION_VIEW_FRACTION:
        flags.append(f"diffraction blurs views: a {1e3 * cfg.mask.pinhole_size_mm:.0f} um hole spreads "
                     f"{d['wavelength_nm']:.0f} nm light over {d['diffraction_angle_mrad']:.1f} mrad, "
                     f"{d['diffraction_to_view_ratio']:.2f} of a view's {d['view_angle_mrad']:.1f} mrad (Fresnel "
                     f"number {d['fresnel_number']:.2f}); "
                     + ("modelled by the wave optics (optics.diffraction = wave)" if cfg.optics.diffraction == "wave"
                        else "the geometric model over-states the angular selectivity "
                             "(optics.diffraction = wave models it)"))
    return flags


def misalignment_flags(cfg: DisplayConfig, solved_offsets_mm: Sequence[tuple[float, float]],
                       eye_offset_mm: tuple[float, float]) -> list[str]:
    """Flag an eye at ``eye_offset_mm`` (x, y) seeing a pattern solved for ``solved_offsets_mm``.

    ``solved_offsets_mm``: the eye position(s) the pattern was solved for (one for a plain
    solve, several for a stacked one). The nearest one counts.
    """
    spacing, zone = view_spacing_mm(cfg), viewing_zone_mm(cfg)
    ex, ey = eye_offset_mm
    nearest = min(solved_offsets_mm, key=lambda s: math.hypot(ex - s[0], ey - s[1]))
    dx, dy = ex - nearest[0], ey - nearest[1]
    miss = math.hypot(dx, dy)
    if miss <= MISALIGNED_VIEW_FRACTION * spacing:
        return []
    return [f"misaligned eye: offset {miss:.1f} mm is {miss / zone:.2f} of the viewing-zone period "
            f"({zone:.1f} mm)"]
