"""Each physical object built once and passed on: the hardware, its eye, its variants; and the main
job on the eyes and images that share them (colour targets, a chromatic eye, a schematic eye)."""

import json

import pytest

import vcsim.eyes.build as build
from vcsim.cli import main
from vcsim.config import load_config
from vcsim.errors import VcsimError
from vcsim.eyes import SchematicEye
from vcsim.hardware import build_hardware
from vcsim.images.io import read_image
from vcsim.validate import CASES

SMALL = ["--set", "panel.width_px=120", "--set", "panel.height_px=100"]
RUNS = {   # a full vcsim validate each: (its options, eyes it builds, whether its images are colour)
    "thin lens, colour target": (["--target", "astronaut"], 1, True),
    "Navarro eye": (["--set", "eye.model=schematic"], 1, False),    # config validation builds it, all share it
    "chromatic eye": (["--set", "eye.chromatic=true"], 4, True),   # its own wavelength, and R, G, B
    "schematic model of a thin-lens display": (["--model-set", "eye.model=schematic"], 2, False),
}


def _counting(monkeypatch) -> dict:
    """Counts the eyes built from their descriptions (the memo starts empty) and the schematic eyes
    constructed anywhere (a sensor building its own would show here)."""
    counts = {"eyes": 0, "schematic": 0}
    remember, init = build._remember, SchematicEye.__init__

    def counting(key, make):
        counts["eyes"] += key not in build._BUILT
        return remember(key, make)

    def schematic(self, *args, **kwargs):
        counts["schematic"] += 1
        init(self, *args, **kwargs)
    monkeypatch.setattr(build, "_BUILT", {})
    monkeypatch.setattr(build, "_remember", counting)
    monkeypatch.setattr(SchematicEye, "__init__", schematic)
    return counts


@pytest.fixture(scope="module", params=list(RUNS))
def run(request, tmp_path_factory):
    """One ``vcsim validate`` of a small iPod crop (16 rays per cell): its metrics, folder, counts."""
    argv, builds, colour = RUNS[request.param]
    out = tmp_path_factory.mktemp("validate") / "v"
    with pytest.MonkeyPatch.context() as monkeypatch:
        counts = _counting(monkeypatch)
        assert main(["validate", "ipod-touch4", *SMALL, *argv, "--samples", "16", "--out", str(out)]) == 0
    return {"name": request.param, "metrics": json.loads((out / "metrics.json").read_text()), "out": out,
            "counts": counts, "builds": builds, "colour": colour}


def test_a_full_validate_builds_one_eye_per_eye_and_wavelength(run):
    assert run["counts"]["eyes"] == run["builds"]
    if run["name"] == "Navarro eye":
        assert run["counts"]["schematic"] == 1               # the renders' sensors were handed it


def test_colour_is_judged_per_channel(run):
    """A colour target and a chromatic eye's images are (h, w, 3): every channel of every judged cell
    is put to the Z-test."""
    m, channels = run["metrics"], 3 if run["colour"] else 1
    assert read_image(run["out"] / "prefiltered_z.exr").ndim == (3 if run["colour"] else 2)
    for case in CASES:
        assert m[case]["z_test"]["cells"] == channels * m["judged_cells"] - m[case]["z_test"]["untested"]


def test_the_report_says_how_model_and_hardware_differ(run):
    """A model whose config has keys the hardware's has not (a schematic eye's accommodation, no
    focus on the thin lens) is reported key by key."""
    html = (run["out"] / "report.html").read_text()
    differs = run["name"] == "schematic model of a thin-lens display"
    assert ("eye.accommodation_d" in html and "unset" in html) == differs


def test_variants_keep_the_eye_and_are_built_once():
    hw = build_hardware(load_config("ipod-touch4", SMALL[1::2] + ["eye.chromatic=true"]))
    assert hw.with_optics("wave").eye is hw.eye and hw.conventional().eye is hw.eye
    assert hw.with_optics("wave") is hw.with_optics("wave") and hw.with_optics("none") is hw
    assert hw.channels() is hw.channels() and [c.wavelength_nm for c in hw.channels()] == [610.0, 550.0, 465.0]
    assert build_hardware(hw) is hw and build_hardware(hw.cfg).eye is hw.eye     # one eye per description
    assert hw.conventional().mask.pinhole_size_mm == hw.cfg.pinhole_pitch_mm and hw.conventional().spacer.index == 1


def test_the_wave_model_refuses_round_holes_but_validate_runs_without_it(tmp_path, monkeypatch, capsys):
    round_holes = ["--set", "mask.pinhole_shape=circle", "--set", "mask.pinhole_size_mm=0.2"]
    hw = build_hardware("ipod-touch4", SMALL[1::2] + [s for s in round_holes if s != "--set"])
    with pytest.raises(VcsimError, match="needs square pinholes"):
        hw.with_optics("wave")
    monkeypatch.chdir(tmp_path)
    assert main(["validate", "ipod-touch4", *SMALL, *round_holes, "--samples", "16", "--out", "v"]) == 0
    assert "diffraction: not modelled, the wave model does not apply" in capsys.readouterr().out
    assert not (tmp_path / "v" / "diffraction.png").exists() and (tmp_path / "v" / "report.html").exists()
