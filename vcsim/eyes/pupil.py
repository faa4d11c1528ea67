"""The real pupil of a traced eye seen from a display point (:class:`PupilRegion`, an ellipse), and
the exact area it shares with each cell of a rectangular pupil grid (:func:`ellipse_rect_area`).

The rays from a display point H that pass the real iris cross the pupil plane in a region that is
the model's disk on the axis (the iris is sized so, :attr:`vcsim.eyes.SchematicEye.iris_radius_mm`)
and, off it, a disk moved, grown and squeezed by the cornea's pupil aberration (the Navarro eye
at 8.5 deg: 0.39 % more area, its centre 17 um towards the axis, 0.2 % elliptical); a turned
eye's pupil is also foreshortened on the display-parallel pupil plane.
:meth:`vcsim.eyes.SchematicEye.real_pupils` finds its rim (48 directions, by the secant method on
where a ray crosses the stop) and :func:`fit_ellipse` fits it (the rim deviates from the ellipse by
< 1 um for the Navarro eye).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RIM_DIRECTIONS", "PupilRegion", "ellipse_rect_area", "fit_ellipse"]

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
    # the end points themselves where the edge ends inside (a computed B could cross the centre of a
    # cell corner that sits on it, and a sector between two nearly opposite tiny vectors is wild)
    px, py = np.where(ta > 0, ax + ta * dx, ax), np.where(ta > 0, ay + ta * dy, ay)
    qx, qy = np.where(tb < 1, ax + tb * dx, bx), np.where(tb < 1, ay + tb * dy, by)

    def sector(ux, uy, vx, vy):
        return 0.5 * np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)
    return sector(ax, ay, px, py) + 0.5 * (px * qy - py * qx) + sector(qx, qy, bx, by)


def fit_ellipse(points: np.ndarray) -> PupilRegion:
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
