"""The wave aberration of a traced eye from its exact optical paths (:func:`wave_aberration_um`), its
OSA Zernike coefficients (:func:`fit_wavefront`) and the eye's best focus (:func:`best_focus`).

**Wave aberration.** For an object point O and an entrance-pupil point A, W(A) is the optical path
from O along the real ray through A to the image-space reference sphere, less the chief ray's
(the ray through the pupil centre): the sphere is centred on the chief ray's point on the image
surface q0 and passes through the chief ray's crossing of the paraxial exit-pupil plane. So W is
the error of imaging O onto q0 -- a display point viewed by a defocused eye has its defocus in W --
and positive where the real wavefront leads the sphere (OSA/ANSI Z80.28 sign: a myopic eye, focused
nearer than O, has c(2,0) > 0). The paths are summed without cancellation for far objects: each
ray starts near the cornea (:meth:`vcsim.eyes.surfaces.OpticalSystem.rays_to`) with its object-space leg less the
leg's axial part, which is the same for every ray of O.

**Best focus.** An eye is focused at the distance whose object it images with no Zernike defocus
over its pupil, c(2,0) = 0: the minimum-RMS focus, the clinical refraction M = 0 (the paraxial
focus, where the pupil's centre focuses, is reported beside it). It is the meaning of
``focus_mm`` for every eye model (the thin lens and the Zernike eye's lens focus there too).

Approximations: geometric optics (W is the eikonal; no diffraction), the pupil the paraxial
entrance pupil's disk (the coefficients are over its radius, as a wavefront sensor reports them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from vcsim.errors import VcsimError
from vcsim.eyes import zernike as zk

__all__ = ["FAR_MM", "TracedSystem", "best_focus", "defocus_at", "fit_wavefront", "pupil_grid",
           "wave_aberration_um"]

FAR_MM = 1e12        # "infinity" for an object distance: its vergence is 1e-9 D


def pupil_grid(radius_mm: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 2) and weights of a polar Gauss grid over the disk (Gauss-Legendre in rho^2, equal
    angles), exact for the Zernike products of radial order up to ``order``."""
    n_r, n_t = max(12, order + 8), max(32, 4 * order + 12)
    g, w = np.polynomial.legendre.leggauss(n_r)
    rho = np.sqrt(0.5 * (g + 1.0)) * radius_mm
    th = 2.0 * np.pi * (np.arange(n_t) + 0.5) / n_t
    rr, tt = np.meshgrid(rho, th, indexing="ij")
    return np.stack([(rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel()], axis=-1), np.repeat(w, n_t)


def wave_aberration_um(eye, pupil_xy, obj) -> tuple[np.ndarray, np.ndarray]:
    """W(A) in micrometres for the object point ``obj`` (eye frame, (3,)) and entrance-pupil points A
    ((n, 2), relative to the pupil centre, in the eye's own frame); returns ``(W, valid)``."""
    a = np.asarray(pupil_xy, dtype=float).reshape(-1, 2)
    a = np.concatenate([np.zeros((1, 2)), a])                          # the chief ray first
    paraxial = eye.system.paraxial(eye.wavelength_nm)
    ze = paraxial.entrance_pupil_z
    target = np.stack([a[:, 0], a[:, 1], np.full(len(a), ze)], axis=-1)
    start, direction, excess = eye.system.rays_to(np.broadcast_to(np.asarray(obj, float), target.shape), target)
    tr = eye.system.trace(*start.T, *direction.T, eye.wavelength_nm)
    if not tr.valid[0]:
        raise VcsimError(f"{eye.name} eye: the chief ray of an object at {np.round(obj, 3).tolist()} mm "
                         "does not reach the image surface")
    q0 = np.array([tr.x[0], tr.y[0], tr.z[0]])
    # the reference sphere through the chief ray's crossing of the exit-pupil plane, centred on q0
    d0 = np.array([tr.dx[0], tr.dy[0], tr.dz[0]])
    zx = paraxial.exit_pupil_z
    crossing = q0 + d0 * (zx - q0[2]) / d0[2]
    radius = float(np.linalg.norm(crossing - q0))
    q = np.stack([tr.x, tr.y, tr.z], axis=-1)
    d = np.stack([tr.dx, tr.dy, tr.dz], axis=-1)
    v = q - q0
    b = np.einsum("ij,ij->i", d, v)
    disc = b * b - (np.einsum("ij,ij->i", v, v) - radius * radius)
    back = -b - np.sqrt(np.maximum(disc, 0.0))                         # towards the pupil (< 0)
    n_obj, n_img = eye.system.indices(eye.wavelength_nm)[0], eye.system.indices(eye.wavelength_nm)[-1]
    path = n_obj * excess + tr.opl + n_img * back
    valid = np.asarray(tr.valid) & (disc >= 0)
    w = 1000.0 * (path[0] - path)                                      # leading rays: shorter paths
    return np.where(valid, w, np.nan)[1:], valid[1:]


def fit_wavefront(eye, obj, n_terms: int) -> np.ndarray:
    """OSA coefficients (um, over the entrance pupil's radius, OSA orientation) of W for the object
    point ``obj`` (eye frame); piston is left out (0)."""
    order = zk.osa_nm(int(n_terms) - 1)[0]
    a, w = pupil_grid(eye.pupil_radius_mm, order)
    values, valid = wave_aberration_um(eye, a, obj)
    if not valid.all():
        raise VcsimError(f"{eye.name} eye: part of the {eye.pupil_mm:g} mm pupil does not trace")
    ox, oy = zk.display_to_osa(a[:, 0], a[:, 1])
    c = zk.fit_zernike(ox, oy, values, int(n_terms), radius=eye.pupil_radius_mm, weights=w)
    c[0] = 0.0
    return c


def defocus_at(eye, distance_mm: float) -> float:
    """c(2,0) (um) of the eye's image of the on-axis object ``distance_mm`` in front of its entrance
    pupil, relative to that object."""
    ze = eye.system.paraxial(eye.wavelength_nm).entrance_pupil_z
    return float(fit_wavefront(eye, (0.0, 0.0, ze - distance_mm), 15)[4])


@dataclass(frozen=True)
class TracedSystem:
    """What the functions here ask of an eye: its surfaces, wavelength and entrance pupil (a
    :class:`vcsim.eyes.SchematicEye` is one; a focus solve tries these, lighter, instead)."""

    system: object
    wavelength_nm: float
    pupil_mm: float
    name: str = "eye"

    @property
    def pupil_radius_mm(self) -> float:
        return self.pupil_mm / 2.0


def best_focus(eye) -> float:
    """The eye's best (minimum-RMS) focus: the vergence (dioptres, from the entrance pupil; 0 at
    infinity, negative beyond it) of the on-axis object it images with c(2,0) = 0.

    c(2,0) is close to linear in the object's vergence V (a vergence change adds defocus); V is
    found where it vanishes, among real objects up to 1e12 mm, and beyond infinity by the line
    through the two farthest objects (a hyperopic eye has no real object in best focus)."""
    def c20(v):
        return defocus_at(eye, FAR_MM if v <= 1e-9 else 1000.0 / v)
    far, near = c20(0.0), c20(20.0)
    if far < 0:                                          # in focus beyond infinity: extrapolate
        slope = c20(0.5) - far
        return 0.5 * -far / slope if slope != 0 else -math.inf
    if near > 0:
        raise VcsimError(f"{eye.name} eye: its best focus is nearer than 50 mm")
    return brentq(c20, 0.0, 20.0, xtol=1e-10, rtol=1e-12)
