"""Off-axis viewing (thesis Fig. 7.11): perceived PSNR vs lateral eye offset, for a pattern solved
on axis and for one solved for a stack of lateral positions (:mod:`vcsim.solvers.stacked`).

The eye moves along x from the configuration's position by 0 ... 1.05 viewing-zone periods
(1 mm steps; ``quick``: 9 steps on a 32 x 32-pinhole cut of the display). The stacked solve
covers the same range, one position per view spacing (0, s, 2s, ... up to the period). Target
``camera``, bias 0.2. The curve ``psnr_db_single_dark`` (JSON and plot, not the CSV) is the
on-axis pattern with the pixels that eye never sees set to black, as a solver started from
black would leave them (ours starts from the uncorrected image, so those pixels show it).
"""

from __future__ import annotations

import math

import numpy as np

from vcsim.config import load_config
from vcsim.figures.common import plt, write_figure
from vcsim.figures.stacking import BIAS, TARGET, compare
from vcsim.optics import view_spacing_mm, viewing_zone_mm
from vcsim.optics.regime import misalignment_flags, regime_flags
from vcsim.projection import offset_configs

NAME = "off-axis"
SWEEPS = True
SETS = ()
QUICK_SETS = ("panel.width_px", "panel.height_px")
DEFAULT_CONFIG = "tablet-300ppi"
HEADER = ["offset_mm", "psnr_db_single", "psnr_db_stacked"]
SEED = {"swing_db_single": 30.0, "argmin_offset_mm_single": 9.5, "recovers_at_mm": 19.0,
        "min_db_stacked_at_least": 27.0, "peak_cost_db": 4.0}
QUICK_PINHOLES = 32


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    cfg = load_config(config or DEFAULT_CONFIG, list(overrides))
    if quick:
        cfg = cfg.cropped(QUICK_PINHOLES)
    zone, spacing, x0 = viewing_zone_mm(cfg), view_spacing_mm(cfg), cfg.eye.offset_x_mm
    span = 1.05 * zone
    offsets = np.linspace(0, span, 9) if quick else np.arange(0.0, math.ceil(span) + 1e-9, 1.0)
    stack = np.arange(0.0, zone + 0.5 * spacing, spacing)
    data = compare(cfg, cfg, offset_configs(cfg, x0 + stack), offset_configs(cfg, x0 + offsets),
                   scheduler=scheduler)
    single, stacked, dark = data["psnr_single"], data["psnr_stacked"], data["psnr_single_dark"]
    rows = [[f"{o:.3f}", f"{a:.4f}", f"{b:.4f}"] for o, a, b in zip(offsets, single, stacked)]

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(offsets, single, "o-", label="solved on axis (unoptimised)")
    ax.plot(offsets, stacked, "s-", label=f"stacked over {len(stack)} offsets")
    ax.plot(offsets, dark, ":", color="grey", label="on-axis, unseen pixels black")
    for x in stack:
        ax.axvline(x, color="C1", alpha=0.15)
    ax.axvline(zone / 2, color="k", ls="--", lw=0.8)
    ax.axvline(zone, color="k", ls="--", lw=0.8)
    ax.set_xlabel("lateral eye offset (mm)  [dashed: half and one viewing-zone period]")
    ax.set_ylabel("perceived PSNR (dB)")
    ax.set_title(f"off-axis viewing, {cfg.name or 'config'} ({cfg.lightfield_width}x{cfg.lightfield_height})")
    ax.legend(fontsize=8)
    write_figure(out, NAME, HEADER, rows, fig)

    i_min = int(np.argmin(single))
    i_period = int(np.argmin(np.abs(offsets - zone)))
    ours = {
        "max_db_single": float(single.max()), "min_db_single": float(single.min()),
        "swing_db_single": float(single.max() - single.min()),
        "argmin_offset_mm_single": float(offsets[i_min]),
        "db_single_at_period": float(single[i_period]),
        "max_db_stacked": float(stacked.max()), "min_db_stacked": float(stacked.min()),
        "peak_cost_db": float(single.max() - stacked.max()),
        "on_axis_cost_db": float(single[0] - stacked[0]),
        "worst_case_gain_db": float(stacked.min() - single.min()),
        "dark_min_db_single": float(dark.min()), "dark_argmin_offset_mm": float(offsets[int(np.argmin(dark))]),
        "dark_swing_db_single": float(dark.max() - dark.min()),
        "unseen_pixel_fraction": data["unseen_fraction"],
    }
    flags = regime_flags(cfg) + [
        f"unoptimised at {offsets[i_min]:.1f} mm ({single[i_min]:.1f} dB): {flag}"
        for flag in misalignment_flags(cfg, [(x0, cfg.eye.offset_y_mm)], (x0 + offsets[i_min], cfg.eye.offset_y_mm))]
    return {"name": NAME, "config": cfg.name, "quick": quick, "target": TARGET, "bias": BIAS,
            "viewing_zone_mm": zone, "view_spacing_mm": spacing,
            "stack_offsets_mm": [float(x) for x in stack], "offsets_mm": [float(x) for x in offsets],
            "psnr_db_single": single.tolist(), "psnr_db_stacked": stacked.tolist(),
            "psnr_db_single_dark": dark.tolist(),
            "iterations": data["iterations"], "solve_seconds": data["solve_seconds"],
            "ours": ours, "seed": SEED, "flags": flags}
