"""The blur inversion: the focus :func:`vcsim.optics.focus_for_blur` finds gives the asked blur."""

import math

import pytest

from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.figures.conditioning import point_config
from vcsim.optics import circle_of_confusion_mm, focus_for_blur, views_in_pupil
from vcsim.solvers.singlelayer import blur_diameter_px


@pytest.mark.parametrize("myopic", [False, True], ids=["behind", "in-front"])
@pytest.mark.parametrize("blur_px", [0.0, 0.5, 2.0, 6.84, 12.0, 15.0])
def test_the_focus_found_gives_the_asked_blur_on_either_side(blur_px, myopic):
    cfg = load_config("ipod-touch4")                   # 6 mm pupil at 250 mm, k p = 0.39 mm
    eye = cfg.replace("eye", focus_mm=focus_for_blur(cfg, blur_px, myopic=myopic))
    assert blur_diameter_px(eye) == pytest.approx(blur_px, rel=1e-12, abs=1e-12)
    if blur_px > 0:                                    # myopic: focus in front of the display
        assert (eye.eye.focus_mm < cfg.eye.distance_mm) == myopic
    panel_px = focus_for_blur(cfg, 3 * blur_px, myopic=myopic, pitch_mm=cfg.panel.pitch_mm)
    assert circle_of_confusion_mm(cfg.replace("eye", focus_mm=panel_px).eye) / cfg.panel.pitch_mm == \
        pytest.approx(3 * blur_px, rel=1e-12, abs=1e-12)


def test_no_blur_is_in_focus_and_a_blur_as_wide_as_the_pupil_is_focus_at_infinity():
    ipod = load_config("ipod-touch4")
    cfg = ipod.replace("eye", pupil_mm=10 * ipod.pinhole_pitch_mm)   # a pupil 10 light-field px wide
    assert focus_for_blur(cfg, 0.0) == cfg.eye.distance_mm
    assert focus_for_blur(cfg, 10.0) == math.inf
    assert focus_for_blur(cfg, 40.0, myopic=True) == pytest.approx(250 / 5)


@pytest.mark.parametrize("blur_px, match", [(10.5, "wider than the 3.9 mm pupil: .*at most 10 px"),
                                            (-1.0, "blur must be"),
                                            (math.nan, "blur must be"), (math.inf, "blur must be")])
def test_unreachable_blurs_are_refused(blur_px, match):
    with pytest.raises(VcsimError, match=match):
        focus_for_blur(load_config("ipod-touch4", ["eye.pupil_mm=3.9"]), blur_px)


def test_the_conditioning_points_have_the_asked_views_and_blur():
    cfg = load_config("ipod-touch4").cropped(10)
    for views, kernel in ((0.7, 2.0), (1.5, 12.0), (3.0, 40.0)):   # myopic: any blur
        point = point_config(cfg, views, kernel)
        assert views_in_pupil(point) == pytest.approx(views, rel=1e-12)
        assert blur_diameter_px(point) == pytest.approx(kernel, rel=1e-12)
        assert point.eye.focus_mm < cfg.eye.distance_mm
