"""Light-field prefiltering (thesis Eq. 7.4): the panel pattern the eye sees as the target.

    minimise  || (i + b) / (1 + b) - P l ||^2   subject to   0 <= l <= 1

``i`` is the target at the light-field resolution, ``b`` a bias that trades contrast for
accuracy, ``P`` the analytic projection (:class:`vcsim.projection.LightFieldProjection`).

Methods:

* ``fast`` (default): accelerated projected gradient (FISTA, Beck & Teboulle 2009) with gradient
  restart (O'Donoghue & Candes 2015) on the structured, multithreaded float32 operator, in the
  metric of the diagonal preconditioner D = P^T 1 (each pixel's total weight; a diagonal metric
  keeps the projection onto the box a clip). The step needs no power iteration: P is
  non-negative, so the largest eigenvalue of D^-1/2 P^T P D^-1/2 (that of P D^-1 P^T) is at most
  the largest row sum of P D^-1 P^T, and P D^-1 P^T 1 = P 1 (the perceived image of an all-ones
  pattern, 1 in the interior). The step is therefore D^-1 / (2 max P 1), exactly safe.
* ``lbfgsb``: the seed's method, SciPy's L-BFGS-B on the explicit float64 sparse matrix.

Both stop by the same rule: when the last ``window`` iterations improved the objective by less
than ``tol_db`` decibels of PSNR (or after ``max_iter`` iterations).

Both accept any operator with ``apply``, ``adjoint``, ``column_sums``, ``pattern_shape``,
``perceived_shape`` and ``cfg`` (and ``sparse`` for ``lbfgsb``): a
:class:`~vcsim.projection.LightFieldProjection`, or several stacked
(:class:`vcsim.solvers.stacked.StackedProjection`, one pattern for several viewers).

Both start from the uncorrected pattern (each pinhole shows its scaled target value in all views)
and are deterministic. Pixels no ray reaches keep that starting value.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from vcsim.errors import VcsimError
from vcsim.images.patterns import uncorrected_pattern
from vcsim.solvers.backends import arrays_for
from vcsim.util.progress import progress_bar


@dataclass
class SolveResult:
    """A solved pattern and what it took: ``objective`` is the mean squared residual."""

    pattern: np.ndarray
    perceived: np.ndarray
    goal: np.ndarray
    objective: float
    iterations: int
    seconds: float
    method: str


def _finish(P, goal, x, iterations, start, method, perceived=None) -> SolveResult:
    """The result of pattern ``x``; its perceived image by ``P`` unless the solve's own products gave it."""
    pattern = x.reshape(P.pattern_shape + goal.shape[2:]).astype(np.float64)
    perceived = (P.apply(pattern) if perceived is None else perceived).astype(np.float64)
    objective = float(np.mean((perceived - goal) ** 2))
    return SolveResult(pattern, perceived, goal, objective, iterations,
                       time.perf_counter() - start, method)


def _start(P, goal, dtype=np.float64) -> np.ndarray:
    """The uncorrected pattern for ``goal``: each pinhole shows its scaled target value in all views.

    A stacked operator (:mod:`vcsim.solvers.stacked`) has one goal block per configuration,
    stacked along the rows; the start shows their mean (one block for a single projection).
    """
    k = P.cfg.mask.pixels_per_pinhole
    rows = P.pattern_shape[0] // k
    blocks = goal.reshape((goal.shape[0] // rows, rows) + goal.shape[1:])
    return uncorrected_pattern(np.clip(blocks.mean(axis=0), 0, 1).astype(dtype), k)


def _check_goal(P, goal):
    if goal.shape[:2] != P.perceived_shape:
        h, w = P.perceived_shape
        raise VcsimError(f"target is {goal.shape[1]}x{goal.shape[0]} but the light field is {w}x{h}")
    if not np.all(np.isfinite(goal)):
        raise VcsimError("target contains NaN or infinite values")


def _stalled(history: list[float], window: int, tol_db: float) -> bool:
    """True when the last ``window`` iterations gained less than ``tol_db`` dB of PSNR (or the fit is exact)."""
    if history and history[-1] <= 0.0:
        return True
    return len(history) > window and 10 * math.log10(history[-window - 1] / history[-1]) < tol_db


def solve_fast(P, goal, *, tol_db: float = 0.01, window: int = 10, max_iter: int = 2000,
               stop_objective: float | None = None, progress: bool = False, backend: str = "numpy") -> SolveResult:
    """Preconditioned accelerated projected gradient with restart (see module docstring).

    ``stop_objective``: also stop as soon as the mean squared residual falls to this value
    (used to time the solver to a given quality). ``backend``: where the iterations run
    (:mod:`vcsim.solvers.backends`: ``numpy``, ``llvm``, ``cuda``; None: the fastest available).
    """
    start = time.perf_counter()
    _check_goal(P, goal)
    grey = arrays_for(P, backend, 1)                                 # D and max P 1 on the same products
    weight = grey.get(grey.adjoint(grey.put(np.ones(P.perceived_shape, dtype=np.float32), perceived=True)))
    dtype = weight.dtype                                             # the operator's float type
    target = goal.astype(dtype)
    x = _start(P, goal, dtype)
    row_max = float(grey.get(grey.apply(grey.put(np.ones(P.pattern_shape, dtype=dtype)))).max())  # >= lambda_max
    # the step D^-1 / (2 max P 1) on the squared residual's gradient 2 P^T r: D^-1 / max P 1 on P^T r
    step = np.where(weight > 0, 1.0 / (row_max * np.maximum(weight, 1e-30)), 0.0).astype(dtype)
    if x.ndim == 3:
        step = np.ascontiguousarray(np.broadcast_to(step[..., None], x.shape))
    arrays = grey if x.ndim == 2 else arrays_for(P, backend, x.shape[2])
    x, step, target = arrays.put(x), arrays.put(step), arrays.put(target, perceived=True)
    y, t = x, 1.0
    history = []
    bar = progress_bar(total=max_iter, desc="solve (fast)", enabled=progress)
    for _ in range(max_iter):
        # ---- preconditioned gradient step at the extrapolated point, clipped to the box ----
        residual = arrays.apply(y) - target
        history.append(arrays.mean_square(residual))
        # ---- restart when momentum points uphill, else Nesterov extrapolation ----
        t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
        x_new, uphill, y_next = arrays.gradient_step(y, x, residual, step, (t - 1.0) / t_new)
        t, y = (1.0, x_new) if uphill > 0 else (t_new, y_next)
        x = x_new
        bar.update(1)
        if _stalled(history, window, tol_db) or (stop_objective is not None
                                                 and history[-1] <= stop_objective):
            break
    bar.close()
    perceived = arrays.get(arrays.apply(x))
    return _finish(P, goal, arrays.get(x), len(history), start, "fast", perceived)   # one history entry per iteration


def solve_lbfgsb(P, goal, *, tol_db: float = 0.01, window: int = 10, max_iter: int = 15000,
                 progress: bool = False, matrix=None) -> SolveResult:
    """SciPy L-BFGS-B on the explicit float64 sparse matrix (the seed's solver)."""
    start = time.perf_counter()
    _check_goal(P, goal)
    A = P.sparse() if matrix is None else matrix
    At = A.T.tocsr()
    channels = goal.shape[2] if goal.ndim == 3 else 1
    b = goal.reshape(-1, channels)
    x0 = _start(P, goal).reshape(-1)
    bar = progress_bar(total=None, desc="solve (L-BFGS-B)", enabled=progress)

    def objective(flat):
        r = A @ flat.reshape(-1, channels) - b
        return float(np.mean(r * r)), (2.0 / r.size * (At @ r)).ravel()

    history = []

    def stop_when_stalled(intermediate_result):
        history.append(float(intermediate_result.fun))
        bar.update(1)
        if _stalled(history, window, tol_db):
            raise StopIteration

    res = scipy.optimize.minimize(objective, x0, jac=True, method="L-BFGS-B",
                                  bounds=scipy.optimize.Bounds(0.0, 1.0), callback=stop_when_stalled,
                                  options={"maxiter": max_iter, "maxfun": 4 * max_iter,
                                           "ftol": 0.0, "gtol": 0.0})
    bar.close()
    return _finish(P, goal, res.x, int(res.nit), start, "lbfgsb")


METHODS = {"fast": solve_fast, "lbfgsb": solve_lbfgsb}
