"""EXR for float images, sRGB PNG at the boundary."""

import numpy as np
import pytest

from vcsim.errors import VcsimError
from vcsim.images.io import check_radiance, linear_to_srgb, read_image, srgb_to_linear, write_exr, write_png
from vcsim.util.outputs import Outputs, is_marked


def test_exr_round_trip_is_exact_in_float32(tmp_path, rng):
    for image in (rng.random((7, 9)), rng.random((5, 4, 3))):
        path = write_exr(tmp_path / f"im{image.ndim}.exr", image)
        np.testing.assert_array_equal(read_image(path), image.astype(np.float32))


def test_png_is_srgb_encoded_and_decoded(tmp_path, rng):
    image = rng.random((6, 6, 3))
    back = read_image(write_png(tmp_path / "im.png", image))
    assert np.abs(linear_to_srgb(back) - linear_to_srgb(image)).max() <= 0.5 / 255 + 1e-9
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(image)), image, atol=1e-12)


def test_writes_are_atomic_marked_and_claims_refuse_overwrites(tmp_path):
    """A write goes to a temporary sibling renamed into place and carries vcsim's mark; claiming
    refuses an existing file without force, and with force accepts vcsim's own."""
    path = write_exr(tmp_path / "a.exr", np.zeros((2, 2)))
    assert is_marked(path, "exr") and is_marked(write_png(tmp_path / "a.png", np.zeros((2, 2))), "png")
    with pytest.raises(VcsimError, match="--force"):
        Outputs(force=False).file(path, "exr")
    with Outputs(force=True) as out:
        write_exr(out.file(path, "exr"), np.ones((2, 2)))
    assert read_image(path).max() == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "a.png"]      # no temporary left


def test_a_one_bit_png_and_a_folder_as_an_image(tmp_path):
    """A 1-bit PNG reads as black and white (not "Invalid integer data type 'b'"); a folder is named one."""
    from PIL import Image
    Image.fromarray(np.array([[True, False]])).save(tmp_path / "bits.png")
    np.testing.assert_array_equal(read_image(tmp_path / "bits.png"), [[1.0, 0.0]])
    with pytest.raises(VcsimError, match="is a folder"):
        read_image(tmp_path)


def test_bad_images_are_refused(tmp_path):
    with pytest.raises(VcsimError, match="not found"):
        read_image(tmp_path / "missing.exr")
    (tmp_path / "junk.exr").write_bytes(b"not an exr")
    with pytest.raises(VcsimError, match="cannot read"):
        read_image(tmp_path / "junk.exr")
    with pytest.raises(VcsimError, match="outside"):
        check_radiance(np.array([0.5, 1.2]), "pattern")
    with pytest.raises(VcsimError, match="NaN"):
        check_radiance(np.array([np.nan]), "pattern")


@pytest.mark.parametrize("size", [(4000, 1), (1, 3000), (7, 5)])
def test_built_in_photographs_fit_any_aspect(size):
    """A display far wider than tall (a strip) crops at least one row of the photograph."""
    from vcsim.images.targets import make_target
    width, height = size
    image = make_target("camera", width, height)
    assert image.shape[:2] == (height, width) and np.all(np.isfinite(image)) and 0 < image.mean() < 1
