"""``vcsim bench solve``: the seed pipeline and ours, timed side by side in one run.

Pipelines, at each size on the same display (default the ``ipod-touch4`` preset, resized):

* ``seed``: P by ray sampling at the seed's density (7800 rays per perceived cell) + L-BFGS-B;
* ``analytic_lbfgsb``: the analytic P (explicit float64 sparse matrix) + L-BFGS-B;
* ``fast``: the analytic P + the fast solver (its own stopping rule);
* ``fast_to_seed_psnr``: the same, stopped as soon as it reaches the seed pipeline's PSNR (the
  seed's noisy ray-sampled P converges to a worse pattern, so this is the equal-PSNR timing).

Every pattern is judged by the analytic model (the contract): ``psnr_db`` is the PSNR of its
perceived image against the target over all cells, -10 log10 of the Eq. 7.4 objective (the mean
squared residual). ``ratio`` is the seed's total time over the pipeline's. The fast pipelines are
timed ``repeats`` times and their medians are reported.
"""

from __future__ import annotations

import statistics

import numpy as np

from vcsim.bench.common import text_table, timed
from vcsim.config import load_config
from vcsim.images.metrics import db_of_mse
from vcsim.images.patterns import scaled_target
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection, judged_cells
from vcsim.projection.raysampled import sampled_projection
from vcsim.solvers.lightfield import solve_fast, solve_lbfgsb


def bench_solve(config: str = "ipod-touch4", overrides=(), sizes=(64, 128, 256),
                target: str = "camera", repeats: int = 3, progress: bool = True) -> list[dict]:
    """Rows of {pinholes, pipeline, build_s, solve_s, total_s, ratio, psnr_db, iterations}.

    Every size is checked first (an interior large enough to judge, :func:`judged_cells`; the
    operator's memory, :func:`vcsim.projection.require_memory`), so a bad one fails before the
    others have run.
    """
    from vcsim.projection import require_memory
    base = load_config(config, list(overrides))
    displays = [base.cropped(n) for n in sizes]
    for cfg in displays:
        require_memory(cfg)
        judged_cells(cfg)
    rows = []
    for cfg in displays:
        rows += _bench_solve_size(cfg, target, repeats, progress)
    return rows


def _bench_solve_size(cfg, target: str, repeats: int, progress: bool) -> list[dict]:
    """The four pipelines of :func:`bench_solve` on one (square) display."""
    n = cfg.lightfield_width
    goal = scaled_target(make_target(target, n, n), 0.0)
    P = LightFieldProjection(cfg)

    def row(pipeline, build_s, solve_s, result):
        mse = float(np.mean((P.apply(result.pattern) - goal) ** 2))
        return {"pinholes": n, "pipeline": pipeline, "build_s": build_s, "solve_s": solve_s,
                "total_s": build_s + solve_s, "psnr_db": db_of_mse(mse),
                "iterations": result.iterations}

    def fast_pipeline(name, **options):
        runs = []
        for _ in range(max(1, repeats)):
            fresh, build = timed(lambda: LightFieldProjection(cfg))
            runs.append((build, solve_fast(fresh, goal, **options)))
        return row(name, statistics.median(b for b, _ in runs),
                   statistics.median(r.seconds for _, r in runs), runs[-1][1])

    seed_matrix, seed_build = timed(lambda: sampled_projection(cfg, progress=progress))
    seed_result = solve_lbfgsb(P, goal, matrix=seed_matrix, progress=progress)
    seed = row("seed", seed_build, seed_result.seconds, seed_result)
    explicit, build = timed(lambda: LightFieldProjection(cfg).sparse())
    analytic_result = solve_lbfgsb(P, goal, matrix=explicit, progress=progress)
    analytic = row("analytic_lbfgsb", build, analytic_result.seconds, analytic_result)
    fast = fast_pipeline("fast")
    equal = fast_pipeline("fast_to_seed_psnr", stop_objective=10 ** (-seed["psnr_db"] / 10))
    for r in (seed, analytic, fast, equal):
        r["ratio"] = seed["total_s"] / r["total_s"]
    return [seed, analytic, fast, equal]


def format_table(rows: list[dict]) -> str:
    """The rows of :func:`bench_solve` as a text table."""
    return "\n".join(text_table(rows, [
        ("pinholes", lambda r: f"{r['pinholes']}^2", ">9"), (" pipeline", lambda r: f" {r['pipeline']}", "<20"),
        ("build s", "build_s", ">9.3f"), ("solve s", "solve_s", ">9.3f"), ("total s", "total_s", ">9.3f"),
        ("x seed", "ratio", ">9.1f"), ("PSNR dB", "psnr_db", ">9.3f"), ("iters", "iterations", ">7")]))
