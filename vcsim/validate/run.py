"""Render-and-compare validation: Mitsuba photographs vs the analytic model's predictions.

For one display + eye and a target, :func:`run_validation` solves the light-field prefilter
(Eq. 7.4) and renders three perceived images with the same defocused eye, by hole sampling
(:mod:`vcsim.render.holes`, default) or from path-traced photographs (:mod:`vcsim.render.photo`):

* ``conventional``: the target on a conventional display (the panel at the display plane, no
  mask; each pinhole's k x k pixels show its target value);
* ``uncorrected``: the light-field display showing that same image (no prefiltering);
* ``prefiltered``: the light-field display showing the solved pattern.

Each is compared with the analytic prediction (of the same config, or of a deliberately different
``model`` of the hardware, to measure what a modelling shortcut costs): the operator of the same config
(:class:`vcsim.projection.LightFieldProjection`), and for the conventional display the operator
of a fully open mask with a vanishing gap (:func:`conventional_config`), which is the thin-lens
blur of a plain screen. Metrics (Michelson contrast -- the seed's --, RMS contrast, PSNR, SSIM,
FLIP) are taken over the interior cells against the target (the prefiltered image against the
target lifted by the bias, which is what Eq. 7.4 aims at). ``agreement_psnr_db`` is the PSNR
between the rendered and the predicted perceived image; ``noise_floor_psnr_db`` = 10 log10(1 /
mean cell variance) is what it would be if the model were exact and only the render's noise
remained.

Mitsuba traces rays: the renders are geometric, and so is the prediction they are checked against
(``optics.diffraction = "none"``, whatever the model says; the solve uses the model as given,
so ``optics.diffraction = "wave"`` solves a wave-aware pattern). Beside it every case carries the
wave model's prediction of the same display (``*_wave``) and :func:`diffraction_gap`: what
diffraction costs the image in dB, and whether the difference exceeds the render's noise -- if it
does, the render's agreement says nothing about the real, diffracting hardware.

Agreement within the noise is decided per cell, by the test ``vcsim regress`` uses
(:func:`vcsim.images.metrics.cell_z_test`): z = (rendered - predicted) / sqrt(variance), with the
variance estimated from the render's P independent passes (so z is Student-t with P - 1 degrees
of freedom), Sidak-corrected over the interior cells. ``convergence`` replays the passes
(accumulating 1, 2, 4, ... of them) to show agreement and noise floor against the samples.
:func:`write_validation` writes the images, ``metrics.json``, ``report.html``
(:mod:`vcsim.validate.report`) and, on request, a JUnit XML file (:mod:`vcsim.validate.junit`).
"""

from __future__ import annotations

import math
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vcsim.config import DisplayConfig, wave_model_refusal
from vcsim.errors import VcsimError
from vcsim.hardware import Hardware, build_hardware
from vcsim.images import metrics
from vcsim.images.io import write_exr, write_png
from vcsim.images.patterns import colour_target, uncorrected_pattern
from vcsim.optics import geometry_report
from vcsim.optics.regime import regime_flags
from vcsim.projection import judged_cells, projection_for
from vcsim.render import DEFAULT_SAMPLES, check_render, render_perceived
from vcsim.render.scene import exposure
from vcsim.solvers import solve
from vcsim.util.outputs import json_text
from vcsim.version import __version__

CASES = ("conventional", "uncorrected", "prefiltered")
# Independent passes per render: the per-cell variance is estimated from them, so z is Student t
# with PASSES - 1 degrees of freedom; 16 keeps the Sidak threshold near 8 (8 passes: ~17, a test
# without power) while each pass keeps an 8 x 8 stratified pupil at 1024 rays per cell.
PASSES = 16
EXACT_TOLERANCE = 1e-6   # a cell every ray saw alike (variance 0) agrees if it is this close (float32 sums)


def convergence(pass_estimates: np.ndarray, predicted: np.ndarray, mask: np.ndarray,
                samples_per_pass: int) -> list[dict]:
    """Agreement and noise floor against samples, replaying a render's independent passes.

    For n = 1, 2, 4, ... passes (and all of them): the mean of the first n passes against the
    prediction (``agreement_rms``, ``agreement_psnr_db``) and the noise of an n-pass mean,
    ``noise_rms`` = sqrt(mean over cells of s^2 / n), with s^2 the per-pass variance estimated
    from all passes (so n = 1 has a noise floor too). An exact model's agreement follows the noise
    floor down as 1 / sqrt(samples); a wrong one levels off at its own error.
    """
    passes = len(pass_estimates)
    per_pass_var = pass_estimates.var(axis=0, ddof=1)
    counts = sorted({2 ** k for k in range(passes.bit_length()) if 2 ** k <= passes} | {passes})
    out = []
    for n in counts:
        mean = pass_estimates[:n].mean(axis=0)
        mse = float(np.mean((mean[mask] - predicted[mask]) ** 2))
        noise = float(np.mean(per_pass_var[mask])) / n
        out.append({"passes": n, "samples": n * samples_per_pass,
                    "agreement_rms": math.sqrt(mse), "agreement_psnr_db": metrics.db_of_mse(mse),
                    "noise_rms": math.sqrt(noise), "noise_floor_psnr_db": metrics.db_of_mse(noise)})
    return out


def diffraction_gap(wave: np.ndarray, predicted: np.ndarray, reference: np.ndarray, variance: np.ndarray,
                    mask: np.ndarray, dof: int | None) -> tuple[dict, np.ndarray]:
    """How far the wave model's prediction is from the geometric one, against the render's noise.

    Mitsuba and the prediction it is checked against are geometric; the display diffracts. For
    one case: the wave prediction's metrics against the reference, ``gap_db`` = geometric PSNR
    - wave PSNR (what diffraction costs the image), ``wave_vs_geometric_psnr_db`` (how different
    the two predictions are), and that difference put to the render's own Z-test
    (:func:`vcsim.images.metrics.cell_z_test`, the variance and ``dof`` of the render): ``z_rms``,
    ``resolved_fraction`` (cells beyond the Sidak threshold) and ``global_z`` -- a photograph
    that diffracted would differ from this geometric render by that much. ``meaningful``: the
    test passes, so the render's agreement also vouches for the real (diffracting) hardware.
    Returns the report and the per-cell z map (NaN outside the tested cells).
    """
    test = metrics.cell_z_test(wave, predicted, variance, mask, dof=dof, exact_tolerance=EXACT_TOLERANCE)
    z = test.z[~np.isnan(test.z)]
    wave_report = metrics.report(wave, reference, mask)
    geometric_psnr = metrics.psnr_db(predicted, reference, mask)
    return ({"wave": wave_report, "geometric_psnr_db": geometric_psnr,
             "gap_db": geometric_psnr - wave_report["psnr_db"],
             "wave_vs_geometric_psnr_db": metrics.psnr_db(wave, predicted, mask),
             "z_rms": float(np.sqrt(np.mean(z ** 2))), "global_z": test.global_z,
             "resolved_fraction": test.failing_fraction, "meaningful": test.passed,
             "cells": int(mask.sum()), "tested": test.cells}, test.z)


def _contrasts(image: np.ndarray, mask: np.ndarray) -> dict:
    """RMS contrast and the RMS contrast per octave band (:func:`vcsim.images.metrics.band_contrast`)."""
    return {"rms_contrast": metrics.rms_contrast(image, mask),
            "band_contrast": metrics.band_contrast(image, mask).tolist()}


Z_HISTOGRAM_LIMIT = 8.0
Z_HISTOGRAM_BINS = 64


def z_histogram(z: np.ndarray, mask: np.ndarray, limit: float = Z_HISTOGRAM_LIMIT,
                bins: int = Z_HISTOGRAM_BINS) -> dict:
    """Histogram of the tested cells' z on [-limit, limit] (cells beyond it counted apart)."""
    values = z[mask]
    counts, edges = np.histogram(values, bins=bins, range=(-limit, limit))
    return {"edges": edges.tolist(), "counts": counts.tolist(), "below": int(np.sum(values < -limit)),
            "above": int(np.sum(values > limit))}


def software_versions() -> dict:
    """Versions of vcsim, Mitsuba, Dr.Jit, NumPy and Python."""
    import platform

    import drjit
    import mitsuba
    return {"vcsim": __version__, "mitsuba": mitsuba.__version__, "drjit": drjit.__version__,
            "numpy": np.__version__, "python": platform.python_version()}


def git_commit(folder: Path | None = None) -> dict | None:
    """``{"commit", "dirty"}`` of the git work tree holding ``folder`` (default: vcsim's own
    package folder), or None when it is not in one (an installed package) or git is missing."""
    folder = Path(folder or Path(__file__).parent)

    def git(*args):
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()
    try:
        if git("rev-parse", "--is-inside-work-tree") != "true":
            return None
        return {"commit": git("rev-parse", "HEAD"),
                "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}
    except (OSError, subprocess.SubprocessError):
        return None


def run_validation(source, target: np.ndarray, *, model=None, estimator: str = "holes", samples: int | None = None,
                   seed: int = 0, bias: float = 0.0, variant: str | None = None, film_px_per_cell: int = 3,
                   progress: bool = True, passes: int = PASSES) -> dict:
    """Solve, render the three cases, predict them; return images and metrics (see module doc).

    ``source`` is the hardware that is rendered; ``model`` (default: the same) is what the analytic
    side believes, for the solve and the predictions: e.g. the seed's air-gap model of an
    acrylic spacer. ``samples`` (default :data:`DEFAULT_SAMPLES` of the estimator) are split
    over ``passes`` independent passes. Every case also gets its photograph (``*_photo``: the film
    estimator's film, or with hole sampling the display area's photograph binned from the same
    rays), its per-cell z map (``*_z``, NaN outside the judged cells) and FLIP error map against
    the reference (``*_flip``). The run goes in phases -- solve, render, judge -- and
    :func:`write_validation` writes it.

    Parameters
    ----------
    source : Hardware or DisplayConfig
        The rendered hardware and eye (:func:`vcsim.hardware.build_hardware`).
    target : (h, w[, 3]) array
        Light-field-resolution target, linear radiance in [0, 1].
    model : Hardware or DisplayConfig, optional
        What the analytic side believes (same panel and light-field grid).
    estimator, samples, passes, seed, variant, film_px_per_cell : the render (hole sampling or film).
    bias : float
        Bias b of Eq. 7.4 for the solve.

    Returns
    -------
    dict
        ``{"images", "metrics", "judged"}`` (``judged``: the interior cells); ``metrics`` per case:
        rendered / predicted reports, agreement and noise floor, the per-cell Z-test
        (:func:`vcsim.images.metrics.cell_z_test`), histogram, convergence, centre/edge agreement.

    References
    ----------
    Huang, thesis Eq. 7.4 (the solve), ch. 7 (the prototype the renders model).
    """
    started = time.perf_counter()
    hardware = build_hardware(source)
    believed = hardware if model is None else build_hardware(model)
    check_render(hardware.cfg, estimator=estimator, samples=samples, passes=passes,
                 film_px_per_cell=film_px_per_cell, holes_film=True)        # refused now, not after the solve
    cfg, model_cfg = hardware.cfg, believed.cfg
    if (model_cfg.panel, model_cfg.lightfield_width, model_cfg.lightfield_height) != (
            cfg.panel, cfg.lightfield_width, cfg.lightfield_height):
        raise VcsimError("the model and the rendered hardware must share the panel and the light-field grid")
    target = colour_target(model_cfg, target)
    # ---- solve: Eq. 7.4 with the model as given (a wave model solves a wave-aware pattern) ----
    operators = Predictions.of(believed)
    result = solve(operators.solve, target, bias=bias, progress=progress)
    shown = uncorrected_pattern(target, cfg.mask.pixels_per_pinhole)
    cases = {"conventional": (shown, True, target), "uncorrected": (shown, False, target),
             "prefiltered": (result.pattern, False, result.goal)}
    # ---- render: the three photographs of the real hardware ----
    samples = DEFAULT_SAMPLES[estimator] if samples is None else samples
    photos = {name: render_perceived(hardware, pattern, estimator=estimator, samples=samples, passes=passes,
                                     seed=seed * len(CASES) + offset, conventional=conventional,
                                     film_px_per_cell=film_px_per_cell, variant=variant, progress=progress,
                                     holes_film=True)
              for offset, (name, (pattern, conventional, _)) in enumerate(cases.items())}
    # ---- judge: each photograph against its prediction ----
    images, summary = {"target": target, "pattern": result.pattern}, {}
    for name, (pattern, conventional, reference) in cases.items():
        images_, summary[name] = judge_case(name, photos[name], pattern, reference, operators, conventional,
                                            hardware, estimator)
        images.update(images_)
    photo = photos["prefiltered"]
    summary.update(_provenance(hardware, believed, operators, photo, estimator, seed, bias, result))
    summary["seconds"] = time.perf_counter() - started
    return {"images": images, "metrics": summary, "judged": operators.judged}


@dataclass
class Predictions:
    """The analytic side of a validation, built once from the believed hardware: the solve's
    operator (the model as given), the geometric predictions of the light-field and the
    conventional display (Mitsuba is geometric, and so is what it is checked against), their wave
    counterparts (None where the wave model does not apply, ``wave_refused`` saying why), and the
    judged cells."""

    solve: object
    lightfield: object
    conventional: object
    waves: dict | None
    wave_refused: str | None
    judged: np.ndarray
    wave_judged: np.ndarray | None

    @classmethod
    def of(cls, believed: Hardware) -> Predictions:
        geometric = believed.with_optics("none")
        lightfield = projection_for(geometric)
        solving = lightfield if believed is geometric else projection_for(believed)
        refused = wave_model_refusal(believed.cfg)
        waves = None if refused else {
            False: solving if believed.optics == "wave" else projection_for(believed.with_optics("wave")),
            True: projection_for(geometric.conventional().with_optics("wave"))}
        judged = judged_cells(lightfield)
        return cls(solving, lightfield, projection_for(geometric.conventional()), waves, refused, judged,
                   None if waves is None else judged & judged_cells(waves[False]))


def judge_case(name: str, photo, pattern: np.ndarray, reference: np.ndarray, operators: Predictions,
               conventional: bool, hardware: Hardware, estimator: str) -> tuple[dict, dict]:
    """One case's images and metrics: the photograph's perceived image against the prediction
    (per-cell Z-test, agreement, noise floor, contrasts, FLIP, convergence, across the field) and,
    where the wave model applies, the wave prediction's difference from the geometric one."""
    cfg, mask = hardware.cfg, operators.judged
    ppd = metrics.pixels_per_degree(cfg.pinhole_pitch_mm, cfg.eye.distance_mm)
    predicted = (operators.conventional if conventional else operators.lightfield).apply(pattern).astype(np.float64)
    rendered = photo.perceived
    test = metrics.cell_z_test(rendered, predicted, photo.variance, mask, dof=photo.passes - 1,
                               exact_tolerance=EXACT_TOLERANCE)
    tested = metrics.channel_mask(mask, test.z.shape) & ~np.isnan(test.z)
    flip_rendered = metrics.flip_error_map(np.clip(rendered, 0, 1), reference, mask, ppd)
    flip_predicted = metrics.flip_error_map(np.clip(predicted, 0, 1), reference, mask, ppd)
    images = {f"{name}_photo": photo.film, f"{name}_rendered": rendered, f"{name}_predicted": predicted,
              f"{name}_variance": photo.variance, f"{name}_z": test.z, f"{name}_flip": flip_rendered}
    mse = float(np.mean((rendered[mask] - predicted[mask]) ** 2))
    noise = float(np.mean(photo.variance[mask]))
    out = {
        "rendered": {**metrics.report(rendered, reference, mask), **_contrasts(rendered, mask),
                     "flip_error": float(np.nanmean(flip_rendered)),
                     # what an infinitely sampled render would score: the render's noise taken out
                     "psnr_db_noise_removed": metrics.db_of_mse(max(
                         float(np.mean((rendered[mask] - reference[mask]) ** 2)) - noise, 1e-30))},
        "predicted": {**metrics.report(predicted, reference, mask), **_contrasts(predicted, mask),
                      "flip_error": float(np.nanmean(flip_predicted))},
        "reference": {"contrast": metrics.michelson_contrast(reference, mask), **_contrasts(reference, mask)},
        "agreement_psnr_db": metrics.psnr_db(rendered, predicted, mask),
        "noise_floor_psnr_db": metrics.noise_floor_psnr_db(photo.variance, mask),
        "model_error_rms": math.sqrt(max(0.0, mse - noise)),
        "z_test": {**test.summary(), "sidak_level": test.level, "z_threshold": test.z_threshold,
                   "dof": test.dof, "untested": test.untested, "max_abs_z": float(np.max(np.abs(test.z[tested]))),
                   "z_std": float(np.std(test.z[tested]))},
        "z_histogram": z_histogram(test.z, tested),
        "convergence": convergence(photo.pass_estimates, predicted, mask, photo.spp // photo.passes),
        "photo": {"source": "film" if estimator == "film" else "hole sampling",
                  "shape": list(photo.film.shape), "exposure": exposure(cfg, conventional)},
        "field": metrics.field_agreement(rendered, predicted, photo.variance, mask, hardware.eccentricity_deg()),
        "render_seconds": photo.seconds,
    }
    if operators.waves is not None:
        wave = operators.waves[conventional].apply(pattern).astype(np.float64)
        out["diffraction"], wave_z = diffraction_gap(wave, predicted, reference, photo.variance,
                                                     operators.wave_judged, photo.passes - 1)
        images.update({f"{name}_wave": wave, f"{name}_wave_z": wave_z})
    return images, out


def _provenance(hardware: Hardware, believed: Hardware, operators: Predictions, photo, estimator: str, seed: int,
                bias: float, result) -> dict:
    """What a run was: the configs, the render's settings, the solve, the geometry, the versions."""
    cfg, model = hardware.cfg, believed.cfg
    ppd = metrics.pixels_per_degree(cfg.pinhole_pitch_mm, cfg.eye.distance_mm)
    out = {"cases": list(CASES), "config": cfg.name, "model": model.to_dict(), "hardware": cfg.to_dict(),
           "estimator": estimator, ("rays_per_cell" if estimator == "holes" else "spp"): photo.spp,
           "passes": photo.passes, "seed": seed, "bias": bias, "variant": photo.variant,
           "judged_cells": int(operators.judged.sum()), "flip_ppd": ppd,
           "band_edges_cycles_per_cell": list(metrics.OCTAVE_EDGES),
           "band_edges_cycles_per_degree": [f * ppd for f in metrics.OCTAVE_EDGES],
           "solve": {"iterations": result.iterations, "seconds": result.seconds},
           "geometry": geometry_report(cfg), "flags": regime_flags(cfg)}
    if operators.wave_refused:
        out["diffraction_not_modelled"] = operators.wave_refused
    if model.to_dict() != cfg.to_dict():
        out["model_geometry"] = geometry_report(model)
    out["versions"] = software_versions()
    commit = git_commit()
    if commit is not None:
        out["git"] = commit
    return out


def write_validation(folder: Path, cfg: DisplayConfig, run: dict) -> dict:
    """Write a validation run: EXR + PNG of every image, the report's charts, ``metrics.json`` and
    ``report.html``.

    Parameters
    ----------
    folder : Path
        An existing folder; the CLI's is staged (:meth:`vcsim.util.outputs.Outputs.folder`), which
        puts all of it in place at once, or none.
    cfg : DisplayConfig
        The rendered hardware's configuration.
    run : dict
        :func:`run_validation`'s result.

    Returns
    -------
    dict
        The metrics as written. PNGs: target, pattern, rendered and predicted perceived images
        (sRGB-encoded) and the photographs (scaled by 1 / exposure, so white is white); z, FLIP
        and variance maps are EXR only, and shown as charts in the report.
    """
    from vcsim.validate.report import write_report
    started = time.perf_counter()
    folder = Path(folder)
    metrics_data = run["metrics"]
    for name, image in run["images"].items():
        write_exr(folder / f"{name}.exr", image)
        if name.endswith("_photo"):
            exposure_ = metrics_data[name.removesuffix("_photo")]["photo"]["exposure"]
            write_png(folder / f"{name}.png", image / exposure_)
        elif not name.endswith(("_variance", "_z", "_flip")):
            write_png(folder / f"{name}.png", image)
    write_report(folder, cfg, run)
    metrics_data = {**metrics_data, "report_seconds": time.perf_counter() - started}
    (folder / "metrics.json").write_text(json_text(metrics_data) + "\n")
    return metrics_data


def write_validation_junit(path: Path, cfg: DisplayConfig, metrics_data: dict) -> None:
    """JUnit XML of a validation run at ``path``: one test case per validated image
    (:func:`vcsim.validate.junit.validation_cases`)."""
    from vcsim.validate.junit import validation_cases, write_junit
    write_junit(path, f"vcsim validate {cfg.name or 'display'}", validation_cases(metrics_data),
                properties=_junit_properties(metrics_data))


def _junit_properties(m: dict) -> dict:
    props = {"config": m["config"], "estimator": m["estimator"], "samples": m.get("rays_per_cell", m.get("spp")),
             "passes": m["passes"], "seed": m["seed"], "variant": m["variant"], "vcsim": m["versions"]["vcsim"],
             "mitsuba": m["versions"]["mitsuba"], "drjit": m["versions"]["drjit"]}
    if "git" in m:
        props["git_commit"] = m["git"]["commit"]
    return props
