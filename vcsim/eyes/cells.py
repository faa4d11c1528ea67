"""Per-pupil-cell linearisation of an eye's wavefront slope, for the analytic projection.

The analytic projection integrates over a grid of pupil cells. Within one small cell the wavefront
slope is nearly constant; to first order it is affine in the pupil coordinate,

    grad W(A) ~ g_c + H_c (A - A_c),

so the landing ``P = X + d_o grad W(A)`` (isoplanatic form) is affine in A over the cell, and the
interval-overlap integrals of the thin-lens projection still apply with a per-cell offset
``d_o g_c`` and a per-cell 2x2 map. :func:`pupil_cell_slopes` returns ``g_c`` (the exact cell-mean
slope, Gauss-Legendre quadrature), ``H_c`` (least-squares slope Jacobian over the cell, i.e. the
local quadratic part of W) and the worst residual over the part of the cell inside the pupil.
For the thin lens (and pure defocus / astigmatism) the slope is exactly linear: residual 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes.base import Eye

__all__ = ["CellSlopes", "pupil_cell_slopes"]


@dataclass(frozen=True)
class CellSlopes:
    """Per-cell slope linearisation on an ``n x n`` grid over the pupil's bounding square.

    Attributes
    ----------
    cell_mm : float
        Cell width.
    centres : ndarray, shape (n, n, 2)
        Cell centres ``A_c`` (display frame, mm); index ``[iy, ix]`` with y increasing with ``iy``.
    mean_slope : ndarray, shape (n, n, 2)
        Cell-mean ``grad W`` (dimensionless; multiply by ``distance_mm`` for a display offset).
    jacobian : ndarray, shape (n, n, 2, 2)
        ``d(grad W)_i / dA_j`` (1/mm), least-squares over the cell.
    residual : ndarray, shape (n, n)
        ``max |grad W - (g_c + H_c (A - A_c))|`` over check points of the cell inside the pupil.
    inside : ndarray of bool, shape (n, n)
        Cells that overlap the pupil disk (others are NaN).
    distance_mm : float
        The eye's display distance (to convert slopes to display-plane mm).
    """

    cell_mm: float
    centres: np.ndarray
    mean_slope: np.ndarray
    jacobian: np.ndarray
    residual: np.ndarray
    inside: np.ndarray
    distance_mm: float

    @property
    def max_residual(self) -> float:
        """Worst slope residual over the pupil (dimensionless)."""
        return float(np.nanmax(self.residual))

    @property
    def max_residual_mm(self) -> float:
        """Worst landing error on the display plane, ``distance_mm * max_residual``."""
        return self.max_residual * self.distance_mm


def pupil_cell_slopes(eye: Eye, n_cells: int, *, order: int = 6, check: int = 9) -> CellSlopes:
    """Cell-mean wavefront slope and its linear part for every cell of an ``n x n`` pupil grid.

    Parameters
    ----------
    eye : Eye
        Any model; its :meth:`~vcsim.eyes.base.Eye.wavefront_slope` (on-axis display point) is used.
    n_cells : int
        Cells per side over the square ``[-R, R]^2`` (R the entrance-pupil radius).
    order : int, optional
        Gauss-Legendre points per axis per cell (the mean is exact for slopes of degree < 2 order).
    check : int, optional
        Uniform check points per axis per cell (edges included) for the residual.

    Returns
    -------
    CellSlopes

    References
    ----------
    Thesis Sec. 8.3.3 (slopes of the Zernike wavefront drive the projection; closed forms instead of
    brute-force sampling). The residual measures the isoplanatic, piecewise-affine approximation.
    """
    n = int(n_cells)
    if n < 1:
        raise VcsimError(f"n_cells must be >= 1, not {n_cells!r}")
    r = eye.pupil_radius_mm
    h = 2.0 * r / n
    c1 = -r + h * (np.arange(n) + 0.5)
    cy, cx = np.meshgrid(c1, c1, indexing="ij")
    centres = np.stack([cx, cy], axis=-1)
    t, w = np.polynomial.legendre.leggauss(int(order))
    u = 0.5 * h * t
    w = 0.5 * w
    uy, ux = np.meshgrid(u, u, indexing="ij")
    wy, wx = np.meshgrid(w, w, indexing="ij")
    ww = (wx * wy).ravel()
    du = np.stack([ux.ravel(), uy.ravel()], axis=-1)                    # (k2, 2)
    pts = centres[:, :, None, :] + du[None, None]                      # (n, n, k2, 2)
    s = eye.wavefront_slope(pts.reshape(-1, 2)).reshape(n, n, -1, 2)
    wsum = ww.sum()
    mean = np.einsum("k,abkc->abc", ww, s) / wsum
    jac = np.empty((n, n, 2, 2))
    for j in range(2):
        d = du[:, j]
        jac[..., j] = np.einsum("k,abkc->abc", ww * d, s) / np.sum(ww * d * d)
    v = np.linspace(-0.5 * h, 0.5 * h, int(check))
    vy, vx = np.meshgrid(v, v, indexing="ij")
    dv = np.stack([vx.ravel(), vy.ravel()], axis=-1)
    q = centres[:, :, None, :] + dv[None, None]
    sq = eye.wavefront_slope(q.reshape(-1, 2)).reshape(n, n, -1, 2)
    lin = mean[:, :, None, :] + np.einsum("abij,kj->abki", jac, dv)
    err = np.linalg.norm(sq - lin, axis=-1)
    in_pupil = np.hypot(q[..., 0], q[..., 1]) <= r * (1 + 1e-12)
    err = np.where(in_pupil, err, -np.inf)
    inside = in_pupil.any(axis=-1)
    residual = np.where(inside, err.max(axis=-1), np.nan)
    nan = np.where(inside[..., None], 0.0, np.nan)
    return CellSlopes(cell_mm=h, centres=centres, mean_slope=mean + nan, jacobian=jac + nan[..., None],
                      residual=residual, inside=inside, distance_mm=eye.distance_mm)
