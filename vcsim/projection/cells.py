"""Which cells the metrics judge: the interior of the display (cells farther than the blur radius
from its edges, :func:`interior_cells`), checked large enough to judge (:func:`judged_cells`).
"""

from __future__ import annotations

import numpy as np

from vcsim.errors import VcsimError
from vcsim.hardware import build_hardware
from vcsim.optics import refracted_offset
from vcsim.projection.quadrature import Quadrature
from vcsim.projection.wave_tables import Wave


def interior_cells(source, quadrature: Quadrature | None = None) -> np.ndarray:
    """Boolean (h, w) mask of cells farther than the blur radius from the display edge.

    The margin adds the largest chief-ray landing offset (rays from edge pinholes can land
    beyond the panel), one pinhole pitch and, for the wave model, the reach of the kept
    diffraction kernel on the panel (:class:`Wave`). All-ones patterns give 1 exactly here (the
    thin-lens and reduced eyes; a traced eye gives its own white). The blur radius is the
    hardware's (:attr:`vcsim.hardware.Hardware.blur_radius_mm`: the thin lens's
    ``a |1 - d_o/d_f| / 2``, per axis the reduced eye's, or a traced eye's largest over the display).
    ``source``: a :class:`~vcsim.hardware.Hardware` or what builds one (a configuration).
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    kp = cfg.pinhole_pitch_mm
    half = np.array([cfg.width_mm, cfg.height_mm]) / 2
    eye = np.array([cfg.eye.offset_x_mm, cfg.eye.offset_y_mm])
    reach = (half + np.abs(eye) + cfg.eye.pupil_mm / 2) / cfg.eye.distance_mm
    landing = refracted_offset(reach, cfg.spacer.gap_mm, cfg.spacer.index).max()
    wave = Wave.of(hardware, quadrature or Quadrature())
    landing += 0.0 if wave is None else wave.reach_mm(cfg)
    blur_x, blur_y = hardware.blur_radius_mm
    margin_x, margin_y = blur_x + landing + kp, blur_y + landing + kp
    h, w = cfg.lightfield_height, cfg.lightfield_width
    x = (np.arange(w) + 0.5) * kp
    y = (np.arange(h) + 0.5) * kp
    ok_x = (x > margin_x) & (x < w * kp - margin_x)
    ok_y = (y > margin_y) & (y < h * kp - margin_y)
    return ok_y[:, None] & ok_x[None, :]


MIN_JUDGED_CELLS = 3   # SSIM's smallest window


def judged_cells(source) -> np.ndarray:
    """The cells every metric is computed on: the interior, checked to be large enough to judge.

    Parameters
    ----------
    source : LightFieldProjection, StackedProjection or DisplayConfig
        An operator (its ``interior()``) or a configuration (:func:`interior_cells`).

    Returns
    -------
    (h, w) bool array. A display whose interior is narrower than :data:`MIN_JUDGED_CELLS` on a
    side (too small for its blur) is refused with a one-line :class:`VcsimError`.
    """
    mask = source.interior() if hasattr(source, "interior") else interior_cells(source)
    rows, cols = int(mask.any(axis=1).sum()), int(mask.any(axis=0).sum())
    if min(rows, cols) < MIN_JUDGED_CELLS:
        shape = mask.shape
        raise VcsimError(f"the display's interior (cells farther than the blur radius from its edges) is "
                         f"{cols}x{rows} of its {shape[1]}x{shape[0]} cells, too small to judge (at least "
                         f"{MIN_JUDGED_CELLS}x{MIN_JUDGED_CELLS}): use a larger panel or less defocus")
    return mask
