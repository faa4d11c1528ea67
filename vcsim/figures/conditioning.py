"""Conditioning of the light-field projection (thesis Fig. 7.2): the condition number of P vs the
number of views entering the pupil, for several blur-kernel sizes.

The display is the configuration cut down to 24 x 24 pinholes (``quick``: 10 x 10) with its
panel, mask and spacer; the eye keeps its distance. For each point the pupil is set to give the
wanted views (a = views x view spacing) and the focus to give the wanted blur kernel (circle of
confusion a |1 - d_o/d_f| = kernel x pinhole pitch; a myopic focus d_f < d_o, valid for any
kernel). The condition number is sigma_max / sigma_min of the float64 P over its row space (P is
wide: cells x pixels), from the eigenvalues of the cells x cells Gram matrix P P^T — exact up to
rounding for the condition numbers met here (< 1e6), far cheaper than an SVD of P.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from vcsim.config import DisplayConfig, load_config
from vcsim.figures.common import plt, write_figure
from vcsim.optics import focus_for_blur, view_spacing_mm, views_in_pupil
from vcsim.optics.regime import VIEWS_ILL, VIEWS_MARGINAL, regime_flags
from vcsim.projection import LightFieldProjection
from vcsim.util.sweep import map_tasks

NAME = "conditioning"
SWEEPS = True
SETS = ("panel.width_px", "panel.height_px", "eye.pupil_mm", "eye.focus_mm", "eye.prescription_d")
QUICK_SETS = ()
DEFAULT_CONFIG = "ipod-touch4"
HEADER = ["views_in_pupil", "kernel_px", "condition_number"]
VIEWS = (0.6, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.5, 1.7, 1.9, 2.2, 2.6, 3.0)
KERNELS = (1.0, 2.0, 4.0, 6.0, 8.0, 12.0)
PINHOLES = 24
QUICK = {"views": (0.7, 1.0, 1.5, 2.5), "kernels": (2.0, 4.0), "pinholes": 10}
SEED = {"sharp_drop_views": [1.1, 1.3], "slow_gains_past_views": [1.7, 1.9]}


def point_config(cfg: DisplayConfig, views: float, kernel_px: float) -> DisplayConfig:
    """``cfg`` with the pupil giving ``views`` views and the focus giving a ``kernel_px`` blur kernel."""
    sized = cfg.replace("eye", pupil_mm=views * view_spacing_mm(cfg))
    return sized.replace("eye", focus_mm=focus_for_blur(sized, kernel_px, myopic=True))


def condition_task(spec) -> float:
    """sigma_max / sigma_min of P for ``spec = (cfg, views, kernel_px)`` (inf if singular)."""
    cfg, views, kernel = spec
    A = LightFieldProjection(point_config(cfg, views, kernel), dtype=np.float64).sparse()
    eig = scipy.linalg.eigvalsh((A @ A.T).toarray())
    return math.inf if eig[0] <= eig[-1] * 1e-15 else float(math.sqrt(eig[-1] / eig[0]))


def _log_slope(views: np.ndarray, cond: np.ndarray, lo: float, hi: float) -> float | None:
    """Mean d log10(condition) / d views between the sampled views nearest ``lo`` and ``hi``
    (None when they are the same sample)."""
    i, j = int(np.argmin(np.abs(views - lo))), int(np.argmin(np.abs(views - hi)))
    if j <= i or not (math.isfinite(cond[i]) and math.isfinite(cond[j])):
        return None
    return float((math.log10(cond[j]) - math.log10(cond[i])) / (views[j] - views[i]))


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    base = load_config(config or DEFAULT_CONFIG, list(overrides))
    views = QUICK["views"] if quick else VIEWS
    kernels = QUICK["kernels"] if quick else KERNELS
    n, k = (QUICK["pinholes"] if quick else PINHOLES), base.mask.pixels_per_pinhole
    cfg = base.cropped(n)
    specs = [(cfg, v, kern) for kern in kernels for v in views]
    cond = np.array(map_tasks(condition_task, specs, scheduler=scheduler, desc="conditioning"))
    measured = [views_in_pupil(point_config(cfg, v, kern)) for _, v, kern in specs]
    rows = [[f"{m:.4f}", f"{kern:g}", f"{c:.6g}"] for m, (_, _, kern), c in zip(measured, specs, cond)]

    grid = cond.reshape(len(kernels), len(views))
    v = np.array(views)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for kern, line in zip(kernels, grid):
        ax.semilogy(v, line, "o-", label=f"kernel {kern:g} px")
    ax.axvspan(VIEWS_ILL, VIEWS_MARGINAL, color="grey", alpha=0.15, label="thesis: sharp drop")
    ax.set_xlabel("views entering the pupil")
    ax.set_ylabel("condition number of P")
    ax.set_title(f"conditioning ({n}x{n} pinholes, k={k})")
    ax.legend(fontsize=8)
    write_figure(out, NAME, HEADER, rows, fig)

    per_kernel = {}
    for kern, line in zip(kernels, grid):
        per_kernel[f"{kern:g}"] = {
            "condition_at_min_views": float(line[0]), "condition_at_max_views": float(line[-1]),
            "falls_monotonically": bool(np.all(np.diff(line) <= 0)),
            "log10_slope_per_view_below_1.1": _log_slope(v, line, v[0], 1.1),
            "log10_slope_per_view_1.1_to_1.3": _log_slope(v, line, 1.1, 1.3),
            "log10_slope_per_view_1.7_to_1.9": _log_slope(v, line, 1.7, 1.9),
        }
    flags = regime_flags(base)
    flags += [f"singular P at {m:.2f} views, kernel {s[2]:g} px" for m, s, c in zip(measured, specs, cond)
              if not math.isfinite(c)]
    return {"name": NAME, "config": base.name, "quick": quick, "pinholes": n,
            "views_in_pupil": list(views), "kernel_px": list(kernels), "condition_number": grid.tolist(),
            "ours": per_kernel, "seed": SEED, "flags": flags}
