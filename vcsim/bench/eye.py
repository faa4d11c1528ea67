"""``vcsim bench eye``: each eye model's cost and accuracy.

For the thin lens, a Zernike eye with higher-order aberrations and the schematic (Navarro) eye --
solved with its on-axis reduction and traced across the field -- on the same display: the
analytic operator's build and the Eq. 7.4 solve (medians, full size); on a crop, each render
estimator's relative noise on a white pattern at three sample counts, fitted to the rays per
cell (and seconds) that reach 1 %; and the analytic model's error against a high-sample render
through the exact eye.
"""

from __future__ import annotations

import math
import statistics
from functools import partial

import numpy as np

from vcsim.bench.common import cell_noise, median_time, samples_for_noise, seconds_fit, text_table
from vcsim.config import load_config
from vcsim.images.patterns import colour_target
from vcsim.images.targets import make_target
from vcsim.projection import judged_cells, projection_for

EYE_MODELS = {
    "thin-lens": [],
    "zernike": ["eye.model=zernike", "eye.zernike_um=[0, 0, 0, 0, 0, 0, 0, 0.3, 0, 0, 0, 0, 0.2]"],
    "schematic, on-axis": ["eye.model=schematic", 'eye.field="on-axis"'],
    "schematic, traced": ["eye.model=schematic", 'eye.field="traced"'],
}


EYE_PLAN = {"holes": (64, 256, 1024), "film": (16, 64, 256), "reference": 8192}


EYE_CROP = (40, 32)


EYE_NOISE_AIM = 0.01


EYE_CSV_COLUMNS = ("model", "build_s", "solve_s", "estimator", "samples_for_1pct", "seconds_for_1pct",
                   "samples_extrapolated", "rms_vs_exact_render", "noise_floor", "bias")


EYE_OUTPUTS = ("bench_eye.png", "bench_eye.csv", "bench_eye.json")


def bench_eye(config: str = "ipod-touch4", overrides=(), *, repeats: int = 3, seed: int = 0,
              variant: str | None = None, progress: bool = True) -> dict:
    """Build and solve time per eye model, rays per cell for 1 % noise per estimator, model error.

    Returns {"rows": [...], "models": {...}, ...}; rows have :data:`EYE_CSV_COLUMNS`.
    """
    from vcsim.render import render_perceived
    from vcsim.solvers import solve
    from vcsim.util.progress import progress_bar
    bar = progress_bar(len(EYE_MODELS) * 9, "bench eye", enabled=progress)
    rows, models = [], {}
    for name, sets in EYE_MODELS.items():
        full = load_config(config, list(overrides) + sets)
        target = colour_target(full, make_target("camera", full.lightfield_width, full.lightfield_height))
        build = median_time(partial(projection_for, full), repeats)
        P = projection_for(full)                  # per colour channel for a chromatic eye
        solve_s = statistics.median(solve(P, target).seconds for _ in range(repeats))
        bar.update()
        crop = full.cropped(*EYE_CROP)
        Pc = projection_for(crop)
        mask = judged_cells(Pc)
        pattern = solve(Pc, colour_target(crop, make_target("camera", *EYE_CROP))).pattern.astype(np.float32)
        white = np.ones(Pc.pattern_shape, np.float32)
        exact = render_perceived(crop, pattern, samples=EYE_PLAN["reference"], seed=seed, variant=variant,
                                 progress=False)
        bar.update()
        predicted = Pc.apply(pattern).astype(np.float64)
        rms = math.sqrt(float(np.mean((exact.perceived[mask] - predicted[mask]) ** 2)))
        floor = math.sqrt(float(np.mean(exact.variance[mask])))
        models[name] = {"overrides": sets, "build_s": build, "solve_s": solve_s, "rms_vs_exact_render": rms,
                        "noise_floor": floor, "bias": math.sqrt(max(rms * rms - floor * floor, 0.0)),
                        "estimators": {}}
        for estimator in ("holes", "film"):
            points = []
            for i, samples in enumerate(EYE_PLAN[estimator]):
                photo = render_perceived(crop, white, estimator=estimator, samples=samples, seed=seed + 1 + i,
                                         variant=variant, progress=False)
                points.append((photo.spp, cell_noise(photo, mask)["noise_rel"], photo.seconds))
                bar.update()
            s, n, t = (list(v) for v in zip(*points))
            needed, extrapolated = samples_for_noise(s, n, EYE_NOISE_AIM)
            a, b = seconds_fit(s, t)
            models[name]["estimators"][estimator] = {"samples": s, "noise_rel": n, "seconds": t,
                                                     "samples_for_1pct": needed, "seconds_for_1pct": a + b * needed,
                                                     "samples_extrapolated": extrapolated}
            m = models[name]
            rows.append({"model": name, "build_s": m["build_s"], "solve_s": m["solve_s"], "estimator": estimator,
                         "samples_for_1pct": needed, "seconds_for_1pct": a + b * needed,
                         "samples_extrapolated": extrapolated, "rms_vs_exact_render": rms, "noise_floor": floor,
                         "bias": m["bias"]})
    bar.close()
    return {"config": config, "overrides": list(overrides), "crop_pinholes": list(EYE_CROP),
            "reference_rays_per_cell": EYE_PLAN["reference"], "noise_aim": EYE_NOISE_AIM,
            "note": "build/solve at full size (median of repeats); noise, samples for 1 % and the model error on the "
                    "crop; the schematic eye's analytic model is its reduced (isoplanatic) on-axis wavefront, the "
                    "render traces the exact eye",
            "rows": rows, "models": models}


def format_eye_table(result: dict) -> str:
    """The rows of :func:`bench_eye` as a text table."""
    return "\n".join(text_table(result["rows"], [
        ("model", "model", "<11"), ("build s", "build_s", ">9.3f"), ("solve s", "solve_s", ">9.3f"),
        ("estimator", "estimator", ">10"), ("samples 1%", "samples_for_1pct", ">12.0f"),
        ("s for 1%", "seconds_for_1pct", ">10.2f"), ("RMS vs render", "rms_vs_exact_render", ">15.4f"),
        ("noise floor", "noise_floor", ">13.4f"), ("bias", "bias", ">9.4f")]))


def write_bench_eye(out, result: dict) -> None:
    """Write :data:`EYE_OUTPUTS` into ``out``: the speed-vs-accuracy chart, CSV and JSON."""
    import csv
    from pathlib import Path

    from vcsim.reports.plotting import plt
    from vcsim.util.outputs import json_text
    out = Path(out)
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6))
    for name, m in result["models"].items():
        left.plot([m["build_s"] + m["solve_s"]], [max(m["bias"], 1e-5)], "o", ms=9, label=name)
        for estimator, style in (("holes", "-o"), ("film", "--s")):
            e = m["estimators"][estimator]
            right.plot(e["samples"], e["noise_rel"], style, label=f"{name}, {estimator}")
    left.set(xscale="log", yscale="log", xlabel="analytic model: build + solve, full size (s)",
             ylabel="model error vs exact-eye render (bias, white = 1)", title="speed vs accuracy per eye model")
    left.legend(fontsize=8)
    right.axhline(EYE_NOISE_AIM, color="k", ls=":", lw=0.8)
    right.set(xscale="log", yscale="log", xlabel="samples (rays per cell / spp)", ylabel="relative noise (white)",
              title="render noise per estimator and eye")
    right.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "bench_eye.png", dpi=110)
    plt.close(fig)
    with (out / "bench_eye.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=EYE_CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(result["rows"])
    (out / "bench_eye.json").write_text(json_text(result) + "\n")
