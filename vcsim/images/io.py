"""Image files: EXR (OpenEXR) for every float image, PNG (sRGB) only at the boundary.

Inside vcsim images are linear radiance, float arrays of shape (h, w) or (h, w, 3), row 0 at the
top. PNGs are sRGB-decoded on read and sRGB-encoded (8-bit) on write; EXRs are stored as 32-bit
float, one ``Y`` channel for grey or ``RGB`` for colour.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v3
import numpy as np
import OpenEXR

from vcsim.errors import VcsimError, one_line
from vcsim.util.outputs import MARK_KEY, WRITTEN_BY, atomic_file, public_path


def srgb_to_linear(values):
    """IEC 61966-2-1 sRGB decoding."""
    v = np.asarray(values, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(values):
    """IEC 61966-2-1 sRGB encoding (input clipped to [0, 1])."""
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def read_image(path) -> np.ndarray:
    """Read an image file as linear radiance.

    Parameters
    ----------
    path : str or Path
        An OpenEXR file (linear) or a PNG (sRGB-decoded; grey + alpha reads as grey, RGBA as RGB,
        1-bit as black and white).

    Returns
    -------
    (h, w) or (h, w, 3) float64 array
        One line of :class:`VcsimError` for a missing, unreadable or unsupported file.
    """
    path = Path(path)
    if path.is_dir():
        raise VcsimError(f"{path} is a folder, not an image file (.exr or .png)")
    if not path.is_file():
        raise VcsimError(f"image file not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".exr":
            with OpenEXR.File(str(path)) as exr:
                channels = exr.channels()
                name = "RGB" if "RGB" in channels else "RGBA" if "RGBA" in channels else next(iter(channels))
                image = np.asarray(channels[name].pixels, dtype=np.float64)
        elif suffix == ".png":
            raw = imageio.v3.imread(path)
            peak = 1 if raw.dtype == bool else np.iinfo(raw.dtype).max    # a 1-bit PNG reads as bool
            image = srgb_to_linear(raw.astype(np.float64) / peak)
        else:
            raise VcsimError(f"{path}: unsupported image type {suffix!r} (use .exr or .png)")
    except VcsimError:
        raise
    except Exception as exc:  # a corrupt or truncated file
        raise VcsimError(f"{path}: cannot read image ({one_line(exc)})") from None
    if image.ndim == 3 and image.shape[2] in (2, 4):     # grey + alpha, RGB + alpha: alpha dropped
        image = image[..., :-1]
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3) or min(image.shape[:2]) < 1:
        raise VcsimError(f"{path}: expected a grey or RGB image, got an array of shape {image.shape}")
    return np.ascontiguousarray(image)


RADIANCE_TOLERANCE = 1e-5


def check_radiance(image: np.ndarray, what: str) -> np.ndarray:
    """Refuse NaNs, infinities and values outside [0, 1] (with a one-line message).

    Values within :data:`RADIANCE_TOLERANCE` of the range (float32 round-off, e.g. vcsim's own
    perceived images, whose white is 1 to ~1e-7) are clipped into it.
    """
    if not np.all(np.isfinite(image)):
        raise VcsimError(f"{what} contains NaN or infinite values")
    lo, hi = float(np.min(image)), float(np.max(image))
    if lo < -RADIANCE_TOLERANCE or hi > 1 + RADIANCE_TOLERANCE:
        raise VcsimError(f"{what} has values outside [0, 1] (min {lo:.4g}, max {hi:.4g}; "
                         f"tolerance {RADIANCE_TOLERANCE:g})")
    return np.clip(image, 0.0, 1.0)


def _unwritable(path: Path, exc: Exception) -> VcsimError:
    """One line for a failed write (a full disk, a vanished folder), naming the file as the user did."""
    if isinstance(exc, OSError) and exc.strerror:
        reason = exc.strerror
    else:                         # OpenEXR: 'Failed to write ... file "PATH". No space left on device.'
        reason = one_line(exc).rsplit('". ', 1)[-1].rstrip(".")
    return VcsimError(f"cannot write {public_path(str(path))}: {reason}")


def write_exr(path, image) -> Path:
    """Write a linear float image as a 32-bit float EXR, marked as vcsim's.

    Parameters
    ----------
    path : str or Path
        Written atomically (no half-written file); a command claims it first
        (:class:`vcsim.util.outputs.Outputs`). The header attribute ``vcsim`` marks it.
    image : (h, w) or (h, w, 3) array
        Linear radiance: one ``Y`` channel, or ``RGB``.

    Returns
    -------
    Path
    """
    path = Path(path)
    data = np.ascontiguousarray(image, dtype=np.float32)
    name = "RGB" if data.ndim == 3 else "Y"
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, MARK_KEY: WRITTEN_BY}
    try:
        with atomic_file(path) as temporary, OpenEXR.File(header, {name: data}) as exr:
            exr.write(str(temporary))
    except (OSError, RuntimeError) as exc:
        raise _unwritable(path, exc) from None
    return path


def write_png(path, image) -> Path:
    """Write a linear image as an 8-bit sRGB PNG, marked as vcsim's.

    Parameters
    ----------
    path : str or Path
        Written atomically; the text chunk ``vcsim`` marks it.
    image : (h, w) or (h, w, 3) array
        Linear radiance, clipped to [0, 1] and sRGB-encoded.

    Returns
    -------
    Path
    """
    from PIL import Image, PngImagePlugin
    path = Path(path)
    encoded = np.round(linear_to_srgb(image) * 255).astype(np.uint8)
    info = PngImagePlugin.PngInfo()
    info.add_text(MARK_KEY, WRITTEN_BY)
    try:
        with atomic_file(path) as temporary:
            Image.fromarray(encoded).save(temporary, format="PNG", pnginfo=info)
    except OSError as exc:
        raise _unwritable(path, exc) from None
    return path
