"""Per-axis overlap tables: for each pinhole column (row), pupil cell and (cell, pixel) pair, the
length of the hole that is seen in the cell and lands in the pixel (an intersection of three
intervals, averaged over the pupil cell's sub-samples; :func:`axis_table`), and the displacement a
coupled aberration adds per block of the pupil grid (:func:`aberration_shifts`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from vcsim.config import DisplayConfig
from vcsim.eyes.reduced import ReducedEye
from vcsim.optics import (
    blur_factor,
    refracted_offset,
    refracted_offset_slope,
)
from vcsim.projection.quadrature import Quadrature
from vcsim.projection.wave_tables import Wave, wave_overlaps
from vcsim.util import memory


@dataclass
class AxisTable:
    """Per-axis overlaps of one pinhole row or column with its cells and pixels."""

    length: np.ndarray  # (holes, pairs, pupil cells, hole cells) mm of hole, pupil-sub-averaged
    cell: np.ndarray    # (holes, pairs) perceived-cell index along the axis
    pixel: np.ndarray   # (holes, pairs) panel-pixel index along the axis
    valid: np.ndarray   # (holes, pairs) pair exists and both indices are inside the display


def virtual_pupil_points(quad: Quadrature, pupil_weight: np.ndarray, half_width: float,
                         radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pupil points of the blocked tables' sub-samples (relative to the pupil centre, display
    axes): the pupil grid's ``pupil_cells`` columns (rows), ``2 half_width`` wide, are grouped into
    ``B = aberration_cells`` blocks; the x table holds every pupil column once per block row
    ("virtual" cells), its sub-samples at pupil x-coordinate ``a_x`` taking ``a_y`` at the lower
    and upper quartile of the block row's pupil area in that column (``pupil_weight``-weighted,
    uniform within each pupil cell), alternately. Each table's own coordinate is thus sampled
    exactly and the other one stratified over the block. Likewise the y table (its rows run
    downwards: ``a_y`` is minus the table coordinate). Points are clamped to the disk of
    ``radius``, where the eye's landing is defined.

    Returns
    -------
    (x_points, y_points, block): (B, pupil_cells, subsamples, 2) points of the x and the y table,
    and the (pupil_cells,) block index of each pupil column / row.
    """
    n, m = quad.pupil_cells, quad.subsamples
    n_blocks = max(1, min(quad.aberration_cells, n))
    n_q = min(2, m)                                                   # quartiles (one: the median)
    cell_w = 2 * half_width / n
    edges = np.linspace(-half_width, half_width, n + 1)
    own = -half_width + cell_w * (np.arange(n)[:, None] + (np.arange(m)[None, :] + 0.5) / m)      # (n, m)
    block = (np.arange(n) * n_blocks) // n
    members = (block[None, :] == np.arange(n_blocks)[:, None]).astype(float)               # (B, n)
    pick = np.arange(m) % n_q                                         # sub-sample -> its quantile

    def quantiles(wb):               # (B, own, other) cell weights -> (B, own, m) other-coordinate
        cdf = np.cumsum(wb, axis=2)
        total = cdf[..., -1:]
        cdf = np.divide(cdf, total, out=np.zeros_like(cdf), where=total > 0)
        t = ((pick + 0.5) / n_q)[:, None]                                                  # (m, 1)
        cell = np.minimum((cdf[..., None, :] < t).sum(axis=-1), n - 1)                     # (B, own, m)
        prev = np.where(cell > 0, np.take_along_axis(cdf, np.maximum(cell - 1, 0), axis=2), 0.0)
        here = np.take_along_axis(cdf, cell, axis=2)
        frac = np.divide(t[:, 0] - prev, here - prev, out=np.full(cell.shape, 0.5), where=here > prev)
        return edges[cell] + frac * cell_w

    def clamped(ax, ay):
        pts = np.stack(np.broadcast_arrays(ax, ay), axis=-1)
        rad = np.hypot(pts[..., 0], pts[..., 1])
        return pts * np.minimum(1.0, radius / np.maximum(rad, 1e-300))[..., None]

    w = pupil_weight                                                                        # (ix, iy)
    other_x = quantiles(members[:, None, :] * w[None, :, :])      # (B, ix, m): row coordinate (down)
    other_y = quantiles(members[:, None, :] * w.T[None, :, :])    # (B, iy, m): a_x
    return clamped(own[None], -other_x), clamped(other_y, -own[None]), block


def aberration_shifts(red: ReducedEye, cfg: DisplayConfig, quad: Quadrature,
                       pupil_weight: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The perceived displacement the coupled aberration adds to each table sub-sample: the exact
    ``L(A)`` of the residual wavefront at :func:`virtual_pupil_points` (clamped to the pupil disk,
    so every displacement is a value of ``L`` on the pupil, bounded by
    :attr:`ReducedEye.spread_mm`); what is lost is only the correlation of the x and y
    displacements within a block.

    Returns
    -------
    (extra_x, extra_y, block): (B, pupil_cells, subsamples) displacements in mm (each table's
    frame) and the (pupil_cells,) block index of each pupil column / row.
    """
    a = cfg.eye.pupil_mm
    x_points, y_points, block = virtual_pupil_points(quad, pupil_weight, a / 2, a / 2)
    extra_x = red.residual.landing(x_points, np.zeros_like(x_points))[..., 0]
    extra_y = -red.residual.landing(y_points, np.zeros_like(y_points))[..., 1]
    return extra_x, extra_y, block


def block_weight(weight: np.ndarray, block: np.ndarray, n_cells: int, n_blocks: int,
                  holes: int) -> sp.csr_matrix:
    """The (y virtual cells, x virtual cells) pupil x hole weights of the blocked tables.

    ``weight[(ix, hx), (iy, hy)]`` moves to row ``(block(ix), iy, hy)`` (the y table's virtual cell:
    pupil row iy seen from the block of column ix) and column ``(block(iy), ix, hx)``.
    """
    rows, cols = np.nonzero(weight)
    ix, hx = np.divmod(rows, holes)
    iy, hy = np.divmod(cols, holes)
    vy = (block[ix] * n_cells + iy) * holes + hy
    vx = (block[iy] * n_cells + ix) * holes + hx
    size = n_blocks * n_cells * holes
    return sp.csr_matrix((weight[rows, cols], (vy, vx)), shape=(size, size))


def panel_landing(cfg: DisplayConfig, hole_x: np.ndarray, n_px: int, eye_offset: float, d_o: float,
                  alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the rays from pupil coordinates ``alpha`` through the hole centres ``hole_x`` land on
    the panel, along one axis (coordinates increasing with the pixel index, the pupil centre at
    ``n_px p / 2 + eye_offset``, ``d_o`` in front): the ray's slope, the landing of the hole's centre
    (exact Snell refraction in the spacer) and its derivative along the hole, each
    (holes, *alpha.shape)."""
    p, gap, n = cfg.panel.pitch_mm, cfg.spacer.gap_mm, cfg.spacer.index
    slope = (hole_x.reshape((-1,) + (1,) * alpha.ndim) - (n_px * p / 2 + eye_offset + alpha)) / d_o
    land0 = hole_x.reshape((-1,) + (1,) * alpha.ndim) + refracted_offset(slope, gap, n)
    land1 = 1.0 + refracted_offset_slope(slope, gap, n) / d_o       # dL/dX within the hole
    return slope, land0, land1


def axis_table(cfg: DisplayConfig, n_px: int, eye_offset: float, quad: Quadrature,
                hole_edges: np.ndarray, beta: float | None = None,
                extra: np.ndarray | None = None, wave: Wave | None = None) -> AxisTable:
    """1-D overlaps along one axis (coordinate increasing with the pixel index).

    ``beta``: this axis' blur factor (default the thin lens's, :func:`~vcsim.optics.blur_factor`).
    ``extra``: None (thin lens, astigmatism along the axes), or the (blocks, pupil cells,
    subsamples) displacement of the perceived position along this axis that the aberration adds
    in each block of the other axis' pupil coordinate (:func:`aberration_shifts`); the table's
    pupil cells are then the blocks x cells "virtual" cells, block-major.
    ``wave``: None (geometric optics), or the hole's diffraction (:func:`wave_overlaps`).
    """
    p, k = cfg.panel.pitch_mm, cfg.mask.pixels_per_pinhole
    kp, s = k * p, cfg.mask.pinhole_size_mm
    d_o, beta = cfg.eye.distance_mm, blur_factor(cfg.eye) if beta is None else beta
    n_holes = n_px // k
    half_emit = 0.5 * p * math.sqrt(cfg.panel.fill_factor)
    samples = quad.pupil_cells * quad.subsamples if extra is None else extra.size
    memory.require(5 * 8 * n_holes * samples, f"the projection of a {n_px}-pixel panel row")

    # ---- pupil sub-samples (relative to the pupil centre) and chief landing per sample ----
    a = cfg.eye.pupil_mm
    cell_w = a / quad.pupil_cells
    alpha = (-a / 2 + cell_w * (np.arange(quad.pupil_cells)[:, None]
                                + (np.arange(quad.subsamples)[None, :] + 0.5) / quad.subsamples))
    hole_x = (np.arange(n_holes) + 0.5) * kp                       # (holes,)
    slope, land0, land1 = panel_landing(cfg, hole_x, n_px, eye_offset, d_o, alpha)   # (holes, cells, subs)

    # ---- the box of (cell, pixel) pairs each pinhole can reach ----
    reach = land1 * s / 2
    px_lo = np.floor((land0 - reach).min(axis=(1, 2)) / p).astype(int)
    px_hi = np.floor((land0 + reach).max(axis=(1, 2)) / p).astype(int)
    if wave is not None:                                             # the diffraction kernel's reach
        px_lo, px_hi = px_lo - wave.margin_px, px_hi + wave.margin_px
    shift = alpha * beta                                             # P = X + xi - alpha beta
    if extra is not None:            # ... + the aberration's shift: the pupil cells once per block of
        shift = (shift - extra).reshape(-1, quad.subsamples)        # the other axis ("virtual" cells)
    cell_lo = np.floor((hole_x - s / 2 - shift.max()) / kp).astype(int)
    cell_hi = np.floor((hole_x + s / 2 - shift.min()) / kp).astype(int)
    n_pix = int((px_hi - px_lo).max()) + 1
    n_cell = int((cell_hi - cell_lo).max()) + 1
    memory.require(8.0 * n_holes * n_pix * samples * (hole_edges.size - 1) * (4 + n_cell / quad.subsamples),
                   f"the projection ({n_pix} panel pixels x {n_cell} cells reached per pinhole, e.g. from "
                   f"a {cfg.eye.pupil_mm:g} mm pupil at {cfg.eye.distance_mm:g} mm)")

    # ---- closed-form overlap: hole sub-interval ∩ "seen in cell" ∩ "lands in pixel" ----
    if wave is not None:                 # ... with "lands in pixel" blurred by the hole's diffraction
        length = wave_overlaps(shift, land0, land1, slope, cfg.spacer.gap_mm, cfg.spacer.index, hole_x, cell_lo,
                               px_lo, n_cell, n_pix, kp, p, s, half_emit, wave)
        cell = np.repeat(cell_lo[:, None] + np.arange(n_cell), n_pix, axis=1)    # dc-major pairs
        pixel = np.tile(px_lo[:, None] + np.arange(n_pix), (1, n_cell))
    elif extra is None:
        length, cell, pixel = geometric_overlaps(shift, land0, land1, hole_x, hole_edges, cell_lo, px_lo, n_cell,
                                                 n_pix, kp, p, half_emit)
    else:                # many virtual cells, each reaching few (cell, pixel) pairs: only those
        blocks = (1, extra.shape[0], 1)
        length = local_overlaps(shift, np.tile(land0, blocks), np.tile(land1, blocks), np.tile(reach, blocks),
                                hole_x, hole_edges, cell_lo, px_lo, n_cell, n_pix, kp, p, s, half_emit)
        cell = np.repeat(cell_lo[:, None] + np.arange(n_cell), n_pix, axis=1)    # dc-major pairs
        pixel = np.tile(px_lo[:, None] + np.arange(n_pix), (1, n_cell))

    # ---- keep the pairs that carry light, padded to a common count ----
    inside = (cell >= 0) & (cell < n_holes) & (pixel >= 0) & (pixel < n_px)
    used = (np.abs(length).max(axis=(2, 3)) > 0) & inside          # (a wave weight may dip below 0)
    n_pairs = max(int(used.sum(axis=1).max()), 1)
    order = np.argsort(~used, axis=1, kind="stable")[:, :n_pairs]
    take = lambda arr: np.take_along_axis(arr, order, axis=1)  # noqa: E731
    length = np.take_along_axis(length, order[:, :, None, None], axis=1)
    valid = take(used)
    length[~valid] = 0.0
    return AxisTable(length, np.where(valid, take(cell), 0), np.where(valid, take(pixel), 0), valid)


def geometric_overlaps(shift, land0, land1, hole_x, hole_edges, cell_lo, px_lo, n_cell: int, n_pix: int,
                       kp: float, p: float, half_emit: float):
    """The geometric overlaps of every (cell, pixel) pair a pinhole reaches: the length of the
    hole (per hole cell, averaged over the pupil cell's sub-samples) that is seen in the cell and
    lands in the pixel's emitting interval -- an intersection of three intervals. Returns the
    lengths (holes, pairs, pupil cells, hole cells) and each pair's cell and pixel index."""
    pix = px_lo[:, None] + np.arange(n_pix)                      # (holes, n_pix)
    pix_lo = ((pix * p + p / 2 - half_emit)[:, :, None, None] - land0[:, None]) / land1[:, None]
    pix_hi = ((pix * p + p / 2 + half_emit)[:, :, None, None] - land0[:, None]) / land1[:, None]
    lengths, cells, pixels = [], [], []
    for dc in range(n_cell):                                     # ~10 cell offsets
        cell = cell_lo + dc
        seen_lo = (cell * kp - hole_x)[:, None, None] + shift    # (holes, cells, subs)
        seen_hi = seen_lo + kp
        lo = np.maximum(np.maximum(seen_lo[:, None], pix_lo)[..., None], hole_edges[:-1])
        hi = np.minimum(np.minimum(seen_hi[:, None], pix_hi)[..., None], hole_edges[1:])
        lengths.append(np.maximum(hi - lo, 0.0).mean(axis=3))   # (holes, n_pix, cells, hole)
        cells.append(np.broadcast_to(cell[:, None], pix.shape))
        pixels.append(pix)
    return np.concatenate(lengths, axis=1), np.concatenate(cells, axis=1), np.concatenate(pixels, axis=1)


def local_overlaps(shift, land0, land1, reach, hole_x, hole_edges, cell_lo, px_lo, n_cell: int, n_pix: int,
                    kp: float, p: float, s: float, half_emit: float) -> np.ndarray:
    """:func:`axis_table`'s overlaps, each pupil cell looping over the few cells/pixels it reaches.

    The same closed form as the thin-lens loop, evaluated per (hole, pupil cell) only on the
    cells and pixels its own sub-samples can reach (a few, where the loop over the whole box of a
    blurred, aberrated eye visits ~10 x ~5), and written into the box's (cell, pixel) slots.
    Returns (holes, n_cell * n_pix, pupil cells, hole cells), pairs cell-major.
    """
    n_holes, n_v = land0.shape[:2]
    n_h = hole_edges.size - 1
    c_lo = np.floor((hole_x[:, None] - s / 2 - shift.max(axis=1)) / kp).astype(int)       # (holes, cells)
    c_hi = np.floor((hole_x[:, None] + s / 2 - shift.min(axis=1)) / kp).astype(int)
    q_lo = np.floor((land0 - reach).min(axis=2) / p).astype(int)
    q_hi = np.floor((land0 + reach).max(axis=2) / p).astype(int)
    n_lc, n_lp = int((c_hi - c_lo).max()) + 1, int((q_hi - q_lo).max()) + 1
    memory.require(8.0 * n_holes * (n_cell + n_lc) * (n_pix + n_lp) * n_v * n_h + 40.0 * land0.size * n_h,
                   f"the aberrated projection ({n_v} virtual pupil cells x {n_cell} cells x {n_pix} pixels)")
    out = np.zeros((n_holes, n_cell + n_lc, n_pix + n_lp, n_v, n_h))   # pads take the (zero) overshoot
    hole_i, cell_i = np.arange(n_holes)[:, None], np.arange(n_v)[None, :]
    for dq in range(n_lp):
        pix = q_lo + dq                                                  # (holes, cells)
        pix_lo = ((pix * p + p / 2 - half_emit)[..., None] - land0) / land1  # (holes, cells, subs)
        pix_hi = ((pix * p + p / 2 + half_emit)[..., None] - land0) / land1
        for dc in range(n_lc):
            cell = c_lo + dc
            seen_lo = (cell * kp - hole_x[:, None])[..., None] + shift
            lo = np.maximum(np.maximum(seen_lo, pix_lo)[..., None], hole_edges[:-1])
            hi = np.minimum(np.minimum(seen_lo + kp, pix_hi)[..., None], hole_edges[1:])
            out[hole_i, cell - cell_lo[:, None], pix - px_lo[:, None], cell_i] = np.maximum(hi - lo, 0.0).mean(axis=2)
    return out[:, :n_cell, :n_pix].reshape(n_holes, n_cell * n_pix, n_v, n_h)
