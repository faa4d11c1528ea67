"""Pluggable eye models: thin lens, Zernike wavefront, ray-traced schematic (Navarro) eye.

Every model is an :class:`Eye`: ``landing(A, X)`` (where the ray from display point X through
entrance-pupil point A is perceived), ``zernike_um(n)``, ``refraction()``, ``power_d``, ``focus_mm``,
``accommodation_d``, ``at_wavelength(nm)``. Models are built from plain parameters (no vcsim
configuration objects); :func:`make_eye` maps a model name and keyword arguments to one, and
:func:`eye_model` a configuration's ``[eye]`` section (:mod:`~vcsim.eyes.build`).

Modules: :mod:`~vcsim.eyes.zernike` (OSA polynomials, fits, power vectors), :mod:`~vcsim.eyes.base`
(the interface), :mod:`~vcsim.eyes.thinlens`, :mod:`~vcsim.eyes.zernike_eye`,
:mod:`~vcsim.eyes.surfaces` (conic ray tracing, paraxial optics), :mod:`~vcsim.eyes.schematic`,
:mod:`~vcsim.eyes.navarro`, :mod:`~vcsim.eyes.camera`, :mod:`~vcsim.eyes.chromatic_aberration`,
:mod:`~vcsim.eyes.cells` (pupil-cell slope linearisation), :mod:`~vcsim.eyes.psf`.
"""

from __future__ import annotations

from vcsim.eyes.base import Eye
from vcsim.eyes.build import MODELS, eye_model, make_eye
from vcsim.eyes.camera import camera_singlet
from vcsim.eyes.cells import CellSlopes, pupil_cell_slopes
from vcsim.eyes.navarro import navarro_eye, navarro_surfaces
from vcsim.eyes.psf import PSF, encircled_energy, eye_fourier_psf, fourier_psf, geometric_psf
from vcsim.eyes.schematic import SchematicEye, surfaces_from_table
from vcsim.eyes.thinlens import ThinLensEye
from vcsim.eyes.zernike_eye import ZernikeEye

__all__ = [
    "MODELS", "PSF", "CellSlopes", "Eye", "SchematicEye", "ThinLensEye", "ZernikeEye", "camera_singlet",
    "encircled_energy", "eye_fourier_psf", "eye_model", "fourier_psf", "geometric_psf", "make_eye", "navarro_eye",
    "navarro_surfaces", "pupil_cell_slopes", "surfaces_from_table",
]
