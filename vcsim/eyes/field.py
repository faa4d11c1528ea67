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

**Pupil.** The rays from H that pass the real iris cross the pupil plane in the real pupil
(:meth:`vcsim.eyes.SchematicEye.real_pupils`, an ellipse: :mod:`vcsim.eyes.pupil`).

Approximations: geometric optics; between field nodes the landing is a cubic spline (smooth
eyes); the real pupil an ellipse (its traced rim deviates from the fit by < 1 um).
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk
from vcsim.eyes.pupil import PupilRegion
from vcsim.eyes.traced_wavefront import pupil_grid
from vcsim.util import memory

__all__ = ["FIT_MARGIN", "GRID_MM", "FieldLanding", "TableLanding"]

FIT_MARGIN = 1.03       # the landing is fitted over this many pupil radii
GRID_MM = 8.0           # field nodes (on the display) at most this far apart
TERMS = 45              # OSA terms per component (radial order <= 8)
TOLERANCE_MM = 2e-4     # largest miss of the fitted landing against the exact trace


class _Landing(ABC):
    """What both landings share: the pupil seen from one display point."""

    @abstractmethod
    def pupils(self, field_xy) -> list[PupilRegion]:
        """The pupil region seen from each display point (F, 2)."""

    def pupil(self, field_xy) -> PupilRegion:
        """:meth:`pupils` of one display point."""
        return self.pupils(np.asarray(field_xy, dtype=float)[None])[0]


class FieldLanding(_Landing):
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

    @property
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The lowest and highest field nodes per axis (mm)."""
        return np.array([n[0] for n in self.nodes]), np.array([n[-1] for n in self.nodes])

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
        lo, hi = self._bounds
        if np.any(f < lo - 1e-6) or np.any(f > hi + 1e-6):
            raise VcsimError(f"{self.eye.name} eye: a display point lies outside the field its landing was traced "
                             f"over ({lo[0]:.4g}..{hi[0]:.4g} x {lo[1]:.4g}..{hi[1]:.4g} mm)")
        return self._interpolate(np.clip(f, lo, hi)).reshape(-1, 2, TERMS)

    def offset(self, pupil_xy, field_xy) -> np.ndarray:
        """``P(A, H) - H`` (F, M, 2) for pupil points (M, 2) and display points (F, 2) (mm)."""
        basis = self._basis(np.asarray(pupil_xy, dtype=float).reshape(-1, 2))
        return np.einsum("fct,tm->fmc", self.coefficients(field_xy), basis, optimize=True)

    @functools.cached_property
    def blur_radius_mm(self) -> tuple[float, float]:
        """(x, y): the largest ``|s_x|``, ``|s_y|`` over the field nodes and the fitted disk (2 %
        added for the spaces between the samples)."""
        hx, hy = np.meshgrid(*self.nodes, indexing="ij")
        return largest_offset(self, np.stack([hx.ravel(), hy.ravel()], axis=-1))

    def check(self, samples: int = 24) -> float:
        """Largest miss (mm) of :meth:`offset` against the exact trace at field points between the
        nodes and pupil points off the fitting grid; refuses (one line) one beyond the tolerance."""
        rng = np.random.default_rng(1)
        lo, hi = self._bounds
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

    def pupils(self, field_xy) -> list[PupilRegion]:
        """The real pupil seen from each display point (:meth:`vcsim.eyes.SchematicEye.real_pupils`)."""
        return self.eye.real_pupils(field_xy)


def largest_offset(landing, field_xy: np.ndarray) -> tuple[float, float]:
    """(x, y): the largest ``|s_x|``, ``|s_y|`` of ``landing.offset`` over display points (F, 2) and
    the disk of ``landing.radius`` (2 % added for the spaces between the samples)."""
    r = landing.radius * np.sqrt(np.linspace(0.0, 1.0, 17))[:, None]
    t = np.linspace(0.0, 2 * np.pi, 73)[None, :]
    pupil = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1).reshape(-1, 2)
    largest = np.abs(landing.offset(pupil, field_xy)).max(axis=(0, 1))
    return float(largest[0]) * 1.02, float(largest[1]) * 1.02


class TableLanding(_Landing):
    """The landing of a Zernike eye measured across the field (``[[eye.field]]``,
    :mod:`vcsim.eyes.field_table`) over a rectangle of display points, in :class:`FieldLanding`'s
    form: exact (the interpolated wavefront at each display point, no fit), its pupil the model's
    disk (a thin lens has no real pupil apart from it).

    Parameters
    ----------
    eye : ZernikeEye
        With a field table.
    x_range, y_range : (float, float)
        Display points to cover (mm, relative to the eye's axis): refused beyond the table.
    """

    def __init__(self, eye, x_range, y_range):
        self.eye = eye
        self.radius = eye.pupil_radius_mm
        self._corners = np.array([[x, y] for x in x_range for y in y_range])   # inside the table: the config checks

    def offset(self, pupil_xy, field_xy) -> np.ndarray:
        """``P(A, H) - H`` (F, M, 2) for pupil points (M, 2) and display points (F, 2) (mm)."""
        a = np.asarray(pupil_xy, dtype=float).reshape(1, -1, 2)
        h = np.asarray(field_xy, dtype=float).reshape(-1, 1, 2)
        px, py = self.eye.landing_xy(a[..., 0], a[..., 1], h[..., 0], h[..., 1])
        return np.stack([px - h[..., 0], py - h[..., 1]], axis=-1)

    @functools.cached_property
    def blur_radius_mm(self) -> tuple[float, float]:
        """(x, y): the largest offsets over a 17 x 17 grid of the rectangle and the table's points
        inside it (the interpolated wavefront is affine between them)."""
        lo, hi = self._corners.min(axis=0), self._corners.max(axis=0)
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 17), np.linspace(lo[1], hi[1], 17))
        points = self.eye.field_table.points * self.eye.distance_mm
        inside = points[((points >= lo) & (points <= hi)).all(axis=1)]
        return largest_offset(self, np.concatenate([np.stack([gx.ravel(), gy.ravel()], -1), inside]))

    def pupils(self, field_xy) -> list[PupilRegion]:
        """The model's pupil disk, the same from every display point."""
        r = self.radius
        return [PupilRegion(0.0, 0.0, r, r, 0.0)] * len(np.asarray(field_xy).reshape(-1, 2))
