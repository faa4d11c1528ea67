"""Building eyes: a model by name from plain parameters (:func:`make_eye`), or the eye a
configuration's ``[eye]`` section describes (:func:`eye_model`)."""

from __future__ import annotations

from collections.abc import Mapping

from vcsim.errors import VcsimError
from vcsim.eyes.base import Eye
from vcsim.eyes.gaze import ROTATION_CENTRE_MM, Gaze
from vcsim.eyes.navarro import navarro_eye
from vcsim.eyes.schematic import SchematicEye
from vcsim.eyes.thinlens import ThinLensEye
from vcsim.eyes.zernike_eye import ZernikeEye

MODELS = ("thin-lens", "zernike", "schematic")


def make_eye(model: str, **params) -> Eye:
    """Build an eye model from plain parameters (the future ``[eye] model = ...`` switch).

    Parameters
    ----------
    model : {"thin-lens", "zernike", "schematic"}
        ``thin-lens``: :class:`ThinLensEye` (pupil_mm, distance_mm, focus_mm | prescription_d,
        reference_nm, wavelength_nm). ``zernike``: :class:`ZernikeEye` (the same plus zernike_um,
        cylinder_d, axis_deg). ``schematic``: :func:`navarro_eye` (pupil_mm, distance_mm,
        accommodation_d | focus_mm, wavelength_nm, vitreous_mm, gaze), or, with ``surfaces=[{...},
        ...]``, :meth:`SchematicEye.from_table` (pupil_mm, distance_mm, wavelength_nm, focus_mm, name,
        gaze).
    **params
        Keyword arguments of the chosen constructor.

    Returns
    -------
    Eye

    Raises
    ------
    VcsimError
        For an unknown model or parameter (one line).
    """
    try:
        if model == "thin-lens":
            return ThinLensEye(**params)
        if model == "zernike":
            return ZernikeEye(**params)
        if model == "schematic":
            pose = {key: params.pop(key) for key in ("gaze_deg", "fixation_mm", "rotation_centre_mm") if key in params}
            if "surfaces" in params:
                rows = params.pop("surfaces")
                return _posed(lambda gaze: SchematicEye.from_table(rows, gaze=gaze, **params), **pose)
            return _posed(lambda gaze: navarro_eye(gaze=gaze, **params), **pose)
    except TypeError as exc:
        raise VcsimError(f"eye model {model!r}: {exc}") from None
    raise VcsimError(f"unknown eye model {model!r} (one of {', '.join(MODELS)})")


def _posed(build, gaze_deg=None, fixation_mm=None, rotation_centre_mm=None) -> SchematicEye:
    """A schematic eye built by ``build(gaze)``, turned by ``gaze_deg`` or to fixate the display point
    ``fixation_mm`` (relative to the unturned axis; the display's depth from the eye first)."""
    centre = ROTATION_CENTRE_MM if rotation_centre_mm is None else float(rotation_centre_mm)
    if fixation_mm is not None:
        upright = build(Gaze(centre_z=centre))
        return build(Gaze.fixating(*fixation_mm, upright.display_z, centre))
    return build(Gaze(*(gaze_deg or (0.0, 0.0)), centre_z=centre))


def eye_spec(section) -> tuple[str, dict]:
    """The model name and the parameters a configuration's ``[eye]`` section (a
    :class:`vcsim.config.EyeConfig`, or its TOML-shaped mapping) builds its eye from, at its own
    wavelength; the section's other fields (offsets, a derived focus) do not change the eye."""
    get = section.get if isinstance(section, Mapping) else (lambda key, default=None: getattr(section, key, default))
    common = {"pupil_mm": get("pupil_mm"), "distance_mm": get("distance_mm")}
    nm = get("wavelength_nm", 555.0)
    model = get("model", "thin-lens")
    if model == "thin-lens":
        return model, {**common, "focus_mm": get("focus_mm"), "reference_nm": nm}
    if model == "zernike":
        field = get("field")
        return model, {**common, "focus_mm": get("focus_mm"), "zernike_um": tuple(get("zernike_um", ())),
                       "cylinder_d": get("cylinder_d", 0.0), "axis_deg": get("axis_deg") or 0.0, "reference_nm": nm,
                       **({"field": tuple(dict(row) for row in field)} if field else {})}
    pose = {key: get(key) for key in ("gaze_deg", "fixation_mm", "rotation_centre_mm") if get(key) is not None}
    if get("surface"):
        return model, {**common, "surfaces": [dict(row) for row in get("surface")], "wavelength_nm": nm,
                       "focus_mm": get("focus_mm"), **pose}
    return model, {**common, "accommodation_d": get("accommodation_d"), "wavelength_nm": nm, **pose}


_BUILT: dict[str, Eye] = {}         # the eyes built so far (the most recent MEMORY), by their parameters
MEMORY = 32


def _remember(key: str, build) -> Eye:
    if key not in _BUILT:
        if len(_BUILT) >= MEMORY:
            _BUILT.pop(next(iter(_BUILT)))
        _BUILT[key] = build()
    return _BUILT[key]


def build_eye(model: str, params: dict, wavelength_nm: float | None = None) -> Eye:
    """The eye ``make_eye(model, **params)`` builds -- at ``wavelength_nm``, if given, by its
    ``at_wavelength`` -- built once: the same parameters give the same object again (the last
    :data:`MEMORY` kept), so a configuration's validation, the run's hardware and every consumer
    share one eye per description and wavelength."""
    key = f"{model}:{sorted(params.items())!r}"
    base = _remember(key, lambda: _build(model, dict(params)))
    if wavelength_nm is None:
        return base
    return _remember(f"{key}@{float(wavelength_nm)!r}", lambda: base.at_wavelength(wavelength_nm))


def _build(model: str, params: dict) -> Eye:
    if "zernike_um" in params:
        params["zernike_um"] = list(params["zernike_um"])
    return make_eye(model, **params)


def eye_model(eye, wavelength_nm: float | None = None) -> Eye:
    """The :class:`vcsim.eyes.Eye` a configuration's ``[eye]`` section (:class:`vcsim.config.EyeConfig`)
    describes, at ``wavelength_nm`` (default its own), built once (:func:`build_eye`).

    Every consumer (the projection, the Mitsuba sensors and hole sampler, the PSFs, ``vcsim eye``)
    asks this one object where a ray lands; a new model touches :mod:`vcsim.eyes` and this switch.
    """
    nm = None if wavelength_nm is None or wavelength_nm == eye.wavelength_nm else wavelength_nm
    return build_eye(*eye_spec(eye), nm)
