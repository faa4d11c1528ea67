"""``chromatic``: what a chromatic-blind prefilter loses against a chromatic-aware one (beyond the seed).

The eye's longitudinal chromatic aberration focuses the panel's red, green and blue primaries at
different distances (:func:`vcsim.config.channel_configs`: about 1 D from 610 to 465 nm). The
*blind* solve prefilters every channel for the eye at its reference wavelength (the seed's
monochromatic model); the *aware* solve prefilters channel c for eye c
(:class:`vcsim.projection.ChannelProjection`). Both patterns, and the uncorrected one, are
judged against the colour target through the chromatic eye: analytically (the per-channel
operators) and in a photograph rendered per channel with Mitsuba (hole sampling). Per channel:
PSNR over the judged cells; for the image: PSNR and the perceptual score 1 - mean FLIP.
"""

from __future__ import annotations

import numpy as np

from vcsim.config import channel_configs, load_config
from vcsim.figures.common import plt, write_figure
from vcsim.images import metrics
from vcsim.images.io import linear_to_srgb
from vcsim.images.patterns import uncorrected_pattern
from vcsim.images.targets import make_target
from vcsim.projection import ChannelProjection, LightFieldProjection, judged_cells
from vcsim.render import render_perceived
from vcsim.solvers import solve

NAME = "chromatic"
SWEEPS = False
SETS = ("eye.chromatic",)
QUICK_SETS = ("panel.width_px", "panel.height_px")
HEADER = ["solve", "channel", "wavelength_nm", "psnr_db_predicted", "psnr_db_rendered", "flip_score_predicted",
          "flip_score_rendered"]
DEFAULT_CONFIG = "ipod-touch4"
TARGET = "astronaut"
RAYS_PER_CELL = 1024


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``chromatic.png`` / ``chromatic.csv``; return the per-channel PSNR gains of the aware solve."""
    cfg = load_config(config or DEFAULT_CONFIG, list(overrides) + ["eye.chromatic=true"])
    if quick:
        cfg = cfg.cropped(40, 32)
    reference = cfg.replace("eye", chromatic=False)              # the eye at its reference wavelength
    target = make_target(TARGET, cfg.lightfield_width, cfg.lightfield_height)
    eye = ChannelProjection(cfg)
    mask = judged_cells(eye)
    k = cfg.mask.pixels_per_pinhole
    patterns = {"uncorrected": uncorrected_pattern(target, k),
                "blind": solve(LightFieldProjection(reference), target).pattern,
                "aware": solve(eye, target).pattern}
    ppd = metrics.pixels_per_degree(cfg.pinhole_pitch_mm, cfg.eye.distance_mm)
    wavelengths = [c.eye.wavelength_nm for c in channel_configs(cfg)]
    rows, images, summary = [], {}, {}
    for i, (name, pattern) in enumerate(patterns.items()):
        predicted = eye.apply(pattern).astype(np.float64)
        rendered = render_perceived(cfg, np.clip(pattern, 0, 1).astype(np.float32), samples=RAYS_PER_CELL,
                                    seed=i, progress=False).perceived
        images[name] = (predicted, rendered)
        per = {}
        for c, channel in enumerate("RGB"):
            per[channel] = (metrics.psnr_db(predicted[..., c], target[..., c], mask),
                            metrics.psnr_db(rendered[..., c], target[..., c], mask))
            rows.append([name, channel, wavelengths[c], round(per[channel][0], 4), round(per[channel][1], 4), "", ""])
        flips = (metrics.flip_score(predicted, target, mask, ppd), metrics.flip_score(rendered, target, mask, ppd))
        rows.append([name, "all", "", round(metrics.psnr_db(predicted, target, mask), 4),
                     round(metrics.psnr_db(rendered, target, mask), 4), round(flips[0], 4), round(flips[1], 4)])
        summary[name] = {"psnr_db_per_channel": {ch: {"predicted": p, "rendered": r} for ch, (p, r) in per.items()},
                         "flip_score": {"predicted": flips[0], "rendered": flips[1]}}

    fig, axes = plt.subplots(2, 4, figsize=(15, 7.2))
    for row, label in enumerate(("predicted (chromatic model)", "rendered (per-channel photograph)")):
        axes[row, 0].imshow(linear_to_srgb(target), interpolation="nearest")
        axes[row, 0].set_title("target", fontsize=9)
        for col, name in enumerate(patterns, start=1):
            image = images[name][row]
            axes[row, col].imshow(linear_to_srgb(image), interpolation="nearest")
            s = summary[name]
            rgb = ", ".join(f"{v[['predicted', 'rendered'][row]]:.1f}" for v in s["psnr_db_per_channel"].values())
            axes[row, col].set_title(f"{name}, {label}\nPSNR R, G, B {rgb} dB", fontsize=8)
    for ax in axes.ravel():
        ax.axis("off")
    fig.suptitle(f"{cfg.name}: chromatic eye ({', '.join(f'{w:g}' for w in wavelengths)} nm), blind vs aware "
                 f"prefiltering", fontsize=10)
    fig.tight_layout()
    write_figure(out, NAME, HEADER, rows, fig)

    gains = {ch: summary["aware"]["psnr_db_per_channel"][ch]["rendered"]
             - summary["blind"]["psnr_db_per_channel"][ch]["rendered"] for ch in "RGB"}
    return {"name": NAME, "config": cfg.name, "target": TARGET, "wavelengths_nm": wavelengths,
            "focus_mm_per_channel": [c.eye.focus_mm for c in channel_configs(cfg)],
            "rays_per_cell": RAYS_PER_CELL, "results": summary, "aware_gain_db_rendered": gains,
            "flags": [f"the chromatic-blind solve loses {max(gains.values()):.1f} dB in its worst channel"]
            if max(gains.values()) > 1 else []}
