"""Measured wavefronts across the field (``[[eye.field]]`` of a Zernike eye): OSA coefficients at
field points, interpolated linearly between them (:class:`FieldTable`).

Clinicians measure an eye's wavefront at several eccentricities (e.g. Polans et al., Biomed. Opt.
Express 6, 2015, as shipped with ISETBio; Jaeken & Artal, IOVS 53, 2012). A row is one field point:
``x_deg``, ``y_deg`` -- the direction of a display point from the entrance pupil's centre, display
axes (x to the viewer's right, y up), i.e. the display point ``d_o (tan x, tan y)`` relative to the
eye's axis, as ``vcsim eye --field-deg`` takes it -- and its ``zernike_um`` (OSA, um over the pupil
radius, as ``eye.zernike_um``).

**Interpolation.** Linear on the display plane: the points' positions ``u = (tan x, tan y)`` are
triangulated (Delaunay) and each coefficient is interpolated barycentrically in its triangle. It is
exact at every measured point, continuous, never overshoots (each coefficient is a weighted mean of
measured ones) and affine in ``u`` within a triangle, so a ray's coefficients are its triangle's
affine map (:meth:`FieldTable.affine`): cheap on NumPy and on Dr.Jit (the ``zernike_eye`` sensor).

**Outside the points** nothing was measured: vcsim does not extrapolate. A display that reaches
beyond the points' convex hull is refused, saying by how many degrees (:meth:`FieldTable.outside_deg`).

Approximations: the wavefront varies linearly between measured points (its derivative jumps at the
triangles' edges); the coefficients are the same at every wavelength (only the base lens's defocus
follows the chromatic-eye law, as for ``eye.zernike_um``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import Delaunay

from vcsim.errors import VcsimError

__all__ = ["FieldTable"]

INSIDE_TOLERANCE = 1e-12     # barycentric slack: a point on a triangle's edge is inside it


class FieldTable:
    """Wavefront coefficients measured at field points, interpolated between them (module doc).

    Parameters
    ----------
    rows : sequence of mapping
        ``{"x_deg", "y_deg", "zernike_um"}`` per point (typed and range-checked by the
        configuration); three or more points spanning an area, no two alike, every
        ``zernike_um`` of one length.
    """

    def __init__(self, rows: Sequence):
        if not rows:
            raise VcsimError("eye.field is an empty table: give three or more [[eye.field]] points "
                             "(x_deg, y_deg, zernike_um) around the display")
        lengths = [len(row["zernike_um"]) for row in rows]
        for i, n in enumerate(lengths):
            if n != lengths[0]:
                raise VcsimError(f"eye.field[{i}].zernike_um has {n} coefficients, eye.field[0] has {lengths[0]}: "
                                 "every field point needs the same terms")
        self.degrees = np.array([[row["x_deg"], row["y_deg"]] for row in rows], dtype=float)
        self.coefficients_um = np.array([row["zernike_um"] for row in rows], dtype=float).reshape(len(rows), -1)
        if not (np.isfinite(self.degrees).all() and np.isfinite(self.coefficients_um).all()):
            raise VcsimError("eye.field holds a value that is not finite")
        for i in range(len(rows)):
            same = np.flatnonzero((self.degrees[:i] == self.degrees[i]).all(axis=1))
            if same.size:
                raise VcsimError(f"eye.field[{same[0]}] and eye.field[{i}] are the same field point "
                                 f"({self.degrees[i, 0]:g}, {self.degrees[i, 1]:g}) deg")
        self.points = np.tan(np.radians(self.degrees))
        if len(rows) < 3 or np.linalg.matrix_rank(self.points[1:] - self.points[0], tol=1e-9) < 2:
            raise VcsimError(f"eye.field's {len(rows)} points lie on one line: the wavefront must be measured "
                             "around the display (three or more points spanning an area)")
        self._triangles = Delaunay(self.points)
        self._slopes, self._intercepts = self._affine_maps()

    @property
    def n_terms(self) -> int:
        return self.coefficients_um.shape[1]

    def _affine_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """Per triangle the affine map ``c(u) = intercept + slope^T u``: (S, 2, T) and (S, T), um."""
        tri = self._triangles
        t, r = tri.transform[:, :2, :], tri.transform[:, 2, :]          # b = t (u - r), b_2 = 1 - b_0 - b_1
        c = self.coefficients_um[tri.simplices]                            # (S, 3, T)
        edges = c[:, :2, :] - c[:, 2:, :]                                  # c_0 - c_2, c_1 - c_2
        slope = np.einsum("sbk,sbt->skt", t, edges)                        # d c / d u_k
        intercept = c[:, 2, :] - np.einsum("sk,skt->st", r, slope)
        return slope, intercept

    def outside_deg(self, field_deg) -> np.ndarray:
        """How far (degrees, 0 inside) field points (..., 2) lie outside the points' convex hull."""
        f = np.asarray(field_deg, dtype=float)
        u = np.tan(np.radians(f.reshape(-1, 2)))
        out = np.zeros(len(u))
        outside = self._triangles.find_simplex(u) < 0
        if outside.any():
            hull = self.points[self._triangles.convex_hull]                 # (E, 2, 2) edges
            a, b = hull[None, :, 0, :], hull[None, :, 1, :]
            p = u[outside][:, None, :]
            s = np.clip(np.sum((p - a) * (b - a), -1) / np.sum((b - a) ** 2, -1), 0.0, 1.0)
            nearest = a + s[..., None] * (b - a)                            # (F, E, 2)
            gap = np.degrees(np.arctan(nearest)) - np.degrees(np.arctan(p))
            out[outside] = np.sqrt((gap ** 2).sum(-1)).min(axis=1)
        return out.reshape(f.shape[:-1])

    def require_inside(self, field_deg, what: str) -> None:
        """Refuse (one line) field points beyond the table: vcsim does not extrapolate."""
        gap = self.outside_deg(field_deg)
        if np.any(gap > 1e-9):
            i = int(np.argmax(gap))
            x, y = np.asarray(field_deg, dtype=float).reshape(-1, 2)[i]
            raise VcsimError(f"{what} at ({x:.3g}, {y:.3g}) deg lies {gap.ravel()[i]:.3g} deg outside the eye.field "
                             "points (their convex hull): vcsim does not extrapolate a measured wavefront; add "
                             "points around it")

    def at(self, field_deg) -> np.ndarray:
        """(..., T) coefficients (um) at field points (..., 2) degrees; refuses points beyond the table."""
        f = np.asarray(field_deg, dtype=float)
        self.require_inside(f, "the field point")
        u = np.tan(np.radians(f.reshape(-1, 2)))
        slope, intercept = self.affine(u[:, 0], u[:, 1])
        c = intercept + slope[0] * u[:, 0] + slope[1] * u[:, 1]                # (T, F)
        return c.T.reshape(f.shape[:-1] + (self.n_terms,))

    def affine(self, ux, uy, xp=np):
        """The affine maps of the triangles holding points ``u = (ux, uy)`` (``tan`` of the field
        angles): ``(slope, intercept)`` with ``slope[k][t]`` (``d c_t / d u_k``) and ``intercept[t]``
        shaped like ``ux`` -- NumPy arrays (refused outside the table), or with ``xp`` Dr.Jit lists of
        Dr.Jit arrays (zero outside the table)."""
        if xp is np:
            ux, uy = np.broadcast_arrays(np.asarray(ux, float), np.asarray(uy, float))
            s = self._triangles.find_simplex(np.stack([ux, uy], axis=-1))
            if np.any(s < 0):
                raise VcsimError("a display point lies outside the eye.field points (their convex hull)")
            return np.moveaxis(self._slopes[s], (-2, -1), (0, 1)), np.moveaxis(self._intercepts[s], -1, 0)
        index = self._simplex_drjit(ux, uy, xp)
        inside = index >= 0
        at = xp.maximum(index, 0)

        def gathered(table):             # (S, T) -> T Dr.Jit arrays, 0 outside
            flat = type(ux)(np.ascontiguousarray(table, dtype=float).ravel())
            return [xp.select(inside, xp.gather(type(ux), flat, at * self.n_terms + t), 0.0)
                    for t in range(self.n_terms)]
        return [gathered(self._slopes[:, k, :]) for k in range(2)], gathered(self._intercepts)

    def _simplex_drjit(self, ux, uy, xp):
        """The triangle of each point on Dr.Jit arrays (-1 outside): one masked test per triangle."""
        index = xp.full(xp.int32_array_t(type(ux)), -1, xp.width(ux))
        tri = self._triangles
        for s in range(len(tri.simplices)):
            (t00, t01), (t10, t11), (r0, r1) = tri.transform[s].tolist()      # Python floats: Dr.Jit constants
            b0 = t00 * (ux - r0) + t01 * (uy - r1)
            b1 = t10 * (ux - r0) + t11 * (uy - r1)
            inside = (b0 >= -INSIDE_TOLERANCE) & (b1 >= -INSIDE_TOLERANCE) & (b0 + b1 <= 1 + INSIDE_TOLERANCE)
            index = xp.select(inside & (index < 0), s, index)
        return index

    def rows(self) -> list[dict]:
        """The table as configuration rows (the scene file's copy)."""
        return [{"x_deg": float(x), "y_deg": float(y), "zernike_um": [float(v) for v in c]}
                for (x, y), c in zip(self.degrees, self.coefficients_um)]

    def __repr__(self) -> str:
        lo, hi = self.degrees.min(axis=0), self.degrees.max(axis=0)
        return (f"FieldTable({len(self.degrees)} points over {lo[0]:g}..{hi[0]:g} x {lo[1]:g}..{hi[1]:g} deg, "
                f"{self.n_terms} terms)")

