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

**Across the field.** With a ``field`` table (``[[eye.field]]``, :mod:`vcsim.eyes.field_table`) the
wavefront is measured at field points and interpolated between them: ``W(A; X)`` is the one of the
display point X itself (relative to the eye's axis), so ``P = X - A (1 - d_o/d_f) + d_o grad W(A; X)``
is no longer isoplanatic, and its inverse at a perceived point D (the sensor's) solves
``X = D + A beta - d_o grad W(A; X)`` by Newton steps (``grad W`` is affine in X within a triangle
of the table: one step is exact there) with the Jacobian ``|dX/dD| = 1 / det(I + d_o d grad W / dX)``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk
from vcsim.eyes.field_table import FieldTable
from vcsim.eyes.thinlens import ThinLensEye

__all__ = ["ZernikeEye"]

NEWTON_STEPS = 2            # of the inverse landing with a field table (exact in one within a triangle)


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
    field : sequence of mapping, optional
        Instead of ``zernike_um``, the wavefront measured at field points (``x_deg``, ``y_deg``,
        ``zernike_um`` each; :class:`vcsim.eyes.field_table.FieldTable`); the cylinder adds to every
        point.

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
                 wavelength_nm: float | None = None, field: Sequence | None = None):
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
        if field and c.size:
            raise VcsimError("give eye.zernike_um or an [[eye.field]] table, not both (the table's point on the "
                             "axis is the on-axis wavefront)")
        self.field_table = FieldTable(field) if field else None
        self._given_um = c.copy()
        self.cylinder_d, self.axis_deg = cyl, axis
        if self.field_table is not None:
            c = np.zeros(self.field_table.n_terms)
        extra = np.zeros(max(6, c.size))
        extra[:c.size] = c
        if cyl:
            _, j0, j45 = zk.power_vector_from_sphero_cylinder(0.0, cyl, axis)
            for j, v in zk.zernike_from_power_vector(0.0, j0, j45, self.pupil_radius_mm).items():
                extra[j] += v
        n = int(np.max(np.nonzero(extra)[0])) + 1 if extra.any() else 1
        self._extra_um = extra[:n]

    # -- wavefront -----------------------------------------------------------------------------
    @property
    def wavefront_um(self) -> np.ndarray:
        """The phase plate's own OSA coefficients (given ones plus the cylinder terms), um; with a
        field table, those on the axis."""
        return self._plate_um((0.0, 0.0))

    def _plate_um(self, field_deg) -> np.ndarray:
        """The phase plate's coefficients (um) at a field angle."""
        if self.field_table is None:
            return self._extra_um.copy()
        c = self.field_table.at(np.asarray(field_deg, dtype=float))
        c[:self._extra_um.size] += self._extra_um[:c.size]
        return c

    def wavefront_gradient_display(self, ax, ay, xp=np):
        """``grad W`` (dimensionless) of the phase plate at display-frame pupil points, display
        components (NumPy or Dr.Jit arrays, ``xp``), on the axis: what the reduced eye keeps."""
        r = self.pupil_radius_mm
        ox, oy = zk.display_to_osa(ax / r, ay / r)
        gx, gy = zk.wavefront_gradient(self._plate_mm, ox, oy, xp=xp)
        return zk.display_to_osa(gx / r, gy / r)

    def plate_rows(self) -> list[dict]:
        """A field table's rows with the cylinder folded in (``x_deg``, ``y_deg``, ``zernike_um``):
        the same eye as ``field=`` alone (a scene file's copy)."""
        return [{**row, "zernike_um": [float(v) for v in self._plate_um((row["x_deg"], row["y_deg"]))]}
                for row in self.field_table.rows()]

    @functools.cached_property
    def _plate_mm(self) -> list[float]:
        return [float(v) * 1e-3 for v in self.wavefront_um]

    def _field_gradient(self, ax, ay, xx, xy, xp=np, jacobian: bool = False):
        """``grad W(A; X)`` of a field table at display points X (relative to the eye's axis), display
        components; with ``jacobian`` also ``d grad W / dX`` as ((dgx/dXx, dgx/dXy), (dgy/dXx, dgy/dXy))."""
        r, d = self.pupil_radius_mm, self.distance_mm
        ox, oy = zk.display_to_osa(ax / r, ay / r)
        ux, uy = xx / d, xy / d
        slope, intercept = self.field_table.affine(ux, uy, xp)
        extra = self._extra_um.tolist() + [0.0] * max(0, self.field_table.n_terms - self._extra_um.size)
        coeffs = [1e-3 * (intercept[t] + slope[0][t] * ux + slope[1][t] * uy + extra[t])
                  for t in range(self.field_table.n_terms)]

        def display_gradient(c):
            gx, gy = zk.varying_wavefront_gradient(c, ox, oy)
            return zk.display_to_osa(gx / r, gy / r)
        g = display_gradient(coeffs)
        if not jacobian:
            return g
        dx, dy = (display_gradient([1e-3 * slope[k][t] / d for t in range(self.field_table.n_terms)]) for k in (0, 1))
        return g, ((dx[0], dy[0]), (dx[1], dy[1]))

    def display_point(self, dx, dy, ax, ay, xp=np):
        """The display point X (relative to the eye's axis) seen at perceived point D through pupil
        point A, and the film weight ``|dX/dD|``: the landing inverted at fixed A (module doc);
        ``(X_x, X_y, weight)``, NumPy or Dr.Jit arrays (the ``zernike_eye`` sensor)."""
        b, d = self.blur_factor, self.distance_mm
        if self.field_table is None:
            gx, gy = self.wavefront_gradient_display(ax, ay, xp)
            return dx + ax * b - d * gx, dy + ay * b - d * gy, 1.0
        x0, y0 = dx + ax * b, dy + ay * b
        gx, gy = self._field_gradient(ax, ay, x0, y0, xp)
        xx, xy = x0 - d * gx, y0 - d * gy
        for step in range(NEWTON_STEPS + 1):    # F(X) = X - X_0 + d_o grad W(A; X) = 0, J = I + d_o dgradW/dX
            (gx, gy), ((gxx, gxy), (gyx, gyy)) = self._field_gradient(ax, ay, xx, xy, xp, jacobian=True)
            det = (1.0 + d * gxx) * (1.0 + d * gyy) - (d * gxy) * (d * gyx)
            if step == NEWTON_STEPS:            # the Jacobian at the solution: the film weight
                return xx, xy, 1.0 / det
            fx, fy = xx - x0 + d * gx, xy - y0 + d * gy
            xx, xy = (xx - ((1.0 + d * gyy) * fx - d * gxy * fy) / det,
                      xy - ((1.0 + d * gxx) * fy - d * gyx * fx) / det)

    def wavefront_error_mm(self, pupil_xy) -> np.ndarray:
        """The phase plate's W (mm) at display-frame pupil points (no thin-lens defocus)."""
        a = np.asarray(pupil_xy, dtype=float)
        r = self.pupil_radius_mm
        ox, oy = zk.display_to_osa(a[..., 0] / r, a[..., 1] / r)
        return zk.wavefront(self._plate_mm, ox, oy)

    def landing_xy(self, ax, ay, xx, xy, xp=np):
        """``P = X - A (1 - d_o/d_f) + d_o grad W(A)`` per component (with a field table ``grad W(A; X)``,
        X relative to the eye's axis)."""
        b, d = self.blur_factor, self.distance_mm
        if self.field_table is None:
            gx, gy = self.wavefront_gradient_display(ax, ay, xp)
        else:
            gx, gy = self._field_gradient(ax, ay, xx, xy, xp)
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
        return self.zernike_at((0.0, 0.0), n_terms)

    def zernike_at(self, field_deg=(0.0, 0.0), n_terms: int = 28) -> np.ndarray:
        """:meth:`zernike_um` at field angles ``(x, y)`` degrees: with a field table its interpolated
        wavefront there (refused beyond the table), else the same everywhere."""
        plate = self._plate_um(field_deg)
        c = np.zeros(int(n_terms))
        k = min(c.size, plate.size)
        c[:k] = plate[:k]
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
        p.update(zernike_um=self._given_um, cylinder_d=self.cylinder_d, axis_deg=self.axis_deg,
                 field=None if self.field_table is None else self.field_table.rows())
        return p

    def __repr__(self) -> str:
        return (f"ZernikeEye(pupil_mm={self.pupil_mm:g}, distance_mm={self.distance_mm:g}, "
                f"base_focus_mm={self.base_focus_mm:.6g}, wavefront_um={np.round(self._extra_um, 4).tolist()}, "
                f"wavelength_nm={self.wavelength_nm:g})")
