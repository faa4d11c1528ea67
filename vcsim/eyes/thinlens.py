"""The thin-lens eye: vcsim's original contract, behind the :class:`~vcsim.eyes.base.Eye` interface.

Approximations: geometric optics, paraxial thin lens at the entrance pupil, isoplanatic (the blur
does not depend on the display point), no diffraction, no higher-order aberrations. The perceived
position of the ray from display point X through pupil point A is (README "The forward model",
thesis Eq. 3.1 expressed on the display plane)

    P = X - A (1 - d_o / d_f)

with d_o the pupil-display distance and d_f the distance the eye is focused at: the ray is extended
to the plane in focus and seen along the chief ray through the pupil centre of that point.
"""

from __future__ import annotations

import math

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes.base import Eye, check_positive
from vcsim.eyes.chromatic_aberration import check_wavelength_nm, chromatic_difference_d

__all__ = ["ThinLensEye"]

SQRT3 = math.sqrt(3.0)


class ThinLensEye(Eye):
    """Thin-lens eye focused at ``focus_mm`` (or with refractive error ``prescription_d``).

    Parameters
    ----------
    pupil_mm : float
        Pupil diameter a.
    distance_mm : float
        Pupil to display plane, d_o.
    focus_mm : float, optional
        Distance the eye is focused at, d_f > 0 (``inf`` allowed), at ``reference_nm``.
    prescription_d : float, optional
        Instead of ``focus_mm``: ``1000/d_o - 1000/d_f`` dioptres (the lens at the pupil that would
        focus the eye on the display; negative for a myopic eye), at ``reference_nm``.
    reference_nm : float, optional
        Wavelength at which focus / prescription hold (default 555 nm).
    wavelength_nm : float, optional
        Wavelength this instance describes (default ``reference_nm``); the focus follows the
        chromatic-eye law (:mod:`vcsim.eyes.chromatic_aberration`).

    Notes
    -----
    ``power_d`` is the dioptric distance of the plane in focus, ``1000 / d_f``: the vergence the eye's
    lens adds to a relaxed emmetropic eye focused at infinity. ``accommodation_d`` is None (the model
    has no crystalline lens). ``refraction()["M"]`` equals ``prescription_d`` (correction at the pupil
    plane, for viewing the display).

    References
    ----------
    Thesis Eq. 3.1 (thin lens), Eq. 3.9 (circle of confusion); README "The forward model".
    """

    model = "thin-lens"

    def __init__(self, pupil_mm: float, distance_mm: float, *, focus_mm: float | None = None,
                 prescription_d: float | None = None, reference_nm: float = 555.0,
                 wavelength_nm: float | None = None):
        self.pupil_mm = check_positive("eye pupil_mm", pupil_mm)
        self.distance_mm = check_positive("eye distance_mm", distance_mm)
        if (focus_mm is None) == (prescription_d is None):
            raise VcsimError("give the eye exactly one of focus_mm or prescription_d")
        if focus_mm is not None:
            vergence = 1000.0 / check_positive("eye focus_mm", focus_mm, allow_inf=True)
        else:
            try:
                rx = float(prescription_d)
            except (TypeError, ValueError):
                raise VcsimError(f"eye prescription_d must be a number, not {prescription_d!r}") from None
            vergence = 1000.0 / self.distance_mm - rx
            if not math.isfinite(rx) or vergence < 0:
                raise VcsimError(f"eye prescription_d = {prescription_d!r} D puts the focus beyond infinity "
                                 f"(at most {1000.0 / self.distance_mm:.4g} D at distance {self.distance_mm:g} mm)")
        self.reference_nm = check_wavelength_nm(reference_nm)
        self.wavelength_nm = self.reference_nm if wavelength_nm is None else check_wavelength_nm(wavelength_nm)
        self._vergence_ref = vergence
        self._vergence = vergence - chromatic_difference_d(self.reference_nm, self.wavelength_nm)
        # the focus as given, for the contract's 1 - d_o/d_f bit for bit (at the reference wavelength)
        self._focus_given = None if focus_mm is None or self.wavelength_nm != self.reference_nm else float(focus_mm)

    # -- focus ---------------------------------------------------------------------------------
    @property
    def focus_vergence_d(self) -> float:
        """``1000 / d_f`` at this wavelength (0: focused at infinity; negative: beyond infinity)."""
        return self._vergence

    @property
    def base_focus_mm(self) -> float:
        """Focus distance of the thin lens itself (``inf`` at zero vergence, negative beyond infinity)."""
        return math.inf if self._vergence == 0 else 1000.0 / self._vergence

    @property
    def focus_mm(self) -> float:
        """Distance the eye is focused at, from the pupil (``inf``; negative = beyond infinity)."""
        return self.base_focus_mm

    @property
    def power_d(self) -> float:
        """Dioptric distance of the focus, ``1000 / focus_mm`` (vergence added to a relaxed emmetrope)."""
        return self._vergence

    @property
    def prescription_d(self) -> float:
        """``1000/d_o - 1000/d_f``: correction at the pupil for the display distance (thin lens only)."""
        return 1000.0 / self.distance_mm - self._vergence

    @property
    def blur_factor(self) -> float:
        """``beta = 1 - d_o / d_f``: pupil offset A maps display point X to ``X - A beta``.

        With the focus given at the reference wavelength, exactly the floating-point value of
        :func:`vcsim.optics.blur_factor` (the renderers' hole sampling relies on it).
        """
        if self._focus_given is not None:
            return 1.0 - self.distance_mm / self._focus_given
        return 1.0 - self.distance_mm * self._vergence / 1000.0

    # -- interface -----------------------------------------------------------------------------
    def landing_xy(self, ax, ay, xx, xy, xp=np):
        """``P = X - A (1 - d_o/d_f)`` per component (operators only: any array module)."""
        b = self.blur_factor
        return xx - ax * b, xy - ay * b

    def wavefront_slope(self, pupil_xy) -> np.ndarray:
        """``-A (1 - d_o/d_f) / d_o``: the defocus slope (display coordinates)."""
        return -np.asarray(pupil_xy, dtype=float) * (self.blur_factor / self.distance_mm)

    def defocus_um(self) -> float:
        """``c_2^0 = -prescription R^2 / (4 sqrt 3)`` (um over the pupil radius R in mm): > 0 when myopic."""
        return -self.prescription_d * self.pupil_radius_mm ** 2 / (4.0 * SQRT3)

    def zernike_um(self, n_terms: int = 28) -> np.ndarray:
        """OSA coefficients (um): only defocus, ``c_2^0`` from the prescription (see :meth:`defocus_um`).

        Parameters
        ----------
        n_terms : int, optional
            Length of the returned vector.

        Returns
        -------
        ndarray
            ``c_0 .. c_{n_terms-1}``.

        References
        ----------
        Thibos, Wheeler & Horner (1997): ``M = -4 sqrt(3) c_2^0 / r^2``.
        """
        c = np.zeros(int(n_terms))
        if n_terms > 4:
            c[4] = self.defocus_um()
        return c

    def refraction(self, field_deg=(0.0, 0.0)) -> dict[str, float]:
        """Sphere = M = ``prescription_d``, no cylinder (exact for this model, at every field angle)."""
        m = self.prescription_d
        return {"M": m, "J0": 0.0, "J45": 0.0, "sphere_d": m, "cylinder_d": 0.0, "axis_deg": 0.0}

    def _params(self) -> dict:
        return {"pupil_mm": self.pupil_mm, "distance_mm": self.distance_mm,
                "focus_mm": math.inf if self._vergence_ref == 0 else 1000.0 / self._vergence_ref,
                "reference_nm": self.reference_nm}

    def at_wavelength(self, nm: float) -> ThinLensEye:
        """The same eye at ``nm``: ``1000/d_f`` shifts by ``-(Rx(nm) - Rx(reference))`` (Thibos et al. 1992).

        Parameters
        ----------
        nm : float
            Wavelength in nanometres.

        Returns
        -------
        ThinLensEye
        """
        return type(self)(**self._params(), wavelength_nm=nm)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(pupil_mm={self.pupil_mm:g}, distance_mm={self.distance_mm:g}, "
                f"focus_mm={self.focus_mm:.6g}, wavelength_nm={self.wavelength_nm:g})")

