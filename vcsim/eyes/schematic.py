"""Schematic (finite, ray-traced) eyes behind the :class:`~vcsim.eyes.base.Eye` interface.

A :class:`SchematicEye` is a centred system of conic surfaces (:mod:`vcsim.eyes.surfaces`) ending in
an image surface (the retina, or a camera sensor). Approximations: geometric optics, exact real-ray
tracing through homogeneous media (no gradient-index lens), centred surfaces (no tilts or
decentrations), no diffraction in :meth:`~SchematicEye.landing` (see :mod:`vcsim.eyes.psf` for it).

Geometry: the cornea's vertex is at z = 0, light travels to +z; x, y are vcsim's display axes (the
system is rotationally symmetric, so the handedness does not matter). The entrance pupil (the
paraxial image of the stop in object space) is at ``z_E``; the display plane is ``distance_mm`` in
front of it, at ``z = z_E - distance_mm``. A :class:`~vcsim.eyes.gaze.Gaze` turns the eye about its
centre of rotation: display points and pupil points are then given in the unturned frame, the
pupil's centre moves with the eye (:attr:`SchematicEye.pupil_centre`) and the pupil points lie on
the plane through it parallel to the display.

**Perceived position.** For display point X and pupil point A the real ray from X through A is
traced, surface by surface, to the image surface, giving the retinal point q. It is perceived at
the display point whose real chief ray (through the centre of the entrance pupil) lands at q
(:class:`~vcsim.eyes.chief_ray.ChiefRayMap`): every chief ray is perceived where it starts,
``P = X``, so the eye's distortion, the curvature of the retina included, is not an error of
perception; a perfect eye focused on the display gives ``P = X`` for every ray, and a defocused
paraxial one the thin-lens ``P = X - A (1 - d_o/d_f)``. Pupil coordinates are those of the
paraxial entrance pupil (no iterative ray aiming).

**The pupil.** ``landing`` does not stop rays at the iris (the model's pupil is the disk of
``pupil_mm`` on the entrance-pupil plane); ``clip_stop=True`` stops them at the real iris
(:attr:`SchematicEye.iris_radius_mm`), whose opening seen from off axis is the real pupil.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from scipy.optimize import brentq

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk
from vcsim.eyes.base import Eye, as_points, check_positive
from vcsim.eyes.chief_ray import ChiefRayMap
from vcsim.eyes.chromatic_aberration import check_wavelength_nm
from vcsim.eyes.gaze import Gaze
from vcsim.eyes.materials import get_material
from vcsim.eyes.pupil import RIM_DIRECTIONS, PupilRegion, fit_ellipse
from vcsim.eyes.surfaces import FAILURES, OpticalSystem, Surface, TraceResult
from vcsim.eyes.traced_wavefront import FAR_MM, best_focus, defocus_at, fit_wavefront, pupil_grid

__all__ = ["SchematicEye", "surfaces_from_table"]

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
        Entrance pupil (of the unturned eye) to display plane.
    wavelength_nm : float, optional
        Wavelength for the media (default 555 nm).
    accommodation_d : float, optional
        Accommodation the surfaces were built for (reported; None for a fixed system).
    name : str, optional
        Label (e.g. ``"navarro"``).
    rebuild : callable, optional
        ``rebuild(wavelength_nm) -> SchematicEye`` used by :meth:`at_wavelength` (the Navarro eye keeps
        its accommodation); by default the same surfaces are re-evaluated at the new wavelength.
    check : bool, optional
        Refuse (one-line :class:`VcsimError`) a system that cannot trace its axial bundle.
    gaze : Gaze, optional
        The eye's pose (default: looking straight at the display).

    References
    ----------
    Navarro, Santamaria & Bescos, JOSA A 2, 1273 (1985); Escudero-Sanz & Navarro, JOSA A 16, 1881
    (1999); thesis Sec. 3.1.2 (wavefront map) and ch. 8.
    """

    model = "schematic"

    def __init__(self, surfaces: Sequence[Surface], *, pupil_mm: float, distance_mm: float,
                 wavelength_nm: float = 555.0, accommodation_d: float | None = None, name: str = "schematic",
                 rebuild: Callable[[float], SchematicEye] | None = None, check: bool = True,
                 gaze: Gaze | None = None):
        self.pupil_mm = check_positive("eye pupil_mm", pupil_mm)
        self.distance_mm = check_positive("eye distance_mm", distance_mm)
        self.wavelength_nm = check_wavelength_nm(wavelength_nm)
        self.name = name
        self.gaze = gaze or Gaze()
        self._accommodation = None if accommodation_d is None else float(accommodation_d)
        self._rebuild = rebuild
        self.system = OpticalSystem(surfaces)
        self.paraxial = self.system.paraxial(self.wavelength_nm)
        if not self.paraxial.power_d > 0:
            raise VcsimError(f"{name}: the system has no positive power ({self.paraxial.power_d:.4g} D)")
        self.stop_radius_mm = self.pupil_radius_mm / self.paraxial.pupil_magnification
        self._zernike_cache: dict[tuple, np.ndarray] = {}
        if check:
            self.check_axial_bundle()

    # -- construction helpers ------------------------------------------------------------------
    @classmethod
    def from_table(cls, rows: Sequence[Mapping], *, pupil_mm: float, distance_mm: float,
                   wavelength_nm: float = 555.0, focus_mm: float | None = None, name: str = "custom",
                   gaze: Gaze | None = None) -> SchematicEye:
        """A schematic eye or camera from plain surface dicts (see :func:`surfaces_from_table`).

        Parameters
        ----------
        rows : sequence of mapping
            Surface rows, the last one the image surface.
        pupil_mm, distance_mm, wavelength_nm, name, gaze
            As the constructor.
        focus_mm : float, optional
            Focus the system on a plane this far in front of the entrance pupil (``inf`` allowed) by
            moving the image surface: the second-to-last row's thickness becomes the distance at
            which the object's image has no Zernike defocus (best focus, :func:`best_focus`) at
            ``wavelength_nm`` (a camera focusing; no accommodation).

        Returns
        -------
        SchematicEye
        """
        surfaces = surfaces_from_table(rows)
        nm = check_wavelength_nm(wavelength_nm)

        def make(image_distance=None):
            rows_ = list(surfaces)
            if image_distance is not None:
                s = rows_[-2]
                rows_[-2] = Surface(s.radius_mm, s.conic, image_distance, s.material, s.is_stop,
                                    s.semi_diameter_mm, s.name)
            return cls(rows_, pupil_mm=pupil_mm, distance_mm=distance_mm, wavelength_nm=nm, name=name,
                       gaze=gaze, check=image_distance is None)
        if focus_mm is None:
            return make()
        f = check_positive("focus_mm", focus_mm, allow_inf=True)
        paraxial = OpticalSystem(surfaces).image_distance_for(f, nm)
        if paraxial < 0:
            raise VcsimError(f"{name}: the image of a plane at {f:g} mm lies before the last surface")
        distance = FAR_MM if math.isinf(f) else f

        def miss(d):                      # the image's Zernike defocus at that image distance
            return defocus_at(make(d), distance)
        lo, hi = paraxial * 0.98, paraxial * 1.02
        if miss(lo) * miss(hi) > 0:
            raise VcsimError(f"{name}: no image distance within 2 % of the paraxial one focuses it at {f:g} mm")
        eye = make(brentq(miss, lo, hi, xtol=1e-12, rtol=1e-14))
        eye.check_axial_bundle()
        return eye

    # -- where the eye is ----------------------------------------------------------------------
    @property
    def entrance_pupil_z(self) -> float:
        """z of the entrance pupil (mm behind the first vertex, eye frame)."""
        return self.paraxial.entrance_pupil_z

    @property
    def display_z(self) -> float:
        """z of the display plane in the display frame (the unturned eye's frame)."""
        return self.entrance_pupil_z - self.distance_mm

    @functools.cached_property
    def pupil_centre(self) -> np.ndarray:
        """The entrance pupil's centre in the display frame (it moves as the eye turns)."""
        return self.gaze.point_to_display([0.0, 0.0, self.entrance_pupil_z])

    @property
    def pupil_position_mm(self) -> tuple[float, float, float]:
        """(x, y) of the pupil centre relative to the unturned axis and its distance to the display."""
        e = self.pupil_centre
        return float(e[0]), float(e[1]), float(e[2] - self.display_z)

    @functools.cached_property
    def iris_radius_mm(self) -> float:
        """The real iris: the radius at which the real rim ray of the on-axis bundle from the display
        crosses the stop, so that on the axis the real pupil is the model's (the paraxial size,
        ``pupil_mm / (2 m_p)``, is crossed by that ray farther out: the cornea's pupil aberration,
        1.7 % for the Navarro eye at 6 mm). Off the axis the real pupil then differs from the disk
        only by that aberration's field dependence (:mod:`vcsim.eyes.field`)."""
        stop = self.system.stop_index
        if stop is None:
            raise VcsimError(f"{self.name}: the eye has no aperture stop (is_stop)")
        if stop == 0:                        # the stop in front (a camera): it is the entrance pupil
            return float(self.pupil_radius_mm)
        upto = OpticalSystem(list(self.system.surfaces[:stop + 1]), self.system.object_material)
        start, direction, _ = self.system.rays_to(np.array([[0.0, 0.0, self.display_z]]),
                                               np.array([[self.pupil_radius_mm, 0.0, self.entrance_pupil_z]]))
        tr = upto.trace(*start.T, *direction.T, self.wavelength_nm)
        if not bool(tr.valid[0]):
            raise VcsimError(f"{self.name}: the rim ray of the {self.pupil_mm:g} mm pupil does not reach the iris")
        return float(math.hypot(float(tr.x[0]), float(tr.y[0])))

    def stop_radius_of(self, pupil_xy, display_xy) -> np.ndarray:
        """Where the rays from display points X through pupil points A cross the aperture stop: their
        distance from the axis there (mm; NaN for a ray that does not get there)."""
        stop = self.system.stop_index
        start, unit = self._display_rays(pupil_xy, display_xy)
        if stop == 0:                      # the stop in front: where the straight ray meets its plane
            t = (self.system.vertices_z[0] - start[..., 2]) / unit[..., 2]
            return np.hypot(start[..., 0] + t * unit[..., 0], start[..., 1] + t * unit[..., 1])
        upto = OpticalSystem(list(self.system.surfaces[:stop]) + [Surface(name="stop", material=None)],
                             self.system.object_material)
        tr = upto.trace(*np.moveaxis(start, -1, 0), *np.moveaxis(unit, -1, 0), self.wavelength_nm)
        return np.where(tr.valid, np.hypot(tr.x, tr.y), np.nan)

    def real_pupils(self, display_xy) -> list[PupilRegion]:
        """The real pupil seen from each display point (F, 2) (:mod:`vcsim.eyes.pupil`): the ellipse
        fitted to the rim of the rays that pass the real iris, the rim found per direction by the
        secant method on where the ray crosses the stop."""
        eye, r = self, self.pupil_radius_mm
        f = np.asarray(display_xy, dtype=float).reshape(-1, 1, 2)
        phi = 2 * np.pi * np.arange(RIM_DIRECTIONS) / RIM_DIRECTIONS
        unit = np.stack([np.cos(phi), np.sin(phi)], axis=-1)[None]                  # (1, K, 2)
        target = eye.iris_radius_mm

        def miss(rho):
            return eye.stop_radius_of(rho[..., None] * unit, f) - target
        r0, r1 = np.full((len(f), RIM_DIRECTIONS), r), np.full((len(f), RIM_DIRECTIONS), 1.01 * r)
        m0, m1 = miss(r0), miss(r1)
        for _ in range(8):
            step = np.where(m1 != m0, m1 * (r1 - r0) / np.where(m1 != m0, m1 - m0, 1.0), 0.0)
            r0, m0, r1 = r1, m1, r1 - step
            m1 = miss(r1)
        if not (np.all(np.isfinite(m1)) and np.abs(m1).max() < 1e-9 and np.abs(r1 / r - 1).max() < 0.05):
            raise VcsimError(f"{eye.name} eye: the real pupil seen from the display is not within 5 % of the "
                             "model's (or its rim rays do not reach the iris)")
        return [fit_ellipse(rho[:, None] * unit[0]) for rho in r1]

    @functools.cached_property
    def chief_rays(self) -> ChiefRayMap:
        """The chief-ray mapping that says where a retinal point is perceived (module doc)."""
        ze = self.entrance_pupil_z

        def signed_radius(t):
            o = np.stack([100.0 * t, np.zeros_like(t), np.full_like(t, ze - 100.0)], axis=-1)
            start, direction, _ = self.system.rays_to(o, np.broadcast_to([0.0, 0.0, ze], o.shape))
            tr = self.system.trace(*start.T, *direction.T, self.wavelength_nm)
            return np.where(tr.valid, tr.x, np.nan)
        return ChiefRayMap.fit(signed_radius, self.name)

    # -- tracing -------------------------------------------------------------------------------
    def _display_rays(self, pupil_xy, display_xy):
        """Eye-frame start points and directions of the rays from display points X through pupil
        points A (display frame, unturned axis; A on the plane through the pupil centre)."""
        a, x = as_points(pupil_xy, display_xy)
        e, g = self.pupil_centre, self.gaze
        ox, oy, oz = g.to_eye(x[..., 0], x[..., 1], np.full(x.shape[:-1], self.display_z))
        tx, ty, tz = g.to_eye(e[0] + a[..., 0], e[1] + a[..., 1], np.full(a.shape[:-1], e[2]))
        start, unit, _ = self.system.rays_to(np.stack([ox, oy, oz], -1), np.stack([tx, ty, tz], -1))
        return start, unit

    def trace_from_display(self, pupil_xy, display_xy, *, clip_stop: bool = False) -> TraceResult:
        """Trace the rays from display points X aimed at pupil points A to the image surface.

        Parameters
        ----------
        pupil_xy, display_xy : array_like, shape (..., 2)
            A (mm, relative to the pupil centre) and X (mm, relative to the unturned axis), broadcast.
        clip_stop : bool, optional
            Also flag rays outside the real iris (:attr:`iris_radius_mm`).

        Returns
        -------
        TraceResult
        """
        start, unit = self._display_rays(pupil_xy, display_xy)
        return self.system.trace(start[..., 0], start[..., 1], start[..., 2], unit[..., 0], unit[..., 1],
                                 unit[..., 2], self.wavelength_nm,
                                 stop_radius_mm=self.iris_radius_mm if clip_stop else None)

    def perceived(self, qx, qy, xp=np):
        """Where a retinal point (eye frame) is perceived: the display point of its chief ray."""
        tx, ty = self.chief_rays.to_slopes(qx, qy, xp)
        g, e = self.gaze, self.pupil_centre
        if not g.turned:
            return e[0] + self.distance_mm * tx, e[1] + self.distance_mm * ty
        wx, wy, wz = g.direction_to_display(tx, ty, -1.0 + 0.0 * tx)   # from the pupil towards the display
        s = (self.display_z - e[2]) / wz
        return e[0] + s * wx, e[1] + s * wy

    def landing_valid(self, pupil_xy, display_xy, *, clip_stop: bool = False):
        """Perceived positions and the mask of rays that reached the image surface.

        Parameters
        ----------
        pupil_xy, display_xy : array_like, shape (..., 2)
        clip_stop : bool, optional
            Also mark rays stopped by the real iris as invalid.

        Returns
        -------
        tuple of ndarray
            ``(P, valid)``: P of shape (..., 2) (NaN where not valid), valid of shape (...).
        """
        tr = self.trace_from_display(pupil_xy, display_xy, clip_stop=clip_stop)
        valid = np.asarray(tr.valid)
        px, py = self.perceived(np.where(valid, tr.x, np.nan), np.where(valid, tr.y, np.nan))
        return np.stack([px, py], axis=-1), valid

    def landing_xy(self, ax, ay, xx, xy, xp=np, clip_stop: bool = False):
        """Exact-trace landing per component (NaN for rays that miss a surface or are reflected, or,
        with ``clip_stop``, are stopped by the real iris).

        With ``xp`` other than NumPy (e.g. :func:`vcsim.eyes.surfaces.drjit_namespace` and Dr.Jit
        arrays) the same trace and mapping run on those arrays (an unturned eye: the renderer's
        case; a turned one traces on NumPy).
        """
        if xp is np:
            p, _ = self.landing_valid(np.stack([ax, ay], axis=-1), np.stack([xx, xy], axis=-1), clip_stop=clip_stop)
            return p[..., 0], p[..., 1]
        if self.gaze.turned:
            raise VcsimError("a turned schematic eye traces on NumPy arrays only")
        ze, d = self.entrance_pupil_z, self.distance_mm
        zero = ax * 0.0
        tr = self.system.trace(xx, xy, zero + (ze - d), ax - xx, ay - xy, zero + d, self.wavelength_nm, xp=xp,
                               stop_radius_mm=self.iris_radius_mm if clip_stop else None)
        px, py = self.perceived(tr.x, tr.y, xp)
        return xp.where(tr.valid, px, math.nan), xp.where(tr.valid, py, math.nan)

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
        ze = self.entrance_pupil_z
        start, unit, _ = self.system.rays_to(np.array([0.0, 0.0, ze - self.distance_mm]),
                                          np.stack([a[:, 0], a[:, 1], np.full(len(a), ze)], axis=-1))
        tr = self.system.trace(*start.T, *unit.T, self.wavelength_nm)
        if not np.all(tr.valid):
            i = int(np.argmax(~tr.valid))
            s = self.system.surfaces[tr.failed_at[i]]
            raise VcsimError(f"{self.name} eye: the axial ray bundle of a {self.pupil_mm:g} mm pupil "
                             f"{FAILURES[int(tr.failure[i])]} at surface {s.name!r}")

    # -- wavefront -----------------------------------------------------------------------------
    def field_object(self, field_deg=(0.0, 0.0), distance_mm: float | None = None) -> np.ndarray:
        """The eye-frame object point at field angles ``(x, y)`` degrees from the eye's axis, on the
        plane ``distance_mm`` (default the display's) in front of the entrance pupil."""
        d = self.distance_mm if distance_mm is None else float(distance_mm)
        return np.array([d * math.tan(math.radians(field_deg[0])), d * math.tan(math.radians(field_deg[1])),
                         self.entrance_pupil_z - d])

    def zernike_um(self, n_terms: int = 28) -> np.ndarray:
        """OSA coefficients (um) of the wave aberration of the on-axis display point at
        ``distance_mm``, fitted to the exact optical paths (:mod:`vcsim.eyes.traced_wavefront`).

        Relative to a wavefront focused on the display; OSA orientation and normalisation over the
        entrance pupil's radius; piston 0.

        Parameters
        ----------
        n_terms : int, optional
            Number of coefficients (up to 66 tested).

        Returns
        -------
        ndarray

        References
        ----------
        ANSI Z80.28-2004; thesis Sec. 3.1.2 (the wavefront map) and Sec. 8.1.
        """
        return self.zernike_at((0.0, 0.0), n_terms)

    def zernike_at(self, field_deg=(0.0, 0.0), n_terms: int = 28) -> np.ndarray:
        """:meth:`zernike_um` for the display point at field angles ``(x, y)`` degrees from the
        eye's axis, ``distance_mm (tan x, tan y)`` (the eye's own optics: its gaze does not enter),
        over the entrance pupil's disk."""
        key = ("opl", float(field_deg[0]), float(field_deg[1]), int(n_terms))
        if key not in self._zernike_cache:
            self._zernike_cache[key] = fit_wavefront(self, self.field_object(field_deg), int(n_terms))
        return self._zernike_cache[key].copy()

    def landing_zernike_um(self, n_terms: int = 66) -> np.ndarray:
        """The Zernike expansion whose wavefront-slope landing ``P = d_o grad W(A)`` reproduces this
        eye's exact on-axis landing (a least-squares fit to the traced perceived offsets, not the
        wave aberration: the two differ by the pupil's distortion, 1-2 %; the isoplanatic reduced
        eye, :mod:`vcsim.eyes.reduced`, integrates this one)."""
        key = ("landing", int(n_terms))
        if key not in self._zernike_cache:
            order = zk.osa_nm(int(n_terms) - 1)[0]
            a, ww = pupil_grid(self.pupil_radius_mm, order)
            p, valid = self.landing_valid(a, np.tile(self.pupil_centre[:2], (len(a), 1)))
            if not valid.all():
                raise VcsimError(f"{self.name} eye: part of the {self.pupil_mm:g} mm pupil does not trace")
            s = (p - self.pupil_centre[:2]) / self.distance_mm
            ox, oy = zk.display_to_osa(a[:, 0], a[:, 1])
            gx, gy = zk.display_to_osa(s[:, 0], s[:, 1])
            self._zernike_cache[key] = zk.fit_zernike_gradient(ox, oy, gx * 1e3, gy * 1e3, int(n_terms),
                                                               radius=self.pupil_radius_mm, weights=ww)
        return self._zernike_cache[key].copy()

    # -- focus, power, wavelength --------------------------------------------------------------
    @property
    def power_d(self) -> float:
        """Paraxial equivalent power of the whole system (dioptres)."""
        return self.paraxial.power_d

    @functools.cached_property
    def best_focus_vergence_d(self) -> float:
        """Dioptric distance (from the entrance pupil) of the best focus: the object imaged with no
        Zernike defocus over the pupil (:func:`vcsim.eyes.traced_wavefront.best_focus`)."""
        return best_focus(self)

    @property
    def focus_vergence_d(self) -> float:
        """:attr:`best_focus_vergence_d` (the meaning of focus for every eye model)."""
        return self.best_focus_vergence_d

    @property
    def focus_mm(self) -> float:
        """Best-focus distance from the entrance pupil (``inf``; negative beyond infinity)."""
        v = self.best_focus_vergence_d
        return math.inf if v == 0 else 1000.0 / v

    @property
    def paraxial_focus_mm(self) -> float:
        """Paraxial retina-conjugate distance from the entrance pupil (where the pupil's centre focuses)."""
        return self.paraxial.focus_mm

    @property
    def accommodation_d(self) -> float | None:
        """Accommodation of the crystalline lens (None for a fixed system)."""
        return self._accommodation

    def at_wavelength(self, nm: float) -> SchematicEye:
        """The same eye (same accommodation, same geometry, same gaze) with its media at another wavelength.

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
                            wavelength_nm=nm, accommodation_d=self._accommodation, name=self.name, gaze=self.gaze)

    def paraxial_summary(self) -> dict[str, float]:
        """First-order figures (mm from the first vertex unless stated)."""
        p = self.paraxial
        return {"power_d": p.power_d, "focal_length_mm": p.focal_length_mm,
                "image_focal_length_mm": p.image_focal_length_mm, "front_focal_z": p.front_focal_z,
                "back_focal_z": p.back_focal_z, "principal_z": p.principal_z,
                "principal_image_z": p.principal_image_z, "nodal_z": p.nodal_z,
                "nodal_image_z": p.nodal_image_z, "entrance_pupil_z": p.entrance_pupil_z,
                "exit_pupil_z": p.exit_pupil_z, "pupil_magnification": p.pupil_magnification,
                "stop_radius_mm": self.stop_radius_mm, "image_z": p.image_z, "paraxial_focus_mm": p.focus_mm,
                "paraxial_focus_vergence_d": p.focus_vergence_d}

    def describe(self) -> dict:
        """:meth:`Eye.describe` plus the paraxial summary and the surface list."""
        out = super().describe()
        out["name"] = self.name
        out["paraxial"] = self.paraxial_summary()
        out["paraxial_focus_mm"] = self.paraxial_focus_mm
        n = self.system.indices(self.wavelength_nm) + [None]
        out["surfaces"] = [{"name": s.name, "z_mm": z, "radius_mm": s.radius_mm, "conic": s.conic,
                            "thickness_mm": s.thickness_mm, "index_after": n[i + 1], "is_stop": s.is_stop}
                           for i, (s, z) in enumerate(zip(self.system.surfaces, self.system.vertices_z))]
        return out

    def __repr__(self) -> str:
        acc = "" if self._accommodation is None else f", accommodation_d={self._accommodation:.4g}"
        return (f"SchematicEye({self.name!r}, pupil_mm={self.pupil_mm:g}, distance_mm={self.distance_mm:g}, "
                f"wavelength_nm={self.wavelength_nm:g}{acc}, power_d={self.power_d:.4f})")
