"""Mitsuba photographs against the analytic contract (small displays, seconds each)."""

from pathlib import Path

import numpy as np
import pytest

from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.hardware import conventional_config
from vcsim.images.io import read_image
from vcsim.projection import LightFieldProjection
from vcsim.render import render_perceived, use_variant
from vcsim.render.holes import render_through_holes
from vcsim.render.photo import render_photograph
from vcsim.render.scene import (
    CHECKED_IN_SCENES,
    checked_in_config,
    default_texture,
    fresnel_transmission,
    panel_texture,
    round_mask_mesh,
    scene_xml,
)

SCENES = Path(__file__).parent.parent / "scenes"
SMALL = ["panel.width_px=160", "panel.height_px=120"]            # 32 x 24 pinholes of the iPod
HARDWARE = {
    "air": SMALL,
    "acrylic-offaxis": SMALL + ["spacer.index=1.49", "eye.offset_x_mm=3", "eye.offset_y_mm=-2"],
    "round-holes-fill-factor": SMALL + ["mask.pinhole_shape=circle", "mask.pinhole_size_mm=0.2",
                                        "panel.fill_factor=0.6", "spacer.index=1.49", "eye.offset_x_mm=2"],
}


def _random_pattern(P, seed=0):
    return np.random.default_rng(seed).random(P.pattern_shape)


@pytest.mark.parametrize("estimator", ["holes", "film"])
@pytest.mark.parametrize("hardware", HARDWARE)
def test_a_white_pattern_renders_to_one_in_interior_cells(estimator, hardware):
    cfg = load_config("ipod-touch4", HARDWARE[hardware])
    P = LightFieldProjection(cfg)
    inside = P.interior()
    white = np.ones(P.pattern_shape)
    photo = render_perceived(cfg, white, estimator=estimator, samples=256, progress=False)
    mean = photo.perceived[inside].mean()
    standard_error = np.sqrt(photo.variance[inside].mean() / inside.sum())
    assert abs(mean - 1.0) < 5 * standard_error + 2e-3


@pytest.mark.parametrize("estimator", ["holes", "film"])
@pytest.mark.parametrize("hardware", HARDWARE)
def test_rendered_perceived_image_matches_the_analytic_model_to_the_noise(estimator, hardware):
    """Refraction, an off-axis eye, the thin-lens mapping: the render differs from P l by noise only."""
    cfg = load_config("ipod-touch4", HARDWARE[hardware])
    P = LightFieldProjection(cfg)
    inside = P.interior()
    pattern = _random_pattern(P)
    photo = render_perceived(cfg, pattern, estimator=estimator, samples=1024, progress=False)
    error = photo.perceived - P.apply(pattern)
    rms, noise = np.sqrt(np.mean(error[inside] ** 2)), np.sqrt(np.mean(photo.variance[inside]))
    assert rms < 1.2 * noise
    assert abs(error[inside].mean()) < 5 * noise / np.sqrt(inside.sum())


def test_the_air_model_of_an_acrylic_spacer_is_detectably_wrong():
    """The same check has the power to see the seed's air-gap approximation."""
    cfg = load_config("ipod-touch4", HARDWARE["acrylic-offaxis"])
    air = LightFieldProjection(cfg.replace("spacer", index=1.0))
    pattern = _random_pattern(air)
    photo = render_through_holes(cfg, pattern, rays_per_cell=1024, progress=False)
    inside = air.interior()
    rms = np.sqrt(np.mean((photo.perceived - air.apply(pattern))[inside] ** 2))
    assert rms > 1.5 * np.sqrt(np.mean(photo.variance[inside]))   # a matched model stays below 1.2


@pytest.mark.parametrize("hardware", ["air", "round-holes-fill-factor"])
def test_conventional_display_render_matches_its_prediction(hardware):
    cfg = load_config("ipod-touch4", HARDWARE[hardware])
    P = LightFieldProjection(conventional_config(cfg))
    pattern = _random_pattern(P)
    photo = render_through_holes(cfg, pattern, rays_per_cell=1024, conventional=True, progress=False)
    inside = LightFieldProjection(cfg).interior()
    rms = np.sqrt(np.mean((photo.perceived - P.apply(pattern))[inside] ** 2))
    assert rms < 1.2 * np.sqrt(np.mean(photo.variance[inside]))


def test_hole_sampling_is_unbiased_against_plain_path_tracing():
    cfg = load_config("ipod-touch4", HARDWARE["acrylic-offaxis"])
    P = LightFieldProjection(cfg)
    pattern = _random_pattern(P, seed=3)
    holes = render_through_holes(cfg, pattern, rays_per_cell=1024, passes=16, seed=1, progress=False)
    film = render_photograph(cfg, pattern, spp=1024, passes=16, seed=2, progress=False)
    z = (holes.perceived - film.perceived) / np.sqrt(holes.variance + film.variance)
    inside = P.interior()
    assert abs(z[inside].mean() * np.sqrt(inside.sum())) < 4
    assert 0.8 < z[inside].std() < 1.25
    assert holes.variance[inside].mean() < film.variance[inside].mean()


@pytest.mark.parametrize("estimator", ["holes", "film"])
def test_variance_estimate_matches_the_spread_over_seeds(estimator):
    cfg = load_config("ipod-touch4", ["panel.width_px=80", "panel.height_px=60"])
    P = LightFieldProjection(cfg)
    pattern = _random_pattern(P, seed=5)
    photos = [render_perceived(cfg, pattern, estimator=estimator, samples=256, seed=seed, progress=False)
              for seed in range(16)]
    spread = np.var([p.perceived for p in photos], axis=0, ddof=1).mean()
    estimated = np.mean([p.variance for p in photos])
    assert 0.8 < estimated / spread < 1.25


def test_renders_are_deterministic_for_a_seed():
    cfg = load_config("ipod-touch4", ["panel.width_px=80", "panel.height_px=60"])
    pattern = _random_pattern(LightFieldProjection(cfg))
    for render, samples in ((render_through_holes, {"rays_per_cell": 64}), (render_photograph, {"spp": 16})):
        a, b, c = (render(cfg, pattern, seed=s, progress=False, **samples).perceived for s in (4, 4, 5))
        assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_fresnel_transmission_of_acrylic():
    assert fresnel_transmission(1.0) == 1.0
    assert fresnel_transmission(1.49) == pytest.approx(0.9254, abs=1e-4)   # (1 - R) / (1 + R), R = 3.87%


@pytest.mark.parametrize("name, overrides", [("ipod-touch4", []), ("ipod-touch4-acrylic", ["spacer.index=1.49"]),
                                             ("tablet-300ppi", [])])
def test_checked_in_scenes_are_what_the_generator_writes(name, overrides):
    preset = name.removesuffix("-acrylic")
    cfg = load_config(preset, overrides)
    assert checked_in_config(name) == cfg
    assert (SCENES / f"{name}.xml").read_text() == scene_xml(cfg, pattern=f"{name}.pattern.exr")
    # its default texture: the uncorrected camera target, one texel per pinhole
    assert np.array_equal(read_image(SCENES / f"{name}.pattern.exr"), default_texture(cfg))
    assert default_texture(cfg).shape == (cfg.lightfield_height, cfg.lightfield_width)


@pytest.mark.parametrize("name", list(CHECKED_IN_SCENES))
def test_a_checked_in_scene_renders_out_of_the_box(name):
    """Loaded as plain Mitsuba would (no ``pattern`` given): the default texture is there and shows
    the uncorrected camera image, at the analytic brightness and where the model puts it."""
    from vcsim.images.patterns import uncorrected_pattern
    from vcsim.render.photo import film_to_perceived
    from vcsim.render.scene import exposure, film_for
    mi = use_variant()
    cfg = checked_in_config(name)
    film = np.array(mi.render(mi.load_file(str(SCENES / f"{name}.xml"), spp=8)), dtype=np.float64)
    rendered = film_to_perceived(cfg, film_for(cfg), film, exposure(cfg)).mean(axis=-1)
    P = LightFieldProjection(cfg)
    predicted = P.apply(uncorrected_pattern(default_texture(cfg), cfg.mask.pixels_per_pinhole))
    mask = P.interior()
    assert rendered[mask].mean() == pytest.approx(predicted[mask].mean(), rel=0.03)
    h, w = (n // 8 * 8 for n in rendered.shape)                      # 8 x 8-cell blocks: ~170 rays each
    blocks = [a[:h, :w].reshape(h // 8, 8, w // 8, 8).mean(axis=(1, 3)) for a in (rendered, predicted)]
    assert np.corrcoef(blocks[0].ravel(), blocks[1].ravel())[0, 1] > 0.97


def test_a_checked_in_scene_renders_in_plain_mitsuba(tmp_path):
    from vcsim.images.io import write_exr
    mi = use_variant()
    write_exr(tmp_path / "white.exr", np.ones((640, 960, 3), np.float32))
    scene = mi.load_file(str(SCENES / "ipod-touch4.xml"), pattern=str(tmp_path / "white.exr"), spp=2)
    image = np.array(mi.render(scene))
    open_fraction = (0.075 / 0.39) ** 2
    centre = image[150:230, 230:350].mean()
    assert image.shape == (384, 576, 3) and centre == pytest.approx(open_fraction, rel=0.1)


def test_round_pinhole_mesh_leaves_exactly_the_holes_open():
    cfg = load_config("ipod-touch4", SMALL + ["mask.pinhole_shape=circle", "mask.pinhole_size_mm=0.2"])
    vertices, triangles = round_mask_mesh(cfg)
    a, b, c = (vertices[triangles[:, i], :2].astype(np.float64) for i in range(3))
    (ux, uy), (vx, vy) = (b - a).T, (c - a).T
    area = 0.5 * np.abs(ux * vy - uy * vx).sum()
    holes = cfg.lightfield_width * cfg.lightfield_height * np.pi * 0.1 ** 2
    assert area == pytest.approx(cfg.width_mm * cfg.height_mm - holes, rel=1e-5)


def test_rgb_stripes_keep_white_white_and_fringe_colour():
    """Stripes emit each channel from its third of the pixel: white stays 1 in every channel, but
    the side channels (R, B) are seen from shifted positions, which the co-located model misses."""
    cfg = load_config("ipod-touch4", SMALL + ["panel.subpixels=rgb-stripes"])
    P = LightFieldProjection(cfg)
    inside = P.interior()
    texture = panel_texture(cfg, np.ones(P.pattern_shape + (3,)))
    assert texture.shape == (120, 480, 3) and np.allclose(texture.mean(axis=1), 1.0)
    white = render_through_holes(cfg, np.ones(P.pattern_shape + (3,)), rays_per_cell=256, progress=False)
    standard_error = np.sqrt(white.variance[inside].mean(axis=0) / inside.sum())
    assert np.all(np.abs(white.perceived[inside].mean(axis=0) - 1) < 5 * standard_error + 2e-3)
    pattern = np.random.default_rng(0).random(P.pattern_shape + (3,))
    photo = render_through_holes(cfg, pattern, rays_per_cell=4096, progress=False)
    excess = (np.sqrt(np.mean((photo.perceived - P.apply(pattern))[inside] ** 2, axis=0))
              / np.sqrt(photo.variance[inside].mean(axis=0)))
    assert excess[0] > 1.3 and excess[2] > 1.3 and excess[1] < excess[0] and excess[1] < excess[2]


def test_unmodelled_hardware_and_bad_input_are_refused():
    cfg = load_config("ipod-touch4", SMALL)
    with pytest.raises(VcsimError, match="RGB stripes"):
        scene_xml(cfg.replace("panel", fill_factor=0.5, subpixels="rgb-stripes"))
    with pytest.raises(VcsimError, match="unknown Mitsuba variant"):
        use_variant("cuda_spectral_nonsense")
    with pytest.raises(VcsimError, match="panel is 160x120"):
        render_through_holes(cfg, np.ones((10, 10)), progress=False)
    bad = np.ones((120, 160))
    bad[3, 3] = np.nan
    with pytest.raises(VcsimError, match="NaN"):
        render_photograph(cfg, bad, progress=False)
    with pytest.raises(VcsimError, match="outside"):
        render_photograph(cfg, 2 * np.ones((120, 160)), progress=False)


def test_no_usable_llvm_is_a_one_line_error_not_a_crash(monkeypatch):
    import vcsim.render.variants as render
    monkeypatch.setattr(render, "_llvm_ok", lambda: False)
    monkeypatch.setattr(render, "_cuda_ok", lambda: False)
    assert render.default_variant() == "scalar_rgb"
    with pytest.raises(VcsimError, match="libllvm19"):
        render.use_variant("llvm_ad_rgb")
    with pytest.raises(VcsimError, match="CUDA"):
        render.use_variant("cuda_ad_rgb")
