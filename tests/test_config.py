"""Configs: presets, the figures designers ask about first, overrides, and refused input."""

import math

import pytest

from vcsim.config import from_dict, load_config
from vcsim.errors import VcsimError
from vcsim.optics import bandwidths, geometry_report, view_spacing_mm, views_in_pupil


def test_ipod_preset_matches_the_thesis():
    cfg = load_config("ipod-touch4")
    assert (cfg.lightfield_width, cfg.lightfield_height) == (192, 128)
    assert round(views_in_pupil(cfg), 2) == 1.66            # the thesis, gap taken as air
    assert round(cfg.eye.prescription_d, 2) == 1.78
    info = geometry_report(cfg)
    assert info["coc_display_mm"] == pytest.approx(6 * (1 - 250 / 450))
    assert info["view_spacing_mm"] == pytest.approx(0.078 * 250 / 5.4)


def test_acrylic_spacer_lowers_the_views_in_the_pupil():
    cfg = load_config("ipod-touch4", ["spacer.index=1.49"])
    assert views_in_pupil(cfg) == pytest.approx(1.12, abs=0.005)


def test_tablet_preset_matches_the_seed_evaluation():
    cfg = load_config("tablet-300ppi")
    assert (cfg.lightfield_width, cfg.lightfield_height) == (256, 256)
    assert cfg.width_mm == pytest.approx(108.4, abs=0.1)
    info = geometry_report(cfg)
    assert info["viewing_zone_mm"] == pytest.approx(19.5, abs=0.1)   # off-axis period ~19 mm
    assert info["viewing_zone_mm"] / 2 == pytest.approx(9.5, abs=0.3)


def test_bandwidths_order_conventional_below_lightfield():
    band = bandwidths(load_config("ipod-touch4"))
    assert band["conventional"] < band["lightfield"]
    in_focus = bandwidths(load_config("ipod-touch4", ["eye.focus_mm=250"]))
    assert in_focus["conventional"] == pytest.approx(1 / (2 * 0.078))   # panel Nyquist


def test_prescription_and_focus_are_one_truth():
    by_rx = load_config("ipod-touch4", ["eye.prescription_d=1.7777777777777777"])
    assert by_rx.eye.focus_mm == pytest.approx(450)
    assert by_rx == load_config("ipod-touch4")
    at_infinity = load_config("ipod-touch4", ["eye.prescription_d=4"])
    assert math.isinf(at_infinity.eye.focus_mm)
    myope = load_config("ipod-touch4", ["eye.prescription_d=-2"])
    assert myope.eye.focus_mm == pytest.approx(1000 / 6)


def test_toml_round_trip(tmp_path):
    cfg = load_config("tablet-300ppi", ["mask.pinhole_shape=circle", "eye.offset_x_mm=3.5"])
    path = tmp_path / "mine.toml"
    path.write_text(cfg.to_toml())
    assert load_config(str(path)) == cfg
    assert view_spacing_mm(load_config(str(path))) == view_spacing_mm(cfg)


REFUSED = {
    "panel.pitch_mm=0": "panel.pitch_mm",
    "panel.pitch_mm=-0.1": "panel.pitch_mm",
    "mask.pinhole_size_mm=0.5": "mask.pinhole_size_mm",
    "mask.pinhole_size_mm=0": "mask.pinhole_size_mm",
    "eye.pupil_mm=0": "eye.pupil_mm",
    "eye.focus_mm=0": "eye.focus_mm",
    "eye.focus_mm=-300": "eye.focus_mm",
    "eye.distance_mm=0": "eye.distance_mm",
    "mask.pixels_per_pinhole=0": "mask.pixels_per_pinhole",
    "mask.pixels_per_pinhole=7": "not a multiple",
    "spacer.index=0.9": "spacer.index",
    "spacer.gap_mm=0": "spacer.gap_mm",
    "panel.fill_factor=1.5": "panel.fill_factor",
    "eye.pupil_mm=nan": "eye.pupil_mm",
    "panel.width_px=960.5": "panel.width_px",
    "mask.pinhole_shape=hexagon": "mask.pinhole_shape",
    "panel.colour=1": "panel.colour",
    "lens.power=2": "lens",
    "eye.prescription_d=5": "eye.prescription_d",
    "nodot=1": "SECTION.KEY=VALUE",
}


@pytest.mark.parametrize("override,field", REFUSED.items(), ids=REFUSED.keys())
def test_non_physical_values_are_refused_naming_the_field(override, field):
    with pytest.raises(VcsimError, match=field.replace(".", r"\.")) as err:
        load_config("ipod-touch4", [override])
    assert "\n" not in str(err.value)


def test_unknown_preset_and_missing_file():
    with pytest.raises(VcsimError, match="unknown preset"):
        load_config("ipod-touch5")
    with pytest.raises(VcsimError, match="not found"):
        load_config("no/such/display.toml")


def test_focus_and_prescription_together_are_refused():
    data = load_config("ipod-touch4").to_dict()
    data["eye"]["prescription_d"] = 1.0
    with pytest.raises(VcsimError, match="not both"):
        from_dict(data)


def test_missing_section_is_refused():
    data = load_config("ipod-touch4").to_dict()
    del data["spacer"]
    with pytest.raises(VcsimError, match=r"\[spacer\]"):
        from_dict(data)


def test_cropped_keeps_the_optics_and_cuts_the_panel_to_whole_pinholes():
    ipod = load_config("ipod-touch4", ["eye.offset_x_mm=3"])
    crop = ipod.cropped(24, 16)
    assert (crop.lightfield_width, crop.lightfield_height) == (24, 16)
    assert (crop.panel.width_px, crop.panel.height_px) == (120, 80)                   # k = 5
    assert (crop.mask, crop.spacer, crop.eye, crop.panel.pitch_mm, crop.name) == \
        (ipod.mask, ipod.spacer, ipod.eye, ipod.panel.pitch_mm, ipod.name)
    assert crop.cropped(10) == ipod.cropped(10, 10) == load_config("ipod-touch4", [
        "eye.offset_x_mm=3", "panel.width_px=50", "panel.height_px=50"])             # square by default
    with pytest.raises(VcsimError, match="panel.width_px must be >= 1"):
        ipod.cropped(0)


def test_a_utf8_bom_config_loads_like_the_same_file_without(tmp_path):
    text = load_config("ipod-touch4").to_toml()
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + text.encode())
    (tmp_path / "plain.toml").write_text(text)
    assert load_config(str(tmp_path / "bom.toml")) == load_config(str(tmp_path / "plain.toml"))


def test_memory_estimates_beyond_any_float_are_said_in_words():
    from vcsim.util.memory import format_bytes
    assert format_bytes(float("inf")) == "more bytes than any machine has"
    assert format_bytes(3 * 2**40) == "3 TiB" and format_bytes(5 * 2**50) == "5 PiB"
