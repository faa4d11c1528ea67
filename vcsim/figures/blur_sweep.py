"""``blur-sweep``: contrast and perceptual quality of the methods as the blur grows (Figs. 5.13, 7.9).

For a range of blur-kernel sizes (the circle of confusion at the display in light-field pixels,
set by moving the eye's focus behind the display; Eq. 3.9), one built-in target is prefiltered

* on a conventional display (single layer, thresholded inverse filter, Eq. 4.2 + Eq. 4.5);
* on a two-layer display (layers placed by the max-min search of Eq. 5.12 within a 20 mm
  thickness budget; the better of the winner-take-all and fractional partitions, both recorded;
  the JSON also has two virtual layers of the light-field display, placed up to the focus plane);
* on the light-field display (Eq. 7.4, the core ``fast`` solver, bias 0);

and the Michelson contrast of each perceived image is recorded over the light-field display's
interior cells. The perceptual score is 1 - mean FLIP error (NVIDIA FLIP, ``flip-evaluator``, in
place of the thesis' HDR-VDP2; higher is better) at the display's own pixels per degree, for
light-field prefiltering and for light-field predistortion (Pamplona et al. 2012), both against
the target. The single-layer and multilayer filters use the same threshold on |MTF|, so their
perceived images reproduce the target equally well and their contrasts compare like for like.
"""

from __future__ import annotations

import numpy as np

from vcsim.config import load_config
from vcsim.figures.common import plt, write_figure
from vcsim.images import metrics
from vcsim.optics import focus_for_blur
from vcsim.util.sweep import map_tasks

NAME = "blur-sweep"
SWEEPS = True
SETS = ("eye.focus_mm", "eye.prescription_d")
QUICK_SETS = ("panel.width_px", "panel.height_px")
HEADER = ["kernel_px", "contrast_single", "contrast_multilayer", "contrast_lightfield", "score_lightfield",
          "score_predistortion"]
SEED = {"multilayer_over_single": 1.44, "lightfield_over_multilayer": (3.0, 5.0)}
DEFAULT_CONFIG = "ipod-touch4"
TARGET = "camera"
THICKNESS_MM = 20.0          # multilayer thickness budget for the Eq. 5.12 search
THRESHOLD = 0.05             # floor on |MTF| shared by the single-layer and multilayer filters


def sized_config(config: str, overrides: list[str], pinholes: tuple[int, int] | None):
    """The display, cut to ``pinholes`` = (w, h) pinholes when given (same optics)."""
    cfg = load_config(config, overrides)
    return cfg if pinholes is None else cfg.cropped(*pinholes)


def compare_methods(task: dict) -> dict:
    """Every method on one display + target (a sweep task; module level so Dask can ship it).

    ``task``: ``cfg`` (DisplayConfig), ``target`` (name), ``images`` (return perceived images).
    Returns contrasts, FLIP scores and PSNRs per method, flags, and optionally the images.
    """
    from vcsim.images.targets import make_target
    from vcsim.projection import LightFieldProjection, judged_cells
    from vcsim.solvers import solve
    from vcsim.solvers.multilayer import PARTITIONS, layer_stack, prefilter_layers, search_separation
    from vcsim.solvers.predistortion import solve_predistortion
    from vcsim.solvers.singlelayer import blur_diameter_px, perceived, prefilter

    cfg = task["cfg"]
    target = make_target(task["target"], cfg.lightfield_width, cfg.lightfield_height)
    P = LightFieldProjection(cfg)
    mask = judged_cells(P)
    ppd = metrics.pixels_per_degree(cfg.pinhole_pitch_mm, cfg.eye.distance_mm)
    kernel = blur_diameter_px(cfg)

    single = prefilter(target, kernel, "inverse", threshold=THRESHOLD)
    distances, envelope_min = search_separation(cfg, 2, THICKNESS_MM)
    stack = layer_stack(cfg, distances)
    multi = {part: prefilter_layers(target, stack, part, threshold=THRESHOLD) for part in PARTITIONS}
    contrast_multi = {part: metrics.michelson_contrast(r.perceived, mask) for part, r in multi.items()}
    best = max(contrast_multi, key=contrast_multi.get)
    virtual_at, _ = search_separation(cfg, 2, None, virtual=True)        # thesis 6.1.3, up to the focus
    virtual_stack = layer_stack(cfg, virtual_at, virtual=True)
    contrast_virtual = {part: metrics.michelson_contrast(
        prefilter_layers(target, virtual_stack, part, threshold=THRESHOLD).perceived, mask) for part in PARTITIONS}
    lightfield = solve(P, target)
    predistorted = solve_predistortion(P, target)
    images = {"target": target, "conventional": perceived(target, kernel), "single-layer": single.perceived,
              "multilayer": multi[best].perceived, "predistortion": predistorted.perceived,
              "light-field": lightfield.perceived}
    rows = {}
    for name, image in images.items():
        rows[name] = {"contrast": metrics.michelson_contrast(image, mask),
                      "score": metrics.flip_score(np.clip(image, 0, 1), target, mask, ppd=ppd),
                      "psnr_db": metrics.psnr_db(image, target, mask)}
    flags = sorted({f.split(":")[0] for f in single.flags + multi[best].flags if ":" in f})
    out = {"kernel_px": kernel, "focus_mm": cfg.eye.focus_mm, "target": task["target"], "methods": rows,
           "multilayer": {"distances_mm": distances, "envelope_min": envelope_min, "partition": best,
                          "contrast_by_partition": contrast_multi, "virtual_distances_mm": virtual_at,
                          "contrast_virtual_by_partition": contrast_virtual},
           "single_layer_gain": single.gain, "lightfield_iterations": lightfield.iterations, "flags": flags}
    if task.get("images"):
        out["images"] = images
    return out


def ratio_summary(results: list[dict], label) -> dict:
    """Mean contrast ratios (multilayer / single-layer, light-field / multilayer) beside the seed's,
    and the flags: the ratios' own, then each result's, prefixed with ``label(result)``."""
    single = np.array([r["methods"]["single-layer"]["contrast"] for r in results])
    multi = np.array([r["methods"]["multilayer"]["contrast"] for r in results])
    light = np.array([r["methods"]["light-field"]["contrast"] for r in results])
    ml = float(np.mean(multi / np.maximum(single, 1e-12)))
    lf = float(np.mean(light / np.maximum(multi, 1e-12)))
    flags = []
    if abs(ml - SEED["multilayer_over_single"]) > 0.25:
        flags.append(f"multilayer/single-layer contrast {ml:.2f}x vs the seed's 1.44x (outside +-0.25)")
    lo, hi = SEED["lightfield_over_multilayer"]
    if not lo <= lf <= hi:
        flags.append(f"light-field/multilayer contrast {lf:.2f}x vs the seed's 3-5x")
    flags += [f"{label(r)}: {f}" for r in results for f in r["flags"]]
    return {"multilayer_over_single": ml, "seed_multilayer_over_single": SEED["multilayer_over_single"],
            "lightfield_over_multilayer": lf,
            "seed_lightfield_over_multilayer": list(SEED["lightfield_over_multilayer"]),
            "flags": flags}


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``blur-sweep.png`` / ``.csv``; return the summary (ratios beside the seed's, flags)."""
    config = config or DEFAULT_CONFIG
    pinholes = (24, 24) if quick else None
    base = sized_config(config, list(overrides), pinholes)
    kernels = [2.0, 5.0] if quick else [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    tasks = [{"cfg": base.replace("eye", focus_mm=focus_for_blur(base, k)), "target": TARGET}
             for k in kernels]
    results = map_tasks(compare_methods, tasks, scheduler=scheduler, desc=NAME)
    rows = [[r["kernel_px"], r["methods"]["single-layer"]["contrast"], r["methods"]["multilayer"]["contrast"],
             r["methods"]["light-field"]["contrast"], r["methods"]["light-field"]["score"],
             r["methods"]["predistortion"]["score"]] for r in results]

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    x = [r[0] for r in rows]
    for col, label in ((1, "single layer"), (2, "two layers"), (3, "light field")):
        ax1.plot(x, [r[col] for r in rows], "o-", label=label)
    ax1.set(xlabel="blur kernel (light-field px)", ylabel="Michelson contrast", yscale="log",
            title=f"contrast vs blur ({TARGET})")
    ax1.legend()
    ax2.plot(x, [r[4] for r in rows], "o-", label="light-field prefiltering")
    ax2.plot(x, [r[5] for r in rows], "s-", label="predistortion")
    ax2.set(xlabel="blur kernel (light-field px)", ylabel="1 - mean FLIP", ylim=(0, 1),
            title="perceptual score (FLIP)")
    ax2.legend()
    fig.tight_layout()
    write_figure(out, NAME, HEADER, rows, fig)

    summary = ratio_summary(results, lambda r: f"kernel {r['kernel_px']:.1f} px")
    return {"config": base.name, "target": TARGET, "pinholes": [base.lightfield_width, base.lightfield_height],
            "thickness_budget_mm": THICKNESS_MM, "threshold": THRESHOLD, **summary,
            "score_metric": "1 - mean FLIP (flip-evaluator, LDR, display ppd) in place of HDR-VDP2",
            "rows": [dict(zip(HEADER, r)) for r in rows],
            "multilayer": [r["multilayer"] for r in results]}
