"""Pluggable eye models: thin lens, Zernike wavefront, ray-traced schematic (Navarro) eye.

Every model is an :class:`Eye`: ``landing(A, X)`` (where the ray from display point X through
entrance-pupil point A is perceived), ``zernike_um(n)``, ``refraction()``, ``power_d``, ``focus_mm``,
``accommodation_d``, ``at_wavelength(nm)``. Models are built from plain parameters (no vcsim
configuration objects); :func:`make_eye` maps a model name and keyword arguments to one.

Modules: :mod:`~vcsim.eyes.zernike` (OSA polynomials, fits, power vectors), :mod:`~vcsim.eyes.base`
(the interface), :mod:`~vcsim.eyes.thinlens`, :mod:`~vcsim.eyes.zernike_eye`,
:mod:`~vcsim.eyes.surfaces` (conic ray tracing, paraxial optics), :mod:`~vcsim.eyes.schematic`,
:mod:`~vcsim.eyes.navarro`, :mod:`~vcsim.eyes.camera`, :mod:`~vcsim.eyes.chromatic`,
:mod:`~vcsim.eyes.cells` (pupil-cell slope linearisation), :mod:`~vcsim.eyes.psf`.
"""

from __future__ import annotations

from vcsim.errors import VcsimError
from vcsim.eyes.base import Eye
from vcsim.eyes.camera import camera_singlet
from vcsim.eyes.cells import CellSlopes, pupil_cell_slopes
from vcsim.eyes.navarro import navarro_eye, navarro_surfaces
from vcsim.eyes.psf import PSF, encircled_energy, eye_fourier_psf, fourier_psf, geometric_psf
from vcsim.eyes.schematic import SchematicEye, surfaces_from_table
from vcsim.eyes.thinlens import ThinLensEye
from vcsim.eyes.zernike_eye import ZernikeEye

__all__ = [
    "MODELS", "PSF", "CellSlopes", "Eye", "SchematicEye", "ThinLensEye", "ZernikeEye", "camera_singlet",
    "encircled_energy", "eye_fourier_psf", "fourier_psf", "geometric_psf", "make_eye", "navarro_eye",
    "navarro_surfaces", "pupil_cell_slopes", "surfaces_from_table",
]

MODELS = ("thin-lens", "zernike", "schematic")


def make_eye(model: str, **params) -> Eye:
    """Build an eye model from plain parameters (the future ``[eye] model = ...`` switch).

    Parameters
    ----------
    model : {"thin-lens", "zernike", "schematic"}
        ``thin-lens``: :class:`ThinLensEye` (pupil_mm, distance_mm, focus_mm | prescription_d,
        reference_nm, wavelength_nm). ``zernike``: :class:`ZernikeEye` (the same plus zernike_um,
        cylinder_d, axis_deg). ``schematic``: :func:`navarro_eye` (pupil_mm, distance_mm,
        accommodation_d | focus_mm, wavelength_nm, vitreous_mm, mapping), or, with ``surfaces=[{...},
        ...]``, :meth:`SchematicEye.from_table` (pupil_mm, distance_mm, wavelength_nm, focus_mm, name,
        mapping).
    **params
        Keyword arguments of the chosen constructor.

    Returns
    -------
    Eye

    Raises
    ------
    VcsimError
        For an unknown model or parameter (one line).
    """
    try:
        if model == "thin-lens":
            return ThinLensEye(**params)
        if model == "zernike":
            return ZernikeEye(**params)
        if model == "schematic":
            if "surfaces" in params:
                rows = params.pop("surfaces")
                return SchematicEye.from_table(rows, **params)
            return navarro_eye(**params)
    except TypeError as exc:
        raise VcsimError(f"eye model {model!r}: {exc}") from None
    raise VcsimError(f"unknown eye model {model!r} (one of {', '.join(MODELS)})")
