"""``vcsim eye`` and ``vcsim psf``: the eye model as a clinician and an optician would read it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.images.io import read_image


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_zernike_eye_refraction_is_the_power_vector_of_its_coefficients(capsys):
    """Thibos et al.: M = -4 sqrt3 c20 / r^2, J0 = -2 sqrt6 c22 / r^2, J45 = -2 sqrt6 c2-2 / r^2, on top of
    the thin lens' own defocus; a clinical cylinder C x alpha adds J0 = -(C/2) cos 2a, J45 = -(C/2) sin 2a."""
    c = [0, 0, 0, 0.1, 0.3, -0.2]
    e = run_json(capsys, "eye", "ipod-touch4", "--set", "eye.model=zernike", "--set", f"eye.zernike_um={c}",
                 "--set", "eye.cylinder_d=-0.5", "--set", "eye.axis_deg=30", "--json")
    r2 = 3.0 ** 2
    lens_rx = 1000 / 250 - 1000 / 450
    m = lens_rx - 4 * math.sqrt(3) * c[4] / r2
    j0 = -2 * math.sqrt(6) * c[5] / r2 + 0.25 * math.cos(math.radians(60))
    j45 = -2 * math.sqrt(6) * c[3] / r2 + 0.25 * math.sin(math.radians(60))
    got = e["refraction"]
    assert got["M"] == pytest.approx(m, abs=1e-9)
    assert got["J0"] == pytest.approx(j0, abs=1e-9) and got["J45"] == pytest.approx(j45, abs=1e-9)
    assert got["cylinder_d"] == pytest.approx(-2 * math.hypot(j0, j45), abs=1e-9)
    assert got["sphere_d"] == pytest.approx(m - got["cylinder_d"] / 2, abs=1e-9)
    assert len(e["zernike_um"]) == 28 and e["rms_hoa_um"] == pytest.approx(0.0, abs=1e-12)


def test_the_navarro_eye_accommodates_to_the_asked_focus(capsys):
    """Given a focus, the schematic eye solves its accommodation; that accommodation gives the focus back,
    an eye that focuses nearer needs more, and the 6 mm pupil shows positive spherical aberration."""
    far = run_json(capsys, "eye", "ipod-touch4", "--set", "eye.model=schematic", "--json")
    near = run_json(capsys, "eye", "ipod-touch4", "--set", "eye.model=schematic", "--set", "eye.focus_mm=300",
                    "--json")
    back = run_json(capsys, "eye", "ipod-touch4", "--set", "eye.model=schematic",
                    "--set", f"eye.accommodation_d={near['accommodation_d']}", "--json")
    assert far["focus_mm"] == pytest.approx(450, rel=1e-9)
    assert back["focus_mm"] == pytest.approx(300, rel=1e-6)
    assert near["accommodation_d"] > far["accommodation_d"] > 0
    assert far["zernike_um"][12] > 0.05 and "traces this eye across the field" in far["note"]
    assert 58 < far["power_d"] < 66


def test_psf_in_focus_is_airy_and_strongly_defocused_is_the_geometric_disk(tmp_path, capsys):
    assert main(["psf", "ipod-touch4", "--set", "eye.focus_mm=250", "--out", str(tmp_path / "focus")]) == 0
    assert main(["psf", "ipod-touch4", "--out", str(tmp_path / "blur")]) == 0
    capsys.readouterr()
    focus = json.loads((tmp_path / "focus" / "psf.json").read_text())
    assert focus["strehl"] == pytest.approx(1.0, abs=1e-6)
    image = read_image(tmp_path / "focus" / "psf_fourier.exr")
    n = image.shape[0] // 2
    profile = image[n, n:]                                      # along +x from the centre
    first_dark = focus["step_mm"] * (np.flatnonzero(np.diff(np.sign(np.diff(profile))) > 0)[0] + 1)
    assert first_dark == pytest.approx(1.22 * 555e-6 / 6.0 * 250, abs=focus["step_mm"])
    blur = json.loads((tmp_path / "blur" / "psf.json").read_text())
    ee = blur["encircled_energy"]
    assert np.max(np.abs(np.array(ee["fourier"]) - np.array(ee["geometric"]))) < 0.05
    disk_radius = 6.0 * (1 - 250 / 450) / 2                     # geometric blur disk on the display
    assert blur["ee50_radius_mm"]["geometric"] == pytest.approx(disk_radius / math.sqrt(2), rel=0.05)
    for name in ("psf_geometric.png", "psf_fourier.png", "psf.png", ".vcsim-output.json"):
        assert (tmp_path / "blur" / name).is_file()


def test_the_camera_preset_is_a_50mm_f8_lens_focused_at_450mm(capsys):
    """The seed photographed through a 50 mm f/8 lens: a thick N-BK7 singlet of f = 50 mm at 587.6 nm
    (about 20 D), a 6.25 mm entrance pupil, the sensor at the image of the 450 mm plane."""
    e = run_json(capsys, "eye", "ipod-touch4-camera", "--json")
    assert e["model"] == "schematic" and e["pupil_mm"] == 6.25 and e["accommodation_d"] is None
    assert e["focus_mm"] == pytest.approx(450, rel=1e-9)
    assert e["power_d"] == pytest.approx(20.0, abs=0.1)
    assert e["refraction"]["M"] == pytest.approx(1000 / 250 - 1000 / 450, abs=0.1)


def test_eye_at_a_field_angle(capsys):
    """The Navarro eye 8.5 deg off its axis has astigmatism (its tangential focus nearer) and coma it
    has not on the axis; an isoplanatic model is the same everywhere. Both foci are printed."""
    navarro = ("eye", "ipod-touch4", "--set", "eye.model=schematic")
    axis = run_json(capsys, *navarro, "--json")
    edge = run_json(capsys, *navarro, "--field-deg", "8.5", "0", "--json")
    assert edge["field_deg"] == [8.5, 0.0] and axis["field_deg"] == [0.0, 0.0]
    assert abs(axis["refraction"]["J0"]) < 1e-9 and edge["refraction"]["J0"] < -0.1
    assert abs(axis["zernike_um"][8]) < 1e-9 and edge["zernike_um"][8] == pytest.approx(0.351, abs=2e-3)
    assert axis["focus_mm"] == pytest.approx(450.0) and axis["paraxial_focus_mm"] == pytest.approx(570.9, abs=0.1)
    diagonal = run_json(capsys, *navarro, "--field-deg", "6", "6", "--json")
    assert abs(diagonal["refraction"]["J45"]) > 0.05            # astigmatism along the diagonal's meridian
    thin = [run_json(capsys, "eye", "ipod-touch4", "--field-deg", f, "0", "--json") for f in ("0", "8.5")]
    assert thin[0]["refraction"] == thin[1]["refraction"] and thin[0]["zernike_um"] == thin[1]["zernike_um"]
    assert main(["eye", "ipod-touch4", "--set", "eye.model=schematic", "--field-deg", "8.5", "0"]) == 0
    text = capsys.readouterr().out
    assert "at field (8.5, 0) deg" in text and "paraxial_focus" in text and "best: minimum RMS" in text
