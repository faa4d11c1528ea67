"""A chromatic eye: per-channel eyes, operators, solves and renders; blind vs aware prefiltering."""

from __future__ import annotations

import numpy as np
import pytest

from vcsim.config import channel_configs, load_config
from vcsim.images import metrics
from vcsim.images.targets import make_target
from vcsim.projection import ChannelProjection, LightFieldProjection, judged_cells
from vcsim.render import render_perceived
from vcsim.solvers import solve


def thibos_rx(nm):
    """Thibos et al. 1992, the chromatic eye: Rx(lambda) = p - q / (lambda - c), lambda in um."""
    return 1.68524 - 0.63346 / (nm * 1e-3 - 0.21410)


@pytest.fixture(scope="module")
def chromatic():
    return load_config("ipod-touch4", ["eye.chromatic=true"]).cropped(32, 24)


def test_each_channel_focuses_by_the_chromatic_eye_law(chromatic):
    reference = chromatic.eye.prescription_d
    for channel in channel_configs(chromatic):
        nm = channel.eye.wavelength_nm
        # Rx < 0 is myopic: in blue the eye is more myopic, so the plus lens it needs (vcsim's
        # prescription_d) falls by as much
        expected = reference + (thibos_rx(nm) - thibos_rx(chromatic.eye.wavelength_nm))
        assert channel.eye.prescription_d == pytest.approx(expected, abs=1e-9)
        assert not channel.eye.chromatic


def test_the_schematic_eye_disperses_like_the_law_within_a_quarter_dioptre():
    cfg = load_config("ipod-touch4", ["eye.model=schematic", "eye.chromatic=true"])
    red, _, blue = channel_configs(cfg)
    law = thibos_rx(610) - thibos_rx(465)
    assert red.eye.prescription_d - blue.eye.prescription_d == pytest.approx(law, abs=0.25)


def test_channel_operator_is_the_three_monochromatic_operators(chromatic):
    P = ChannelProjection(chromatic)
    pattern = np.random.default_rng(1).random(P.pattern_shape + (3,))
    seen = P.apply(pattern)
    for c, channel in enumerate(channel_configs(chromatic)):
        np.testing.assert_array_equal(seen[..., c], LightFieldProjection(channel).apply(pattern[..., c]))


def test_aware_prefiltering_beats_blind_where_the_eye_differs_most(chromatic):
    """Judged through the chromatic eye, the blue channel (about 0.7 D away from the reference) gains
    several dB from being solved for its own eye; green, at the reference, loses nothing."""
    target = make_target("astronaut", chromatic.lightfield_width, chromatic.lightfield_height)
    eye = ChannelProjection(chromatic)
    mask = judged_cells(eye)
    blind = eye.apply(solve(LightFieldProjection(chromatic.replace("eye", chromatic=False)), target).pattern)
    aware = eye.apply(solve(eye, target).pattern)
    gain = [metrics.psnr_db(aware[..., c], target[..., c], mask) - metrics.psnr_db(blind[..., c], target[..., c], mask)
            for c in range(3)]
    assert gain[2] > 3 and gain[1] > -0.3


def test_the_chromatic_photograph_is_the_chromatic_model_not_the_monochromatic_one(chromatic, renderer):
    """Rendered channel by channel, the photograph agrees with the per-channel operators within the
    noise, while the eye at one wavelength misses the blue channel by far more than the noise."""
    P = ChannelProjection(chromatic)
    pattern = np.random.default_rng(2).random(P.pattern_shape + (3,)).astype(np.float32)
    photo = render_perceived(chromatic, pattern, samples=1024, passes=16, progress=False)
    mask = judged_cells(P)
    dof = photo.passes - 1
    assert metrics.cell_z_test(photo.perceived, P.apply(pattern), photo.variance, mask, dof=dof).passed
    mono = LightFieldProjection(chromatic.replace("eye", chromatic=False)).apply(pattern)
    blue = metrics.cell_z_test(photo.perceived[..., 2], mono[..., 2], photo.variance[..., 2], mask, dof=dof)
    assert not blue.passed


def test_chromatic_figure_writes_its_columns_and_the_aware_gain(tmp_path, renderer):
    import csv
    import json

    from vcsim.figures import make_figure
    from vcsim.figures.chromatic import HEADER
    make_figure("chromatic", tmp_path, scheduler="inline", quick=True)
    with (tmp_path / "chromatic.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == HEADER == ["solve", "channel", "wavelength_nm", "psnr_db_predicted", "psnr_db_rendered",
                                 "flip_score_predicted", "flip_score_rendered"]
    table = {(r[0], r[1]): r for r in rows[1:]}
    assert set(table) == {(s, c) for s in ("uncorrected", "blind", "aware") for c in ("R", "G", "B", "all")}
    blue = {s: float(table[(s, "B")][4]) for s in ("blind", "aware")}
    assert blue["aware"] > blue["blind"] + 3
    flips = {s: float(table[(s, "all")][6]) for s in ("uncorrected", "blind", "aware")}
    assert flips["aware"] > flips["blind"] > flips["uncorrected"]
    assert json.loads((tmp_path / "chromatic.json").read_text())["wavelengths_nm"] == [610.0, 550.0, 465.0]
