"""Mitsuba 3 scenes of the hardware, generated from the same config as the solver.

================ ==================================================================================
object           model (millimetres; the mask plane is z = 0, the eye looks down -z)
================ ==================================================================================
panel            emissive rectangle of the panel's physical size at z = -g; radiance = the pattern
                 as a bitmap (nearest, raw/linear, row 0 at +y; one texel per pixel, or three per
                 pixel for RGB stripes: R | G | B, each its channel at 3x so the pixel mean is
                 the pattern); black, non-reflective surface. Fill factor < 1: a black matrix of
                 absorbing strips 5 um in front of the panel whose gaps are the emitting squares
                 (side p sqrt(fill factor), centred in each pixel).
printed mask     an opaque black sheet at z = 0. Square pinholes: h + 1 horizontal and w + 1
                 vertical strips (coplanar, overlapping, all absorbing, so which one a ray hits
                 does not matter) whose gaps are the s x s holes at pitch k p. Round pinholes: a
                 triangle mesh (PLY) of one frame per pinhole cell around an area-matched
                 32-gon (radius within 0.33% of the circle's), plus a border around the grid.
acrylic spacer   (index > 1) a dielectric slab of that index between z = -g + f and z = -f with an
                 air film f = 10 um on each side, so no two surfaces sit <= 1 um apart. The films
                 shift a landing point by 2 f (t_air - t_acrylic) <= 0.6 um at the prototype's
                 steepest rays (t: ray slope), < 1% of a pixel; the analytic model ignores them.
eye camera       picked by ``eye.model`` (:func:`sensor_xml`): the thin lens is Mitsuba's
                 ``thinlens`` sensor at (ex, ey, d_o), looking parallel to the axis, aperture
                 radius a / 2, focus distance d_f; the Zernike and schematic eyes are vcsim's
                 Python sensor plugins ``zernike_eye`` and ``schematic_eye``
                 (:mod:`vcsim.render.sensors`; such a scene loads only after ``import
                 vcsim.render``, the ``mitsuba`` command alone cannot load Python plugins), same
                 frame and film. The film covers the display's cells with ``film_px_per_cell``
                 film pixels per light-field cell on the display plane (square pixels, box
                 filter; for every model a film sample is the perceived point on that plane).
integrator       ``path``. Air gap: ``max_depth`` 1 (the only light is the panel, seen directly
                 through a hole; every other surface is black). Spacer: ``max_depth`` 8 with
                 Russian roulette off, enough for the slab's internal reflections (each bounce
                 pair weighs R^2 = 0.15% at n = 1.49).
================ ==================================================================================

Approximations: geometric optics (no diffraction at the 75 um holes); the eye as its model
(:func:`vcsim.eyes.eye_model`) states it, rendered at one wavelength (``eye.wavelength_nm``).
RGB stripes together with a fill factor below 1 are not modelled (refused with a message). The
scene file takes ``$pattern`` (the panel texture, :func:`panel_texture`, path relative to the XML
file) and ``$spp`` as parameters: ``mitsuba -D pattern=my.exr -D spp=64 scene.xml``.

The presets' scenes checked in under ``scenes/`` (:data:`CHECKED_IN_SCENES`,
:func:`write_checked_in_scenes`) default ``$pattern`` to a texture of their own beside them,
``NAME.pattern.exr``: the uncorrected ``camera`` target, so ``mitsuba scenes/NAME.xml`` renders
as it is.
"""

from __future__ import annotations

import contextlib
import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from vcsim.config import DisplayConfig
from vcsim.errors import VcsimError
from vcsim.hardware import build_hardware
from vcsim.optics import pinhole_area_mm2
from vcsim.util import memory
from vcsim.util.outputs import KINDS

AIR_FILM_MM = 0.01
BLACK_MATRIX_MM = 0.005      # the fill-factor black matrix sits this far in front of the panel
POLYGON_SIDES = 32           # round pinholes: area-matched regular polygons
SPACER_MAX_DEPTH = 8
MAX_FOV_DEG = 150.0


@dataclass(frozen=True)
class Film:
    """The eye camera's film, described on the display plane (z = 0).

    Pixel (row r, column c) has its centre at x = cx + (c + 1/2 - width/2) q and
    y = cy - (r + 1/2 - height/2) q, where (cx, cy) is the eye's lateral position and q the pixel
    pitch on the display plane: the thin lens images the focus plane onto the film, and the
    chief ray through the lens centre carries that point back to the display plane, which is
    exactly the contract's perceived position P = X - (A - E)(1 - d_o / d_f).
    """

    width: int
    height: int
    pitch_mm: float
    centre_x_mm: float
    centre_y_mm: float
    fov_x_deg: float

    def edges_x(self):
        return self.centre_x_mm + (np.arange(self.width + 1) - self.width / 2) * self.pitch_mm

    def edges_y_down(self):
        """Film row edges as distances below the top of the display (+y down, like image rows)."""
        return -self.centre_y_mm + (np.arange(self.height + 1) - self.height / 2) * self.pitch_mm


FILM_PIXEL_BYTES = 72      # RGB float64, three copies (a pass, the running sum, its scaled copy)


def require_film_memory(width: int, height: int, film_px_per_cell: int) -> None:
    """Refuse (one line) a photograph whose film cannot be held in memory."""
    memory.require(FILM_PIXEL_BYTES * width * height, f"the photograph's {width}x{height}-pixel film "
                   f"({film_px_per_cell}x{film_px_per_cell} film pixels per cell)")


def film_for(cfg: DisplayConfig, film_px_per_cell: int = 3) -> Film:
    """A film whose perceived positions cover the display's cells, as seen from the eye.

    Perceived positions outside the display belong to no cell, so the film needs no blur margin.
    """
    if film_px_per_cell < 1:
        raise VcsimError(f"film pixels per cell must be >= 1 (got {film_px_per_cell})")
    eye = cfg.eye
    q = cfg.pinhole_pitch_mm / film_px_per_cell
    reach_x = max(abs(-cfg.width_mm / 2 - eye.offset_x_mm), abs(cfg.width_mm / 2 - eye.offset_x_mm))
    reach_y = max(abs(-cfg.height_mm / 2 - eye.offset_y_mm), abs(cfg.height_mm / 2 - eye.offset_y_mm))
    width, height = (2 * math.ceil(reach / q - 1e-9) for reach in (reach_x, reach_y))
    require_film_memory(width, height, film_px_per_cell)
    fov = 2 * math.degrees(math.atan(width * q / 2 / eye.distance_mm))
    if fov > MAX_FOV_DEG:
        raise VcsimError(f"the eye camera would need a {fov:.0f} deg field of view to see the display "
                         f"(limit {MAX_FOV_DEG:.0f}): move the eye back or towards the display axis")
    return Film(width, height, q, eye.offset_x_mm, eye.offset_y_mm, fov)


def check_film_sensor(source) -> None:
    """Refuse (one line) a photograph through the eye sensors of an eye they do not model: the
    ``schematic_eye`` sensor renders an eye looking straight at the display (its :class:`Gaze`
    not turned). ``source``: the :class:`~vcsim.hardware.Hardware` or its configuration."""
    hardware = build_hardware(source)
    if hardware.cfg.eye.model == "schematic" and hardware.eye.gaze.turned:
        raise VcsimError("the schematic_eye sensor renders an eye looking straight at the display, not a turned "
                         "one (eye.gaze_deg, eye.fixation_mm): render it by hole sampling (--estimator holes)")


def check_renderable(cfg: DisplayConfig) -> None:
    """Refuse what the scenes do not model, in one line."""
    if cfg.panel.subpixels == "rgb-stripes" and cfg.panel.fill_factor != 1.0:
        raise VcsimError("Mitsuba scenes model RGB stripes only with panel.fill_factor = 1 "
                         f"(got {cfg.panel.fill_factor})")


def fresnel_transmission(index: float) -> float:
    """Normal-incidence transmission of a slab in air, incoherent multiple reflections: (1-R)/(1+R).

    R = ((n-1)/(n+1))^2 per face. At the prototype's ray angles (< 5 deg) the angular change of R
    is below 1e-4, so the normal-incidence value is used for every ray.
    """
    reflectance = ((index - 1) / (index + 1)) ** 2
    return (1 - reflectance) / (1 + reflectance)


def exposure(cfg: DisplayConfig, conventional: bool = False) -> float:
    """Expected photograph brightness of a white pattern: the mask's open-area fraction x the
    panel's fill factor x the spacer's transmission (a conventional display: the fill factor)."""
    if conventional:
        return cfg.panel.fill_factor
    open_fraction = pinhole_area_mm2(cfg.mask) / cfg.pinhole_pitch_mm ** 2
    spacer = fresnel_transmission(cfg.spacer.index) if cfg.spacer.index > 1 else 1.0
    return open_fraction * cfg.panel.fill_factor * spacer


def panel_texture(cfg: DisplayConfig, pattern) -> np.ndarray:
    """The panel's RGB emission texture for a (grey or RGB) pattern: one texel per pixel, or for
    ``rgb-stripes`` three per pixel (R | G | B), each carrying 3x its channel and 0 in the others."""
    rgb = pattern if pattern.ndim == 3 else np.repeat(pattern[..., None], 3, axis=2)
    if cfg.panel.subpixels != "rgb-stripes":
        return rgb.astype(np.float32)
    h, w = rgb.shape[:2]
    texture = np.zeros((h, w, 3, 3), np.float32)                  # (row, pixel, stripe, channel)
    stripe = np.arange(3)
    texture[:, :, stripe, stripe] = 3.0 * rgb
    return texture.reshape(h, 3 * w, 3)


# ---- XML ------------------------------------------------------------------------------------

def _num(value: float) -> str:
    return repr(float(value))


def _rectangle(cx, cy, z, half_w, half_h, body: str) -> str:
    return (f'    <shape type="rectangle">\n'
            f'        <transform name="to_world"><scale x={quoteattr(_num(half_w))} y={quoteattr(_num(half_h))}/>'
            f'<translate x={quoteattr(_num(cx))} y={quoteattr(_num(cy))} z={quoteattr(_num(z))}/></transform>\n'
            f'        {body}\n    </shape>\n')


def _strips(n_x: int, n_y: int, pitch: float, opening: float, half_x: float, half_y: float, z: float,
            extent_x: float, extent_y: float) -> str:
    """Absorbing strips (coplanar, overlapping) at height z whose gaps are an n_x x n_y grid of
    opening x opening squares at ``pitch``, the grid centred, the sheet reaching +-extent."""
    parts = []
    for n, half, extent, other, horizontal in ((n_y, half_y, extent_y, extent_x, True),
                                               (n_x, half_x, extent_x, extent_y, False)):
        # opening j spans [c_j - o/2, c_j + o/2], c_j = -half + (j + 1/2) pitch; strips fill the rest
        lows = [-extent] + [-half + (j + 0.5) * pitch + opening / 2 for j in range(n)]
        highs = [-half + (j + 0.5) * pitch - opening / 2 for j in range(n)] + [extent]
        for lo, hi in zip(lows, highs):
            centre, half_len = (lo + hi) / 2, (hi - lo) / 2
            if horizontal:   # across the whole sheet in x, between opening rows in y
                parts.append(_rectangle(0.0, centre, z, other, half_len, '<ref id="black"/>'))
            else:
                parts.append(_rectangle(centre, 0.0, z, half_len, other, '<ref id="black"/>'))
    return "".join(parts)


def _border(cfg: DisplayConfig) -> str:
    """The mask sheet outside the pinhole grid: four absorbing rectangles around it."""
    W, H = cfg.width_mm / 2, cfg.height_mm / 2
    ex, ey = 2 * cfg.width_mm, 2 * cfg.height_mm
    return "".join(_rectangle(cx, cy, 0.0, hx, hy, '<ref id="black"/>') for cx, cy, hx, hy in (
        (0.0, (H + ey) / 2, ex, (ey - H) / 2), (0.0, -(H + ey) / 2, ex, (ey - H) / 2),
        ((W + ex) / 2, 0.0, (ex - W) / 2, H), (-(W + ex) / 2, 0.0, (ex - W) / 2, H)))


def round_mask_mesh(cfg: DisplayConfig):
    """(vertices (V, 3), triangles (T, 3)) of the printed mask with round pinholes at z = 0.

    Each pinhole cell is a k p square minus a regular POLYGON_SIDES-gon of the hole's area, tiled
    by one triangle per polygon edge (to the quadrant's cell corner) and one per cell side.
    """
    n, kp = POLYGON_SIDES, cfg.pinhole_pitch_mm
    r = cfg.mask.pinhole_size_mm / 2
    radius = r * math.sqrt(2 * math.pi / (n * math.sin(2 * math.pi / n)))     # area-matched
    angle = 2 * math.pi * np.arange(n) / n
    corners = kp / 2 * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)  # quadrants 0..3
    template = np.vstack([radius * np.stack([np.cos(angle), np.sin(angle)], 1), corners])
    m = n // 4
    k = np.arange(n)
    edges = np.stack([k, (k + 1) % n, n + k // m], 1)                         # polygon edge -> corner
    q = np.arange(4)
    sides = np.stack([n + (q - 1) % 4, m * q, n + q], 1)                      # side -> corners + vertex
    tri = np.vstack([edges, sides])
    cx = -cfg.width_mm / 2 + (np.arange(cfg.lightfield_width) + 0.5) * kp
    cy = cfg.height_mm / 2 - (np.arange(cfg.lightfield_height) + 0.5) * kp
    centres = np.stack(np.meshgrid(cx, cy), -1).reshape(-1, 2)
    xy = (centres[:, None, :] + template[None]).reshape(-1, 2)
    vertices = np.column_stack([xy, np.zeros(len(xy))]).astype(np.float32)
    triangles = (np.arange(len(centres))[:, None, None] * len(template) + tri[None]).reshape(-1, 3)
    return vertices, triangles.astype(np.int32)


def write_ply(path, vertices, triangles) -> None:
    """A binary little-endian PLY triangle mesh (what Mitsuba's ``ply`` shape reads)."""
    header = (f"ply\nformat binary_little_endian 1.0\n{KINDS['ply'][2]}\nelement vertex {len(vertices)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(triangles)}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.zeros(len(triangles), dtype=[("n", "u1"), ("v", "<i4", 3)])
    faces["n"], faces["v"] = 3, triangles
    with open(path, "wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(np.ascontiguousarray(vertices, "<f4").tobytes())
        handle.write(faces.tobytes())


def _mask(cfg: DisplayConfig, mesh: str) -> str:
    """The printed mask's XML: strips (square pinholes) or the round-pinhole mesh and a border."""
    if cfg.mask.pinhole_shape == "square":
        return (f'\n    <!-- printed mask: {cfg.lightfield_height + 1} + {cfg.lightfield_width + 1} '
                f'absorbing strips at z = 0 -->\n'
                + _strips(cfg.lightfield_width, cfg.lightfield_height, cfg.pinhole_pitch_mm,
                          cfg.mask.pinhole_size_mm, cfg.width_mm / 2, cfg.height_mm / 2, 0.0,
                          2 * cfg.width_mm, 2 * cfg.height_mm))
    return (f'\n    <!-- printed mask: round pinholes, one frame per pinhole around an area-matched '
            f'{POLYGON_SIDES}-gon (mesh {mesh}), and a border -->\n'
            f'    <shape type="ply">\n        <string name="filename" value={quoteattr(mesh)}/>\n'
            f'        <boolean name="face_normals" value="true"/>\n        <ref id="black"/>\n    </shape>\n'
            + _border(cfg))


SENSOR_PLUGINS = {"zernike": "zernike_eye", "schematic": "schematic_eye"}   # vcsim/render/sensors.py


def sensor_plugin(cfg: DisplayConfig) -> str | None:
    """The vcsim sensor plugin the scene's eye needs (None: Mitsuba's own ``thinlens``)."""
    return SENSOR_PLUGINS.get(cfg.eye.model)


def _plugin_note(cfg: DisplayConfig) -> str:
    plugin = sensor_plugin(cfg)
    if plugin is None:
        return ""
    return (f"\n     The eye is vcsim's Python sensor plugin `{plugin}` (vcsim/render/sensors.py): this scene loads "
            f"only after\n     `import vcsim.render` with a vectorised variant set (vcsim.render.use_variant); "
            f"the `mitsuba` command\n     alone cannot load Python plugins.")


def _lookat(eye) -> str:
    return (f'        <transform name="to_world"><lookat origin="{_num(eye.offset_x_mm)}, {_num(eye.offset_y_mm)}, '
            f'{_num(eye.distance_mm)}" target="{_num(eye.offset_x_mm)}, {_num(eye.offset_y_mm)}, 0" up="0, 1, 0"/>'
            f'</transform>\n')


def _film_xml(film: Film) -> str:
    return (f'        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>\n'
            f'        <film type="hdrfilm">\n'
            f'            <integer name="width" value="{film.width}"/>\n'
            f'            <integer name="height" value="{film.height}"/>\n'
            f'            <string name="pixel_format" value="rgb"/>\n'
            f'            <rfilter type="box"/>\n'
            f'        </film>\n    </sensor>\n')


def schematic_rows(model) -> list[dict]:
    """A :class:`vcsim.eyes.SchematicEye`'s surfaces as plain rows (what ``schematic_eye`` reads):
    its media as constant indices at its wavelength; planes and unlimited apertures left out."""
    indices = model.system.indices(model.wavelength_nm)
    rows = []
    for i, surface in enumerate(model.system.surfaces):
        row = {"name": surface.name}
        if math.isfinite(surface.radius_mm):
            row["radius_mm"] = float(surface.radius_mm)
        if surface.conic:
            row["conic"] = float(surface.conic)
        if surface.thickness_mm:
            row["thickness_mm"] = float(surface.thickness_mm)
        if i < len(model.system.surfaces) - 1:
            row["index"] = float(indices[i + 1])
        if surface.is_stop:
            row["is_stop"] = True
        if math.isfinite(surface.semi_diameter_mm):
            row["semi_diameter_mm"] = float(surface.semi_diameter_mm)
        rows.append(row)
    return rows


def sensor_xml(source, film: Film, eye_key: str | None = None) -> str:
    """The eye's ``<sensor>`` block (with its comment): Mitsuba's ``thinlens`` for the thin-lens eye,
    vcsim's ``zernike_eye`` / ``schematic_eye`` plugins (:mod:`vcsim.render.sensors`) for the others.
    All share ``film``'s geometry: square film pixels of ``film.pitch_mm`` on the display plane.
    ``eye_key``: the hardware's eye handed to the plugin in this process
    (:func:`vcsim.render.sensors.handed_eye`) instead of one built from the block's parameters."""
    hardware = build_hardware(source)
    cfg, model = hardware.cfg, hardware.eye
    eye = cfg.eye
    far = _num(10 * eye.distance_mm + 10 * cfg.spacer.gap_mm)
    where = f'film {film.width}x{film.height}, {film.pitch_mm:.6g} mm per pixel on the display plane'
    if eye.model == "thin-lens":
        return (f'    <!-- eye: thin lens, pupil {eye.pupil_mm} mm at {eye.distance_mm} mm, '
                f'focus {eye.focus_mm:.6g} mm; {where} -->\n'
                f'    <sensor type="thinlens">\n'
                f'        <float name="aperture_radius" value="{_num(eye.pupil_mm / 2)}"/>\n'
                f'        <float name="focus_distance" value="{_num(eye.focus_mm)}"/>\n'
                f'        <float name="fov" value="{_num(film.fov_x_deg)}"/>\n'
                f'        <string name="fov_axis" value="x"/>\n'
                f'        <float name="near_clip" value="1"/>\n'
                f'        <float name="far_clip" value="{far}"/>\n'
                + _lookat(eye) + _film_xml(film))
    plugin = sensor_plugin(cfg)
    handed = "" if eye_key is None else f'        <string name="eye_key" value="{eye_key}"/>\n'
    if eye.model == "zernike":
        table = model.field_table
        if table is None:
            coeffs = ", ".join(_num(c) for c in model.wavefront_um)
            wavefront = f"the OSA wavefront [{coeffs}] um"
            given = f'        <string name="zernike_um" value="{coeffs}"/>\n'
        else:                            # a measured table (its points need not surround the axis)
            wavefront = f"the OSA wavefront measured at {len(table.rows())} field points"
            given = f'        <string name="field_table" value={quoteattr(json.dumps(model.plate_rows()))}/>\n'
        return (f'    <!-- eye: Zernike, thin lens focused at {model.base_focus_mm:.6g} mm plus {wavefront}, '
                f'pupil {eye.pupil_mm} mm at {eye.distance_mm} mm; {where}.\n'
                f'         vcsim Python plugin: load after `import vcsim.render` (not with `mitsuba` alone) -->\n'
                f'    <sensor type="{plugin}">\n'
                f'        <float name="aperture_radius" value="{_num(eye.pupil_mm / 2)}"/>\n'
                f'        <float name="focus_distance" value="{_num(model.base_focus_mm)}"/>\n'
                f'        <float name="distance" value="{_num(eye.distance_mm)}"/>\n'
                + given +
                f'        <float name="fov" value="{_num(film.fov_x_deg)}"/>\n'
                f'        <float name="far_clip" value="{far}"/>\n'
                + handed + _lookat(eye) + _film_xml(film))
    rows = json.dumps(schematic_rows(model), separators=(", ", ": "))
    return (f'    <!-- eye: schematic ({getattr(model, "name", "schematic")}), traced through its surfaces at '
            f'{model.wavelength_nm:g} nm, power {model.power_d:.6g} D, focus {model.focus_mm:.6g} mm, '
            f'pupil {eye.pupil_mm} mm at {eye.distance_mm} mm; {where}.\n'
            f'         vcsim Python plugin: load after `import vcsim.render` (not with `mitsuba` alone) -->\n'
            f'    <sensor type="{plugin}">\n'
            f'        <float name="aperture_radius" value="{_num(eye.pupil_mm / 2)}"/>\n'
            f'        <float name="distance" value="{_num(eye.distance_mm)}"/>\n'
            f'        <float name="wavelength" value="{_num(model.wavelength_nm)}"/>\n'
            f'        <string name="surfaces" value={quoteattr(rows)}/>\n'
            f'        <float name="fov" value="{_num(film.fov_x_deg)}"/>\n'
            f'        <float name="far_clip" value="{far}"/>\n'
            + handed + _lookat(eye) + _film_xml(film))


def scene_xml(source, *, conventional: bool = False, film_px_per_cell: int = 3, pattern: str = "pattern.exr",
              spp: int = 64, mask_mesh: str = "mask.ply", eye_key: str | None = None) -> str:
    """Mitsuba 3 XML of the display (``conventional``: the panel at the mask plane, no mask) of
    ``source``, a :class:`~vcsim.hardware.Hardware` or its configuration.

    Round pinholes need the mesh of :func:`round_mask_mesh` at ``mask_mesh`` (relative to the
    XML file); :func:`write_scene` writes both. ``eye_key``: see :func:`sensor_xml`.
    """
    hardware = build_hardware(source)
    cfg = hardware.cfg
    check_renderable(cfg)
    film = film_for(cfg, film_px_per_cell)
    spacer = cfg.spacer.index > 1 and not conventional
    depth = SPACER_MAX_DEPTH if spacer else 1
    panel_z = 0.0 if conventional else -cfg.spacer.gap_mm
    what = ("a conventional display: the panel at the display plane, no mask" if conventional else
            f"{cfg.name or 'display'}: panel {cfg.panel.width_px}x{cfg.panel.height_px} at "
            f"{cfg.panel.pitch_mm} mm, {cfg.lightfield_width}x{cfg.lightfield_height} {cfg.mask.pinhole_shape} "
            f"pinholes of {cfg.mask.pinhole_size_mm} mm, gap {cfg.spacer.gap_mm} mm at n = {cfg.spacer.index}")
    integrator = ("path, max_depth 8, no Russian roulette: the acrylic slab's internal reflections"
                  if spacer else "path, max_depth 1: only the panel emits and it is seen directly")
    out = [f'<?xml version="1.0" encoding="utf-8"?>\n{KINDS["scene"][2]}\n<!-- vcsim scene: {what}. Units: mm.\n'
           f'     Generated by `vcsim scene` (see vcsim/render/scene.py for the model).{_plugin_note(cfg)} -->\n'
           f'<scene version="3.0.0">\n'
           f'    <default name="pattern" value={quoteattr(pattern)}/>\n'
           f'    <default name="spp" value="{int(spp)}"/>\n\n'
           f'    <!-- integrator: {integrator} -->\n'
           f'    <integrator type="path">\n        <integer name="max_depth" value="{depth}"/>\n'
           f'        <integer name="rr_depth" value="{depth + 1}"/>\n    </integrator>\n\n'
           + sensor_xml(hardware, film, eye_key) + '\n'
           + f'    <bsdf type="diffuse" id="black"><rgb name="reflectance" value="0"/></bsdf>\n\n'
           f'    <!-- panel: {cfg.width_mm:.6g} x {cfg.height_mm:.6g} mm at z = {panel_z:.6g} -->\n']
    texture = ('<emitter type="area"><texture type="bitmap" name="radiance">'
               '<string name="filename" value="$pattern"/><string name="filter_type" value="nearest"/>'
               '<string name="wrap_mode" value="clamp"/><boolean name="raw" value="true"/>'
               '<transform name="to_uv"><scale x="1" y="-1"/><translate x="0" y="1"/></transform>'
               '</texture></emitter>\n        <ref id="black"/>')
    out.append(_rectangle(0.0, 0.0, panel_z, cfg.width_mm / 2, cfg.height_mm / 2, texture))
    if cfg.panel.fill_factor < 1:
        emit = cfg.panel.pitch_mm * math.sqrt(cfg.panel.fill_factor)
        out.append(f'\n    <!-- black matrix: fill factor {cfg.panel.fill_factor:g}, emitting squares of '
                   f'{emit:.6g} mm, {BLACK_MATRIX_MM * 1000:g} um in front of the panel -->\n')
        out.append(_strips(cfg.panel.width_px, cfg.panel.height_px, cfg.panel.pitch_mm, emit, cfg.width_mm / 2,
                           cfg.height_mm / 2, panel_z + BLACK_MATRIX_MM, cfg.width_mm / 2, cfg.height_mm / 2))
    if not conventional:
        out.append(_mask(cfg, mask_mesh))
    if spacer:
        thickness = cfg.spacer.gap_mm - 2 * AIR_FILM_MM
        out.append(f'\n    <!-- acrylic spacer: n = {cfg.spacer.index}, {thickness:.6g} mm thick, '
                   f'{AIR_FILM_MM * 1000:g} um air films on both faces -->\n'
                   f'    <shape type="cube">\n'
                   f'        <transform name="to_world"><scale x="{_num(2 * cfg.width_mm)}" '
                   f'y="{_num(2 * cfg.height_mm)}" z="{_num(thickness / 2)}"/>'
                   f'<translate x="0" y="0" z="{_num(-cfg.spacer.gap_mm / 2)}"/></transform>\n'
                   f'        <bsdf type="dielectric"><float name="int_ior" value="{_num(cfg.spacer.index)}"/>'
                   f'<float name="ext_ior" value="1.0"/></bsdf>\n    </shape>\n')
    out.append("</scene>\n")
    return "".join(out)


def write_scene(path: Path, source, *, pattern=None, conventional: bool = False, film_px_per_cell: int = 3,
                spp: int = 64, texture_name: str = "pattern.exr", eye_key: str | None = None) -> list[Path]:
    """Write the scene XML of ``source`` (a :class:`~vcsim.hardware.Hardware` or its configuration)
    and what it needs beside it: the round-pinhole mask mesh, and the panel texture of ``pattern``
    (when given) as ``texture_name``. Returns the files written."""
    from vcsim.images.io import write_exr
    hardware = build_hardware(source)
    cfg = hardware.cfg
    path = Path(path)
    files = [file for file, _ in scene_outputs(path, cfg, with_texture=pattern is not None,
                                               conventional=conventional, texture_name=texture_name)]
    mesh = path.with_suffix(".mask.ply")
    path.write_text(scene_xml(hardware, conventional=conventional, film_px_per_cell=film_px_per_cell,
                              pattern=texture_name, spp=spp, mask_mesh=mesh.name, eye_key=eye_key))
    if mesh in files:
        write_ply(mesh, *round_mask_mesh(cfg))
    if pattern is not None:
        write_exr(path.parent / texture_name, panel_texture(cfg, pattern))
    return files


def scene_outputs(path, cfg: DisplayConfig, *, with_texture: bool = False, conventional: bool = False,
                  texture_name: str = "pattern.exr") -> list[tuple[Path, str]]:
    """The files :func:`write_scene` writes for ``path``, each with its kind
    (:data:`vcsim.util.outputs.KINDS`): the XML, the round-pinhole mask mesh (round pinholes only) and
    the panel texture (when a pattern is given)."""
    path = Path(path)
    files = [(path, "scene")]
    if cfg.mask.pinhole_shape != "square" and not conventional:
        files.append((path.with_suffix(".mask.ply"), "ply"))
    if with_texture:
        files.append((path.parent / texture_name, "exr"))
    return files


@contextlib.contextmanager
def loaded_scene(mi, source, pattern, *, conventional: bool = False, film_px_per_cell: int = 3):
    """Yield the Mitsuba scene of ``source``'s hardware showing ``pattern`` (panel-sized, linear;
    grey or RGB), written with its texture (and mask mesh) into a temporary folder. Its eye
    sensor is handed the hardware's own eye (:func:`vcsim.render.sensors.handed_eye`)."""
    from vcsim.render.sensors import handed_eye
    hardware = build_hardware(source)
    cfg = hardware.cfg
    plugin = sensor_plugin(cfg)
    if plugin is not None and mi.variant().startswith("scalar"):
        raise VcsimError(f"the {cfg.eye.model} eye is rendered by vcsim's vectorised sensor plugin {plugin}: "
                         "use a vectorised Mitsuba variant (llvm_ad_rgb or cuda_ad_rgb), not scalar_rgb")
    with tempfile.TemporaryDirectory(prefix="vcsim-scene-") as tmp, handed_eye(hardware.eye) as key:
        xml = Path(tmp) / "scene.xml"
        write_scene(xml, hardware, pattern=pattern, conventional=conventional, film_px_per_cell=film_px_per_cell,
                    eye_key=key)
        yield mi.load_file(str(xml))


# ---- the checked-in scenes ------------------------------------------------------------------

CHECKED_IN_SCENES = {"ipod-touch4": ("ipod-touch4", []),
                     "ipod-touch4-acrylic": ("ipod-touch4", ["spacer.index=1.49"]),
                     "tablet-300ppi": ("tablet-300ppi", [])}
DEFAULT_TARGET = "camera"


def checked_in_config(name: str) -> DisplayConfig:
    """The config of checked-in scene ``name`` (a key of :data:`CHECKED_IN_SCENES`)."""
    from vcsim.config import load_config
    preset, overrides = CHECKED_IN_SCENES[name]
    return load_config(preset, overrides)


def default_texture(cfg: DisplayConfig) -> np.ndarray:
    """A checked-in scene's default panel texture: the uncorrected :data:`DEFAULT_TARGET`.

    Without subpixels it is one texel per pinhole (grey): the panel's nearest-neighbour bitmap
    spreads each over its pinhole's k x k pixels, which is exactly the uncorrected pattern, in a
    k^2-times smaller file. With RGB stripes, the full panel texture of the uncorrected pattern.
    """
    from vcsim.images.patterns import uncorrected_pattern
    from vcsim.images.targets import make_target
    target = make_target(DEFAULT_TARGET, cfg.lightfield_width, cfg.lightfield_height)
    if cfg.panel.subpixels == "none":
        return target.astype(np.float32)
    return panel_texture(cfg, uncorrected_pattern(target, cfg.mask.pixels_per_pinhole))


def write_checked_in_scenes(folder) -> list[Path]:
    """(Re-)write the checked-in scenes into ``folder``: ``NAME.xml``, whose ``$pattern`` defaults to
    ``NAME.pattern.exr``, and that texture (:func:`default_texture`). Returns the files written."""
    from vcsim.images.io import write_exr
    folder = Path(folder)
    written = []
    for name in CHECKED_IN_SCENES:
        cfg = checked_in_config(name)
        texture = f"{name}.pattern.exr"
        written += write_scene(folder / f"{name}.xml", cfg, texture_name=texture)
        written.append(write_exr(folder / texture, default_texture(cfg)))
    return written
