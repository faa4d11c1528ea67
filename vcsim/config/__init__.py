"""Display + viewer description: dataclasses, TOML load/save, presets, ``--set`` overrides.

All lengths are millimetres. A configuration is a TOML file (or a built-in preset name)::

    [panel]  pitch_mm, width_px, height_px, fill_factor
    [mask]   pixels_per_pinhole, pinhole_size_mm, pinhole_shape ("square" | "circle")
    [spacer] gap_mm, index
    [eye]    pupil_mm, distance_mm, focus_mm | prescription_d, offset_x_mm, offset_y_mm
    [optics] diffraction ("none" | "wave"; optional, default "none")

The eye's focus is stored once, as ``focus_mm``; ``prescription_d`` (dioptres of defocus,
1000/distance_mm - 1000/focus_mm, positive when the eye focuses behind the display) is derived
from it, and may be given instead of it in a file or an override.

Every value is checked on load; a non-physical one raises :class:`VcsimError` naming the field.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import tomli_w

from vcsim.config.values import coerce
from vcsim.errors import VcsimError, one_line
from vcsim.eyes.build import MODELS as EYE_MODELS
from vcsim.eyes.build import build_eye, eye_model, eye_spec
from vcsim.eyes.field_table import FieldTable
from vcsim.eyes.navarro import accommodation_for_focus

PRESETS = ("ipod-touch4", "tablet-300ppi", "ipod-touch4-camera")
PINHOLE_SHAPES = ("square", "circle")
SUBPIXEL_LAYOUTS = ("none", "rgb-stripes")
DIFFRACTION_MODELS = ("none", "wave")
MAX_DIFFRACTION_ANGLE = 0.25   # lambda / s: beyond it (14 deg) a hole's spread is no longer paraxial
FOCUS_KEYS = {"focus_mm", "prescription_d", "accommodation_d"}   # one of them says where the eye focuses
VISIBLE_NM = (380.0, 780.0)
MIN_LENGTH_MM = 1e-3       # one micron: the smallest length a config may hold
MAX_INDEX = 4.0            # no transparent solid has a visible-light refractive index above this
# The largest values a config may hold: beyond them no display or eye exists, and numbers overflow
# (a length of 1e308 mm makes the display inf mm wide). Each refusal names its bound and why.
MAX_LENGTHS_MM = {
    "panel.pitch_mm": (100.0, "no display pixel is wider than 10 cm"),
    "spacer.gap_mm": (1000.0, "no pinhole mask sits a metre in front of its panel"),
    "eye.pupil_mm": (100.0, "no eye's or camera's entrance pupil is wider than 10 cm"),
    "eye.distance_mm": (1e6, "a display beyond 1 km is at infinity for every eye"),
    "eye.focus_mm": (1e6, "a focus beyond 1 km is infinity (eye.focus_mm = inf)"),
    "eye.offset_x_mm": (1e6, "the eye would be a kilometre off the display"),
    "eye.offset_y_mm": (1e6, "the eye would be a kilometre off the display"),
}
MAX_DISPLAY_MM = 1e5       # 100 m: the largest display side (pixels x pitch)
MIN_EYE_DISTANCE_MM = 10.0  # the eye's entrance pupil lies ~3 mm behind the cornea: nothing is nearer than this
MAX_REFRACTION_D = 50.0    # no eye or spectacle lens has a sphere, cylinder or equivalent beyond +-50 D
MAX_ZERNIKE_UM = 100.0     # no measured eye has a Zernike coefficient beyond 0.1 mm of wavefront


@dataclass(frozen=True)
class PanelConfig:
    """The emissive panel: ``width_px`` x ``height_px`` square pixels of pitch ``pitch_mm``.

    ``fill_factor`` is the emitting fraction of each pixel's area (a centred square).
    ``subpixels``: ``none`` (each pixel emits its colour over its whole emitting square) or
    ``rgb-stripes`` (three vertical stripes, R | G | B left to right, each emitting its channel at
    3x the radiance so the pixel's mean is unchanged). Only the Mitsuba scenes model stripes; the
    analytic operator treats channels as co-located (the fringing is what a render shows).
    ``primaries_nm``: the R, G, B primaries' wavelengths, for a chromatic eye (``eye.chromatic``).
    """

    pitch_mm: float
    width_px: int
    height_px: int
    fill_factor: float = 1.0
    subpixels: str = "none"
    primaries_nm: tuple[float, ...] = (610.0, 550.0, 465.0)


@dataclass(frozen=True)
class MaskConfig:
    """The pinhole mask: one pinhole over every ``pixels_per_pinhole`` x ``pixels_per_pinhole`` block."""

    pixels_per_pinhole: int
    pinhole_size_mm: float
    pinhole_shape: str = "square"


@dataclass(frozen=True)
class SpacerConfig:
    """The gap between mask and panel (``gap_mm``) and its refractive index (1.0 = air)."""

    gap_mm: float
    index: float = 1.0


@dataclass(frozen=True)
class EyeConfig:
    """The eye: pupil, distance, focus, lateral offset, and which optical model images it.

    ``pupil_mm`` is the entrance-pupil diameter and ``distance_mm`` the distance from the display
    (mask) to the entrance pupil, for every model. ``model`` (:data:`EYE_MODELS`):

    * ``thin-lens`` (default): an ideal lens focused at ``focus_mm``;
    * ``zernike``: the thin lens plus a wavefront error, ``zernike_um`` (OSA/ANSI Z80.28 single
      index from j = 0, micrometres over the pupil radius ``pupil_mm / 2``), and a clinical
      ``cylinder_d`` at ``axis_deg`` (power-vector terms added); or, instead of ``zernike_um``, the
      wavefront measured across the field, ``field`` (``[[eye.field]]``: x_deg, y_deg, zernike_um
      per point; :mod:`vcsim.eyes.field_table`), interpolated between the points;
    * ``schematic``: an aspheric schematic eye traced surface by surface: the Navarro eye, or the
      ``surface`` table (``[[eye.surface]]``: radius_mm, conic, thickness_mm, index or material,
      is_stop, semi_diameter_mm) for another eye or a camera lens. ``accommodation_d`` may be
      given instead of the focus; ``focus_mm`` is then the model's best focus (negative:
      beyond infinity).

    ``focus_mm`` means the best (minimum-RMS) focus for every model: the distance whose image has
    no Zernike defocus over the pupil (:mod:`vcsim.eyes.traced_wavefront`); the thin lens and the
    Zernike eye's lens focus there, a schematic eye is accommodated (or a camera's sensor moved)
    until it does.

    ``wavelength_nm`` is the light's (default 555 nm); ``chromatic`` gives each colour channel the
    eye at its primary's wavelength (``panel.primaries_nm``).

    A schematic eye is also: ``field`` -- how the projection models it, ``"traced"`` (default: its
    landing traced across the whole display, :mod:`vcsim.projection.field_tables`) or ``"on-axis"``
    (reduced to its on-axis wavefront, :mod:`vcsim.eyes.reduced`); ``gaze_deg = [x, y]`` or
    ``fixation_mm = [x, y]`` (a display point, relative to the unturned axis) -- the eye turned about
    its centre of rotation ``rotation_centre_mm`` behind the cornea (default 13.5,
    :mod:`vcsim.eyes.gaze`).
    """

    pupil_mm: float
    distance_mm: float
    focus_mm: float
    offset_x_mm: float = 0.0
    offset_y_mm: float = 0.0
    model: str = "thin-lens"
    zernike_um: tuple[float, ...] = ()
    cylinder_d: float = 0.0
    axis_deg: float | None = None
    accommodation_d: float | None = None
    wavelength_nm: float = 555.0
    chromatic: bool = False
    surface: tuple = ()
    field: str | tuple | None = None
    gaze_deg: tuple[float, ...] | None = None
    fixation_mm: tuple[float, ...] | None = None
    rotation_centre_mm: float | None = None

    @property
    def prescription_d(self) -> float:
        """Defocus in dioptres: 1000/distance_mm - 1000/focus_mm (the plus lens that would fix it)."""
        return 1000.0 / self.distance_mm - 1000.0 / self.focus_mm


@dataclass(frozen=True)
class OpticsConfig:
    """How light crosses the mask: ``diffraction`` = ``none`` (geometric optics, the default) or
    ``wave`` (each pinhole diffracts at the eye's wavelength, :mod:`vcsim.optics.wave`)."""

    diffraction: str = "none"


@dataclass(frozen=True)
class DisplayConfig:
    """A vision-correcting display and the eye that looks at it."""

    panel: PanelConfig
    mask: MaskConfig
    spacer: SpacerConfig
    eye: EyeConfig
    optics: OpticsConfig = OpticsConfig()
    name: str = field(default="", compare=False)

    # ---- derived geometry -------------------------------------------------------------
    @property
    def pinhole_pitch_mm(self) -> float:
        return self.mask.pixels_per_pinhole * self.panel.pitch_mm

    @property
    def lightfield_width(self) -> int:
        return self.panel.width_px // self.mask.pixels_per_pinhole

    @property
    def lightfield_height(self) -> int:
        return self.panel.height_px // self.mask.pixels_per_pinhole

    @property
    def width_mm(self) -> float:
        return self.panel.width_px * self.panel.pitch_mm

    @property
    def height_mm(self) -> float:
        return self.panel.height_px * self.panel.pitch_mm

    def replace(self, section: str, **values) -> "DisplayConfig":
        """A copy with some values of one section changed (validated like a file)."""
        data = self.to_dict()
        if section == "eye" and FOCUS_KEYS & set(values):
            for key in FOCUS_KEYS - set(values):
                data["eye"].pop(key, None)
        data.setdefault(section, {}).update(values)
        return from_dict(data, self.name)

    def cropped(self, width_pinholes: int, height_pinholes: int | None = None) -> DisplayConfig:
        """The display cut down to ``width_pinholes`` x ``height_pinholes`` pinholes (square by default).

        Same optics: the panel keeps its pitch and ``pixels_per_pinhole``, only its pixel counts
        change (k x the pinhole counts), so the display stays centred on the optical axis. The
        copy is validated like a file (a count below 1 is refused naming ``panel.width_px``).
        """
        k = self.mask.pixels_per_pinhole
        height = width_pinholes if height_pinholes is None else height_pinholes
        return self.replace("panel", width_px=k * width_pinholes, height_px=k * height)

    # ---- serialisation -----------------------------------------------------------------
    def to_dict(self) -> dict:
        """The TOML-shaped dict (lists for tuples; unset optional values left out).

        A schematic eye keeps its accommodation, not the focus derived from it (one truth). The
        optional ``[optics]`` section is left out while it holds only its defaults.
        """
        data = {s: dataclasses.asdict(getattr(self, s)) for s in _SECTIONS}
        if self.optics == OpticsConfig():
            data.pop("optics")
        eye = data["eye"]
        if eye["model"] == "schematic" and eye["accommodation_d"] is not None:
            eye.pop("focus_mm")
        for model, keys in _MODEL_KEYS.items():
            if eye["model"] != model:
                for key in keys:
                    eye.pop(key)
        for section in data.values():
            for key in [k for k, v in section.items() if v is None or (k == "surface" and not v)]:
                section.pop(key)
            for key, value in section.items():
                if isinstance(value, tuple):
                    section[key] = [dict(v) if isinstance(v, dict) else v for v in value]
        return data

    def to_toml(self) -> str:
        data = self.to_dict()
        head = {"name": self.name} if self.name else {}
        return tomli_w.dumps({**head, **data})


_SECTIONS = {"panel": PanelConfig, "mask": MaskConfig, "spacer": SpacerConfig, "eye": EyeConfig,
             "optics": OpticsConfig}
_OPTIONAL_SECTIONS = {"optics"}
_MODEL_KEYS = {"zernike": ("zernike_um", "cylinder_d", "axis_deg"),     # keys only these models take
               "schematic": ("accommodation_d", "surface", "gaze_deg", "fixation_mm", "rotation_centre_mm")}
FIELD_MODES = ("traced", "on-axis")
_TOP_KEYS = {"name", "description"}


def _allowed_keys(section: str) -> set[str]:
    keys = {f.name for f in dataclasses.fields(_SECTIONS[section])}
    return keys | ({"prescription_d"} if section == "eye" else set())


def from_dict(data: dict, name: str = "") -> DisplayConfig:
    """Build and validate a :class:`DisplayConfig` from a TOML-shaped dict."""
    unknown = set(data) - set(_SECTIONS) - _TOP_KEYS
    if unknown:
        raise VcsimError(f"unknown config section {sorted(unknown)[0]!r} (known: {', '.join(_SECTIONS)})")
    parts = {}
    for section, cls in _SECTIONS.items():
        raw = data.get(section, {} if section in _OPTIONAL_SECTIONS else None)
        if not isinstance(raw, dict):
            raise VcsimError(f"config is missing the [{section}] section")
        bad = set(raw) - _allowed_keys(section)
        if bad:
            known = ", ".join(sorted(_allowed_keys(section)))
            raise VcsimError(f"unknown key {section}.{sorted(bad)[0]} (known: {known})")
        values = {k: coerce(section, k, v) for k, v in raw.items()}
        if section == "eye":
            values = _resolve_focus(values)
            if values.get("model") == "schematic":
                values = _resolve_schematic(values)
            elif values.get("accommodation_d") is not None:
                raise VcsimError(f"eye.accommodation_d applies to the schematic model, not "
                                 f"{values.get('model', 'thin-lens')!r}")
        missing = [f.name for f in dataclasses.fields(cls)
                   if f.name not in values and f.default is dataclasses.MISSING]
        if missing:
            raise VcsimError(f"config is missing {section}.{missing[0]}")
        parts[section] = cls(**values)
    for key in _TOP_KEYS & set(data):
        if not isinstance(data[key], str):
            raise VcsimError(f"the config's {key} must be a string (got {data[key]!r})")
    cfg = DisplayConfig(name=data.get("name", name), **parts)
    validate(cfg)
    return cfg


def _resolve_focus(eye: dict) -> dict:
    """Turn ``prescription_d`` into ``focus_mm`` (one truth), refusing both at once."""
    if "prescription_d" not in eye:
        return eye
    if "focus_mm" in eye:
        raise VcsimError("give eye.focus_mm or eye.prescription_d, not both")
    if eye.get("accommodation_d") is not None:
        raise VcsimError("give eye.accommodation_d or eye.prescription_d, not both")
    eye = dict(eye)
    rx = eye.pop("prescription_d")
    if "distance_mm" not in eye or eye["distance_mm"] <= 0:
        raise VcsimError("eye.distance_mm must be > 0 to use eye.prescription_d")
    vergence = 1000.0 / eye["distance_mm"] - rx
    if vergence < 0:
        raise VcsimError(f"eye.prescription_d = {rx} D puts the focus beyond infinity "
                         f"(at most {1000.0 / eye['distance_mm']:.3f} D at this distance)")
    eye["focus_mm"] = math.inf if vergence == 0 else 1000.0 / vergence
    return eye


def _resolve_schematic(eye: dict) -> dict:
    """A schematic eye's focus and accommodation, one from the other (the model's best focus).

    The Navarro eye takes ``accommodation_d`` (default 0) or solves the accommodation whose
    best focus is at ``focus_mm``; a ``surface`` table (a camera lens or another eye) is
    focused at ``focus_mm`` by moving its image surface, or keeps the table's own focus.
    """
    eye = dict(eye)
    if eye.get("accommodation_d") is not None and "focus_mm" in eye:
        raise VcsimError("give eye.accommodation_d or eye.focus_mm (or eye.prescription_d), not both")
    if eye.get("surface") and eye.get("accommodation_d") is not None:
        raise VcsimError("eye.accommodation_d applies to the Navarro eye, not to an eye.surface table")
    for key in ("pupil_mm", "distance_mm"):
        _require(isinstance(eye.get(key), float) and eye[key] > 0, f"eye.{key} must be > 0 (got {eye.get(key)})")
    if not eye.get("surface"):             # the Navarro eye is built from its accommodation
        eye["accommodation_d"] = (accommodation_for_focus(eye.pop("focus_mm"), eye.get("wavelength_nm", 555.0),
                                                          pupil_mm=eye["pupil_mm"])
                                  if "focus_mm" in eye else eye.get("accommodation_d") or 0.0)
    model = build_eye(*eye_spec({**eye, "model": "schematic"}))    # the run's hardware gets this same eye
    eye["focus_mm"] = float(model.focus_mm)
    if model.accommodation_d is not None:
        eye["accommodation_d"] = float(model.accommodation_d)
    return eye


def channel_configs(cfg: DisplayConfig) -> list[DisplayConfig]:
    """The monochromatic displays a chromatic eye sees, one per colour channel (R, G, B).

    Each is ``cfg`` with the eye at its primary's wavelength (``panel.primaries_nm``) and
    ``chromatic`` off: the thin-lens and Zernike eyes refocus by the chromatic-eye defocus law
    (:mod:`vcsim.eyes.chromatic_aberration`, Thibos et al. 1992) and keep their higher-order terms; the
    schematic eye keeps its accommodation and its media disperse.
    """
    out = []
    for nm in cfg.panel.primaries_nm:
        if cfg.eye.model == "schematic" and not cfg.eye.surface:
            out.append(cfg.replace("eye", wavelength_nm=nm, chromatic=False))
        else:
            model = eye_model(cfg.eye, nm)
            focus = getattr(model, "base_focus_mm", model.focus_mm)   # the lens' own focus, not the wavefront's
            out.append(cfg.replace("eye", wavelength_nm=nm, chromatic=False, focus_mm=focus))
    return out


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise VcsimError(message)


def _g(value: float) -> str:
    """A number as a message shows it: every digit that tells it from its bound (780.0001, not 780)."""
    return f"{value:.12g}"


def validate(cfg: DisplayConfig) -> None:
    """Refuse every non-physical value with a one-line message naming the field."""
    p, m, s, e = cfg.panel, cfg.mask, cfg.spacer, cfg.eye
    _require(p.pitch_mm > 0, f"panel.pitch_mm must be > 0 (got {p.pitch_mm})")
    _require(p.width_px >= 1, f"panel.width_px must be >= 1 (got {p.width_px})")
    _require(p.height_px >= 1, f"panel.height_px must be >= 1 (got {p.height_px})")
    _require(0 < p.fill_factor <= 1, f"panel.fill_factor must be in (0, 1] (got {p.fill_factor})")
    _require(p.subpixels in SUBPIXEL_LAYOUTS,
             f"panel.subpixels must be one of {', '.join(SUBPIXEL_LAYOUTS)} (got {p.subpixels!r})")
    _require(m.pixels_per_pinhole >= 1, f"mask.pixels_per_pinhole must be >= 1 (got {m.pixels_per_pinhole})")
    k = m.pixels_per_pinhole
    for axis in ("width_px", "height_px"):
        n = getattr(p, axis)
        _require(n % k == 0, f"panel.{axis} = {n} is not a multiple of mask.pixels_per_pinhole = {k}")
    _require(m.pinhole_shape in PINHOLE_SHAPES,
             f"mask.pinhole_shape must be one of {', '.join(PINHOLE_SHAPES)} (got {m.pinhole_shape!r})")
    _require(m.pinhole_size_mm > 0, f"mask.pinhole_size_mm must be > 0 (got {m.pinhole_size_mm})")
    _require(s.gap_mm > 0, f"spacer.gap_mm must be > 0 (got {s.gap_mm})")
    _require(s.index >= 1, f"spacer.index must be >= 1 (got {s.index})")
    _require(e.pupil_mm > 0, f"eye.pupil_mm must be > 0 (got {e.pupil_mm})")
    _require(e.distance_mm > 0, f"eye.distance_mm must be > 0 (got {e.distance_mm})")
    _require(e.focus_mm > 0 or e.model == "schematic", f"eye.focus_mm must be > 0 (got {e.focus_mm})")
    _validate_optics(cfg)
    _validate_sizes(cfg)
    _require(m.pinhole_size_mm <= cfg.pinhole_pitch_mm,
             f"mask.pinhole_size_mm = {m.pinhole_size_mm} is larger than the pinhole pitch "
             f"{cfg.pinhole_pitch_mm:g} mm")
    _validate_eye(cfg)
    _require(s.index <= MAX_INDEX, f"spacer.index = {s.index} is not a transparent solid's: visible-light "
             f"refractive indices stay below {MAX_INDEX:g}")


def _validate_sizes(cfg: DisplayConfig) -> None:
    """Lengths between a micron and their physical bounds (:data:`MAX_LENGTHS_MM`), and an eye at
    least :data:`MIN_EYE_DISTANCE_MM` from the display."""
    p, m, s, e = cfg.panel, cfg.mask, cfg.spacer, cfg.eye
    for where, value in (("panel.pitch_mm", p.pitch_mm), ("mask.pinhole_size_mm", m.pinhole_size_mm),
                         ("spacer.gap_mm", s.gap_mm), ("eye.pupil_mm", e.pupil_mm),
                         ("eye.distance_mm", e.distance_mm), ("eye.focus_mm", abs(e.focus_mm))):
        _require(value >= MIN_LENGTH_MM, f"{where} = {value:g} mm is below a micron: no display or eye is "
                 f"that small, and geometric optics stops meaning anything there")
    lengths = {"panel.pitch_mm": p.pitch_mm, "spacer.gap_mm": s.gap_mm, "eye.pupil_mm": e.pupil_mm,
               "eye.distance_mm": e.distance_mm, "eye.focus_mm": abs(e.focus_mm),
               "eye.offset_x_mm": abs(e.offset_x_mm), "eye.offset_y_mm": abs(e.offset_y_mm)}
    for where, value in lengths.items():
        bound, why = MAX_LENGTHS_MM[where]
        _require(value <= bound or (where == "eye.focus_mm" and math.isinf(value)),
                 f"{where} = {value:g} mm is beyond {bound:g} mm: {why}")
    for where, n, side in (("width", p.width_px, cfg.width_mm), ("height", p.height_px, cfg.height_mm)):
        _require(side <= MAX_DISPLAY_MM, f"panel.{where}_px x panel.pitch_mm = {n} x {p.pitch_mm:g} mm = {side:g} mm "
                 f"is beyond {MAX_DISPLAY_MM / 1000:g} m: no display is that large")
    _require(e.distance_mm >= MIN_EYE_DISTANCE_MM,
             f"eye.distance_mm = {e.distance_mm:g} mm: the eye's entrance pupil lies about 3 mm behind the cornea, "
             f"so no display is nearer than {MIN_EYE_DISTANCE_MM:g} mm to it")
    emitting = p.pitch_mm * math.sqrt(p.fill_factor)
    _require(emitting >= MIN_LENGTH_MM,
             f"panel.fill_factor = {p.fill_factor:g} makes the emitting square {emitting:.3g} mm wide, below a "
             f"micron (at least {(MIN_LENGTH_MM / p.pitch_mm) ** 2:.3g} for {p.pitch_mm:g} mm pixels)")


def _validate_optics(cfg: DisplayConfig) -> None:
    """The optics model, and the wave model's paraxial limit (:data:`MAX_DIFFRACTION_ANGLE`)."""
    p, m, e, o = cfg.panel, cfg.mask, cfg.eye, cfg.optics
    _require(o.diffraction in DIFFRACTION_MODELS,
             f"optics.diffraction must be one of {', '.join(DIFFRACTION_MODELS)} (got {o.diffraction!r})")
    if o.diffraction != "wave":
        return
    _require(e.model != "schematic" or e.field == "on-axis",
             "optics.diffraction = 'wave' is not modelled for a schematic eye traced across the field "
             "(eye.field = 'traced', its default): set eye.field = 'on-axis' to solve with diffraction")
    _require(e.model != "zernike" or not e.field, "optics.diffraction = 'wave' is not modelled for a Zernike eye "
             "measured across the field ([[eye.field]]): give its on-axis wavefront as eye.zernike_um instead")
    _require(m.pinhole_shape == "square", "optics.diffraction = 'wave' needs square pinholes "
             f"(mask.pinhole_shape = {m.pinhole_shape!r}): a round hole's diffraction does not separate per axis")
    longest = max((*p.primaries_nm, e.wavelength_nm) if e.chromatic else (e.wavelength_nm,))
    angle = longest * 1e-6 / m.pinhole_size_mm
    size = "smaller than a wavelength" if angle > 1 else f"{1 / angle:.3g} wavelengths"
    _require(angle <= MAX_DIFFRACTION_ANGLE,
             f"mask.pinhole_size_mm = {m.pinhole_size_mm:g} mm is {size} ({longest:g} nm): "
             f"its diffraction (lambda/s = {angle:.3g} rad) is beyond the paraxial wave model "
             f"(at most {MAX_DIFFRACTION_ANGLE:g} rad, a hole of {longest * 1e-6 / MAX_DIFFRACTION_ANGLE:.3g} mm)")


def wave_model_refusal(cfg: DisplayConfig) -> str | None:
    """Why ``[optics] diffraction = "wave"`` cannot model ``cfg``'s mask (round holes, a hole of a few
    wavelengths), or None when it can."""
    try:
        _validate_optics(dataclasses.replace(cfg, optics=OpticsConfig("wave")))
    except VcsimError as exc:
        return str(exc)
    return None


def _validate_eye(cfg: DisplayConfig) -> None:
    """The eye model, its light, and a refraction no real eye exceeds (:data:`MAX_REFRACTION_D`)."""
    p, e = cfg.panel, cfg.eye
    _require(e.model in EYE_MODELS, f"eye.model must be one of {', '.join(EYE_MODELS)} (got {e.model!r})")
    lo, hi = VISIBLE_NM
    _require(lo <= e.wavelength_nm <= hi,
             f"eye.wavelength_nm = {_g(e.wavelength_nm)} is outside the visible {lo:g}-{hi:g} nm")
    for nm in p.primaries_nm:
        _require(lo <= nm <= hi, f"panel.primaries_nm holds {_g(nm)}, outside the visible {lo:g}-{hi:g} nm")
    _require(len(p.primaries_nm) == 3, f"panel.primaries_nm needs 3 wavelengths (R, G, B), got {len(p.primaries_nm)}")
    _require(p.primaries_nm[0] > p.primaries_nm[1] > p.primaries_nm[2],
             f"panel.primaries_nm are R, G, B: the longest wavelength first, then shorter ones (got "
             f"{', '.join(_g(nm) for nm in p.primaries_nm)})")
    if e.model != "zernike":
        for key, unset in (("zernike_um", ()), ("cylinder_d", 0.0), ("axis_deg", None)):
            _require(getattr(e, key) == unset, f"eye.{key} applies to the zernike model (eye.model = {e.model!r})")
    _require(e.cylinder_d == 0 or e.axis_deg is not None, "eye.cylinder_d needs eye.axis_deg (the cylinder's axis)")
    _require(e.axis_deg is None or 0 <= e.axis_deg <= 180, f"eye.axis_deg must be in 0-180 (got {e.axis_deg})")
    if e.model != "schematic":
        _require(e.accommodation_d is None, f"eye.accommodation_d applies to the schematic model, not {e.model!r}")
        _require(not e.surface, f"eye.surface applies to the schematic model, not {e.model!r}")
        for key in ("field", "gaze_deg", "fixation_mm", "rotation_centre_mm")[e.model == "zernike":]:
            _require(getattr(e, key) is None, f"eye.{key} applies to a schematic eye, not {e.model!r} (the "
                     f"{e.model} eye is the same at every field point: it has no field to trace or turn in)")
    else:
        _require(e.field is None or e.field in FIELD_MODES,
                 f"eye.field of a schematic eye must be one of {', '.join(repr(m) for m in FIELD_MODES)} (got "
                 f"{e.field!r}; a table of measured field points belongs to a Zernike eye)")
        _require(e.gaze_deg is None or e.fixation_mm is None, "give eye.gaze_deg or eye.fixation_mm, not both")
        _require(e.field != "on-axis" or (not any(e.gaze_deg or ()) and e.fixation_mm is None),
                 "a turned eye (eye.gaze_deg, eye.fixation_mm) has no on-axis reduction (eye.field = 'on-axis'): "
                 "it is traced across the field")
        for key in ("gaze_deg", "fixation_mm"):
            _require(getattr(e, key) is None or len(getattr(e, key)) == 2, f"eye.{key} takes two numbers, [x, y]")
    _require(abs(e.prescription_d) <= MAX_REFRACTION_D,
             f"eye.focus_mm = {e.focus_mm:g} mm at eye.distance_mm = {e.distance_mm:g} is {e.prescription_d:.4g} D "
             f"out of focus, beyond +-{MAX_REFRACTION_D:g} D: no eye or lens is")
    _require(abs(e.cylinder_d) <= MAX_REFRACTION_D,
             f"eye.cylinder_d = {e.cylinder_d:g} D is beyond +-{MAX_REFRACTION_D:g} D: no eye or lens has such a "
             "cylinder")
    wavefronts = [("eye.zernike_um", e.zernike_um)] + [(f"eye.field[{i}].zernike_um", row["zernike_um"])
                                                       for i, row in enumerate(e.field or ()) if isinstance(row, dict)]
    for where, coefficients in wavefronts:
        for j, c in enumerate(coefficients):
            _require(abs(c) <= MAX_ZERNIKE_UM, f"{where}[{j}] = {c:g} um is beyond +-{MAX_ZERNIKE_UM:g} um: "
                     "no measured eye has a wavefront error of a tenth of a millimetre")
        if coefficients:
            from vcsim.eyes.zernike import power_vector
            refraction = dict(zip(("M", "J0", "J45"), power_vector(coefficients, e.pupil_mm / 2)))
            for name, value in refraction.items():
                _require(abs(value) <= MAX_REFRACTION_D, f"{where} gives a refraction {name} = {value:.4g} D over "
                         f"the {e.pupil_mm:g} mm pupil, beyond +-{MAX_REFRACTION_D:g} D: no eye has it")
    if e.model == "zernike" and e.field is not None:
        _require(isinstance(e.field, tuple), f"eye.field of a Zernike eye is a table of measured field points "
                 f"([[eye.field]]: x_deg, y_deg, zernike_um), not {e.field!r}")
        _require(not e.zernike_um, "give eye.zernike_um or an [[eye.field]] table, not both (the table's point on "
                 "the axis is the on-axis wavefront)")
        corners = [[x * cfg.width_mm / 2 - e.offset_x_mm, y * cfg.height_mm / 2 - e.offset_y_mm]
                   for x in (-1, 1) for y in (-1, 1)]
        FieldTable(e.field).require_inside(np.degrees(np.arctan(np.array(corners) / e.distance_mm)),
                                           "the display's corner")


# ---- loading ---------------------------------------------------------------------------

def parse_override(text: str) -> tuple[str, str, object]:
    """Parse ``SECTION.KEY=VALUE``; VALUE is read as a TOML value, else taken as a string."""
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise VcsimError(f"an override is one line, SECTION.KEY=VALUE: {text!r} holds a newline or another "
                         "control character")
    key, sep, raw = text.partition("=")
    section, dot, name = key.strip().partition(".")
    if not sep or not dot or not section or not name:
        raise VcsimError(f"an override is SECTION.KEY=VALUE (got {text!r})")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return section, name, value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``SECTION.KEY=VALUE`` overrides to a TOML-shaped dict (a copy).

    An override of the eye's focus replaces the file's (``focus_mm`` or ``prescription_d``);
    both in one list of overrides is refused, since one would silently win.
    """
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    keys = {parse_override(text)[:2] for text in overrides or []}
    given = sorted(key for section, key in keys if section == "eye" and key in FOCUS_KEYS)
    if len(given) > 1:
        raise VcsimError(f"give one of eye.{', eye.'.join(sorted(FOCUS_KEYS))}, not {' and '.join(given)}")
    for text in overrides or []:
        section, key, value = parse_override(text)
        if section not in _SECTIONS:
            raise VcsimError(f"unknown config section {section!r} in override {text!r}")
        if key not in _allowed_keys(section):
            raise VcsimError(f"unknown key {section}.{key} in override {text!r}")
        target = data.setdefault(section, {})
        target[key] = value
        if section == "eye" and key in FOCUS_KEYS:
            for other in FOCUS_KEYS - {key}:
                target.pop(other, None)
    return data


def _read_toml(source: str) -> tuple[dict, str]:
    if source in PRESETS:
        text = resources.files("vcsim.presets").joinpath(f"{source}.toml").read_text()
        return tomllib.loads(text), source
    path = Path(source)
    if path.is_dir():
        raise VcsimError(f"config {source} is a folder, not a TOML file")
    if not path.is_file():
        if path.suffix.lower() != ".toml" and not path.exists():
            raise VcsimError(f"unknown preset or missing config file {source!r} "
                             f"(presets: {', '.join(PRESETS)})")
        raise VcsimError(f"config file not found: {source}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig")), path.stem   # a UTF-8 BOM is fine
    except UnicodeDecodeError:
        raise VcsimError(f"{source}: not a text file (TOML is UTF-8 text)") from None
    except tomllib.TOMLDecodeError as exc:
        raise VcsimError(f"{source}: not valid TOML ({one_line(exc)})") from None
    except OSError as exc:
        raise VcsimError(f"cannot read config {source}: {exc.strerror or one_line(exc)}") from None


def load_config(source: str, overrides: list[str] | None = None) -> DisplayConfig:
    """Load a preset name or a TOML path, apply overrides, validate.

    Parameters
    ----------
    source : str
        A preset name (:data:`PRESETS`) or the path of a TOML file (sections as in the module doc).
    overrides : list of str
        ``SECTION.KEY=VALUE`` strings (``--set``), VALUE read as TOML; applied in order.

    Returns
    -------
    DisplayConfig
        Validated: a non-physical value raises :class:`VcsimError` naming the field.
    """
    data, name = _read_toml(source)
    return from_dict(apply_overrides(data, overrides or []), name)
