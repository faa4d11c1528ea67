"""Where a traced eye perceives a retinal point: at the display point whose **real chief ray**
lands on it (:class:`ChiefRayMap`).

The chief ray of an object direction is the real ray through the centre of the entrance pupil; a
rotationally symmetric eye lands it at a retinal radius ``h(t)`` that depends only on the
direction's slope ``t = tan(theta)`` from the eye's axis (not on how far the object is: every
object point on that line has the same chief ray). The perceived position of a retinal point q is
then the display point in the direction ``t(|q|)``, the inverse of ``h``: every chief ray is
perceived exactly where it starts (``P = X``), as in the thin-lens contract, and the eye's own
distortion (``h`` is not linear) is no error of perception. The retina's curvature is part of
``h`` (the retinal point is on the curved surface; no projection onto a plane).

Both ``h(t)`` and ``t(h)`` are least-squares polynomials (odd in their argument) fitted to real
chief rays traced at Chebyshev nodes of ``0 <= theta <= FIELD_DEG``, so that the same arithmetic
runs on NumPy and on Dr.Jit arrays (the renderer's sensors). The fit is checked: a map whose
round trip misses by more than :data:`TOLERANCE` of a slope (1e-6 mm at 1 m) is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vcsim.errors import VcsimError

__all__ = ["FIELD_DEG", "ChiefRayMap"]

FIELD_DEG = 45.0      # the mapped field: directions up to this angle from the eye's axis
TERMS = 18            # polynomial terms in (t / t_max)^2 (and in (h / h_max)^2)
NODES = 96            # chief rays traced for the fit
TOLERANCE = 1e-9      # largest round-trip error of a slope t


def _horner(coefficients, u):
    out = u * 0.0 + coefficients[-1]
    for c in coefficients[-2::-1]:
        out = out * u + c
    return out


@dataclass(frozen=True)
class ChiefRayMap:
    """An eye's chief-ray mapping between object slopes ``t`` and retinal radii ``h`` (mm).

    ``h(t) = t * F((t / t_max)^2)`` and ``t(h) = h * G((h / h_max)^2)`` (F, G polynomials);
    ``sign`` is -1 for an inverted retinal image (a retinal point q is at ``sign * h * t_hat``).
    """

    t_max: float
    h_max: float
    forward: tuple[float, ...]
    inverse: tuple[float, ...]
    sign: float

    @classmethod
    def fit(cls, chief_radius, name: str = "eye") -> ChiefRayMap:
        """The map of an eye whose chief ray of slope ``t`` lands at the signed retinal radius
        ``chief_radius(t)`` (NumPy in, NumPy out; NaN where it does not reach the retina)."""
        t_max = math.tan(math.radians(FIELD_DEG))
        nodes = t_max * 0.5 * (1.0 - np.cos(np.pi * (np.arange(NODES) + 0.5) / NODES))   # Chebyshev in [0, t_max]
        nodes = np.concatenate([[t_max * 1e-6], nodes, [t_max]])
        signed = np.asarray(chief_radius(nodes), dtype=float)
        if not np.all(np.isfinite(signed)):
            raise VcsimError(f"{name}: chief rays within {FIELD_DEG:g} deg of the axis do not all reach the retina")
        sign = -1.0 if signed[0] < 0 else 1.0
        h = sign * signed
        if not np.all(np.diff(h) > 0):
            raise VcsimError(f"{name}: the retinal radius of the chief rays is not monotone within {FIELD_DEG:g} deg")
        h_max = float(h[-1])
        forward = np.polynomial.polynomial.polyfit((nodes / t_max) ** 2, h / nodes, TERMS - 1)
        inverse = np.polynomial.polynomial.polyfit((h / h_max) ** 2, nodes / h, TERMS - 1)
        out = cls(t_max, h_max, tuple(float(c) for c in forward), tuple(float(c) for c in inverse), sign)
        dense = np.linspace(0.0, t_max, 1001)
        error = float(np.max(np.abs(out.slope(out.retina_radius(dense)) - dense)))
        miss = float(np.max(np.abs(out.retina_radius(nodes) - h)))
        if error > TOLERANCE or miss > TOLERANCE * h_max:
            raise VcsimError(f"{name}: its chief-ray mapping cannot be fitted (round trip off by {error:.2g}, "
                             f"landing by {miss:.2g} mm)")
        return out

    def retina_radius(self, t, xp=np):
        """``h(t)``: the retinal radius of the chief ray of slope ``t >= 0`` (mm)."""
        return t * _horner(self.forward, (t / self.t_max) * (t / self.t_max))

    def area_scale(self, t, xp=np):
        """``h'(t) h(t) / t``: retinal area per unit of slope area (``d_o^2 |dq/dD|`` for a display
        ``d_o`` away), at slope ``t >= 0``."""
        u = (t / self.t_max) * (t / self.t_max)
        f = _horner(self.forward, u)
        derivative = [k * c for k, c in enumerate(self.forward)][1:]
        return f * (f + 2.0 * u * _horner(derivative, u))

    def slope(self, h, xp=np):
        """``t(h)``: the slope of the chief ray landing at retinal radius ``h >= 0``."""
        return h * _horner(self.inverse, (h / self.h_max) * (h / self.h_max))

    def to_retina(self, tx, ty, xp=np):
        """The retinal point (x, y) of the chief ray whose direction has slopes (tx, ty)."""
        t = xp.sqrt(tx * tx + ty * ty)
        scale = self.sign * _horner(self.forward, (t / self.t_max) * (t / self.t_max))
        return tx * scale, ty * scale

    def to_slopes(self, qx, qy, xp=np):
        """The direction slopes (tx, ty) of the chief ray landing at retinal point (qx, qy)."""
        h = xp.sqrt(qx * qx + qy * qy)
        scale = self.sign * _horner(self.inverse, (h / self.h_max) * (h / self.h_max))
        return qx * scale, qy * scale
