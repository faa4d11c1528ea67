"""``vcsim bench render --quick``: outputs, header, falling noise, hole sampling beating path tracing."""

import csv
import json

import numpy as np
import pytest

from vcsim.bench.common import samples_for_noise, text_table
from vcsim.bench.render import RENDER_CSV_COLUMNS, RENDER_OUTPUTS
from vcsim.cli import main


@pytest.fixture(scope="module")
def quick_bench(tmp_path_factory, renderer):
    out = tmp_path_factory.mktemp("bench") / "render"
    assert main(["bench", "render", "--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "bench_render.json").read_text())


def _sweep(result, estimator, pattern="white"):
    rows = [r for r in result["rows"] if r["kind"] == "estimator" and r["name"] == estimator
            and r["pattern"] == pattern]
    return sorted(rows, key=lambda r: r["samples"])


def test_outputs_and_header(quick_bench):
    out, result = quick_bench
    for name in RENDER_OUTPUTS:
        assert (out / name).stat().st_size > 0, name
    with (out / "bench_render.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == RENDER_CSV_COLUMNS
    assert len(rows) - 1 == len(result["rows"])
    assert {r["name"] for r in result["models"]} == {"finite pinhole, refraction", "finite pinhole, air",
                                                      "ideal pinhole, refraction", "ideal pinhole, air"}
    assert result["reference"]["noise_floor"] > 0


def test_refuses_to_overwrite(quick_bench, capsys):
    out, _ = quick_bench
    assert main(["bench", "render", "--quick", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--force" in err and "\n" not in err


@pytest.mark.parametrize("estimator", ["film", "holes"])
def test_noise_falls_with_samples(quick_bench, estimator):
    _, result = quick_bench
    for pattern, key in (("white", "noise_rel"), ("prefiltered", "noise")):
        noise = [r[key] for r in _sweep(result, estimator, pattern)]
        assert len(noise) >= 3
        assert all(b < 1.1 * a for a, b in zip(noise, noise[1:])), (pattern, noise)
        assert noise[-1] < 0.6 * noise[0], (pattern, noise)
    # a white pattern is normalised to 1 in interior cells, by either estimator
    for r in _sweep(result, estimator):
        assert abs(r["mean"] - 1.0) < 5 * r["noise"] / np.sqrt(result["interior_cells"]) + 0.01


def test_film_noise_matches_the_briefs_figure(quick_bench):
    _, result = quick_bench
    figure = result["film_pixel_noise_sqrt_spp"]
    assert 4.0 < figure["median_mean_variance"] < 6.5, figure
    assert 0.4 < result["fits"]["film"]["noise_exponent"] < 0.6


def test_hole_sampling_beats_path_tracing_at_equal_seconds(quick_bench):
    _, result = quick_bench
    film, holes = _sweep(result, "film"), _sweep(result, "holes")
    seconds = np.log([r["seconds"] for r in film])
    noise = np.log([r["noise_rel"] for r in film])
    order = np.argsort(seconds)
    compared = 0
    for r in holes:
        t = np.log(r["seconds"])
        if t > seconds.max():
            continue   # beyond the film's measured range: no like-for-like film point
        film_noise = np.exp(np.interp(t, seconds[order], noise[order]))   # clamps below: film's cheapest point
        assert r["noise_rel"] < film_noise, (r, film_noise)
        compared += 1
    assert compared >= 1
    speedups = result["equal_noise_speedups"]
    assert speedups and all(e["speedup"] > 1 for e in speedups), speedups


def test_model_variants_against_the_reference(quick_bench):
    _, result = quick_bench
    floor = result["reference"]["noise_floor"]
    errors = {m["name"]: m["rms_vs_reference"] for m in result["models"]}
    # the config's own model is exact up to the reference's noise; the shortcuts are far off it
    assert errors["finite pinhole, refraction"] < 2 * floor
    for name, error in errors.items():
        if name != "finite pinhole, refraction":
            assert error > 4 * errors["finite pinhole, refraction"], errors


def test_samples_for_noise():
    assert samples_for_noise([100, 400], [0.1, 0.05], 0.05 * np.sqrt(2)) == pytest.approx((200.0, False))
    samples, extrapolated = samples_for_noise([100, 400], [0.1, 0.05], 0.025)
    assert extrapolated and samples == pytest.approx(1600.0)


def test_text_table_aligns_and_marks_absent_values():
    lines = text_table([{"a": 1.23456, "b": 7}, {"a": None}],
                       [("aa", "a", ">9.3f"), (" b", lambda r: r.get("b"), "<5d")])
    assert lines == ["       aa b   ", "-" * 14, "    1.2357    ", "        --    "]
