"""The rendered perceived image of a pattern by either estimator: hole sampling
(:mod:`vcsim.render.holes`) or the path-traced photograph (:mod:`vcsim.render.photo`), checked
before any work (:func:`check_render`), a chromatic eye rendered channel by channel."""

from __future__ import annotations

import numpy as np

from vcsim.errors import VcsimError
from vcsim.hardware import build_hardware
from vcsim.images.patterns import as_rgb
from vcsim.render.holes import check_hole_sampling, render_through_holes
from vcsim.render.photo import Photograph, check_photograph, render_photograph

ESTIMATORS = ("holes", "film")
DEFAULT_SAMPLES = {"holes": 1024, "film": 256}     # rays per cell; samples per film pixel


def _check_estimator(estimator: str) -> None:
    if estimator not in ESTIMATORS:
        raise VcsimError(f"unknown estimator {estimator!r} (known: {', '.join(ESTIMATORS)})")


def check_render(cfg, *, estimator: str = "holes", samples: int | None = None, passes: int = 8,
                 film_px_per_cell: int = 3, holes_film: bool = False) -> None:
    """Refuse (one line) a render :func:`render_perceived` would refuse, before any other work:
    an unknown estimator, too few samples or passes, rays or a film beyond memory."""
    _check_estimator(estimator)
    if passes < 2:
        raise VcsimError(f"at least 2 passes are needed for the variance estimate (got {passes})")
    samples = DEFAULT_SAMPLES[estimator] if samples is None else samples
    if estimator == "holes":
        check_hole_sampling(cfg, samples, passes, film_px_per_cell if holes_film else None)
    else:
        check_photograph(cfg, samples, passes, film_px_per_cell)


def render_perceived(source, pattern, *, estimator: str = "holes", samples: int | None = None, seed: int = 0,
                     passes: int = 8, conventional: bool = False, film_px_per_cell: int = 3,
                     variant: str | None = None, progress: bool = True, holes_film: bool = False):
    """The rendered perceived image of ``pattern`` on ``source``'s hardware by ``estimator``.

    Parameters
    ----------
    source : Hardware or DisplayConfig
        The hardware rendered (:func:`vcsim.hardware.build_hardware`); its eye is the one the
        renderer and the sensors ask.
    pattern : panel-shaped array, linear radiance in [0, 1].
    estimator : ``"holes"`` (hole sampling, :func:`vcsim.render.holes.render_through_holes`; ``samples``
        rays per cell) or ``"film"`` (a path-traced photograph, :func:`vcsim.render.photo.render_photograph`;
        ``samples`` per film pixel).
    samples : default :data:`DEFAULT_SAMPLES` of the estimator.
    seed, passes, conventional, film_px_per_cell, variant, progress : as the two renderers take them.
    holes_film : hole sampling also bins its rays into the photograph of the display area at
        ``film_px_per_cell``; the perceived image is the same either way.

    Returns
    -------
    :class:`vcsim.render.photo.Photograph`
    """
    _check_estimator(estimator)
    hardware = build_hardware(source)
    if hardware.cfg.eye.chromatic:
        return _render_channels(hardware, pattern, estimator=estimator, samples=samples, seed=seed, passes=passes,
                                conventional=conventional, film_px_per_cell=film_px_per_cell, variant=variant,
                                progress=progress, holes_film=holes_film)
    samples = DEFAULT_SAMPLES[estimator] if samples is None else samples
    if estimator == "holes":
        return render_through_holes(hardware, pattern, rays_per_cell=samples, seed=seed, passes=passes,
                                    conventional=conventional, variant=variant, progress=progress,
                                    film_px_per_cell=film_px_per_cell if holes_film else None)
    return render_photograph(hardware, pattern, spp=samples, seed=seed, passes=passes, conventional=conventional,
                             film_px_per_cell=film_px_per_cell, variant=variant, progress=progress)


def _render_channels(hardware, pattern, *, seed: int, **options):
    """A chromatic eye's render: each colour channel rendered through that channel's eye
    (:meth:`vcsim.hardware.Hardware.channels`), with its own seeds, and stacked back into RGB."""
    rgb = as_rgb(pattern)
    photos = [render_perceived(channel, np.ascontiguousarray(rgb[..., c]), seed=seed * 3 + c, **options)
              for c, channel in enumerate(hardware.channels())]

    def stack(name, axis):
        parts = [getattr(photo, name) for photo in photos]
        if any(part is None for part in parts):
            return None
        return np.stack([part.mean(axis=-1) if part.ndim == axis + 1 else part for part in parts], axis=axis)

    first = photos[0]
    return Photograph(film=stack("film", 2), perceived=stack("perceived", 2), variance=stack("variance", 2),
                      spp=first.spp, passes=first.passes, seconds=sum(p.seconds for p in photos),
                      variant=first.variant, pass_estimates=stack("pass_estimates", 3))
