"""The analytic operator with the Zernike and schematic eye models (``eye.model``).

The contract for a wavefront W over the pupil (README "The forward model", :mod:`vcsim.eyes`): the ray
from pupil point A through hole point X is perceived at P = X - (A - E)(1 - d_o/d_f) + d_o grad W(A - E)
(``Eye.landing``); refraction in the spacer depends on the geometric ray A -> X only. Checked here
against an independent forward-traced Monte Carlo that asks the eye package where each ray is seen.
"""

import math

import numpy as np
import pytest
from contract_reference import monte_carlo_perceived, small_config

from vcsim.eyes import ZernikeEye, eye_model
from vcsim.eyes import zernike as zk
from vcsim.hardware import build_hardware
from vcsim.projection import LightFieldProjection, Quadrature, interior_cells


def zernike_config(pinholes: int, coefficients: dict[int, float], *overrides: str):
    """The iPod optics cut to ``pinholes`` squared with a Zernike eye of OSA ``{j: c_j um}``."""
    c = [0.0] * (max(coefficients) + 1)
    for j, v in coefficients.items():
        c[j] = float(v)
    return small_config(pinholes, "eye.model=zernike", f"eye.zernike_um={c}", *overrides)


def interior_rms(a, b, inside):
    return float(np.sqrt(np.mean((a[inside] - b[inside]) ** 2)) / b[inside].mean())


def rng_pattern(P, seed=12345):
    return np.random.default_rng(seed).random(P.pattern_shape)


def hoa_mixture(rms_um: float = 0.25, seed: int = 7) -> dict[int, float]:
    """Random 3rd-5th order aberrations (OSA j = 6...20) scaled to an HOA RMS of ``rms_um``."""
    c = np.random.default_rng(seed).standard_normal(15)
    c *= rms_um / np.sqrt(np.sum(c**2))          # orthonormal basis: RMS = sqrt(sum c_j^2)
    return {6 + i: float(v) for i, v in enumerate(c)}


# ---- 5. the thin-lens default is unchanged, bit for bit --------------------------------------

#: The thin-lens operators built by the code before the eye models (commit 2228f02,
#: vcsim/projection.py), stored as CSR arrays (tests/data/thin_lens_operators_2228f02.npz).
THIN_LENS_REFERENCE = {
    "ipod-crop": ("ipod-touch4", (), (24, 20)),
    "ipod-acrylic-offaxis": ("ipod-touch4", ("spacer.index=1.49", "eye.offset_x_mm=6", "eye.offset_y_mm=-4",
                                             "eye.focus_mm=180"), (20, 16)),
    "tablet-round-fill": ("tablet-300ppi", ("mask.pinhole_shape=circle", "mask.pinhole_size_mm=0.2",
                                            "panel.fill_factor=0.7"), (12, 12)),
}


@pytest.mark.parametrize("case", THIN_LENS_REFERENCE)
def test_thin_lens_operator_is_the_pre_eye_model_one(case):
    """Same sparsity exactly, same values to 2 float32 ulps: bit for bit on the machine that stored
    them (x86-64, NumPy 2.4); NumPy's transcendental kernels may round an ulp apart on another CPU."""
    from pathlib import Path

    from vcsim.config import load_config
    name, overrides, crop = THIN_LENS_REFERENCE[case]
    cfg = load_config(name, list(overrides)).cropped(*crop)
    assert cfg.eye.model == "thin-lens"
    P = LightFieldProjection(cfg)
    assert P.eye is None                                   # the literal thin-lens path
    stored = np.load(Path(__file__).parent / "data" / "thin_lens_operators_2228f02.npz")
    np.testing.assert_array_equal(P.matrix.indptr, stored[f"{case}.indptr"])
    np.testing.assert_array_equal(P.matrix.indices, stored[f"{case}.indices"])
    np.testing.assert_array_max_ulp(P.matrix.data, stored[f"{case}.data"], maxulp=2)


#: Zernike operators built by the code before the eye across the field (commit 1d643f3).
ZERNIKE_REFERENCE = {
    "ipod-coma-spherical": ("ipod-touch4", ("eye.model=zernike",
                                            "eye.zernike_um=[0, 0, 0, 0, 0, 0, 0, 0.3, 0, 0, 0, 0, 0.2]"), (24, 20)),
    "ipod-cylinder-offaxis": ("ipod-touch4", ("eye.model=zernike", "eye.cylinder_d=-0.75", "eye.axis_deg=30",
                                              "eye.zernike_um=[0, 0, 0, 0, 0, 0, 0, 0, 0.2]", "eye.offset_x_mm=5"),
                              (20, 16)),
}


@pytest.mark.parametrize("case", ZERNIKE_REFERENCE)
def test_zernike_operator_is_the_one_before_the_field(case):
    """A Zernike eye without a field table keeps its operator (sparsity exactly, values to 2 ulps)."""
    from pathlib import Path

    from vcsim.config import load_config
    name, overrides, crop = ZERNIKE_REFERENCE[case]
    P = LightFieldProjection(load_config(name, list(overrides)).cropped(*crop))
    assert P.field is None                                 # the isoplanatic path
    stored = np.load(Path(__file__).parent / "data" / "zernike_operators_1d643f3.npz")
    np.testing.assert_array_equal(P.matrix.indptr, stored[f"{case}.indptr"])
    np.testing.assert_array_equal(P.matrix.indices, stored[f"{case}.indices"])
    np.testing.assert_array_max_ulp(P.matrix.data, stored[f"{case}.data"], maxulp=2)


# ---- 1. pure defocus is the thin lens with a shifted prescription ------------------------------

@pytest.mark.parametrize("c20", [0.4, -0.4])
def test_pure_defocus_is_the_thin_lens_whose_prescription_differs_by_m(c20):
    cfg = zernike_config(16, {4: c20})
    r = cfg.eye.pupil_mm / 2
    m = zk.power_vector([0, 0, 0, 0, c20], r)[0]                         # M = -4 sqrt(3) c20 / r^2
    assert m == pytest.approx(-4 * math.sqrt(3) * c20 / r**2)
    assert eye_model(cfg.eye).refraction()["M"] == pytest.approx(cfg.eye.prescription_d + m)
    thin = small_config(16, f"eye.prescription_d={cfg.eye.prescription_d + m!r}")
    A = LightFieldProjection(cfg, dtype=np.float64).sparse()
    B = LightFieldProjection(thin, dtype=np.float64).sparse()
    assert build_hardware(cfg).reduced.residual is None                         # defocus factorises
    assert abs(A - B).max() <= 1e-9 * abs(B).max()
    base = LightFieldProjection(small_config(16), dtype=np.float64).sparse()
    assert abs(A - base).max() > 0.05 * abs(base).max()                  # and it is not the base eye


# ---- 2. 0/90 degree astigmatism: one thin lens per meridian ------------------------------------

def test_an_astigmat_sees_vertical_lines_through_its_horizontal_meridian():
    """Pure c(2,2): a pattern constant along y is seen as the thin lens of the x meridian sees it
    (power M + J0 there, M - J0 along y), exactly, in the interior of both."""
    c22 = 0.5
    cfg = zernike_config(16, {5: c22})
    red = build_hardware(cfg).reduced
    assert red.residual is None and red.beta[0] != red.beta[1]         # the factorised path
    _, j0, _ = zk.power_vector([0, 0, 0, 0, 0, c22], cfg.eye.pupil_mm / 2)
    P = LightFieldProjection(cfg, dtype=np.float64)
    rng = np.random.default_rng(3)
    k = cfg.mask.pixels_per_pinhole
    for sign, pattern in ((+1, np.repeat(rng.random((1, 16 * k)), 16 * k, axis=0)),     # constant in y
                          (-1, np.repeat(rng.random((16 * k, 1)), 16 * k, axis=1))):    # constant in x
        thin = LightFieldProjection(small_config(16, f"eye.prescription_d={cfg.eye.prescription_d + sign * j0!r}"),
                                    dtype=np.float64)
        inside = P.interior() & thin.interior()
        assert inside.sum() >= 16
        assert np.abs(P.apply(pattern) - thin.apply(pattern))[inside].max() < 1e-12
    # the same astigmatism as a clinical cylinder at axis 0 (J0 = -C/2) is the same operator
    cyl = small_config(16, "eye.model=zernike", f"eye.cylinder_d={-2 * j0!r}", "eye.axis_deg=0")
    assert eye_model(cyl.eye).wavefront_um[5] == pytest.approx(c22)
    A, B = P.sparse(), LightFieldProjection(cyl, dtype=np.float64).sparse()
    assert abs(A - B).max() <= 1e-9 * abs(A).max()


def test_x_y_orientation_follows_the_transposed_display():
    """Transposing a square on-axis display maps display (x, y) to (-y, -x), i.e. OSA (x, y) to
    (y, x): vertical coma (j = 7) becomes horizontal coma (j = 8), c(2,2) changes sign, c(2,-2)
    stays, trefoil Z(3,3) becomes -Z(3,-3); the operators must agree on transposed images."""
    rng = np.random.default_rng(5)
    pattern = rng.random((80, 80))
    for a, b in (({7: 0.4}, {8: 0.4}), ({5: 0.5, 9: 0.2}, {5: -0.5, 6: -0.2}), ({3: 0.5}, {3: 0.5})):
        Pa = LightFieldProjection(zernike_config(16, a), dtype=np.float64)
        Pb = LightFieldProjection(zernike_config(16, b), dtype=np.float64)
        np.testing.assert_allclose(Pb.apply(pattern.T), Pa.apply(pattern).T, rtol=0, atol=1e-12)


# ---- 3. against an independent brute-force Monte Carlo -----------------------------------------

def schematic_reduced_landing(cfg):
    """The reduced (isoplanatic) schematic eye built from vcsim.eyes alone: the Zernike eye of its
    on-axis wavefront (66 OSA terms, defocus relative to the display included)."""
    traced = eye_model(cfg.eye)
    return ZernikeEye(traced.pupil_mm, traced.distance_mm, zernike_um=traced.landing_zernike_um(66)).landing


MC_CASES = {   # (config, the eye whose landing the Monte Carlo asks)
    "vertical astigmatism c(2,2) 0.5 um": lambda: zernike_config(20, {5: 0.5}),
    "vertical coma c(3,-1) 0.4 um": lambda: zernike_config(20, {7: 0.4}),
    "oblique astigmatism c(2,-2) 0.5 um": lambda: zernike_config(20, {3: 0.5}),
    "spherical c(4,0) 0.3 um + defocus 0.5 um": lambda: zernike_config(20, {4: 0.5, 12: 0.3}),
    "random 3rd-5th order, RMS 0.25 um": lambda: zernike_config(20, hoa_mixture(0.25)),
    "Navarro eye, reduced model": lambda: small_config(20, "eye.model=schematic", 'eye.field="on-axis"'),
}


@pytest.mark.parametrize("name", MC_CASES)
def test_matches_brute_force_monte_carlo(name):
    cfg = MC_CASES[name]()
    landing = schematic_reduced_landing(cfg) if cfg.eye.model == "schematic" else eye_model(cfg.eye).landing
    P = LightFieldProjection(cfg, dtype=np.float64)
    pattern = rng_pattern(P)
    reference = monte_carlo_perceived(cfg, pattern, samples_per_hole=2**15, landing=landing)
    inside = P.interior()
    assert inside.sum() >= 36
    assert interior_rms(P.apply(pattern), reference, inside) < 0.01
    if name.startswith("vertical coma"):     # the comparison sees orientation: mirrored coma fails
        mirrored = LightFieldProjection(zernike_config(20, {7: -0.4}), dtype=np.float64)
        assert interior_rms(mirrored.apply(pattern), reference, inside) > 0.03


# ---- 4. the operator's identities with an aberrated eye ----------------------------------------

def test_adjoint_holds_to_1e_12_with_an_aberrated_eye():
    cfg = zernike_config(14, {3: 0.3, 7: 0.3, 12: 0.2}, "spacer.index=1.49", "eye.offset_x_mm=4",
                         "eye.offset_y_mm=-3")
    P = LightFieldProjection(cfg, dtype=np.float64)
    rng = np.random.default_rng(9)
    x, y = rng.random(P.pattern_shape + (3,)), rng.random(P.perceived_shape + (3,))
    lhs, rhs = np.vdot(P.apply(x), y), np.vdot(x, P.adjoint(y))
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs)


COMA_SPHERICAL = ("eye.focus_mm=270", "eye.model=zernike", "eye.zernike_um=[0,0,0,0,0,0,0,0.5,0,0,0,0,0.4]")


@pytest.mark.parametrize("overrides", [
    COMA_SPHERICAL,                                # little defocus: the blur is mostly the aberration's
    COMA_SPHERICAL + ("spacer.index=1.49", "eye.offset_x_mm=7", "eye.offset_y_mm=5"),
    ("eye.model=schematic", 'eye.field="on-axis"'),
    ("eye.model=schematic", 'eye.field="on-axis"', "eye.accommodation_d=0", "eye.pupil_mm=7"),
], ids=["coma+spherical", "coma+spherical, acrylic, off-axis", "navarro", "navarro relaxed, 7 mm"])
def test_all_ones_pattern_is_one_in_the_interior(overrides):
    cfg = small_config(28, *overrides)
    P = LightFieldProjection(cfg, dtype=np.float64)
    perceived = P.apply(np.ones(P.pattern_shape))
    inside = P.interior()
    assert inside.sum() >= 16
    assert np.abs(perceived[inside] - 1).max() < 1e-12
    assert perceived.min() >= 0 and perceived.max() <= 1 + 1e-12     # edges may only darken
    if cfg.eye.model == "zernike":      # the aberration's spread is needed: the lens's margin is not enough
        lens_only = interior_cells(small_config(28, *[o for o in overrides if "zernike" not in o]))
        assert np.abs(perceived[lens_only] - 1).max() > 1e-3


def test_default_quadrature_is_converged_for_an_aberrated_eye():
    cfg = zernike_config(14, {3: 0.3, 8: 0.4, 12: 0.2})
    x = np.random.default_rng(11).random((70, 70))
    coarse = LightFieldProjection(cfg, dtype=np.float64).apply(x)
    fine = LightFieldProjection(cfg, Quadrature(pupil_cells=64, subsamples=8, aberration_cells=64),
                                dtype=np.float64).apply(x)
    assert np.abs(coarse - fine).max() < 2e-3


def test_schematic_eye_is_reduced_to_its_on_axis_wavefront():
    cfg = small_config(12, "eye.model=schematic", 'eye.field="on-axis"')
    traced, red = eye_model(cfg.eye), build_hardware(cfg).reduced
    assert red.field == "ignored" and "field dependence" in red.note
    P = LightFieldProjection(cfg)
    assert P.eye is red and P.eye.describe()["field_dependence"] == "ignored"
    # the reduced model lands the on-axis point's rays where the exact trace does (< 0.1 um) ...
    r = traced.pupil_radius_mm * np.sqrt(np.linspace(0, 1, 17))[:, None]
    t = np.linspace(0, 2 * np.pi, 25)[None, :]
    a = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1).reshape(-1, 2)
    reduced = np.stack([a[:, 0] * -red.beta[0], a[:, 1] * -red.beta[1]], axis=-1) + red.residual.landing(a, 0 * a)
    assert np.abs(reduced - traced.landing(a, 0 * a)).max() < 1e-4
    # ... and carries the traced eye's paraxial focus (where its pupil centre focuses): the rho^2
    # coefficient of its rotationally symmetric terms is the paraxial defocus, -Rx r^2 / 2 (um, r in
    # mm) with Rx = 1000/d_o - 1000/d_f
    assert red.beta[0] == pytest.approx(red.beta[1], abs=1e-9)
    c = np.asarray(red.zernike_um)
    rho2 = sum(zk.normalisation(n, 0) * dict(zk.radial_coefficients(n, 0))[1] * c[zk.osa_index(n, 0)]
               for n in range(2, 11, 2))
    rx = 1000 / cfg.eye.distance_mm - 1000 / traced.paraxial_focus_mm
    assert rho2 == pytest.approx(-rx * traced.pupil_radius_mm**2 / 2, rel=1e-3)
