"""The reduced eye: an eye model in the isoplanatic form the analytic projection integrates
(:class:`ReducedEye`): an astigmatic thin lens along the display axes plus the landing of the rest
of its wavefront; a schematic eye enters as its on-axis wavefront (the field dependence ignored).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from vcsim.eyes.base import Eye
from vcsim.eyes.schematic import SchematicEye
from vcsim.eyes.zernike_eye import ZernikeEye

SCHEMATIC_TERMS = 66   # the schematic eye's on-axis wavefront fit: OSA j = 0..65, radial orders <= 10


@dataclass(frozen=True)
class ReducedEye:
    """An eye model in the isoplanatic form the analytic operator integrates.

    The perceived position of the ray from pupil point A (relative to the pupil centre E) through
    display point X is ``P = X - (A_x beta_x, A_y beta_y) + L(A)``: an astigmatic thin lens along the
    display axes (defocus and 0/90 deg astigmatism, which factorise per axis), plus the landing
    ``L(A) = d_o grad W_r(A)`` of the rest of the wavefront, ``W_r`` (every other Zernike term, which
    couples x and y; ``residual`` is None where there is none).

    ============ =================================================================================
    attribute    meaning
    ============ =================================================================================
    model        ``eye.model`` it was reduced from
    pupil_mm     entrance-pupil diameter a
    beta         (beta_x, beta_y): ``1 - d_o/d_f`` of the thin lens plus the c(2,0), c(2,2) terms
    residual     :class:`vcsim.eyes.ZernikeEye` of ``W_r`` focused on the display (``landing(A, 0)``
                 is ``L(A)``), or None
    spread_mm    (x, y): the largest ``|L_x|``, ``|L_y|`` over the pupil (the blur beyond the lens)
    zernike_um   the OSA coefficients (um over the pupil radius) of the whole reduced wavefront
                 relative to the display, defocus included
    field        how the model depends on the display point: ``"exact"`` (thin-lens, zernike: the
                 models are isoplanatic) or ``"ignored"`` (schematic: reduced to its on-axis wavefront)
    note         one line saying what the reduction keeps and drops
    ============ =================================================================================

    A schematic (ray-traced) eye is reduced to its on-axis landing, the Zernike expansion
    (:data:`SCHEMATIC_TERMS` terms) whose slopes reproduce the exact trace for the display point on
    its axis at ``distance_mm`` (:meth:`vcsim.eyes.SchematicEye.landing_zernike_um`), which carries
    its focus and its on-axis aberrations: **the reduced
    model ignores the field dependence** (off-axis astigmatism, coma, field curvature, distortion) of
    the traced eye. Measured for the Navarro eye focused at 450 mm on the iPod optics (random
    per-pixel patterns, exact-trace Monte Carlo): its defocused blur's centroid moves towards the
    axis by 0.7 % of the field (0.02 mm at 3 mm), so already 2 % interior RMS within 5 mm of the
    axis; 8 % at the display's edge (8.5 deg), 13 % with the edge's 0.56 mm distortion.
    """

    model: str
    pupil_mm: float
    beta: tuple[float, float]
    residual: object
    spread_mm: tuple[float, float]
    zernike_um: tuple[float, ...]
    field: str
    note: str

    @property
    def blur_radius_mm(self) -> tuple[float, float]:
        """(x, y): the largest perceived offset from the chief ray, ``a/2 |beta| + spread``."""
        r = self.pupil_mm / 2
        return (r * abs(self.beta[0]) + self.spread_mm[0], r * abs(self.beta[1]) + self.spread_mm[1])

    def describe(self) -> dict:
        """Plain summary for reports."""
        return {"model": self.model, "beta_x": self.beta[0], "beta_y": self.beta[1],
                "aberration_spread_mm": list(self.spread_mm), "blur_radius_mm": list(self.blur_radius_mm),
                "coupled_terms": self.residual is not None, "field_dependence": self.field, "note": self.note,
                "zernike_um": list(self.zernike_um)}


_REDUCED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()     # eye -> its reduction, built once


def reduced_eye(model: Eye) -> ReducedEye:
    """The :class:`ReducedEye` of an eye model (a :class:`vcsim.eyes.Eye`; not the thin lens, which
    the projection integrates as it is), built once per eye object.

    The split uses only the eye package's own landing functions (OSA orientation is handled there):
    ``beta_x = -(P_x((1, 0), 0) - L_x((1, 0)))`` for a 1 mm pupil offset, likewise ``beta_y``, with
    ``L`` the landing of the wavefront less its c(2,0) and c(2,2) terms.
    """
    if model not in _REDUCED:
        _REDUCED[model] = _reduce(model)
    return _REDUCED[model]


def _reduce(model: Eye) -> ReducedEye:
    kind = "schematic" if isinstance(model, SchematicEye) else "zernike"
    if kind == "schematic":
        total = model.landing_zernike_um(SCHEMATIC_TERMS)
        lens = ZernikeEye(model.pupil_mm, model.distance_mm, zernike_um=total, reference_nm=model.wavelength_nm)
        plate = total
        name = getattr(model, "name", "schematic")
        field, note = "ignored", (f"isoplanatic reduction of the {name} eye: its on-axis wavefront "
                                  f"({SCHEMATIC_TERMS} Zernike terms fitted to the exact trace, paraxial "
                                  "focus included); the field dependence of the traced eye is ignored")
    else:
        lens = model
        plate = getattr(model, "wavefront_um", np.zeros(0))
        field, note = "exact", f"the {kind} model is isoplanatic: reduced exactly"
    rest = np.array(plate, dtype=float)
    rest[4:6] = 0.0                                              # c(2,0), c(2,2): factorised into beta
    residual = (ZernikeEye(lens.pupil_mm, lens.distance_mm, zernike_um=rest, reference_nm=lens.wavelength_nm)
                if np.any(rest) else None)
    unit, origin = np.eye(2), np.zeros((2, 2))
    linear = lens.landing(unit, origin) - (0.0 if residual is None else residual.landing(unit, origin))
    beta = (float(-linear[0, 0]), float(-linear[1, 1]))
    spread = (0.0, 0.0)
    if residual is not None:                                     # max |L| over the closed pupil disk
        r = lens.pupil_radius_mm * np.sqrt(np.linspace(0.0, 1.0, 97))[:, None]
        t = np.linspace(0.0, 2 * np.pi, 361)[None, :]
        grid = np.stack([r * np.cos(t), r * np.sin(t)], axis=-1).reshape(-1, 2)
        land = np.abs(residual.landing(grid, np.zeros_like(grid)))
        spread = tuple(float(v) * 1.02 + 1e-9 for v in land.max(axis=0))  # 2 %: between the samples
    coefficients = tuple(float(v) for v in lens.zernike_um(max(28, len(plate))))
    return ReducedEye(kind, lens.pupil_mm, beta, residual, spread, coefficients, field, note)
