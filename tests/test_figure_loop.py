"""``vcsim figure loop --quick``: analytic prefilters and the photograph loop started from each,
judged by independent photographs; the loop holds where the model is exact and gains where it is not."""

from __future__ import annotations

import csv
import json

import pytest

from vcsim.figures import make_figure


@pytest.fixture(scope="module")
def quick_loop(tmp_path_factory, renderer):
    out = tmp_path_factory.mktemp("loop")
    make_figure("loop", out, quick=True)
    return out, json.loads((out / "loop.json").read_text())


def test_the_figure_writes_its_columns_and_every_start(quick_loop):
    out, summary = quick_loop
    rows = list(csv.DictReader((out / "loop.csv").open()))
    assert set(rows[0]) == {"eye", "start", "iterations", "seconds", "psnr_db", "noise_floor_db"}
    starts = {(r["eye"], r["start"]) for r in rows}
    assert ("Navarro", "on-axis") in starts and ("thin lens", "thin lens") in starts and len(starts) == 9
    assert (out / "loop.png").stat().st_size > 10_000


def test_the_loop_holds_where_the_model_is_exact_and_gains_where_it_is_not(quick_loop):
    ours = quick_loop[1]["ours"]
    for eye, model in (("thin lens", "thin lens"), ("Zernike coma", "Zernike"), ("Navarro", "traced")):
        assert ours[eye][model]["gain_db"] > -0.1, (eye, model)
    assert ours["Navarro"]["on-axis"]["gain_db"] > 0.4
    assert ours["Zernike coma"]["thin lens"]["gain_db"] > 0.15
