"""The Zernike eye: a thin lens plus a measured wavefront error as a thin phase plate at the pupil.

Approximations: geometric optics; the wavefront error W acts at the entrance pupil (a thin phase
plate, as in thesis Sec. 8.2 / Fig. 8.3); ray slopes are tangents (``(dW/dx, dW/dy, 1)``, the same
small-angle form as the thin-lens contract); isoplanatic (W is the on-axis wavefront, used for every
display point); the higher-order coefficients are taken as wavelength independent (only defocus
follows the chromatic-eye law).

Landing. OSA's W is the error of the wavefront *leaving* the eye from a retinal point (positive where
it is ahead, Thibos et al. 2002); rays leave along its normal, with slope ``-grad W`` added to the thin
lens's. Reversing the ray from display point X through pupil point A, the retinal point it reaches
is the one whose outgoing ray through A has direction ``(X - A)/d_o``; that retinal point is seen
along its chief ray, which meets the display at the perceived position

    P = X - A (1 - d_o / d_f) + d_o grad W(A)

(display coordinates; ``grad W`` converted from OSA by :func:`vcsim.eyes.zernike.display_to_osa`).
Pure defocus ``c_2^0`` is therefore exactly the thin lens whose prescription differs by
``M = -4 sqrt(3) c_2^0 / r^2``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk
from vcsim.eyes.thinlens import ThinLensEye

__all__ = ["ZernikeEye"]


class ZernikeEye(ThinLensEye):
    """Thin lens focused at ``focus_mm`` plus an OSA wavefront error over the entrance pupil.

    Parameters
    ----------
    pupil_mm, distance_mm, focus_mm, prescription_d, reference_nm, wavelength_nm
        As :class:`~vcsim.eyes.thinlens.ThinLensEye` (the base thin lens). Give neither focus nor
        prescription for a base lens focused on the display.
    zernike_um : sequence of float, optional
        OSA coefficients ``[c_0, c_1, ...]`` in micrometres over the pupil radius ``pupil_mm / 2``
        (OSA orientation, ``x`` = the examiner's right). Defocus here adds to the base lens.
    cylinder_d, axis_deg : float, optional
        A clinical cylinder (either sign) and its axis (degrees, TABO: counter-clockwise from OSA +x
        as the examiner sees it), added as the power-vector terms ``J0 = -(C/2) cos 2 axis``,
        ``J45 = -(C/2) sin 2 axis`` (coefficients ``c_2^2``, ``c_2^-2``); the spherical equivalent is
        unchanged, so the base focus becomes the circle of least confusion.

    Notes
    -----
    ``focus_mm`` and ``power_d`` are those of the spherical equivalent (``1000/focus = 1000/d_f - M_w``
    with ``M_w`` the wavefront's own ``M``); ``base_focus_mm`` is the thin lens's. The coefficients are
    defined over this pupil: a different pupil needs rescaled coefficients (not done here).

    References
    ----------
    Thesis Sec. 3.1.2 and ch. 8 (Eqs. 8.1-8.8); ANSI Z80.28-2004; Thibos et al., J. Refract. Surg. 18,
    S652 (2002); Thibos, Wheeler & Horner, Optom. Vis. Sci. 74, 367 (1997).
    """

    model = "zernike"

    def __init__(self, pupil_mm: float, distance_mm: float, *, focus_mm: float | None = None,
                 prescription_d: float | None = None, zernike_um: Sequence[float] = (),
                 cylinder_d: float = 0.0, axis_deg: float = 0.0, reference_nm: float = 555.0,
                 wavelength_nm: float | None = None):
        if focus_mm is None and prescription_d is None:
            prescription_d = 0.0
        super().__init__(pupil_mm, distance_mm, focus_mm=focus_mm, prescription_d=prescription_d,
                         reference_nm=reference_nm, wavelength_nm=wavelength_nm)
        c = np.asarray(zernike_um if zernike_um is not None else (), dtype=float).ravel()
        if c.size > zk.MAX_TERMS:
            raise VcsimError(f"at most {zk.MAX_TERMS} Zernike coefficients, not {c.size}")
        if not np.isfinite(c).all():
            raise VcsimError("eye zernike_um must be finite numbers")
        try:
            cyl, axis = float(cylinder_d), float(axis_deg)
        except (TypeError, ValueError):
            raise VcsimError("eye cylinder_d and axis_deg must be numbers") from None
        if not (math.isfinite(cyl) and math.isfinite(axis)):
            raise VcsimError("eye cylinder_d and axis_deg must be finite")
        self._given_um = c.copy()
        self.cylinder_d, self.axis_deg = cyl, axis
        extra = np.zeros(max(6, c.size))
        extra[:c.size] = c
        if cyl:
            _, j0, j45 = zk.power_vector_from_sphero_cylinder(0.0, cyl, axis)
            for j, v in zk.zernike_from_power_vector(0.0, j0, j45, self.pupil_radius_mm).items():
                extra[j] += v
        n = int(np.max(np.nonzero(extra)[0])) + 1 if extra.any() else 1
        self._extra_um = extra[:n]
        self._extra_mm = [float(v) * 1e-3 for v in self._extra_um]

    # -- wavefront -----------------------------------------------------------------------------
    @property
    def wavefront_um(self) -> np.ndarray:
        """The phase plate's own OSA coefficients (given ones plus the cylinder terms), um."""
        return self._extra_um.copy()

    def wavefront_gradient_display(self, ax, ay, xp=np):
        """``grad W`` (dimensionless) of the phase plate at display-frame pupil points, display
        components (NumPy or Dr.Jit arrays, ``xp``): what the ``zernike_eye`` sensor inverts."""
        r = self.pupil_radius_mm
        ox, oy = zk.display_to_osa(ax / r, ay / r)
        gx, gy = zk.wavefront_gradient(self._extra_mm, ox, oy, xp=xp)
        return zk.display_to_osa(gx / r, gy / r)

    def wavefront_error_mm(self, pupil_xy) -> np.ndarray:
        """The phase plate's W (mm) at display-frame pupil points (no thin-lens defocus)."""
        a = np.asarray(pupil_xy, dtype=float)
        r = self.pupil_radius_mm
        ox, oy = zk.display_to_osa(a[..., 0] / r, a[..., 1] / r)
        return zk.wavefront(self._extra_mm, ox, oy)

    def landing_xy(self, ax, ay, xx, xy, xp=np):
        """``P = X - A (1 - d_o/d_f) + d_o grad W(A)`` per component (operators only)."""
        b, d = self.blur_factor, self.distance_mm
        gx, gy = self.wavefront_gradient_display(ax, ay, xp)
        return xx - ax * b + d * gx, xy - ay * b + d * gy

    def wavefront_slope(self, pupil_xy) -> np.ndarray:
        """Defocus slope plus ``grad W`` (display coordinates)."""
        a = np.asarray(pupil_xy, dtype=float)
        gx, gy = self.wavefront_gradient_display(a[..., 0], a[..., 1])
        return -a * (self.blur_factor / self.distance_mm) + np.stack([gx, gy], axis=-1)

    def zernike_um(self, n_terms: int = 28) -> np.ndarray:
        """Total OSA coefficients (um): the base lens's defocus relative to the display plus the plate.

        Parameters
        ----------
        n_terms : int, optional
            Length of the returned vector (longer wavefronts are truncated).

        Returns
        -------
        ndarray
        """
        c = np.zeros(int(n_terms))
        k = min(c.size, self._extra_um.size)
        c[:k] = self._extra_um[:k]
        if c.size > 4:
            c[4] += self.defocus_um()
        return c

    def refraction(self, field_deg=(0.0, 0.0)) -> dict[str, float]:
        """Power-vector refraction of the total second-order wavefront (see :meth:`Eye.refraction`)."""
        return super(ThinLensEye, self).refraction(field_deg)

    @property
    def focus_mm(self) -> float:
        """Spherical-equivalent focus: ``1000 / (1000/d_o - M)`` with M of the total wavefront."""
        v = self.power_d
        return math.inf if v == 0 else 1000.0 / v

    @property
    def power_d(self) -> float:
        """Dioptric distance of the spherical-equivalent focus, ``1000/d_o - M``."""
        return 1000.0 / self.distance_mm - self.refraction()["M"]

    def _params(self) -> dict:
        p = super()._params()
        p.update(zernike_um=self._given_um, cylinder_d=self.cylinder_d, axis_deg=self.axis_deg)
        return p

    def __repr__(self) -> str:
        return (f"ZernikeEye(pupil_mm={self.pupil_mm:g}, distance_mm={self.distance_mm:g}, "
                f"base_focus_mm={self.base_focus_mm:.6g}, wavefront_um={np.round(self._extra_um, 4).tolist()}, "
                f"wavelength_nm={self.wavelength_nm:g})")
