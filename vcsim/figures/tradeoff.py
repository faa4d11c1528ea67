"""The contrast / quality trade-off (thesis Fig. 7.3): PSNR vs Michelson contrast of the perceived
image as the bias b of Eq. 7.4 varies, for several angular sampling rates k.

The angular sampling rate is varied at a fixed pinhole pitch k p (the configuration's), so the
light-field resolution, the mask and the blur kernel stay the same and only the pixels per
pinhole change: p = (k p)_config / k, so the views in the pupil, a g / (p n d_o), grow in
proportion to k (k = 2 ... 6 gives 0.66 ... 2.0 views on the ``ipod-touch4`` preset).
The pinhole size is kept, so at large k a pinhole spans more than one pixel. PSNR is judged
against the scaled target (i + b)/(1 + b) the solve aims at, contrast on the perceived image,
both over the interior cells; target ``camera`` at the configuration's light-field resolution
(``quick``: 24 x 24 pinholes, k = 2, 3, 5, three biases).
"""

from __future__ import annotations

import numpy as np

from vcsim.config import DisplayConfig, from_dict, load_config
from vcsim.figures.common import plt, write_figure
from vcsim.images import metrics
from vcsim.images.targets import make_target
from vcsim.optics import views_in_pupil
from vcsim.optics.regime import regime_flags
from vcsim.projection import LightFieldProjection, judged_cells
from vcsim.solvers import solve
from vcsim.util.sweep import map_tasks

NAME = "tradeoff"
SWEEPS = True
SETS = ("mask.pixels_per_pinhole",)
QUICK_SETS = ("panel.width_px", "panel.height_px")
DEFAULT_CONFIG = "ipod-touch4"
HEADER = ["k", "views_in_pupil", "bias", "contrast", "psnr_db"]
KS = (2, 3, 4, 5, 6)
BIASES = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
TARGET = "camera"
QUICK = {"ks": (2, 3, 5), "biases": (0.0, 0.2, 0.6), "pinholes": 24}
SEED = {"claim": "raising the bias trades contrast for PSNR; more views in the pupil (higher angular "
                 "sampling) gives a better PSNR at the same contrast (thesis Fig. 7.3)"}


def sampling_config(cfg: DisplayConfig, k: int) -> DisplayConfig:
    """``cfg`` with ``k`` pixels per pinhole at the same pinhole pitch and light-field resolution."""
    data = cfg.to_dict()
    data["panel"].update(pitch_mm=cfg.pinhole_pitch_mm / k, width_px=k * cfg.lightfield_width,
                         height_px=k * cfg.lightfield_height)
    data["mask"]["pixels_per_pinhole"] = k
    return from_dict(data, cfg.name)


def tradeoff_task(spec) -> list[tuple[float, float]]:
    """(contrast, PSNR dB) of the solve for every bias, for ``spec = (cfg, biases)``."""
    cfg, biases = spec
    P = LightFieldProjection(cfg)
    mask = judged_cells(P)
    target = make_target(TARGET, cfg.lightfield_width, cfg.lightfield_height)
    out = []
    for bias in biases:
        result = solve(P, target, bias=bias)
        out.append((metrics.michelson_contrast(result.perceived, mask),
                    metrics.psnr_db(result.perceived, result.goal, mask)))
    return out


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    base = load_config(config or DEFAULT_CONFIG, list(overrides))
    ks, biases = (QUICK["ks"], QUICK["biases"]) if quick else (KS, BIASES)
    if quick:
        base = base.cropped(QUICK["pinholes"])
    configs = [sampling_config(base, k) for k in ks]
    # one task per (k, bias): independent solves spread over the workers
    specs = [(c, (b,)) for c in configs for b in biases]
    flat = map_tasks(tradeoff_task, specs, scheduler=scheduler, desc="tradeoff")
    result = np.array([r[0] for r in flat]).reshape(len(ks), len(biases), 2)
    views = [views_in_pupil(c) for c in configs]
    rows = [[k, f"{v:.4f}", f"{b:g}", f"{c:.5f}", f"{p:.4f}"]
            for k, v, line in zip(ks, views, result) for b, (c, p) in zip(biases, line)]

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, v, line in zip(ks, views, result):
        ax.plot(line[:, 0], line[:, 1], "o-", label=f"k={k} ({v:.2f} views)")
    ax.set_xlabel("Michelson contrast of the perceived image")
    ax.set_ylabel("PSNR vs scaled target (dB)")
    ax.set_title(f"contrast / PSNR trade-off as the bias varies ({biases[0]:g}...{biases[-1]:g})")
    ax.legend(fontsize=8)
    write_figure(out, NAME, HEADER, rows, fig)

    ours = {str(k): {"views_in_pupil": v, "contrast": line[:, 0].tolist(), "psnr_db": line[:, 1].tolist(),
                     "contrast_falls_with_bias": bool(np.all(np.diff(line[:, 0]) <= 1e-9)),
                     "psnr_rises_with_bias": bool(np.all(np.diff(line[:, 1]) >= -1e-9))}
            for k, v, line in zip(ks, views, result)}
    flags = [f"k={k}: {flag}" for k, c in zip(ks, configs) for flag in regime_flags(c)]
    return {"name": NAME, "config": base.name, "quick": quick, "target": TARGET, "ks": list(ks),
            "biases": list(biases), "ours": ours, "seed": SEED, "flags": flags}
