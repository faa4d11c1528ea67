"""Longitudinal chromatic aberration of the human eye: the "chromatic eye" reduced-eye law.

Thibos, Ye, Zhang & Bradley, "The chromatic eye: a new reduced-eye model of ocular chromatic
aberration in humans", Appl. Opt. 31, 3594-3600 (1992). A single refracting surface of radius
``r = 5.55 mm`` separating air from a water-like medium of index ``n(lambda) = a + b / (lambda - c)``
(``a = 1.320535``, ``b = 0.004685 um``, ``c = 0.214102 um``, ``n_D = 1.333``) gives the chromatic
difference of refraction

    Rx(lambda) = p - q / (lambda - c),   q = b / (n_D r) = 0.63346 D um,   c = 0.21410 um,

in dioptres (lambda in micrometres). Only differences enter here, so the constant p (which places the
zero near 589 nm; ISETCam uses 1.7312 for a 580 nm zero) cancels. ``Rx`` is the refraction — the
correcting-lens power — so the eye is more myopic (Rx more negative) at short wavelengths:
``Rx(400) - Rx(589) = -1.72 D``.

Numbers verified against ISETBio ``wvfLCAFromWavelengthDifference`` ("thibosPaper": a, b, c, r, n_D
above, and its documented example -1.7174 D for 589 -> 400 nm) and ISETCam ``humanWaveDefocus``
(q = 0.63346, c = 0.21410). Valid over the visible range (the fit spans about 400-700 nm).
"""

from __future__ import annotations

import math

from vcsim.errors import VcsimError

__all__ = ["THIBOS_C_UM", "THIBOS_Q_D_UM", "chromatic_difference_d", "check_wavelength_nm"]

THIBOS_Q_D_UM = 0.63346  # dioptre * micrometre
THIBOS_C_UM = 0.21410  # micrometre
WAVELENGTH_RANGE_NM = (350.0, 1100.0)


def check_wavelength_nm(nm: float) -> float:
    """The wavelength as a float, or a one-line :class:`VcsimError` outside 350-1100 nm.

    Parameters
    ----------
    nm : float

    Returns
    -------
    float
    """
    try:
        nm = float(nm)
    except (TypeError, ValueError):
        raise VcsimError(f"wavelength must be a number of nanometres, not {nm!r}") from None
    lo, hi = WAVELENGTH_RANGE_NM
    if not (math.isfinite(nm) and lo <= nm <= hi):
        raise VcsimError(f"wavelength must be within {lo:g}-{hi:g} nm, not {nm:g}")
    return nm


def chromatic_difference_d(from_nm: float, to_nm: float) -> float:
    """Change of the eye's refraction ``Rx(to) - Rx(from)`` in dioptres (Thibos et al. 1992).

    Parameters
    ----------
    from_nm, to_nm : float
        Wavelengths in nanometres.

    Returns
    -------
    float
        Dioptres; negative when ``to_nm`` is shorter (the eye is more myopic in blue). An eye focused
        at ``d_f`` at ``from_nm`` focuses at ``1000 / (1000/d_f - Rx(to) + Rx(from))`` at ``to_nm``.

    References
    ----------
    Thibos, Ye, Zhang & Bradley, Appl. Opt. 31, 3594 (1992), the chromatic-eye reduced-eye formula.
    """
    a = check_wavelength_nm(from_nm) * 1e-3
    b = check_wavelength_nm(to_nm) * 1e-3
    return THIBOS_Q_D_UM * (1.0 / (a - THIBOS_C_UM) - 1.0 / (b - THIBOS_C_UM))
