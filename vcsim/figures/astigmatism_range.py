"""``astigmatism-range`` (thesis Fig. 8.8): an astigmatic eye's depth-dependent blur, optimised-at vs
viewed-at distance, for single-distance solves and for one solve stacked over the range.

The eye is a Zernike eye (thin lens focused at the display's distance d plus a clinical cylinder
``CYLINDER_D`` at ``AXIS_DEG``): at d its blur is the circle of least confusion, nearer and farther
the PSF stretches into ellipses along one axis, then the other (Fig. 8.7). A pattern solved at one
distance s is judged at every viewing distance v (the matrix of Fig. 8.8); the stacked pattern is
solved once for all the distances (:mod:`vcsim.solvers.stacked`, as the thesis' extended depth of
field) and judged at the same v. PSNR against the scaled target (bias 0.2) over the judged cells.
Each viewing distance is also rendered with Mitsuba through the same eye (hole sampling), for the
pattern solved there and for the stacked one (in the JSON and on the chart; the CSV holds the
analytic matrix).
"""

from __future__ import annotations

import numpy as np

from vcsim.config import load_config
from vcsim.figures.common import plt, write_figure
from vcsim.figures.stacking import BIAS, TARGET, judge_task, solve_task
from vcsim.images.patterns import scaled_target
from vcsim.images.targets import make_target
from vcsim.optics.regime import regime_flags
from vcsim.projection import distance_configs
from vcsim.util.sweep import Sweep

NAME = "astigmatism-range"
SWEEPS = True
SETS = ("eye.model", "eye.focus_mm", "eye.prescription_d", "eye.cylinder_d", "eye.axis_deg", "eye.zernike_um")
QUICK_SETS = ("panel.width_px", "panel.height_px")
HEADER = ["solved_mm", "viewed_mm", "psnr_db_single", "psnr_db_stacked"]
DEFAULT_CONFIG = "ipod-touch4"
CYLINDER_D = -1.5
AXIS_DEG = 90.0
RANGE = (0.85, 0.925, 1.0, 1.075, 1.15)          # x the display distance
QUICK_PINHOLES = 40
RAYS_PER_CELL = 1024


def astigmatic(cfg):
    """``cfg``'s eye as an astigmat: lens focused on the display, a ``CYLINDER_D`` x ``AXIS_DEG`` cylinder."""
    return cfg.replace("eye", model="zernike", focus_mm=cfg.eye.distance_mm, cylinder_d=CYLINDER_D,
                       axis_deg=AXIS_DEG, zernike_um=[])


def _rendered(eyes, patterns, goal) -> dict:
    """PSNR of Mitsuba renders at each viewing distance: the pattern solved there, and the stacked one."""
    from vcsim.images import metrics
    from vcsim.projection import judged_cells
    from vcsim.render import render_perceived
    out = {"diagonal": [], "stacked": []}
    for i, eye in enumerate(eyes):
        mask = judged_cells(eye)
        for key, pattern in (("diagonal", patterns[i]), ("stacked", patterns[-1])):
            photo = render_perceived(eye, np.clip(pattern, 0, 1).astype(np.float32), samples=RAYS_PER_CELL,
                                     seed=2 * i + (key == "stacked"), progress=False)
            out[key].append(metrics.psnr_db(photo.perceived, goal, mask))
    return out


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``astigmatism-range.png`` / ``.csv``; return the PSNR matrix and the stacked row."""
    cfg = astigmatic(load_config(config or DEFAULT_CONFIG, list(overrides)))
    if quick:
        cfg = cfg.cropped(QUICK_PINHOLES)
    distances = cfg.eye.distance_mm * np.array(RANGE)
    eyes = distance_configs(cfg, distances)
    target = make_target(TARGET, cfg.lightfield_width, cfg.lightfield_height)
    goal = scaled_target(target, BIAS)
    with Sweep(scheduler, max_tasks=len(eyes) + 1) as sweep:
        solved = sweep.map(solve_task, [([e], target, BIAS) for e in eyes] + [(eyes, target, BIAS)], desc="solves")
        judged = sweep.map(judge_task, eyes, shared=([s["pattern"] for s in solved], goal), desc="judge")
    psnr = np.array([row["psnr_db"] for row in judged])       # [viewed, solved (+ stacked last)]
    single, stacked = psnr[:, :-1].T, psnr[:, -1]             # single[solved, viewed]
    rendered = _rendered(eyes, [s["pattern"] for s in solved], goal)
    rows = [[f"{s:.3f}", f"{v:.3f}", f"{single[i, j]:.4f}", f"{stacked[j]:.4f}"]
            for i, s in enumerate(distances) for j, v in enumerate(distances)]

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    shown = left.imshow(single, cmap="viridis", origin="lower",
                        extent=(distances[0], distances[-1], distances[0], distances[-1]), aspect="auto")
    fig.colorbar(shown, ax=left, label="PSNR (dB)")
    left.set(xlabel="viewed at (mm)", ylabel="optimised at (mm)", title="single-distance solves (Fig. 8.8)")
    for i, s in enumerate(distances):
        right.plot(distances, single[i], "o-", lw=1, alpha=0.6, label=f"solved at {s:.0f} mm")
    right.plot(distances, stacked, "ks-", lw=2, label=f"stacked {distances[0]:.0f}-{distances[-1]:.0f} mm")
    right.plot(distances, rendered["diagonal"], "r*", ms=9, label="rendered: solved where viewed")
    right.plot(distances, rendered["stacked"], "kx", ms=9, label="rendered: stacked")
    right.set(xlabel="viewed at (mm)", ylabel="PSNR (dB)",
              title=f"cylinder {CYLINDER_D:g} D x {AXIS_DEG:.0f}, focus at {cfg.eye.focus_mm:.0f} mm")
    right.legend(fontsize=7)
    fig.tight_layout()
    write_figure(out, NAME, HEADER, rows, fig)

    diagonal = np.diag(single)
    return {"name": NAME, "config": cfg.name, "quick": quick, "target": TARGET, "bias": BIAS,
            "cylinder_d": CYLINDER_D, "axis_deg": AXIS_DEG, "distances_mm": distances.tolist(),
            "psnr_db_single": single.tolist(), "psnr_db_stacked": stacked.tolist(),
            "rendered": {**rendered, "rays_per_cell": RAYS_PER_CELL,
                         "note": "Mitsuba renders (hole sampling) through the same Zernike eye at each viewing "
                                 "distance: the solve for that distance (the diagonal) and the stacked solve"},
            "ours": {"diagonal_min_db": float(diagonal.min()), "off_diagonal_min_db": float(single.min()),
                     "stacked_min_db": float(stacked.min()),
                     "centre_solve_min_db": float(single[len(distances) // 2].min())},
            "seed": {"claim": "single-location solves degrade off the diagonal (elliptical PSFs); the stacked "
                              "solve stays stable across viewing distances at a small cost (thesis Fig. 8.8)"},
            "flags": regime_flags(cfg)}
