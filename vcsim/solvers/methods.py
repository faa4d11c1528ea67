"""The one entry point of every solve: Eq. 7.4 on any operator (:func:`solve`), and every method
``vcsim solve`` offers judged one way (:func:`solve_method`).

:func:`solve` solves the light-field prefilter (thesis Eq. 7.4) on a
:class:`~vcsim.projection.LightFieldProjection`, a :class:`~vcsim.projection.StackedProjection`,
or a chromatic eye's :class:`~vcsim.projection.ChannelProjection` (channel by channel).
:func:`solve_method` runs the light-field prefilter, the ray-traced predistortion, and the
comparison methods for conventional and multilayer displays (thesis chs. 4-5), each judged by
:func:`evaluate`'s rule on the same cells (:func:`vcsim.projection.judged_cells`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.hardware import build_hardware
from vcsim.images import metrics
from vcsim.images.patterns import colour_target, scaled_target, uncorrected_pattern
from vcsim.optics import geometry_report
from vcsim.optics.regime import regime_flags
from vcsim.projection import ChannelProjection, LightFieldProjection, judged_cells, projection_for
from vcsim.solvers.backends import backend_for
from vcsim.solvers.channels import solve_channels
from vcsim.solvers.lightfield import METHODS, SolveResult


def solve(P, target: np.ndarray, *, bias: float = 0.0, method: str = "fast",
          progress: bool = False, **options) -> SolveResult:
    """Solve Eq. 7.4, min ||(i + b)/(1 + b) - P l||^2 subject to 0 <= l <= 1, by ``method``.

    Parameters
    ----------
    P : LightFieldProjection, StackedProjection or ChannelProjection
        The operator from panel pixels to perceived cells (a chromatic eye's ChannelProjection is
        solved channel by channel).
    target : (h, w) or (h, w, 3) array
        The target i at the light-field resolution, linear radiance in [0, 1].
    bias : float
        The bias b >= 0 of Eq. 7.4 (lifts the target to trade contrast for fit).
    method : ``"fast"`` or ``"lbfgsb"``
        Accelerated projected gradient (FISTA, diagonally preconditioned) or SciPy's L-BFGS-B
        (the seed's). Both stop when 10 iterations gained < 0.01 dB.
    progress : bool
        Show a progress bar on a terminal for solves over a second.

    Returns
    -------
    SolveResult
        ``pattern`` (panel-shaped, in [0, 1]), ``perceived`` = P l, ``goal`` = (i + b)/(1 + b),
        ``objective`` (mean squared residual), ``iterations``, ``seconds``, ``method``.

    References
    ----------
    Huang, thesis Eq. 7.4; Beck & Teboulle (2009), FISTA.
    """
    if method not in METHODS:
        raise VcsimError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    if isinstance(P, ChannelProjection):           # a chromatic eye: one grey solve per channel
        return solve_channels(P, target, solve, bias=bias, method=method, progress=progress, **options)
    return METHODS[method](P, scaled_target(target, bias), progress=progress, **options)


SINGLE_LAYER_METHODS = ("inverse", "wiener", "richardson-lucy", "gradient-prior")
SOLVE_METHODS = (*METHODS, *SINGLE_LAYER_METHODS, "multilayer", "predistortion")
LAYERED_METHODS = (*SINGLE_LAYER_METHODS, "multilayer")
DEFAULT_ITERATIONS = 30     # Richardson-Lucy and gradient-prior iterations


def _judged(shown: np.ndarray, reference: np.ndarray, mask: np.ndarray, **extra) -> dict:
    """The report row of one perceived image: objective over all cells, metrics over ``mask``."""
    return {"objective": float(np.mean((shown - reference) ** 2)), **metrics.report(shown, reference, mask),
            **extra}


def evaluate(P: LightFieldProjection, result: SolveResult, target: np.ndarray):
    """Report of a light-field solve and of the uncorrected baseline (the target shown as is).

    Returns ``(report, uncorrected_perceived)``. The prefiltered image is judged against the
    scaled target it aims at (Eq. 7.4), the uncorrected one against the target; both over
    :func:`vcsim.projection.judged_cells`. ``objective`` is the mean squared residual over all
    cells. ``flags`` names the ill-posed regimes the display and eye are in
    (:func:`vcsim.optics.regime.regime_flags`).
    """
    mask = judged_cells(P)
    shown = P.apply(uncorrected_pattern(target, P.cfg.mask.pixels_per_pinhole)).astype(np.float64)
    corrected = {"objective": result.objective, **metrics.report(result.perceived, result.goal, mask),
                 "iterations": result.iterations, "seconds": result.seconds}
    uncorrected = _judged(shown, target, mask, iterations=0, seconds=0.0)
    return {**corrected, "flags": regime_flags(P.cfg), "uncorrected": uncorrected}, shown


def diffraction_comparison(source, target: np.ndarray, *, bias: float = 0.0, method: str = "fast",
                           wave_result: SolveResult | None = None, operators: tuple | None = None,
                           progress: bool = False) -> dict:
    """What the holes' diffraction costs a prefilter, and how much a wave-aware solve wins back.

    Solves Eq. 7.4 with the geometric operator and with the wave operator (``operators``, if given,
    are those two; ``wave_result``, if given, is the wave solve), and judges both by the wave model
    (what the diffracting display shows), on the wave model's judged cells (a subset of the
    geometric ones), against the scaled target:

    * ``psnr_db_geometric_self``: the geometric solve as its own (geometric) model predicts it;
    * ``psnr_db_geometric_judged_wave``: the same pattern seen through the diffracting holes;
    * ``psnr_db_wave_aware``: the wave-aware solve, seen through them;
    * ``lost_db`` = self - judged_wave (what ignoring diffraction costs), ``won_back_db`` =
      wave_aware - judged_wave; Michelson contrasts likewise; ``throughput``: the mask's open
      fraction.

    ``source``: the :class:`~vcsim.hardware.Hardware` (or its configuration); both optics models
    of its mask see the same eye.
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    P_geo, P_wave = operators or (projection_for(hardware.with_optics("none")),
                                  projection_for(hardware.with_optics("wave")))
    mask = judged_cells(P_wave)
    target = colour_target(cfg, target)
    geo = solve(P_geo, target, bias=bias, method=method, progress=progress)
    aware = wave_result or solve(P_wave, target, bias=bias, method=method, progress=progress)
    seen = P_wave.apply(geo.pattern).astype(np.float64)
    rows = {"geometric_self": geo.perceived, "geometric_judged_wave": seen, "wave_aware": aware.perceived}
    out = {f"psnr_db_{name}": metrics.psnr_db(image, geo.goal, mask) for name, image in rows.items()}
    out.update({f"contrast_{name}": metrics.michelson_contrast(image, mask) for name, image in rows.items()})
    out["lost_db"] = out["psnr_db_geometric_self"] - out["psnr_db_geometric_judged_wave"]
    out["won_back_db"] = out["psnr_db_wave_aware"] - out["psnr_db_geometric_judged_wave"]
    out["throughput"] = geometry_report(cfg)["mask_open_fraction"]
    out["judged_cells"] = int(mask.sum())
    return out


@dataclass
class MethodOutcome:
    """What :func:`solve_method` produced.

    ``display``: what ``pattern`` is (a panel pattern behind the mask, or an image for a
    conventional display, or the sum of multilayer images); ``perceived``: what the eye sees of
    it; ``layers``: the multilayer images (else empty); ``report``: metrics of the result and of
    ``uncorrected`` (the target shown as is), iterations, seconds, regime ``flags``.
    """

    method: str
    display: str
    pattern: np.ndarray
    perceived: np.ndarray
    report: dict
    layers: list[np.ndarray] = field(default_factory=list)


def solve_method(source, target: np.ndarray, method: str = "fast", *, bias: float = 0.0,
                 layers: int = 2, virtual: bool = False, partition: str = "winner-take-all",
                 threshold: float = 0.05, snr: float = 100.0, iterations: int | None = None,
                 negative_light: bool = False, progress: bool = False, backend: str | None = "numpy") -> MethodOutcome:
    """Solve ``target`` (light-field resolution, linear, [0, 1]) for ``cfg`` by ``method``.

    Parameters
    ----------
    source : the display and eye: a :class:`~vcsim.hardware.Hardware` or its configuration.
    target : (h, w[, 3]) array at the light-field resolution.
    method : one of :data:`SOLVE_METHODS`: ``fast``/``lbfgsb`` (light-field prefilter, Eq. 7.4),
        ``predistortion`` (Pamplona et al. 2012), ``inverse``/``wiener``/``richardson-lucy``/
        ``gradient-prior`` (single-layer prefilter, Eqs. 4.2-4.4), ``multilayer`` (ch. 5).
    bias : bias b of Eq. 7.4 (light-field prefilter only).
    layers, virtual, partition : multilayer: layer count, virtual layers (thesis 6.1.3),
        frequency partition (Eq. 5.11 ``winner-take-all`` or Eqs. 5.14-5.15 ``fractional``).
    threshold : floor on |MTF| of the inverse filter and multilayer (Eq. 4.2).
    snr : Wiener signal-to-noise ratio (Eq. 4.4).
    iterations : Richardson-Lucy / gradient-prior iterations (default :data:`DEFAULT_ITERATIONS`).
    negative_light : single-layer / multilayer: skip the min-max normalisation (Eq. 4.5).
    backend : where ``fast`` iterates (:mod:`vcsim.solvers.backends`; None: the fastest available).

    Returns
    -------
    :class:`MethodOutcome`, judged on :func:`vcsim.projection.judged_cells` of ``cfg``.
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    if method not in SOLVE_METHODS:
        raise VcsimError(f"unknown method {method!r} (known: {', '.join(SOLVE_METHODS)})")
    if negative_light and method not in LAYERED_METHODS:
        raise VcsimError("negative light applies to the single-layer and multilayer methods only")
    if bias != 0 and method not in METHODS:
        raise VcsimError(f"a bias applies to light-field prefiltering ({', '.join(METHODS)}), not {method}")
    if layers < 1:
        raise VcsimError(f"a multilayer display needs at least 1 layer (got {layers})")
    backend = backend_for(method, backend)
    if iterations is not None and iterations < 1:
        raise VcsimError(f"iterations must be >= 1 (got {iterations})")
    if cfg.eye.chromatic and method not in METHODS:
        raise VcsimError(f"a chromatic eye is solved by light-field prefiltering ({', '.join(METHODS)}), not {method}")
    if method in LAYERED_METHODS:
        return _solve_layered(cfg, target, method, layers=layers, virtual=virtual, partition=partition,
                              threshold=threshold, snr=snr, iterations=iterations, negative_light=negative_light)
    P = projection_for(hardware)
    judged_cells(P)                                   # refuse a display too small to judge, before solving
    compared = cfg.optics.diffraction == "wave" and method in METHODS   # beside the geometric solve:
    try:
        P_geo = projection_for(hardware.with_optics("none")) if compared else None   # built (or refused) first
    except VcsimError as refused:
        raise VcsimError(f"the diffraction comparison's geometric operator: {refused}") from None
    target = colour_target(cfg, target)
    if method == "predistortion":
        from vcsim.solvers.predistortion import solve_predistortion
        result = solve_predistortion(P, target)
    else:
        result = solve(P, target, bias=bias, method=method, progress=progress,
                       **({"backend": backend} if method == "fast" else {}))
    report, _ = evaluate(P, result, target)
    if compared:
        report["diffraction"] = diffraction_comparison(hardware, target, bias=bias, method=method,
                                                       wave_result=result, operators=(P_geo, P), progress=progress)
    display = (f"light-field display: a {cfg.panel.width_px}x{cfg.panel.height_px} panel pattern behind the "
               f"pinhole mask ({cfg.mask.pixels_per_pinhole}x{cfg.mask.pixels_per_pinhole} views per pinhole)")
    return MethodOutcome(method, display, result.pattern, result.perceived,
                         {"method": method, "display": display, **report})


def _solve_layered(cfg: DisplayConfig, target: np.ndarray, method: str, *, layers: int, virtual: bool,
                   partition: str, threshold: float, snr: float, iterations: int | None,
                   negative_light: bool) -> MethodOutcome:
    """The conventional-display and multilayer methods (thesis chs. 4-5), judged like Eq. 7.4's."""
    from vcsim.solvers.singlelayer import blur_diameter_px, perceived, solve_conventional
    h, w = cfg.lightfield_height, cfg.lightfield_width
    mask = judged_cells(cfg)
    blur = blur_diameter_px(cfg)
    images: list[np.ndarray] = []
    extra: dict = {}
    if method == "multilayer":
        from vcsim.solvers.multilayer import solve_multilayer
        result = solve_multilayer(cfg, target, n_layers=layers, virtual=virtual, partition=partition,
                                  threshold=threshold, negative_light=negative_light)
        images = list(result.layers)
        kind = "virtual layers synthesised by the light-field display" if virtual else "physical emissive layers"
        display = (f"multilayer display: {layers} {kind} at "
                   f"{', '.join(f'{layer.distance_mm:.1f}' for layer in result.stack)} mm from the eye, each a "
                   f"{w}x{h} image at the light-field resolution (angular pitch of {cfg.pinhole_pitch_mm:g} mm "
                   f"at {cfg.eye.distance_mm:g} mm); not a panel pattern")
        pattern, used = np.sum(images, axis=0), 0
        extra["layers_mm"] = [layer.distance_mm for layer in result.stack]
    else:
        used = iterations or (DEFAULT_ITERATIONS if method in ("richardson-lucy", "gradient-prior") else 0)
        options = {"threshold": threshold, "snr": snr, "negative_light": negative_light}
        if used:
            options["iterations"] = used
        result = solve_conventional(cfg, target, method, **options)
        display = (f"conventional display: a {w}x{h} image at the light-field resolution (pixel pitch "
                   f"{cfg.pinhole_pitch_mm:g} mm), shown without a mask; not a panel pattern")
        pattern = result.pattern
    seen, shown = result.perceived, perceived(target, blur)
    report = {"method": method, "display": display, "blur_px": blur,
              **_judged(seen, target, mask, iterations=used, seconds=result.seconds),
              "flags": list(result.flags),
              "uncorrected": _judged(shown, target, mask, iterations=0, seconds=0.0), **extra}
    return MethodOutcome(method, display, pattern, seen, report, images)


def format_outcome(outcome: MethodOutcome) -> str:
    """``vcsim solve``'s text: what the pattern is for, the result beside the uncorrected baseline,
    and, with the wave model, what diffraction costs a geometric prefilter."""
    report = outcome.report
    label = {"fast": "prefiltered", "lbfgsb": "prefiltered", "predistortion": "predistorted"}.get(outcome.method,
                                                                                                 outcome.method)
    lines = [f"pattern for the {outcome.display}",
             f"{'':<14}{'objective':>12}{'PSNR dB':>10}{'contrast':>10}{'SSIM':>8}{'iters':>7}{'s':>8}"]
    for name, row in ((label, report), ("uncorrected", report["uncorrected"])):
        lines.append(f"{name[:14]:<14}{row['objective']:>12.4e}{row['psnr_db']:>10.2f}{row['contrast']:>10.3f}"
                     f"{row['ssim']:>8.3f}{row['iterations']:>7d}{row['seconds']:>8.2f}")
    if "diffraction" in report:
        d = report["diffraction"]
        lines.append(f"diffraction: a geometric prefilter, {d['psnr_db_geometric_self']:.2f} dB by its own model, "
                     f"shows {d['psnr_db_geometric_judged_wave']:.2f} dB through the diffracting holes; this "
                     f"wave-aware one {d['psnr_db_wave_aware']:.2f} dB ({d['won_back_db']:+.2f} dB of the "
                     f"{d['lost_db']:.2f} dB lost won back)")
    return "\n".join(lines)
