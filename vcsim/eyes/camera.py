"""A camera lens as a :class:`~vcsim.eyes.schematic.SchematicEye`: the seed photographed its
prototype through a 50 mm lens (thesis ch. 5/7: Canon EF 50 mm); here a simple singlet.

Approximations: a single biconvex spherical lens of Schott N-BK7 (the real camera lens is a
multi-element design with far less spherical aberration), stop at the front vertex (so the entrance
pupil is the stop itself), flat sensor at the paraxial image of the focus plane.
"""

from __future__ import annotations

import math

from vcsim.errors import VcsimError
from vcsim.eyes.base import check_positive
from vcsim.eyes.materials import get_material
from vcsim.eyes.schematic import SchematicEye

__all__ = ["camera_singlet"]


def camera_singlet(*, focal_mm: float = 50.0, f_number: float = 8.0, distance_mm: float = 250.0,
                   focus_mm: float | None = None, wavelength_nm: float = 555.0, thickness_mm: float = 4.0,
                   glass: str = "N-BK7", design_nm: float = 587.56) -> SchematicEye:
    """An equiconvex singlet camera of focal length ``focal_mm`` at ``f_number``.

    Parameters
    ----------
    focal_mm : float, optional
        Paraxial focal length at ``design_nm`` (the radii are solved from the thick-lens formula
        ``P = 2 (n-1)/R - (n-1)^2 t / (n R^2)``).
    f_number : float, optional
        Entrance-pupil diameter is ``focal_mm / f_number``.
    distance_mm : float, optional
        Entrance pupil (stop) to display.
    focus_mm : float, optional
        Plane the sensor is conjugate to (default: the display, ``distance_mm``).
    wavelength_nm : float, optional
        Wavelength of this instance.
    thickness_mm : float, optional
        Centre thickness.
    glass : str, optional
        A registered glass name (``N-BK7``, ``F2``).
    design_nm : float, optional
        Wavelength the focal length is specified at (the d line).

    Returns
    -------
    SchematicEye
        Named ``"camera"``; ``accommodation_d`` is None.

    References
    ----------
    Thick-lens power: Hecht, *Optics* (5th ed.), Eq. 6.2. Schott N-BK7 Sellmeier data sheet.
    """
    f = check_positive("focal_mm", focal_mm)
    big_n = check_positive("f_number", f_number)
    t = check_positive("thickness_mm", thickness_mm)
    n = get_material(glass).index(design_nm)
    p = 1.0 / f
    disc = 1.0 - t * p / n
    if disc <= 0:
        raise VcsimError(f"a {t:g} mm thick {glass} singlet cannot reach f = {f:g} mm")
    u = n * (1.0 - math.sqrt(disc)) / ((n - 1.0) * t)     # 1/R
    r = 1.0 / u
    rows = [
        {"name": "stop", "is_stop": True, "thickness_mm": 0.0},
        {"name": "lens front", "radius_mm": r, "thickness_mm": t, "material": glass},
        {"name": "lens back", "radius_mm": -r, "thickness_mm": f},
        {"name": "sensor"},
    ]
    return SchematicEye.from_table(rows, pupil_mm=f / big_n, distance_mm=distance_mm,
                                   wavelength_nm=wavelength_nm,
                                   focus_mm=distance_mm if focus_mm is None else focus_mm, name="camera")
