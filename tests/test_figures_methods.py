"""The comparison figures (mtf, blur-sweep, methods), the FLIP score and `vcsim solve --method`."""

import csv
import json

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.images.io import read_image
from vcsim.images.metrics import flip_score
from vcsim.images.targets import make_target
from vcsim.solvers.singlelayer import perceived

SMALL = ["--set", "panel.width_px=160", "--set", "panel.height_px=120"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def read_csv(path):
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    return rows[0], [[float(v) if v.replace(".", "", 1).replace("-", "", 1).replace("e", "", 1).isdigit()
                      else v for v in row] for row in rows[1:]]


def test_flip_score_is_one_for_identical_images_and_falls_with_blur():
    target = make_target("siemens", 48, 48)
    assert flip_score(target, target) == pytest.approx(1.0)
    scores = [flip_score(perceived(target, c), target, ppd=11.2) for c in (1.5, 3.0, 6.0)]
    assert 1.0 > scores[0] > scores[1] > scores[2] > 0.0
    rgb = make_target("astronaut", 32, 32)
    assert flip_score(rgb, rgb) == pytest.approx(1.0)
    assert flip_score(rgb * 0.5, rgb) < 0.9


def test_blur_sweep_writes_the_fixed_columns(tmp_path, capsys):
    code, out, _ = run(capsys, "figure", "blur-sweep", "--out", str(tmp_path), "--quick", "--scheduler", "inline")
    assert code == 0, out
    header, rows = read_csv(tmp_path / "blur-sweep.csv")
    assert header == ["kernel_px", "contrast_single", "contrast_multilayer", "contrast_lightfield",
                      "score_lightfield", "score_predistortion"]
    assert len(rows) == 2 and (tmp_path / "blur-sweep.png").stat().st_size > 0
    rows = np.array(rows, dtype=float)
    assert np.all(np.isfinite(rows)) and np.all(rows[:, 1:] >= 0) and np.all(rows[:, 1:] <= 1 + 1e-9)
    small, large = rows
    assert small[1] > large[1]                               # single-layer contrast falls with blur
    assert large[2] > large[1]                               # two layers beat one
    assert large[3] > 3 * large[2]                           # the light field beats both (seed: 3-5x)
    assert np.all(rows[:, 4] > rows[:, 5])                   # prefiltering beats predistortion (FLIP)
    summary = json.loads((tmp_path / "blur-sweep.json").read_text())
    assert isinstance(summary["flags"], list) and summary["flags"]   # e.g. low contrast at 5 px
    assert any("low contrast" in f for f in summary["flags"])


def test_methods_figure_table_and_grid(tmp_path, capsys):
    code, out, _ = run(capsys, "figure", "methods", "--out", str(tmp_path), "--quick", "--scheduler", "inline")
    assert code == 0
    header, rows = read_csv(tmp_path / "methods.csv")
    assert header == ["target", "method", "contrast", "score", "psnr_db"]
    table = {(r[0], r[1]): r for r in rows}
    methods = {"conventional", "single-layer", "multilayer", "predistortion", "light-field"}
    assert {m for _, m in table} == methods and {t for t, _ in table} == {"camera", "gratings"}
    for target in ("camera", "gratings"):                    # incl. the hard high-frequency target
        assert table[target, "light-field"][3] > table[target, "predistortion"][3]
        for other in ("single-layer", "multilayer"):          # normalisation costs them contrast
            assert table[target, "light-field"][2] > 3 * table[target, other][2]
    summary = json.loads((tmp_path / "methods.json").read_text())
    assert summary["kernel_px"] == pytest.approx(6.84, abs=0.01)
    assert "flags" in summary and (tmp_path / "methods.png").exists()


def test_mtf_figure_lists_the_jinc_zeros_and_a_zero_free_envelope(tmp_path, capsys):
    code, out, _ = run(capsys, "figure", "mtf", "--out", str(tmp_path), "--quick")
    assert code == 0
    header, rows = read_csv(tmp_path / "mtf.csv")
    assert header == ["frequency_cpp", "mtf_single", "mtf_single_sampled", "envelope_multilayer",
                      "envelope_virtual"]
    data = np.array(rows, dtype=float)
    assert data[0, 1] == pytest.approx(1.0) and np.all(np.diff(data[:, 0]) > 0)
    assert np.all(data[:, 3] >= np.abs(data[:, 1]) - 1e-12)  # the envelope never falls below one layer
    summary = json.loads((tmp_path / "mtf.json").read_text())
    assert summary["jinc_zeros_cpp"][0] == pytest.approx(1.2197 / 6.8376, rel=1e-3)
    assert summary["single_min_abs_mtf"] < 1e-2 < summary["multilayer_envelope_min"]
    assert any("MTF zeros" in f for f in summary["flags"])


def test_solve_single_layer_writes_a_conventional_display_image(tmp_path, capsys):
    out = tmp_path / "wiener.exr"
    code, text, _ = run(capsys, "solve", "ipod-touch4", "camera", "--out", str(out), "--method", "wiener", *SMALL)
    assert code == 0 and "conventional display" in text and "not a panel pattern" in text
    image = read_image(out)
    assert image.shape == (24, 32) and 0 <= image.min() and image.max() <= 1
    code, text, _ = run(capsys, "solve", "ipod-touch4", "camera", "--out", str(tmp_path / "neg.exr"),
                        "--method", "inverse", "--negative-light", "--threshold", "1e-9", "--json", *SMALL)
    report = json.loads(text)
    assert code == 0 and report["method"] == "inverse"
    assert any(f.startswith("negative light") for f in report["flags"])
    assert any(f.startswith("ill-conditioned") for f in report["flags"])
    assert read_image(tmp_path / "neg.exr").min() < 0                 # negative light kept


def test_solve_multilayer_and_predistortion(tmp_path, capsys):
    out = tmp_path / "ml.exr"
    code, text, _ = run(capsys, "solve", "ipod-touch4", "gratings", "--out", str(out), "--method", "multilayer",
                        "--json", *SMALL)
    report = json.loads(text)
    assert code == 0 and len(report["layers_mm"]) == 2 and "multilayer display" in report["display"]
    for i in (1, 2):
        assert read_image(tmp_path / f"ml.layer{i}.exr").shape == (24, 32)
    code, text, _ = run(capsys, "solve", "ipod-touch4", "camera", "--out", str(tmp_path / "pd.exr"),
                        "--method", "predistortion", "--json", *SMALL)
    report = json.loads(text)
    assert code == 0 and report["iterations"] == 0 and "panel pattern" in report["display"]
    assert read_image(tmp_path / "pd.exr").shape == (120, 160)
    code, _, err = run(capsys, "solve", "ipod-touch4", "camera", "--out", str(tmp_path / "x.exr"),
                       "--negative-light", *SMALL)
    assert code == 2 and err.count("\n") == 1
