"""Physically based photographs of the hardware with Mitsuba 3 (the validation half of vcsim).

:func:`use_variant` picks and checks a Mitsuba variant: ``llvm_ad_rgb`` on the CPU by default,
``cuda_ad_rgb`` when a GPU is present, ``scalar_rgb`` as a last resort. Dr.Jit's LLVM back-end
needs a working libLLVM: LLVM 14 is refused and 15/16 abort at the first render on this code
("Cannot select: f32 = fminimum"); Debian's ``libllvm19`` works. Without one, vcsim says so in a
line instead of crashing.

The eye models other than the thin lens are vcsim's Python sensor plugins ``zernike_eye`` and
``schematic_eye`` (:mod:`vcsim.render.sensors`), registered by :func:`use_variant` and, when a
Mitsuba variant is already set, by ``import vcsim.render`` itself (:func:`register_plugins`): scenes
that use them load only after ``import vcsim.render`` -- the ``mitsuba`` command alone cannot load
Python plugins.
"""

from __future__ import annotations

from vcsim.errors import VcsimError, one_line

VARIANTS = ("llvm_ad_rgb", "cuda_ad_rgb", "scalar_rgb")
_LLVM_HINT = ("install a working LLVM (Debian: apt-get install libllvm19) or set DRJIT_LIBLLVM_PATH, "
              "or use the scalar_rgb variant")


MIN_LLVM = (17, 0, 0)


def _llvm_ok() -> bool:
    """A libLLVM that Dr.Jit loaded and that renders (>= 17; 15 and 16 abort in Mitsuba 3.6+)."""
    import drjit as dr
    return bool(dr.has_backend(dr.JitBackend.LLVM)) and tuple(dr.detail.llvm_version()) >= MIN_LLVM


def _cuda_ok() -> bool:
    import drjit as dr
    return bool(dr.has_backend(dr.JitBackend.CUDA))


def default_variant() -> str:
    """``cuda_ad_rgb`` with a GPU, else ``llvm_ad_rgb`` with a usable LLVM, else ``scalar_rgb``."""
    if _cuda_ok():
        return "cuda_ad_rgb"
    return "llvm_ad_rgb" if _llvm_ok() else "scalar_rgb"


def use_variant(variant: str | None = None):
    """Import Mitsuba with ``variant`` (default: :func:`default_variant`) and return the module."""
    try:
        import mitsuba as mi
    except ImportError as exc:
        if isinstance(exc.__context__, KeyboardInterrupt):      # Ctrl-C while Mitsuba loads
            raise KeyboardInterrupt from None
        import importlib.util
        if importlib.util.find_spec("mitsuba") is None:
            raise VcsimError("Mitsuba 3 is not installed; pip install mitsuba") from None
        raise VcsimError(f"Mitsuba 3 is installed but failed to load: {one_line(exc)}") from None
    variant = default_variant() if variant is None else variant
    if variant not in VARIANTS:
        raise VcsimError(f"unknown Mitsuba variant {variant!r} (known: {', '.join(VARIANTS)})")
    if variant.startswith("llvm") and not _llvm_ok():
        raise VcsimError(f"Mitsuba variant {variant} needs LLVM >= 17, and Dr.Jit found none usable: {_LLVM_HINT}")
    if variant.startswith("cuda") and not _cuda_ok():
        raise VcsimError(f"Mitsuba variant {variant} needs a CUDA GPU and none was found")
    if variant not in mi.variants():
        raise VcsimError(f"this Mitsuba build has no variant {variant} (it has: {', '.join(mi.variants())})")
    mi.set_variant(variant)
    register_plugins(mi)
    return mi


def register_plugins(mi=None) -> None:
    """Register vcsim's Python sensors (``zernike_eye``, ``schematic_eye``, :mod:`vcsim.render.sensors`)
    for Mitsuba's current variant. :func:`use_variant` calls it, and so does ``import vcsim.render``
    when a variant is already set: scenes with those sensors load only after that (the ``mitsuba``
    command alone cannot load Python plugins)."""
    from vcsim.render.sensors import register
    register(mi)


ESTIMATORS = ("holes", "film")
DEFAULT_SAMPLES = {"holes": 1024, "film": 256}     # rays per cell; samples per film pixel


def check_render(cfg, *, estimator: str = "holes", samples: int | None = None, passes: int = 8,
                 film_px_per_cell: int = 3, holes_film: bool = False) -> None:
    """Refuse (one line) a render :func:`render_perceived` would refuse, before any other work:
    an unknown estimator, too few samples or passes, rays or a film beyond memory."""
    from vcsim.render.holes import check_hole_sampling
    from vcsim.render.photo import check_photograph
    if estimator not in ESTIMATORS:
        raise VcsimError(f"unknown estimator {estimator!r} (known: {', '.join(ESTIMATORS)})")
    if passes < 2:
        raise VcsimError(f"at least 2 passes are needed for the variance estimate (got {passes})")
    samples = DEFAULT_SAMPLES[estimator] if samples is None else samples
    if estimator == "holes":
        check_hole_sampling(cfg, samples, passes, film_px_per_cell if holes_film else None)
    else:
        check_photograph(cfg, samples, passes, film_px_per_cell)


def render_perceived(cfg, pattern, *, estimator: str = "holes", samples: int | None = None, seed: int = 0,
                     passes: int = 8, conventional: bool = False, film_px_per_cell: int = 3,
                     variant: str | None = None, progress: bool = True, holes_film: bool = False):
    """The rendered perceived image of ``pattern`` on ``cfg`` by ``estimator``.

    Parameters
    ----------
    cfg : DisplayConfig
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
    from vcsim.render.holes import render_through_holes
    from vcsim.render.photo import render_photograph
    if estimator not in ESTIMATORS:
        raise VcsimError(f"unknown estimator {estimator!r} (known: {', '.join(ESTIMATORS)})")
    if cfg.eye.chromatic:
        return _render_channels(cfg, pattern, estimator=estimator, samples=samples, seed=seed, passes=passes,
                                conventional=conventional, film_px_per_cell=film_px_per_cell, variant=variant,
                                progress=progress, holes_film=holes_film)
    samples = DEFAULT_SAMPLES[estimator] if samples is None else samples
    if estimator == "holes":
        return render_through_holes(cfg, pattern, rays_per_cell=samples, seed=seed, passes=passes,
                                    conventional=conventional, variant=variant, progress=progress,
                                    film_px_per_cell=film_px_per_cell if holes_film else None)
    return render_photograph(cfg, pattern, spp=samples, seed=seed, passes=passes, conventional=conventional,
                             film_px_per_cell=film_px_per_cell, variant=variant, progress=progress)


def _render_channels(cfg, pattern, *, seed: int, **options):
    """A chromatic eye's render: each colour channel rendered through that channel's eye
    (:func:`vcsim.config.channel_configs`), with its own seeds, and stacked back into RGB."""
    import numpy as np

    from vcsim.config import channel_configs
    from vcsim.images.patterns import as_rgb
    from vcsim.render.photo import Photograph
    rgb = as_rgb(pattern)
    photos = [render_perceived(channel, np.ascontiguousarray(rgb[..., c]), seed=seed * 3 + c, **options)
              for c, channel in enumerate(channel_configs(cfg))]

    def stack(name, axis):
        parts = [getattr(photo, name) for photo in photos]
        if any(part is None for part in parts):
            return None
        return np.stack([part.mean(axis=-1) if part.ndim == axis + 1 else part for part in parts], axis=axis)

    first = photos[0]
    return Photograph(film=stack("film", 2), perceived=stack("perceived", 2), variance=stack("variance", 2),
                      spp=first.spp, passes=first.passes, seconds=sum(p.seconds for p in photos),
                      variant=first.variant, pass_estimates=stack("pass_estimates", 3))


def _register_if_mitsuba_is_set() -> None:
    import sys
    mi = sys.modules.get("mitsuba")
    if mi is not None and callable(getattr(mi, "variant", None)) and mi.variant():
        register_plugins(mi)


_register_if_mitsuba_is_set()
