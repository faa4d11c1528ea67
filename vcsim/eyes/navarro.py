"""The Navarro schematic eye: accommodation-dependent, aspheric, dispersive (ray-traced).

Navarro, Santamaria & Bescos, "Accommodation-dependent model of the human eye with aspherics",
JOSA A 2, 1273-1281 (1985); wide-angle version (spherical retina, vitreous chosen for emmetropia at
543 nm) Escudero-Sanz & Navarro, "Off-axis aberrations of a wide-angle schematic eye model",
JOSA A 16, 1881-1891 (1999).

Unaccommodated surfaces (radius R mm, conic k, thickness to the next surface mm, medium after):

=================  ========  ========  =========  ===========
surface            R         k         thickness  medium
=================  ========  ========  =========  ===========
cornea front        7.72     -0.26      0.55      cornea
cornea back         6.50      0         3.05      aqueous
iris (stop)         plane     -         0         aqueous
lens front         10.2      -3.1316    4.0       lens
lens back          -6.0      -1.0      16.3203    vitreous
retina            -12.0       0          -          -
=================  ========  ========  =========  ===========

Accommodation A (dioptres, Navarro 1985 Table 4 / Eqs. 9-14; ``ln`` natural):
``R_lens_front = 10.2 - 1.75 ln(A+1)``, ``R_lens_back = -6.0 + 0.2294 ln(A+1)``,
``aqueous = 3.05 - 0.05 ln(A+1)``, ``lens thickness = 4.0 + 0.1 ln(A+1)``,
``k_front = -3.1316 - 0.34 ln(A+1)``, ``k_back = -1.0 - 0.125 ln(A+1)``,
``n_lens = n_lens(lambda) + 9e-5 (10 A + A^2)``. The vitreous (and so the axial length 23.9203 mm) is
fixed, as in the model.

Dispersion (Navarro 1985 Eq. 15 and Table 3, Herzberger-type interpolation):
``n(lambda) = a1 n(365) + a2 n(486.1) + a3 n(656.3) + a4 n(1014)``,
``a_i = A0_i + A1_i lambda^2 + P_i L + R_i L^2``, ``L = 1 / (lambda^2 - 0.1673^2)``, lambda in um.
It reproduces Escudero-Sanz & Navarro's Table 1 indices at 458, 543, 589.3 and 632.8 nm to 1e-4
(e.g. 543 nm: 1.3777, 1.3391, 1.4222, 1.3377).

Verification of every number is listed in the report accompanying this module (sources: visisipy
``NavarroGeometry``/``NavarroMaterials*``, optiland ``NavarroWideAngleEye`` and its paraxial test
values, ISETBio ``navarroLensCreate``/``getNavarroRefractiveIndices``, SpikeFinder
``NavarroRefractiveIndices``, a MATLAB ``mb.body.Navarro`` checked against the 1985 tables).

Approximations: homogeneous lens (the real lens has a gradient index), centred surfaces, geometric
optics; the 1985 formulas are fits for 0-10 D.
"""

from __future__ import annotations

import math

from scipy.optimize import brentq

from vcsim.errors import VcsimError
from vcsim.eyes.chromatic_aberration import check_wavelength_nm
from vcsim.eyes.gaze import Gaze
from vcsim.eyes.materials import navarro_medium as medium
from vcsim.eyes.schematic import SchematicEye
from vcsim.eyes.surfaces import OpticalSystem, Surface
from vcsim.eyes.traced_wavefront import FAR_MM, TracedSystem, best_focus, defocus_at

__all__ = ["VITREOUS_MM", "accommodation_for_focus", "navarro_eye", "navarro_surfaces"]

VITREOUS_MM = 16.3203  # Escudero-Sanz & Navarro (1999): emmetropic at 543 nm
VITREOUS_1985_MM = 16.40398  # Navarro et al. (1985) unaccommodated, 589.3 nm indices of its Table 1
MAX_ACCOMMODATION_D = 10.0


def _check_accommodation(a: float, max_d: float) -> float:
    try:
        a = float(a)
    except (TypeError, ValueError):
        raise VcsimError(f"eye accommodation_d must be a number, not {a!r}") from None
    if not (math.isfinite(a) and 0.0 <= a <= max_d):
        raise VcsimError(f"eye accommodation_d must be within 0-{max_d:g} D (Navarro model), not {a:g}")
    return a


def navarro_surfaces(accommodation_d: float = 0.0, *, vitreous_mm: float = VITREOUS_MM) -> list[Surface]:
    """The Navarro eye's surfaces (cornea vertex first, retina last) for accommodation A.

    Parameters
    ----------
    accommodation_d : float, optional
        A in dioptres (0-10).
    vitreous_mm : float, optional
        Lens back to retina (16.3203: Escudero-Sanz & Navarro 1999; 16.40398: Navarro 1985 at
        589.3 nm). A longer vitreous makes an axially myopic eye.

    Returns
    -------
    list of Surface

    References
    ----------
    Navarro et al., JOSA A 2, 1273 (1985), Tables 1 and 4; Escudero-Sanz & Navarro, JOSA A 16, 1881
    (1999), Table 1.
    """
    a = _check_accommodation(accommodation_d, MAX_ACCOMMODATION_D)
    if not (math.isfinite(vitreous_mm) and vitreous_mm > 0):
        raise VcsimError(f"vitreous_mm must be positive, not {vitreous_mm!r}")
    ln = math.log(a + 1.0)
    return [
        Surface(7.72, -0.26, 0.55, medium("cornea"), name="cornea front"),
        Surface(6.50, 0.0, 3.05 - 0.05 * ln, medium("aqueous"), name="cornea back"),
        Surface(math.inf, 0.0, 0.0, medium("aqueous"), is_stop=True, name="iris"),
        Surface(10.2 - 1.75 * ln, -3.1316 - 0.34 * ln, 4.0 + 0.1 * ln, medium("lens", a), name="lens front"),
        Surface(-6.0 + 0.2294 * ln, -1.0 - 0.125 * ln, float(vitreous_mm), medium("vitreous"), name="lens back"),
        Surface(-12.0, 0.0, 0.0, None, name="retina"),
    ]


def accommodation_for_focus(focus_mm: float, wavelength_nm: float = 555.0, *, pupil_mm: float = 6.0,
                            vitreous_mm: float = VITREOUS_MM,
                            max_accommodation_d: float = MAX_ACCOMMODATION_D) -> float:
    """The Navarro eye's accommodation A whose best focus -- no Zernike defocus c(2,0) over the
    ``pupil_mm`` pupil (:mod:`vcsim.eyes.traced_wavefront`) -- lies ``focus_mm`` in front of its
    entrance pupil (``inf`` allowed). One-line :class:`VcsimError` if it needs A < 0 (beyond the
    far point) or more than ``max_accommodation_d``."""
    nm, max_d = check_wavelength_nm(wavelength_nm), float(max_accommodation_d)
    try:
        f = float(focus_mm)
    except (TypeError, ValueError):
        raise VcsimError(f"eye focus_mm must be a number, not {focus_mm!r}") from None
    if not f > 0:
        raise VcsimError(f"eye focus_mm must be positive, not {focus_mm!r}")
    distance = FAR_MM if math.isinf(f) else f

    def trial(a):
        return TracedSystem(OpticalSystem(navarro_surfaces(a, vitreous_mm=vitreous_mm)), nm, pupil_mm, "navarro")

    def defocus(a):            # > 0: the eye focuses nearer than the object (too much accommodation)
        return defocus_at(trial(a), distance)
    relaxed, full = defocus(0.0), defocus(max_d)
    if relaxed > 0:
        vergence = best_focus(trial(0.0))
        far = math.inf if vergence == 0 else 1000.0 / vergence
        raise VcsimError(f"the Navarro eye cannot focus at {f:g} mm: it would need negative accommodation "
                         f"(its far point is {far:.4g} mm at {nm:g} nm with a {pupil_mm:g} mm pupil)")
    if full < 0:
        raise VcsimError(f"the Navarro eye cannot focus at {f:g} mm: it needs more than {max_d:g} D of "
                         "accommodation")
    return brentq(defocus, 0.0, max_d, xtol=1e-12, rtol=1e-14)


def navarro_eye(pupil_mm: float = 6.0, distance_mm: float = 250.0, *, accommodation_d: float | None = None,
                focus_mm: float | None = None, wavelength_nm: float = 555.0, vitreous_mm: float = VITREOUS_MM,
                max_accommodation_d: float = MAX_ACCOMMODATION_D, gaze: Gaze | None = None) -> SchematicEye:
    """The Navarro schematic eye as a :class:`~vcsim.eyes.schematic.SchematicEye`.

    Parameters
    ----------
    pupil_mm : float, optional
        Entrance-pupil diameter (the iris is sized by the paraxial pupil magnification).
    distance_mm : float, optional
        Entrance pupil to display.
    accommodation_d : float, optional
        Accommodation A (0 to ``max_accommodation_d``); default 0 unless ``focus_mm`` is given.
    focus_mm : float, optional
        Instead of A: the distance from the entrance pupil to focus at; A is solved so that the
        eye's best focus is there (:func:`accommodation_for_focus`; one line if it needs A < 0 or
        A > max).
    wavelength_nm : float, optional
        Default 555 nm (the unaccommodated eye is then ~0.05 D hyperopic: it is emmetropic at 543).
    vitreous_mm : float, optional
        See :func:`navarro_surfaces`.
    max_accommodation_d : float, optional
        Upper limit for A (10 D, the range of the 1985 fits).
    gaze : Gaze, optional
        The eye's pose (:mod:`vcsim.eyes.gaze`).

    Returns
    -------
    SchematicEye
        ``at_wavelength`` keeps the accommodation.

    References
    ----------
    Navarro, Santamaria & Bescos, JOSA A 2, 1273 (1985); Escudero-Sanz & Navarro, JOSA A 16, 1881 (1999).
    """
    nm = check_wavelength_nm(wavelength_nm)
    max_d = float(max_accommodation_d)
    if not (math.isfinite(max_d) and 0 <= max_d <= MAX_ACCOMMODATION_D):
        raise VcsimError(f"max_accommodation_d must be within 0-{MAX_ACCOMMODATION_D:g} D")
    if accommodation_d is not None and focus_mm is not None:
        raise VcsimError("give the Navarro eye accommodation_d or focus_mm, not both")
    if focus_mm is not None:
        acc = accommodation_for_focus(focus_mm, nm, pupil_mm=pupil_mm, vitreous_mm=vitreous_mm,
                                      max_accommodation_d=max_d)
    else:
        acc = _check_accommodation(0.0 if accommodation_d is None else accommodation_d, max_d)

    def rebuild(new_nm: float) -> SchematicEye:
        return navarro_eye(pupil_mm, distance_mm, accommodation_d=acc, wavelength_nm=new_nm,
                           vitreous_mm=vitreous_mm, max_accommodation_d=max_d, gaze=gaze)

    return SchematicEye(navarro_surfaces(acc, vitreous_mm=vitreous_mm), pupil_mm=pupil_mm,
                        distance_mm=distance_mm, wavelength_nm=nm, accommodation_d=acc, name="navarro",
                        gaze=gaze, rebuild=rebuild)
