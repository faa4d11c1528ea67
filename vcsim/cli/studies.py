"""The studies: ``figure`` (the thesis' figures) and ``bench`` (speed claims, side by side)."""

from __future__ import annotations

from pathlib import Path

from vcsim.cli.arguments import (
    add_config,
    add_force,
    add_json,
    add_passes,
    add_render_options,
    add_set,
    add_variant,
    count,
    outputs_of,
    seed,
    size_or_full,
)
from vcsim.config import PRESETS
from vcsim.util.outputs import json_text


def cmd_figure(args) -> None:
    from vcsim.figures import FIGURE_OUTPUTS, check_figure_options, figure_names, make_figure
    names = figure_names(args.name)
    check_figure_options(names, config=args.config, overrides=args.set, scheduler=args.scheduler, quick=args.quick)
    made = []
    with outputs_of(args) as out:           # all figures or none: a failure on the last leaves no figure
        folder = out.into_folder(args.out, [f"{name}.{ext}" for name in names for ext in FIGURE_OUTPUTS])
        for name in names:
            summary = make_figure(name, folder, config=args.config, overrides=args.set, scheduler=args.scheduler,
                                  quick=args.quick)
            flags = summary.get("flags", [])
            made.append(f"wrote {args.out}/{name}.png, {name}.csv, {name}.json"
                        + (f"  [{'; '.join(flags)}]" if flags else ""))
    print("\n".join(made))


def parse_figure(sub) -> None:
    from vcsim.figures import FIGURES
    p = sub.add_parser("figure", help="reproduce a thesis figure: PNG + CSV + JSON")
    p.add_argument("name", help=f"all, {', '.join(FIGURES)}")
    p.add_argument("--out", default="figures", help="output folder (default figures)")
    p.add_argument("--config", default=None, help="TOML file or preset (default: the figure's preset)")
    add_set(p)
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (default: a local cluster; 'inline': no Dask)")
    p.add_argument("--quick", action="store_true", help="fewer, smaller solves (for tests and previews)")
    add_force(p)
    p.set_defaults(func=cmd_figure)


def cmd_bench_solve(args) -> None:
    from vcsim.bench.solve import bench_solve, format_table, peak_memory_gb
    rows = bench_solve(args.config, args.set, sizes=args.sizes, target=args.target,
                       repeats=args.repeats, progress=not args.json, pipelines=args.pipelines)
    peak = f"peak memory of this run: {peak_memory_gb():.2f} GB"
    print(json_text(rows) if args.json else f"{format_table(rows)}\n{peak}")


def cmd_bench_operator(args) -> None:
    from vcsim.bench.operator import bench_operator, format_operator_table
    rows = bench_operator(args.configs, args.set, repeats=args.repeats)
    print(json_text(rows) if args.json else format_operator_table(rows))


def _bench_into_folder(args, outputs, run, write, table) -> None:
    """A bench that writes ``outputs`` (chart, CSV, JSON) into ``--out`` and prints a table."""
    with outputs_of(args) as out:
        folder = out.into_folder(args.out, outputs)
        result = run()
        write(folder, result)
    if args.json:
        print(json_text(result))
    else:
        print(table(result))
        print(f"wrote {', '.join(str(Path(args.out) / name) for name in outputs)}")


def cmd_bench_render(args) -> None:
    from vcsim.bench import render as bench
    _bench_into_folder(args, bench.RENDER_OUTPUTS, lambda: bench.bench_render(
        args.config, args.set, quick=args.quick, seed=args.seed, passes=args.passes,
        film_px_per_cell=args.film_px_per_cell, film_probe_spp=args.film_probe_spp, variant=args.variant,
        progress=not args.json), bench.write_bench_render, bench.format_render_table)


def cmd_bench_eye(args) -> None:
    from vcsim.bench import eye as bench
    _bench_into_folder(args, bench.EYE_OUTPUTS, lambda: bench.bench_eye(
        args.config, args.set, repeats=args.repeats, seed=args.seed, variant=args.variant,
        progress=not args.json), bench.write_bench_eye, bench.format_eye_table)


def parse_bench(sub) -> None:
    p = sub.add_parser("bench", help="side-by-side benchmarks")
    bench = p.add_subparsers(dest="what", required=True)
    b = bench.add_parser("solve", help="seed ray-sampled P + L-BFGS-B vs analytic P + L-BFGS-B vs fast")
    add_config(b, optional=True)
    b.add_argument("--sizes", type=size_or_full, nargs="+", default=[64, 128, 256],
                   help="pinholes per side of square crops, or full: the config's own panel")
    b.add_argument("--pipelines", nargs="+", default=None,
                   help="which to time (default all: seed analytic_lbfgsb fast fast_to_seed_psnr, and fast_llvm / "
                        "fast_cuda where that Dr.Jit backend is available)")
    b.add_argument("--target", default="camera", help="built-in target (default camera)")
    b.add_argument("--repeats", type=count, default=3, help="timed repeats of the fast pipelines (median)")
    add_json(b, "rows")
    b.set_defaults(func=cmd_bench_solve)

    b = bench.add_parser("operator", help="build/apply/adjoint of the analytic P vs plain SciPy")
    b.add_argument("configs", nargs="*", default=list(PRESETS), help="configs or presets (default both presets)")
    add_set(b)
    b.add_argument("--repeats", type=count, default=7, help="timed repeats (median)")
    add_json(b, "rows")
    b.set_defaults(func=cmd_bench_operator)

    b = bench.add_parser("render", help="render noise vs samples/seconds (path tracing vs hole sampling) and "
                                        "the analytic model variants' errors vs a high-sample render")
    b.add_argument("config", nargs="?", default=None,
                   help=f"TOML file or preset ({', '.join(PRESETS)}); default: a 320x240-pixel (64x48-pinhole) crop "
                        "of ipod-touch4 with the acrylic spacer; a named config is benched as given")
    add_set(b)
    b.add_argument("--out", default="bench-render", help="output folder (default bench-render)")
    b.add_argument("--quick", action="store_true",
                   help="a 20x16-pinhole crop and few sample counts, no full-size renders (~20 s; for tests)")
    add_passes(b)
    b.add_argument("--film-probe-spp", type=count, default=512,
                   help="most spp of the full-size photograph timed for the 2%% aim; more needed: scaled "
                        "linearly (default 512)")
    add_render_options(b)
    add_json(b, "the result")
    add_force(b)
    b.set_defaults(func=cmd_bench_render)

    b = bench.add_parser("eye", help="per eye model: build and solve time, rays per cell for 1%% noise, "
                                     "the (reduced) model's error against an exact-eye render")
    add_config(b, optional=True)
    b.add_argument("--out", default="bench-eye", help="output folder (default bench-eye)")
    b.add_argument("--repeats", type=count, default=3, help="timed repeats of build and solve (median)")
    b.add_argument("--seed", type=seed, default=0, help="render seed (default 0)")
    add_variant(b)
    add_json(b, "the result")
    add_force(b)
    b.set_defaults(func=cmd_bench_eye)
