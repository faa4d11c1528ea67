"""The hardware a configuration describes, built once per run and passed on.

A configuration (:mod:`vcsim.config`) is data; a :class:`Hardware` holds what is built from it:
the panel, mask and spacer (as the configuration gives them), the eye -- one
:class:`vcsim.eyes.Eye`, at the light's wavelength -- and, for an eye other than the thin lens,
its reduced form for the analytic operator (:func:`vcsim.eyes.reduced.reduced_eye`), and the
optics model of the mask. The projection, the renderer and its sensors, the reports and the
figures take one. A variant is asked of it, never rebuilt from a configuration:

* :meth:`Hardware.with_optics` -- the mask's other optics model (geometric or wave), the same eye;
* :meth:`Hardware.conventional` -- the same eye before a plain screen (no mask, no spacer);
* :meth:`Hardware.channels` -- the eye at each colour primary's wavelength (a chromatic eye).

The wavelength is the light's (:attr:`Hardware.wavelength_nm`; a configuration states it as
``eye.wavelength_nm``): the eye is built at it, and the mask's diffraction reads it here.

Usage::

    hw = build_hardware("ipod-touch4")          # a preset, a TOML path or a DisplayConfig
    P = LightFieldProjection(hw)
    photo = render_perceived(hw, pattern)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from vcsim.config import (
    DisplayConfig,
    MaskConfig,
    OpticsConfig,
    SpacerConfig,
    channel_configs,
    load_config,
    wave_model_refusal,
)
from vcsim.errors import VcsimError
from vcsim.eyes.base import Eye
from vcsim.eyes.build import eye_model
from vcsim.eyes.field import FieldLanding, TableLanding
from vcsim.eyes.reduced import ReducedEye, reduced_eye

CONVENTIONAL_GAP_MM = 1e-3   # 1 um, the smallest gap a config holds: it shifts a landing point by < 0.2 um


@dataclass(frozen=True, eq=False)
class Hardware:
    """A display and the eye that looks at it, as objects (see the module doc).

    ============= ==============================================================================
    attribute     meaning
    ============= ==============================================================================
    cfg           the :class:`~vcsim.config.DisplayConfig` it was built from (panel, mask, spacer,
                  the eye's description, the optics model): plain data
    eye           the :class:`~vcsim.eyes.Eye` at :attr:`wavelength_nm`, built once
    ============= ==============================================================================
    """

    cfg: DisplayConfig
    eye: Eye
    _variants: dict = field(default_factory=dict, repr=False)

    # ---- what it is made of -------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.cfg.name

    @property
    def panel(self):
        return self.cfg.panel

    @property
    def mask(self) -> MaskConfig:
        return self.cfg.mask

    @property
    def spacer(self) -> SpacerConfig:
        return self.cfg.spacer

    @property
    def optics(self) -> str:
        """The mask's optics model: ``"none"`` (geometric) or ``"wave"`` (the holes diffract)."""
        return self.cfg.optics.diffraction

    @property
    def wavelength_nm(self) -> float:
        """The light's wavelength (nm): the eye is built at it, the holes diffract at it."""
        return self.cfg.eye.wavelength_nm

    @property
    def reduced(self) -> ReducedEye | None:
        """The eye in the isoplanatic form the analytic operator integrates; None for the thin
        lens, which it integrates as it is."""
        return None if self.cfg.eye.model == "thin-lens" else reduced_eye(self.eye)

    @property
    def field(self) -> str | None:
        """How the projection follows the eye across the field: a schematic eye ``"traced"`` (its
        landing traced at every pinhole) or ``"on-axis"`` (its isoplanatic reduction); a Zernike eye
        with a field table ``"measured"`` (its interpolated wavefront at every pinhole); None for
        the isoplanatic models (thin lens, Zernike), which are the same everywhere."""
        e = self.cfg.eye
        if e.model == "schematic":
            return e.field or "traced"
        return "measured" if e.model == "zernike" and e.field else None

    @property
    def field_landing(self) -> FieldLanding | TableLanding | None:
        """The landing (and pupil) of an eye followed across the field, over the display's pinholes
        (:class:`vcsim.eyes.field.FieldLanding` traced, :class:`~vcsim.eyes.field.TableLanding`
        measured), built once; None for an isoplanatic model or reduction."""
        if self.field not in ("traced", "measured"):
            return None
        cfg = self.cfg
        kp = cfg.pinhole_pitch_mm
        half_x, half_y = cfg.width_mm / 2 - kp / 2, cfg.height_mm / 2 - kp / 2
        ox, oy = cfg.eye.offset_x_mm, cfg.eye.offset_y_mm
        kind = FieldLanding if self.field == "traced" else TableLanding
        return self._variant("field", lambda: kind(self.eye, (-half_x - ox, half_x - ox), (-half_y - oy, half_y - oy)))

    @property
    def pupil_centre_mm(self) -> tuple[float, float, float]:
        """(x, y) of the entrance pupil's centre on the display's axes and its distance from the
        display: the configured offsets and distance, moved by a turned schematic eye's rotation."""
        e = self.cfg.eye
        if e.model != "schematic":
            return e.offset_x_mm, e.offset_y_mm, e.distance_mm
        ex, ey, d = self.eye.pupil_position_mm
        return e.offset_x_mm + ex, e.offset_y_mm + ey, d

    @property
    def pupil_sampling(self) -> float:
        """How much wider than the model's pupil a renderer samples the pupil plane: 1, or for a
        schematic eye the reach of its real pupil (:meth:`vcsim.eyes.SchematicEye.real_pupils`) over
        the display's corners, edge midpoints and centre, which its real iris then stops."""
        if self.cfg.eye.model != "schematic":
            return 1.0
        cfg = self.cfg
        xs = np.array([-1.0, 0.0, 1.0]) * cfg.width_mm / 2 - cfg.eye.offset_x_mm
        ys = np.array([-1.0, 0.0, 1.0]) * cfg.height_mm / 2 - cfg.eye.offset_y_mm
        points = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        reach = max(r.extent for r in self._variant("real pupils", lambda: self.eye.real_pupils(points)))
        return max(1.0, reach / self.eye.pupil_radius_mm * 1.002)

    def eccentricity_deg(self) -> np.ndarray:
        """(h, w) each light-field cell's eccentricity: the angle (degrees) between the eye's line
        of sight (its axis, turned with a gaze) and the direction from the pupil's centre to the
        cell's centre on the display."""
        cfg = self.cfg
        kp = cfg.pinhole_pitch_mm
        x = (np.arange(cfg.lightfield_width) + 0.5) * kp - cfg.width_mm / 2
        y = cfg.height_mm / 2 - (np.arange(cfg.lightfield_height) + 0.5) * kp
        cx, cy, d = self.pupil_centre_mm
        v = np.stack(np.broadcast_arrays(x[None, :] - cx, y[:, None] - cy, -d), axis=-1)
        axis = np.array([0.0, 0.0, -1.0])
        if cfg.eye.model == "schematic":
            axis = self.eye.gaze.rotation @ axis
        cos = (v @ axis) / np.linalg.norm(v, axis=-1)
        return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))

    @property
    def blur_radius_mm(self) -> tuple[float, float]:
        """(x, y): the largest perceived offset of a ray from its display point -- the thin lens's
        ``a |1 - d_o/d_f| / 2``, the reduced eye's, or for a traced eye the largest over the display."""
        if self.cfg.eye.model == "thin-lens":
            r = self.cfg.eye.pupil_mm * abs(self.eye.blur_factor) / 2
            return r, r
        if self.field_landing is not None:
            return self.field_landing.blur_radius_mm
        return self.reduced.blur_radius_mm

    # ---- variants: asked of it, never rebuilt from a configuration ----------------------------
    def _variant(self, key, make) -> Hardware:
        if key not in self._variants:
            self._variants[key] = make()
        return self._variants[key]

    def with_optics(self, diffraction: str) -> Hardware:
        """The same hardware with the mask's ``diffraction`` = ``"none"`` or ``"wave"``: the same eye.
        The wave model refuses a mask it cannot model (round holes, a hole of a few wavelengths)."""
        if diffraction == self.optics:
            return self
        refusal = wave_model_refusal(self.cfg) if diffraction == "wave" else None
        if refusal:
            raise VcsimError(refusal)
        return self._variant(("optics", diffraction), lambda: Hardware(
            dataclasses.replace(self.cfg, optics=OpticsConfig(diffraction)), self.eye))

    def conventional(self) -> Hardware:
        """The same panel and eye without a mask: fully open holes and a vanishing (1 um) air gap, the
        conventional display the seed compares with (:func:`conventional_config`)."""
        return self._variant("conventional", lambda: Hardware(conventional_config(self.cfg), self.eye))

    def channels(self) -> list[Hardware]:
        """One hardware per colour channel (R, G, B): this eye at that primary's wavelength
        (``eye.at_wavelength``; the channel's description, :func:`vcsim.config.channel_configs`,
        says the same eye); built once."""
        return self._variant("channels", lambda: [Hardware(c, eye_model(self.cfg.eye, c.eye.wavelength_nm))
                                                  for c in channel_configs(self.cfg)])


def conventional_config(cfg: DisplayConfig) -> DisplayConfig:
    """``cfg`` without a mask: fully open square holes and a vanishing (1 um) air gap, the rest as it is."""
    return dataclasses.replace(
        cfg, mask=dataclasses.replace(cfg.mask, pinhole_size_mm=cfg.pinhole_pitch_mm, pinhole_shape="square"),
        spacer=SpacerConfig(gap_mm=CONVENTIONAL_GAP_MM, index=1.0))


def build_hardware(source, overrides=None) -> Hardware:
    """The :class:`Hardware` of ``source``: a :class:`Hardware` (returned as it is), a
    :class:`~vcsim.config.DisplayConfig`, or a preset name or TOML path (with ``--set``-style
    ``overrides``, :func:`vcsim.config.load_config`).

    Parameters
    ----------
    source : Hardware, DisplayConfig or str
    overrides : list of str, optional
        ``SECTION.KEY=VALUE`` overrides, for a preset or a path.

    Returns
    -------
    Hardware
        Its eye built once (:func:`vcsim.eyes.eye_model`).
    """
    if isinstance(source, Hardware):
        return source
    cfg = source if isinstance(source, DisplayConfig) else load_config(str(source), list(overrides or []))
    return Hardware(cfg, eye_model(cfg.eye))
