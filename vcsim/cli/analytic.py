"""The analytic half's commands: ``info``, ``config``, ``eye``, ``psf``, ``forward``, ``solve``,
``demo``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vcsim.cli.arguments import (
    add_config,
    add_force,
    add_json,
    config_of,
    count,
    number,
    outputs_of,
    print_flags,
    print_notes,
    read_pattern,
    read_target,
    wavelength,
)
from vcsim.errors import VcsimError
from vcsim.util.outputs import json_text


def cmd_info(args) -> None:
    from vcsim.optics import geometry_report
    cfg = config_of(args)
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
    cfg = config_of(args)
    text = cfg.to_toml()
    if not args.output:
        print(text, end="")
        return
    with outputs_of(args) as out:
        out.file(args.output, "toml").write_text(marked("toml", text))
    print(f"wrote {args.output}")


def parse_info(sub) -> None:
    p = sub.add_parser("info", help="display geometry: views in pupil, blur, bandwidths")
    add_config(p)
    add_json(p, "the geometry")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("config", help="print (or write) a resolved configuration as TOML")
    add_config(p)
    p.add_argument("-o", "--output", help="write to this TOML file instead of printing")
    add_force(p)
    p.set_defaults(func=cmd_config)


def cmd_eye(args) -> None:
    from vcsim.reports.eye import eye_summary, format_eye_summary
    cfg = config_of(args)
    summary = eye_summary(cfg, args.wavelength_nm, args.field_deg)
    if args.json:
        print(json_text(summary))
        return
    print(format_eye_summary(summary, cfg.name or args.config))


def cmd_psf(args) -> None:
    from vcsim.reports.eye import write_psf
    with outputs_of(args) as out:
        folder = out.folder(args.out)
        s = write_psf(config_of(args), folder, args.wavelength_nm)
    print(f"{s['eye']['model']} eye at {s['eye']['wavelength_nm']:g} nm: Strehl {s['strehl']:.4g}; "
          f"EE50 radius {s['ee50_radius_mm']['geometric']:.4g} mm (geometric) / "
          f"{s['ee50_radius_mm']['fourier']:.4g} mm (Fourier); Airy first zero {s['airy_first_zero_mm']:.4g} mm")
    print(f"wrote {args.out}/ (psf_geometric.exr, psf_fourier.exr, PNGs, psf.png, psf.json)")


def parse_eye(sub) -> None:
    p = sub.add_parser("eye", help="the eye model: focus, power, refraction, Zernike wavefront")
    add_config(p)
    p.add_argument("--wavelength-nm", type=wavelength, default=None, help="another wavelength (default the eye's)")
    p.add_argument("--field-deg", type=float, nargs=2, metavar=("X", "Y"), default=None,
                   help="the display point at these field angles from the eye's axis (degrees; default 0 0, or "
                        "the mean of a measured eye.field table that does not surround the axis)")
    add_json(p, "the eye")
    p.set_defaults(func=cmd_eye)
    p = sub.add_parser("psf", help="the eye's geometric and Fourier-optics PSFs (EXR + PNG + JSON)")
    add_config(p)
    p.add_argument("--wavelength-nm", type=wavelength, default=None, help="another wavelength (default the eye's)")
    p.add_argument("--out", default="vcsim-psf", help="output folder (default vcsim-psf)")
    add_force(p)
    p.set_defaults(func=cmd_psf)


def cmd_forward(args) -> None:
    from vcsim.images.io import write_exr, write_png
    from vcsim.projection import LightFieldProjection
    with outputs_of(args) as out:
        exr, png = out.file(args.out, "exr"), args.png and out.file(args.png, "png")
        cfg = config_of(args)
        pattern = read_pattern(args.pattern, cfg)
        perceived = LightFieldProjection(cfg).apply(pattern).astype(np.float64)
        write_exr(exr, perceived)
        if png:
            write_png(png, perceived)
    print(f"wrote {args.out} ({perceived.shape[1]}x{perceived.shape[0]})" + (f" and {args.png}" if args.png else ""))


def cmd_solve(args) -> None:
    from vcsim.images.io import write_exr
    from vcsim.solvers.backends import backend_for
    from vcsim.solvers.methods import format_outcome, solve_method
    args.backend = backend_for(args.method, args.backend)     # one line, before anything is read or written
    if args.method == "photograph":
        from vcsim.cli.photographs import solve_through_the_photograph
        return solve_through_the_photograph(args)
    for option in ("init", "budget"):
        if getattr(args, option) is not None:
            raise VcsimError(f"--{option} applies to --method photograph, not {args.method}")
    with outputs_of(args) as out:
        pattern_path = out.file(args.out, "exr")          # checked before the layers' names are derived from it
        perceived_path = args.perceived and out.file(args.perceived, "exr")
        stem = Path(args.out).with_suffix("")
        layer_paths = [f"{stem}.layer{i + 1}.exr" for i in range(args.layers)] if args.method == "multilayer" else []
        layer_files = [out.file(path, "exr") for path in layer_paths]
        cfg = config_of(args)
        target = read_target(args.target, cfg, args.resize)
        outcome = solve_method(cfg, target, args.method, bias=args.bias, layers=args.layers, virtual=args.virtual,
                               partition=args.partition, threshold=args.threshold, snr=args.snr,
                               iterations=args.iterations, negative_light=args.negative_light, progress=True,
                               backend=args.backend)
        for path, layer in zip(layer_files, outcome.layers):
            write_exr(path, layer)
        write_exr(pattern_path, outcome.pattern)
        if perceived_path:
            write_exr(perceived_path, outcome.perceived)
    report = outcome.report
    if args.json:
        print(json_text(report))
        return
    print(format_outcome(outcome))
    print_flags(report)
    extra = f" (sum of the layers) and {', '.join(layer_paths)}" if layer_paths else ""
    print(f"wrote {args.out}{extra}")


def parse_solve(sub) -> None:
    from vcsim.images.targets import TARGETS
    from vcsim.solvers.methods import SOLVE_METHODS
    p = sub.add_parser("forward", help="perceived image of a panel pattern (analytic model)")
    add_config(p)
    p.add_argument("pattern", help="panel pattern, EXR (linear) or PNG (sRGB), k h x k w")
    p.add_argument("--out", required=True, help="perceived image, EXR")
    p.add_argument("--png", help="also write an sRGB PNG here")
    add_force(p)
    p.set_defaults(func=cmd_forward)

    p = sub.add_parser("solve", help="light-field prefilter: the pattern that looks like TARGET")
    add_config(p)
    p.add_argument("target", help="target image (EXR/PNG at the light-field resolution) or a built-in "
                                  f"name: {', '.join(TARGETS)}")
    p.add_argument("--out", required=True, help="panel pattern, EXR")
    p.add_argument("--perceived", help="also write the predicted perceived image (EXR)")
    p.add_argument("--bias", type=number, default=0.0, help="bias b of Eq. 7.4 (default 0)")
    p.add_argument("--method", default="fast", choices=(*SOLVE_METHODS, "photograph"),
                   help="fast, lbfgsb: light-field prefilter (panel pattern; default fast); inverse, wiener, "
                        "richardson-lucy, gradient-prior: single-layer prefilter for a conventional display "
                        "(an image at the light-field resolution); multilayer: layer images; predistortion: "
                        "ray-traced light-field panel pattern (Pamplona et al. 2012); photograph: refined through "
                        "the Mitsuba photograph by Dr.Jit's gradients (docs/solvers.md)")
    p.add_argument("--negative-light", action="store_true",
                   help="single-layer/multilayer: skip the min-max normalisation (Eq. 4.5) to show ringing")
    p.add_argument("--threshold", type=number, default=0.05,
                   help="inverse filter / multilayer: floor on |MTF| (Eq. 4.2; default 0.05)")
    p.add_argument("--snr", type=number, default=100.0, help="Wiener signal-to-noise ratio (Eq. 4.4; default 100)")
    p.add_argument("--iterations", type=count, default=None,
                   help="Richardson-Lucy / gradient-prior iterations (default 30); photograph: loop iterations "
                        "(default 40, or as many as --budget allows)")
    p.add_argument("--init", help="photograph: the panel pattern (EXR/PNG) the loop starts from (default the fast "
                                  "light-field solve)")
    p.add_argument("--budget", type=number, default=None, help="photograph: stop the loop after this many seconds")
    p.add_argument("--backend", default=None, help="fast: where the iterations run, numpy, numba (compiled per-axis "
                                                    "products on the CPU), llvm (Dr.Jit on the CPU) or cuda (Dr.Jit "
                                                    "on an NVIDIA GPU); default cuda where a GPU is present, else "
                                                    "numba where the operator factorises, else numpy "
                                                    "(docs/solvers.md)")
    p.add_argument("--layers", type=count, default=2, help="multilayer: number of layers (default 2)")
    p.add_argument("--virtual", action="store_true",
                   help="multilayer: virtual layers synthesised by the light-field display (thesis 6.1.3)")
    p.add_argument("--partition", default="winner-take-all", choices=["winner-take-all", "fractional"],
                   help="multilayer frequency partition (Eq. 5.11 or 5.14-5.15; default winner-take-all)")
    p.add_argument("--resize", action="store_true", help="resample the target to the light-field size")
    add_json(p)
    add_force(p)
    p.set_defaults(func=cmd_solve)


def cmd_demo(args) -> None:
    from vcsim.reports.demo import write_demo
    with outputs_of(args) as out:
        folder = out.folder(args.out)
        summary = write_demo(config_of(args), args.target, folder, bias=args.bias)
    for key in ("prefiltered", "uncorrected"):
        row = summary[key]
        print(f"{key:<12} PSNR {row['psnr_db']:6.2f} dB  contrast {row['contrast']:.3f}  SSIM {row['ssim']:.3f}")
    print(f"wrote {args.out}/ (pattern.exr, perceived.exr, side_by_side.png, metrics.json)")
    print_notes(out)


def parse_demo(sub) -> None:
    p = sub.add_parser("demo", help="solve a preset for a built-in target; write images + metrics")
    add_config(p, optional=True)
    p.add_argument("--target", default="camera", help="built-in target (default camera)")
    p.add_argument("--bias", type=number, default=0.0, help="bias b of Eq. 7.4")
    p.add_argument("--out", default="vcsim-demo", help="output folder (default vcsim-demo)")
    add_force(p)
    p.set_defaults(func=cmd_demo)
