"""The one interface every eye model answers (:class:`Eye`).

Geometry shared by all models (millimetres):

* the **entrance pupil** is the reference plane; pupil points ``A`` are relative to its centre;
* the **display plane** is ``distance_mm`` in front of the entrance pupil, display points ``X`` are
  relative to the eye's axis;
* coordinates are vcsim's display coordinates: ``x`` to the viewer's right, ``y`` up (OSA/ANSI ``x``
  is the opposite, see :func:`vcsim.eyes.zernike.display_to_osa`);
* ``landing(A, X)`` is where the ray ``A -> X`` is *perceived*, in display-plane coordinates. For the
  thin lens focused at ``d_f`` this is the contract of the README's forward model,
  ``P = X - A (1 - d_o / d_f)``; each model states its own definition in its docstring.
* ``wavefront_slope(A)`` is ``P(A, X = 0) / d_o``: the slope of the eye's wavefront error for the
  on-axis display point, relative to a wavefront focused on the display, in display coordinates.
  A model whose blur does not depend on ``X`` (isoplanatic) has ``P = X + d_o * slope(A)``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk

__all__ = ["Eye", "as_points", "check_positive"]


def check_positive(name: str, value, *, allow_inf: bool = False) -> float:
    """``value`` as a float, or a one-line :class:`VcsimError` unless it is positive and finite.

    Parameters
    ----------
    name : str
        Parameter name for the message.
    value : object
    allow_inf : bool, optional
        Accept ``inf``.

    Returns
    -------
    float
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise VcsimError(f"{name} must be a number, not {value!r}") from None
    if not (v > 0 and (math.isfinite(v) or (allow_inf and v == math.inf))):
        raise VcsimError(f"{name} must be positive{'' if allow_inf else ' and finite'}, not {value!r}")
    return v


def as_points(pupil_xy, display_xy) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast two point sets of shape (..., 2) to a common shape (float64).

    Parameters
    ----------
    pupil_xy, display_xy : array_like

    Returns
    -------
    tuple of ndarray
    """
    a = np.asarray(pupil_xy, dtype=float)
    x = np.asarray(display_xy, dtype=float)
    if a.shape[-1:] != (2,) or x.shape[-1:] != (2,):
        raise VcsimError("pupil and display points must have a last axis of length 2 (x, y)")
    return np.broadcast_arrays(a, x)


class Eye(ABC):
    """Abstract eye: ray landing, wavefront, refraction, chromatic variants.

    Attributes
    ----------
    model : str
        ``"thin-lens"``, ``"zernike"`` or ``"schematic"`` (the future ``[eye] model`` key).
    pupil_mm : float
        Entrance-pupil diameter.
    distance_mm : float
        Entrance pupil to display plane.
    wavelength_nm : float
        Wavelength this instance describes.
    """

    model: str = ""
    pupil_mm: float
    distance_mm: float
    wavelength_nm: float

    @property
    def pupil_radius_mm(self) -> float:
        """Entrance-pupil radius, the normalisation radius of :meth:`zernike_um`."""
        return self.pupil_mm / 2.0

    # -- ray landing -------------------------------------------------------------------------
    @abstractmethod
    def landing_xy(self, ax, ay, xx, xy, xp=np):
        """Component form of :meth:`landing`.

        Parameters
        ----------
        ax, ay : array
            Entrance-pupil point components (mm).
        xx, xy : array
            Display point components (mm).
        xp : module, optional
            Array module: the analytic models use only arithmetic (NumPy, Dr.Jit); the schematic
            eye needs ``sqrt``/``where`` (:func:`vcsim.eyes.surfaces.drjit_namespace`).

        Returns
        -------
        tuple
            ``(P_x, P_y)``.
        """

    def landing(self, pupil_xy, display_xy) -> np.ndarray:
        """Where the ray from display point X through entrance-pupil point A is perceived.

        Parameters
        ----------
        pupil_xy : array_like, shape (..., 2)
            Entrance-pupil points A in mm, relative to the pupil centre (display orientation).
        display_xy : array_like, shape (..., 2)
            Display-plane points X in mm, relative to the eye's axis; broadcast against A.

        Returns
        -------
        ndarray, shape (..., 2)
            Perceived positions P on the display plane (mm); NaN for rays a model cannot trace.

        References
        ----------
        Thesis Sec. 3.2 (retinal light field: propagation then refraction by the eye), Eq. 3.1 (thin
        lens) and Sec. 8.2 (refraction replaced by the wavefront's normals).
        """
        a, x = as_points(pupil_xy, display_xy)
        px, py = self.landing_xy(a[..., 0], a[..., 1], x[..., 0], x[..., 1])
        return np.stack([px, py], axis=-1)

    def landing_valid(self, pupil_xy, display_xy) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`landing` and a mask of the rays that reached the image.

        Parameters
        ----------
        pupil_xy, display_xy : array_like, shape (..., 2)

        Returns
        -------
        tuple of ndarray
            ``(P, valid)``; the analytic models are valid wherever P is finite.
        """
        p = self.landing(pupil_xy, display_xy)
        return p, np.isfinite(p).all(axis=-1)

    def wavefront_slope(self, pupil_xy) -> np.ndarray:
        """Wavefront-error slope ``grad W(A)`` (display coordinates) for the on-axis display point.

        ``P(A, X = 0) / d_o``, dimensionless; relative to a wavefront focused on the display.

        Parameters
        ----------
        pupil_xy : array_like, shape (..., 2)
            Entrance-pupil points (mm).

        Returns
        -------
        ndarray, shape (..., 2)
        """
        a = np.asarray(pupil_xy, dtype=float)
        return self.landing(a, np.zeros_like(a)) / self.distance_mm

    # -- wavefront and refraction ------------------------------------------------------------
    @abstractmethod
    def zernike_um(self, n_terms: int = 28) -> np.ndarray:
        """OSA coefficients over the entrance pupil for the on-axis display point at ``distance_mm``.

        Relative to a wavefront focused on the display (so an eye focused on the display has
        ``c_2^0 = 0``, a myopic one ``c_2^0 > 0``), OSA orientation, normalised to the pupil radius.

        Parameters
        ----------
        n_terms : int, optional
            Number of coefficients (28: through 6th order).

        Returns
        -------
        ndarray
            Micrometres.

        References
        ----------
        ANSI Z80.28-2004; thesis Sec. 8.1.
        """

    def zernike_at(self, field_deg=(0.0, 0.0), n_terms: int = 28) -> np.ndarray:
        """:meth:`zernike_um` for the display point at field angles ``(x, y)`` degrees from the eye's
        axis (the display point ``distance_mm (tan x, tan y)``): the same everywhere for an
        isoplanatic model; a traced or field-measured eye says what it is there."""
        return self.zernike_um(n_terms)

    def refraction(self, field_deg=(0.0, 0.0)) -> dict[str, float]:
        """Refraction from the second-order terms of :meth:`zernike_at` (Thibos power vectors).

        Parameters
        ----------
        field_deg : (float, float), optional
            Field angles (degrees) of the display point; default on the axis.

        Returns
        -------
        dict
            ``M``, ``J0``, ``J45`` (dioptres, correcting lens at the entrance pupil, relative to the
            display distance), ``sphere_d``, ``cylinder_d`` (<= 0), ``axis_deg`` (TABO, OSA frame).

        References
        ----------
        Thibos, Wheeler & Horner, Optom. Vis. Sci. 74, 367 (1997); Thibos et al., J. Vis. 4, 329 (2004).
        """
        m, j0, j45 = zk.power_vector(self.zernike_at(field_deg, 28), self.pupil_radius_mm)
        s, c, a = zk.sphero_cylinder(m, j0, j45)
        return {"M": m, "J0": j0, "J45": j45, "sphere_d": s, "cylinder_d": c, "axis_deg": a}

    @property
    def paraxial_focus_mm(self) -> float:
        """Where the pupil's centre focuses (from the entrance pupil; ``inf``, negative beyond): the
        rho^2 coefficient ``a2`` of the rotationally symmetric part of the wavefront (every c(n, 0))
        is the paraxial defocus, ``1000/d_o + 2 a2 / r^2`` dioptres (um over r^2 mm). With spherical
        aberration it differs from :attr:`focus_mm`, the best (minimum-RMS) focus."""
        c = self.zernike_um(66)
        a2 = sum(zk.normalisation(n, 0) * (-1) ** (n // 2 - 1) * (n // 2) * (n // 2 + 1) * c[zk.osa_index(n, 0)]
                 for n in range(2, 11, 2))
        v = 1000.0 / self.distance_mm + 2.0 * a2 / self.pupil_radius_mm ** 2
        return math.inf if v == 0 else 1000.0 / v

    @property
    @abstractmethod
    def power_d(self) -> float:
        """Dioptric power (each model documents its meaning)."""

    @property
    @abstractmethod
    def focus_mm(self) -> float:
        """Distance from the entrance pupil to the plane in focus (``inf``: infinity; negative: beyond)."""

    @property
    def accommodation_d(self) -> float | None:
        """Accommodation of the model's crystalline lens (None where the model has none)."""
        return None

    @abstractmethod
    def at_wavelength(self, nm: float) -> Eye:
        """The same eye at another wavelength.

        Parameters
        ----------
        nm : float
            Wavelength in nanometres.

        Returns
        -------
        Eye
            Same accommodation (schematic) or same prescription at its reference wavelength
            (thin lens, Zernike: the chromatic-eye law of Thibos et al. 1992).
        """

    def describe(self) -> dict:
        """Summary for reports and the CLI.

        Returns
        -------
        dict
            model, pupil_mm, distance_mm, wavelength_nm, focus_mm (best), paraxial_focus_mm,
            power_d, accommodation_d, refraction (dict), hoa_rms_um, zernike_um (28 terms).
        """
        c = self.zernike_um(28)
        return {"model": self.model, "pupil_mm": self.pupil_mm, "distance_mm": self.distance_mm,
                "wavelength_nm": self.wavelength_nm, "focus_mm": self.focus_mm,
                "paraxial_focus_mm": self.paraxial_focus_mm, "power_d": self.power_d,
                "accommodation_d": self.accommodation_d, "refraction": self.refraction(),
                "hoa_rms_um": zk.hoa_rms_um(c), "zernike_um": [float(v) for v in c]}
