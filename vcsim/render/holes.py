"""Mask-aware importance sampling: trace only the rays that pass a pinhole.

Plain path tracing of the photograph sends ~96% of its camera rays into the printed mask
(open-area fraction (s / k p)^2 = 3.7% on the prototype). The photograph's perceived image is an
integral over pupil points A and display-plane points X of the radiance of the ray A -> X, binned
by the perceived position P the eye model gives it (:func:`perceived_positions`, the model's
``landing_xy`` on Dr.Jit arrays: P = X - (A - E)(1 - d_o / d_f) for the thin lens, plus d_o grad
W(A) for the Zernike eye, the exact trace for the schematic eye); the eye sensors' weights make
the film and the (A, X) parametrisations agree (:mod:`vcsim.render.sensors`), and the mask makes
the integrand zero outside the holes. So this
estimator samples A uniformly on the pupil disk -- for a schematic eye on a disk just wide enough
for its real pupil (:attr:`vcsim.hardware.Hardware.pupil_sampling`), whose real iris stops the rays
outside it, the estimate weighted by the two disks' area ratio -- and X uniformly inside the holes (stratified:
exactly R rays per hole and pass), asks Mitsuba's own integrator for the
ray's radiance through the same scene (refraction, Fresnel and internal reflections of the spacer
included), and adds it to P's cell:

    I_c = (1 / R) sum_i L_i [P_i in c] / T

with R rays per hole and T the photograph's exposure (:func:`vcsim.render.scene.exposure`) times
(k p / s)^2: the sampling covers each hole's s x s bounding square, so what is left to normalise
is the hole's share of that square (1 for square holes, pi/4 for round ones, whose corner rays
the mask absorbs), the panel's fill factor and the spacer's Fresnel transmission. The pupil point is stratified:
each hole's R rays per pass
(rounded up to a square, R = g^2) take one jittered sample in each cell of a g x g grid of the
unit square, mapped to the disk by the concentric map. For a
conventional display the "holes" are the whole cells. Unbiased against plain path tracing of the
photograph: ``tests/test_render.py`` compares the two with a per-cell Z-test.
"""

from __future__ import annotations

import math
import time

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.hardware import Hardware, build_hardware
from vcsim.render.photo import RAY_BYTES, Photograph, check_pattern, pass_statistics
from vcsim.render.scene import exposure, loaded_scene, require_film_memory
from vcsim.render.variants import use_variant
from vcsim.util import memory
from vcsim.util.progress import progress_bar

MAX_RAYS_PER_LAUNCH = 1 << 23


def perceived_positions(mi, model, eye, x, y, ax, ay):
    """Where ``model`` (a :class:`vcsim.eyes.Eye`) perceives the rays from pupil points A = (ax, ay)
    (relative to the pupil centre) through display points X = (x, y) (Dr.Jit arrays), as NumPy
    arrays on the display plane; NaN where a schematic eye's ray does not reach the retina or its
    real iris stops it.

    The thin-lens and Zernike eyes are isoplanatic (``P - X`` does not depend on X), so their
    landing is evaluated at X itself in the rays' precision: for the thin lens exactly the
    arithmetic of ``X - A (1 - d_o/d_f)``. The schematic eye traces X relative to its axis (the
    eye's offset), in double precision (on NumPy for a turned eye), and so does a Zernike eye
    measured across the field (on NumPy: its wavefront interpolated at each X).
    """
    from vcsim.eyes import ThinLensEye
    field_table = getattr(model, "field_table", None)
    if isinstance(model, ThinLensEye) and field_table is None:     # ZernikeEye is one too: isoplanatic
        px, py = model.landing_xy(ax, ay, x, y)
        return np.array(px), np.array(py)
    from vcsim.eyes.surfaces import drjit_namespace
    if field_table is not None or model.gaze.turned:
        a = np.stack([np.array(ax, dtype=float), np.array(ay, dtype=float)], axis=-1)
        xy = np.stack([np.array(x, dtype=float) - eye.offset_x_mm, np.array(y, dtype=float) - eye.offset_y_mm], -1)
        p = model.landing(a, xy) if field_table is not None else model.landing_valid(a, xy, clip_stop=True)[0]
        return p[:, 0] + eye.offset_x_mm, p[:, 1] + eye.offset_y_mm
    f64 = mi.Float64
    px, py = model.landing_xy(f64(ax), f64(ay), f64(x) - eye.offset_x_mm, f64(y) - eye.offset_y_mm,
                              xp=drjit_namespace(), clip_stop=True)
    return np.array(px) + eye.offset_x_mm, np.array(py) + eye.offset_y_mm


def hole_rays(mi, hardware: Hardware, rows: np.ndarray, per_hole: int, seed: int, hole_mm: float):
    """``per_hole`` rays through each hole in ``rows``: a point X inside the hole, a point A on the
    (sampled) pupil, stratified; returns ``(ray, x, y, ax, ay)`` (Dr.Jit)."""
    import drjit as dr
    cfg, eye = hardware.cfg, hardware.cfg.eye
    w, kp = cfg.lightfield_width, cfg.pinhole_pitch_mm
    n = len(rows) * w * per_hole
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, n)
    index = dr.arange(mi.UInt32, n)
    hole = index // per_hole
    stratum = index % per_hole                       # the pupil is split into g x g strata, g^2 = R
    strata = math.isqrt(per_hole)
    col = mi.Float(hole % w)
    row = mi.Float(hole // w) + float(rows[0])
    u, jitter = sampler.next_2d(), sampler.next_2d()
    v = mi.Point2f((mi.Float(stratum % strata) + jitter.x) / strata, (mi.Float(stratum // strata) + jitter.y) / strata)
    x = -cfg.width_mm / 2 + (col + 0.5) * kp + (u.x - 0.5) * hole_mm
    y = cfg.height_mm / 2 - (row + 0.5) * kp - (u.y - 0.5) * hole_mm
    disk = mi.warp.square_to_uniform_disk_concentric(v) * (eye.pupil_mm / 2 * hardware.pupil_sampling)
    cx, cy, distance = hardware.pupil_centre_mm
    origin = mi.Point3f(cx + disk.x, cy + disk.y, distance)
    return mi.Ray3f(origin, dr.normalize(mi.Point3f(x, y, 0.0) - origin)), x, y, disk.x, disk.y, sampler


def ray_cells(mi, hardware: Hardware, x, y, ax, ay, sub: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Where the hardware's eye perceives each ray: its (sub-)cell index and whether it lands on
    the display's cells (a schematic eye's ray may not reach the retina)."""
    cfg = hardware.cfg
    w, h, kp = cfg.lightfield_width * sub, cfg.lightfield_height * sub, cfg.pinhole_pitch_mm
    px, py = perceived_positions(mi, hardware.eye, cfg.eye, x, y, ax, ay)
    seen = np.isfinite(px) & np.isfinite(py)
    px, py = np.where(seen, px, -np.inf), np.where(seen, py, np.inf)
    with np.errstate(invalid="ignore"):
        c = np.floor((px + cfg.width_mm / 2) / (kp / sub))
        r = np.floor((cfg.height_mm / 2 - py) / (kp / sub))
    inside = seen & (c >= 0) & (c < w) & (r >= 0) & (r < h)
    c, r = np.where(inside, c, 0).astype(np.int64), np.where(inside, r, 0).astype(np.int64)
    return r * w + c, inside


def _trace_holes(mi, scene, hardware: Hardware, rows: np.ndarray, per_hole: int, seed: int,
                 hole_mm: float, sub: int = 1) -> np.ndarray:
    """Radiance summed per cell (h, w, 3) for ``per_hole`` rays through each hole in ``rows``;
    with ``sub`` > 1 per sub-cell (h sub, w sub, 3), ``sub`` x ``sub`` squares per cell. The
    hardware's eye says where each ray is perceived."""
    cfg = hardware.cfg
    ray, x, y, ax, ay, sampler = hole_rays(mi, hardware, rows, per_hole, seed, hole_mm)
    radiance, _, _ = scene.integrator().sample(scene, sampler, ray)
    cell, inside = ray_cells(mi, hardware, x, y, ax, ay, sub)
    w, h = cfg.lightfield_width * sub, cfg.lightfield_height * sub
    values = np.array(radiance).reshape(3, -1)[:, inside]
    return np.stack([np.bincount(cell[inside], weights=channel, minlength=w * h) for channel in values],
                    axis=-1).reshape(h, w, 3)


def hole_geometry(hardware: Hardware, conventional: bool = False) -> tuple[float, float]:
    """The sampled hole's side (mm) and the factor a ray's radiance is divided by, besides the rays
    per hole: the exposure over the hole's share of its cell, and the wider pupil a schematic eye's
    real iris is sampled over (its area ratio)."""
    cfg = hardware.cfg
    hole_mm = cfg.pinhole_pitch_mm if conventional else cfg.mask.pinhole_size_mm
    return hole_mm, (exposure(cfg, conventional) * (cfg.pinhole_pitch_mm / hole_mm) ** 2
                     / hardware.pupil_sampling ** 2)


def rays_per_hole(rays_per_cell: int, passes: int) -> int:
    """Rays per hole in each pass: ``rays_per_cell / passes`` rounded up to a square (g x g strata)."""
    return math.ceil(math.sqrt(max(1, math.ceil(rays_per_cell / passes)))) ** 2


def check_hole_sampling(cfg: DisplayConfig, rays_per_cell: int, passes: int,
                        film_px_per_cell: int | None = None) -> int:
    """Refuse (one line, before any work) counts below 1 and launches or films beyond memory;
    returns the rays per pinhole of one pass."""
    if rays_per_cell < 1:
        raise VcsimError(f"rays per cell must be >= 1 (got {rays_per_cell})")
    if film_px_per_cell is not None and film_px_per_cell < 1:
        raise VcsimError(f"film pixels per cell must be >= 1 (got {film_px_per_cell})")
    per_pass = rays_per_hole(rays_per_cell, passes)
    memory.require(RAY_BYTES * cfg.lightfield_width * per_pass,
                   f"hole sampling at {per_pass} rays per pinhole per pass ({cfg.lightfield_width} pinholes a launch)")
    if film_px_per_cell is not None:
        require_film_memory(cfg.lightfield_width * film_px_per_cell, cfg.lightfield_height * film_px_per_cell,
                            film_px_per_cell)
    return per_pass


def render_through_holes(source, pattern: np.ndarray, *, rays_per_cell: int = 1024, seed: int = 0,
                         passes: int = 8, conventional: bool = False, variant: str | None = None,
                         progress: bool = True, film_px_per_cell: int | None = None) -> Photograph:
    """Perceived image of ``pattern`` by hole sampling (see module doc).

    ``rays_per_cell`` is split over ``passes`` independent passes (seeds ``seed * passes + p``),
    each rounded up to a square number of rays per hole;
    the variance is that of the mean over passes. Deterministic for a seed and variant.

    ``film`` is None, or with ``film_px_per_cell`` = f the photograph of the display area that
    the same rays estimate: each ray binned by its perceived position into an f x f grid of
    squares per cell (exactly what a film pixel of the eye camera integrates, see
    :class:`vcsim.render.scene.Film`), in the camera's radiance units (a white pattern gives the
    exposure, :func:`vcsim.render.scene.exposure`). Its f x f block means are the perceived
    image times the exposure. (The film estimator's film frames what the camera sees around the
    display too; this one covers the display's cells only.) ``source``: the
    :class:`~vcsim.hardware.Hardware` rendered (or its configuration).
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    check_pattern(cfg, pattern, passes)
    per_pass = check_hole_sampling(cfg, rays_per_cell, passes, film_px_per_cell)
    mi = use_variant(variant)
    if mi.variant().startswith("scalar"):
        raise VcsimError("hole sampling traces millions of rays at once and needs a vectorised Mitsuba variant "
                         "(llvm_ad_rgb or cuda_ad_rgb); with scalar_rgb use the film estimator")
    hole_mm, transmission = hole_geometry(hardware, conventional)
    rows_per_launch = max(1, MAX_RAYS_PER_LAUNCH // (cfg.lightfield_width * per_pass))
    chunks = np.array_split(np.arange(cfg.lightfield_height),
                            math.ceil(cfg.lightfield_height / rows_per_launch))
    sub = film_px_per_cell or 1
    h, w = cfg.lightfield_height, cfg.lightfield_width
    start = time.perf_counter()
    estimates, film = [], None
    with loaded_scene(mi, hardware, pattern, conventional=conventional) as scene:
        bar = progress_bar(passes * len(chunks), "render (hole sampling)", enabled=progress)
        for p in range(passes):
            total = 0.0
            for k, rows in enumerate(chunks):
                total = total + _trace_holes(mi, scene, hardware, rows, per_pass,
                                             (seed * passes + p) * len(chunks) + k, hole_mm, sub)
                bar.update()
            if film_px_per_cell is not None:        # the photograph: a running sum over passes
                scaled = total * (sub * sub * exposure(cfg, conventional) / (per_pass * transmission * passes))
                film = scaled if film is None else film + scaled
                total = total.reshape(h, sub, w, sub, 3).sum(axis=(1, 3))
            estimates.append(total / (per_pass * transmission))
        bar.close()
    return Photograph(film=film, spp=per_pass * passes, passes=passes, seconds=time.perf_counter() - start,
                      variant=mi.variant(), **pass_statistics(np.stack(estimates), grey=pattern.ndim == 2))
