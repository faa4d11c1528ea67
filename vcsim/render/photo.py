"""Photographs of the display and the perceived image they show (the contract's perceived grid).

A photograph is rendered in ``passes`` independent passes (Mitsuba seeds ``seed * passes + p``).
Each pass's film is mapped to the light-field cells: a film pixel is a square on the display
plane (:class:`vcsim.render.scene.Film`), the thin lens' inversion and magnification already
undone by that description, and each cell is the area-weighted mean of the film pixels that
overlap it (box integration, separable: ``Ay @ film @ Ax.T``). Dividing by the analytic exposure
(:func:`vcsim.render.scene.exposure`: open-area fraction of the mask times the spacer's Fresnel
transmission) makes a white pattern 1 in interior cells, like the analytic operator. The
perceived image is the mean over passes and its variance estimate is the variance of that mean
(sample variance over passes / passes), per cell.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.hardware import build_hardware
from vcsim.images.io import check_radiance
from vcsim.render.scene import Film, check_film_sensor, exposure, film_for, loaded_scene
from vcsim.render.variants import use_variant
from vcsim.util import memory
from vcsim.util.progress import progress_bar


@dataclass
class Photograph:
    """A rendered photograph and the perceived image it shows."""

    film: np.ndarray | None   # (H, W, 3) linear radiance, mean over passes (hole sampling: None, or
                              # with film_px_per_cell the display area's photograph from the same rays)
    perceived: np.ndarray     # (h, w) or (h, w, 3), exposure-normalised
    variance: np.ndarray      # variance of each perceived cell's estimate (same shape)
    spp: int                  # samples per film pixel, or rays per cell for hole sampling
    passes: int
    seconds: float
    variant: str
    pass_estimates: np.ndarray | None = None   # (passes, h, w[, 3]): each pass's perceived image


RAY_BYTES = 160      # Dr.Jit memory per sample in flight (ray, sampler state, film accumulation)


def overlap_weights(cell_edges: np.ndarray, pixel_edges: np.ndarray) -> np.ndarray:
    """(cells, pixels) matrix: length of each pixel interval inside each cell / cell width."""
    lo = np.maximum(cell_edges[:-1, None], pixel_edges[None, :-1])
    hi = np.minimum(cell_edges[1:, None], pixel_edges[None, 1:])
    return np.clip(hi - lo, 0, None) / np.diff(cell_edges)[:, None]


def film_to_perceived(cfg: DisplayConfig, film: Film, image: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Box-integrate a film image (H, W[, C]) over the light-field cells; divide by ``scale``."""
    kp = cfg.pinhole_pitch_mm
    cells_x = -cfg.width_mm / 2 + np.arange(cfg.lightfield_width + 1) * kp
    cells_y = np.arange(cfg.lightfield_height + 1) * kp - cfg.height_mm / 2   # down from the top
    ax = overlap_weights(cells_x, film.edges_x())
    ay = overlap_weights(cells_y, film.edges_y_down())
    return np.einsum("ir,rc...,jc->ij...", ay, image, ax, optimize=True) / scale


def check_photograph(source, spp: int, passes: int, film_px_per_cell: int = 3) -> Film:
    """Refuse (one line, before any work) too few samples, an eye the sensors do not model and a
    film or launch beyond memory; returns the film. ``source``: the hardware or its configuration."""
    if spp < passes:
        raise VcsimError(f"samples per pixel must be >= the number of passes ({passes}), got {spp}")
    hardware = build_hardware(source)
    check_film_sensor(hardware)
    film = film_for(hardware.cfg, film_px_per_cell)
    memory.require(RAY_BYTES * film.width * film.height * (spp // passes),
                   f"a {film.width}x{film.height} photograph at {spp // passes} samples per pixel per pass")
    return film


def render_photograph(source, pattern: np.ndarray, *, spp: int = 64, seed: int = 0, passes: int = 8,
                      conventional: bool = False, film_px_per_cell: int = 3, variant: str | None = None,
                      progress: bool = True) -> Photograph:
    """Render the display showing ``pattern`` (panel-sized, linear, [0, 1]) through the eye camera.

    ``spp`` is the total samples per film pixel, split over ``passes`` (at least 2, for the
    variance estimate). Deterministic for a given seed and variant.

    Parameters
    ----------
    source : Hardware or DisplayConfig
        The hardware photographed (:func:`vcsim.hardware.build_hardware`).
    pattern : (k h, k w[, 3]) array, linear radiance in [0, 1].
    spp, passes, seed : samples per film pixel in all, independent passes, render seed.
    conventional : a conventional display (no mask, no spacer).
    film_px_per_cell : film pixels per light-field cell on the display plane.
    variant : Mitsuba variant (default :func:`vcsim.render.default_variant`).

    Returns
    -------
    Photograph
        The film (mean over passes), the perceived cells (exposure-normalised), their variance and
        each pass's estimate.
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    check_pattern(cfg, pattern, passes)
    film = check_photograph(hardware, spp, passes, film_px_per_cell)
    mi = use_variant(variant)
    scale = exposure(cfg, conventional)
    start = time.perf_counter()
    films = []
    with loaded_scene(mi, hardware, pattern, conventional=conventional, film_px_per_cell=film_px_per_cell) as scene:
        bar = progress_bar(passes, "render", enabled=progress)
        for p in range(passes):
            films.append(np.array(mi.render(scene, seed=seed * passes + p, spp=spp // passes))[..., :3])
            bar.update()
        bar.close()
    stack = np.stack([film_to_perceived(cfg, film, f.astype(np.float64), scale) for f in films])
    return Photograph(film=np.mean(films, axis=0), spp=(spp // passes) * passes, passes=passes,
                      seconds=time.perf_counter() - start, variant=mi.variant(),
                      **pass_statistics(stack, grey=pattern.ndim == 2))


def pass_statistics(stack: np.ndarray, grey: bool) -> dict:
    """Mean over independent passes and the variance of that mean, per cell (grey: mean of RGB),
    and the passes themselves (``pass_estimates``, for convergence studies)."""
    if grey:
        stack = stack.mean(axis=-1)
    return {"perceived": stack.mean(axis=0), "variance": stack.var(axis=0, ddof=1) / len(stack),
            "pass_estimates": stack}


def check_pattern(cfg: DisplayConfig, pattern: np.ndarray, passes: int) -> None:
    """One-line errors for a pattern of the wrong size or out of range, and too few passes."""
    if passes < 2:
        raise VcsimError(f"at least 2 passes are needed for the variance estimate (got {passes})")
    want = (cfg.panel.height_px, cfg.panel.width_px)
    if pattern.shape[:2] != want:
        raise VcsimError(f"pattern is {pattern.shape[1]}x{pattern.shape[0]} but the panel is {want[1]}x{want[0]}")
    check_radiance(pattern, "pattern")
