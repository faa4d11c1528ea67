"""``methods``: the side-by-side comparison of Fig. 7.8, on several built-in targets.

Columns: the target; the conventional display (the target shown as is, blurred by the disk
PSF); single-layer prefiltering (thresholded inverse filter + Eq. 4.5); two-layer prefiltering
(Eq. 5.12 placement within 20 mm, the better partition); light-field predistortion (Pamplona et
al. 2012); light-field prefiltering (Eq. 7.4). Rows: ``camera``, ``astronaut``, ``siemens``,
``checker`` and the hard high-frequency ``gratings`` (2-6 cell bars). The table (CSV) gives, per
target and method, the Michelson contrast, the perceptual score 1 - mean FLIP (NVIDIA FLIP in
place of HDR-VDP2; higher is better) and the PSNR against the target, all over the light-field
display's interior cells. Each target is one sweep task (:func:`vcsim.util.sweep.map_tasks`).
"""

from __future__ import annotations

import numpy as np

from vcsim.figures.blur_sweep import THICKNESS_MM, THRESHOLD, compare_methods, ratio_summary, sized_config
from vcsim.figures.common import plt, write_figure
from vcsim.images.io import linear_to_srgb
from vcsim.util.sweep import map_tasks

NAME = "methods"
SWEEPS = True
SETS = ()
QUICK_SETS = ("panel.width_px", "panel.height_px")
HEADER = ["target", "method", "contrast", "score", "psnr_db"]
DEFAULT_CONFIG = "ipod-touch4"
TARGETS = ("camera", "astronaut", "siemens", "checker", "gratings")
COLUMNS = ("target", "conventional", "single-layer", "multilayer", "predistortion", "light-field")


def make(out, *, config=None, overrides=(), scheduler=None, quick=False) -> dict:
    """Write ``methods.png`` (image grid) / ``methods.csv`` (table); return the summary."""
    config = config or DEFAULT_CONFIG
    cfg = sized_config(config, list(overrides), (24, 16) if quick else None)
    targets = ("camera", "gratings") if quick else TARGETS
    results = map_tasks(compare_methods, [{"cfg": cfg, "target": t, "images": True} for t in targets],
                        scheduler=scheduler, desc=NAME)
    rows = [[r["target"], m, v["contrast"], v["score"], v["psnr_db"]]
            for r in results for m, v in r["methods"].items() if m != "target"]

    fig, axes = plt.subplots(len(results), len(COLUMNS), figsize=(2.6 * len(COLUMNS), 2.1 * len(results)),
                             squeeze=False)
    for i, r in enumerate(results):
        for j, name in enumerate(COLUMNS):
            ax = axes[i, j]
            shown = linear_to_srgb(np.clip(r["images"][name], 0, 1))
            ax.imshow(shown, cmap="gray" if shown.ndim == 2 else None, vmin=0, vmax=1,
                      interpolation="nearest")
            v = r["methods"][name]
            ax.set_title(name if name == "target" else
                         f"{name}\nC {v['contrast']:.2f}, FLIP {v['score']:.2f}", fontsize=7)
            ax.axis("off")
    fig.suptitle(f"{cfg.name}: blur {results[0]['kernel_px']:.2f} light-field px "
                 f"(C: Michelson contrast; FLIP: 1 - mean FLIP)", fontsize=9)
    fig.tight_layout()
    write_figure(out, NAME, HEADER, rows, fig)

    summary = ratio_summary(results, lambda r: r["target"])
    means = {m: {key: float(np.mean([r["methods"][m][key] for r in results])) for key in ("contrast", "score")}
             for m in COLUMNS if m != "target"}
    return {"config": cfg.name, "pinholes": [cfg.lightfield_width, cfg.lightfield_height],
            "kernel_px": results[0]["kernel_px"], "targets": list(targets), "thickness_budget_mm": THICKNESS_MM,
            "threshold": THRESHOLD, **summary, "mean_by_method": means,
            "score_metric": "1 - mean FLIP (flip-evaluator, LDR, display ppd) in place of HDR-VDP2",
            "table": [dict(zip(HEADER, row)) for row in rows]}
