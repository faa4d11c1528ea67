"""Multilayer prefiltering (thesis ch. 5): layer blurs, partitions, placement, contrast gain."""

import numpy as np
import pytest

from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.images.metrics import michelson_contrast
from vcsim.images.targets import make_target
from vcsim.optics import focus_for_blur
from vcsim.solvers.multilayer import (
    PARTITIONS,
    envelope,
    layer_mtf,
    layer_stack,
    prefilter_layers,
    search_separation,
    solve_multilayer,
)
from vcsim.solvers.singlelayer import blur_diameter_px, prefilter

SEED_GAIN = 1.44            # the seed: two layers give ~ +44 % contrast over one, on average


def small(kernel_px=None):
    cfg = load_config("ipod-touch4").cropped(64, 48)
    return cfg if kernel_px is None else cfg.replace("eye", focus_mm=focus_for_blur(cfg, kernel_px))


def interior(shape, margin=8):
    mask = np.zeros(shape, dtype=bool)
    mask[margin:shape[0] - margin, margin:shape[1] - margin] = True
    return mask


def test_layer_blur_is_its_own_circle_of_confusion():
    cfg = small()
    front, at_focus, beyond = layer_stack(cfg, [cfg.eye.distance_mm, cfg.eye.focus_mm, 2 * cfg.eye.focus_mm])
    assert front.diameter_px == pytest.approx(blur_diameter_px(cfg))     # the display plane: Eq. 3.9
    assert at_focus.diameter_px == pytest.approx(0.0, abs=1e-12)          # in focus: no blur
    assert beyond.diameter_px > 0                                         # past the focus it blurs again
    assert front.box_px == 0.0
    virtual = layer_stack(cfg, [cfg.eye.distance_mm, 400.0], virtual=True)
    assert virtual[0].box_px == pytest.approx(1.0)                        # the light field's own pitch
    assert virtual[1].box_px > 1.0                                        # coarser away from the display


def test_envelope_is_the_best_layer_at_every_frequency():
    cfg = small()
    stack = layer_stack(cfg, [250.0, 262.0])
    rho = np.linspace(0, 0.5, 101)
    mtfs = np.abs(layer_mtf(stack, rho))
    np.testing.assert_allclose(envelope(stack, rho), mtfs.max(axis=0))
    assert envelope(stack, rho).min() > np.abs(mtfs[0]).min()            # zeros of one layer are filled


def test_max_min_search_beats_other_separations():
    cfg = small()
    distances, score = search_separation(cfg, 2, 20.0)
    rho = np.linspace(0.0, 0.5, 512)
    assert distances[0] == cfg.eye.distance_mm and 250.0 < distances[1] <= 270.0
    assert score == pytest.approx(envelope(layer_stack(cfg, distances), rho).min())
    for s in (1.0, 5.0, 10.0, 15.0):
        assert envelope(layer_stack(cfg, [250.0, 250.0 + s]), rho).min() <= score + 1e-12


@pytest.mark.parametrize("partition", PARTITIONS)
def test_partitions_reproduce_the_target_with_negative_light(partition):
    cfg = small(4.0)
    target = make_target("siemens", 64, 48)
    distances, score = search_separation(cfg, 2, 20.0)
    assert score > 1e-2                                                  # no common zero below Nyquist
    r = prefilter_layers(target, layer_stack(cfg, distances), partition, threshold=1e-3, negative_light=True)
    mask = interior(target.shape)
    np.testing.assert_allclose(r.perceived[mask], target[mask], atol=1e-8)


def test_one_layer_is_the_single_layer_inverse_filter():
    cfg = small(3.0)
    target = make_target("camera", 64, 48)
    one = prefilter_layers(target, layer_stack(cfg, [cfg.eye.distance_mm]), "winner-take-all")
    single = prefilter(target, blur_diameter_px(cfg), "inverse")
    np.testing.assert_allclose(one.layers[0], single.pattern, atol=1e-9)
    np.testing.assert_allclose(one.perceived, single.perceived, atol=1e-9)


def test_layers_are_displayable_and_stability_is_flagged():
    cfg = small()
    target = make_target("gratings", 64, 48)
    r = solve_multilayer(cfg, target, threshold=1e-9, virtual=True)
    assert r.layers.shape == (2,) + target.shape
    assert np.all(np.isfinite(r.layers)) and r.layers.min() >= 0 and r.layers.max() <= 1 + 1e-12
    assert "virtual layers" in r.flags[0]
    with pytest.raises(VcsimError):
        prefilter_layers(target, layer_stack(cfg, [250.0]), "loser-take-all")
    with pytest.raises(VcsimError):
        layer_stack(cfg, [-3.0])


def test_two_layers_beat_one_in_contrast():
    """Seed: +44 % on average. Ours (20 mm budget, camera, 64x48 cells): +30 % to +140 % for 2-5 px
    blurs, and the mean over those kernels within +30 % .. +110 %; both partitions gain."""
    target = make_target("camera", 64, 48)
    mask = interior(target.shape)
    ratios = []
    for kernel in (2.0, 3.0, 4.0, 5.0):
        cfg = small(kernel)
        single = michelson_contrast(prefilter(target, blur_diameter_px(cfg), "inverse").perceived, mask)
        for partition in PARTITIONS:
            multi = michelson_contrast(solve_multilayer(cfg, target, max_separation_mm=20.0,
                                                        partition=partition).perceived, mask)
            assert multi > 1.15 * single, (kernel, partition, multi, single)
            ratios.append(multi / single)
    assert 1.3 <= np.mean(ratios) <= SEED_GAIN + 0.7, ratios
