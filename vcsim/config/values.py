"""Typed values of a configuration file: numbers, lists and the eye's tables (``[[eye.surface]]``,
``[[eye.field]]``), each checked on load with a one-line message naming the key."""

from __future__ import annotations

import math

from vcsim.errors import VcsimError

MAX_ZERNIKE_TERMS = 66     # j = 0 ... 65, radial orders up to 10

INT_FIELDS = {"width_px", "height_px", "pixels_per_pinhole"}
STR_FIELDS = {"pinhole_shape", "subpixels", "model", "diffraction", "field"}
BOOL_FIELDS = {"chromatic"}
LIST_FIELDS = {"zernike_um": MAX_ZERNIKE_TERMS, "primaries_nm": 3, "gaze_deg": 2, "fixation_mm": 2}
FIELD_KEYS = ("x_deg", "y_deg", "zernike_um")
MAX_FIELD_DEG = 60.0       # the eye models are checked within the central 60 degrees
SURFACE_KEYS = {"radius_mm", "conic", "thickness_mm", "index", "material", "is_stop", "semi_diameter_mm", "name"}


def coerce(section: str, key: str, value):
    """``section.key``'s TOML value, typed (a number, a whole number, a string, a boolean, a list of
    numbers, or an eye table's rows), or a one-line :class:`VcsimError` naming the key."""
    where = f"{section}.{key}"
    if key in LIST_FIELDS:
        if not isinstance(value, list):
            raise VcsimError(f"{where} must be a list of numbers, e.g. [0, 0, 0, 0, 0.2] (got {value!r})")
        if len(value) > LIST_FIELDS[key]:
            raise VcsimError(f"{where} has {len(value)} entries; at most {LIST_FIELDS[key]}")
        return tuple(number(f"{where}[{i}]", v) for i, v in enumerate(value))
    if key == "surface":
        return surface_rows(value)
    if key == "field" and isinstance(value, list):
        return field_rows(value)
    if key in BOOL_FIELDS:
        if not isinstance(value, bool):
            raise VcsimError(f"{where} must be true or false (got {value!r})")
        return value
    if isinstance(value, list):
        raise VcsimError(f"{where} must be a single value, not a list (got {value!r})")
    if key in STR_FIELDS:
        if not isinstance(value, str):
            raise VcsimError(f"{where} must be a string (got {value!r})")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise VcsimError(f"{where} must be a number (got {value!r})")
    if key in INT_FIELDS:
        if not math.isfinite(value) or float(value) != int(value):
            raise VcsimError(f"{where} must be a whole number (got {value!r})")
        return int(value)
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and key != "focus_mm"):
        raise VcsimError(f"{where} must be finite (got {value!r})")
    return value


def number(where: str, value) -> float:
    """A finite number (not a boolean), or one line naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise VcsimError(f"{where} must be a number (got {value!r})")
    if not math.isfinite(value):
        raise VcsimError(f"{where} must be finite (got {value!r})")
    return float(value)


def surface_rows(rows) -> tuple:
    """``[[eye.surface]]`` rows: a list of tables, each with known keys and typed values."""
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise VcsimError("eye.surface must be a list of tables ([[eye.surface]] in TOML)")
    out = []
    for i, row in enumerate(rows):
        bad = set(row) - SURFACE_KEYS
        if bad:
            raise VcsimError(f"eye.surface[{i}] has an unknown key {sorted(bad)[0]!r} "
                             f"(known: {', '.join(sorted(SURFACE_KEYS))})")
        clean = {}
        for key, value in row.items():
            if key in ("material", "name"):
                if not isinstance(value, str):
                    raise VcsimError(f"eye.surface[{i}].{key} must be a string (got {value!r})")
                clean[key] = value
            elif key == "is_stop":
                if not isinstance(value, bool):
                    raise VcsimError(f"eye.surface[{i}].is_stop must be true or false (got {value!r})")
                clean[key] = value
            elif key in ("radius_mm", "semi_diameter_mm") and value == math.inf:   # flat / unlimited
                clean[key] = math.inf
            else:
                clean[key] = number(f"eye.surface[{i}].{key}", value)
        out.append(clean)
    return tuple(out)


def field_rows(rows) -> tuple:
    """``[[eye.field]]`` rows: tables of ``x_deg``, ``y_deg`` (within +-:data:`MAX_FIELD_DEG`) and
    ``zernike_um`` (a Zernike eye's wavefront at that field point)."""
    if not all(isinstance(r, dict) for r in rows):
        raise VcsimError("eye.field must be a string (a schematic eye's 'traced' or 'on-axis') or a list of tables "
                         "([[eye.field]] in TOML: x_deg, y_deg, zernike_um)")
    out = []
    for i, row in enumerate(rows):
        where = f"eye.field[{i}]"
        unknown = sorted(set(row) - set(FIELD_KEYS))
        missing = [key for key in FIELD_KEYS if key not in row]
        if unknown or missing:
            raise VcsimError(f"{where} has an unknown key {unknown[0]!r}" if unknown else f"{where} lacks {missing[0]}")
        clean = {key: number(f"{where}.{key}", row[key]) for key in ("x_deg", "y_deg")}
        for key, value in clean.items():
            if abs(value) > MAX_FIELD_DEG:
                raise VcsimError(f"{where}.{key} = {value:g} is beyond +-{MAX_FIELD_DEG:g} deg")
        clean["zernike_um"] = coerce(where, "zernike_um", row["zernike_um"])
        if not clean["zernike_um"]:
            raise VcsimError(f"{where}.zernike_um is empty: give the wavefront's coefficients at that point")
        out.append(clean)
    return tuple(out)
