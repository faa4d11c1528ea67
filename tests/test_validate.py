"""`vcsim validate` (the main job), `vcsim render` and `vcsim scene` end to end on a small display;
the validation report's elements (z test, FLIP, contrast, convergence, provenance, JUnit)."""

import json
import math
import re
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import t as student_t

from vcsim.cli import main
from vcsim.config import load_config
from vcsim.images import metrics
from vcsim.images.io import read_image, write_exr
from vcsim.images.targets import make_target
from vcsim.projection import LightFieldProjection
from vcsim.validate import CASES, run_validation, write_validation, write_validation_junit
from vcsim.validate.junit import JUnitCase, write_junit

SMALL = ["--set", "panel.width_px=160", "--set", "panel.height_px=120"]
CROP = ["panel.width_px=160", "panel.height_px=120"]


def test_validate_writes_images_metrics_and_report(tmp_path):
    out = tmp_path / "v"
    junit = tmp_path / "validate.xml"
    assert main(["validate", "ipod-touch4", *SMALL, "--samples", "256", "--out", str(out), "--junit", str(junit)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    root, suite, cases = _junit(junit)
    assert set(cases) == set(CASES) and suite.get("tests") == "3"
    assert suite.get("failures") == str(sum(not metrics[c]["z_test"]["passed"] for c in CASES))
    for case in ("conventional", "uncorrected", "prefiltered"):
        m = metrics[case]
        assert set(m["predicted"]) == {"contrast", "rms_contrast", "band_contrast", "psnr_db", "ssim", "flip_error"}
        assert set(m["rendered"]) == set(m["predicted"]) | {"psnr_db_noise_removed"}
        # the render's noise taken out, the photograph scores what the model predicts
        assert abs(m["rendered"]["psnr_db_noise_removed"] - m["predicted"]["psnr_db"]) < 1.0    # a small crop
        # the model is right: rendered and predicted agree to within the render's own noise
        assert m["agreement_psnr_db"] > m["noise_floor_psnr_db"] - 1.0
        for kind in ("rendered", "predicted", "variance"):
            assert (out / f"{case}_{kind}.exr").exists()
    # prefiltering helps, in the render as in the prediction
    assert metrics["prefiltered"]["rendered"]["psnr_db"] > metrics["uncorrected"]["rendered"]["psnr_db"] + 2
    html = (out / "report.html").read_text()
    assert "prefiltered_rendered.png" in html and "agreement" in html


def test_validate_sees_the_air_gap_shortcut_on_an_acrylic_display(tmp_path):
    out = tmp_path / "v"
    assert main(["validate", "ipod-touch4", *SMALL, "--set", "spacer.index=1.49", "--model-set", "spacer.index=1.0",
                 "--samples", "1024", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())["prefiltered"]
    assert m["agreement_psnr_db"] < m["noise_floor_psnr_db"] - 6
    assert m["rendered"]["psnr_db"] < m["predicted"]["psnr_db"] - 3


def test_validate_film_estimator_writes_photographs(tmp_path):
    out = tmp_path / "v"
    assert main(["validate", "ipod-touch4", *SMALL, "--estimator", "film", "--samples", "64", "--out", str(out)]) == 0
    assert read_image(out / "prefiltered_photo.exr").shape == (72, 96, 3)
    assert "prefiltered_photo.png" in (out / "report.html").read_text()


def test_validate_refuses_an_existing_output_and_a_blind_eye(tmp_path, capsys):
    out = tmp_path / "v"
    out.mkdir()
    assert main(["validate", "ipod-touch4", *SMALL, "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["validate", "ipod-touch4", *SMALL, "--set", "eye.offset_x_mm=5000", "--out", str(tmp_path / "w")]) == 2
    assert "the eye sees no" in capsys.readouterr().err          # "nothing" / "none of the display"
    assert not (tmp_path / "w").exists()


def test_render_writes_photo_perceived_and_variance(tmp_path, capsys):
    pattern = tmp_path / "pattern.exr"
    write_exr(pattern, np.full((60, 80), 0.5))
    photo = tmp_path / "photo.exr"
    args = ["render", "ipod-touch4", str(pattern), "--set", "panel.width_px=80", "--set", "panel.height_px=60",
            "--spp", "64", "-o", str(photo)]
    assert main(args) == 0
    assert read_image(photo).shape == (36, 48, 3)
    assert read_image(tmp_path / "photo.perceived.exr").shape == (12, 16)
    assert read_image(tmp_path / "photo.variance.exr").shape == (12, 16)
    assert main(args) == 2 and "exists" in capsys.readouterr().err
    assert main(args[:2] + [str(pattern)] + ["-o", str(tmp_path / "x.exr")]) == 2     # 80x60 pattern, 960x640 panel
    assert "panel is 960x640" in capsys.readouterr().err
    assert main(args + ["--force", "--variant", "nonsense"]) == 2
    assert "unknown Mitsuba variant" in capsys.readouterr().err


@pytest.mark.parametrize("extra", [[], ["--conventional"]])
def test_scene_command_writes_a_loadable_scene(tmp_path, extra):
    from vcsim.render import use_variant
    xml = tmp_path / "s.xml"
    assert main(["scene", "ipod-touch4", "--set", "spacer.index=1.49", "-o", str(xml), *extra]) == 0
    write_exr(tmp_path / "pattern.exr", np.ones((640, 960, 3)))
    text = xml.read_text()
    strips = text.count('<ref id="black"/>') - 1                          # the panel is black too
    assert strips == (0 if extra else 129 + 193) and ('type="dielectric"' in text) != bool(extra)
    mi = use_variant()
    assert mi.load_file(str(xml), spp=1).bbox().valid()


def test_scene_command_writes_the_round_mask_mesh_and_a_striped_texture(tmp_path):
    from vcsim.render import use_variant
    pattern = tmp_path / "in.exr"
    write_exr(pattern, np.full((120, 160, 3), 0.5))
    xml = tmp_path / "round.xml"
    assert main(["scene", "ipod-touch4", *SMALL, "--set", "mask.pinhole_shape=circle", "--set",
                 "panel.subpixels=rgb-stripes", "--texture-from", str(pattern), "-o", str(xml)]) == 0
    assert (tmp_path / "round.mask.ply").exists()
    assert read_image(tmp_path / "pattern.exr").shape == (120, 480, 3)
    mi = use_variant()
    image = np.array(mi.render(mi.load_file(str(xml), spp=16)), dtype=np.float64)
    assert image.shape == (72, 96, 3)
    # the 0.5 grey pattern, seen through round holes and striped subpixels, is 0.5 grey again
    # once the photograph is divided by the exposure (the round holes' open area): per channel,
    # over the interior cells (~80 rays each, so within 10%)
    from vcsim.render.photo import film_to_perceived
    from vcsim.render.scene import exposure, film_for
    cfg = load_config("ipod-touch4", CROP + ["mask.pinhole_shape=circle", "panel.subpixels=rgb-stripes"])
    perceived = film_to_perceived(cfg, film_for(cfg), image, exposure(cfg))
    interior = LightFieldProjection(cfg).interior()
    assert perceived[interior].mean(axis=0) == pytest.approx([0.5, 0.5, 0.5], rel=0.1)


# ---- the report's elements ------------------------------------------------------------------

def _validated(folder: Path, overrides=(), model_overrides=None, samples=256):
    cfg = load_config("ipod-touch4", CROP + list(overrides))
    model = load_config("ipod-touch4", CROP + list(overrides) + list(model_overrides)) if model_overrides else None
    target = make_target("camera", cfg.lightfield_width, cfg.lightfield_height)
    run = run_validation(cfg, target, model=model, samples=samples, progress=False)
    junit = folder.parent / f"{folder.name}.junit.xml"
    folder.mkdir()
    write_validation_junit(junit, cfg, write_validation(folder, cfg, run))
    return cfg, run, json.loads((folder / "metrics.json").read_text()), junit


@pytest.fixture(scope="module")
def right(tmp_path_factory):
    """The right model: the acrylic display modelled as acrylic."""
    folder = tmp_path_factory.mktemp("right") / "v"
    return (folder, *_validated(folder, ["spacer.index=1.49"], samples=1024))


@pytest.fixture(scope="module")
def wrong(tmp_path_factory):
    """The seed's air model of the acrylic display."""
    folder = tmp_path_factory.mktemp("wrong") / "v"
    return (folder, *_validated(folder, ["spacer.index=1.49"], ["spacer.index=1.0"], samples=1024))


def _strict_json(text):
    def refuse(name):
        raise ValueError(f"bare {name} in metrics.json")
    return json.loads(text, parse_constant=refuse)


def _junit(path):
    root = ET.parse(path).getroot()
    suite = root.find("testsuite")
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    return root, suite, cases


def test_the_z_test_is_the_shared_sidak_test_and_its_histogram_counts_the_cells(wrong):
    folder, cfg, run, m, _ = wrong
    judged = LightFieldProjection(load_config("ipod-touch4", CROP + ["spacer.index=1.0"])).interior()
    for case in CASES:
        rendered, predicted, variance = (read_image(folder / f"{case}_{k}.exr") for k in
                                         ("rendered", "predicted", "variance"))
        mask = judged & (variance > 0)
        cells = int(mask.sum())
        assert m[case]["z_test"]["untested"] == int((judged & (variance <= 0)).sum()) == 0
        z = (rendered - predicted)[mask] / np.sqrt(variance[mask])
        dof = m["passes"] - 1
        threshold = student_t.isf((1 - 0.99 ** (1 / cells)) / 2, dof)
        t = m[case]["z_test"]
        assert t["cells"] == cells and t["dof"] == dof
        assert t["z_threshold"] == pytest.approx(threshold, rel=1e-9)
        assert t["failing_fraction"] == pytest.approx(np.mean(np.abs(z) > threshold), abs=1e-12)
        assert t["global_z"] == pytest.approx(np.sum((rendered - predicted)[mask]) / np.sqrt(np.sum(variance[mask])),
                                              rel=1e-4)
        assert t["passed"] == (t["failing_fraction"] <= 0.002 and abs(t["global_z"]) <= 4)
        hist = m[case]["z_histogram"]
        counts, _ = np.histogram(z, bins=np.array(hist["edges"]))
        assert np.array_equal(counts, hist["counts"])
        assert sum(hist["counts"]) + hist["below"] + hist["above"] == cells
        z_map = read_image(folder / f"{case}_z.exr")
        assert np.isnan(z_map[~judged]).all() and np.allclose(z_map[mask], z, rtol=1e-5, atol=1e-5)


def test_junit_marks_the_air_model_of_acrylic_failing_and_the_right_model_passing(right, wrong):
    _, _, _, m_right, junit_right = right
    root, suite, cases = _junit(junit_right)
    assert root.get("tests") == suite.get("tests") == "3" and suite.get("failures") == "0"
    assert set(cases) == set(CASES) and not any(c.find("failure") is not None for c in cases.values())
    assert all(m_right[c]["z_test"]["passed"] for c in CASES)
    _, _, _, m_wrong, junit_wrong = wrong
    root, suite, cases = _junit(junit_wrong)
    failed = {name for name, c in cases.items() if c.find("failure") is not None}
    assert "prefiltered" in failed and "conventional" not in failed       # no spacer on a conventional display
    assert suite.get("failures") == root.get("failures") == str(len(failed)) and suite.get("tests") == "3"
    assert failed == {c for c in CASES if not m_wrong[c]["z_test"]["passed"]}
    message = cases["prefiltered"].find("failure").get("message")
    assert "beyond" in message and "global z" in message
    props = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert props["estimator"] == "holes" and props["mitsuba"] == m_wrong["versions"]["mitsuba"]


def test_convergence_replays_the_passes(right, wrong):
    for _, _, _, m, _ in (right, wrong):
        for case in CASES:
            rows = m[case]["convergence"]
            assert [r["passes"] for r in rows] == [1, 2, 4, 8, 16] == [r["samples"] // 64 for r in rows]
            last = rows[-1]                                   # all passes: the run's own figures
            assert last["agreement_psnr_db"] == pytest.approx(m[case]["agreement_psnr_db"], abs=1e-9)
            assert last["noise_floor_psnr_db"] == pytest.approx(m[case]["noise_floor_psnr_db"], abs=1e-9)
            noise = [r["noise_rms"] for r in rows]
            assert np.allclose(np.array(noise) * np.sqrt([r["passes"] for r in rows]), noise[0])
    # the right model follows its noise floor down; the wrong one levels off at its own error
    right_rows, wrong_rows = right[3]["prefiltered"]["convergence"], wrong[3]["prefiltered"]["convergence"]
    assert all(abs(r["agreement_psnr_db"] - r["noise_floor_psnr_db"]) < 1.0 for r in right_rows)
    gain = wrong_rows[-1]["agreement_psnr_db"] - wrong_rows[0]["agreement_psnr_db"]
    assert gain < 4 < wrong_rows[-1]["noise_floor_psnr_db"] - wrong_rows[0]["noise_floor_psnr_db"]
    assert wrong[3]["prefiltered"]["model_error_rms"] > 3 * right[3]["prefiltered"]["model_error_rms"]


def test_photograph_flip_and_contrast_are_what_they_claim(right):
    folder, cfg, run, m, _ = right
    h, w = cfg.lightfield_height, cfg.lightfield_width
    mask = LightFieldProjection(cfg).interior()
    ppd = metrics.pixels_per_degree(cfg.pinhole_pitch_mm, cfg.eye.distance_mm)
    for case in CASES:
        c = m[case]
        rendered = read_image(folder / f"{case}_rendered.exr")
        # the photograph (hole-sampled at 3 x 3 film pixels per cell) holds the rendered image
        photo = read_image(folder / f"{case}_photo.exr")
        assert photo.shape == (3 * h, 3 * w, 3) and c["photo"]["source"] == "hole sampling"
        blocks = photo.reshape(h, 3, w, 3, 3).mean(axis=(1, 3, 4)) / c["photo"]["exposure"]
        assert np.allclose(blocks, rendered, rtol=1e-5, atol=1e-6)
        reference = run["images"]["target"] if case != "prefiltered" else run["images"]["target"]
        flip = read_image(folder / f"{case}_flip.exr")
        assert np.nanmean(flip) == pytest.approx(c["rendered"]["flip_error"], rel=1e-6)
        assert c["rendered"]["flip_error"] == pytest.approx(
            1 - metrics.flip_score(np.clip(rendered, 0, 1), reference, mask, ppd), abs=1e-6)
        assert c["rendered"]["rms_contrast"] == pytest.approx(rendered[mask].std() / rendered[mask].mean(), rel=1e-6)
        assert c["rendered"]["contrast"] > 0.95            # the seed's Michelson contrast: ~1, for every case
    # what separates the methods: contrast in the finer bands, where defocus removes it
    fine = -2                                               # the 1.4-2.8 cycles per degree octave
    assert m["prefiltered"]["rendered"]["band_contrast"][fine] > 2 * m["uncorrected"]["rendered"]["band_contrast"][fine]
    assert m["prefiltered"]["rendered"]["flip_error"] < m["uncorrected"]["rendered"]["flip_error"]


def test_metrics_json_is_strict_and_carries_the_provenance(right):
    folder, cfg, run, m, _ = right
    data = _strict_json((folder / "metrics.json").read_text())
    assert data == m
    import drjit
    import mitsuba

    import vcsim
    assert m["versions"]["vcsim"] == vcsim.__version__ and m["versions"]["mitsuba"] == mitsuba.__version__
    assert m["versions"]["drjit"] == drjit.__version__ and m["variant"] and m["seed"] == 0
    assert m["geometry"]["views_in_pupil"] == pytest.approx(1.12, abs=0.01) and isinstance(m["flags"], list)
    assert all(m[c]["render_seconds"] > 0 for c in CASES) and m["solve"]["seconds"] > 0 and m["seconds"] > 0
    assert m["report_seconds"] > 0
    head = subprocess.run(["git", "-C", str(Path(vcsim.__file__).parent), "rev-parse", "HEAD"],
                          capture_output=True, text=True)
    if head.returncode == 0:
        assert m["git"]["commit"] == head.stdout.strip()
    else:
        assert "git" not in m


def test_infinite_figures_become_null_with_a_reason():
    from vcsim.util.outputs import json_text
    text = json_text({"a": {"agreement_psnr_db": math.inf, "x": [1.0, math.nan]}, "b": np.float32(2.5)})
    data = _strict_json(text)
    assert data["a"]["agreement_psnr_db"] is None and "identical" in data["null_because"]["a.agreement_psnr_db"]
    assert data["a"]["x"] == [1.0, None] and data["b"] == 2.5 and data["null_because"]["a.x[1]"] == "nan"


def test_report_is_self_contained_and_references_only_its_own_files(right):
    folder = right[0]
    html = (folder / "report.html").read_text()
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)["']""", html)
    assert refs and not re.search(r"https?://|//cdn|<script|<link", html)
    for ref in refs:
        assert (folder / ref).is_file(), ref
    for name in [f"{c}_panel.png" for c in CASES] + ["convergence.png", "contrast.png", "metrics.json"]:
        assert name in refs
    for word in ("Michelson", "RMS contrast", "Sidak", "FLIP", "views in pupil", "git commit", "Dr.Jit", "PASS"):
        assert word in html
    from PIL import Image
    for c in CASES:
        with Image.open(folder / f"{c}_panel.png") as image:
            assert image.size[0] > 1000


def test_junit_writer_counts_and_escapes(tmp_path):
    cases = [JUnitCase("a", "k", True, 1.5, details="fine"), JUnitCase("b <&>", "k", False, 0.25, "bad \"z\" & more"),
             JUnitCase("c", "k", True)]
    path = write_junit(tmp_path / "r.xml", "suite", cases, properties={"seed": 3})
    root, suite, parsed = _junit(path)
    assert (root.get("tests"), root.get("failures"), suite.get("errors")) == ("3", "1", "0")
    assert float(suite.get("time")) == pytest.approx(1.75)
    assert parsed["b <&>"].find("failure").get("message") == 'bad "z" & more'
    assert parsed["a"].find("failure") is None and parsed["a"].find("system-out").text == "fine"
    assert [p.get("value") for p in suite.iter("property")] == ["3"]


# ---- the metrics the report relies on ---------------------------------------------------------

def _grating(amplitude=0.4, frequency=0.1, mean=0.5, shape=(64, 160)):
    x = np.arange(shape[1])
    return mean * (1 + amplitude * np.sin(2 * np.pi * frequency * x)) * np.ones((shape[0], 1))


def test_rms_contrast_of_a_grating_is_its_amplitude_over_root_two():
    for amplitude in (0.1, 0.4, 0.9):
        grating = _grating(amplitude, frequency=0.05)               # 8 whole periods, samples on the peaks
        assert metrics.rms_contrast(grating) == pytest.approx(amplitude / math.sqrt(2), rel=1e-12)
        assert metrics.michelson_contrast(grating) == pytest.approx(amplitude, rel=1e-12)
    assert metrics.rms_contrast(np.full((8, 8), 0.3)) == 0.0 and metrics.rms_contrast(np.zeros((4, 4))) == 0.0
    # masked and RGB: the same figure
    rgb = np.repeat(_grating(0.4)[..., None], 3, axis=2)
    mask = np.zeros((64, 160), bool)
    mask[10:20, :] = True
    assert metrics.rms_contrast(rgb, mask) == pytest.approx(0.4 / math.sqrt(2), rel=1e-12)


def test_band_contrast_puts_a_grating_in_its_band():
    for frequency, band in ((0.02, 0), (0.05, 1), (0.1, 2), (0.2, 3), (0.35, 4)):
        contrast = metrics.band_contrast(_grating(0.4, frequency, shape=(128, 256)))
        assert contrast[band] == pytest.approx(0.4 / math.sqrt(2), rel=0.03), (frequency, contrast)
        assert np.delete(contrast, band).max() < 0.02
    assert np.all(metrics.band_contrast(np.full((32, 32), 0.5)) == 0)
    noise = np.random.default_rng(0).random((64, 96))
    whole = metrics.band_contrast(noise, edges=[0.0, 0.5, 0.75])    # everything but the DC term
    assert math.sqrt(np.sum(whole ** 2)) == pytest.approx(metrics.rms_contrast(noise), rel=0.05)
    with pytest.raises(metrics.VcsimError):
        metrics.band_contrast(noise, edges=[0.2, 0.1])


def test_cell_z_test_is_regress_compare_and_handles_estimated_and_zero_variance():
    from vcsim.validate.regress import compare
    rng = np.random.default_rng(1)
    reference = rng.random((24, 32))
    variance = np.full_like(reference, 1e-4)
    test = reference + rng.normal(0, 1e-2, reference.shape)
    shared = metrics.cell_z_test(test, reference, variance * (1 + 1 / 64))
    regress = compare(test, reference, variance, 64)
    assert (shared.passed, shared.failing_fraction, shared.global_z) == (regress.passed, regress.failing_fraction,
                                                                          regress.global_z)
    assert shared.z_threshold == pytest.approx(4.359, abs=1e-3)        # Sidak over 768 cells at 1%
    broken = test.copy()
    broken[3, 4] += 0.2                                                 # one cell 20 sigma off: 0.13%
    assert metrics.cell_z_test(broken, reference, variance).passed     # of the cells, within the 0.2% allowed
    broken[9, 9] -= 0.2                                                 # two: 0.26%
    assert not metrics.cell_z_test(broken, reference, variance).passed
    assert not metrics.cell_z_test(test + 0.002, reference, variance).passed     # global: 0.2 sigma everywhere
    t = metrics.cell_z_test(test, reference, variance, dof=7)
    assert t.z_threshold == pytest.approx(student_t.isf((1 - 0.99 ** (1 / 768)) / 2, 7))
    dark = variance.copy()
    dark[0, 0] = 0.0
    with pytest.raises(metrics.VcsimError):
        metrics.cell_z_test(test, reference, dark)
    exact = test.copy()
    exact[0, 0] = reference[0, 0]
    assert metrics.cell_z_test(exact, reference, dark, exact_tolerance=1e-6).z[0, 0] == 0
    off = metrics.cell_z_test(test, reference, dark, exact_tolerance=1e-9)    # every pass missed: no estimate
    assert np.isnan(off.z[0, 0]) and np.isnan(off.p_values[0, 0]) and (off.untested, off.cells) == (1, 767)


def test_diffraction_gap_counts_the_difference_in_render_standard_errors():
    from vcsim.validate import diffraction_gap
    rng = np.random.default_rng(8)
    predicted = 0.2 + 0.6 * rng.random((20, 30))
    variance = np.full(predicted.shape, 1e-4)
    variance[0, 0] = 0.0          # a cell every ray saw alike: z = 0 if equal, else not tested (the Z-test's rule)
    mask = np.ones(predicted.shape, bool)
    same, z = diffraction_gap(predicted.copy(), predicted, predicted, variance, mask, None)
    assert same["meaningful"] and same["z_rms"] == 0.0 and same["tested"] == mask.sum() and np.all(z == 0)
    off = predicted + 5 * np.sqrt(1e-4) * np.sign(rng.standard_normal(predicted.shape))
    far, z = diffraction_gap(off, predicted, predicted, variance, mask, None)   # Sidak over 599 cells: |z| > 4.3
    assert not far["meaningful"] and abs(far["z_rms"] - 5.0) < 1e-9 and far["resolved_fraction"] == 1.0
    assert far["tested"] == mask.sum() - 1 and np.isnan(z[0, 0])
    assert far["gap_db"] > 0 and math.isfinite(far["wave_vs_geometric_psnr_db"])


def test_validate_reports_the_wave_model_beside_the_geometric_render(right):
    """The acrylic iPod crop: the geometric render agrees with the geometric prediction, and the
    wave model's prediction is there beside it, costing the prefiltered image and not the others."""
    folder, cfg, run, m, _ = right
    for case in CASES:
        d = m[case]["diffraction"]
        assert (folder / f"{case}_wave.exr").exists()
        assert d["gap_db"] == pytest.approx(d["geometric_psnr_db"] - d["wave"]["psnr_db"])
    assert m["conventional"]["diffraction"]["z_rms"] < 0.01            # no mask, nothing to diffract
    assert m["prefiltered"]["diffraction"]["gap_db"] > 0.3             # the views blur into each other
    assert m["prefiltered"]["diffraction"]["z_rms"] > m["uncorrected"]["diffraction"]["z_rms"]
    html = (folder / "report.html").read_text()
    assert "diffraction.png" in html and (folder / "diffraction.png").exists()
