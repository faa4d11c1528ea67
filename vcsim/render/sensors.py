"""Mitsuba 3 sensor plugins of vcsim's eye models: ``zernike_eye`` and ``schematic_eye``.

The thin-lens eye is Mitsuba's own ``thinlens``. The two other models of :mod:`vcsim.eyes` are
Python sensors, vectorised in Dr.Jit (``llvm_ad_rgb``, ``cuda_ad_rgb``), registered with
``mi.register_sensor`` by :func:`register` -- which :func:`vcsim.render.use_variant` calls, and
``import vcsim.render`` calls when a Mitsuba variant is already set. **A scene that uses them loads
only after** ``import vcsim.render`` (and a variant): the ``mitsuba`` command alone cannot load
Python plugins. Run a scene ``S.xml`` written by ``vcsim scene`` as::

    import mitsuba as mi, vcsim.render
    mi = vcsim.render.use_variant("llvm_ad_rgb")      # sets the variant and registers the sensors
    image = mi.render(mi.load_file("S.xml", pattern="P.exr"), spp=64)

Both sensors share the ``thinlens`` film geometry of :class:`vcsim.render.scene.Film`: the sensor
frame (``to_world``, the same ``lookat`` as the thin lens: origin at the entrance-pupil centre, local
+z towards the display, local x = display -x) and a horizontal ``fov`` that makes each film pixel a
square of pitch ``2 distance tan(fov / 2) / width`` on the display plane, ``distance`` in front of
the pupil. A film sample is a *perceived* point D there (the point whose image is the film point),
so photographs map to perceived images exactly as the thin lens' do.

Why the weights make the film and the hole estimators agree: the perceived cell value of the
contract is ``(1 / (|pupil| |cell|)) integral L(A, X) [P(A, X) in cell] dA dX`` over entrance-pupil
points A and display points X (hole sampling, :mod:`vcsim.render.holes`, estimates exactly this
with A uniform on the pupil and X uniform in the holes). A film sample draws (D, s) instead, s the
aperture sample; its weight is the Jacobian ``|d(A, X) / d(D, s)|`` over the sampling density,
normalised by the pupil area, so that a film pixel's mean is the same integral over the pixel:

* ``zernike_eye``: A = the aperture sample on the pupil disk, X = D + A beta - d_o grad W(A) (the
  contract inverted at fixed A). ``dX = dD`` at fixed A, so the weight is 1; measured across the
  field, W depends on X: X solves ``X = D + A beta - d_o grad W(A; X)`` and the weight is
  ``|dX/dD| = 1 / det(I + d_o d grad W / dX)``.
* ``schematic_eye``: the ray starts on the retina and is traced out of the eye; its (A, X) is where
  the object-space ray crosses the entrance-pupil and display planes. Etendue is conserved, so
  ``dA dX = (d_o^2 / cos^4 theta_o) n_v^2 |cos theta_q| cos theta_e / (|n_z| r^2) |dq/dD| dD de``
  (r: retina point q to rear-plane point e; theta_q against the retina normal n, theta_e against
  the axis; n_v the vitreous index; q = the landing of D's real chief ray, the eye's perceived
  position inverted, :class:`vcsim.eyes.chief_ray.ChiefRayMap`, whose area scale
  ``|dq/dD| = h'(t) h(t) / (t d_o^2)`` at slope ``t = |D| / d_o``), and
  ``weight = that Jacobian x |bounds| / (pi r_pupil^2)``, 0 for a blocked ray.

Approximations: geometric optics, one wavelength per render (the scene's, the colour channels of a
chromatic eye are rendered one by one), no diffraction; the sensors do not implement the
light-tracing interface (``sample_direction``, ``pdf_direction``, ``eval``): camera rays only.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
from dataclasses import dataclass

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes.chief_ray import ChiefRayMap
from vcsim.eyes.surfaces import conic_normal, intersect_conic, refract

__all__ = ["EXIT_PUPIL_BINS", "PLUGINS", "EyeOptics", "exit_pupil_bounds", "register",
           "trace_out_of_eye"]

PLUGINS = ("zernike_eye", "schematic_eye")
_HANDED: dict[str, object] = {}       # eyes handed to the sensors being loaded now (handed_eye)
EXIT_PUPIL_BINS = 16          # radial bins of the schematic eye's exit-pupil bounds (pbrt: 64)
_COARSE, _FINE, _RADII = 40, 64, 5
_REGISTERED: set[str] = set()


# ---- the schematic eye as plain numbers, and its reverse ray trace (NumPy or Dr.Jit) ------------

@dataclass(frozen=True)
class EyeOptics:
    """What ``schematic_eye`` traces: a centred system of conics, eye frame (mm; cornea vertex at
    z = 0, light enters towards +z, x and y the display's axes), at one wavelength.

    ``index[i]`` is the medium in front of surface i (``index[0]`` object space, ``index[-1]`` the
    vitreous); the last surface is the retina. ``iris_radius_mm`` is the stop's radius as the
    sensor uses it (the eye's real iris, :attr:`vcsim.eyes.SchematicEye.iris_radius_mm`); ``rear_z``
    the plane of the exit-pupil bounds (the last refracting vertex); ``chief`` the eye's chief-ray
    mapping between perceived points and retinal points.
    """

    curvature: tuple[float, ...]
    conic: tuple[float, ...]
    vertex_z: tuple[float, ...]
    index: tuple[float, ...]
    semi_diameter: tuple[float, ...]
    stop: int
    iris_radius_mm: float
    rear_z: float
    entrance_pupil_z: float
    chief: ChiefRayMap
    distance_mm: float
    pupil_radius_mm: float

    @classmethod
    def of(cls, eye, iris_radius_mm: float | None = None) -> EyeOptics:
        """The optics of a :class:`vcsim.eyes.SchematicEye` (its media at its wavelength)."""
        system = eye.system
        if system.stop_index is None:
            raise VcsimError(f"{eye.name}: the schematic eye sensor needs an aperture stop (is_stop)")
        surfaces = system.surfaces
        iris = eye.iris_radius_mm if iris_radius_mm is None else float(iris_radius_mm)
        return cls(curvature=tuple(float(s.curvature) for s in surfaces),
                   conic=tuple(float(s.conic) for s in surfaces),
                   vertex_z=tuple(float(z) for z in system.vertices_z),
                   index=tuple(float(n) for n in system.indices(eye.wavelength_nm)),
                   semi_diameter=tuple(float(s.semi_diameter_mm) for s in surfaces),
                   stop=int(system.stop_index), iris_radius_mm=iris,
                   rear_z=float(system.vertices_z[-2]), entrance_pupil_z=float(eye.entrance_pupil_z),
                   chief=eye.chief_rays, distance_mm=float(eye.distance_mm),
                   pupil_radius_mm=float(eye.pupil_radius_mm))


def _abs(v, xp):
    return xp.where(v < 0.0, -v, v)


def trace_out_of_eye(optics: EyeOptics, qx, qy, ex, ey, xp=np, area_scale=1.0):
    """Rays from retina points towards rear-plane points, traced out of the eye into object space.

    Parameters
    ----------
    optics : EyeOptics
    qx, qy : array
        Retina points (their x, y; z is the retina's sag there), eye frame.
    ex, ey : array
        Points on the plane ``z = optics.rear_z`` the ray starts towards (inside the vitreous).
    xp : module, optional
        Array module with ``sqrt`` and ``where`` (NumPy, or :func:`vcsim.eyes.surfaces.drjit_namespace`).
    area_scale : array, optional
        ``d_o^2 |dq/dD|`` of each retina point (:meth:`vcsim.eyes.chief_ray.ChiefRayMap.area_scale`).

    Returns
    -------
    tuple
        ``(x, y, z, dx, dy, dz, valid, jacobian)``: where the ray leaves the first surface and its
        unit direction in object space (dz < 0: towards the display), whether it got out (no missed
        surface, no total internal reflection, inside every semi-diameter and the iris), and
        ``|d(A, X) / d(D, e)|`` (module docstring; 0 where not valid), with A, X the ray's crossings
        of the entrance-pupil and display planes and D its perceived point.
    """
    c, k, zv = optics.curvature[-1], optics.conic[-1], optics.vertex_z[-1]
    r2 = qx * qx + qy * qy
    arg = 1.0 - (1.0 + k) * c * c * r2
    valid = arg >= 0.0
    sag = c * r2 / (1.0 + xp.sqrt(xp.where(valid, arg, 0.0)))
    qz = sag + zv
    vx, vy, vz = ex - qx, ey - qy, optics.rear_z - qz
    dist2 = vx * vx + vy * vy + vz * vz
    inv = 1.0 / xp.sqrt(dist2)
    dx, dy, dz = vx * inv, vy * inv, vz * inv
    nx, ny, nz = conic_normal(qx, qy, sag, c, k, xp)
    n_v = optics.index[-1]
    image_side = (n_v * n_v) * _abs(dz, xp) * _abs(dx * nx + dy * ny + dz * nz, xp) / (_abs(nz, xp) * dist2)
    # ---- surface by surface towards the cornea, in the mirrored frame z' = -z (rays travel +z') ----
    x, y, z, dz = qx, qy, -qz, -dz
    for i in range(len(optics.curvature) - 2, -1, -1):
        ci, ki, zi = -optics.curvature[i], optics.conic[i], -optics.vertex_z[i]
        t, ok = intersect_conic(x, y, z - zi, dx, dy, dz, ci, ki, xp)
        valid = valid & ok
        t = xp.where(ok, t, 0.0)
        x, y, z = x + t * dx, y + t * dy, z + t * dz
        rr = x * x + y * y
        if math.isfinite(optics.semi_diameter[i]):
            valid = valid & (rr <= optics.semi_diameter[i] ** 2)
        if i == optics.stop:
            valid = valid & (rr <= optics.iris_radius_mm ** 2)
        n_from, n_to = optics.index[i + 1], optics.index[i]
        if n_from != n_to:
            mx, my, mz = conic_normal(x, y, z - zi, ci, ki, xp)
            dx, dy, dz, ok = refract(dx, dy, dz, mx, my, mz, n_from / n_to, xp)
            valid = valid & ok
    n_o = optics.index[0]
    cos4 = (dz * dz) * (dz * dz)
    scale = area_scale / (n_o * n_o)
    jacobian = xp.where(valid & (cos4 > 0.0), scale * image_side / xp.where(cos4 > 0.0, cos4, 1.0), 0.0)
    return x, y, -z, dx, dy, -dz, valid, jacobian


@functools.lru_cache(maxsize=32)
def exit_pupil_bounds(optics: EyeOptics, rho_max_mm: float, bins: int = EXIT_PUPIL_BINS) -> np.ndarray:
    """(bins, 4) boxes ``x0, x1, y0, y1`` on the rear plane holding every ray that gets out of the eye.

    As pbrt's realistic camera (Pharr, Jakob & Humphreys, *PBR* 3rd ed., Sec. 6.4.5): bin i covers
    retina radii ``[i, i + 1] rho_max / bins``; retina points on the +x axis at radii across the bin
    send rays through a grid on the rear plane (a coarse grid over a square that must contain the
    bundle, then a finer one over the coarse box), and the bin's box is the bounding box of the
    rays that got out, grown by 1.5 grid cells (a convex bundle's boundary lies within one cell of
    a passing grid point). A retina point at azimuth phi samples its bin's box rotated by phi.
    A bin no ray gets out of has an empty box (zero area: its film pixels stay black).
    """
    out = np.zeros((bins, 4))
    half = 3.0 * optics.iris_radius_mm
    radii = np.linspace(0.0, 1.0, _RADII)
    for i in range(bins):
        rho = rho_max_mm * (i + radii) / bins
        box = _passing_box(optics, rho, -half, half, -half, half, _COARSE)
        tries = 0
        while box is not None and tries < 4 and (min(box[0], box[2]) <= -half * 0.999
                                                   or max(box[1], box[3]) >= half * 0.999):
            half, tries = 2.0 * half, tries + 1       # the bundle touched the search square: widen it
            box = _passing_box(optics, rho, -half, half, -half, half, _COARSE)
        if box is None:
            continue
        fine = _passing_box(optics, rho, *box, _FINE)
        out[i] = fine if fine is not None else box
    return out


def _passing_box(optics, rho, x0, x1, y0, y1, n):
    """Bounding box, grown by 1.5 cells, of the n x n grid points on [x0, x1] x [y0, y1] whose rays
    from the retina points (rho, 0) get out of the eye; None if none does."""
    gx, gy = np.linspace(x0, x1, n), np.linspace(y0, y1, n)
    ex, ey = (v.ravel() for v in np.meshgrid(gx, gy))
    qx = np.repeat(np.asarray(rho, float), ex.size)
    ex, ey = np.tile(ex, len(rho)), np.tile(ey, len(rho))
    valid = trace_out_of_eye(optics, qx, np.zeros_like(qx), ex, ey)[6]
    if not valid.any():
        return None
    cx, cy = 1.5 * (x1 - x0) / (n - 1), 1.5 * (y1 - y0) / (n - 1)
    return (ex[valid].min() - cx, ex[valid].max() + cx, ey[valid].min() - cy, ey[valid].max() + cy)


# ---- shared film geometry ---------------------------------------------------------------------

def _required(props, name: str, plugin: str) -> float:
    if name not in props:
        raise VcsimError(f"{plugin}: the float parameter {name!r} is required")
    return float(props[name])


def _film_geometry(sensor, props, plugin: str) -> None:
    """``distance``, ``fov`` (horizontal, degrees) and the film's half-size on the display plane."""
    sensor.distance = _required(props, "distance", plugin)
    fov = _required(props, "fov", plugin)
    if not (sensor.distance > 0 and 0 < fov < 180):
        raise VcsimError(f"{type(sensor).__name__}: distance must be > 0 and fov in (0, 180) degrees")
    width, height = (int(v) for v in sensor.film().size())
    sensor.half_x = sensor.distance * math.tan(math.radians(fov) / 2)
    sensor.half_y = sensor.half_x * height / width
    crop, offset = sensor.film().crop_size(), sensor.film().crop_offset()
    sensor.crop = (float(crop[0]) / width, float(crop[1]) / height,
                   float(offset[0]) / width, float(offset[1]) / height)
    sensor.far_clip = float(props.get("far_clip", 1e4))


def _perceived_point(sensor, position_sample):
    """Film sample (crop-relative, x right, y down) -> perceived point D on the display plane,
    display axes (x right, y up), relative to the eye's axis."""
    sx, sy, ox, oy = sensor.crop
    u = position_sample.x * sx + ox
    v = position_sample.y * sy + oy
    return (u - 0.5) * (2.0 * sensor.half_x), (0.5 - v) * (2.0 * sensor.half_y)


ZERNIKE_DOC = """Zernike eye (:monosp:`zernike_eye`)
-----------------------------------

.. pluginparameters::

 * - to_world
   - |transform|
   - Sensor frame: origin at the entrance-pupil centre, local +z towards the display (the
     ``lookat`` of Mitsuba's ``thinlens``; local x is the display's -x).
 * - aperture_radius
   - |float|
   - Entrance-pupil radius (mm); also the radius the Zernike coefficients are normalised to.
 * - focus_distance
   - |float|
   - Focus distance d_f of the thin lens under the wavefront (mm; ``inf`` allowed).
 * - distance
   - |float|
   - Pupil to display plane d_o (mm): film pixels are squares on this plane.
 * - zernike_um
   - |string|
   - OSA/ANSI coefficients c_0, c_1, ... of the phase plate (micrometres, comma separated; a
     cylinder already converted to c_2^-2, c_2^2), relative to the thin lens.
 * - field_table
   - |string|
   - Optional: the wavefront measured across the field, JSON rows ``{"x_deg", "y_deg",
     "zernike_um"}`` (:mod:`vcsim.eyes.field_table`), in place of ``zernike_um`` (vcsim writes one
     or the other; a table's points need not surround the axis).
 * - fov
   - |float|
   - Horizontal field of view (degrees) of the film, as ``thinlens`` with ``fov_axis = x``.
 * - far_clip
   - |float|
   - Longest ray (mm; default 1e4).

The thin lens of :class:`vcsim.eyes.ZernikeEye` plus its wavefront as a thin phase plate at the
pupil. The film sample gives the perceived point D, the aperture sample the pupil point A
(concentric map, as ``thinlens``); the ray is A -> X with X = D + A (1 - d_o/d_f) - d_o grad W(A),
exactly the ray whose perceived position the contract puts at D. The weight is 1 (at fixed A the
map X -> D is a translation). With a field table W is the one of X itself, X is solved by Newton
steps and the weight is ``|dX/dD|`` (:meth:`vcsim.eyes.ZernikeEye.display_point`). With only c_2^0
it is ``thinlens`` at the equivalent focus. Needs
``import vcsim.render`` before the scene loads (a Python plugin).
"""

SCHEMATIC_DOC = """Schematic eye (:monosp:`schematic_eye`)
---------------------------------------

.. pluginparameters::

 * - to_world
   - |transform|
   - Sensor frame: origin at the (paraxial) entrance-pupil centre, local +z towards the display.
 * - aperture_radius
   - |float|
   - The model's entrance-pupil radius (mm).
 * - distance
   - |float|
   - Entrance pupil to display plane d_o (mm): film pixels are squares on this plane.
 * - surfaces
   - |string|
   - JSON list of surface rows, cornea first, retina last (:func:`vcsim.eyes.surfaces_from_table`
     keys; ``index``: the medium after the surface at this render's wavelength; one row
     ``is_stop``: the iris).
 * - wavelength
   - |float|
   - Wavelength the indices belong to (nm; default 555).
 * - iris_radius
   - |float|
   - The iris (stop) radius (mm). Default: sized so that the real on-axis bundle from the display
     fills the entrance pupil (:attr:`vcsim.eyes.SchematicEye.iris_radius_mm`).
 * - pupil_bins
   - |int|
   - Radial bins of the precomputed exit-pupil bounds (default 16).
 * - fov, far_clip
   - |float|
   - As ``zernike_eye``.

Real rays through the exact conic surfaces of :class:`vcsim.eyes.SchematicEye`, from the retina out:
the film sample gives the perceived point D and the retina point q its chief ray lands on; the
aperture sample a point in the exit-pupil bounds of q's radial bin on the rear plane (pbrt's
realistic camera); the ray q -> that point is refracted surface by surface, the iris stops it
(weight 0, as a miss, total internal reflection or a semi-diameter), and it leaves the cornea
towards the display. Its weight is the Jacobian of the module docstring, so that the film and hole
sampling estimate the same perceived image. Needs ``import vcsim.render`` before the scene loads
(a Python plugin).
"""


@contextlib.contextmanager
def handed_eye(eye):
    """Hand ``eye`` (a :class:`vcsim.eyes.Eye`) to the sensor of a scene loaded in this process: yields
    the key a scene's ``eye_key`` parameter names (:func:`vcsim.render.scene.sensor_xml`), so the
    sensor asks the run's own eye instead of building one from the block's parameters (which a
    scene file loaded elsewhere uses)."""
    key = f"{id(eye):x}"
    _HANDED[key] = eye
    try:
        yield key
    finally:
        _HANDED.pop(key, None)


def _eye_of(props, plugin: str, pupil_mm: float, build):
    """The handed eye (``eye_key``), checked against the block's pupil, or -- a scene file loaded on
    its own -- ``build()`` from the block's parameters (read by the caller either way)."""
    if "eye_key" not in props:
        return build()
    eye = _HANDED[str(props["eye_key"])]
    if eye.pupil_mm != pupil_mm:
        raise VcsimError(f"{plugin}: the handed eye's {eye.pupil_mm:g} mm pupil is not the scene's {pupil_mm:g} mm")
    return eye


def _base_class(mi, dr):
    """What both eye sensors share: ray differentials, traversal, bounds, the world ray."""
    class _EyeSensor(mi.Sensor):
        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            ray, weight = self.sample_ray(time, sample1, sample2, sample3, active)
            return mi.RayDifferential3f(ray), weight    # no differentials: the panel is nearest-filtered

        def traverse(self, callback):
            super().traverse(callback)
            callback.put("to_world", self.m_to_world, mi.ParamFlags.NonDifferentiable)

        def bbox(self):
            p = self.world_transform() @ mi.Point3f(0.0, 0.0, 0.0)       # the entrance-pupil centre
            p = mi.ScalarPoint3f(float(p.x[0]), float(p.y[0]), float(p.z[0]))
            return mi.ScalarBoundingBox3f(p, p)

        def _world_ray(self, time, wavelength_sample, active, local_o, local_d):
            wavelengths, weight = self.sample_wavelengths(dr.zeros(mi.SurfaceInteraction3f), wavelength_sample,
                                                          active)
            to_world = self.world_transform()
            ray = mi.Ray3f(to_world @ local_o, to_world @ local_d, self.far_clip / dr.maximum(local_d.z, 1e-6),
                           time, wavelengths)
            return ray, weight

    return _EyeSensor


def _zernike_class(mi, dr, base):
    """``zernike_eye``: the thin lens plus the wavefront as a phase plate at the pupil."""
    from vcsim.eyes import ZernikeEye

    class ZernikeEyeSensor(base):
        __doc__ = ZERNIKE_DOC

        def __init__(self, props):
            mi.Sensor.__init__(self, props)
            _film_geometry(self, props, "zernike_eye")
            coeffs = [float(v) for v in str(props.get("zernike_um", "")).replace(",", " ").split()]
            pupil = 2.0 * _required(props, "aperture_radius", "zernike_eye")
            focus = _required(props, "focus_distance", "zernike_eye")
            measured = json.loads(str(props["field_table"])) if "field_table" in props else None
            self.eye = _eye_of(props, "zernike_eye", pupil, lambda: ZernikeEye(
                pupil, self.distance, focus_mm=focus, **({"field": measured} if measured else {"zernike_um": coeffs})))
            self.m_needs_sample_3 = True

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            # ---- film sample -> perceived point D; aperture sample -> pupil point A ----
            dx, dy = _perceived_point(self, sample2)
            disk = mi.warp.square_to_uniform_disk_concentric(sample3) * self.eye.pupil_radius_mm
            ax, ay = -disk.x, disk.y                     # display axes: local x is the display's -x
            # ---- the ray the contract sees at D: X = D + A beta - d_o grad W(A; X) ----
            xx, xy, jacobian = self.eye.display_point(dx, dy, ax, ay, dr)
            # ---- to the world (local: x = -display x, z towards the display) ----
            o = mi.Point3f(disk.x, disk.y, 0.0)
            d = dr.normalize(mi.Vector3f(-xx - disk.x, xy - disk.y, self.eye.distance_mm))
            ray, weight = self._world_ray(time, sample1, active, o, d)
            return ray, weight * jacobian

        def to_string(self):
            return f"ZernikeEye[{self.eye!r}, film {2 * self.half_x:.6g} x {2 * self.half_y:.6g} mm]"

    return ZernikeEyeSensor


def _schematic_tables(sensor, mi, dr) -> None:
    """The schematic sensor's exit-pupil bounds per radial bin, as opaque Dr.Jit arrays."""
    corner = math.hypot(sensor.half_x, sensor.half_y) / sensor.distance
    sensor.rho_max = float(sensor.optics.chief.retina_radius(corner))
    table = exit_pupil_bounds(sensor.optics, sensor.rho_max, sensor.bins)
    sensor.bounds = table
    area = (table[:, 1] - table[:, 0]) * (table[:, 3] - table[:, 2])
    scale = 1.0 / (math.pi * sensor.optics.pupil_radius_mm ** 2)
    sensor._table = [mi.Float(np.ascontiguousarray(v, np.float32))
                     for v in (table[:, 0], table[:, 1] - table[:, 0], table[:, 2], table[:, 3] - table[:, 2],
                               area * scale)]
    dr.make_opaque(*sensor._table)


def _schematic_class(mi, dr, base):
    """``schematic_eye``: real rays from the retina out through the exact conic surfaces."""
    from vcsim.eyes import SchematicEye
    from vcsim.eyes.surfaces import drjit_namespace
    xp = drjit_namespace()

    class SchematicEyeSensor(base):
        __doc__ = SCHEMATIC_DOC

        def __init__(self, props):
            mi.Sensor.__init__(self, props)
            _film_geometry(self, props, "schematic_eye")
            try:
                rows = json.loads(str(props.get("surfaces", "")))
            except json.JSONDecodeError as exc:
                raise VcsimError(f"schematic_eye: surfaces is not a JSON list of rows ({exc})") from None
            iris = float(props["iris_radius"]) if "iris_radius" in props else None
            pupil = 2.0 * _required(props, "aperture_radius", "schematic_eye")
            nm = float(props.get("wavelength", 555.0))
            self.eye = _eye_of(props, "schematic_eye", pupil, lambda: SchematicEye.from_table(
                rows, pupil_mm=pupil, distance_mm=self.distance, wavelength_nm=nm, name="schematic_eye"))
            self.optics = EyeOptics.of(self.eye, iris)
            self.bins = int(props.get("pupil_bins", EXIT_PUPIL_BINS))
            if self.bins < 1:
                raise VcsimError("schematic_eye: pupil_bins must be >= 1")
            _schematic_tables(self, mi, dr)
            self.m_needs_sample_3 = True

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            o = self.optics
            # ---- film sample -> perceived point D -> the landing q of D's chief ray ----
            dx, dy = _perceived_point(self, sample2)
            tx, ty = dx / o.distance_mm, dy / o.distance_mm
            qx, qy = o.chief.to_retina(tx, ty, dr)
            rho = dr.sqrt(qx * qx + qy * qy)
            area = o.chief.area_scale(dr.sqrt(tx * tx + ty * ty), dr)
            # ---- aperture sample -> a point in the exit-pupil bounds of q's bin, rotated to q ----
            index = mi.UInt32(dr.minimum(rho * (self.bins / self.rho_max), self.bins - 1))
            x0, wx, y0, wy, scale = (dr.gather(mi.Float, v, index) for v in self._table)
            bx, by = x0 + sample3.x * wx, y0 + sample3.y * wy
            safe = rho > 0.0
            cos = dr.select(safe, qx / dr.select(safe, rho, 1.0), 1.0)
            sin = dr.select(safe, qy / dr.select(safe, rho, 1.0), 0.0)
            ex, ey = cos * bx - sin * by, sin * bx + cos * by
            # ---- retina -> surfaces -> air; blocked rays weigh 0 ----
            px, py, pz, ux, uy, uz, valid, jacobian = trace_out_of_eye(o, qx, qy, ex, ey, xp, area)
            valid = valid & active
            weight = dr.select(valid, jacobian * scale, 0.0)
            # ---- to the world (local: x = -display x, z = z_E - z_eye towards the display) ----
            origin = mi.Point3f(-px, py, o.entrance_pupil_z - pz)
            direction = mi.Vector3f(dr.select(valid, -ux, 0.0), dr.select(valid, uy, 0.0),
                                    dr.select(valid, -uz, 1.0))
            ray, spectral = self._world_ray(time, sample1, active, origin, direction)
            return ray, spectral * weight

        def to_string(self):
            return (f"SchematicEye[{self.eye!r}, iris radius {self.optics.iris_radius_mm:.6g} mm, "
                    f"{self.bins} exit-pupil bins, film {2 * self.half_x:.6g} x {2 * self.half_y:.6g} mm]")

    return SchematicEyeSensor


def _define(mi):
    """The two sensor classes for Mitsuba's current variant."""
    import drjit as dr
    base = _base_class(mi, dr)
    return {"zernike_eye": _zernike_class(mi, dr, base), "schematic_eye": _schematic_class(mi, dr, base)}


def register(mi=None) -> None:
    """Register ``zernike_eye`` and ``schematic_eye`` for Mitsuba's current variant (once per variant).

    Called by :func:`vcsim.render.use_variant` after it sets the variant, and by ``import
    vcsim.render`` when a variant is already set; after ``mi.set_variant`` elsewhere call it again.
    Scalar variants get no sensors (they are vectorised Dr.Jit code).
    """
    if mi is None:
        import mitsuba as mi
    variant = mi.variant()
    if not variant or variant in _REGISTERED or variant.startswith("scalar"):
        return
    for name, cls in _define(mi).items():
        mi.register_sensor(name, cls)
    _REGISTERED.add(variant)
