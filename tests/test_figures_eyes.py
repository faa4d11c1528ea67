"""The eye figures in quick mode: zernike-terms (Figs. 8.9-8.10) and astigmatism-range (Fig. 8.8)."""

import csv
import json

import numpy as np

from vcsim.figures import make_figure


def read(path):
    with path.open() as handle:
        rows = list(csv.reader(handle))
    return rows[0], rows[1:]


def test_zernike_terms_light_field_beats_single_layer_and_the_render_agrees(tmp_path, renderer):
    make_figure("zernike-terms", tmp_path, scheduler="inline", quick=True)
    header, rows = read(tmp_path / "zernike-terms.csv")
    assert header == ["term", "j", "rms_um", "psnr_db_single", "psnr_db_lightfield", "psnr_db_rendered",
                      "agreement_db"]
    assert [r[0] for r in rows][:5] == ["defocus", "coma", "trefoil", "spherical", "tetrafoil"]
    values = np.array([[float(v) for v in r[3:]] for r in rows])
    single, lightfield, rendered, agreement = values.T
    assert np.all(lightfield > single + 10)           # light-field prefiltering corrects every term
    assert np.all(np.abs(rendered - lightfield) < 6) and np.all(agreement > 35)
    summary = json.loads((tmp_path / "zernike-terms.json").read_text())
    coeffs = [np.array(c["zernike_um"]) for c in summary["cases"]]
    assert all(abs(np.sqrt(np.sum(c ** 2)) - 1.0) < 1e-9 for c in coeffs)   # every case at the stated RMS


def test_astigmatism_is_solved_best_where_viewed_and_stacking_evens_it_out(tmp_path, renderer):
    make_figure("astigmatism-range", tmp_path, scheduler="inline", quick=True)
    header, rows = read(tmp_path / "astigmatism-range.csv")
    assert header == ["solved_mm", "viewed_mm", "psnr_db_single", "psnr_db_stacked"]
    summary = json.loads((tmp_path / "astigmatism-range.json").read_text())
    single = np.array(summary["psnr_db_single"])      # [solved, viewed]
    stacked = np.array(summary["psnr_db_stacked"])
    assert len(rows) == single.size
    assert np.all(np.argmax(single, axis=0) == np.arange(single.shape[1]))   # each distance best solved there
    assert stacked.min() > single.min() + 5                                  # the stacked solve is stabler
    rendered = summary["rendered"]
    assert np.all(np.array(rendered["diagonal"]) > np.array(rendered["stacked"]) - 1)
    assert abs(float(np.mean(rendered["stacked"])) - float(stacked.mean())) < 6
