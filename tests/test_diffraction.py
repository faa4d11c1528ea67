"""The wave model of the pinholes (``optics.diffraction = "wave"``): its kernel and its operator's contract.

The accuracy against an independent brute-force scalar-diffraction simulation is in
``tests/test_wave_accuracy.py``; here: the closed forms against SciPy and numerical integration,
and the operator's contract (white level, adjoint, lambda -> 0, Kronecker terms = explicit matrix).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.integrate

from vcsim.config import OpticsConfig, load_config
from vcsim.errors import VcsimError
from vcsim.hardware import Hardware, build_hardware
from vcsim.optics.wave import _sinc2_potential_exact, sinc2_potential, strip_widths
from vcsim.projection import LightFieldProjection, Quadrature, assembly, interior_cells
from vcsim.projection.wave_tables import Wave

CROP = ["panel.width_px=120", "panel.height_px=100"]


def wave(cfg, nm: float | None = None):
    """``cfg``'s hardware with the wave model, its light at ``nm`` (any value: the eye, built at the
    config's own wavelength, is the same thin lens; only the holes' diffraction sees the light's)."""
    light = cfg.eye if nm is None else dataclasses.replace(cfg.eye, wavelength_nm=nm)
    return Hardware(dataclasses.replace(cfg, optics=OpticsConfig("wave"), eye=light), build_hardware(cfg).eye)


def test_potential_table_matches_scipy_and_its_asymptote():
    z = np.concatenate([np.linspace(0, 5, 5001), np.geomspace(5, 1e6, 4000), -np.geomspace(1e-6, 300, 500)])
    np.testing.assert_allclose(sinc2_potential(z), _sinc2_potential_exact(z), rtol=0, atol=3e-8)


def test_potential_is_the_second_antiderivative_of_the_unit_sinc2_kernel():
    """Psi'' = (1 - cos z) / (pi z^2), Psi(0) = Psi'(0) = 0, by quadrature (not by the formula)."""
    kernel = lambda t: (1 - math.cos(t)) / (math.pi * t * t) if t else 1 / (2 * math.pi)  # noqa: E731
    for z in (0.3, 2.0, 7.5, 40.0):
        first = lambda u: scipy.integrate.quad(kernel, 0, u, limit=400)[0]  # noqa: E731
        second = scipy.integrate.quad(first, 0, z, limit=400)[0]
        assert abs(second - float(_sinc2_potential_exact(z))) < 1e-7 * max(1.0, z)


def test_strip_kernels_sum_to_the_holes_fraunhofer_pattern():
    """Integrated over the whole hole the strips' kernels are sinc^2(s theta / lambda) (per unit x)."""
    s, k = 0.075, 2 * math.pi / 555e-6
    theta = np.linspace(-0.05, 0.05, 2000)                                  # (not 0: 1 - cos cancels there)
    edges = np.linspace(-s / 2, s / 2, 9)
    total = 0.0
    for (w0, w1), lo, hi in zip(strip_widths(edges, s), edges[:-1], edges[1:]):
        unit = lambda b: b * (1 - np.cos(b * theta)) / (math.pi * (b * theta) ** 2) if b else 0 * theta  # noqa: E731
        total = total + (hi - lo) * (w0 * unit(k * w0) - w1 * unit(k * w1)) / (w0 - w1)
    fraunhofer = s * s / 555e-6 * np.sinc(s * theta / 555e-6) ** 2       # |FT rect|^2 / lambda: mass s
    np.testing.assert_allclose(total, fraunhofer, rtol=1e-9, atol=1e-9 * fraunhofer.max())


def test_strip_weight_is_the_wigner_double_integral():
    """The weight of a hole piece [a, b] for a pixel [X0, X1], by brute-force quadrature of the
    hole's Wigner distribution sin(kappa t w(x)) / (pi t), averaged over the strip as the model does."""
    s, kappa = 0.075, 3000.0
    edges = np.linspace(-s / 2, s / 2, 5)
    (w0, w1), lo, hi = strip_widths(edges, s)[1], edges[1], edges[2]            # the strip -s/4 .. 0
    a, b, X0, X1 = lo + 0.004, hi - 0.002, -0.03, 0.012

    def phi(t):
        out = sinc2_potential(kappa * w0 * t) - (sinc2_potential(kappa * w1 * t) if w1 else 0.0)
        return out / (kappa * (w0 - w1))
    model = phi(X1 - a) - phi(X1 - b) - phi(X0 - a) + phi(X0 - b)

    xs = np.linspace(lo, hi, 201)                    # strip positions x' (converged to 3e-6 of b - a)
    w = s - 2 * np.abs(xs)
    x = np.linspace(a, b, 151)[:, None, None]
    X = np.linspace(X0, X1, 1501)[None, :, None]
    t = X - x
    t = np.where(t == 0, 1e-12, t)
    density = np.trapezoid(np.sin(kappa * t * w) / (math.pi * t), xs, axis=2) / (hi - lo)
    brute = np.trapezoid(np.trapezoid(density, X[0, :, 0], axis=1), x[:, 0, 0])
    assert abs(model - brute) < 2e-4 * (b - a)


@pytest.mark.parametrize("overrides", [[], ["spacer.index=1.49"], ["eye.offset_x_mm=3", "eye.offset_y_mm=-2"],
                                       ["panel.fill_factor=0.6"]])
def test_white_level_and_adjoint(overrides):
    cfg = wave(load_config("ipod-touch4", CROP + overrides))
    P = LightFieldProjection(cfg, dtype=np.float64)
    white = P.apply(np.ones(P.pattern_shape))
    inside = P.interior()
    assert inside.sum() >= 9
    if cfg.panel.fill_factor == 1:
        np.testing.assert_allclose(white[inside], 1.0, atol=1e-12)
    else:             # emitting gaps: 1 on average (the hole's centre passes the pixel grid's fundamental)
        assert abs(white[inside].mean() - 1.0) < 0.02
    rng = np.random.default_rng(3)
    x, y = rng.random(P.pattern_shape + (2,)), rng.random(P.perceived_shape + (2,))
    lhs, rhs = np.sum(P.apply(x) * y), np.sum(x * P.adjoint(y))
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs)


def test_kronecker_terms_equal_the_explicit_matrix():
    P = LightFieldProjection(wave(load_config("ipod-touch4", CROP)), dtype=np.float64)
    A = P.sparse()
    x = np.random.default_rng(4).random(P.pattern_shape)
    np.testing.assert_allclose(P.apply(x).ravel(), A @ x.ravel(), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(P.column_sums().ravel(), np.asarray(A.sum(axis=0)).ravel(), rtol=1e-12, atol=1e-14)


def test_short_wavelengths_give_the_geometric_operator():
    """lambda -> 0: the wave weights tend to the geometric ones, linearly in lambda."""
    cfg = load_config("ipod-touch4", CROP)
    G = LightFieldProjection(cfg, dtype=np.float64).sparse()
    scale = abs(G).max()
    misses = [abs(LightFieldProjection(wave(cfg, nm), dtype=np.float64).sparse() - G).max() / scale
              for nm in (555.0, 5.0, 0.05)]
    print("largest weight difference from the geometric operator, of the largest weight, at 555 / 5 / 0.05 nm:",
          " / ".join(f"{m:.3g}" for m in misses))
    assert misses[0] > 0.1                                          # diffraction matters at 555 nm ...
    assert misses[1] < misses[0] / 50 and misses[2] < misses[1] / 50  # ... and vanishes like lambda
    assert misses[2] < 1e-4


def _coupled_wave(cfg, monkeypatch, quadrature=None):
    """The wave operator of an eye coupling x and y, and the explicit matrix of its own tables
    (``fy Wt fx^T`` gathered per cell by :func:`assembly.pairs_to_csr`, no truncation)."""
    seen = {}
    coupled = assembly.KroneckerTerms.coupled.__func__

    def spy(cls, tx, ty, weight_t, *rest):
        seen.update(tx=tx, ty=ty, weight_t=weight_t)
        return coupled(cls, tx, ty, weight_t, *rest)
    monkeypatch.setattr(assembly.KroneckerTerms, "coupled", classmethod(spy))
    P = LightFieldProjection(wave(cfg), quadrature, dtype=np.float64)
    tx, ty = seen["tx"], seen["ty"]
    fx, fy = (t.length.reshape(t.valid.size, -1) for t in (tx, ty))
    return P, assembly.pairs_to_csr(P.cfg, tx, ty, fy @ (seen["weight_t"] @ fx.T))


def test_a_coupling_eye_keeps_the_contract_within_its_tolerance(monkeypatch):
    """Coma couples x and y: the operator is truncated Kronecker terms. White stays exactly white,
    the adjoint is exact, and it equals the explicit matrix of the same tables to a small fraction
    of what diffraction changes; a tighter tolerance takes more terms and comes closer."""
    cfg = load_config("ipod-touch4", CROP + ['eye.model="zernike"', "eye.zernike_um=[0,0,0,0,0,0,0,0.4]"])
    P, explicit = _coupled_wave(cfg, monkeypatch)
    terms = P.kronecker_terms
    assert terms is not None and 2 <= terms.terms < 512 and terms.discarded <= Quadrature().coupling_tolerance
    np.testing.assert_allclose(P.apply(np.ones(P.pattern_shape))[P.interior()], 1.0, atol=1e-12)
    rng = np.random.default_rng(5)
    x, y = rng.random(P.pattern_shape), rng.random(P.perceived_shape)
    assert abs(np.sum(P.apply(x) * y) - np.sum(x * P.adjoint(y))) <= 1e-12 * np.sum(P.apply(x) * y)
    np.testing.assert_allclose(P.sparse() @ x.ravel(), P.apply(x).ravel(), rtol=1e-10, atol=1e-14)  # L-BFGS-B's
    G = LightFieldProjection(cfg, dtype=np.float64)
    inside = P.interior()
    exact = (explicit @ x.ravel()).reshape(P.perceived_shape)
    effect = np.sqrt(np.mean((exact - G.apply(x))[inside] ** 2))              # what diffraction changes
    miss = {}
    for tolerance in (1e-3, 1e-5, 1e-8):
        Q, _ = _coupled_wave(cfg, monkeypatch, Quadrature(coupling_tolerance=tolerance))
        miss[tolerance] = (Q.kronecker_terms.terms, np.sqrt(np.mean((Q.apply(x) - exact)[inside] ** 2)) / effect)
    print("terms and RMS miss (of the diffraction effect) at tolerance 1e-3 / 1e-5 / 1e-8:", miss)
    assert miss[1e-3][0] < miss[1e-5][0] < miss[1e-8][0]
    assert miss[1e-3][1] < 1e-2 and miss[1e-5][1] < 1e-3 and miss[1e-8][1] < 1e-6
    assert miss[1e-5][1] < miss[1e-3][1] / 10 and miss[1e-8][1] < miss[1e-5][1] / 10


@pytest.mark.parametrize("tolerance", [-1e-4, float("nan")])
def test_a_coupling_tolerance_below_zero_is_refused(tolerance):
    cfg = load_config("ipod-touch4", CROP + ['eye.model="zernike"', "eye.zernike_um=[0,0,0,0,0,0,0,0.4]"])
    with pytest.raises(VcsimError, match="coupling_tolerance must be a number >= 0"):
        LightFieldProjection(wave(cfg), Quadrature(coupling_tolerance=tolerance))


def test_a_coupling_eye_tends_to_the_geometric_operator(monkeypatch):
    """lambda -> 0 for an eye coupling x and y (the eye refuses such a wavelength: shorten the wave's own)."""
    cfg = load_config("ipod-touch4", CROP + ['eye.model="zernike"', "eye.zernike_um=[0,0,0,0,0,0,0,0.4]"])
    G = LightFieldProjection(cfg, dtype=np.float64).sparse()
    of = Wave.of.__func__
    monkeypatch.setattr(Wave, "of", classmethod(
        lambda cls, c, q: dataclasses.replace(of(cls, c, q), k=of(cls, c, q).k * 1e4)))
    short = LightFieldProjection(wave(cfg), dtype=np.float64).sparse()
    assert abs(short - G).max() < 1e-4 * abs(G).max()


def test_more_strips_converge():
    cfg = wave(load_config("ipod-touch4", CROP))
    x = np.random.default_rng(6).random(cfg.panel.height_px * cfg.panel.width_px).reshape(100, 120)
    seen = {n: LightFieldProjection(cfg, Quadrature(diffraction_strips=n), dtype=np.float64).apply(x)
            for n in (2, 4, 8, 16)}
    inside = interior_cells(cfg)
    step = [np.sqrt(np.mean((seen[a] - seen[b])[inside] ** 2)) for a, b in ((2, 4), (4, 8), (8, 16))]
    print("RMS change (of white) from 2 to 4, 4 to 8, 8 to 16 strips:", " / ".join(f"{v:.2e}" for v in step))
    assert step[1] < step[0] / 1.5 and step[2] < step[1] / 1.5
    assert step[1] < 2e-3 and step[2] < 5e-4        # the default 4 strips: within 0.15 % of 16 (of white)


def test_odd_strips_are_refused():
    with pytest.raises(VcsimError, match="even number of hole strips"):
        LightFieldProjection(wave(load_config("ipod-touch4", CROP)), Quadrature(diffraction_strips=3))


def test_geometric_default_is_untouched():
    cfg = load_config("ipod-touch4", CROP)
    assert cfg.optics == OpticsConfig() and "optics" not in cfg.to_dict()
    assert LightFieldProjection(cfg).wave is None
    again = load_config("ipod-touch4", CROP + ["optics.diffraction=wave"])
    assert again.optics.diffraction == "wave" and again.to_dict()["optics"] == {"diffraction": "wave"}


def test_the_kronecker_non_zero_bound_does_not_overflow():
    """The bound on the explicit matrix is summed in int64: int32 row pointers of 2 terms whose
    products pass 2^31 (a 2560^2-pixel tablet's are ~1e9 each) give the exact sum, not a wrapped one."""
    h = w = 2
    per_term = 60_000
    ay = np.arange(0, 2 * h + 1, dtype=np.int32) * np.int32(per_term // h)      # R = 2 terms of h rows
    ax = np.arange(0, 2 * w + 1, dtype=np.int32) * np.int32(per_term // w)
    assert assembly.kronecker_nnz_bound(ay, ax, h, w) == 2 * per_term**2 > 2**31
    P = LightFieldProjection(load_config("ipod-touch4", ["panel.width_px=100", "panel.height_px=80",
                                                         "optics.diffraction=wave"]))
    terms = P.kronecker_terms
    assert terms.nnz_bound == sum(terms.ay[r * 16:(r + 1) * 16].nnz * terms.ax[r * 20:(r + 1) * 20].nnz
                                  for r in range(terms.terms))


def test_the_camera_presets_coupled_wave_operator_keeps_few_terms():
    """The ipod-touch4-camera preset (a singlet: spherical aberration couples x and y weakly): its
    truncated terms at 1e-4 / 1e-5 / 1e-6 against a 1e-9 truncation (within 1e-9 of the explicit
    matrix), on a pattern prefiltered for the geometric eye and on a random one, as a share of what
    diffraction changes (the figures of docs/diffraction.md)."""
    from vcsim.images.targets import make_target
    from vcsim.solvers.lightfield import solve_fast
    cfg = load_config("ipod-touch4-camera", ["eye.field=on-axis", "optics.diffraction=wave"])
    geometric = LightFieldProjection(cfg.replace("optics", diffraction="none"), dtype=np.float64)
    h, w = geometric.perceived_shape
    patterns = {"prefiltered": solve_fast(geometric, 0.1 + 0.8 * make_target("camera", w, h)).pattern,
                "random": np.random.default_rng(7).random(geometric.pattern_shape)}
    reference = LightFieldProjection(cfg, Quadrature(coupling_tolerance=1e-9), dtype=np.float64)
    inside = reference.interior()
    seen = {}
    for tolerance in (1e-4, 1e-5, 1e-6):
        P = LightFieldProjection(cfg, Quadrature(coupling_tolerance=tolerance), dtype=np.float64)
        misses = []
        for x in patterns.values():
            exact = reference.apply(x)
            misses.append(np.sqrt(np.mean((P.apply(x) - exact)[inside] ** 2)
                                  / np.mean((exact - geometric.apply(x))[inside] ** 2)))
        seen[tolerance] = (P.kronecker_terms.terms, *misses)
    print(f"camera preset ({reference.kronecker_terms.terms} terms at 1e-9): terms and miss of the diffraction "
          "effect (prefiltered, random) at 1e-4 / 1e-5 / 1e-6:",
          " / ".join(f"{t} ({a:.2g}, {b:.2g})" for t, a, b in seen.values()))
    terms = [seen[t][0] for t in (1e-4, 1e-5, 1e-6)]
    assert terms == sorted(terms) and terms[0] <= 12 and terms[-1] < reference.kronecker_terms.terms
    assert all(seen[t][1] < 10 * t and seen[t][2] < 10 * t for t in seen)
