"""The field figure in quick mode: three eye models' prefilters judged by the exact (traced) eye's render,
across the field and at the fovea of a turned eye."""

import csv
import json

import pytest

from vcsim.figures import make_figure
from vcsim.figures.field import HEADER, MODELS, thin_lens


@pytest.fixture(scope="module")
def field(tmp_path_factory, renderer):
    out = tmp_path_factory.mktemp("field")
    make_figure("field", out, scheduler="inline", quick=True)
    with (out / "field.csv").open() as handle:
        rows = list(csv.reader(handle))
    return out, rows[0], [dict(zip(rows[0], r)) for r in rows[1:]]


def test_the_figure_writes_its_files_and_columns(field):
    out, header, rows = field
    assert header == HEADER == ["pupil_mm", "model", "fixation_deg", "region", "from_deg", "to_deg", "cells",
                                "psnr_db", "noise_floor_db", "build_s", "solve_s"]
    assert (out / "field.png").stat().st_size > 0
    assert {(r["model"], r["region"]) for r in rows} == {
        *((m, region) for m in MODELS for region in ("ring", "display")),
        ("centre-solved", "fovea"), ("gaze-solved", "fovea")}
    rings = [r for r in rows if r["model"] == "traced" and r["region"] == "ring"]
    assert [float(r["from_deg"]) for r in rings] == [0.0, 1.0]          # 1-degree rings from the line of sight
    display = next(r for r in rows if r["model"] == "traced" and r["region"] == "display")
    assert int(display["cells"]) == sum(int(r["cells"]) for r in rings)
    assert all(float(r["build_s"]) > 0 and float(r["solve_s"]) > 0 for r in rows)
    summary = json.loads((out / "field.json").read_text())
    assert set(summary["ours"]["6"]) == set(MODELS) and len(summary["verdicts"]) == 1


def test_the_traced_prefilter_beats_the_on_axis_one_off_axis_above_the_noise(field):
    _, _, rows = field
    corner = {r["model"]: r for r in rows if r["region"] == "ring" and r["from_deg"] == "1.0"}
    traced, on_axis = float(corner["traced"]["psnr_db"]), float(corner["on-axis"]["psnr_db"])
    assert traced > on_axis + 1.5                                       # quick: 35.6 vs 32.8 dB
    assert float(corner["traced"]["noise_floor_db"]) > traced + 1       # the render's noise is not what limits it
    assert float(corner["thin-lens"]["psnr_db"]) < on_axis               # no spherical aberration at all: worse


def test_the_gaze_solved_prefilter_wins_at_the_fovea_of_a_turned_eye(field):
    _, _, rows = field
    fovea = {(r["model"], float(r["fixation_deg"])): float(r["psnr_db"]) for r in rows if r["region"] == "fovea"}
    assert fovea[("gaze-solved", 0.0)] == fovea[("centre-solved", 0.0)]   # looking straight: one pattern
    assert fovea[("gaze-solved", 2.0)] > fovea[("centre-solved", 2.0)] + 3   # quick: 35.9 vs 29.2 dB


def test_the_thin_lens_has_the_schematic_eyes_refraction():
    from vcsim.config import load_config
    exact = load_config("ipod-touch4", ["eye.model=schematic", "eye.pupil_mm=3"])
    lens = thin_lens(exact)
    assert lens.eye.model == "thin-lens" and lens.eye.field is None and lens.eye.accommodation_d is None
    assert lens.eye.focus_mm == pytest.approx(exact.eye.focus_mm)
    assert (lens.eye.pupil_mm, lens.eye.distance_mm) == (exact.eye.pupil_mm, exact.eye.distance_mm)
