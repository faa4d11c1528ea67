"""CI image regression: the committed references, the test's calm over seeds and its power."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.config import load_config
from vcsim.images.io import read_image, write_exr
from vcsim.validate.regress import (
    CASES,
    case_config,
    load_reference,
    mask_shifted,
    prove,
    run_regression,
    write_regression_junit,
)

REFS = Path(__file__).parent.parent / "validation" / "refs"


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    return request.param, load_reference(REFS, request.param)


def test_references_are_committed_with_the_configs_that_made_them(case):
    name, ref = case
    assert load_config(str(REFS / name / "config.toml")) == case_config(name)   # the same display and eye
    assert ref["reference"].shape == (case_config(name).lightfield_height, case_config(name).lightfield_width)
    assert np.all(ref["variance"] > 0)


CALM_SEEDS = {"ipod-crop-air-film": 1}   # a film render takes 10-25 s: 1 seed here, 20 by `vcsim regress --prove`


def test_passes_on_many_seeds_and_fails_on_a_mask_shift_and_a_one_percent_exposure_change(case):
    name, _ = case
    seeds = CALM_SEEDS.get(name, 20)
    proof = prove(name, REFS, seeds=seeds, progress=False)
    assert proof["calm_passed"] == seeds, proof
    assert not proof["mask_shift"]["passed"]
    assert not proof["exposure"]["+1%"]["passed"] and not proof["exposure"]["-1%"]["passed"]


def test_the_mask_shift_is_one_pinhole_pitch():
    cfg = case_config("ipod-crop-air")
    pattern = np.arange(cfg.panel.width_px * cfg.panel.height_px, dtype=float).reshape(
        cfg.panel.height_px, cfg.panel.width_px)
    shifted = mask_shifted(pattern, cfg)
    assert np.array_equal(shifted[:, cfg.mask.pixels_per_pinhole:], pattern[:, :-cfg.mask.pixels_per_pinhole])


def test_cli_passes_and_writes_diagnostics_on_failure(tmp_path, capsys):
    name = "ipod-crop-air"
    assert main(["regress", name, "--refs", str(REFS), "--out", str(tmp_path / "out")]) == 0
    assert "pass" in capsys.readouterr().out
    broken = tmp_path / "refs"
    shutil.copytree(REFS / name, broken / name)
    write_exr(broken / name / "reference.exr", 1.05 * read_image(REFS / name / "reference.exr"))
    assert main(["regress", name, "--refs", str(broken), "--out", str(tmp_path / "out")]) == 2
    assert "image regression failed" in capsys.readouterr().err
    for label in ("image", "reference", "error", "p_value"):
        assert (tmp_path / "out" / name / f"{label}.exr").exists()


def test_cli_refuses_a_missing_reference_folder(tmp_path, capsys):
    assert main(["regress", "--refs", str(tmp_path / "nowhere")]) == 2
    assert "no reference folder" in capsys.readouterr().err


def test_junit_has_one_case_per_regression_case_and_marks_the_failing_one(tmp_path):
    import xml.etree.ElementTree as ET
    broken = tmp_path / "refs"
    for name in ("ipod-crop-air", "ipod-crop-acrylic-offaxis"):
        shutil.copytree(REFS / name, broken / name)
    name = "ipod-crop-acrylic-offaxis"
    write_exr(broken / name / "reference.exr", 1.02 * read_image(REFS / name / "reference.exr"))
    junit = tmp_path / "regress.xml"
    (tmp_path / "out").mkdir()
    results = run_regression(broken, tmp_path / "out", names=["ipod-crop-air", name], progress=False)
    write_regression_junit(junit, results, seed=0, refs=broken, diagnostics=tmp_path / "out")
    suite = ET.parse(junit).getroot().find("testsuite")
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    assert (suite.get("tests"), suite.get("failures")) == ("2", "1") and set(cases) == set(results)
    assert cases["ipod-crop-air"].find("failure") is None and results["ipod-crop-air"]["passed"]
    failure = cases[name].find("failure")
    assert failure is not None and not results[name]["passed"] and "global z" in failure.get("message")
    assert str(tmp_path / "out" / name) in failure.text
