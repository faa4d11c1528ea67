"""Optimisation through the photograph (``vcsim solve --method photograph``): the panel pattern
refined against the target through the Mitsuba render of the same hardware.

For one seed s the hole-sampled photograph (:mod:`vcsim.render.holes`: rays through the pinholes,
perceived where the hardware's eye puts them) is linear in the pattern, ``F_s(l) = R_s l``, a Monte
Carlo estimate with ``E[R_s] = R``, the photograph. The loop minimises Eq. 7.4's objective through
the photograph instead of the analytic P,

    f(l) = sum over the judged cells M of (R l - g)^2 / |M|,   0 <= l <= 1

(g the goal ``(i + b)/(1 + b)``), by projected stochastic gradient descent. Each iteration renders
twice, with fresh seeds s, s' never used before: a forward render gives the residual
``r = M (R_s l - g)``, and a render of the same pattern with seed s' differentiated by Dr.Jit gives
``R_s'^T r`` -- the reverse-mode derivative of ``<R_s' l, r>``: each ray's radiance is the panel
emitter's texture looked up where the ray meets it (``Emitter.eval``, gradients enabled on the
texture), weighted by ``r`` at the cell the eye perceives it in. The two seeds are independent, so
the gradient estimate is unbiased, ``E[G] = grad f``; one seed for both would add the noise's own
gradient (``E[R_s^T R_s] != R^T R``).

Step and noise: the analytic operator P is the preconditioner. Each step is the Gauss-Newton step
of f with the model's curvature, ``l <- clip(l - (2 (P^T M P + eps D) / |M|)^-1 G)`` (conjugate
gradients on P, :data:`CG_STEPS`; ``eps D``, ``D = P^T 1``, holds still the pixels no cell sees):
were the photograph exactly P, one step would land on the unconstrained least-squares solution;
where it is not, the gradient G is the photograph's, so the loop's fixed points are the
photograph's own optimum, not the model's. The floor eps trades speed for noise (a step's noise
in the image is up to 1/(4 eps) times the gradient's): it ramps geometrically to 3 at the last
iteration (:func:`floor_at`) from a first floor set by how far the analytic model says the start
lies below its own optimum (:func:`first_floor`, :func:`model_gap_db`: 3 at the model's optimum,
where the photograph can only correct the model's small error; 0.2 at 1 dB below it or more, where
large steps pay). Measured on a 48 x 32-pinhole crop of the iPod 6 deg off the Navarro eye's axis,
started from the on-axis reduction's pattern (26.33 dB in the independent photograph; the traced
eye's analytic solve: 36.85 dB), 20 iterations at 256 rays per cell per render: eps fixed at 3,
29.03 dB; at 1, 31.51; at 0.3, 33.74; ramped 0.2 -> 3, 33.22 dB. Where the start is the model's
optimum and the model is right (the thin lens at its analytic solve, 31.14 dB) eps fixed at 0.3
loses 0.21 dB; on the full iPod, 20 iterations ramped from 0.2 lost 0.11-0.15 dB from every
start at its model's optimum (``vcsim figure loop``), which the first floor of 3 there avoids.
Earlier, on the same crop: plain projected gradient descent at the analytic
solve's safe step gained 0.06 dB in 60 iterations, with Nesterov momentum 1.7 dB in 150. The
noise is averaged, not followed: the returned pattern is the running (Polyak-Ruppert) mean of the
iterates after the first :data:`BURN_IN` fraction. The loop stops after ``iterations`` or
``budget_s`` seconds; it never judges itself: its numbers come from an independent photograph
(:data:`JUDGE_SEED`, never used in the loop, :data:`JUDGE_RAYS` rays per cell), which judges the
start too, the same way.

Hole sampling, not the film: measured on a 32 x 24-pinhole iPod crop, a film render through the
path-replay integrator (``prb``) at 32 samples per film pixel (one pixel per cell) gives a forward
estimate of 8-10 dB PSNR, since 96 % of its rays end on the mask; hole sampling at 64 rays per cell
is far less noisy for the same time (only rays through the holes are traced). The panel is seen
directly through the holes, so the loop models an air gap; an acrylic spacer (its internal
reflections), a colour target, a chromatic eye or RGB stripes are refused in one line.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from vcsim.errors import VcsimError
from vcsim.hardware import build_hardware
from vcsim.images import metrics
from vcsim.images.patterns import scaled_target
from vcsim.projection import judged_cells, projection_for
from vcsim.render.estimators import check_render, render_perceived
from vcsim.render.holes import _trace_holes, check_hole_sampling, hole_geometry, hole_rays, ray_cells
from vcsim.render.photo import check_pattern
from vcsim.render.scene import loaded_scene, panel_texture
from vcsim.render.variants import use_variant
from vcsim.util.progress import progress_bar

__all__ = ["LoopResult", "check_loop", "solve_through_photograph"]

LOOP_RAYS = 256          # rays per cell of each render in the loop (one pass)
BURN_IN = 0.5            # the first half of the iterates is not averaged
JUDGE_SEED = 1_000_003   # the independent photograph's seed (the loop's are 1, 2, ... 2N)
JUDGE_RAYS = 4096        # its rays per cell (16 passes)
DEFAULT_ITERATIONS = 40
PRECONDITIONER_EPS = (0.2, 3.0)   # the curvature floor eps, times D = P^T 1: its smallest and its largest
FULL_RAMP_GAP_DB = 1.0     # a start this far below the model's optimum (or farther) ramps from the smallest
CG_STEPS = 20              # conjugate-gradient steps of each preconditioned step


@dataclass
class LoopResult:
    """The loop's pattern (the averaged iterate), its start, and what the independent photograph says."""

    pattern: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    iterations: int
    seconds: float
    history: list[float]          # the noisy forward renders' mean squared residual per iteration
    judged: dict                  # {"start": metrics, "loop": metrics} of the independent photographs
    perceived: np.ndarray | None  # the loop pattern's independent photograph (perceived cells)
    snapshots: list               # (iterations, seconds, pattern) at the checkpoints
    gap_db: float                 # how far the start lay below the analytic model's optimum (model dB)


def check_loop(cfg, target: np.ndarray, *, iterations: int | None, budget_s: float | None, init=None) -> None:
    """Refuse (one line, before any work) what the loop cannot do."""
    if iterations is not None and iterations < 1:
        raise VcsimError(f"--iterations must be >= 1 (got {iterations})")
    if budget_s is not None and not budget_s > 0:
        raise VcsimError(f"--budget must be a number of seconds > 0 (got {budget_s:g})")
    if np.ndim(target) == 3 or np.ndim(init) == 3 or cfg.eye.chromatic or cfg.panel.subpixels == "rgb-stripes":
        raise VcsimError("--method photograph optimises one grey channel: not a colour target or pattern, a "
                         "chromatic eye or RGB stripes")
    if cfg.spacer.index > 1:
        raise VcsimError(f"--method photograph differentiates the panel seen directly through the holes (an air "
                         f"gap): spacer.index = {cfg.spacer.index:g} (its internal reflections) is not modelled")
    check_render(cfg, estimator="holes", samples=JUDGE_RAYS, passes=16)
    if init is not None:
        check_pattern(cfg, init, 16)


class _Photograph:
    """The loop's hole-sampled photograph of a pattern and its adjoint (module doc), on one scene."""

    def __init__(self, mi, scene, hardware, rays_per_cell: int):
        self.mi, self.scene, self.hardware = mi, scene, hardware
        cfg = hardware.cfg
        self.params = mi.traverse(scene)
        self.key = next(k for k in self.params.keys() if k.endswith("emitter.radiance.data"))
        self.per_hole = check_hole_sampling(cfg, rays_per_cell, 1)
        self.rows = np.arange(cfg.lightfield_height)
        self.hole_mm, transmission = hole_geometry(hardware)
        self.norm = self.per_hole * transmission

    def _show(self, pattern: np.ndarray) -> None:
        self.params[self.key] = self.mi.TensorXf(panel_texture(self.hardware.cfg, pattern))
        self.params.update()

    def perceived(self, pattern: np.ndarray, seed: int) -> np.ndarray:
        """``R_s l``: the perceived cells (the grey mean of R, G, B) of one render."""
        self._show(pattern)
        total = _trace_holes(self.mi, self.scene, self.hardware, self.rows, self.per_hole, seed, self.hole_mm)
        return (total / self.norm).mean(axis=-1)

    def adjoint(self, pattern: np.ndarray, cells: np.ndarray, seed: int) -> np.ndarray:
        """``R_s^T cells``: the pattern gradient of ``<R_s l, cells>`` by Dr.Jit's reverse mode."""
        import drjit as dr
        mi = self.mi
        self._show(pattern)
        dr.enable_grad(self.params[self.key])
        self.params.update()
        ray, x, y, ax, ay, _ = hole_rays(mi, self.hardware, self.rows, self.per_hole, seed, self.hole_mm)
        si = self.scene.ray_intersect(ray)
        radiance = si.emitter(self.scene).eval(si)
        cell, inside = ray_cells(mi, self.hardware, x, y, ax, ay)
        weight = np.where(inside, np.asarray(cells, dtype=np.float64).ravel()[cell], 0.0) / (3.0 * self.norm)
        dr.backward(dr.sum((radiance.x + radiance.y + radiance.z) * mi.Float(weight.astype(np.float32))))
        grad = np.array(dr.grad(self.params[self.key]), dtype=np.float64)
        dr.disable_grad(self.params[self.key])
        return grad.sum(axis=-1)                # the grey pattern feeds all three channels


def photograph_gradient(photo: _Photograph, pattern: np.ndarray, goal: np.ndarray, mask: np.ndarray,
                        seeds: tuple[int, int]) -> tuple[np.ndarray, float]:
    """The unbiased gradient estimate of f at ``pattern`` (two independent seeds) and the forward
    render's mean squared residual over ``mask``."""
    residual = np.where(mask, photo.perceived(pattern, seeds[0]) - goal, 0.0)
    n = max(int(mask.sum()), 1)
    return 2.0 / n * photo.adjoint(pattern, residual, seeds[1]), float((residual ** 2).sum() / n)


def first_floor(gap_db: float) -> float:
    """The curvature floor of the first iteration for a start ``gap_db`` below the analytic model's
    optimum (:func:`model_gap_db`): the largest :data:`PRECONDITIONER_EPS` at the optimum (there the
    photograph can only correct the model's error, and large steps would only add noise), falling
    geometrically to the smallest at :data:`FULL_RAMP_GAP_DB` and beyond."""
    small, large = PRECONDITIONER_EPS
    return large * (small / large) ** min(1.0, max(gap_db, 0.0) / FULL_RAMP_GAP_DB)


def floor_at(k: int, planned: int, first: float) -> float:
    """The curvature floor eps of iteration ``k`` (from 0) of ``planned``: geometric from ``first``
    (:func:`first_floor`) to the largest :data:`PRECONDITIONER_EPS` at the last -- large steps while
    the pattern is far from the photograph's optimum, damped ones once the render's noise dominates
    the gradient (a step's noise in the image is up to 1/(4 eps) times the gradient's)."""
    last = PRECONDITIONER_EPS[1]
    return first * (last / first) ** (min(k, planned - 1) / max(planned - 1, 1))


def model_gap_db(P, start: np.ndarray, optimum: np.ndarray, goal: np.ndarray, mask: np.ndarray) -> float:
    """How far (dB of the analytic model's PSNR over ``mask``) ``start`` lies below ``optimum``."""
    def mse(pattern):
        return float(np.mean(((P.apply(pattern) - goal) ** 2)[mask]))
    return metrics.db_of_mse(mse(optimum)) - metrics.db_of_mse(mse(start))


def preconditioned(P, gradient: np.ndarray, mask: np.ndarray, weight: np.ndarray, eps: float) -> np.ndarray:
    """``(2 (P^T M P + eps D) / |M|)^-1 gradient`` by conjugate gradients (SciPy, :data:`CG_STEPS`) on
    the analytic operator: the Gauss-Newton step of the photograph's objective with the model's
    curvature (``eps D``, D = P^T 1, keeps the unseen pixels still)."""
    from scipy.sparse.linalg import LinearOperator, cg
    n, shape = max(int(mask.sum()), 1), gradient.shape

    def curvature(v):
        v = v.reshape(shape)
        seen = P.adjoint(np.where(mask, P.apply(v), 0.0)).astype(np.float64)
        return (2.0 / n * (seen + eps * weight * v)).ravel()
    step, _ = cg(LinearOperator((gradient.size,) * 2, matvec=curvature, dtype=np.float64), gradient.ravel(),
                 maxiter=CG_STEPS)
    return step.reshape(shape)


def solve_through_photograph(source, target: np.ndarray, *, init: np.ndarray | None = None, bias: float = 0.0,
                             iterations: int | None = None, budget_s: float | None = None,
                             rays_per_cell: int = LOOP_RAYS, seed: int = 0, checkpoints=(), judge: bool = True,
                             progress: bool = True) -> LoopResult:
    """Refine a panel pattern through the photograph (module doc).

    Parameters
    ----------
    source : Hardware or DisplayConfig
    target : (h, w) grey target at the light-field resolution, linear, [0, 1].
    init : panel pattern to start from (default: the fast light-field solve of the same hardware).
    bias : b of Eq. 7.4 (the goal ``(i + b)/(1 + b)``).
    iterations, budget_s : stop after this many iterations or seconds (default
        :data:`DEFAULT_ITERATIONS` when neither is given).
    rays_per_cell : rays per cell of each render in the loop.
    seed : the loop's seeds are ``seed * 2**20 + 1, 2, ...``; the judge's :data:`JUDGE_SEED` + seed.
    checkpoints : iteration counts at which to keep the pattern the loop holds (its running mean
        once averaging has begun), with the seconds so far (``LoopResult.snapshots``).
    judge : judge the start and the result by the independent photograph (``judged``, ``perceived``).

    Returns
    -------
    LoopResult
    """
    from vcsim.solvers import solve
    hardware = build_hardware(source)
    cfg = hardware.cfg
    check_loop(cfg, target, iterations=iterations, budget_s=budget_s, init=init)
    if iterations is None and budget_s is None:
        iterations = DEFAULT_ITERATIONS
    P = projection_for(hardware)
    mask = judged_cells(P)
    started = time.perf_counter()                 # the loop's seconds include its model's solve
    optimum = solve(P, target, bias=bias).pattern
    start = optimum if init is None else np.asarray(init, dtype=np.float64)
    goal = scaled_target(target, bias)
    gap_db = model_gap_db(P, start, optimum, goal, mask)
    first = first_floor(gap_db)
    weight = P.column_sums().astype(np.float64)
    mi = use_variant()
    history, snapshots = [], []
    x, average, averaged = start.copy(), np.zeros_like(start), 0
    bar = progress_bar(total=iterations or 0, desc="photograph loop", enabled=progress)
    with loaded_scene(mi, hardware, start) as scene:
        photo = _Photograph(mi, scene, hardware, rays_per_cell)
        k, planned, first_began = 0, iterations, time.perf_counter()
        while (iterations is None or k < iterations) and (budget_s is None or time.perf_counter() - started < budget_s):
            base = seed * 2**20 + 2 * k + 1
            gradient, objective = photograph_gradient(photo, x, goal, mask, (base, base + 1))
            x = np.clip(x - preconditioned(P, gradient, mask, weight, floor_at(k, planned or 1, first)), 0.0, 1.0)
            history.append(objective)
            k += 1
            if planned is None:             # a budget: as many iterations as the first one's time allows
                now = time.perf_counter()
                planned = max(1, 1 + int((budget_s - (now - started)) / (now - first_began)))
            if k > BURN_IN * planned:       # the running mean of the later iterates
                averaged += 1
                average += (x - average) / averaged
            if k in checkpoints:
                snapshots.append((k, time.perf_counter() - started, (average if averaged else x).copy()))
            bar.set_postfix_str(f"forward render {metrics.db_of_mse(objective):.2f} dB (noisy)")
            bar.update(1)
    bar.close()
    pattern = average if averaged else x
    seconds = time.perf_counter() - started
    if not judge:
        return LoopResult(pattern, start, goal, k, seconds, history, {}, None, snapshots, gap_db)
    (start_judged, _), (loop_judged, perceived) = (judge_by_photograph(hardware, p, goal, mask, seed)
                                                   for p in (start, pattern))
    return LoopResult(pattern, start, goal, k, seconds, history, {"start": start_judged, "loop": loop_judged},
                      perceived, snapshots, gap_db)


def judge_by_photograph(hardware, pattern: np.ndarray, goal: np.ndarray, mask: np.ndarray, seed: int = 0,
                        rays: int = JUDGE_RAYS) -> tuple[dict, np.ndarray]:
    """PSNR, SSIM and contrast over ``mask`` of an independent hole-sampled photograph of ``pattern``
    (:data:`JUDGE_SEED`, never a loop seed; :data:`JUDGE_RAYS` rays per cell in 16 passes) against
    ``goal``, with its noise floor; and its perceived cells."""
    photo = render_perceived(hardware, pattern, estimator="holes", samples=rays, passes=16,
                             seed=JUDGE_SEED + seed, progress=False)
    return {**metrics.report(photo.perceived, goal, mask),
            "noise_floor_db": metrics.noise_floor_psnr_db(photo.variance, mask),
            "rays_per_cell": photo.spp, "seed": JUDGE_SEED + seed}, photo.perceived
