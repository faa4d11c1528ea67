"""The validation half's commands: ``scene``, ``render``, ``validate``, ``regress``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vcsim.cli.arguments import (
    add_config,
    add_estimator,
    add_force,
    add_passes,
    add_render_options,
    add_variant,
    config_of,
    count,
    number,
    outputs_of,
    print_flags,
    print_notes,
    read_pattern,
    read_target,
    seed,
)
from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.util.outputs import REFERENCES, Outputs, json_text


def cmd_scene(args) -> None:
    from vcsim.render.scene import check_film_sensor, scene_outputs, write_scene
    cfg = config_of(args)
    check_film_sensor(cfg)
    files = scene_outputs(args.output, cfg, with_texture=bool(args.texture_from), conventional=args.conventional)
    with outputs_of(args) as out:
        staged = [out.file(path, kind) for path, kind in files]
        pattern = read_pattern(args.texture_from, cfg) if args.texture_from else None
        write_scene(staged[0], cfg, pattern=pattern, conventional=args.conventional,
                    film_px_per_cell=args.film_px_per_cell, spp=args.spp)
    print(f"wrote {', '.join(str(path) for path, _ in files)}")


def solve_through_the_photograph(args) -> None:
    """``vcsim solve --method photograph``: the loop, then both patterns judged by one independent photograph."""
    from vcsim.images.io import write_exr
    from vcsim.render.loop import check_loop, solve_through_photograph
    cfg = config_of(args)
    target = read_target(args.target, cfg, args.resize)
    init = read_pattern(args.init, cfg) if args.init else None
    check_loop(cfg, target, iterations=args.iterations, budget_s=args.budget, init=init)
    with outputs_of(args) as out:
        pattern_path = out.file(args.out, "exr")
        perceived_path = args.perceived and out.file(args.perceived, "exr")
        result = solve_through_photograph(cfg, target, init=init, bias=args.bias, iterations=args.iterations,
                                          budget_s=args.budget, progress=True)
        write_exr(pattern_path, result.pattern)
        if perceived_path:
            write_exr(perceived_path, result.perceived)
    report = {"method": "photograph", "iterations": result.iterations, "seconds": result.seconds,
              "started_from": "--init " + args.init if args.init else "the fast light-field solve",
              "start_below_model_optimum_db": result.gap_db, **result.judged}
    if args.json:
        print(json_text(report))
        return
    judge = result.judged["loop"]
    print(f"photograph loop: {result.iterations} iterations in {result.seconds:.1f} s, started from "
          f"{report['started_from']} ({result.gap_db:.2f} dB below the analytic model's optimum)")
    print(f"judged by an independent photograph (hole sampling, {judge['rays_per_cell']} rays per cell, seed "
          f"{judge['seed']}; noise floor {judge['noise_floor_db']:.2f} dB):")
    for name in ("start", "loop"):
        j = result.judged[name]
        print(f"  {name:<6} PSNR {j['psnr_db']:6.2f} dB  SSIM {j['ssim']:.3f}  contrast {j['contrast']:.3f}")
    print(f"wrote {args.out}" + (f", {args.perceived}" if args.perceived else ""))


def cmd_render(args) -> None:
    from vcsim.images.io import write_exr
    from vcsim.render import render_perceived
    with outputs_of(args) as out:
        staged = [out.file(args.output, "exr")]           # checked before the other names are derived from it
        stem = Path(args.output).with_suffix("")
        perceived_path = args.perceived or f"{stem}.perceived.exr"
        variance_path = args.variance or f"{stem}.variance.exr"
        staged += [out.file(path, "exr") for path in (perceived_path, variance_path)]
        cfg = config_of(args)
        pattern = read_pattern(args.pattern, cfg)
        photo = render_perceived(cfg, pattern, estimator=args.estimator, samples=args.samples, seed=args.seed,
                                 passes=args.passes, conventional=args.conventional,
                                 film_px_per_cell=args.film_px_per_cell, variant=args.variant, holes_film=True)
        for path, image in zip(staged, (photo.film, photo.perceived, photo.variance)):
            write_exr(path, image)
    noise = float(np.sqrt(np.median(photo.variance)))
    unit = "rays per cell (hole sampling)" if args.estimator == "holes" else "spp"
    print(f"rendered {photo.film.shape[1]}x{photo.film.shape[0]} at {photo.spp} {unit} in {photo.seconds:.1f} s "
          f"({photo.variant}); median cell noise {noise:.4f}")
    print(f"wrote {args.output}, {perceived_path}, {variance_path}")


def cmd_validate(args) -> None:
    from vcsim.validate import run_validation, write_validation, write_validation_junit
    from vcsim.validate.report import format_validation
    with outputs_of(args) as out:
        folder = out.folder(args.out)
        junit = args.junit and out.file(args.junit, "junit")
        cfg = config_of(args)
        target = read_target(args.target, cfg, args.resize)
        model = load_config(args.config, args.set + args.model_set) if args.model_set else None
        run = run_validation(cfg, target, model=model, estimator=args.estimator, samples=args.samples,
                             seed=args.seed, bias=args.bias, variant=args.variant,
                             film_px_per_cell=args.film_px_per_cell)
        written = write_validation(folder, cfg, run)
        if junit:
            write_validation_junit(junit, cfg, written)
    m = run["metrics"]
    print(format_validation(cfg, m))
    print_flags(m)
    print(f"wrote {args.out}/ (report.html, metrics.json, EXR + PNG images)"
          + (f" and {args.junit}" if args.junit else ""))
    print_notes(out)


def parse_render(sub) -> None:
    p = sub.add_parser("scene", help="Mitsuba 3 XML scene of the display and eye")
    add_config(p)
    p.add_argument("-o", "--output", required=True, help="scene file (.xml)")
    p.add_argument("--texture-from", metavar="PATTERN",
                   help="also write the panel texture of this pattern beside the scene, as the scene's "
                        "default $pattern (with panel.subpixels = rgb-stripes it is 3x wide)")
    p.add_argument("--spp", type=count, default=64, help="default samples per pixel (its $spp)")
    p.add_argument("--conventional", action="store_true", help="a conventional display: no mask, no spacer")
    p.add_argument("--film-px-per-cell", type=count, default=3, help="film pixels per light-field cell")
    add_force(p)
    p.set_defaults(func=cmd_scene)

    p = sub.add_parser("render", help="Mitsuba photograph of a pattern + the perceived image it shows")
    add_config(p)
    p.add_argument("pattern", help="panel pattern, EXR (linear) or PNG (sRGB)")
    p.add_argument("-o", "--output", required=True, help="photograph (film), EXR")
    p.add_argument("--perceived", help="perceived image, EXR (default OUTPUT.perceived.exr)")
    p.add_argument("--variance", help="per-cell variance of the perceived image, EXR (default OUTPUT.variance.exr)")
    add_passes(p)
    p.add_argument("--conventional", action="store_true", help="a conventional display: no mask, no spacer")
    add_estimator(p, "film")
    add_render_options(p)
    add_force(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("validate", help="the main job: solve, render, compare with the analytic model")
    add_config(p, optional=True)
    p.add_argument("--target", default="camera", help="target image or built-in name (default camera)")
    p.add_argument("--resize", action="store_true", help="resample the target to the light-field size")
    p.add_argument("--bias", type=number, default=0.0, help="bias b of Eq. 7.4 (default 0)")
    p.add_argument("--out", default="vcsim-validation", help="output folder (default vcsim-validation)")
    p.add_argument("--model-set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override for the analytic model only (solve + predictions), not the rendered "
                        "hardware, e.g. --set spacer.index=1.49 --model-set spacer.index=1.0: the seed's air-gap model")
    add_estimator(p, "holes")
    p.add_argument("--junit", metavar="FILE", help="also write JUnit XML (one test case per image) here")
    add_render_options(p)
    add_force(p)
    p.set_defaults(func=cmd_validate)


def cmd_regress(args) -> None:
    from vcsim.validate import regress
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
        print(regress.format_proofs({name: regress.prove(name, refs, seeds=args.prove, variant=args.variant)
                                     for name in names}))
        return
    with outputs_of(args, protected=[refs]) as out:
        diagnostics = out.into_folder(args.out, regress.diagnostic_files(names), force=True)
        junit = args.junit and out.file(args.junit, "junit")
        results = regress.run_regression(refs, diagnostics, seed=args.seed, names=names, variant=args.variant)
        if junit:
            regress.write_regression_junit(junit, results, seed=args.seed, refs=refs, diagnostics=Path(args.out))
    print(regress.format_results(results, Path(args.out)))
    failed = [name for name, r in results.items() if not r["passed"]]
    if failed:
        raise VcsimError(f"image regression failed: {', '.join(failed)} (image, reference, error, p-value EXRs "
                         f"under {args.out}/)")


def parse_regress(sub) -> None:
    p = sub.add_parser("regress", help="CI image regression against validation/refs (Z-test, Sidak)")
    p.add_argument("cases", nargs="*", help="cases to run (default all)")
    p.add_argument("--update", action="store_true", help="re-render the references (slow: 64 renders per case)")
    p.add_argument("--refs", default=str(REFERENCES), help=f"reference folder (default {REFERENCES})")
    p.add_argument("--out", default="regression-failures",
                   help="where failing cases' EXRs go (a new folder, or one vcsim wrote; nothing is deleted)")
    p.add_argument("--junit", metavar="FILE", help="also write JUnit XML (one test case per case) here")
    p.add_argument("--seed", type=seed, default=0, help="render seed of the test renders")
    p.add_argument("--prove", type=count, nargs="?", const=20, default=None, metavar="SEEDS",
                   help="show the test's calm (passes on SEEDS seeds, default 20) and power (fails on a "
                        "one-cell mask shift and on +-1%% exposure) instead of testing")
    add_variant(p)
    p.add_argument("--force", action="store_true", help="replace vcsim's own earlier --junit file")
    p.set_defaults(func=cmd_regress)
