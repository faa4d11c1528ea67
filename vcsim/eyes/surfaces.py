"""Centred systems of conic surfaces: exact vectorised ray tracing and paraxial (first-order) optics.

Surfaces are conicoids of revolution about the ``z`` axis (light travels towards +z), vertex at
``z_i``, sag ``z = c r^2 / (1 + sqrt(1 - (1 + k) c^2 r^2))`` (c = 1/R, k the conic constant: 0 sphere,
-1 paraboloid, < -1 hyperboloid, between -1 and 0 prolate ellipsoid). Rays are intersected exactly
(the conic's implicit quadric ``c (x^2 + y^2 + (1 + k) z^2) - 2 z = 0`` and the root on the vertex's
sheet, Spencer & Murty 1962), refracted by the vector form of Snell's law, and flagged per ray when
they miss a surface (no real intersection, the far sheet, outside a semi-diameter, behind the ray),
are totally internally reflected, or (optionally) are stopped by the aperture stop.

The per-ray functions (:func:`intersect_conic`, :func:`conic_normal`, :func:`refract`) use only
``+ - * /``, ``sqrt`` and ``where`` of an array module ``xp`` so that they run on Dr.Jit arrays too.

Approximations: geometric optics; homogeneous media (no gradient-index lens); centred, rotationally
symmetric surfaces. Paraxial quantities use the ``(y, n u)`` transfer matrices of first-order optics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes.materials import AIR, Material

__all__ = [
    "FAILURES", "OpticalSystem", "Paraxial", "Surface", "TraceResult", "conic_normal", "conic_sag", "drjit_namespace",
    "intersect_conic", "refract",
]

NEAR_MM = 100.0   # rays farther than this in front of a surface are moved to this distance before intersecting

FAILURES = {0: "ok", 1: "misses the surface", 2: "is totally internally reflected",
            3: "falls outside the semi-diameter", 4: "is blocked by the aperture stop"}


def drjit_namespace() -> SimpleNamespace:
    """The ``xp`` namespace for Dr.Jit arrays.

    Returns
    -------
    types.SimpleNamespace
        ``sqrt`` (``drjit.sqrt``) and ``where`` (``drjit.select``).
    """
    import drjit as dr

    return SimpleNamespace(sqrt=dr.sqrt, where=dr.select)


# -- surfaces --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Surface:
    """One conic surface of a centred system.

    Attributes
    ----------
    radius_mm : float
        Vertex radius of curvature R (positive: centre of curvature behind the vertex); ``inf`` = plane.
    conic : float
        Conic constant k (``Q`` in the eye literature).
    thickness_mm : float
        Vertex distance to the next surface.
    material : Material or None
        Medium after the surface (None for the image surface: no refraction).
    is_stop : bool
        The aperture stop (a plane surface with the same medium on both sides, e.g. the iris).
    semi_diameter_mm : float
        Clear semi-aperture (rays outside are flagged); ``inf`` = unlimited.
    name : str
        Label for messages.
    """

    radius_mm: float = math.inf
    conic: float = 0.0
    thickness_mm: float = 0.0
    material: Material | None = AIR
    is_stop: bool = False
    semi_diameter_mm: float = math.inf
    name: str = ""

    @property
    def curvature(self) -> float:
        """c = 1/R (0 for a plane)."""
        return 0.0 if math.isinf(self.radius_mm) else 1.0 / self.radius_mm


def conic_sag(r, radius_mm: float, conic: float):
    """Sag ``z(r) = c r^2 / (1 + sqrt(1 - (1 + k) c^2 r^2))`` of a conic.

    Parameters
    ----------
    r : array_like
        Radial distance from the axis.
    radius_mm : float
        Vertex radius (``inf`` for a plane).
    conic : float
        Conic constant k.

    Returns
    -------
    ndarray
        NaN beyond the conic's extent.
    """
    c = 0.0 if math.isinf(radius_mm) else 1.0 / radius_mm
    r = np.asarray(r, dtype=float)
    arg = 1.0 - (1.0 + conic) * c * c * r * r
    with np.errstate(invalid="ignore"):
        return np.where(arg >= 0, c * r * r / (1.0 + np.sqrt(np.maximum(arg, 0.0))), np.nan)


def intersect_conic(px, py, pz, dx, dy, dz, c: float, k: float, xp=np):
    """Distance along a unit direction from P to the conic whose vertex is at the local origin.

    Solves ``a t^2 + 2 b t + g = 0`` of the quadric ``c (x^2 + y^2 + (1+k) z^2) - 2 z = 0`` with the
    root that reduces to ``-p_z / d_z`` for a plane (Spencer & Murty, JOSA 52, 672 (1962)):
    ``t = g / (sqrt(b^2 - a g) - b)``.

    Parameters
    ----------
    px, py, pz : array
        Ray points in the surface's local frame (vertex at the origin).
    dx, dy, dz : array
        Unit directions.
    c, k : float
        Vertex curvature and conic constant.
    xp : module, optional
        Array module with ``sqrt`` and ``where``.

    Returns
    -------
    tuple
        ``(t, ok)``: ``ok`` is False where there is no real intersection on the vertex's sheet ahead.
    """
    kk = 1.0 + k
    a = c * (dx * dx + dy * dy + kk * dz * dz)
    b = c * (px * dx + py * dy + kk * pz * dz) - dz
    g = c * (px * px + py * py + kk * pz * pz) - 2.0 * pz
    disc = b * b - a * g
    ok = disc >= 0.0
    den = xp.sqrt(xp.where(ok, disc, 0.0)) - b
    ok = ok & (den > 0.0)
    t = g / xp.where(ok, den, 1.0)
    z = pz + t * dz
    ok = ok & (1.0 - c * kk * z > 0.0) & (t > -1e-9)
    return t, ok


def conic_normal(x, y, z, c: float, k: float, xp=np):
    """Unit normal ``(-c x, -c y, 1 - c (1 + k) z) / |.|`` of the conic, +z at the vertex.

    Parameters
    ----------
    x, y, z : array
        Points on the surface (local frame).
    c, k : float
        Vertex curvature and conic constant.
    xp : module, optional

    Returns
    -------
    tuple
        ``(n_x, n_y, n_z)``.
    """
    nx, ny, nz = -c * x, -c * y, 1.0 - c * (1.0 + k) * z
    inv = 1.0 / xp.sqrt(nx * nx + ny * ny + nz * nz)
    return nx * inv, ny * inv, nz * inv


def refract(dx, dy, dz, nx, ny, nz, mu, xp=np):
    """Vector Snell's law ``d' = mu d + (sqrt(1 - mu^2 (1 - cos^2 i)) - mu cos i) n``, ``mu = n1/n2``.

    Parameters
    ----------
    dx, dy, dz : array
        Unit incident directions.
    nx, ny, nz : array
        Unit surface normals (reoriented along the ray here).
    mu : float
        Index ratio ``n1 / n2``.
    xp : module, optional

    Returns
    -------
    tuple
        ``(dx', dy', dz', ok)``; ``ok`` False on total internal reflection (the direction is then
        left unchanged).

    References
    ----------
    Born & Wolf, *Principles of Optics*, Sec. 1.5; Spencer & Murty, JOSA 52, 672 (1962).
    """
    cosi = dx * nx + dy * ny + dz * nz
    s = xp.where(cosi < 0.0, -1.0, 1.0)
    nx, ny, nz, cosi = nx * s, ny * s, nz * s, cosi * s
    kk = 1.0 - mu * mu * (1.0 - cosi * cosi)
    ok = kk >= 0.0
    g = xp.sqrt(xp.where(ok, kk, 0.0)) - mu * cosi
    ox = xp.where(ok, mu * dx + g * nx, dx)
    oy = xp.where(ok, mu * dy + g * ny, dy)
    oz = xp.where(ok, mu * dz + g * nz, dz)
    return ox, oy, oz, ok


# -- tracing ---------------------------------------------------------------------------------------
@dataclass
class TraceResult:
    """Rays at the image surface.

    Attributes
    ----------
    x, y, z : arrays
        Intersection with the image surface (system coordinates, first vertex at z = 0).
    dx, dy, dz : arrays
        Unit directions arriving there.
    opl : array
        Optical path length from the ray origins (mm).
    valid : array of bool
        Rays that reached the image surface through every surface.
    failed_at : ndarray of int
        Index of the first surface a ray failed at (-1 if valid); NumPy only.
    failure : ndarray of int
        Reason code at that surface (see ``FAILURES``); NumPy only.
    """

    x: object
    y: object
    z: object
    dx: object
    dy: object
    dz: object
    opl: object
    valid: object
    failed_at: np.ndarray | None = None
    failure: np.ndarray | None = None


@dataclass(frozen=True)
class Paraxial:
    """First-order properties of a system at one wavelength (z from the first vertex, mm).

    Attributes
    ----------
    power_d : float
        Equivalent power (dioptres).
    front_focal_z, back_focal_z : float
        Focal points F and F'.
    principal_z, principal_image_z : float
        Principal points H and H'.
    nodal_z, nodal_image_z : float
        Nodal points N and N'.
    entrance_pupil_z : float
        Paraxial image of the stop centre in object space.
    exit_pupil_z : float
        Paraxial image of the stop centre in image space (where the image-side reference sphere
        of the wave aberration is centred on the pupil).
    pupil_magnification : float
        Entrance-pupil radius / stop radius.
    image_z : float
        Vertex of the image surface.
    object_index, image_index : float
        Refractive indices of object and image space.
    abcd : tuple
        ``(A, B, C, D)`` of the ``(y, n u)`` matrix from the first vertex (object side) to the image vertex.
    """

    power_d: float
    front_focal_z: float
    back_focal_z: float
    principal_z: float
    principal_image_z: float
    nodal_z: float
    nodal_image_z: float
    entrance_pupil_z: float
    exit_pupil_z: float
    pupil_magnification: float
    image_z: float
    object_index: float
    image_index: float
    abcd: tuple = field(repr=False)

    @property
    def focal_length_mm(self) -> float:
        """Object-space focal length ``n / P`` (mm)."""
        return 1000.0 * self.object_index / self.power_d

    @property
    def image_focal_length_mm(self) -> float:
        """Image-space focal length ``n' / P`` (mm)."""
        return 1000.0 * self.image_index / self.power_d

    @property
    def focus_vergence_d(self) -> float:
        """Dioptric distance, from the entrance pupil, of the object plane imaged on the image vertex.

        ``1000 / (z_E - z_o)`` with ``z_o = n B / A`` the conjugate; 0 at infinity, negative when the
        conjugate is virtual (beyond infinity: a hyperopic, or insufficiently accommodated, eye).
        """
        a, b, _, _ = self.abcd
        return 1000.0 * a / (a * self.entrance_pupil_z - self.object_index * b)

    @property
    def focus_mm(self) -> float:
        """``1000 / focus_vergence_d`` (``inf`` for 0, negative beyond infinity)."""
        v = self.focus_vergence_d
        return math.inf if v == 0 else 1000.0 / v

    def chief_ray_magnification(self, distance_mm: float) -> float:
        """Paraxial chief-ray magnification.

        Parameters
        ----------
        distance_mm : float
            Object plane in front of the entrance pupil.

        Returns
        -------
        float
            Image-vertex height of the chief ray per object height (negative: inverted image).
        """
        a, b, _, _ = self.abcd
        return (a * self.entrance_pupil_z - self.object_index * b) / float(distance_mm)


class OpticalSystem:
    """A sequence of :class:`Surface` objects; the last one is the image surface.

    Parameters
    ----------
    surfaces : sequence of Surface
        Object-to-image order; the first vertex is at z = 0.
    object_material : Material, optional
        Medium of object space (air).
    """

    def __init__(self, surfaces: Sequence[Surface], object_material: Material = AIR):
        self.surfaces = tuple(surfaces)
        if len(self.surfaces) < 2:
            raise VcsimError("an optical system needs at least one surface and an image surface")
        for s in self.surfaces:
            if not isinstance(s, Surface):
                raise VcsimError(f"not a Surface: {s!r}")
            if s.is_stop and not math.isinf(s.radius_mm):
                raise VcsimError(f"the aperture stop {s.name!r} must be a plane (radius_mm = inf)")
            if not math.isfinite(s.thickness_mm) or not math.isfinite(s.conic):
                raise VcsimError(f"surface {s.name!r}: thickness and conic must be finite")
        if sum(s.is_stop for s in self.surfaces) > 1:
            raise VcsimError("an optical system can have only one aperture stop")
        self.object_material = object_material
        z = [0.0]
        for s in self.surfaces[:-1]:
            z.append(z[-1] + s.thickness_mm)
        self.vertices_z = tuple(z)
        stops = [i for i, s in enumerate(self.surfaces) if s.is_stop]
        self.stop_index = stops[0] if stops else None

    def indices(self, wavelength_nm: float) -> list[float]:
        """Refractive index in front of each surface (object space first; the last is image space).

        Parameters
        ----------
        wavelength_nm : float

        Returns
        -------
        list of float
        """
        n = [self.object_material.index(wavelength_nm)]
        for s in self.surfaces[:-1]:
            n.append(s.material.index(wavelength_nm) if s.material is not None else n[-1])
        return n

    # -- exact rays ----------------------------------------------------------------------------
    def rays_to(self, origin, target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rays from points ``origin`` towards ``target`` ((..., 3) each, system coordinates),
        started just in front of the first surface: ``(start, unit direction, excess)``, with
        ``excess`` the object-space leg from the origin to the start less its axial part (the same
        for every ray from one origin plane), computed without cancellation for far origins."""
        o, t = np.broadcast_arrays(np.asarray(origin, dtype=float), np.asarray(target, dtype=float))
        v = t - o
        if np.any(v[..., 2] <= 0):
            raise VcsimError("a ray towards the system must travel into it (+z)")
        first = self.surfaces[0]
        depth = (1.0 / abs(first.curvature) if first.curvature else 0.0) + 1.0
        z_start = np.maximum(o[..., 2], self.vertices_z[0] - depth)
        axial = z_start - o[..., 2]
        tan2 = (v[..., 0] ** 2 + v[..., 1] ** 2) / v[..., 2] ** 2
        excess = axial * tan2 / (np.sqrt(1.0 + tan2) + 1.0)           # axial (sec(theta) - 1)
        unit = v / np.linalg.norm(v, axis=-1, keepdims=True)
        start = o + v * (axial / v[..., 2])[..., None]
        return start, unit, excess

    def trace(self, ox, oy, oz, dx, dy, dz, wavelength_nm: float, *, stop_radius_mm: float | None = None,
              xp=np) -> TraceResult:
        """Trace rays from origins (object space) to the image surface.

        Parameters
        ----------
        ox, oy, oz : arrays
            Ray origins in object space (z < first vertex).
        dx, dy, dz : arrays
            Directions (normalised here; dz > 0).
        wavelength_nm : float
            Wavelength for the media.
        stop_radius_mm : float, optional
            Flag rays outside this radius at the aperture stop (no clipping when None).
        xp : module, optional
            Array module (NumPy default); ``failed_at``/``failure`` are only filled for NumPy.

        Returns
        -------
        TraceResult
        """
        nidx = self.indices(wavelength_nm)
        inv = 1.0 / xp.sqrt(dx * dx + dy * dy + dz * dz)
        dx, dy, dz = dx * inv, dy * inv, dz * inv
        x, y, z = ox, oy, oz
        opl = ox * 0.0
        valid = (ox * 0.0) == 0.0
        numpy = xp is np
        if numpy:
            shape = np.broadcast(np.asarray(ox), np.asarray(dx)).shape
            failed_at = np.full(shape, -1, dtype=int)
            failure = np.zeros(shape, dtype=int)
            valid = np.ones(shape, dtype=bool)

        def mark(ok, i, code):
            nonlocal valid
            if numpy:
                new = valid & ~ok
                failed_at[new] = i
                failure[new] = code
            valid = valid & ok

        for i, s in enumerate(self.surfaces):
            c, k, zv = s.curvature, s.conic, self.vertices_z[i]
            lz = z - zv
            # a ray from far away first goes straight to near the vertex: the quadric's terms in
            # z^2 would otherwise cancel (a display 1e9 mm away: 12 um of defocus from rounding)
            step = xp.where(lz < -NEAR_MM, (-NEAR_MM - lz) / dz, 0.0)
            x, y, lz = x + step * dx, y + step * dy, lz + step * dz
            opl = opl + nidx[i] * step
            t, ok = intersect_conic(x, y, lz, dx, dy, dz, c, k, xp)
            mark(ok, i, 1)
            t = xp.where(ok, t, 0.0)
            x, y, lz = x + t * dx, y + t * dy, lz + t * dz
            z = lz + zv
            opl = opl + nidx[i] * t
            r2 = x * x + y * y
            if math.isfinite(s.semi_diameter_mm):
                mark(r2 <= s.semi_diameter_mm ** 2, i, 3)
            if s.is_stop and stop_radius_mm is not None:
                mark(r2 <= float(stop_radius_mm) ** 2 * (1 + 1e-12), i, 4)
            if s.material is None or i == len(self.surfaces) - 1:
                continue
            n1, n2 = nidx[i], nidx[i + 1]
            if n1 != n2:
                nx, ny, nz = conic_normal(x, y, lz, c, k, xp)
                dx, dy, dz, ok = refract(dx, dy, dz, nx, ny, nz, n1 / n2, xp)
                mark(ok, i, 2)
        return TraceResult(x, y, z, dx, dy, dz, opl, valid,
                           failed_at if numpy else None, failure if numpy else None)

    # -- first-order optics --------------------------------------------------------------------
    def paraxial(self, wavelength_nm: float) -> Paraxial:
        """Paraxial properties: power, cardinal points, entrance pupil, conjugates.

        Parameters
        ----------
        wavelength_nm : float

        Returns
        -------
        Paraxial

        References
        ----------
        Atchison & Smith, *Optics of the Human Eye* (2000), ch. 5 and App. A (paraxial ray tracing,
        cardinal points, pupils).
        """
        nidx = self.indices(wavelength_nm)
        m = np.eye(2)
        m_stop = np.eye(2) if self.stop_index in (None, 0) else None
        last = len(self.surfaces) - 1
        for i, s in enumerate(self.surfaces[:-1]):
            if i == self.stop_index:
                m_stop = m.copy()
            phi = (nidx[i + 1] - nidx[i]) * s.curvature
            m = np.array([[1.0, 0.0], [-phi, 1.0]]) @ m
            m = np.array([[1.0, s.thickness_mm / nidx[i + 1]], [0.0, 1.0]]) @ m
        if self.stop_index == last:
            m_stop = m.copy()
        (a, b), (c, d) = m
        n0, n1 = nidx[0], nidx[-1]
        if c == 0:
            raise VcsimError("the optical system has no power (afocal)")
        zi = self.vertices_z[-1]
        zh = n0 * (d - 1.0) / c
        zh2 = zi + n1 * (1.0 - a) / c
        (sa, sb), _ = m_stop
        after = m @ np.linalg.inv(m_stop)                # stop plane -> image vertex
        exit_pupil_z = zi - n1 * after[0, 1] / after[1, 1] if after[1, 1] != 0 else math.inf
        if sa == 0:
            raise VcsimError("the aperture stop is imaged to infinity in object space")
        return Paraxial(power_d=-1000.0 * c, front_focal_z=n0 * d / c, back_focal_z=zi - n1 * a / c,
                        principal_z=zh, principal_image_z=zh2, nodal_z=zh - (n1 - n0) / c,
                        nodal_image_z=zh2 - (n1 - n0) / c, entrance_pupil_z=n0 * sb / sa,
                        exit_pupil_z=float(exit_pupil_z),
                        pupil_magnification=1.0 / sa, image_z=zi, object_index=n0, image_index=n1,
                        abcd=(float(a), float(b), float(c), float(d)))

    def image_distance_for(self, object_distance_mm: float, wavelength_nm: float) -> float:
        """Paraxial image distance of an axial object.

        Parameters
        ----------
        object_distance_mm : float
            Object in front of the entrance pupil (``inf`` allowed).
        wavelength_nm : float

        Returns
        -------
        float
            Distance from the last refracting vertex to the image.
        """
        probe = OpticalSystem(self.surfaces[:-1] + (Surface(),), self.object_material)
        nidx = probe.indices(wavelength_nm)
        m = np.eye(2)
        for i, s in enumerate(probe.surfaces[:-1]):
            phi = (nidx[i + 1] - nidx[i]) * s.curvature
            m = np.array([[1.0, 0.0], [-phi, 1.0]]) @ m
            if i < len(probe.surfaces) - 2:
                m = np.array([[1.0, s.thickness_mm / nidx[i + 1]], [0.0, 1.0]]) @ m
        ze = probe.paraxial(wavelength_nm).entrance_pupil_z
        n0 = nidx[0]
        if math.isinf(object_distance_mm):
            y0, w0 = 1.0, 0.0
        else:
            zo = ze - float(object_distance_mm)
            y0, w0 = -zo, n0       # ray through the axial object point with u = 1
        y, w = m @ np.array([y0, w0])
        if w >= 0:
            raise VcsimError(f"an object at {object_distance_mm:g} mm has no real image behind the system")
        return float(-y * nidx[-1] / w)
