"""A traced eye across the field (:class:`FieldLanding`): where it perceives every ray of the
display, and which rays its real pupil lets through, as smooth functions the projection evaluates
fast.

**Landing.** For a display point H and a pupil point A the perceived offset ``s(A; H) = P(A, H) - H``
(:meth:`vcsim.eyes.SchematicEye.landing`: the exact trace, perceived by the chief-ray mapping) is
expanded, per component, in OSA Zernike polynomials of A over a disk a little larger than the
pupil (:data:`FIT_MARGIN`: the real pupil reaches beyond the paraxial one off the axis), fitted by
least squares to exact traces on a polar Gauss grid; the coefficients are traced on a regular grid
of field points covering the display (:data:`GRID_MM` apart) and interpolated between them by
cubic splines. Both fits are checked when built: against exact traces at points between the grid
nodes, an offset that misses by more than :data:`TOLERANCE_MM` is refused (measured for the Navarro
eye on the iPod: 0.03 um at most).

**Pupil.** The rays from H that pass the real iris (:attr:`vcsim.eyes.SchematicEye.iris_radius_mm`)
cross the pupil plane in a region that is the model's disk on the axis and, off it, a disk moved,
grown and squeezed by the cornea's pupil aberration (Navarro eye, 8.5 deg: 0.39 % more area, the
centre 17 um towards the axis, 0.1 % elliptical). :meth:`FieldLanding.pupil` fits an ellipse to
its traced rim (48 directions); :func:`ellipse_rect_area` gives the pupil cells' weights.

Approximations: geometric optics; between field nodes the landing is a cubic spline (smooth
eyes); the real pupil an ellipse (its traced rim deviates from the fit by < 1 um).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk
from vcsim.eyes.traced_wavefront import pupil_grid
from vcsim.util import memory

__all__ = ["FIT_MARGIN", "GRID_MM", "FieldLanding", "PupilRegion", "ellipse_rect_area"]

FIT_MARGIN = 1.03       # the landing is fitted over this many pupil radii
GRID_MM = 4.0           # field nodes (on the display) at most this far apart
TERMS = 66              # OSA terms per component (radial order <= 10)
TOLERANCE_MM = 2e-4     # largest miss of the fitted landing against the exact trace
RIM_DIRECTIONS = 48


@dataclass(frozen=True)
class PupilRegion:
    """An ellipse on the pupil plane (mm, relative to the pupil centre): centre, semi-axes and the
    angle (radians) of the first axis from x."""

    cx: float
    cy: float
    a: float
    b: float
    angle: float

    @property
    def area(self) -> float:
        return math.pi * self.a * self.b

    @property
    def extent(self) -> float:
        """The largest distance of the region from the pupil centre."""
        return math.hypot(self.cx, self.cy) + max(self.a, self.b)


def ellipse_rect_area(region: PupilRegion, x_edges: np.ndarray, y_edges: np.ndarray) -> np.ndarray:
    """(len(x_edges) - 1, len(y_edges) - 1) areas of the ellipse within each rectangle of the grid,
    exactly: the map that takes the ellipse to the unit circle takes each rectangle to a
    parallelogram, whose overlap with the circle is the signed sum over its edges of the circle's
    overlap with the triangle (centre, edge) -- a triangle where the edge is inside, sectors where
    it is outside."""
    c, s = math.cos(region.angle), math.sin(region.angle)

    def to_circle(x, y):
        u, v = x - region.cx, y - region.cy
        return (c * u + s * v) / region.a, (-s * u + c * v) / region.b
    x0, x1 = x_edges[:-1, None], x_edges[1:, None]
    y0, y1 = y_edges[None, :-1], y_edges[None, 1:]
    corners = [to_circle(*np.broadcast_arrays(x, y)) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    area = sum(_triangle_in_unit_circle(*corners[k], *corners[(k + 1) % 4]) for k in range(4))
    return np.abs(area) * region.a * region.b


def _triangle_in_unit_circle(ax, ay, bx, by):
    """Signed area of the unit circle within the triangle (origin, A, B)."""
    dx, dy = bx - ax, by - ay
    qa = dx * dx + dy * dy
    qb = ax * dx + ay * dy
    qc = ax * ax + ay * ay - 1.0
    disc = qb * qb - qa * qc
    root = np.sqrt(np.maximum(disc, 0.0))
    safe = np.where(qa > 0, qa, 1.0)
    t1 = np.where(disc > 0, (-qb - root) / safe, 0.0)
    t2 = np.where(disc > 0, (-qb + root) / safe, 0.0)
    ta, tb = np.clip(t1, 0.0, 1.0), np.clip(t2, 0.0, 1.0)
    px, py, qx, qy = ax + ta * dx, ay + ta * dy, ax + tb * dx, ay + tb * dy

    def sector(ux, uy, vx, vy):
        return 0.5 * np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)
    return sector(ax, ay, px, py) + 0.5 * (px * qy - py * qx) + sector(qx, qy, bx, by)


class FieldLanding:
    """The landing offsets and real pupils of a traced eye over a rectangle of display points.

    Parameters
    ----------
    eye : SchematicEye
        The traced eye (its gaze included).
    x_range, y_range : (float, float)
        Display points to cover (mm, relative to the unturned eye axis).
    """

    def __init__(self, eye, x_range, y_range):
        self.eye = eye
        self.radius = eye.pupil_radius_mm * FIT_MARGIN
        self.nodes = [np.linspace(lo, hi, max(4, math.ceil((hi - lo) / GRID_MM) + 1))
                      for lo, hi in (x_range, y_range)]
        order = zk.osa_nm(TERMS - 1)[0]
        self._grid, self._weights = pupil_grid(self.radius, order + 2)
        hx, hy = np.meshgrid(*self.nodes, indexing="ij")
        memory.require(8.0 * 12 * hx.size * len(self._grid), f"the traced eye's landing at {hx.size} field points")
        coefficients = self._fit(np.stack([hx.ravel(), hy.ravel()], axis=-1))       # (F, 2, T)
        self._interpolate = RegularGridInterpolator(self.nodes, coefficients.reshape(hx.shape + (2 * TERMS,)),
                                                    method="cubic")
        self.check()

    def _basis(self, pupil_xy: np.ndarray) -> np.ndarray:
        a = np.asarray(pupil_xy, dtype=float) / self.radius
        return zk.zernike_basis(TERMS, a[..., 0], a[..., 1])

    def _fit(self, field_xy: np.ndarray) -> np.ndarray:
        """(F, 2, TERMS) coefficients of the offset at each field point, fitted to exact traces."""
        grid = self._grid
        p, valid = self.eye.landing_valid(grid[None, :, :], field_xy[:, None, :])
        if not valid.all():
            raise VcsimError(f"{self.eye.name} eye: rays from the display to its pupil do not all reach the retina")
        offset = p - field_xy[:, None, :]                                             # (F, M, 2)
        basis = self._basis(grid) * np.sqrt(self._weights)                            # (T, M)
        rhs = offset * np.sqrt(self._weights)[None, :, None]
        solution, *_ = np.linalg.lstsq(basis.T, rhs.transpose(1, 0, 2).reshape(len(grid), -1), rcond=None)
        return solution.reshape(TERMS, len(field_xy), 2).transpose(1, 2, 0)

    def coefficients(self, field_xy) -> np.ndarray:
        """(F, 2, TERMS) interpolated coefficients at display points (F, 2)."""
        f = np.asarray(field_xy, dtype=float).reshape(-1, 2)
        return self._interpolate(f).reshape(-1, 2, TERMS)

    def offset(self, pupil_xy, field_xy) -> np.ndarray:
        """``P(A, H) - H`` (F, M, 2) for pupil points (M, 2) and display points (F, 2) (mm)."""
        basis = self._basis(np.asarray(pupil_xy, dtype=float).reshape(-1, 2))
        return np.einsum("fct,tm->fmc", self.coefficients(field_xy), basis, optimize=True)

    def check(self, samples: int = 24) -> float:
        """Largest miss (mm) of :meth:`offset` against the exact trace at field points between the
        nodes and pupil points off the fitting grid; refuses (one line) one beyond the tolerance."""
        rng = np.random.default_rng(1)
        lo = np.array([n[0] for n in self.nodes])
        hi = np.array([n[-1] for n in self.nodes])
        field = lo + (hi - lo) * rng.random((samples, 2))
        r = self.eye.pupil_radius_mm * np.sqrt(rng.random(256))
        t = 2 * np.pi * rng.random(256)
        pupil = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1)
        exact, _ = self.eye.landing_valid(pupil[None], field[:, None])
        miss = float(np.nanmax(np.abs(self.offset(pupil, field) - (exact - field[:, None]))))
        if not miss <= TOLERANCE_MM:
            raise VcsimError(f"{self.eye.name} eye: its landing across the field cannot be fitted "
                             f"(off by {miss * 1000:.3g} um at most; {TOLERANCE_MM * 1000:g} um allowed)")
        self.miss_mm = miss
        return miss

    def pupil(self, field_xy) -> PupilRegion:
        """The real pupil seen from display point ``field_xy``: the ellipse fitted to the rim of the
        rays that pass the real iris."""
        eye, r = self.eye, self.eye.pupil_radius_mm
        phi = 2 * np.pi * np.arange(RIM_DIRECTIONS) / RIM_DIRECTIONS
        rho = r * np.linspace(0.96, 1.04, 17)
        a = rho[None, :, None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)[:, None, :]
        h = np.broadcast_to(np.asarray(field_xy, dtype=float), a.shape)
        tr = eye.trace_from_display(a, h, clip_stop=True)
        inside = np.asarray(tr.valid)
        if not (inside[:, 0].all() and not inside[:, -1].any()):
            raise VcsimError(f"{eye.name} eye: the real pupil seen from ({field_xy[0]:.3g}, {field_xy[1]:.3g}) mm "
                             "is not within 4 % of the model's")
        last = inside.sum(axis=1) - 1                                   # the last sample inside
        # the rim between the last ray inside and the first outside: bisect each direction
        lo, hi = rho[last], rho[last + 1]
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            m = mid[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
            ok = np.asarray(eye.trace_from_display(m, np.broadcast_to(h[:, 0], m.shape), clip_stop=True).valid)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        rim = 0.5 * (lo + hi)[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        return _fit_ellipse(rim)


def _fit_ellipse(points: np.ndarray) -> PupilRegion:
    """Least-squares ellipse ``A x^2 + B x y + C y^2 + D x + E y = 1`` through rim points (n, 2)."""
    x, y = points[:, 0], points[:, 1]
    m = np.stack([x * x, x * y, y * y, x, y], axis=-1)
    a, b, c, d, e = np.linalg.lstsq(m, np.ones(len(x)), rcond=None)[0]
    cx, cy = np.linalg.solve([[2 * a, b], [b, 2 * c]], [-d, -e])
    k = 1.0 + a * cx * cx + b * cx * cy + c * cy * cy                  # the value at the centre, moved
    values, vectors = np.linalg.eigh(np.array([[a, b / 2], [b / 2, c]]) / k)
    axes = 1.0 / np.sqrt(values)
    return PupilRegion(float(cx), float(cy), float(axes[0]), float(axes[1]),
                       float(math.atan2(vectors[1, 0], vectors[0, 0])))
