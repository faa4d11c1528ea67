"""``vcsim bench solve``: the seed pipeline and ours, timed side by side in one run.

Pipelines, at each size on the same display (default the ``ipod-touch4`` preset, resized):

* ``seed``: P by ray sampling at the seed's density (7800 rays per perceived cell) + L-BFGS-B;
* ``analytic_lbfgsb``: the analytic P (explicit float64 sparse matrix) + L-BFGS-B;
* ``fast``: the analytic P + the fast solver (its own stopping rule);
* ``fast_to_seed_psnr``: the same, stopped as soon as it reaches the seed pipeline's PSNR (the
  seed's noisy ray-sampled P converges to a worse pattern, so this is the equal-PSNR timing);
* ``fast_numba``: the fast solver on the compiled per-axis products (:mod:`vcsim.solvers.compiled`),
  the build being the per-axis terms and their taps alone (``explicit=False``: no explicit matrix);
* ``fast_llvm``, ``fast_cuda``: the fast solver's iterations on Dr.Jit arrays
  (:mod:`vcsim.solvers.backends`), the build including P and P^T's conversion; listed by default
  where the backend is available (``fast_numba`` too).

A size is a square crop of that many pinholes per side, or ``full``: the config's own panel (the
4K and 8K panels: ``--set panel.width_px=3840 --set panel.height_px=2160 --sizes full``).

Every pattern is judged by the analytic model (the contract): ``psnr_db`` is the PSNR of its
perceived image against the target over all cells, -10 log10 of the Eq. 7.4 objective (the mean
squared residual, which every solve reports by the analytic float32 operator, whatever matrix
it solved with). ``ratio`` is the seed's total time over the pipeline's (absent without the
seed). The fast pipelines are timed ``repeats`` times and their medians are reported;
:func:`peak_memory_gb` is the process's peak resident memory after the run.
"""

from __future__ import annotations

import resource
import statistics

from vcsim.bench.common import text_table, timed
from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.images.metrics import db_of_mse
from vcsim.images.patterns import scaled_target
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection, judged_cells
from vcsim.projection.raysampled import sampled_projection
from vcsim.solvers.backends import arrays_for, backend_problem
from vcsim.solvers.lightfield import solve_fast, solve_lbfgsb

PIPELINES = ("seed", "analytic_lbfgsb", "fast", "fast_to_seed_psnr", "fast_numba", "fast_llvm", "fast_cuda")
BACKEND_OF = {"fast": "numpy", "fast_numba": "numba", "fast_llvm": "llvm", "fast_cuda": "cuda"}   # the fast solves


def default_pipelines() -> list[str]:
    """The seed's and ours, and the fast solve on each Dr.Jit backend this machine has."""
    return [p for p in PIPELINES if p not in BACKEND_OF or backend_problem(BACKEND_OF[p]) is None]


def bench_solve(config: str = "ipod-touch4", overrides=(), sizes=(64, 128, 256), target: str = "camera",
                repeats: int = 3, progress: bool = True, pipelines=None) -> list[dict]:
    """Rows of {pinholes, pipeline, build_s, solve_s, total_s, ratio, psnr_db, iterations}.

    ``sizes``: pinholes per side of square crops, or ``"full"`` (the config's panel). Every size
    and pipeline is checked first (an interior large enough to judge, :func:`judged_cells`; the
    operator's memory, :func:`vcsim.projection.require_memory`; the backend installed), so a bad
    one fails before the others have run.
    """
    from vcsim.projection import require_memory
    pipelines = list(default_pipelines() if pipelines is None else pipelines)
    for name in pipelines:
        if name not in PIPELINES:
            raise VcsimError(f"unknown pipeline {name!r} (known: {', '.join(PIPELINES)})")
        if name in BACKEND_OF and backend_problem(BACKEND_OF[name]):
            raise VcsimError(backend_problem(BACKEND_OF[name]))
    if "fast_to_seed_psnr" in pipelines and "seed" not in pipelines:
        raise VcsimError("the pipeline fast_to_seed_psnr stops at the seed's PSNR: it needs the pipeline seed")
    base = load_config(config, list(overrides))
    displays = [base if n == "full" else base.cropped(n) for n in sizes]
    for cfg in displays:
        require_memory(cfg)
        judged_cells(cfg)
    rows = []
    for cfg in displays:
        rows += _bench_solve_size(cfg, target, repeats, progress, pipelines)
    return rows


def peak_memory_gb() -> float:
    """This process's peak resident memory so far, GB (``getrusage``: Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9


def _bench_solve_size(cfg, target: str, repeats: int, progress: bool, pipelines: list[str]) -> list[dict]:
    """The chosen pipelines of :func:`bench_solve` on one display."""
    h, w = cfg.lightfield_height, cfg.lightfield_width
    goal = scaled_target(make_target(target, w, h), 0.0)
    P = LightFieldProjection(cfg) if {"seed", "analytic_lbfgsb"} & set(pipelines) else None   # judges L-BFGS-B
    pinholes = f"{w}^2" if w == h else f"{w}x{h}"

    def row(pipeline, build_s, solve_s, result):
        return {"pinholes": pinholes, "pipeline": pipeline, "build_s": build_s, "solve_s": solve_s,
                "total_s": build_s + solve_s, "psnr_db": db_of_mse(result.objective),
                "iterations": result.iterations}

    def fast_pipeline(name, backend="numpy", **options):
        def build():                                # numba: the per-axis terms and their taps alone
            fresh = LightFieldProjection(cfg, explicit=backend != "numba")
            arrays_for(fresh, backend, 1)           # a Dr.Jit backend's P and P^T, converted once
            return fresh
        runs = []
        for _ in range(max(1, repeats)):
            fresh, build_s = timed(build)
            runs.append((build_s, solve_fast(fresh, goal, backend=backend, **options)))
            del fresh                               # freed before the next build (a 4K operator is 1.5 GB)
        return row(name, statistics.median(b for b, _ in runs),
                   statistics.median(r.seconds for _, r in runs), runs[-1][1])

    rows = []
    for name in pipelines:
        if name == "seed":
            seed_matrix, seed_build = timed(lambda: sampled_projection(cfg, progress=progress))
            rows.append(seed := row("seed", seed_build, *_timed_lbfgsb(P, goal, seed_matrix, progress)))
        elif name == "analytic_lbfgsb":
            explicit, build = timed(lambda: LightFieldProjection(cfg).sparse())
            rows.append(row(name, build, *_timed_lbfgsb(P, goal, explicit, progress)))
        elif name == "fast_to_seed_psnr":
            rows.append(fast_pipeline(name, stop_objective=10 ** (-seed["psnr_db"] / 10)))
        else:
            rows.append(fast_pipeline(name, BACKEND_OF[name]))
    if "seed" in pipelines:
        for r in rows:
            r["ratio"] = seed["total_s"] / r["total_s"]
    return rows


def _timed_lbfgsb(P, goal, matrix, progress: bool):
    """L-BFGS-B on ``matrix`` (judged by the analytic ``P``): its seconds and its result."""
    result = solve_lbfgsb(P, goal, matrix=matrix, progress=progress)
    return result.seconds, result


def format_table(rows: list[dict]) -> str:
    """The rows of :func:`bench_solve` as a text table."""
    return "\n".join(text_table(rows, [
        ("pinholes", "pinholes", ">9"), (" pipeline", lambda r: f" {r['pipeline']}", "<20"),
        ("build s", "build_s", ">9.3f"), ("solve s", "solve_s", ">9.3f"), ("total s", "total_s", ">9.3f"),
        ("x seed", "ratio", ">9.1f"), ("PSNR dB", "psnr_db", ">9.3f"), ("iters", "iterations", ">7")]))
