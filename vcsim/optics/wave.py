"""A pinhole's diffraction as an angular spread of the light field: the hole's Wigner distribution.

Model (``[optics] diffraction = "wave"``): scalar waves, paraxial at the hole (the spread is small
about each ray, whose own direction is exact), mutually incoherent point sources over each pixel's
emitting area, holes adding incoherently, and a geometric eye (its pupil a stop, no pupil
diffraction: its Airy radius lambda d_o / a is 0.023 mm on the iPod's display plane, against a
0.39 mm cell).

Why it keeps the geometric operator's structure. The light a point source u of the panel sends
through a square hole is, just behind the mask, a field ``rect(x/s) exp(i k n (x - u)^2 / (2 g))``
per axis (Fresnel, index n across the gap g). Its Wigner distribution is the hole's own, sheared
to the geometric ray from u through x: ``W(x, theta) = W_rect(x, theta - theta_u(x))`` with
``W_rect(x, theta) = sin(k theta w(x)) / (pi theta)`` per unit x, ``w(x) = s - 2|x|`` (normalised to
unit mass in theta). Free space and a thin lens move a Wigner distribution along rays exactly
(paraxially), so a geometric eye sees a light field in which each ray (x, theta) carries the
radiance of the panel point it lands on *blurred* by that kernel (in the landing coordinate on the
panel its scale is ``k cos^3(theta) / (dL/dt)``: direction sines per unit landing). Integrated
over a strip of the hole, ``s_0 <= |x| <= s_1`` (chord widths ``w_0 = s - 2 s_0 > w_1 = s - 2
s_1``), it becomes a difference of two sinc^2 kernels (:func:`strip_widths`), and integrated over
the whole hole the hole's Fraunhofer pattern ``sinc^2(s theta / lambda)`` (the position in the
hole and the diffraction are then independent). The perceived weight of a pixel is thus the
geometric one with the indicator "the ray lands in the pixel" replaced by the pixel's emitting
interval convolved with that kernel; for a ray's hole interval [A, B] and a pixel's interval
[X0, X1] (both in hole coordinates) it is a second difference of the kernel's second
antiderivative (:func:`sinc2_potential`; :func:`vcsim.projection._wave_overlaps`), which tends
to the interval overlap ``|[A, B] ∩ [X0, X1]|`` as lambda -> 0.

Conservation: the kernel has unit mass, so a uniform panel gives a uniform light field: light a
pixel diffracts outside the pupil is lost, but just as much diffracts in from pixels whose
geometric rays miss it, and the white level of a cell the panel surrounds is exactly the
geometric one (pupil area x hole area x fill factor). The kernel's 1/t^2 tails are kept out to
:func:`tail_margin_mm` (the mass beyond it, at most ``tail``, is given back to the kept part).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.special

EULER_GAMMA = 0.5772156649015329


def _sinc2_potential_exact(z):
    """Psi(z) from SciPy's sine and cosine integrals (see :func:`sinc2_potential`)."""
    z = np.abs(np.asarray(z, dtype=float))
    small = z < 1e-3
    safe = np.where(small, 1.0, z)
    si, ci = scipy.special.sici(safe)
    big = (safe * si + np.cos(safe) - 1.0 - (EULER_GAMMA + np.log(safe) - ci)) / math.pi
    return np.where(small, z * z / (4 * math.pi) * (1 - z * z / 24), big)


_TABLE_STEP, _TABLE_END = 1e-3, 200.0
_TABLE = _sinc2_potential_exact(np.arange(0.0, _TABLE_END + 2 * _TABLE_STEP, _TABLE_STEP))
_TABLE_SLOPE = np.diff(_TABLE)


def sinc2_potential(z):
    """Second antiderivative Psi(z) of the unit sinc^2 kernel ``(1 - cos z) / (pi z^2)``.

    ``Psi(z) = (z Si(z) + cos z - 1 - Cin(z)) / pi`` with ``Cin(z) = gamma + ln z - Ci(z)``; even,
    ``Psi(0) = 0``, ``Psi(z) ~ z^2 / (4 pi)`` near 0 and ``|z|/2 - (1 + gamma + ln|z| - cos z / z^2 -
    4 sin z / z^3) / pi`` for large ``|z|``: the geometric overlap ``|t|/2`` plus a logarithm that
    cancels in the second differences the weights are. Evaluated from a table (step 1e-3, linear:
    within 2e-8 of SciPy's ``sici``) up to ``|z| = 200`` and the asymptotic series beyond (within
    4e-9), five times faster than ``sici`` (``tests/test_diffraction.py`` checks both).
    """
    z = np.abs(np.asarray(z, dtype=float))
    u = np.minimum(z, _TABLE_END) * (1.0 / _TABLE_STEP)
    i = u.astype(np.intp)
    out = _TABLE[i] + (u - i) * _TABLE_SLOPE[i]
    far = z > _TABLE_END
    if far.any():
        f = z[far]
        out[far] = (f * (math.pi / 2) - 1.0 - EULER_GAMMA - np.log(f) + np.cos(f) / f**2
                    + 4.0 * np.sin(f) / f**3) / math.pi
    return out


def strip_widths(edges: np.ndarray, size_mm: float) -> list[tuple[float, float]]:
    """(w0, w1) per strip of a hole cut at ``edges`` (symmetric, none straddling 0): ``w = s - 2|x|``.

    A strip ``s_0 <= |x| <= s_1`` of a square hole spreads its light (per unit x) by
    ``(w0 g(k w0 theta) - w1 g(k w1 theta)) / (w0 - w1)``, ``w_i = s - 2 s_i``, with the unit-mass
    ``g(b theta) = b (1 - cos(b theta)) / (pi (b theta)^2)``: the hole's Wigner distribution
    ``sin(k theta w(x)) / (pi theta)`` integrated over the strip. Its second antiderivative is
    ``(Psi(k w0 theta) - Psi(k w1 theta)) / (k (w0 - w1))`` (:func:`sinc2_potential`).
    """
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        inner, outer = min(abs(lo), abs(hi)), max(abs(lo), abs(hi))
        out.append((size_mm - 2 * inner, max(size_mm - 2 * outer, 0.0)))
    return out


def wavenumber_per_mm(wavelength_nm: float) -> float:
    """k = 2 pi / lambda in rad per mm."""
    return 2 * math.pi / (wavelength_nm * 1e-6)


def tail_margin_mm(wavelength_nm: float, size_mm: float, lever_mm: float, tail: float) -> float:
    """How far past a pixel's geometric reach the kernel is kept, on the panel (mm).

    The hole's Fraunhofer kernel in the landing coordinate, ``g(b t)`` with ``b = k s / lever``
    (``lever`` = d landing / d slope, about g / n), holds ``2 / (pi b r)`` of its mass beyond ``|t| >
    r`` (its 1/t^2 tails); the margin is the r where that is ``tail``.
    """
    b = wavenumber_per_mm(wavelength_nm) * size_mm / lever_mm
    return 2.0 / (math.pi * b * tail)
