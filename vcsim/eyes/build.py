"""Building eyes: a model by name from plain parameters (:func:`make_eye`), or the eye a
configuration's ``[eye]`` section describes (:func:`eye_model`)."""

from __future__ import annotations

from vcsim.errors import VcsimError
from vcsim.eyes.base import Eye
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
        accommodation_d | focus_mm, wavelength_nm, vitreous_mm, mapping), or, with ``surfaces=[{...},
        ...]``, :meth:`SchematicEye.from_table` (pupil_mm, distance_mm, wavelength_nm, focus_mm, name,
        mapping).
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
            if "surfaces" in params:
                rows = params.pop("surfaces")
                return SchematicEye.from_table(rows, **params)
            return navarro_eye(**params)
    except TypeError as exc:
        raise VcsimError(f"eye model {model!r}: {exc}") from None
    raise VcsimError(f"unknown eye model {model!r} (one of {', '.join(MODELS)})")


def eye_model(eye, wavelength_nm: float | None = None) -> Eye:
    """The :class:`vcsim.eyes.Eye` a configuration's ``[eye]`` section (:class:`vcsim.config.Eye`)
    describes, at ``wavelength_nm`` (default its own).

    Every consumer (the projection, the Mitsuba sensors and hole sampler, the PSFs, ``vcsim eye``)
    asks this one object where a ray lands; a new model touches :mod:`vcsim.eyes` and this switch.
    """
    nm = eye.wavelength_nm if wavelength_nm is None else wavelength_nm
    common = {"pupil_mm": eye.pupil_mm, "distance_mm": eye.distance_mm}
    if eye.model == "thin-lens":
        model = make_eye("thin-lens", **common, focus_mm=eye.focus_mm, reference_nm=eye.wavelength_nm)
    elif eye.model == "zernike":
        model = make_eye("zernike", **common, focus_mm=eye.focus_mm, zernike_um=eye.zernike_um,
                         cylinder_d=eye.cylinder_d, axis_deg=eye.axis_deg or 0.0, reference_nm=eye.wavelength_nm)
    elif eye.surface:
        model = make_eye("schematic", **common, surfaces=[dict(row) for row in eye.surface],
                         wavelength_nm=eye.wavelength_nm, focus_mm=eye.focus_mm)
    else:
        model = make_eye("schematic", **common, accommodation_d=eye.accommodation_d,
                         wavelength_nm=eye.wavelength_nm)
    return model if nm == eye.wavelength_nm else model.at_wavelength(nm)
