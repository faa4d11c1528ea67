"""Extended depth of field (thesis 7.3.3, Fig. 7.10): perceived PSNR vs viewing distance, for a
pattern solved at the configuration's distance d and for one solved for a stack of distances
(0.8, 0.9, 1.0, 1.1, 1.2) x d (:mod:`vcsim.solvers.stacked`).

The eye is judged at 0.6 ... 1.6 x d (21 distances; ``quick``: 9, on a 32 x 32-pinhole cut of the
display). The eye keeps its focus distance (``focus_mm``: the plane this viewer can focus on), so
moving changes the defocus, the blur kernel and the views in the pupil. Target ``camera``,
bias 0.2. The depth range is the connected span of distances around d where the PSNR stays at
or above 30 dB (``RANGE_DB``).
"""

from __future__ import annotations

import numpy as np

from vcsim.config import load_config
from vcsim.figures.common import plt, write_figure
from vcsim.figures.stacking import BIAS, TARGET, compare, span_above
from vcsim.optics import views_in_pupil
from vcsim.optics.regime import regime_flags
from vcsim.projection import distance_configs

NAME = "depth-range"
SWEEPS = True
SETS = ()
QUICK_SETS = ("panel.width_px", "panel.height_px")
DEFAULT_CONFIG = "ipod-touch4"
HEADER = ["distance_mm", "psnr_db_single", "psnr_db_stacked"]
STACK = (0.8, 0.9, 1.0, 1.1, 1.2)
RANGE_DB = 30.0
QUICK_PINHOLES = 32
SEED = {"claim": "stacking projections for a range of viewing distances extends the depth of field "
                 "(thesis 7.3.3, Fig. 7.10), at some cost in peak quality"}


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    cfg = load_config(config or DEFAULT_CONFIG, list(overrides))
    if quick:
        cfg = cfg.cropped(QUICK_PINHOLES)
    d0 = cfg.eye.distance_mm
    distances = d0 * np.linspace(0.6, 1.6, 9 if quick else 21)
    stack = d0 * np.array(STACK)
    judged = distance_configs(cfg, distances)
    data = compare(cfg, cfg, distance_configs(cfg, stack), judged, scheduler=scheduler)
    single, stacked = data["psnr_single"], data["psnr_stacked"]
    rows = [[f"{d:.3f}", f"{a:.4f}", f"{b:.4f}"] for d, a, b in zip(distances, single, stacked)]

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(distances, single, "o-", label=f"solved at {d0:.0f} mm")
    ax.plot(distances, stacked, "s-", label=f"stacked over {stack[0]:.0f}-{stack[-1]:.0f} mm")
    ax.axvspan(stack[0], stack[-1], color="C1", alpha=0.1)
    ax.axhline(RANGE_DB, color="k", ls=":", lw=0.8)
    ax.set_xlabel("viewing distance (mm)")
    ax.set_ylabel("perceived PSNR (dB)")
    ax.set_title(f"depth range, {cfg.name or 'config'} (focus {cfg.eye.focus_mm:.0f} mm)")
    ax.legend(fontsize=8)
    write_figure(out, NAME, HEADER, rows, fig)

    inside = (distances >= stack[0] - 1e-9) & (distances <= stack[-1] + 1e-9)
    ours = {
        "range_db": RANGE_DB,
        "range_mm_single": span_above(distances, single, RANGE_DB, d0),
        "range_mm_stacked": span_above(distances, stacked, RANGE_DB, d0),
        "peak_db_single": float(single.max()), "peak_db_stacked": float(stacked.max()),
        "min_db_in_stack_single": float(single[inside].min()),
        "min_db_in_stack_stacked": float(stacked[inside].min()),
        "db_at_solve_distance_single": float(single[int(np.argmin(np.abs(distances - d0)))]),
        "db_at_solve_distance_stacked": float(stacked[int(np.argmin(np.abs(distances - d0)))]),
    }
    flags = regime_flags(cfg) + _distance_flags(distances, data["flags"], set(regime_flags(cfg)))
    return {"name": NAME, "config": cfg.name, "quick": quick, "target": TARGET, "bias": BIAS,
            "solve_distance_mm": d0, "focus_mm": cfg.eye.focus_mm,
            "stack_distances_mm": stack.tolist(), "distances_mm": distances.tolist(),
            "views_in_pupil": [views_in_pupil(c) for c in judged],
            "psnr_db_single": single.tolist(), "psnr_db_stacked": stacked.tolist(),
            "iterations": data["iterations"], "solve_seconds": data["solve_seconds"],
            "ours": ours, "seed": SEED, "flags": flags}


def _distance_flags(distances, flags_per_distance, known: set) -> list[str]:
    """One line per kind of flag (text before the colon) the judged eyes raise: where, how often."""
    kinds: dict[str, list] = {}
    for d, flags in zip(distances, flags_per_distance):
        for flag in flags:
            if flag not in known:
                kinds.setdefault(flag.split(":")[0], []).append((d, flag))
    return [f"at {hits[-1][0]:.0f} mm (and {len(hits) - 1} other judged distances): {hits[-1][1]}"
            for hits in kinds.values()]
