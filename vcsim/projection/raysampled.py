"""The seed's projection matrix, built by ray sampling (the baseline the analytic P replaces).

The seed (thesis ch. 7) traced ~7800 random rays per retinal pixel: a point on the retinal pixel
(here: uniform in the perceived cell, on the display plane) and a point on the pupil; the ray
through both crosses the mask at X = P + (A - E)(1 - d_o/d_f) and, if X is inside a pinhole,
refracts (exact 3-D Snell) onto the panel. Each hit adds its share to the (cell, pixel) entry:
with N rays per cell, an entry is (cell area / hole area) x hits / N, so the estimate is unbiased
for the same contract as :mod:`vcsim.projection`. It is random (seeded) and slow by design.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from vcsim.config import DisplayConfig
from vcsim.optics import blur_factor, pinhole_area_mm2, refracted_offset
from vcsim.util.progress import progress_bar

SEED_RAYS_PER_CELL = 7800


def sampled_projection(cfg: DisplayConfig, rays_per_cell: int = SEED_RAYS_PER_CELL,
                       seed: int = 0, progress: bool = False) -> sp.csr_matrix:
    """Ray-sampled (h w) x (k h k w) CSR matrix, float64, same layout as the analytic P."""
    rng = np.random.default_rng(seed)
    p, k, kp = cfg.panel.pitch_mm, cfg.mask.pixels_per_pinhole, cfg.pinhole_pitch_mm
    s, a = cfg.mask.pinhole_size_mm, cfg.eye.pupil_mm
    h, w = cfg.lightfield_height, cfg.lightfield_width
    beta, d_o = blur_factor(cfg.eye), cfg.eye.distance_mm
    eye = np.array([cfg.eye.offset_x_mm, cfg.eye.offset_y_mm])
    share = kp * kp / pinhole_area_mm2(cfg.mask) / rays_per_cell / cfg.panel.fill_factor
    half_emit = 0.5 * np.sqrt(cfg.panel.fill_factor)    # emitting square, in pixels

    rows_out, cols_out = [], []
    chunk_cells = max(1, 2_000_000 // rays_per_cell)
    cells = np.arange(h * w)
    bar = progress_bar(total=cells.size, desc="ray-sampled P", enabled=progress)
    for start in range(0, cells.size, chunk_cells):
        cell = np.repeat(cells[start:start + chunk_cells], rays_per_cell)
        # ---- a display-plane point in the cell and a pupil point, per ray ----
        col, row = cell % w, cell // w
        u = rng.random((cell.size, 2))
        point = np.stack([(col + u[:, 0]) * kp - cfg.width_mm / 2,
                          cfg.height_mm / 2 - (row + u[:, 1]) * kp], axis=1)
        radius = a / 2 * np.sqrt(rng.random(cell.size))
        angle = 2 * np.pi * rng.random(cell.size)
        pupil = eye + np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
        # ---- where the ray crosses the mask, and whether a pinhole lets it through ----
        mask_pt = point + (pupil - eye) * beta
        hole_col = np.floor((mask_pt[:, 0] + cfg.width_mm / 2) / kp)
        hole_row = np.floor((cfg.height_mm / 2 - mask_pt[:, 1]) / kp)
        centre = np.stack([(hole_col + 0.5) * kp - cfg.width_mm / 2,
                           cfg.height_mm / 2 - (hole_row + 0.5) * kp], axis=1)
        rel = mask_pt - centre
        if cfg.mask.pinhole_shape == "square":
            through = np.all(np.abs(rel) <= s / 2, axis=1)
        else:
            through = np.sum(rel * rel, axis=1) <= s * s / 4
        # ---- exact Snell refraction across the gap onto the panel ----
        slope = (mask_pt - pupil) / d_o
        tan_norm = np.linalg.norm(slope, axis=1, keepdims=True)
        travel = refracted_offset(tan_norm, cfg.spacer.gap_mm, cfg.spacer.index)
        land = mask_pt + slope * np.divide(travel, tan_norm, out=np.full_like(travel, cfg.spacer.gap_mm
                                                                              / cfg.spacer.index),
                                           where=tan_norm > 0)
        fx = (land[:, 0] + cfg.width_mm / 2) / p
        fy = (cfg.height_mm / 2 - land[:, 1]) / p
        px, py = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
        emits = (np.abs(fx - px - 0.5) <= half_emit) & (np.abs(fy - py - 0.5) <= half_emit)
        hit = through & emits & (px >= 0) & (px < k * w) & (py >= 0) & (py < k * h)
        rows_out.append(cell[hit])
        cols_out.append(py[hit] * (k * w) + px[hit])
        bar.update(min(chunk_cells, cells.size - start))
    bar.close()
    rows, cols = np.concatenate(rows_out), np.concatenate(cols_out)
    matrix = sp.csr_matrix((np.full(rows.size, share), (rows, cols)), shape=(h * w, k * k * h * w))
    matrix.sum_duplicates()
    return matrix
