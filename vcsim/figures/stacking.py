"""What the depth-range and off-axis figures share: one pattern solved for one eye, one solved for
a stack of eyes (:mod:`vcsim.solvers.stacked`), both judged at many eye positions.

Stage 1 (two tasks): the solves. Stage 2 (one task per eye position): the perceived PSNR of each
pattern there, against the scaled target (i + b)/(1 + b), over the interior cells of that eye's
view (:func:`vcsim.projection.judged_cells`), plus that eye's regime flags.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.images import metrics
from vcsim.images.patterns import scaled_target
from vcsim.images.targets import make_target
from vcsim.optics.regime import regime_flags
from vcsim.projection import LightFieldProjection, judged_cells
from vcsim.solvers import solve_stacked
from vcsim.util.sweep import Sweep

TARGET = "camera"
BIAS = 0.2


def solve_task(spec) -> dict:
    """One pattern for the configurations ``spec = (configs, target, bias)``."""
    configs, target, bias = spec
    result, S = solve_stacked(configs, target, bias=bias)
    seen = S.column_sums() > 0
    return {"pattern": result.pattern.astype(np.float32), "seen": seen,
            "iterations": result.iterations, "seconds": result.seconds}


def judge_task(cfg: DisplayConfig, shared) -> dict:
    """PSNR (dB) of each shared pattern as the eye ``cfg`` sees it, and that eye's flags."""
    patterns, goal = shared
    P = LightFieldProjection(cfg)
    mask = judged_cells(P)
    return {"psnr_db": [metrics.psnr_db(P.apply(p), goal, mask) for p in patterns],
            "flags": regime_flags(cfg)}


def compare(base: DisplayConfig, single: DisplayConfig, stack: Sequence[DisplayConfig],
            judged: Sequence[DisplayConfig], *, scheduler, target_name: str = TARGET,
            bias: float = BIAS) -> dict:
    """Solve for ``single`` and for ``stack``; judge both (and the single solve with the pixels
    it never sees dark) at every configuration of ``judged``.

    Returns ``psnr_single``, ``psnr_stacked``, ``psnr_single_dark`` (arrays over ``judged``),
    ``flags`` (one list per judged eye) and the solves' ``iterations`` and ``seconds``.
    """
    target = make_target(target_name, base.lightfield_width, base.lightfield_height)
    goal = scaled_target(target, bias)
    with Sweep(scheduler, max_tasks=max(2, len(judged))) as sweep:
        one, many = sweep.map(solve_task, [([single], target, bias), (list(stack), target, bias)],
                              desc="solves")
        dark = one["pattern"] * one["seen"]      # what a solver starting from black would leave
        judged_rows = sweep.map(judge_task, list(judged),
                                shared=([one["pattern"], many["pattern"], dark], goal), desc="judge")
    psnr = np.array([row["psnr_db"] for row in judged_rows])
    return {"psnr_single": psnr[:, 0], "psnr_stacked": psnr[:, 1], "psnr_single_dark": psnr[:, 2],
            "flags": [row["flags"] for row in judged_rows],
            "iterations": {"single": one["iterations"], "stacked": many["iterations"]},
            "solve_seconds": {"single": one["seconds"], "stacked": many["seconds"]},
            "unseen_fraction": float(1.0 - one["seen"].mean())}


def span_above(x: np.ndarray, y: np.ndarray, level: float, around: float) -> float:
    """Length of the connected run of ``x`` around ``around`` where ``y >= level`` (linear
    interpolation at the crossings); 0 when ``y`` is below ``level`` there."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    i = int(np.argmin(np.abs(x - around)))
    if y[i] < level:
        return 0.0
    lo, hi = i, i
    while lo > 0 and y[lo - 1] >= level:
        lo -= 1
    while hi < len(x) - 1 and y[hi + 1] >= level:
        hi += 1
    left = x[lo] if lo == 0 else x[lo - 1] + (level - y[lo - 1]) / (y[lo] - y[lo - 1]) * (x[lo] - x[lo - 1])
    right = x[hi] if hi == len(x) - 1 else x[hi] + (y[hi] - level) / (y[hi] - y[hi + 1]) * (x[hi + 1] - x[hi])
    return float(right - left)
