"""``zernike-terms`` (thesis Figs. 8.9-8.10): single Zernike aberrations and random higher-order
mixtures, corrected by single-layer prefiltering and by light-field prefiltering.

Each case is a Zernike eye whose lens is focused on the display, plus one OSA term at ``RMS_UM``
micrometres RMS over the 6 mm pupil (a single normalised term's coefficient is its RMS): defocus
(j 4), coma (j 7), trefoil (j 9), spherical (j 12), tetrafoil (j 14), and random mixtures of the
higher orders (j 6-27, fixed seeds) scaled to the same RMS. Single layer: the Wiener prefilter for
the eye's geometric PSF on the conventional display's pixel grid (:func:`vcsim.eyes.geometric_psf`),
judged through that PSF. Light field: Eq. 7.4 with the eye's analytic operator, judged by it
(``psnr_db_lightfield``) and by a Mitsuba render through the same eye (hole sampling,
``psnr_db_rendered``); ``agreement_db`` is the render against the prediction. Target ``camera``,
no bias; PSNR over the judged cells.
"""

from __future__ import annotations

import numpy as np

from vcsim.config import load_config
from vcsim.eyes import eye_model, geometric_psf
from vcsim.eyes.psf import blur_radius_mm
from vcsim.figures.common import plt, write_figure
from vcsim.images import metrics
from vcsim.images.io import linear_to_srgb
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection, judged_cells
from vcsim.render import render_perceived
from vcsim.solvers import solve
from vcsim.solvers.singlelayer import prefilter

NAME = "zernike-terms"
SWEEPS = False
SETS = ("eye.model", "eye.focus_mm", "eye.prescription_d", "eye.zernike_um")
QUICK_SETS = ("panel.width_px", "panel.height_px")
HEADER = ["term", "j", "rms_um", "psnr_db_single", "psnr_db_lightfield", "psnr_db_rendered", "agreement_db"]
DEFAULT_CONFIG = "ipod-touch4"
RMS_UM = 1.0
TERMS = (("defocus", 4), ("coma", 7), ("trefoil", 9), ("spherical", 12), ("tetrafoil", 14))
MIXTURES = 2                   # random higher-order mixtures (seeds 0, 1)
HIGHER_ORDERS = range(6, 28)   # j of radial orders 3-6
TARGET = "camera"
RAYS_PER_CELL = 1024
QUICK_PINHOLES = (64, 48)


def cases(rms_um: float = RMS_UM, mixtures: int = MIXTURES) -> list[tuple[str, int | None, list[float]]]:
    """(term, j or None, OSA coefficients) of every case."""
    out = []
    for name, j in TERMS:
        c = [0.0] * (j + 1)
        c[j] = rms_um
        out.append((name, j, c))
    for seed in range(mixtures):
        c = np.zeros(max(HIGHER_ORDERS) + 1)
        c[list(HIGHER_ORDERS)] = np.random.default_rng(seed).normal(size=len(HIGHER_ORDERS))
        c *= rms_um / np.sqrt(np.sum(c ** 2))
        out.append((f"random HOA {seed}", None, [float(v) for v in c]))
    return out


def eye_kernel(cfg) -> np.ndarray:
    """The eye's geometric PSF on the light-field cell grid (odd, sums to 1): the single-layer blur."""
    eye = eye_model(cfg.eye)
    reach = blur_radius_mm(eye)
    n = 2 * int(np.ceil(reach / cfg.pinhole_pitch_mm)) + 3
    kernel = geometric_psf(eye, step_mm=cfg.pinhole_pitch_mm, n_out=n, n_rays=200_000).intensity
    return kernel / kernel.sum()


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``zernike-terms.png`` / ``.csv``; return each case's PSNRs and agreement."""
    base = load_config(config or DEFAULT_CONFIG, list(overrides))
    if quick:
        base = base.cropped(*QUICK_PINHOLES)
    target = make_target(TARGET, base.lightfield_width, base.lightfield_height)
    rows, summary, shown = [], [], []
    for index, (term, j, coeffs) in enumerate(cases(mixtures=1 if quick else MIXTURES)):
        cfg = base.replace("eye", model="zernike", focus_mm=base.eye.distance_mm, zernike_um=coeffs)
        P = LightFieldProjection(cfg)
        mask = judged_cells(P)
        single = prefilter(target, 0.0, "wiener", kernel=eye_kernel(cfg))
        result = solve(P, target)
        photo = render_perceived(cfg, np.clip(result.pattern, 0, 1).astype(np.float32), samples=RAYS_PER_CELL,
                                 seed=index, progress=False)
        values = {"psnr_db_single": metrics.psnr_db(single.perceived, target, mask),
                  "psnr_db_lightfield": metrics.psnr_db(result.perceived, result.goal, mask),
                  "psnr_db_rendered": metrics.psnr_db(photo.perceived, result.goal, mask),
                  "agreement_db": metrics.psnr_db(photo.perceived, result.perceived, mask)}
        rows.append([term, "" if j is None else j, RMS_UM] + [round(v, 4) for v in values.values()])
        summary.append({"term": term, "j": j, "rms_um": RMS_UM, "zernike_um": coeffs, **values})
        shown.append((term, single.perceived, result.perceived, photo.perceived))

    fig, axes = plt.subplots(3, len(shown), figsize=(2.4 * len(shown), 6.4), squeeze=False)
    for col, (term, *images) in enumerate(shown):
        s = summary[col]
        for row, (image, label) in enumerate(zip(images, ("single layer", "light field (model)",
                                                          "light field (render)"))):
            ax = axes[row, col]
            ax.imshow(linear_to_srgb(image), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
            key = ("psnr_db_single", "psnr_db_lightfield", "psnr_db_rendered")[row]
            ax.set_title(f"{term}\n{label}: {s[key]:.1f} dB" if row == 0 else f"{label}: {s[key]:.1f} dB", fontsize=7)
            ax.axis("off")
    fig.suptitle(f"{base.name}: single Zernike terms and random HOA at {RMS_UM:g} um RMS over "
                 f"{base.eye.pupil_mm:g} mm (Figs. 8.9-8.10)", fontsize=9)
    fig.tight_layout()
    write_figure(out, NAME, HEADER, rows, fig)
    return {"name": NAME, "config": base.name, "quick": quick, "target": TARGET, "rms_um": RMS_UM,
            "rays_per_cell": RAYS_PER_CELL, "cases": summary,
            "seed": {"claim": "higher-order terms are corrected like defocus; trefoil and tetrafoil preserve more "
                              "high frequencies, so they are easier (thesis 8.3.2)"},
            "flags": []}
