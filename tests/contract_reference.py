"""An independent brute-force reference of the projection's contract, for the accuracy tests: a
forward-traced randomised-QMC estimate of the perceived image written from the contract alone
(exact 3-D Snell refraction, one pinhole at a time), and the small displays the tests run on."""

import numpy as np
from scipy.stats import qmc

from vcsim.config import load_config


def small_config(pinholes: int = 20, *overrides: str):
    """The iPod preset cut down to ``pinholes`` x ``pinholes`` (same optics)."""
    return load_config("ipod-touch4", list(overrides)).cropped(pinholes)


def monte_carlo_perceived(cfg, pattern, samples_per_hole: int = 2**16, seed: int = 0, landing=None,
                          isoplanatic: bool = True, pupil_scale: float = 1.0, pupil_centre=(0.0, 0.0, None)):
    """Forward-traced randomised-QMC estimate of the perceived image, written from the contract.

    For every pinhole: pupil points uniform on the disk, hole points uniform on the hole; the
    ray refracts by exact 3-D Snell's law, lands on a pixel (0 outside the panel or outside its
    emitting square), and is seen at P = X - (A - E)(1 - d_o/d_f) (the thin lens), or with an eye
    model's ``landing`` (:meth:`vcsim.eyes.Eye.landing`) at P = E + landing(A - E, X - E);
    ``isoplanatic``: that landing is X + landing(A - E, 0) (thin lens, Zernike eye), evaluated once
    for all pinholes. Each hole's samples weigh 1/N, so a cell's value is its mean over
    (pupil x hole), summed over holes. ``pupil_scale`` > 1 samples a disk that much wider (a
    landing that is NaN outside an eye's real pupil then finds all of it; the estimate is scaled by
    the wider disk's area); ``pupil_centre`` (x, y, distance) moves the pupil (a turned eye's) from E.
    """
    p, k = cfg.panel.pitch_mm, cfg.mask.pixels_per_pinhole
    kp, s, a = k * p, cfg.mask.pinhole_size_mm, cfg.eye.pupil_mm
    h, w = cfg.lightfield_height, cfg.lightfield_width
    W, H = cfg.width_mm, cfg.height_mm
    d_o, d_f = cfg.eye.distance_mm, cfg.eye.focus_mm
    g, n = cfg.spacer.gap_mm, cfg.spacer.index
    eye = np.array([cfg.eye.offset_x_mm, cfg.eye.offset_y_mm])
    u = qmc.Sobol(4, scramble=True, seed=seed).random(samples_per_hole)
    rho, phi = pupil_scale * a / 2 * np.sqrt(u[:, 0]), 2 * np.pi * u[:, 1]
    rel = np.stack([rho * np.cos(phi), rho * np.sin(phi)], axis=1)      # A - E
    eye_axis = eye
    eye = eye + np.asarray(pupil_centre[:2], dtype=float)
    d_o = d_o if pupil_centre[2] is None else float(pupil_centre[2])
    pupil = eye + rel
    if cfg.mask.pinhole_shape == "square":
        xi = (u[:, 2:] - 0.5) * s
    else:
        r, t = s / 2 * np.sqrt(u[:, 2]), 2 * np.pi * u[:, 3]
        xi = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    if landing is None:
        offset = -rel * (1 - d_o / d_f)
    elif isoplanatic:
        offset = landing(rel, np.zeros_like(rel))
    half_emit = 0.5 * np.sqrt(cfg.panel.fill_factor)
    flat_pattern = pattern.reshape(k * h * k * w)
    out = np.zeros(h * w)
    for j in range(h):
        for i in range(w):  # one pinhole at a time keeps memory small; rays are vectorised
            centre = np.array([(i + 0.5) * kp - W / 2, H / 2 - (j + 0.5) * kp])
            x = centre + xi
            d = x - pupil                                   # lateral direction of travel
            tan_theta = np.linalg.norm(d, axis=1) / d_o
            sin_in = tan_theta / np.sqrt(1 + tan_theta**2) / n
            tan_out = sin_in / np.sqrt(1 - sin_in**2)
            unit = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
            land = x + unit * (g * tan_out)[:, None]
            seen = x + offset if landing is None or isoplanatic else eye_axis + landing(rel, x - eye_axis)
            fx, fy = (land[:, 0] + W / 2) / p, (H / 2 - land[:, 1]) / p
            px, py = np.floor(fx).astype(int), np.floor(fy).astype(int)
            with np.errstate(invalid="ignore"):             # a traced eye's failed rays are NaN: unseen
                cx = np.floor((seen[:, 0] + W / 2) / kp)
                cy = np.floor((H / 2 - seen[:, 1]) / kp)
            ok = np.isfinite(cx) & np.isfinite(cy)
            cx, cy = np.where(ok, cx, -1).astype(int), np.where(ok, cy, -1).astype(int)
            ok &= ((px >= 0) & (px < k * w) & (py >= 0) & (py < k * h) & (cx >= 0) & (cx < w)
                   & (cy >= 0) & (cy < h) & (np.abs(fx - px - 0.5) <= half_emit)
                   & (np.abs(fy - py - 0.5) <= half_emit))
            value = flat_pattern[py[ok] * k * w + px[ok]]
            out += np.bincount(cy[ok] * w + cx[ok], weights=value, minlength=h * w) / samples_per_hole
    return out.reshape(h, w) * pupil_scale ** 2 / cfg.panel.fill_factor
