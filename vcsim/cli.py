"""The ``vcsim`` command line: parse, call the library, print.

Every error is one line on stderr, ``vcsim: error: ...``, with exit status 2; every output is
claimed (:mod:`vcsim.util.outputs`) before any work starts.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from pathlib import Path

import numpy as np

from vcsim import __version__
from vcsim.config import PRESETS, VISIBLE_NM, DisplayConfig, load_config
from vcsim.errors import VcsimError, one_line
from vcsim.util.outputs import Outputs, json_text, public_path, terminate_on_sigterm

REFS = Path("validation/refs")     # the regression references: never an output folder


class _Parser(argparse.ArgumentParser):
    """argparse with vcsim's one-line errors (argparse prints usage and a second line)."""

    def error(self, message: str):
        command = self.prog.removeprefix("vcsim").strip()
        self.exit(2, f"vcsim: error: {command + ': ' if command else ''}{message}\n")


# ---- argument types: each refuses bad values in one line -------------------------------------

def _count(text: str) -> int:
    """A whole number >= 1 (samples, passes, repeats, sizes)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


SEED_MAX = 2**32 - 1


def _seed(text: str) -> int:
    """A render seed: Mitsuba takes an unsigned 32-bit integer."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in 0..{SEED_MAX}, got {text!r}") from None
    if not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in 0..{SEED_MAX}, got {value}")
    return value


def _number(text: str) -> float:
    """A finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


# ---- shared helpers --------------------------------------------------------------------------

def _config(args) -> DisplayConfig:
    return load_config(args.config, args.set)


_INPUT_OPTIONS = ("config", "configs", "pattern", "target", "texture_from")


def _outputs(args, protected=(REFS,)) -> Outputs:
    """This command's outputs, checked against its inputs (never replaced) and the references."""
    inputs = []
    for name in _INPUT_OPTIONS:
        value = getattr(args, name, None)
        inputs += value if isinstance(value, list) else [value]
    return Outputs(force=getattr(args, "force", False), inputs=[v for v in inputs if v is not None],
                   protected=protected)


def _print_notes(out: Outputs) -> None:
    for note in out.notes:
        print(f"note: {note}")


def _add_config(parser: argparse.ArgumentParser, optional: bool = False) -> None:
    help_text = f"TOML file or preset ({', '.join(PRESETS)})"
    if optional:
        parser.add_argument("config", nargs="?", default="ipod-touch4", help=help_text + "; default ipod-touch4")
    else:
        parser.add_argument("config", help=help_text)
    _add_set(parser)


def _add_set(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one config value (repeatable), e.g. --set spacer.index=1.49")


def _add_force(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--force", action="store_true", help="replace vcsim's own earlier output")


def _add_json(parser: argparse.ArgumentParser, what: str = "the report") -> None:
    parser.add_argument("--json", action="store_true", help=f"print {what} as JSON")


def _print_flags(report: dict) -> None:
    for flag in report.get("flags", []):
        print(f"flag: {flag}")


def _read_pattern(path, cfg: DisplayConfig) -> np.ndarray:
    from vcsim.images.io import check_radiance, read_image
    pattern = read_image(path)
    want = (cfg.panel.height_px, cfg.panel.width_px)
    if pattern.shape[:2] != want:
        raise VcsimError(f"pattern {path} is {pattern.shape[1]}x{pattern.shape[0]} but the panel is "
                         f"{want[1]}x{want[0]}")
    return check_radiance(pattern, f"pattern {path}")


def _read_target(spec: str, cfg: DisplayConfig, resize: bool) -> np.ndarray:
    from vcsim.images.targets import read_target
    return read_target(spec, cfg.lightfield_width, cfg.lightfield_height, resize=resize)


# ---- info / config ---------------------------------------------------------------------------

def cmd_info(args) -> None:
    from vcsim.optics import geometry_report
    cfg = _config(args)
    report = geometry_report(cfg)
    if args.json:
        print(json_text(report))
        return
    print(f"# {cfg.name or args.config}")
    width = max(map(len, report))
    for key, value in report.items():
        print(f"{key:<{width}}  {value:.6g}" if isinstance(value, float) else f"{key:<{width}}  {value}")


def cmd_config(args) -> None:
    from vcsim.util.outputs import marked
    cfg = _config(args)
    text = cfg.to_toml()
    if not args.output:
        print(text, end="")
        return
    with _outputs(args) as out:
        out.file(args.output, "toml").write_text(marked("toml", text))
    print(f"wrote {args.output}")


def _parse_info(sub) -> None:
    p = sub.add_parser("info", help="display geometry: views in pupil, blur, bandwidths")
    _add_config(p)
    _add_json(p, "the geometry")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("config", help="print (or write) a resolved configuration as TOML")
    _add_config(p)
    p.add_argument("-o", "--output", help="write to this TOML file instead of printing")
    _add_force(p)
    p.set_defaults(func=cmd_config)


# ---- eye / psf -------------------------------------------------------------------------------

def _wavelength(text: str) -> float:
    """A visible wavelength in nm (the eye models' range)."""
    value = _number(text)
    lo, hi = VISIBLE_NM
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"a wavelength must be in {lo:g}-{hi:g} nm (visible), got {value:.12g}")
    return value


def cmd_eye(args) -> None:
    from vcsim.reports.eye import eye_summary
    cfg = _config(args)
    summary = eye_summary(cfg, args.wavelength_nm)
    if args.json:
        print(json_text(summary))
        return
    r = summary["refraction"]
    acc = summary["accommodation_d"]
    print(f"# {cfg.name or args.config}: {summary['model']} eye at {summary['wavelength_nm']:g} nm, "
          f"{summary['pupil_mm']:g} mm entrance pupil, display at {summary['distance_mm']:g} mm")
    accommodation = f"   (accommodation {acc:.4g} D)" if acc is not None else ""
    print(f"focus_mm         {summary['focus_mm']:.6g}{accommodation}")
    print(f"power_d          {summary['power_d']:.6g}")
    print(f"refraction       M {r['M']:+.3f} D, J0 {r['J0']:+.3f} D, J45 {r['J45']:+.3f} D = "
          f"{r['sphere_d']:+.2f} / {r['cylinder_d']:+.2f} x {r['axis_deg']:.0f}")
    print(f"rms_hoa_um       {summary['rms_hoa_um']:.4g}")
    terms = ", ".join(f"c{j}={c:+.4g}" for j, c in enumerate(summary["zernike_um"]) if abs(c) > 1e-9)
    print(f"zernike_um (OSA) {terms or 'none'}")
    if "note" in summary:
        print(f"note: {summary['note']}")


def cmd_psf(args) -> None:
    from vcsim.reports.eye import write_psf
    with _outputs(args) as out:
        folder = out.folder(args.out)
        s = write_psf(_config(args), folder, args.wavelength_nm)
    print(f"{s['eye']['model']} eye at {s['eye']['wavelength_nm']:g} nm: Strehl {s['strehl']:.4g}; "
          f"EE50 radius {s['ee50_radius_mm']['geometric']:.4g} mm (geometric) / "
          f"{s['ee50_radius_mm']['fourier']:.4g} mm (Fourier); Airy first zero {s['airy_first_zero_mm']:.4g} mm")
    print(f"wrote {args.out}/ (psf_geometric.exr, psf_fourier.exr, PNGs, psf.png, psf.json)")


def _parse_eye(sub) -> None:
    p = sub.add_parser("eye", help="the eye model: focus, power, refraction, Zernike wavefront")
    _add_config(p)
    p.add_argument("--wavelength-nm", type=_wavelength, default=None, help="another wavelength (default the eye's)")
    _add_json(p, "the eye")
    p.set_defaults(func=cmd_eye)
    p = sub.add_parser("psf", help="the eye's geometric and Fourier-optics PSFs (EXR + PNG + JSON)")
    _add_config(p)
    p.add_argument("--wavelength-nm", type=_wavelength, default=None, help="another wavelength (default the eye's)")
    p.add_argument("--out", default="vcsim-psf", help="output folder (default vcsim-psf)")
    _add_force(p)
    p.set_defaults(func=cmd_psf)


# ---- forward / solve -------------------------------------------------------------------------

def cmd_forward(args) -> None:
    from vcsim.images.io import write_exr, write_png
    from vcsim.projection import LightFieldProjection
    with _outputs(args) as out:
        exr, png = out.file(args.out, "exr"), args.png and out.file(args.png, "png")
        cfg = _config(args)
        pattern = _read_pattern(args.pattern, cfg)
        perceived = LightFieldProjection(cfg).apply(pattern).astype(np.float64)
        write_exr(exr, perceived)
        if png:
            write_png(png, perceived)
    print(f"wrote {args.out} ({perceived.shape[1]}x{perceived.shape[0]})" + (f" and {args.png}" if args.png else ""))


def cmd_solve(args) -> None:
    from vcsim.images.io import write_exr
    from vcsim.solvers.methods import solve_method
    stem = Path(args.out).with_suffix("")
    layer_paths = [f"{stem}.layer{i + 1}.exr" for i in range(args.layers)] if args.method == "multilayer" else []
    with _outputs(args) as out:
        pattern_path = out.file(args.out, "exr")
        perceived_path = args.perceived and out.file(args.perceived, "exr")
        layer_files = [out.file(path, "exr") for path in layer_paths]
        cfg = _config(args)
        target = _read_target(args.target, cfg, args.resize)
        outcome = solve_method(cfg, target, args.method, bias=args.bias, layers=args.layers, virtual=args.virtual,
                               partition=args.partition, threshold=args.threshold, snr=args.snr,
                               iterations=args.iterations, negative_light=args.negative_light, progress=True)
        for path, layer in zip(layer_files, outcome.layers):
            write_exr(path, layer)
        write_exr(pattern_path, outcome.pattern)
        if perceived_path:
            write_exr(perceived_path, outcome.perceived)
    report = outcome.report
    if args.json:
        print(json_text(report))
        return
    print(f"pattern for the {outcome.display}")
    print(f"{'':<14}{'objective':>12}{'PSNR dB':>10}{'contrast':>10}{'SSIM':>8}{'iters':>7}{'s':>8}")
    label = {"fast": "prefiltered", "lbfgsb": "prefiltered", "predistortion": "predistorted"}.get(args.method,
                                                                                                 args.method)
    for name, row in ((label, report), ("uncorrected", report["uncorrected"])):
        print(f"{name[:14]:<14}{row['objective']:>12.4e}{row['psnr_db']:>10.2f}{row['contrast']:>10.3f}"
              f"{row['ssim']:>8.3f}{row['iterations']:>7d}{row['seconds']:>8.2f}")
    if "diffraction" in report:
        d = report["diffraction"]
        print(f"diffraction: a geometric prefilter, {d['psnr_db_geometric_self']:.2f} dB by its own model, shows "
              f"{d['psnr_db_geometric_judged_wave']:.2f} dB through the diffracting holes; this wave-aware one "
              f"{d['psnr_db_wave_aware']:.2f} dB ({d['won_back_db']:+.2f} dB of the {d['lost_db']:.2f} dB lost "
              "won back)")
    _print_flags(report)
    extra = f" (sum of the layers) and {', '.join(layer_paths)}" if layer_paths else ""
    print(f"wrote {args.out}{extra}")


def _parse_solve(sub) -> None:
    from vcsim.images.targets import TARGETS
    from vcsim.solvers.methods import SOLVE_METHODS
    p = sub.add_parser("forward", help="perceived image of a panel pattern (analytic model)")
    _add_config(p)
    p.add_argument("pattern", help="panel pattern, EXR (linear) or PNG (sRGB), k h x k w")
    p.add_argument("--out", required=True, help="perceived image, EXR")
    p.add_argument("--png", help="also write an sRGB PNG here")
    _add_force(p)
    p.set_defaults(func=cmd_forward)

    p = sub.add_parser("solve", help="light-field prefilter: the pattern that looks like TARGET")
    _add_config(p)
    p.add_argument("target", help="target image (EXR/PNG at the light-field resolution) or a built-in "
                                  f"name: {', '.join(TARGETS)}")
    p.add_argument("--out", required=True, help="panel pattern, EXR")
    p.add_argument("--perceived", help="also write the predicted perceived image (EXR)")
    p.add_argument("--bias", type=_number, default=0.0, help="bias b of Eq. 7.4 (default 0)")
    p.add_argument("--method", default="fast", choices=SOLVE_METHODS,
                   help="fast, lbfgsb: light-field prefilter (panel pattern; default fast); inverse, wiener, "
                        "richardson-lucy, gradient-prior: single-layer prefilter for a conventional display "
                        "(an image at the light-field resolution); multilayer: layer images; predistortion: "
                        "ray-traced light-field panel pattern (Pamplona et al. 2012)")
    p.add_argument("--negative-light", action="store_true",
                   help="single-layer/multilayer: skip the min-max normalisation (Eq. 4.5) to show ringing")
    p.add_argument("--threshold", type=_number, default=0.05,
                   help="inverse filter / multilayer: floor on |MTF| (Eq. 4.2; default 0.05)")
    p.add_argument("--snr", type=_number, default=100.0, help="Wiener signal-to-noise ratio (Eq. 4.4; default 100)")
    p.add_argument("--iterations", type=_count, default=None,
                   help="Richardson-Lucy / gradient-prior iterations (default 30)")
    p.add_argument("--layers", type=_count, default=2, help="multilayer: number of layers (default 2)")
    p.add_argument("--virtual", action="store_true",
                   help="multilayer: virtual layers synthesised by the light-field display (thesis 6.1.3)")
    p.add_argument("--partition", default="winner-take-all", choices=["winner-take-all", "fractional"],
                   help="multilayer frequency partition (Eq. 5.11 or 5.14-5.15; default winner-take-all)")
    p.add_argument("--resize", action="store_true", help="resample the target to the light-field size")
    _add_json(p)
    _add_force(p)
    p.set_defaults(func=cmd_solve)


# ---- demo (the analytic-only quick look) -----------------------------------------------------

def cmd_demo(args) -> None:
    from vcsim.reports.demo import write_demo
    with _outputs(args) as out:
        folder = out.folder(args.out)
        summary = write_demo(_config(args), args.target, folder, bias=args.bias)
    for key in ("prefiltered", "uncorrected"):
        row = summary[key]
        print(f"{key:<12} PSNR {row['psnr_db']:6.2f} dB  contrast {row['contrast']:.3f}  SSIM {row['ssim']:.3f}")
    print(f"wrote {args.out}/ (pattern.exr, perceived.exr, side_by_side.png, metrics.json)")
    _print_notes(out)


def _parse_demo(sub) -> None:
    p = sub.add_parser("demo", help="solve a preset for a built-in target; write images + metrics")
    _add_config(p, optional=True)
    p.add_argument("--target", default="camera", help="built-in target (default camera)")
    p.add_argument("--bias", type=_number, default=0.0, help="bias b of Eq. 7.4")
    p.add_argument("--out", default="vcsim-demo", help="output folder (default vcsim-demo)")
    _add_force(p)
    p.set_defaults(func=cmd_demo)


# ---- Mitsuba: scene / render / validate ------------------------------------------------------

def _variant(text: str) -> str:
    """A Mitsuba variant vcsim renders with (:data:`vcsim.render.VARIANTS`)."""
    from vcsim.render import VARIANTS
    if text not in VARIANTS:
        raise argparse.ArgumentTypeError(f"unknown Mitsuba variant {text!r} (known: {', '.join(VARIANTS)})")
    return text


def _add_variant(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--variant", type=_variant, default=None,
                        help="Mitsuba variant: llvm_ad_rgb (CPU default), cuda_ad_rgb (GPU default), scalar_rgb")


def _add_render_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=_seed, default=0, help="render seed (default 0); same seed, same image")
    _add_variant(parser)
    parser.add_argument("--film-px-per-cell", type=_count, default=3,
                        help="film pixels per light-field cell on the display plane (default 3)")


def _add_passes(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--passes", type=_count, default=8,
                        help="independent passes per render, for the variance (default 8, at least 2)")


def cmd_scene(args) -> None:
    from vcsim.render.scene import scene_outputs, write_scene
    cfg = _config(args)
    files = scene_outputs(args.output, cfg, with_texture=bool(args.texture_from), conventional=args.conventional)
    with _outputs(args) as out:
        staged = [out.file(path, kind) for path, kind in files]
        pattern = _read_pattern(args.texture_from, cfg) if args.texture_from else None
        write_scene(staged[0], cfg, pattern=pattern, conventional=args.conventional,
                    film_px_per_cell=args.film_px_per_cell, spp=args.spp)
    print(f"wrote {', '.join(str(path) for path, _ in files)}")


def cmd_render(args) -> None:
    from vcsim.images.io import write_exr
    from vcsim.render.photo import render_photograph
    stem = Path(args.output).with_suffix("")
    perceived_path = args.perceived or f"{stem}.perceived.exr"
    variance_path = args.variance or f"{stem}.variance.exr"
    with _outputs(args) as out:
        staged = [out.file(path, "exr") for path in (args.output, perceived_path, variance_path)]
        cfg = _config(args)
        pattern = _read_pattern(args.pattern, cfg)
        photo = render_photograph(cfg, pattern, spp=args.spp, seed=args.seed, passes=args.passes,
                                  conventional=args.conventional, film_px_per_cell=args.film_px_per_cell,
                                  variant=args.variant)
        for path, image in zip(staged, (photo.film, photo.perceived, photo.variance)):
            write_exr(path, image)
    noise = float(np.sqrt(np.median(photo.variance)))
    print(f"rendered {photo.film.shape[1]}x{photo.film.shape[0]} at {photo.spp} spp in {photo.seconds:.1f} s "
          f"({photo.variant}); median cell noise {noise:.4f}")
    print(f"wrote {args.output}, {perceived_path}, {variance_path}")


def cmd_validate(args) -> None:
    from vcsim.validate import CASES, run_validation, write_validation, write_validation_junit
    with _outputs(args) as out:
        folder = out.folder(args.out)
        junit = args.junit and out.file(args.junit, "junit")
        cfg = _config(args)
        target = _read_target(args.target, cfg, args.resize)
        model = load_config(args.config, args.set + args.model_set) if args.model_set else None
        run = run_validation(cfg, target, model=model, estimator=args.estimator, samples=args.samples,
                             seed=args.seed, bias=args.bias, variant=args.variant,
                             film_px_per_cell=args.film_px_per_cell)
        written = write_validation(folder, cfg, run)
        if junit:
            write_validation_junit(junit, cfg, written)
    m = run["metrics"]
    print(f"{'':<14}{'rendered PSNR/SSIM':>20}{'predicted PSNR/SSIM':>21}{'agreement dB':>14}{'noise floor':>12}"
          f"{'beyond Sidak':>14}  verdict")
    for name in CASES:
        r, p, z = m[name]["rendered"], m[name]["predicted"], m[name]["z_test"]
        print(f"{name:<14}{r['psnr_db']:>12.2f}{r['ssim']:>8.3f}{p['psnr_db']:>13.2f}{p['ssim']:>8.3f}"
              f"{m[name]['agreement_psnr_db']:>14.2f}{m[name]['noise_floor_psnr_db']:>12.2f}"
              f"{100 * z['failing_fraction']:>13.2f}%  {'agrees within the noise' if z['passed'] else 'DISAGREES'}")
    print(f"diffraction (the renders and predictions above are geometric; the wave model at "
          f"{cfg.eye.wavelength_nm:g} nm):")
    for name in CASES:
        d = m[name]["diffraction"]
        print(f"  {name:<14}PSNR {d['geometric_psnr_db']:.2f} dB geometric, {d['wave']['psnr_db']:.2f} dB wave "
              f"({-d['gap_db']:+.2f} dB); the two {d['z_rms']:.2f} render s.e. apart (RMS): "
              + ("within the render's noise, its agreement holds for the diffracting hardware" if d["meaningful"]
                 else f"{100 * d['resolved_fraction']:.1f}% of cells beyond the noise, the agreement does not "
                      "carry over to the diffracting hardware"))
    field = m["prefiltered"]["field"]
    if cfg.eye.model == "schematic" and field["edges"]["cells"] and field["centre"]["cells"]:
        c, e = field["centre"], field["edges"]
        print(f"reduced (isoplanatic) eye model vs the exact-eye render, prefiltered: agreement "
              f"{c['agreement_psnr_db']:.2f} dB at the centre (noise floor {c['noise_floor_psnr_db']:.2f}), "
              f"{e['agreement_psnr_db']:.2f} dB at the edges (noise floor {e['noise_floor_psnr_db']:.2f})")
    _print_flags(m)
    print(f"wrote {args.out}/ (report.html, metrics.json, EXR + PNG images)"
          + (f" and {args.junit}" if args.junit else ""))
    _print_notes(out)


def _parse_render(sub) -> None:
    p = sub.add_parser("scene", help="Mitsuba 3 XML scene of the display and eye")
    _add_config(p)
    p.add_argument("-o", "--output", required=True, help="scene file (.xml)")
    p.add_argument("--texture-from", metavar="PATTERN",
                   help="also write the panel texture of this pattern beside the scene, as the scene's "
                        "default $pattern (with panel.subpixels = rgb-stripes it is 3x wide)")
    p.add_argument("--spp", type=_count, default=64, help="default samples per pixel (its $spp)")
    p.add_argument("--conventional", action="store_true", help="a conventional display: no mask, no spacer")
    p.add_argument("--film-px-per-cell", type=_count, default=3, help="film pixels per light-field cell")
    _add_force(p)
    p.set_defaults(func=cmd_scene)

    p = sub.add_parser("render", help="Mitsuba photograph of a pattern + the perceived image it shows")
    _add_config(p)
    p.add_argument("pattern", help="panel pattern, EXR (linear) or PNG (sRGB)")
    p.add_argument("-o", "--output", required=True, help="photograph (film), EXR")
    p.add_argument("--perceived", help="perceived image, EXR (default OUTPUT.perceived.exr)")
    p.add_argument("--variance", help="per-cell variance of the perceived image, EXR (default OUTPUT.variance.exr)")
    _add_passes(p)
    p.add_argument("--conventional", action="store_true", help="a conventional display: no mask, no spacer")
    p.add_argument("--spp", type=_count, default=256, help="samples per film pixel (default 256)")
    _add_render_options(p)
    _add_force(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("validate", help="the main job: solve, render, compare with the analytic model")
    _add_config(p, optional=True)
    p.add_argument("--target", default="camera", help="target image or built-in name (default camera)")
    p.add_argument("--resize", action="store_true", help="resample the target to the light-field size")
    p.add_argument("--bias", type=_number, default=0.0, help="bias b of Eq. 7.4 (default 0)")
    p.add_argument("--out", default="vcsim-validation", help="output folder (default vcsim-validation)")
    p.add_argument("--model-set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override for the analytic model only (solve + predictions), not the rendered "
                        "hardware, e.g. --set spacer.index=1.49 --model-set spacer.index=1.0: the seed's air-gap model")
    p.add_argument("--estimator", default="holes", choices=["holes", "film"],
                   help="holes: trace only rays through pinholes (default); film: path-traced photographs")
    p.add_argument("--samples", "--spp", type=_count, default=None,
                   help="rays per cell (holes, default 1024) or samples per film pixel (film, default 256)")
    p.add_argument("--junit", metavar="FILE", help="also write JUnit XML (one test case per image) here")
    _add_render_options(p)
    _add_force(p)
    p.set_defaults(func=cmd_validate)


# ---- regress ---------------------------------------------------------------------------------

def cmd_regress(args) -> None:
    from vcsim import regress
    refs = Path(args.refs)
    names = regress.case_names(args.cases)
    if args.update:
        if args.prove or args.junit:
            other = "--prove" if args.prove else "--junit"
            raise VcsimError(f"--update re-renders the references; it takes no {other}")
        with Outputs() as out:             # the one writer of references; claimed before the renders
            folders = {name: out.references(refs / name, regress.REFERENCE_FILES) for name in names}
            regress.update_references(refs, folders, variant=args.variant)
        for name in names:
            print(f"updated {refs / name}")
        return
    regress.check_references(refs, names)
    if args.prove:
        print(f"{'case':<28}{'calm (seeds pass)':>18}{'worst failing':>14}{'max |z|':>9}"
              f"{'shift: failing / z':>20}{'+1% z':>8}{'-1% z':>8}  verdict")
        for name in names:
            r = regress.prove(name, refs, seeds=args.prove, variant=args.variant)
            s, e = r["mask_shift"], r["exposure"]
            print(f"{name:<28}{r['calm_passed']:>11}/{r['seeds']:<6}{r['calm_worst_failing_fraction']:>14.4f}"
                  f"{r['calm_max_abs_global_z']:>9.2f}{s['failing_fraction']:>12.3f} / {s['global_z']:<5.1f}"
                  f"{e['+1%']['global_z']:>8.1f}{e['-1%']['global_z']:>8.1f}  {r['verdict']}")
        return
    with _outputs(args, protected=[refs]) as out:
        diagnostics = out.into_folder(args.out, regress.diagnostic_files(names), force=True)
        junit = args.junit and out.file(args.junit, "junit")
        results = regress.run_regression(refs, diagnostics, seed=args.seed, names=names, variant=args.variant)
        if junit:
            regress.write_regression_junit(junit, results, seed=args.seed, refs=refs, diagnostics=Path(args.out))
    print(f"{'case':<28}{'result':>8}{'failing cells':>15}{'global z':>10}{'s':>7}")
    for name, r in results.items():
        print(f"{name:<28}{'pass' if r['passed'] else 'FAIL':>8}{r['failing_fraction']:>15.4f}{r['global_z']:>10.2f}"
              f"{r['seconds']:>7.1f}" + (f"  -> {Path(args.out) / r['diagnostics']}/" if "diagnostics" in r else ""))
    failed = [name for name, r in results.items() if not r["passed"]]
    if failed:
        raise VcsimError(f"image regression failed: {', '.join(failed)} (image, reference, error, p-value EXRs "
                         f"under {args.out}/)")


def _parse_regress(sub) -> None:
    p = sub.add_parser("regress", help="CI image regression against validation/refs (Z-test, Sidak)")
    p.add_argument("cases", nargs="*", help="cases to run (default all)")
    p.add_argument("--update", action="store_true", help="re-render the references (slow: 64 renders per case)")
    p.add_argument("--refs", default=str(REFS), help=f"reference folder (default {REFS})")
    p.add_argument("--out", default="regression-failures",
                   help="where failing cases' EXRs go (a new folder, or one vcsim wrote; nothing is deleted)")
    p.add_argument("--junit", metavar="FILE", help="also write JUnit XML (one test case per case) here")
    p.add_argument("--seed", type=_seed, default=0, help="render seed of the test renders")
    p.add_argument("--prove", type=_count, nargs="?", const=20, default=None, metavar="SEEDS",
                   help="show the test's calm (passes on SEEDS seeds, default 20) and power (fails on a "
                        "one-cell mask shift and on +-1%% exposure) instead of testing")
    _add_variant(p)
    p.add_argument("--force", action="store_true", help="replace vcsim's own earlier --junit file")
    p.set_defaults(func=cmd_regress)


# ---- figures ---------------------------------------------------------------------------------

def cmd_figure(args) -> None:
    from vcsim.figures import FIGURE_OUTPUTS, check_figure_options, figure_names, make_figure
    names = figure_names(args.name)
    check_figure_options(names, config=args.config, overrides=args.set, scheduler=args.scheduler, quick=args.quick)
    made = []
    with _outputs(args) as out:           # all figures or none: a failure on the last leaves no figure
        folder = out.into_folder(args.out, [f"{name}.{ext}" for name in names for ext in FIGURE_OUTPUTS])
        for name in names:
            summary = make_figure(name, folder, config=args.config, overrides=args.set, scheduler=args.scheduler,
                                  quick=args.quick)
            flags = summary.get("flags", [])
            made.append(f"wrote {args.out}/{name}.png, {name}.csv, {name}.json"
                        + (f"  [{'; '.join(flags)}]" if flags else ""))
    print("\n".join(made))


def _parse_figure(sub) -> None:
    from vcsim.figures import FIGURES
    p = sub.add_parser("figure", help="reproduce a thesis figure: PNG + CSV + JSON")
    p.add_argument("name", help=f"all, {', '.join(FIGURES)}")
    p.add_argument("--out", default="figures", help="output folder (default figures)")
    p.add_argument("--config", default=None, help="TOML file or preset (default: the figure's preset)")
    _add_set(p)
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (default: a local cluster; 'inline': no Dask)")
    p.add_argument("--quick", action="store_true", help="fewer, smaller solves (for tests and previews)")
    _add_force(p)
    p.set_defaults(func=cmd_figure)


# ---- bench -----------------------------------------------------------------------------------

def cmd_bench_solve(args) -> None:
    from vcsim import bench
    rows = bench.bench_solve(args.config, args.set, sizes=args.sizes, target=args.target,
                             repeats=args.repeats, progress=not args.json)
    print(json_text(rows) if args.json else bench.format_table(rows))


def cmd_bench_operator(args) -> None:
    from vcsim import bench
    rows = bench.bench_operator(args.configs, args.set, repeats=args.repeats)
    print(json_text(rows) if args.json else bench.format_operator_table(rows))


def _bench_into_folder(args, outputs, run, write, table) -> None:
    """A bench that writes ``outputs`` (chart, CSV, JSON) into ``--out`` and prints a table."""
    with _outputs(args) as out:
        folder = out.into_folder(args.out, outputs)
        result = run()
        write(folder, result)
    if args.json:
        print(json_text(result))
    else:
        print(table(result))
        print(f"wrote {', '.join(str(Path(args.out) / name) for name in outputs)}")


def cmd_bench_render(args) -> None:
    from vcsim import bench
    _bench_into_folder(args, bench.RENDER_OUTPUTS, lambda: bench.bench_render(
        args.config, args.set, quick=args.quick, seed=args.seed, passes=args.passes,
        film_px_per_cell=args.film_px_per_cell, film_probe_spp=args.film_probe_spp, variant=args.variant,
        progress=not args.json), bench.write_bench_render, bench.format_render_table)


def cmd_bench_eye(args) -> None:
    from vcsim import bench
    _bench_into_folder(args, bench.EYE_OUTPUTS, lambda: bench.bench_eye(
        args.config, args.set, repeats=args.repeats, seed=args.seed, variant=args.variant,
        progress=not args.json), bench.write_bench_eye, bench.format_eye_table)


def _parse_bench(sub) -> None:
    p = sub.add_parser("bench", help="side-by-side benchmarks")
    bench = p.add_subparsers(dest="what", required=True)
    b = bench.add_parser("solve", help="seed ray-sampled P + L-BFGS-B vs analytic P + L-BFGS-B vs fast")
    _add_config(b, optional=True)
    b.add_argument("--sizes", type=_count, nargs="+", default=[64, 128, 256], help="pinholes per side")
    b.add_argument("--target", default="camera", help="built-in target (default camera)")
    b.add_argument("--repeats", type=_count, default=3, help="timed repeats of the fast pipelines (median)")
    _add_json(b, "rows")
    b.set_defaults(func=cmd_bench_solve)

    b = bench.add_parser("operator", help="build/apply/adjoint of the analytic P vs plain SciPy")
    b.add_argument("configs", nargs="*", default=list(PRESETS), help="configs or presets (default both presets)")
    _add_set(b)
    b.add_argument("--repeats", type=_count, default=7, help="timed repeats (median)")
    _add_json(b, "rows")
    b.set_defaults(func=cmd_bench_operator)

    b = bench.add_parser("render", help="render noise vs samples/seconds (path tracing vs hole sampling) and "
                                        "the analytic model variants' errors vs a high-sample render")
    b.add_argument("config", nargs="?", default=None,
                   help=f"TOML file or preset ({', '.join(PRESETS)}); default: a 320x240-pixel (64x48-pinhole) crop "
                        "of ipod-touch4 with the acrylic spacer; a named config is benched as given")
    _add_set(b)
    b.add_argument("--out", default="bench-render", help="output folder (default bench-render)")
    b.add_argument("--quick", action="store_true",
                   help="a 20x16-pinhole crop and few sample counts, no full-size renders (~20 s; for tests)")
    _add_passes(b)
    b.add_argument("--film-probe-spp", type=_count, default=512,
                   help="most spp of the full-size photograph timed for the 2%% aim; more needed: scaled "
                        "linearly (default 512)")
    _add_render_options(b)
    _add_json(b, "the result")
    _add_force(b)
    b.set_defaults(func=cmd_bench_render)

    b = bench.add_parser("eye", help="per eye model: build and solve time, rays per cell for 1%% noise, "
                                     "the (reduced) model's error against an exact-eye render")
    _add_config(b, optional=True)
    b.add_argument("--out", default="bench-eye", help="output folder (default bench-eye)")
    b.add_argument("--repeats", type=_count, default=3, help="timed repeats of build and solve (median)")
    b.add_argument("--seed", type=_seed, default=0, help="render seed (default 0)")
    _add_variant(b)
    _add_json(b, "the result")
    _add_force(b)
    b.set_defaults(func=cmd_bench_eye)


# ---- parser and entry point ------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vcsim", description="Simulate and check vision-correcting light-field displays "
                                               "(Huang et al. 2014).")
    parser.add_argument("--version", action="version", version=f"vcsim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_parse_info, _parse_eye, _parse_solve, _parse_demo, _parse_render, _parse_regress, _parse_figure,
                _parse_bench):
        add(sub)
    return parser


INTERNAL_ERROR = 70        # EX_SOFTWARE: a bug in vcsim, not bad input


def _os_error(exc: OSError) -> str:
    """One line for a failed file operation, naming the file as the user did (not its staging copy)."""
    verb = "write" if exc.errno in _WRITE_ERRNOS else "access"
    where = public_path(str(exc.filename)) if exc.filename else "a file (the operating system did not say which)"
    return f"cannot {verb} {where}: {exc.strerror or one_line(exc)}"


_WRITE_ERRNOS = {28, 30, 122}     # ENOSPC, EROFS, EDQUOT


def _run(argv) -> int:
    try:
        os.getcwd()
    except OSError:
        print("vcsim: error: the current directory no longer exists (deleted or moved); cd into an existing "
              "folder", file=sys.stderr)
        return 2
    try:
        args = build_parser().parse_args(argv)
        args.func(args)
    except VcsimError as exc:
        print(f"vcsim: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"vcsim: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print("vcsim: error: out of memory (the job is larger than this machine; shrink the panel, the pupil "
              "or the samples)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vcsim: interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:          # argparse's refusals, --help, --version, SIGTERM
        return exc.code if isinstance(exc.code, int) else 2
    except Exception as exc:           # noqa: BLE001 -- a bug: one line, not a traceback (VCSIM_DEBUG=1 shows it)
        if os.environ.get("VCSIM_DEBUG"):
            raise
        print(f"vcsim: internal error: {type(exc).__name__}: {one_line(exc)} (a bug in vcsim; rerun with "
              "VCSIM_DEBUG=1 for the traceback)", file=sys.stderr)
        return INTERNAL_ERROR
    return 0


def _interrupt_once(signum, frame):
    """Ctrl-C: stop the work; a second Ctrl-C while vcsim cleans up (closing Dask's workers,
    removing its staging folders) is ignored, so the clean-up finishes and the line is one."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def main(argv=None) -> int:
    """Run one command line; returns the exit status (0, 2 for bad input, 130 interrupted, 70 a bug).

    Python warnings (NumPy's ``RuntimeWarning``, ...) never add lines before an error: a failed
    command prints its one error line only; a successful one prints each distinct warning once,
    as one ``vcsim: warning:`` line.
    """
    terminate_on_sigterm()
    previous = signal.signal(signal.SIGINT, _interrupt_once)
    try:
        with warnings.catch_warnings(record=True) as caught:
            status = _run(argv)
    finally:
        signal.signal(signal.SIGINT, previous)
    if status == 0:
        for text in dict.fromkeys(f"{w.category.__name__}: {one_line(w.message)}" for w in caught):
            print(f"vcsim: warning: {text}", file=sys.stderr)
    return status


if __name__ == "__main__":
    sys.exit(main())
