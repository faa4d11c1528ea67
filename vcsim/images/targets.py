"""Built-in target images, made at any light-field resolution (linear radiance in [0, 1])."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import skimage.data
import skimage.transform

from vcsim.errors import VcsimError
from vcsim.images.io import srgb_to_linear
from vcsim.util import memory


def _photo(loader):
    """A bundled scikit-image photograph, centre-cropped to the aspect, sRGB-decoded, resized."""
    def make(width: int, height: int) -> np.ndarray:
        image = srgb_to_linear(loader().astype(np.float64) / 255.0)
        rows, cols = image.shape[:2]
        keep_rows = min(rows, max(1, round(cols * height / width)))     # at least a row (a strip of a
        keep_cols = min(cols, max(1, round(rows * width / height)))     # display far wider than tall)
        r0, c0 = (rows - keep_rows) // 2, (cols - keep_cols) // 2
        image = image[r0:r0 + keep_rows, c0:c0 + keep_cols]
        return np.clip(skimage.transform.resize(image, (height, width), anti_aliasing=True), 0, 1)
    return make


def checker(width: int, height: int, cells: int = 4) -> np.ndarray:
    """Checkerboard of ``cells``-cell squares: the hard high-frequency target."""
    y, x = np.mgrid[0:height, 0:width]
    return ((x // cells + y // cells) % 2).astype(np.float64)


def siemens(width: int, height: int, spokes: int = 24) -> np.ndarray:
    """Siemens star: every spatial frequency up to the cell Nyquist limit at the centre."""
    y, x = np.mgrid[0:height, 0:width]
    angle = np.arctan2(y - (height - 1) / 2, x - (width - 1) / 2)
    return (np.sin(spokes * angle) > 0).astype(np.float64)


TARGETS = {
    "camera": _photo(skimage.data.camera),
    "astronaut": _photo(skimage.data.astronaut),
    "checker": checker,
    "siemens": siemens,
}


def make_target(name: str, width: int, height: int) -> np.ndarray:
    """A built-in target image, made at the light-field resolution.

    Parameters
    ----------
    name : str
        One of :data:`TARGETS`: ``camera``, ``astronaut`` (photographs, sRGB-decoded), ``checker``,
        ``siemens``, ``gratings``.
    width, height : int
        Light-field cells (pinholes) across and down.

    Returns
    -------
    (height, width) or (height, width, 3) array
        Linear radiance in [0, 1].
    """
    if name not in TARGETS:
        raise VcsimError(f"unknown built-in target {name!r} (known: {', '.join(TARGETS)})")
    memory.require(64.0 * width * height, f"a {width}x{height} target image")
    return TARGETS[name](width, height)


def read_target(spec: str, width: int, height: int, resize: bool = False) -> np.ndarray:
    """A target for a ``width`` x ``height`` light field: a built-in name or an image file.

    An image of another size is an error unless ``resize`` (anti-aliased resampling).
    """
    from vcsim.images.io import check_radiance, read_image
    if spec in TARGETS and not Path(spec).exists():
        return make_target(spec, width, height)
    if not Path(spec).exists():
        raise VcsimError(f"target {spec!r} is neither a built-in target ({', '.join(TARGETS)}) nor an image file")
    target = check_radiance(read_image(spec), f"target {spec}")
    if target.shape[:2] != (height, width):
        if not resize:
            raise VcsimError(f"target {spec} is {target.shape[1]}x{target.shape[0]} but the light field "
                             f"is {width}x{height} (resampling was not asked for)")
        target = np.clip(skimage.transform.resize(target, (height, width) + target.shape[2:],
                                                  anti_aliasing=True), 0, 1)
    return target


def gratings(width: int, height: int, periods=(2, 3, 4, 6)) -> np.ndarray:
    """Square-wave bar gratings, one horizontal strip per period (cells), finest on top.

    The 2-cell strip sits at the light field's Nyquist limit (Eq. 6.4), beyond a conventional
    display's defocus cut-off: the hard high-frequency target.
    """
    y, x = np.mgrid[0:height, 0:width]
    period = np.asarray(periods)[np.minimum(y * len(periods) // max(height, 1), len(periods) - 1)]
    return ((x % period) < period / 2).astype(np.float64)


TARGETS["gratings"] = gratings
