"""Schematic (finite, ray-traced) eyes behind the :class:`~vcsim.eyes.base.Eye` interface.

A :class:`SchematicEye` is a centred system of conic surfaces (:mod:`vcsim.eyes.surfaces`) ending in
an image surface (the retina, or a camera sensor). Approximations: geometric optics, exact real-ray
tracing through homogeneous media (no gradient-index lens), centred surfaces (no tilts or
decentrations), no diffraction in :meth:`~SchematicEye.landing` (see :mod:`vcsim.eyes.psf` for it).

Geometry: the cornea's vertex is at z = 0, light travels to +z; x, y are vcsim's display axes (the
system is rotationally symmetric, so the handedness does not matter). The entrance pupil (the
paraxial image of the stop in object space) is at ``z_E``; the display plane is ``distance_mm`` in
front of it, at ``z = z_E - distance_mm``.

**Perceived position.** For display point X and entrance-pupil point A the real ray is started at
(X, z_E - d_o) and aimed at (A, z_E) — a straight line in object space, i.e. pupil coordinates are
those of the paraxial entrance pupil (no iterative ray aiming; the real ray crosses the iris
slightly off the paraxial image of A when there is pupil aberration). It is traced, surface by
surface, to the image surface, giving the retinal point q. The perceived position is the display
point the eye attributes to q:

* ``mapping="paraxial"`` (default): ``P = (q_x, q_y) / m_c``, with ``m_c`` the paraxial chief-ray
  magnification from the display plane to the retina vertex plane. A perfect eye focused on the
  display gives ``P = X``; a defocused paraxial one gives the thin-lens ``P = X - A (1 - d_o/d_f)``.
  Real chief rays include the eye's distortion.
* ``mapping="chief-ray"``: P is the display point whose *real* chief ray (through the centre of the
  entrance pupil) lands at the same retinal radius and azimuth (a monotone radial table of real
  chief rays, inverted with a cubic spline; NumPy only); then ``P = X`` for every chief ray, as in
  the thin-lens contract.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk
from vcsim.eyes.base import Eye, as_points, check_positive
from vcsim.eyes.chromatic_aberration import check_wavelength_nm
from vcsim.eyes.materials import get_material
from vcsim.eyes.surfaces import FAILURES, OpticalSystem, Surface, TraceResult

__all__ = ["SchematicEye", "surfaces_from_table"]

_MAPPINGS = ("paraxial", "chief-ray")


def surfaces_from_table(rows: Sequence[Mapping]) -> list[Surface]:
    """Surfaces from a list of plain dicts (object to image; the last row is the image surface).

    Keys per row: ``radius_mm`` (default ``inf``), ``conic`` (0), ``thickness_mm`` (0, to the next
    vertex), ``material`` (name, index or :class:`~vcsim.eyes.surfaces.Material`) or ``index`` (a
    number) for the medium *after* the surface (default air; refused on the image surface, where
    it would mean nothing), ``is_stop`` (False; exactly one row is the aperture stop, which the
    entrance pupil ``pupil_mm`` images), ``semi_diameter_mm`` (``inf``), ``name``.

    Parameters
    ----------
    rows : sequence of mapping

    Returns
    -------
    list of Surface

    Examples
    --------
    A 50 mm f/8 plano-convex singlet photographing at 450 mm (the image row's distance is set by
    ``SchematicEye.from_table(..., focus_mm=450)``):

    >>> rows = [{"is_stop": True, "thickness_mm": 2.0},
    ...         {"radius_mm": 25.84, "thickness_mm": 4.0, "material": "N-BK7"},
    ...         {"radius_mm": float("inf"), "thickness_mm": 48.0},
    ...         {"name": "sensor"}]
    >>> len(surfaces_from_table(rows))
    4
    """
    allowed = {"radius_mm", "conic", "thickness_mm", "material", "index", "is_stop", "semi_diameter_mm", "name"}
    out = []
    if len(rows) < 2:
        raise VcsimError("a surface table needs at least one surface and the image surface")
    stops = sum(bool(row.get("is_stop", False)) for row in rows if isinstance(row, Mapping))
    if stops != 1:
        raise VcsimError(f"a surface table needs exactly one row with is_stop = true (the aperture stop, whose "
                         f"image is the entrance pupil), got {stops}")
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping):
            raise VcsimError(f"surface row {i} must be a table of keys, not {row!r}")
        unknown = set(row) - allowed
        if unknown:
            raise VcsimError(f"surface row {i}: unknown key(s) {', '.join(sorted(unknown))}")
        if "material" in row and "index" in row:
            raise VcsimError(f"surface row {i}: give material or index, not both")
        last = i == len(rows) - 1
        if last and ("material" in row or "index" in row):
            raise VcsimError(f"surface row {i} is the image surface: a material or index after it means nothing "
                             "(give the medium in front of it on the row before)")
        try:
            radius = float(row.get("radius_mm", math.inf))
            conic = float(row.get("conic", 0.0))
            thick = float(row.get("thickness_mm", 0.0))
            semi = float(row.get("semi_diameter_mm", math.inf))
        except (TypeError, ValueError):
            raise VcsimError(f"surface row {i}: radius, conic, thickness and semi-diameter must be numbers") from None
        if radius == 0 or math.isnan(radius) or not math.isfinite(conic) or not math.isfinite(thick) or thick < 0:
            raise VcsimError(f"surface row {i}: radius must be non-zero, conic finite, thickness finite and >= 0")
        if not semi > 0:
            raise VcsimError(f"surface row {i}: semi_diameter_mm must be positive")
        material = None if last else get_material(row.get("material", row.get("index", "air")))
        out.append(Surface(radius_mm=radius, conic=conic, thickness_mm=thick, material=material,
                           is_stop=bool(row.get("is_stop", False)), semi_diameter_mm=semi,
                           name=str(row.get("name", f"surface {i}"))))
    return out


class SchematicEye(Eye):
    """A ray-traced eye (or camera): conic surfaces, an aperture stop and an image surface.

    Parameters
    ----------
    surfaces : sequence of Surface
        Object to image, the last being the image surface (retina or sensor).
    pupil_mm : float
        **Entrance**-pupil diameter; the stop is sized to ``pupil_mm / (2 m_p)`` with ``m_p`` the
        paraxial pupil magnification.
    distance_mm : float
        Entrance pupil to display plane.
    wavelength_nm : float, optional
        Wavelength for the media (default 555 nm).
    accommodation_d : float, optional
        Accommodation the surfaces were built for (reported; None for a fixed system).
    name : str, optional
        Label (e.g. ``"navarro"``).
    mapping : {"paraxial", "chief-ray"}, optional
        How a retinal point is mapped back to the display plane (module docstring).
    rebuild : callable, optional
        ``rebuild(wavelength_nm) -> SchematicEye`` used by :meth:`at_wavelength` (the Navarro eye keeps
        its accommodation); by default the same surfaces are re-evaluated at the new wavelength.
    check : bool, optional
        Refuse (one-line :class:`VcsimError`) a system that cannot trace its axial bundle.

    References
    ----------
    Navarro, Santamaria & Bescos, JOSA A 2, 1273 (1985); Escudero-Sanz & Navarro, JOSA A 16, 1881
    (1999); thesis Sec. 3.1.2 (wavefront map) and ch. 8.
    """

    model = "schematic"

    def __init__(self, surfaces: Sequence[Surface], *, pupil_mm: float, distance_mm: float,
                 wavelength_nm: float = 555.0, accommodation_d: float | None = None, name: str = "schematic",
                 mapping: str = "paraxial", rebuild: Callable[[float], SchematicEye] | None = None,
                 check: bool = True):
        self.pupil_mm = check_positive("eye pupil_mm", pupil_mm)
        self.distance_mm = check_positive("eye distance_mm", distance_mm)
        self.wavelength_nm = check_wavelength_nm(wavelength_nm)
        if mapping not in _MAPPINGS:
            raise VcsimError(f"eye mapping must be one of {', '.join(_MAPPINGS)}, not {mapping!r}")
        self.mapping = mapping
        self.name = name
        self._accommodation = None if accommodation_d is None else float(accommodation_d)
        self._rebuild = rebuild
        self.system = OpticalSystem(surfaces)
        self.paraxial = self.system.paraxial(self.wavelength_nm)
        if not self.paraxial.power_d > 0:
            raise VcsimError(f"{name}: the system has no positive power ({self.paraxial.power_d:.4g} D)")
        self.stop_radius_mm = self.pupil_radius_mm / self.paraxial.pupil_magnification
        self.chief_ray_magnification = self.paraxial.chief_ray_magnification(self.distance_mm)
        self._zernike_cache: dict[int, np.ndarray] = {}
        if check:
            self.check_axial_bundle()

    # -- construction helpers ------------------------------------------------------------------
    @classmethod
    def from_table(cls, rows: Sequence[Mapping], *, pupil_mm: float, distance_mm: float,
                   wavelength_nm: float = 555.0, focus_mm: float | None = None, name: str = "custom",
                   mapping: str = "paraxial") -> SchematicEye:
        """A schematic eye or camera from plain surface dicts (see :func:`surfaces_from_table`).

        Parameters
        ----------
        rows : sequence of mapping
            Surface rows, the last one the image surface.
        pupil_mm, distance_mm, wavelength_nm, name, mapping
            As the constructor.
        focus_mm : float, optional
            Focus the system on a plane this far in front of the entrance pupil (``inf`` allowed) by
            moving the image surface: the second-to-last row's thickness becomes the paraxial image
            distance at ``wavelength_nm`` (a camera focusing; no accommodation).

        Returns
        -------
        SchematicEye
        """
        surfaces = surfaces_from_table(rows)
        if focus_mm is not None:
            f = check_positive("focus_mm", focus_mm, allow_inf=True)
            d = OpticalSystem(surfaces).image_distance_for(f, check_wavelength_nm(wavelength_nm))
            if d < 0:
                raise VcsimError(f"{name}: the image of a plane at {f:g} mm lies before the last surface")
            s = surfaces[-2]
            surfaces[-2] = Surface(s.radius_mm, s.conic, d, s.material, s.is_stop, s.semi_diameter_mm, s.name)
        return cls(surfaces, pupil_mm=pupil_mm, distance_mm=distance_mm, wavelength_nm=wavelength_nm,
                   name=name, mapping=mapping)

    # -- tracing -------------------------------------------------------------------------------
    @property
    def entrance_pupil_z(self) -> float:
        """z of the entrance pupil (mm behind the first vertex)."""
        return self.paraxial.entrance_pupil_z

    def trace_from_display(self, pupil_xy, display_xy, *, clip_stop: bool = False) -> TraceResult:
        """Trace the rays from display points X aimed at entrance-pupil points A to the image surface.

        Parameters
        ----------
        pupil_xy, display_xy : array_like, shape (..., 2)
            A (mm, relative to the pupil centre) and X (mm, relative to the axis), broadcast.
        clip_stop : bool, optional
            Also flag rays outside the stop (real-ray vignetting by the iris).

        Returns
        -------
        TraceResult
        """
        a, x = as_points(pupil_xy, display_xy)
        ze, d = self.entrance_pupil_z, self.distance_mm
        ox, oy = x[..., 0], x[..., 1]
        return self.system.trace(ox, oy, np.full(ox.shape, ze - d), a[..., 0] - ox, a[..., 1] - oy,
                                 np.full(ox.shape, d), self.wavelength_nm,
                                 stop_radius_mm=self.stop_radius_mm if clip_stop else None)

    def _to_display(self, qx, qy, xp=np):
        if self.mapping == "paraxial":
            m = self.chief_ray_magnification
            return qx / m, qy / m
        rho = np.hypot(qx, qy)
        finite = np.isfinite(rho)
        rmax = float(np.max(rho[finite], initial=0.0)) / abs(self.chief_ray_magnification)
        r_grid, h = self._chief_ray_table(1.25 * rmax + 1.0)
        r = CubicSpline(h, r_grid)(np.where(finite, rho, 0.0))
        scale = np.where(rho > 0, r / np.where(rho > 0, rho, 1.0), 1.0 / abs(self.chief_ray_magnification))
        scale = np.where(finite, scale, np.nan)
        s = -scale if self.chief_ray_magnification < 0 else scale
        return qx * s, qy * s

    def _chief_ray_table(self, r_max: float, n: int = 513):
        """Display radius grid and the |retinal radius| of its real chief rays (monotone)."""
        r = np.linspace(0.0, r_max, n)
        tr = self.trace_from_display(np.zeros((n, 2)), np.stack([r, np.zeros(n)], axis=-1))
        h = np.abs(tr.x)
        if not (np.all(tr.valid) and np.all(np.diff(h) > 0)):
            raise VcsimError(f"{self.name}: chief rays beyond {r_max:.4g} mm on the display cannot be mapped "
                             "(use mapping='paraxial' or a smaller field)")
        return r, h

    def landing_valid(self, pupil_xy, display_xy, *, clip_stop: bool = False):
        """Perceived positions and the mask of rays that reached the image surface.

        Parameters
        ----------
        pupil_xy, display_xy : array_like, shape (..., 2)
        clip_stop : bool, optional
            Also mark rays vignetted by the iris as invalid.

        Returns
        -------
        tuple of ndarray
            ``(P, valid)``: P of shape (..., 2) (NaN where not valid), valid of shape (...).
        """
        tr = self.trace_from_display(pupil_xy, display_xy, clip_stop=clip_stop)
        px, py = self._to_display(np.where(tr.valid, tr.x, np.nan), np.where(tr.valid, tr.y, np.nan))
        return np.stack([px, py], axis=-1), np.asarray(tr.valid)

    def landing_xy(self, ax, ay, xx, xy, xp=np):
        """Exact-trace landing per component (NaN for rays that miss a surface or are reflected).

        With ``xp`` other than NumPy (e.g. :func:`vcsim.eyes.surfaces.drjit_namespace` and Dr.Jit
        arrays) the same trace runs on those arrays; only ``mapping="paraxial"`` is supported there.
        """
        if xp is np:
            p, _ = self.landing_valid(np.stack([ax, ay], axis=-1), np.stack([xx, xy], axis=-1))
            return p[..., 0], p[..., 1]
        if self.mapping != "paraxial":
            raise VcsimError("only mapping='paraxial' runs on non-NumPy arrays")
        ze, d = self.entrance_pupil_z, self.distance_mm
        zero = ax * 0.0
        tr = self.system.trace(xx, xy, zero + (ze - d), ax - xx, ay - xy, zero + d, self.wavelength_nm, xp=xp)
        m = self.chief_ray_magnification
        return xp.where(tr.valid, tr.x / m, math.nan), xp.where(tr.valid, tr.y / m, math.nan)

    def check_axial_bundle(self, n: int = 64) -> None:
        """Raise a one-line :class:`VcsimError` unless the on-axis bundle over the whole pupil traces.

        Rays from the on-axis display point through the entrance-pupil centre and ``n`` points on
        its rim must reach the image surface (no missed surface, no total internal reflection).

        Parameters
        ----------
        n : int, optional
            Rim rays.

        Returns
        -------
        None
        """
        t = 2.0 * np.pi * np.arange(n) / n
        r = self.pupil_radius_mm
        a = np.concatenate([[[0.0, 0.0]], np.stack([r * np.cos(t), r * np.sin(t)], axis=-1)])
        tr = self.trace_from_display(a, np.zeros(2))
        if not np.all(tr.valid):
            i = int(np.argmax(~tr.valid))
            s = self.system.surfaces[tr.failed_at[i]]
            raise VcsimError(f"{self.name} eye: the axial ray bundle of a {self.pupil_mm:g} mm pupil "
                             f"{FAILURES[int(tr.failure[i])]} at surface {s.name!r}")

    # -- wavefront -----------------------------------------------------------------------------
    def zernike_um(self, n_terms: int = 28) -> np.ndarray:
        """OSA coefficients (um) of the on-axis wavefront error, from transverse ray errors.

        Rays from the on-axis display point at ``distance_mm`` through a polar Gauss grid of the
        entrance pupil are traced to the retina; their perceived offsets give the wavefront slopes
        ``grad W = P(A, 0) / d_o`` (the same relation as :class:`~vcsim.eyes.zernike_eye.ZernikeEye`, so a
        Zernike eye built from these coefficients reproduces this eye's on-axis landing), which are
        fitted by least squares to the Zernike gradients (a Hartmann-Shack style modal fit, exact to
        first order in the aberration). ``c_0`` (piston) has no slope and is 0. Relative to a
        wavefront focused on the display; OSA orientation.

        Parameters
        ----------
        n_terms : int, optional
            Number of coefficients (up to 66 tested).

        Returns
        -------
        ndarray

        References
        ----------
        Thesis Sec. 3.1.2 (Hartmann-Shack: wavefront fitted to slopes); Thibos et al. (2002).
        """
        n_terms = int(n_terms)
        if n_terms not in self._zernike_cache:
            order = zk.osa_nm(n_terms - 1)[0]
            n_r, n_t = max(12, order + 8), max(32, 4 * order + 12)
            g, w = np.polynomial.legendre.leggauss(n_r)
            rho = np.sqrt(0.5 * (g + 1.0))        # Gauss in rho^2: equal-area rings, weight w
            th = 2.0 * np.pi * (np.arange(n_t) + 0.5) / n_t
            rr, tt = np.meshgrid(rho * self.pupil_radius_mm, th, indexing="ij")
            ww = np.repeat(w, n_t)
            a = np.stack([(rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel()], axis=-1)
            p, valid = self.landing_valid(a, np.zeros(2))
            if not valid.all():
                raise VcsimError(f"{self.name} eye: part of the {self.pupil_mm:g} mm pupil does not trace")
            s = p / self.distance_mm
            ox, oy = zk.display_to_osa(a[:, 0], a[:, 1])
            gx, gy = zk.display_to_osa(s[:, 0], s[:, 1])
            c = zk.fit_zernike_gradient(ox, oy, gx * 1e3, gy * 1e3, n_terms, radius=self.pupil_radius_mm,
                                        weights=ww)
            self._zernike_cache[n_terms] = c
        return self._zernike_cache[n_terms].copy()

    # -- focus, power, wavelength --------------------------------------------------------------
    @property
    def power_d(self) -> float:
        """Paraxial equivalent power of the whole system (dioptres)."""
        return self.paraxial.power_d

    @property
    def focus_vergence_d(self) -> float:
        """Dioptric distance (from the entrance pupil) of the paraxial retina-conjugate plane."""
        return self.paraxial.focus_vergence_d

    @property
    def focus_mm(self) -> float:
        """Paraxial retina-conjugate distance from the entrance pupil (``inf``; negative beyond infinity)."""
        return self.paraxial.focus_mm

    @property
    def accommodation_d(self) -> float | None:
        """Accommodation of the crystalline lens (None for a fixed system)."""
        return self._accommodation

    def at_wavelength(self, nm: float) -> SchematicEye:
        """The same eye (same accommodation, same geometry) with its media at another wavelength.

        Parameters
        ----------
        nm : float

        Returns
        -------
        SchematicEye
        """
        nm = check_wavelength_nm(nm)
        if self._rebuild is not None:
            return self._rebuild(nm)
        return SchematicEye(self.system.surfaces, pupil_mm=self.pupil_mm, distance_mm=self.distance_mm,
                            wavelength_nm=nm, accommodation_d=self._accommodation, name=self.name,
                            mapping=self.mapping)

    def paraxial_summary(self) -> dict[str, float]:
        """First-order figures (mm from the first vertex unless stated)."""
        p = self.paraxial
        return {"power_d": p.power_d, "focal_length_mm": p.focal_length_mm,
                "image_focal_length_mm": p.image_focal_length_mm, "front_focal_z": p.front_focal_z,
                "back_focal_z": p.back_focal_z, "principal_z": p.principal_z,
                "principal_image_z": p.principal_image_z, "nodal_z": p.nodal_z,
                "nodal_image_z": p.nodal_image_z, "entrance_pupil_z": p.entrance_pupil_z,
                "pupil_magnification": p.pupil_magnification, "stop_radius_mm": self.stop_radius_mm,
                "image_z": p.image_z, "focus_mm": p.focus_mm, "focus_vergence_d": p.focus_vergence_d,
                "chief_ray_magnification": self.chief_ray_magnification}

    def describe(self) -> dict:
        """:meth:`Eye.describe` plus the paraxial summary and the surface list."""
        out = super().describe()
        out["name"] = self.name
        out["paraxial"] = self.paraxial_summary()
        n = self.system.indices(self.wavelength_nm) + [None]
        out["surfaces"] = [{"name": s.name, "z_mm": z, "radius_mm": s.radius_mm, "conic": s.conic,
                            "thickness_mm": s.thickness_mm, "index_after": n[i + 1], "is_stop": s.is_stop}
                           for i, (s, z) in enumerate(zip(self.system.surfaces, self.system.vertices_z))]
        return out

    def __repr__(self) -> str:
        acc = "" if self._accommodation is None else f", accommodation_d={self._accommodation:.4g}"
        return (f"SchematicEye({self.name!r}, pupil_mm={self.pupil_mm:g}, distance_mm={self.distance_mm:g}, "
                f"wavelength_nm={self.wavelength_nm:g}{acc}, power_d={self.power_d:.4f})")
