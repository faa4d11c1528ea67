"""The analytic-only quick look (``vcsim demo``): a solve for a built-in target, its images, a
side-by-side PNG and the metrics (no renderer)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.images.io import write_exr, write_png
from vcsim.images.patterns import colour_target
from vcsim.images.targets import make_target
from vcsim.optics import geometry_report
from vcsim.projection import projection_for
from vcsim.solvers import solve
from vcsim.solvers.methods import evaluate
from vcsim.util.outputs import json_text


def side_by_side(path: Path, panels: list[tuple[str, np.ndarray]]) -> None:
    """One PNG with the images in a row, each titled (sRGB-encoded, nearest-neighbour)."""
    from vcsim.images.io import linear_to_srgb
    from vcsim.reports.plotting import plt
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6), dpi=120)
    for ax, (title, image) in zip(axes, panels):
        shown = linear_to_srgb(image)
        ax.imshow(shown, cmap="gray" if shown.ndim == 2 else None, vmin=0, vmax=1,
                  interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_demo(cfg: DisplayConfig, target_name: str, folder: Path, bias: float = 0.0) -> dict:
    """Solve ``cfg`` for a built-in target; write every image, a side-by-side PNG and metrics into
    ``folder`` (the CLI's staged output folder, :meth:`vcsim.util.outputs.Outputs.folder`: it is put
    in place when the whole run succeeded, so a failure leaves nothing half-written)."""
    P = projection_for(cfg)
    target = colour_target(cfg, make_target(target_name, cfg.lightfield_width, cfg.lightfield_height))
    result = solve(P, target, bias=bias, progress=True)
    report, shown = evaluate(P, result, target)
    summary = {"config": cfg.name, "target": target_name, "bias": bias,
               "geometry": geometry_report(cfg),
               "prefiltered": {k: v for k, v in report.items() if k != "uncorrected"},
               "uncorrected": report["uncorrected"]}
    folder = Path(folder)
    images = {"target": target, "pattern": result.pattern, "perceived": result.perceived, "uncorrected": shown}
    for name, image in images.items():
        write_exr(folder / f"{name}.exr", image)
        write_png(folder / f"{name}.png", image)
    u, c = summary["uncorrected"], summary["prefiltered"]
    side_by_side(folder / "side_by_side.png", [
        ("target", target),
        (f"uncorrected: {u['psnr_db']:.1f} dB, contrast {u['contrast']:.2f}", shown),
        (f"prefiltered: {c['psnr_db']:.1f} dB, contrast {c['contrast']:.2f}", result.perceived),
    ])
    (folder / "metrics.json").write_text(json_text(summary))
    return summary
