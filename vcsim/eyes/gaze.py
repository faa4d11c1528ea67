"""The eye turns to look (:class:`Gaze`): a rotation of a traced eye about its centre of rotation.

A gaze ``(x_deg, y_deg)`` turns the eye's axis (through the centre of rotation) from straight at the
display towards the direction with slopes ``(tan x_deg, tan y_deg)`` -- display x to the viewer's
right, y up -- by the one rotation about an axis perpendicular to both (Listing's law: no
torsion). The fixated point, where the turned axis meets the display, is then seen on the eye's
axis; the entrance pupil, 10.5 mm in front of the centre of rotation in the Navarro eye, moves
sideways by ``10.5 sin(angle)`` (1.55 mm at 8.5 deg) and slightly away from the display.

The centre of rotation is taken :data:`ROTATION_CENTRE_MM` = 13.5 mm behind the corneal apex on the
eye's axis, the classical value of the schematic eyes (Gullstrand; see e.g. Atchison & Smith,
*Optics of the Human Eye*, 2000). Measured centres scatter around it: 15.3 +- 1.5 mm for horizontal
and 12.5 +- 1.4 mm for vertical saccades of +-11.9 deg in 59 eyes (Ophthalmic Physiol. Opt. 42, 376,
2022); ``eye.rotation_centre_mm`` sets another. Approximations: a fixed centre (real eyes translate
a little as they turn), the optical axis taken as the line of sight (no angle kappa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vcsim.errors import VcsimError

__all__ = ["MAX_GAZE_DEG", "ROTATION_CENTRE_MM", "Gaze"]

ROTATION_CENTRE_MM = 13.5
MAX_GAZE_DEG = 45.0


@dataclass(frozen=True)
class Gaze:
    """The pose of a traced eye: its rotation about the centre ``centre_z`` (mm behind the first
    vertex, on the unturned axis). Frames: the *eye frame* (first vertex at the origin, light
    travelling to +z) and the *display frame* (the eye frame before it turned); a point p of the
    display frame is ``rotation.T (p - c) + c`` in the eye frame, with ``c = (0, 0, centre_z)``.
    """

    x_deg: float = 0.0
    y_deg: float = 0.0
    centre_z: float = ROTATION_CENTRE_MM

    def __post_init__(self):
        for name, v in (("gaze x", self.x_deg), ("gaze y", self.y_deg)):
            if not (math.isfinite(v) and abs(v) <= MAX_GAZE_DEG):
                raise VcsimError(f"eye {name} must be within +-{MAX_GAZE_DEG:g} deg (got {v})")
        if not (math.isfinite(self.centre_z) and 0 < self.centre_z < 100):
            raise VcsimError(f"eye rotation_centre_mm must be between 0 and 100 mm behind the cornea "
                             f"(got {self.centre_z})")

    @property
    def turned(self) -> bool:
        return self.x_deg != 0.0 or self.y_deg != 0.0

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation taking the unturned axis direction (towards the display, -z) to the gaze's."""
        target = np.array([math.tan(math.radians(self.x_deg)), math.tan(math.radians(self.y_deg)), -1.0])
        target /= np.linalg.norm(target)
        axis = np.cross([0.0, 0.0, -1.0], target)
        s, c = np.linalg.norm(axis), -target[2]
        if s < 1e-15:
            return np.eye(3)
        k = axis / s
        kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.centre_z])

    def to_eye(self, x, y, z):
        """Display-frame points (component arrays) in the eye frame."""
        r, c = self.rotation, self.centre_z
        z = z - c
        return (r[0, 0] * x + r[1, 0] * y + r[2, 0] * z, r[0, 1] * x + r[1, 1] * y + r[2, 1] * z,
                r[0, 2] * x + r[1, 2] * y + r[2, 2] * z + c)

    def direction_to_eye(self, x, y, z):
        """Display-frame directions in the eye frame."""
        r = self.rotation
        return (r[0, 0] * x + r[1, 0] * y + r[2, 0] * z, r[0, 1] * x + r[1, 1] * y + r[2, 1] * z,
                r[0, 2] * x + r[1, 2] * y + r[2, 2] * z)

    def direction_to_display(self, x, y, z):
        """Eye-frame directions in the display frame."""
        r = self.rotation
        return (r[0, 0] * x + r[0, 1] * y + r[0, 2] * z, r[1, 0] * x + r[1, 1] * y + r[1, 2] * z,
                r[2, 0] * x + r[2, 1] * y + r[2, 2] * z)

    def point_to_display(self, p) -> np.ndarray:
        """An eye-frame point (3,) in the display frame."""
        return self.rotation @ (np.asarray(p, dtype=float) - self.centre) + self.centre

    @classmethod
    def fixating(cls, x_mm: float, y_mm: float, display_z: float, centre_z: float = ROTATION_CENTRE_MM) -> Gaze:
        """The gaze that puts display point (x_mm, y_mm) (relative to the unturned axis, on the
        plane ``z = display_z`` of the display frame) on the eye's axis."""
        depth = centre_z - display_z
        return cls(math.degrees(math.atan2(x_mm, depth)), math.degrees(math.atan2(y_mm, depth)), centre_z)
