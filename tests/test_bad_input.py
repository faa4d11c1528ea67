"""Bad input, table-driven: every case is one line on stderr, exit 2, and nothing changed on disk.

Each row is a command line run in a scratch folder holding a few files (a pattern of the right
and of the wrong size, a NaN pattern, a binary "TOML", a folder of the user's own files, a fake
reference folder, ...). The test snapshots the folder before and after, so a refused command
that wrote, moved or deleted anything fails.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.config import load_config
from vcsim.imageio import write_exr

SMALL = ["--set", "panel.width_px=100", "--set", "panel.height_px=80"]   # 20 x 16 pinholes
IPOD = ["ipod-touch4"]
HUGE_PANEL = ["--set", "panel.width_px=1000000", "--set", "panel.height_px=1000000"]

CASES = {
    # ---- configs and overrides (info is the cheapest command that loads one) ----
    "unknown preset": ["info", "ipod-touch5"],
    "missing config file": ["info", "missing.toml"],
    "binary toml": ["info", "binary.toml"],
    "folder as config": ["info", "adir"],
    "invalid toml": ["info", "broken.toml"],
    "negative pitch": ["info", *IPOD, "--set", "panel.pitch_mm=-1"],
    "pinhole below a micron": ["info", *IPOD, "--set", "mask.pinhole_size_mm=1e-170"],
    "pitch below a micron": ["info", *IPOD, "--set", "panel.pitch_mm=1e-300"],
    "zero eye distance": ["info", *IPOD, "--set", "eye.distance_mm=0"],
    "eye distance below a micron": ["info", *IPOD, "--set", "eye.distance_mm=1e-7"],
    "index below 1": ["info", *IPOD, "--set", "spacer.index=0.5"],
    "index of no solid": ["info", *IPOD, "--set", "spacer.index=1e9"],
    "focus and prescription": ["info", *IPOD, "--set", "eye.focus_mm=450", "--set", "eye.prescription_d=1"],
    "prescription and focus": ["info", *IPOD, "--set", "eye.prescription_d=1", "--set", "eye.focus_mm=450"],
    "unknown section": ["info", *IPOD, "--set", "nosuch.key=1"],
    "unknown key": ["info", *IPOD, "--set", "panel.colour=1"],
    "override without =": ["info", *IPOD, "--set", "panel.pitch_mm"],
    "panel not a multiple of k": ["info", *IPOD, "--set", "panel.width_px=961"],
    "fractional pixel count": ["info", *IPOD, "--set", "panel.width_px=960.5"],
    "nan pupil": ["info", *IPOD, "--set", "eye.pupil_mm=nan"],
    "string pupil": ["info", *IPOD, "--set", 'eye.pupil_mm="six"'],
    "list pupil": ["info", *IPOD, "--set", "eye.pupil_mm=[6, 7]"],
    "fill factor above 1": ["info", *IPOD, "--set", "panel.fill_factor=1.5"],
    "prescription beyond infinity": ["info", *IPOD, "--set", "eye.prescription_d=10"],
    "unknown pinhole shape": ["info", *IPOD, "--set", "mask.pinhole_shape=hex"],
    "pinhole larger than its pitch": ["info", *IPOD, "--set", "mask.pinhole_size_mm=0.5"],
    # ---- eye models (vcsim eye / psf) ----
    "unknown eye model": ["eye", *IPOD, "--set", "eye.model=magic"],
    "unknown optics model": ["info", *IPOD, "--set", "optics.diffraction=fresnel"],
    "unknown optics key": ["info", *IPOD, "--set", "optics.coherence=1"],
    "optics model not a string": ["info", *IPOD, "--set", "optics.diffraction=1"],
    "wave optics, round holes": ["info", *IPOD, "--set", "optics.diffraction=wave", "--set",
                                 "mask.pinhole_shape=circle"],
    "wave optics, hole of a few wavelengths": ["solve", *IPOD, "camera", "--out", "o.exr", "--set",
                                               "optics.diffraction=wave", "--set", "mask.pinhole_size_mm=0.0015"],
    "wave optics, wavelength outside the visible": ["solve", *IPOD, "camera", "--out", "o.exr", "--set",
                                                    "optics.diffraction=wave", "--set", "eye.wavelength_nm=900"],
    "wave optics, hole below a wavelength": ["info", *IPOD, "--set", "optics.diffraction=wave", "--set",
                                             "mask.pinhole_size_mm=0.0004"],
    "nan zernike coefficient": ["eye", *IPOD, "--set", "eye.model=zernike", "--set", "eye.zernike_um=[0, nan]"],
    "infinite zernike coefficient": ["eye", *IPOD, "--set", "eye.model=zernike", "--set", "eye.zernike_um=[0, inf]"],
    "more than 66 zernike terms": ["eye", *IPOD, "--set", "eye.model=zernike", "--set",
                                   "eye.zernike_um=[" + ", ".join(["0.01"] * 67) + "]"],
    "a number where a list is expected": ["eye", *IPOD, "--set", "eye.model=zernike", "--set", "eye.zernike_um=0.2"],
    "zernike terms on a thin lens": ["eye", *IPOD, "--set", "eye.zernike_um=[0, 0, 0, 0, 0.2]"],
    "cylinder without axis": ["eye", *IPOD, "--set", "eye.model=zernike", "--set", "eye.cylinder_d=-1"],
    "axis beyond 180": ["eye", *IPOD, "--set", "eye.model=zernike", "--set", "eye.cylinder_d=-1",
                        "--set", "eye.axis_deg=270"],
    "negative accommodation": ["eye", *IPOD, "--set", "eye.model=schematic", "--set", "eye.accommodation_d=-1"],
    "accommodation beyond the lens": ["eye", *IPOD, "--set", "eye.model=schematic", "--set", "eye.accommodation_d=15"],
    "focus nearer than accommodation allows": ["eye", *IPOD, "--set", "eye.model=schematic",
                                               "--set", "eye.focus_mm=50"],
    "focus and accommodation": ["eye", *IPOD, "--set", "eye.model=schematic", "--set", "eye.focus_mm=450",
                                "--set", "eye.accommodation_d=1"],
    "accommodation on a thin lens": ["eye", *IPOD, "--set", "eye.accommodation_d=1"],
    "surface table that misses a surface": ["eye", "tiny-lens.toml"],
    "surface table with total internal reflection": ["eye", "tir-lens.toml"],
    "surface table with an unknown key": ["eye", "odd-lens.toml"],
    "wavelength outside the visible": ["eye", *IPOD, "--set", "eye.wavelength_nm=1000"],
    "eye at a wavelength outside the visible": ["eye", *IPOD, "--wavelength-nm", "300"],
    "primary outside the visible": ["eye", *IPOD, "--set", "panel.primaries_nm=[610, 550, 200]"],
    "two primaries": ["eye", *IPOD, "--set", "panel.primaries_nm=[610, 550]"],
    "chromatic not a boolean": ["eye", *IPOD, "--set", "eye.chromatic=3"],
    "psf into the current folder": ["psf", *IPOD, "--out", "."],
    "psf into a user folder": ["psf", *IPOD, "--out", "userfiles", "--force"],
    # ---- forward: inputs and outputs ----
    "missing pattern": ["forward", *IPOD, "missing.exr", "--out", "o.exr"],
    "pattern of the wrong size": ["forward", *IPOD, "small.exr", "--out", "o.exr"],
    "nan pattern": ["forward", *IPOD, "nan.exr", "--out", "o.exr"],
    "pattern above 1": ["forward", *IPOD, "bright.exr", "--out", "o.exr"],
    "unsupported image type": ["forward", *IPOD, "pattern.tiff", "--out", "o.exr"],
    "corrupt exr": ["forward", *IPOD, "corrupt.exr", "--out", "o.exr"],
    "output exists": ["forward", *IPOD, "pattern.exr", "--out", "existing.exr"],
    "output is the input": ["forward", *IPOD, "pattern.exr", "--out", "pattern.exr", "--force"],
    "two outputs on one path": ["forward", *IPOD, "pattern.exr", "--out", "o.exr", "--png", "o.exr"],
    "output is a folder": ["forward", *IPOD, "pattern.exr", "--out", "adir", "--force"],
    "output parent missing": ["forward", *IPOD, "pattern.exr", "--out", "nodir/o.exr"],
    "output parent not writable": ["forward", *IPOD, "pattern.exr", "--out", "/proc/vcsim-o.exr"],
    # ---- solve ----
    "unknown target": ["solve", *IPOD, "nosuch", "--out", "o.exr"],
    "negative bias": ["solve", *IPOD, "camera", "--out", "o.exr", "--bias", "-1"],
    "nan bias": ["solve", *IPOD, "camera", "--out", "o.exr", "--bias", "nan"],
    "unknown method": ["solve", *IPOD, "camera", "--out", "o.exr", "--method", "magic"],
    "zero layers": ["solve", *IPOD, "camera", "--out", "o.exr", "--method", "multilayer", "--layers", "0"],
    "negative light for fast": ["solve", *IPOD, "camera", "--out", "o.exr", "--negative-light"],
    "bias for wiener": ["solve", *IPOD, "camera", "--out", "o.exr", "--method", "wiener", "--bias", "0.2"],
    "zero iterations": ["solve", *IPOD, "camera", "--out", "o.exr", "--method", "richardson-lucy",
                        "--iterations", "0"],
    "target of the wrong size": ["solve", *IPOD, "target.png", "--out", "o.exr"],
    "eye that sees nothing": ["solve", *IPOD, "camera", "--out", "o.exr", "--set", "eye.offset_x_mm=10000"],
    "interior too small to judge": ["solve", *IPOD, "camera", "--out", "o.exr", "--set", "panel.width_px=60",
                                    "--set", "panel.height_px=60"],
    "huge pupil": ["solve", *IPOD, "camera", "--out", "o.exr", "--set", "eye.pupil_mm=500"],
    "eye at the mask": ["solve", *IPOD, "camera", "--out", "o.exr", "--set", "eye.distance_mm=0.01"],
    "huge panel": ["solve", *IPOD, "camera", "--out", "o.exr", *HUGE_PANEL],
    "solve output parent not writable": ["solve", *IPOD, "camera", "--out", "/proc/vcsim-o.exr"],
    # ---- demo: output folders ----
    "demo into the current folder": ["demo", "--out", ".", "--force"],
    "demo into the parent folder": ["demo", "--out", "..", "--force"],
    "demo into a user folder": ["demo", "--out", "userfiles", "--force"],
    "demo into a vcsim folder with a user file": ["demo", "--out", "tampered", "--force"],
    "demo into a missing parent": ["demo", "--out", "missing/sub"],
    "demo over its own output without force": ["demo", "--out", "earlier"],
    "demo into the references": ["demo", "--out", "refs", "--force"],
    "demo onto a file": ["demo", "--out", "existing.exr", "--force"],
    "demo of an unknown target": ["demo", "--target", "nosuch", "--out", "d"],
    # ---- scene / render ----
    "scene negative spp": ["scene", *IPOD, "-o", "s.xml", "--spp", "-5"],
    "scene zero spp": ["scene", *IPOD, "-o", "s.xml", "--spp", "0"],
    "scene zero film pixels": ["scene", *IPOD, "-o", "s.xml", "--film-px-per-cell", "0"],
    "scene texture of the wrong size": ["scene", *IPOD, "-o", "adir/s.xml", "--texture-from", "small.exr"],
    "render negative seed": ["render", "small.toml", "small.exr", "-o", "r.exr", "--seed", "-1"],
    "render seed above 2^32-1": ["render", "small.toml", "small.exr", "-o", "r.exr", "--seed", "4294967296"],
    "render zero spp": ["render", "small.toml", "small.exr", "-o", "r.exr", "--spp", "0"],
    "render spp 1e9": ["render", "small.toml", "small.exr", "-o", "r.exr", "--spp", "1e9"],
    "render spp beyond memory": ["render", "small.toml", "small.exr", "-o", "r.exr", "--spp", "100000000000"],
    "render one pass": ["render", "small.toml", "small.exr", "-o", "r.exr", "--passes", "1"],
    "render unknown variant": ["render", "small.toml", "small.exr", "-o", "r.exr", "--variant", "nosuch"],
    # ---- validate ----
    "validate zero samples": ["validate", "small.toml", "--samples", "0", "--out", "v"],
    "validate negative samples": ["validate", "small.toml", "--samples", "-4", "--out", "v"],
    "validate samples beyond memory": ["validate", "small.toml", "--samples", "10000000000000", "--out", "v"],
    "validate negative seed": ["validate", "small.toml", "--seed", "-1", "--out", "v"],
    "validate unknown estimator": ["validate", "small.toml", "--estimator", "magic", "--out", "v"],
    "validate into the current folder": ["validate", "small.toml", "--out", ".", "--force"],
    "validate interior too small": ["validate", *IPOD, "--set", "panel.width_px=60", "--set", "panel.height_px=60",
                                    "--out", "v"],
    "validate junit exists": ["validate", "small.toml", "--out", "v", "--junit", "existing.exr"],
    # ---- regress ----
    "regress unknown case": ["regress", "nosuch", "--refs", "refs"],
    "regress unknown case update": ["regress", "nosuch", "--update", "--refs", "refs"],
    "regress prove negative": ["regress", "--prove", "-1", "--refs", "refs"],
    "regress prove zero": ["regress", "--prove", "0", "--refs", "refs"],
    "regress missing refs": ["regress", "--refs", "norefs"],
    "regress corrupt case.json": ["regress", "ipod-crop-air", "--refs", "corrupt-refs"],
    "regress reference of the wrong size": ["regress", "ipod-crop-air", "--refs", "wrong-refs"],
    "regress negative seed": ["regress", "--seed", "-1", "--refs", "refs"],
    "regress out into the references": ["regress", "ipod-crop-air", "--refs", "refs", "--out", "refs"],
    "regress out into a user folder": ["regress", "ipod-crop-air", "--refs", "refs", "--out", "userfiles"],
    # ---- figure ----
    "unknown figure": ["figure", "nosuch", "--out", "f"],
    "figure into the current folder": ["figure", "mtf", "--out", "."],
    "figure into a missing parent": ["figure", "mtf", "--out", "missing/sub"],
    "figure of an unknown config": ["figure", "mtf", "--config", "nosuch", "--out", "f", "--scheduler", "inline"],
    "figure into a user folder": ["figure", "mtf", "--out", "userfiles"],
    # ---- bench ----
    "bench solve huge size": ["bench", "solve", "--sizes", "100000"],
    "bench solve zero size": ["bench", "solve", "--sizes", "0"],
    "bench solve zero repeats": ["bench", "solve", "--repeats", "0"],
    "bench operator zero repeats": ["bench", "operator", "--repeats", "0"],
    "bench operator unknown config": ["bench", "operator", "nosuch"],
    "bench render negative seed": ["bench", "render", "--seed", "-1"],
    "bench render into the current folder": ["bench", "render", "--out", "."],
    "bench eye zero repeats": ["bench", "eye", "--repeats", "0"],
    "bench eye into the current folder": ["bench", "eye", "--out", "."],
    "bench eye negative seed": ["bench", "eye", "--seed", "-1"],
    # ---- config ----
    "config output exists": ["config", *IPOD, "-o", "existing.exr"],
}


def _scratch(root: Path) -> None:
    """The files the cases refer to."""
    cfg = load_config("ipod-touch4")
    rng = np.random.default_rng(0)
    write_exr(root / "pattern.exr", rng.random((cfg.panel.height_px, cfg.panel.width_px)))
    write_exr(root / "small.exr", rng.random((80, 100)))
    write_exr(root / "nan.exr", np.full((cfg.panel.height_px, cfg.panel.width_px), np.nan))
    write_exr(root / "bright.exr", np.full((cfg.panel.height_px, cfg.panel.width_px), 2.0))
    write_exr(root / "existing.exr", np.zeros((4, 4)))
    (root / "corrupt.exr").write_bytes(b"\x76\x2f\x31\x01 not really an exr")
    (root / "pattern.tiff").write_bytes(b"II*\x00")
    (root / "binary.toml").write_bytes(bytes(range(256)))
    (root / "broken.toml").write_text("[panel\npitch_mm = ")
    (root / "small.toml").write_text(load_config("ipod-touch4", SMALL[1::2]).to_toml())
    from vcsim.imageio import write_png
    write_png(root / "target.png", np.zeros((10, 10)))
    lens = ('[[eye.surface]]\nradius_mm = inf\nthickness_mm = 1.0\nindex = 1.0\nis_stop = true\n'
            '[[eye.surface]]\nradius_mm = {r1}\nthickness_mm = 5.0\nindex = {n}\n'
            '[[eye.surface]]\nradius_mm = -20.0\nthickness_mm = 40.0\nindex = 1.0\n'
            '[[eye.surface]]\nradius_mm = inf\nthickness_mm = 0.0\nindex = 1.0\n')
    base = load_config("ipod-touch4").to_toml().replace('model = "thin-lens"', 'model = "schematic"')
    base = "\n".join(line for line in base.splitlines() if not line.startswith("focus_mm"))
    (root / "tiny-lens.toml").write_text(base + "\n" + lens.format(r1=1.0, n=1.5))
    (root / "tir-lens.toml").write_text(base + "\n" + lens.format(r1=4.0, n=3.9))
    (root / "odd-lens.toml").write_text(base + "\n" + lens.format(r1=20.0, n=1.5) + "colour = 1\n")
    (root / "adir").mkdir()
    (root / "userfiles").mkdir()
    (root / "userfiles" / "thesis.tex").write_text("my own work")
    assert main(["demo", "small.toml", "--out", "earlier"]) == 0
    shutil.copytree(root / "earlier", root / "tampered")
    (root / "tampered" / "notes.txt").write_text("mine")
    repo_refs = Path(__file__).resolve().parents[1] / "validation" / "refs"
    shutil.copytree(repo_refs, root / "refs")
    shutil.copytree(repo_refs, root / "corrupt-refs")
    (root / "corrupt-refs" / "ipod-crop-air" / "case.json").write_text("{not json")
    shutil.copytree(repo_refs, root / "wrong-refs")
    write_exr(root / "wrong-refs" / "ipod-crop-air" / "reference.exr", np.zeros((3, 3)))


def _snapshot(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): (p.is_dir(), p.stat().st_size if p.is_file() else 0,
                                             p.stat().st_mtime_ns, p.stat().st_mode)
            for p in root.rglob("*")}


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad-input")
    cwd = Path.cwd()
    import os
    os.chdir(root)
    try:
        _scratch(root)
    finally:
        os.chdir(cwd)
    return root


def test_there_are_at_least_sixty_cases():
    assert len(CASES) >= 60


@pytest.mark.parametrize("argv", CASES.values(), ids=CASES.keys())
def test_bad_input_is_one_line_exit_2_and_changes_nothing(argv, scratch, monkeypatch, capsys):
    monkeypatch.chdir(scratch)
    before = _snapshot(scratch)
    try:
        status = main(argv)
    except SystemExit as exc:       # argparse's own refusals
        status = exc.code
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2, f"exit {status}; stderr: {captured.err!r}"
    assert len(lines) == 1 and lines[0].startswith("vcsim: error:"), captured.err
    assert "Traceback" not in captured.err
    assert _snapshot(scratch) == before, "a refused command changed the folder"


def test_grey_alpha_png_reads_as_grey(tmp_path):
    """An LA PNG is grey + alpha: it reads as one grey channel, the same on every read."""
    import imageio.v3

    from vcsim.imageio import read_image, srgb_to_linear
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    imageio.v3.imwrite(tmp_path / "la.png", np.dstack([grey, np.full_like(grey, 255)]))
    image = read_image(tmp_path / "la.png")
    assert image.shape == (3, 4)
    np.testing.assert_allclose(image, srgb_to_linear(grey / 255.0))


def test_own_perceived_output_is_accepted_as_a_pattern(tmp_path):
    """float32 round-off above 1 (e.g. 1.0000004) is within the stated tolerance and clipped."""
    from vcsim.imageio import RADIANCE_TOLERANCE, check_radiance
    image = np.array([[0.5, 1.0000004], [0.0, -1e-7]])
    out = check_radiance(image, "pattern")
    assert out.max() == 1.0 and out.min() == 0.0
    with pytest.raises(Exception, match="outside"):
        check_radiance(image + 2 * RADIANCE_TOLERANCE, "pattern")


def test_json_has_no_bare_infinity_and_says_why():
    from vcsim.outputs import json_text
    data = json.loads(json_text({"prefiltered": {"psnr_db": float("inf"), "ssim": 1.0}, "x": [float("nan")]}))
    assert data["prefiltered"] == {"psnr_db": None, "ssim": 1.0} and data["x"] == [None]
    assert data["null_because"] == {"prefiltered.psnr_db": "+inf: identical to the reference over the judged "
                                                            "cells (MSE 0)", "x[0]": "nan"}


def _strict(constant):
    raise ValueError(f"bare {constant} in JSON")


def test_demo_metrics_json_is_strict_json(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "ipod-touch4", *SMALL, "--out", "d"]) == 0
    data = json.loads((tmp_path / "d" / "metrics.json").read_text(), parse_constant=_strict)
    assert data["prefiltered"]["psnr_db"] > data["uncorrected"]["psnr_db"]
