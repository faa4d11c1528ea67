"""``vcsim bench render``: the two render estimators and the analytic model variants.

``bench_render`` measures, in one run on one display (default: a 64 x 48-pinhole crop of the
``ipod-touch4`` preset with its real acrylic spacer, :data:`RENDER_CROP` + :data:`RENDER_BASE`):

* noise per light-field cell against samples and seconds for plain path tracing of the
  photograph (``film``, :func:`vcsim.render.photo.render_photograph`, samples per film pixel)
  and hole sampling (``holes``, :func:`vcsim.render.holes.render_through_holes`, rays per
  cell), on a white pattern (``noise_rel`` = sqrt(median over interior cells of the per-cell
  variance estimate) / mean perceived value) and on a light-field prefiltered pattern
  (``noise`` = sqrt(mean variance), and ``rms_vs_reference``), in perceived units where a white
  pattern is 1;
* the analytic operator in four variants {finite pinhole (the config's size), ideal pinhole
  (1e-3 mm)} x {refraction (the config's index), air (index 1)}: RMS error over interior cells
  of its prediction of the prefiltered pattern against a high-sample hole-sampling render (the
  reference, whose own noise floor sqrt(mean variance) is reported), against the median time
  to build the operator and apply it;
* the samples each estimator needs for 2% relative noise per cell on the white pattern (log-log
  interpolation between measured points; beyond them a power-law fit, flagged) and the seconds
  that costs at the full display size: hole sampling measured there at those samples, the
  photograph measured at ``film_probe_spp`` (or the needed spp, if fewer) and scaled linearly
  in spp if that is fewer than needed (flagged). ``quick`` skips the full-size renders and
  extrapolates from the crop (seconds scale with samples x cells), also flagged.
"""

from __future__ import annotations

import math
import os
import statistics
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from vcsim.bench.common import cell_noise, power_fit, samples_for_noise, seconds_fit, text_table, timed
from vcsim.config import DisplayConfig, apply_overrides, from_dict, load_config
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection, judged_cells

RENDER_PRESET = "ipod-touch4"


RENDER_BASE = ("spacer.index=1.49",)                           # the prototype's acrylic spacer


RENDER_CROP = (64, 48)                   # pinholes (w, h) of the bench display: 320 x 240 px at k = 5


RENDER_QUICK_CROP = (20, 16)             # the same with --quick (100 x 80 px at k = 5)


IDEAL_PINHOLE_MM = 1e-3


NOISE_AIM = 0.02


RENDER_PLAN = {   # film: samples per film pixel; holes: rays per cell; reference: holes rays per cell
    False: {"film": (16, 64, 256, 1024, 4096), "holes": (64, 256, 1024, 4096, 16384), "reference": 32768},
    True: {"film": (16, 64, 256), "holes": (64, 256, 1024), "reference": 4096},
}


RENDER_CSV_COLUMNS = ("kind", "name", "pattern", "pinholes", "samples", "rays_per_cell", "seconds", "mean",
                      "noise_rel", "noise", "rms_vs_reference", "bias_estimate", "note")


RENDER_OUTPUTS = ("bench_render.png", "noise_vs_samples.png", "bench_render.csv", "bench_render.json")


def _cropped(source: str, base: list[str], pinholes: tuple[int, int], user: list[str]):
    """``source`` with the ``base`` overrides, cut to ``pinholes`` (w, h), then the user's overrides
    on top (so a user's ``--set panel.width_px=...`` still sizes the bench display)."""
    cfg = load_config(source, base).cropped(*pinholes)
    return from_dict(apply_overrides(cfg.to_dict(), user), cfg.name)


def _render_configs(config, overrides, quick: bool):
    """(config name, bench config, full-size config) for ``bench render`` (see the comment above)."""
    user = list(overrides)
    if config is None:
        base = list(RENDER_BASE)
        crop = RENDER_QUICK_CROP if quick else RENDER_CROP
        return RENDER_PRESET, _cropped(RENDER_PRESET, base, crop, user), load_config(RENDER_PRESET, base + user)
    full = load_config(config, user)
    cfg = _cropped(config, [], RENDER_QUICK_CROP, user) if quick else full
    return config, cfg, full


@dataclass
class _RenderBench:
    """What every phase of :func:`bench_render` shares: the display, the estimators' settings, the
    judged cells, the progress bar and the rows collected so far."""

    cfg: DisplayConfig
    passes: int
    film_px_per_cell: int
    variant: str | None
    mask: np.ndarray
    bar: object
    rows: list = field(default_factory=list)

    @property
    def pinholes(self) -> str:
        return f"{self.cfg.lightfield_width}x{self.cfg.lightfield_height}"

    def render(self, estimator, cfg, pattern, samples, seed):
        from vcsim.render import render_perceived
        return render_perceived(cfg, pattern, estimator=estimator, samples=samples, seed=seed, passes=self.passes,
                                film_px_per_cell=self.film_px_per_cell, variant=self.variant, progress=False)

    def warm_up(self, estimator, cfg, samples):
        """Dr.Jit compiles a kernel per per-pass sample count (a literal in it): compile it untimed on
        a 2-pass render with the same per-pass samples, so every timing is render time."""
        from vcsim.render.holes import rays_per_hole, render_through_holes
        from vcsim.render.photo import render_photograph
        ones = np.ones((cfg.panel.height_px, cfg.panel.width_px), np.float32)
        if estimator == "film":
            render_photograph(cfg, ones, spp=2 * (samples // self.passes), seed=10_000, passes=2,
                              film_px_per_cell=self.film_px_per_cell, variant=self.variant, progress=False)
        else:
            render_through_holes(cfg, ones, rays_per_cell=2 * rays_per_hole(samples, self.passes), seed=10_000,
                                 passes=2, variant=self.variant, progress=False)


def bench_render(config: str | None = None, overrides=(), *, quick: bool = False, seed: int = 0,
                 passes: int = 8, film_px_per_cell: int = 3, film_probe_spp: int = 512,
                 variant: str | None = None, target: str = "camera", progress: bool = True) -> dict:
    """Noise vs samples and seconds of both render estimators and the model variants' errors.

    Parameters
    ----------
    config, overrides : the display (default: the acrylic iPod crop, see the comment above).
    quick : a 20x16-pinhole crop and few sample counts, no full-size renders.
    seed, passes, film_px_per_cell, variant : render settings (passes >= 2, for the variance).
    film_probe_spp : most spp of the full-size photograph timed for the 2% aim (more: scaled linearly).
    target : the built-in target whose prefiltered pattern is rendered.

    Returns
    -------
    dict: {config, hardware, bench, rows, fits, reference, models, aim, ...}; ``rows`` are flat
    records with :data:`RENDER_CSV_COLUMNS`. See the comment above for what is measured.
    """
    from vcsim.errors import VcsimError
    from vcsim.solvers import solve
    from vcsim.util.progress import progress_bar

    if passes < 2:
        raise VcsimError(f"at least 2 passes are needed for the variance estimate (got {passes})")
    if film_probe_spp < passes:
        raise VcsimError(f"the film probe needs >= {passes} spp (got {film_probe_spp})")
    name, cfg, full = _render_configs(config, overrides, quick)
    plan = RENDER_PLAN[quick]
    P = LightFieldProjection(cfg)
    mask = judged_cells(P)
    solved = solve(P, make_target(target, cfg.lightfield_width, cfg.lightfield_height))
    pattern = np.clip(solved.pattern, 0.0, 1.0).astype(np.float32)
    steps = len(plan["film"]) * 2 + len(plan["holes"]) * 2 + 1 + (0 if quick else 2)
    bench = _RenderBench(cfg, passes, film_px_per_cell, variant, mask, progress_bar(steps, "bench render",
                                                                                    enabled=progress))
    ref = _reference_phase(bench, pattern, plan["reference"], seed)
    sweeps = _estimator_phase(bench, pattern, plan, ref, seed)
    models = _model_phase(bench, pattern, ref)
    fits, aim = _aim_phase(bench, full, sweeps, quick, film_probe_spp, seed)
    bench.bar.close()
    film_px = [x * film_px_per_cell for x in fits["film"]["noise_sqrt_samples"]]
    film_px_mean = [r["noise"] / r["mean"] * film_px_per_cell * math.sqrt(r["samples"])
                    for r in sweeps[("film", "white")]]
    result = {
        "config": name, "hardware": cfg.to_dict(), "full_size": full.to_dict(), "quick": quick,
        "pinholes": bench.pinholes, "interior_cells": int(mask.sum()), "passes": passes,
        "film_px_per_cell": film_px_per_cell, "variant": ref.variant, "cpu_count": os.cpu_count(),
        "target": target, "solve_iterations": solved.iterations,
        "noise_definition": "noise_rel: sqrt(median over interior cells of the per-cell variance estimate) / mean "
                            "perceived value (white pattern); noise: sqrt(mean variance), white = 1 units",
        "rows": bench.rows, "fits": fits,
        "film_pixel_noise_sqrt_spp": {"measured": film_px, "median": float(np.median(film_px)),
                                      "measured_mean_variance": film_px_mean,
                                      "median_mean_variance": float(np.median(film_px_mean)), "brief": 5.1},
        "reference": {"rays_per_cell": ref.spp, "seconds": ref.seconds,
                      "noise_floor": math.sqrt(float(np.mean(ref.variance[mask])))},
        "models": models, "aim": {"noise_rel": NOISE_AIM, "seconds": 30.0, "cores": os.cpu_count(),
                                  "estimators": aim},
    }
    result["equal_noise_speedups"] = equal_noise_speedups(result)
    return result


def _reference_phase(bench: _RenderBench, pattern, rays_per_cell: int, seed: int):
    """The reference: hole sampling of the prefiltered pattern at many rays per cell."""
    bench.bar.set_description("bench render: reference")
    bench.warm_up("holes", bench.cfg, rays_per_cell)
    ref = bench.render("holes", bench.cfg, pattern, rays_per_cell, seed)
    bench.bar.update()
    bench.rows.append({"kind": "reference", "name": "holes", "pattern": "prefiltered", "pinholes": bench.pinholes,
                       "samples": ref.spp, "rays_per_cell": ref.spp, "seconds": ref.seconds,
                       "mean": float(np.mean(ref.perceived[bench.mask])), "noise_rel": None,
                       "noise": math.sqrt(float(np.mean(ref.variance[bench.mask]))), "rms_vs_reference": 0.0,
                       "bias_estimate": None,
                       "note": "reference: sqrt(mean variance) over interior cells is its noise floor"})
    return ref


def _estimator_phase(bench: _RenderBench, pattern, plan: dict, ref, seed: int) -> dict:
    """Both estimators at increasing samples, on a white and on the prefiltered pattern."""
    white = np.ones_like(pattern)
    mask = bench.mask
    sweeps: dict = {}
    for estimator in ("film", "holes"):
        for i, samples in enumerate(plan[estimator]):
            bench.warm_up(estimator, bench.cfg, samples)
            for which, image in (("white", white), ("prefiltered", pattern)):
                bench.bar.set_description(f"bench render: {estimator} {which} {samples}")
                photo = bench.render(estimator, bench.cfg, image, samples, seed + 1 + i)
                stats = cell_noise(photo, mask)
                rms = math.sqrt(float(np.mean((photo.perceived[mask] - ref.perceived[mask]) ** 2)))
                rays = photo.spp * bench.film_px_per_cell ** 2 if estimator == "film" else photo.spp
                row = {"kind": "estimator", "name": estimator, "pattern": which, "pinholes": bench.pinholes,
                       "samples": photo.spp, "rays_per_cell": rays, "seconds": photo.seconds,
                       "mean": stats["mean"], "noise_rel": stats["noise_rel"] if which == "white" else None,
                       "noise": stats["noise"],
                       "rms_vs_reference": rms if which == "prefiltered" else None, "bias_estimate": None,
                       "note": "samples per film pixel" if estimator == "film" else "rays per cell"}
                bench.rows.append(row)
                sweeps.setdefault((estimator, which), []).append(row)
                bench.bar.update()
    return sweeps


def _model_phase(bench: _RenderBench, pattern, ref) -> list[dict]:
    """The analytic model variants (finite/ideal pinhole, refraction/air) against the reference."""
    cfg, mask = bench.cfg, bench.mask
    ref_var = float(np.mean(ref.variance[mask]))
    models = []
    for size_name, size in (("finite", cfg.mask.pinhole_size_mm), ("ideal", IDEAL_PINHOLE_MM)):
        for medium, index in (("refraction", cfg.spacer.index), ("air", 1.0)):
            model = cfg.replace("mask", pinhole_size_mm=size).replace("spacer", index=index)
            runs = []
            for _ in range(3):
                predicted, seconds = timed(partial(_predict, model, pattern))
                runs.append(seconds)
            rms = math.sqrt(float(np.mean((predicted.astype(np.float64)[mask] - ref.perceived[mask]) ** 2)))
            row = {"kind": "model", "name": f"{size_name} pinhole, {medium}", "pattern": "prefiltered",
                   "pinholes": bench.pinholes, "samples": None, "rays_per_cell": None,
                   "seconds": statistics.median(runs), "mean": float(np.mean(predicted[mask])), "noise_rel": None,
                   "noise": None,
                   "rms_vs_reference": rms, "bias_estimate": math.sqrt(max(rms * rms - ref_var, 0.0)),
                   "note": f"pinhole {size:g} mm, index {index:g}; build + apply, median of 3"}
            bench.rows.append(row)
            models.append(row)
    return models


def _aim_phase(bench: _RenderBench, full: DisplayConfig, sweeps: dict, quick: bool, film_probe_spp: int,
               seed: int) -> tuple[dict, dict]:
    """Fits of noise and seconds vs samples, and the seconds each estimator needs for 2% at full size."""
    fits, aim = {}, {}
    full_cells = full.lightfield_width * full.lightfield_height
    bench_cells = bench.cfg.lightfield_width * bench.cfg.lightfield_height
    for estimator in ("film", "holes"):
        white_rows = sweeps[(estimator, "white")]
        s = [r["samples"] for r in white_rows]
        n = [r["noise_rel"] for r in white_rows]
        c, e = power_fit(s, n)
        a, b = seconds_fit(s, [r["seconds"] for r in white_rows])
        fits[estimator] = {"noise_c": c, "noise_exponent": e, "seconds_a": a, "seconds_per_sample": b,
                           "noise_sqrt_samples": [x * math.sqrt(y) for x, y in zip(n, s)]}
        needed, extrapolated = samples_for_noise(s, n, NOISE_AIM)
        needed = max(bench.passes, math.ceil(needed))
        entry = {"samples": needed, "samples_extrapolated": extrapolated,
                 "seconds_scaled_from_bench": (a + b * needed) * full_cells / bench_cells,
                 "pinholes": f"{full.lightfield_width}x{full.lightfield_height}"}
        if quick:
            entry.update({"seconds": entry["seconds_scaled_from_bench"], "seconds_extrapolated": True})
        else:
            entry.update(_full_size_probe(bench, full, estimator, needed, film_probe_spp, seed))
        entry["meets_aim"] = entry["seconds"] <= 30.0
        aim[estimator] = entry
    return fits, aim


def _full_size_probe(bench: _RenderBench, full: DisplayConfig, estimator: str, needed: int, film_probe_spp: int,
                     seed: int) -> dict:
    """Render the full-size display with ``estimator`` (the film at most ``film_probe_spp``) and time it."""
    probe = needed if estimator == "holes" else min(needed, film_probe_spp)
    bench.bar.set_description(f"bench render: full size {estimator} {probe}")
    bench.warm_up(estimator, full, probe)
    photo = bench.render(estimator, full, np.ones((full.panel.height_px, full.panel.width_px), np.float32),
                         probe, seed + 100)
    bench.bar.update()
    stats = cell_noise(photo, judged_cells(LightFieldProjection(full)))
    scale = needed / photo.spp if photo.spp < needed else 1.0
    bench.rows.append({"kind": "full_size", "name": estimator, "pattern": "white",
                       "pinholes": f"{full.lightfield_width}x{full.lightfield_height}", "samples": photo.spp,
                       "rays_per_cell": photo.spp * (bench.film_px_per_cell ** 2 if estimator == "film" else 1),
                       "seconds": photo.seconds, "mean": stats["mean"], "noise_rel": stats["noise_rel"],
                       "noise": stats["noise"], "rms_vs_reference": None, "bias_estimate": None,
                       "note": f"full size; {needed} samples needed for {NOISE_AIM:.0%}"
                               + (f", seconds x {scale:.3g} (linear in spp)" if scale != 1.0 else "")})
    return {"measured_samples": photo.spp, "measured_seconds": photo.seconds,
            "measured_noise_rel": stats["noise_rel"], "seconds": photo.seconds * scale,
            "seconds_extrapolated": scale != 1.0}


def equal_noise_speedups(result: dict) -> list[dict]:
    """For each hole-sampling point (white pattern): the seconds plain path tracing of the same
    display needs for the same relative noise (its samples from :func:`samples_for_noise`, its
    seconds from the linear seconds-vs-spp fit), and the ratio to hole sampling's seconds."""
    film = sorted((r for r in result["rows"] if r["kind"] == "estimator" and r["name"] == "film"
                   and r["pattern"] == "white"), key=lambda r: r["samples"])
    fit = result["fits"]["film"]
    out = []
    for r in result["rows"]:
        if r["kind"] == "estimator" and r["name"] == "holes" and r["pattern"] == "white":
            spp, extrapolated = samples_for_noise([f["samples"] for f in film], [f["noise_rel"] for f in film],
                                                  r["noise_rel"])
            seconds = fit["seconds_a"] + fit["seconds_per_sample"] * spp
            out.append({"rays_per_cell": r["samples"], "noise_rel": r["noise_rel"], "holes_seconds": r["seconds"],
                        "film_spp": spp, "film_seconds": seconds, "film_extrapolated": extrapolated,
                        "speedup": seconds / r["seconds"]})
    return out


def format_render_table(result: dict) -> str:
    """The rows of :func:`bench_render` as a text table, then the 2% aim."""
    lines = text_table(result["rows"], [
        ("kind", "kind", "<10"), ("name", "name", "<28"), ("pattern", "pattern", "<12"), ("pinholes", "pinholes", ">9"),
        ("samples", "samples", ">8d"), ("rays/cell", "rays_per_cell", ">10d"), ("seconds", "seconds", ">9.3f"),
        ("noise_rel", "noise_rel", ">10.4f"), ("noise", "noise", ">9.4f"), ("rms_ref", "rms_vs_reference", ">9.4f"),
        ("bias", "bias_estimate", ">8.4f")])
    fp = result["film_pixel_noise_sqrt_spp"]
    lines.append(f"reference noise floor {result['reference']['noise_floor']:.4f} "
                 f"({result['reference']['rays_per_cell']} rays per cell, {result['reference']['seconds']:.1f} s)")
    lines.append(f"film: relative noise per film pixel x sqrt(spp) = {fp['median']:.2f} from the median variance, "
                 f"{fp['median_mean_variance']:.2f} from the mean variance (brief: 5.1)")
    for e in result["equal_noise_speedups"]:
        lines.append(f"equal noise {e['noise_rel']:.4f}: holes {e['holes_seconds']:.2f} s "
                     f"({e['rays_per_cell']} rays/cell), "
                     f"film {e['film_seconds']:.2f} s ({e['film_spp']:.0f} spp"
                     f"{', extrapolated' if e['film_extrapolated'] else ''}): x{e['speedup']:.1f}")
    for estimator, a in result["aim"]["estimators"].items():
        lines.append(f"{estimator}: {a['samples']} samples for {result['aim']['noise_rel']:.0%} noise per cell"
                     f"{' (extrapolated)' if a['samples_extrapolated'] else ''}; {a['seconds']:.1f} s at "
                     f"{a['pinholes']} pinholes on {result['aim']['cores']} cores"
                     f"{' (extrapolated)' if a['seconds_extrapolated'] else ' (measured)'}"
                     f" -> {'meets' if a['meets_aim'] else 'misses'} the 30 s aim"
                     + (f" [full-size render: {a['measured_samples']} samples, {a['measured_seconds']:.1f} s, "
                        f"noise {a['measured_noise_rel']:.4f}]" if "measured_samples" in a else ""))
    return "\n".join(lines)


def _predict(cfg, pattern):
    """The analytic perceived image of ``pattern``, operator build included (what a model costs)."""
    return LightFieldProjection(cfg).apply(pattern)


def write_bench_render(out, result: dict) -> list:
    """Write :data:`RENDER_OUTPUTS` into ``out`` (the CLI's staged folder)."""
    import csv
    import json
    from pathlib import Path

    from vcsim.reports.plotting import plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = result["rows"]
    colours = {"film": "tab:red", "holes": "tab:blue"}
    labels = {"film": "path-traced photograph", "holes": "hole sampling"}

    fig, ax = plt.subplots(figsize=(10, 5.5))
    for estimator in ("film", "holes"):
        for which, style in (("prefiltered", "-o"), ("white", "--s")):
            pts = [r for r in rows if r["kind"] == "estimator" and r["name"] == estimator and r["pattern"] == which]
            key = "noise" if which == "prefiltered" else "noise_rel"
            ax.plot([r["seconds"] for r in pts], [r[key] for r in pts], style, color=colours[estimator],
                    alpha=1.0 if which == "prefiltered" else 0.5,
                    label=f"{labels[estimator]}: noise, {'prefiltered' if which == 'prefiltered' else 'white (rel.)'}")
    markers = iter("^vDP")
    for m in result["models"]:
        ax.plot([m["seconds"]], [m["rms_vs_reference"]], next(markers), color="k", linestyle="none",
                markersize=8, label=f"model: {m['name']} (RMS vs reference)")
    ax.axhline(result["reference"]["noise_floor"], color="grey", linestyle=":",
               label=f"reference noise floor ({result['reference']['rays_per_cell']} rays/cell)")
    ax.axhline(result["aim"]["noise_rel"], color="green", linestyle="-.", linewidth=0.8, label="2% aim")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"seconds ({result['cpu_count']} cores, {result['variant']})")
    ax.set_ylabel("error / noise per cell (white pattern = 1)")
    ax.set_title(f"{result['config']}, {result['pinholes']} pinholes: error vs time")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()

    fig2, ax2 = plt.subplots(figsize=(6, 4.5))
    for estimator in ("film", "holes"):
        pts = [r for r in rows if r["kind"] == "estimator" and r["name"] == estimator and r["pattern"] == "white"]
        ax2.plot([r["rays_per_cell"] for r in pts], [r["noise_rel"] for r in pts], "-o", color=colours[estimator],
                 label=f"{labels[estimator]}" + (f" ({result['film_px_per_cell'] ** 2} film px per cell)"
                                                  if estimator == "film" else ""))
    xs = np.array([min(r["rays_per_cell"] for r in rows if r["kind"] == "estimator"),
                   max(r["rays_per_cell"] for r in rows if r["kind"] == "estimator")], float)
    ax2.plot(xs, 5.1 / np.sqrt(xs), ":", color="tab:red",
             label="brief: 5.1/sqrt(spp) per film pixel = 5.1/sqrt(rays) per cell")
    ax2.axhline(result["aim"]["noise_rel"], color="green", linestyle="-.", linewidth=0.8, label="2% aim")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("camera rays per light-field cell (film: spp x film pixels per cell)")
    ax2.set_ylabel("relative noise per cell (white pattern)")
    ax2.set_title("noise vs samples")
    ax2.legend(fontsize=7)
    fig2.tight_layout()

    try:
        fig.savefig(out / "bench_render.png", dpi=120, format="png", bbox_inches="tight")
        fig2.savefig(out / "noise_vs_samples.png", dpi=120, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
        plt.close(fig2)
    with (out / "bench_render.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(RENDER_CSV_COLUMNS)
        for r in rows:
            writer.writerow(["" if r[c] is None else r[c] for c in RENDER_CSV_COLUMNS])
    (out / "bench_render.json").write_text(json.dumps(result, indent=2) + "\n")
    return [out / name for name in RENDER_OUTPUTS]
