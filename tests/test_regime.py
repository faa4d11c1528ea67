"""Regime flags: the ill-posed regimes are named, and the solver stays in range inside them."""

import json

import numpy as np
import pytest
from contract_reference import small_config

from vcsim.cli import main
from vcsim.config import load_config
from vcsim.images.patterns import uncorrected_pattern
from vcsim.images.targets import make_target
from vcsim.optics import view_spacing_mm, viewing_zone_mm, views_in_pupil
from vcsim.optics.regime import misalignment_flags, regime_flags
from vcsim.projection import LightFieldProjection
from vcsim.solvers import solve


def kinds(flags):
    return {flag.split(":")[0] for flag in flags}


DIFFRACTION = "diffraction blurs views"
SMALL_HOLE = ("mask.pinhole_size_mm=0.2",)   # diffraction 0.19 of a view: no diffraction flag


def test_the_presets_are_well_posed_but_their_75um_holes_diffract_and_acrylic_is_marginal():
    assert kinds(regime_flags(load_config("ipod-touch4"))) == {DIFFRACTION}
    assert kinds(regime_flags(load_config("tablet-300ppi"))) == {DIFFRACTION}
    assert regime_flags(load_config("ipod-touch4", list(SMALL_HOLE))) == []
    acrylic = load_config("ipod-touch4", ["spacer.index=1.49"])          # 1.115 views (thesis Fig. 7.2)
    assert kinds(regime_flags(acrylic)) == {"marginal conditioning"}     # refraction widens the views: 0.34


def test_diffraction_figures_are_the_closed_forms():
    """At 550 nm: lambda/s = 7.3 mrad, p/g = 14.4 mrad (air); Fresnel number (s/2)^2 / (lambda g / n)
    0.47 in air, 0.70 in acrylic (the issue's figures)."""
    from vcsim.optics import diffraction_report
    air = diffraction_report(load_config("ipod-touch4", ["eye.wavelength_nm=550"]))
    acrylic = diffraction_report(load_config("ipod-touch4", ["eye.wavelength_nm=550", "spacer.index=1.49"]))
    assert air["diffraction_angle_mrad"] == pytest.approx(550e-6 / 0.075 * 1e3)
    assert air["view_angle_mrad"] == pytest.approx(0.078 / 5.4 * 1e3)
    assert air["fresnel_number"] == pytest.approx(0.4735, abs=1e-4)
    assert acrylic["fresnel_number"] == pytest.approx(0.7055, abs=1e-4)
    assert acrylic["diffraction_to_view_ratio"] == pytest.approx(air["diffraction_to_view_ratio"] / 1.49)
    dense = diffraction_report(load_config("ipod-touch4", ["panel.pitch_mm=0.05644", "mask.pinhole_size_mm=0.05",
                                                           "eye.wavelength_nm=550"]))   # ~450 PPI, 50 um holes
    assert dense["diffraction_angle_mrad"] == pytest.approx(11.0, abs=0.05)
    assert dense["diffraction_to_view_ratio"] > air["diffraction_to_view_ratio"]


def test_fewer_than_one_view_is_ill_conditioned_and_the_pupil_is_below_the_view_spacing():
    cfg = load_config("ipod-touch4", ["eye.pupil_mm=2.5", *SMALL_HOLE])
    flags = regime_flags(cfg)
    assert f"ill-conditioned: {views_in_pupil(cfg):.2f} views in pupil" in flags[0]
    assert "0.69 views" in flags[0]
    assert kinds(flags) == {"ill-conditioned", "pupil smaller than the view spacing"}


def test_huge_defocus_is_named_with_the_kernel_size():
    cfg = small_config(20, "eye.focus_mm=60", *SMALL_HOLE)  # focus 60 at 250 mm: c = 6 mm x 3.17 = 19 mm = 48.7 px
    flags = regime_flags(cfg)
    assert kinds(flags) == {"huge defocus"}
    assert "blur kernel 48.7 light-field px" in flags[0]
    assert regime_flags(small_config(20, "eye.focus_mm=300", *SMALL_HOLE)) == []


def test_misaligned_eye_is_named_as_a_fraction_of_the_viewing_zone_period():
    cfg = load_config("tablet-300ppi")
    zone, spacing = viewing_zone_mm(cfg), view_spacing_mm(cfg)
    flags = misalignment_flags(cfg, [(0.0, 0.0)], (zone / 2, 0.0))
    assert flags == [f"misaligned eye: offset {zone / 2:.1f} mm is 0.50 of the viewing-zone period ({zone:.1f} mm)"]
    assert misalignment_flags(cfg, [(0.0, 0.0)], (0.3 * spacing, 0.0)) == []
    # a stacked solve: the nearest solved position counts
    assert misalignment_flags(cfg, [(0.0, 0.0), (zone / 2, 0.0)], (zone / 2 + 1.0, 0.0)) == []
    assert misalignment_flags(cfg, [(0.0, 0.0)], (0.0, 4.0))   # vertical moves count too


REGIMES = {
    "fewer than one view": ["eye.pupil_mm=2.5"],
    "huge defocus": ["eye.focus_mm=60"],
    "pupil below the view spacing": ["spacer.gap_mm=2.0"],   # 9.75 mm spacing, 0.62 views
}


@pytest.mark.parametrize("regime", list(REGIMES))
def test_light_field_solves_do_not_diverge_where_they_are_ill_posed(regime):
    cfg = small_config(20, *REGIMES[regime])
    P = LightFieldProjection(cfg)
    target = make_target("siemens", 20, 20)
    result = solve(P, target, bias=0.1)
    start = uncorrected_pattern(target, cfg.mask.pixels_per_pinhole)
    assert np.all(np.isfinite(result.pattern))
    # ill-posed or not, the solve never ends worse than where it started, and reports its true objective
    assert result.objective <= float(np.mean((P.apply(start) - result.goal) ** 2))
    assert result.objective == pytest.approx(float(np.mean((P.apply(result.pattern) - result.goal) ** 2)),
                                             rel=1e-4)
    assert regime_flags(cfg)


def test_a_misaligned_eye_sees_a_finite_in_range_image_and_is_flagged():
    cfg = small_config(20)
    target = make_target("camera", 20, 20)
    pattern = solve(LightFieldProjection(cfg), target, bias=0.1).pattern
    zone = viewing_zone_mm(cfg)
    moved = cfg.replace("eye", offset_x_mm=zone / 2)
    seen = LightFieldProjection(moved).apply(pattern)
    assert np.all(np.isfinite(seen)) and seen.min() >= 0 and seen.max() <= 1 + 1e-5
    assert kinds(misalignment_flags(cfg, [(0.0, 0.0)], (moved.eye.offset_x_mm, 0.0))) == {"misaligned eye"}


def test_solve_json_carries_the_flags(tmp_path, capsys):
    code = main(["solve", "ipod-touch4", "camera", "--out", str(tmp_path / "p.exr"), "--json",
                 "--set", "panel.width_px=100", "--set", "panel.height_px=100", "--set", "eye.pupil_mm=3"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["flags"][0].startswith("ill-conditioned: 0.83 views in pupil")


def test_the_diffraction_flag_says_whether_the_wave_model_is_on():
    (geometric,) = regime_flags(load_config("ipod-touch4"))
    (wave,) = regime_flags(load_config("ipod-touch4", ["optics.diffraction=wave"]))
    assert "over-states the angular selectivity" in geometric and "optics.diffraction = wave models it" in geometric
    assert wave.startswith(DIFFRACTION) and "modelled by the wave optics" in wave
