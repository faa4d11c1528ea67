"""The display's datasheet, what ``vcsim info`` prints: the geometry a designer asks first and how
much the pinholes' diffraction blurs the views (:func:`geometry_report`)."""

from __future__ import annotations

from vcsim.config import DisplayConfig
from vcsim.optics.geometric import (
    bandwidths,
    blur_factor,
    circle_of_confusion_mm,
    cycles_per_degree,
    pinhole_area_mm2,
    view_spacing_mm,
    viewing_zone_mm,
    views_in_pupil,
)


def geometry_report(cfg: DisplayConfig) -> dict[str, float | int]:
    """The figures ``vcsim info`` prints: stable snake_case keys, units in the names.

    Parameters
    ----------
    cfg : DisplayConfig

    Returns
    -------
    dict
        Views in the pupil, view spacing and viewing-zone period (mm), defocus (D), circle of
        confusion (mm, light-field px, panel px), resolutions and size, and the bandwidths of a
        conventional display, a virtual plane and light-field prefiltering (cycles/mm, cycles/deg).

    References
    ----------
    Huang, thesis Eqs. 3.9 (blur), 6.2-6.4 (bandwidths).
    """
    coc = circle_of_confusion_mm(cfg.eye)
    d_o = cfg.eye.distance_mm
    band = bandwidths(cfg)
    report = {
        "views_in_pupil": views_in_pupil(cfg),
        "view_spacing_mm": view_spacing_mm(cfg),
        "viewing_zone_mm": viewing_zone_mm(cfg),
        "defocus_diopters": cfg.eye.prescription_d,
        "focus_mm": cfg.eye.focus_mm,
        "blur_factor": blur_factor(cfg.eye),
        "coc_display_mm": coc,
        "coc_lightfield_px": coc / cfg.pinhole_pitch_mm,
        "coc_panel_px": coc / cfg.panel.pitch_mm,
        "lightfield_width": cfg.lightfield_width,
        "lightfield_height": cfg.lightfield_height,
        "panel_width_px": cfg.panel.width_px,
        "panel_height_px": cfg.panel.height_px,
        "display_width_mm": cfg.width_mm,
        "display_height_mm": cfg.height_mm,
        "pinhole_pitch_mm": cfg.pinhole_pitch_mm,
        "mask_open_fraction": pinhole_area_mm2(cfg.mask) / cfg.pinhole_pitch_mm**2,
    }
    for name, cpmm in band.items():
        report[f"bandwidth_{name}_cpmm"] = cpmm
        report[f"bandwidth_{name}_cpd"] = cycles_per_degree(cpmm, d_o)
    report.update(diffraction_report(cfg))
    return report


def diffraction_report(cfg: DisplayConfig) -> dict[str, float]:
    """How much a pinhole's diffraction blurs the views (scalar, paraxial, at the eye's wavelength).

    ``diffraction_angle_mrad`` = λ/s: the angular half-width to the first zero of a square hole's
    Fraunhofer pattern, in air (the eye's side). ``view_angle_mrad`` = n p / g: the angle one panel
    pixel spans seen through the hole, refracted into air (paraxial Snell). Their ratio, λ g / (n s
    p), is the fraction of a view's width the diffraction spreads over (the same inside the
    spacer). ``fresnel_number`` = (s/2)² / (λ g / n): the hole seen from the panel across the
    spacer; ~1 is neither the Fraunhofer (<< 1) nor the geometric (>> 1) limit.
    """
    lam = cfg.eye.wavelength_nm * 1e-6
    s, p = cfg.mask.pinhole_size_mm, cfg.panel.pitch_mm
    g, n = cfg.spacer.gap_mm, cfg.spacer.index
    diffraction, view = lam / s, n * p / g
    return {"wavelength_nm": cfg.eye.wavelength_nm, "fresnel_number": (s / 2) ** 2 / (lam * g / n),
            "diffraction_angle_mrad": 1e3 * diffraction, "view_angle_mrad": 1e3 * view,
            "diffraction_to_view_ratio": diffraction / view}
