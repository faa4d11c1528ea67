"""Bad input, table-driven: every case is one line on stderr, exit 2, its reason, and nothing changed.

Each row is a command line and a phrase its message must contain -- the reason it is refused, so
a command that refused everything, or for the wrong reason, fails. Rows run in a scratch folder
holding a few files (patterns of the right and of the wrong size, a NaN pattern, a binary "TOML",
the user's own EXR, PNG, XML and TOML files, vcsim's earlier output and copies of it the user
changed, a reference folder, ...). The test snapshots the folder before and after (every file's
bytes), so a refused command that wrote, moved or deleted anything fails.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.config import load_config
from vcsim.images.io import write_exr
from vcsim.solvers.backends import backend_problem

SMALL = ["--set", "panel.width_px=100", "--set", "panel.height_px=80"]   # 20 x 16 pinholes
IPOD = ["ipod-touch4"]
HUGE_PANEL = ["--set", "panel.width_px=1000000", "--set", "panel.height_px=1000000"]

IPOD_SCHEMATIC = [*IPOD, "--set", "eye.model=schematic"]
ZERNIKE = ["--set", "eye.model=zernike"]
CASES = {   # name: (command line, a phrase its one-line message must contain: the reason)
    # ---- configs and overrides (info is the cheapest command that loads one) ----
    "unknown preset": (["info", "ipod-touch5"], "unknown preset or missing config file 'ipod-touch5'"),
    "missing config file": (["info", "missing.toml"], "config file not found: missing.toml"),
    "binary toml": (["info", "binary.toml"], "not a text file"),
    "folder as config": (["info", "adir"], "adir is a folder"),
    "invalid toml": (["info", "broken.toml"], "not valid TOML"),
    "negative pitch": (["info", *IPOD, "--set", "panel.pitch_mm=-1"], "panel.pitch_mm must be > 0"),
    "pinhole below a micron": (["info", *IPOD, "--set", "mask.pinhole_size_mm=1e-170"],
                               "mask.pinhole_size_mm = 1e-170 mm is below a micron"),
    "pitch below a micron": (["info", *IPOD, "--set", "panel.pitch_mm=1e-300"], "panel.pitch_mm = 1e-300 mm is below"),
    "zero eye distance": (["info", *IPOD, "--set", "eye.distance_mm=0"], "eye.distance_mm must be > 0"),
    "eye distance below a micron": (["info", *IPOD, "--set", "eye.distance_mm=1e-7"], "below a micron"),
    "index below 1": (["info", *IPOD, "--set", "spacer.index=0.5"], "spacer.index must be >= 1"),
    "index of no solid": (["info", *IPOD, "--set", "spacer.index=1e9"], "not a transparent solid's"),
    "focus and prescription": (["info", *IPOD, "--set", "eye.focus_mm=450", "--set", "eye.prescription_d=1"],
                               "not focus_mm and prescription_d"),
    "prescription and focus": (["info", *IPOD, "--set", "eye.prescription_d=1", "--set", "eye.focus_mm=450"],
                               "not focus_mm and prescription_d"),
    "unknown section": (["info", *IPOD, "--set", "nosuch.key=1"], "unknown config section 'nosuch'"),
    "unknown key": (["info", *IPOD, "--set", "panel.colour=1"], "unknown key panel.colour"),
    "override without =": (["info", *IPOD, "--set", "panel.pitch_mm"], "an override is SECTION.KEY=VALUE"),
    "panel not a multiple of k": (["info", *IPOD, "--set", "panel.width_px=961"], "not a multiple of"),
    "fractional pixel count": (["info", *IPOD, "--set", "panel.width_px=960.5"],
                               "panel.width_px must be a whole number (got 960.5)"),
    "nan pupil": (["info", *IPOD, "--set", "eye.pupil_mm=nan"], "eye.pupil_mm must be finite"),
    "string pupil": (["info", *IPOD, "--set", 'eye.pupil_mm="six"'], "eye.pupil_mm must be a number"),
    "list pupil": (["info", *IPOD, "--set", "eye.pupil_mm=[6, 7]"], "not a list"),
    "fill factor above 1": (["info", *IPOD, "--set", "panel.fill_factor=1.5"], "panel.fill_factor must be in (0, 1]"),
    "prescription beyond infinity": (["info", *IPOD, "--set", "eye.prescription_d=10"], "beyond infinity"),
    "unknown pinhole shape": (["info", *IPOD, "--set", "mask.pinhole_shape=hex"], "mask.pinhole_shape must be one of"),
    "pinhole larger than its pitch": (["info", *IPOD, "--set", "mask.pinhole_size_mm=0.5"],
                                      "larger than the pinhole pitch"),
    # ---- NaN, infinity and no upper bound where a number must be physical (every command) ----
    "nan whole number": (["info", *IPOD, "--set", "panel.width_px=nan"],
                         "panel.width_px must be a whole number (got nan)"),
    "infinite whole number": (["solve", *IPOD, "camera", "--out", "o.exr", "--set", "mask.pixels_per_pinhole=inf"],
                              "mask.pixels_per_pinhole must be a whole number (got inf)"),
    "nan whole number from a file, info": (["info", "nan-width.toml"],
                                           "panel.width_px must be a whole number (got nan)"),
    "nan whole number from a file, solve": (["solve", "nan-width.toml", "camera", "--out", "o.exr"], "(got nan)"),
    "nan whole number from a file, validate": (["validate", "nan-width.toml", "--out", "v"], "(got nan)"),
    "nan whole number from a file, figure": (["figure", "tradeoff", "--config", "nan-width.toml", "--out", "f"],
                                             "(got nan)"),
    "nan whole number from a file, bench": (["bench", "operator", "nan-width.toml"], "(got nan)"),
    "nan whole number from a file, scene": (["scene", "nan-width.toml", "-o", "s.xml"], "(got nan)"),
    "fill factor of no emitter": (["info", *IPOD, "--set", "panel.fill_factor=1e-300"],
                                  "makes the emitting square 7.8e-152 mm wide, below a micron"),
    "pitch of no pixel": (["info", *IPOD, "--set", "panel.pitch_mm=1e308"], "panel.pitch_mm = 1e+308 mm is beyond"),
    "display at infinity": (["info", *IPOD, "--set", "eye.distance_mm=1e300"], "a display beyond 1 km"),
    "gap of a metre": (["info", *IPOD, "--set", "spacer.gap_mm=5000"], "spacer.gap_mm = 5000 mm is beyond"),
    "eye a kilometre off the display": (["info", *IPOD, "--set", "eye.offset_x_mm=1e7"], "eye.offset_x_mm = 1e+07"),
    "display of a hundred metres": (["info", *IPOD, "--set", "panel.pitch_mm=99", "--set", "panel.width_px=5000"],
                                    "no display is that large"),
    "eye a micron from the display": (["info", *IPOD, "--set", "eye.distance_mm=0.001"],
                                      "no display is nearer than 10 mm"),
    "focus a micron from the eye": (["info", *IPOD, "--set", "eye.focus_mm=0.001"], "out of focus, beyond +-50 D"),
    "newline in an override": (["info", *IPOD, "--set", "eye.pupil_mm=6\npanel.pitch_mm=1"], "holds a newline"),
    "tab in an override": (["info", *IPOD, "--set", "eye.pupil_mm=6\t"], "control character"),
    "a table as the name": (["info", "table-name.toml"], "the config's name must be a string"),
    "red and blue swapped": (["info", *IPOD, "--set", "panel.primaries_nm=[465, 550, 610]"],
                             "the longest wavelength first"),
    "wavelength just past the visible": (["info", *IPOD, "--set", "eye.wavelength_nm=780.0001"],
                                         "eye.wavelength_nm = 780.0001 is outside"),
    # ---- eye models (vcsim eye / psf) ----
    "unknown eye model": (["eye", *IPOD, "--set", "eye.model=magic"], "eye.model must be one of"),
    "unknown optics model": (["info", *IPOD, "--set", "optics.diffraction=fresnel"],
                             "optics.diffraction must be one of"),
    "unknown optics key": (["info", *IPOD, "--set", "optics.coherence=1"], "unknown key optics.coherence"),
    "optics model not a string": (["info", *IPOD, "--set", "optics.diffraction=1"], "must be a string"),
    "wave optics, round holes": (["info", *IPOD, "--set", "optics.diffraction=wave", "--set",
                                  "mask.pinhole_shape=circle"], "needs square pinholes"),
    "wave optics, hole of a few wavelengths": (["solve", *IPOD, "camera", "--out", "o.exr", "--set",
                                                "optics.diffraction=wave", "--set", "mask.pinhole_size_mm=0.0015"],
                                               "2.7 wavelengths"),
    "wave optics, wavelength outside the visible": (["solve", *IPOD, "camera", "--out", "o.exr", "--set",
                                                     "optics.diffraction=wave", "--set", "eye.wavelength_nm=900"],
                                                    "outside the visible"),
    "wave optics, hole below a wavelength": (["info", *IPOD, "--set", "optics.diffraction=wave", "--set",
                                              "mask.pinhole_size_mm=0.0004"], "smaller than a wavelength"),
    "nan zernike coefficient": (["eye", *IPOD, *ZERNIKE, "--set", "eye.zernike_um=[0, nan]"],
                                "eye.zernike_um[1] must be finite"),
    "infinite zernike coefficient": (["eye", *IPOD, *ZERNIKE, "--set", "eye.zernike_um=[0, inf]"],
                                     "eye.zernike_um[1] must be finite"),
    "more than 66 zernike terms": (["eye", *IPOD, *ZERNIKE, "--set",
                                    "eye.zernike_um=[" + ", ".join(["0.01"] * 67) + "]"], "at most 66"),
    "a number where a list is expected": (["eye", *IPOD, *ZERNIKE, "--set", "eye.zernike_um=0.2"],
                                          "must be a list of numbers"),
    "zernike terms on a thin lens": (["eye", *IPOD, "--set", "eye.zernike_um=[0, 0, 0, 0, 0.2]"],
                                     "applies to the zernike model"),
    "defocus of a tenth of a millimetre": (["eye", *IPOD, *ZERNIKE, "--set", "eye.zernike_um=[0, 0, 0, 0, 1e308]"],
                                           "eye.zernike_um[4] = 1e+308 um is beyond"),
    "psf of an infinite wavefront": (["psf", *IPOD, *ZERNIKE, "--set", "eye.zernike_um=[0, 0, 0, 0, 0, 0, 0, 1e300]"],
                                     "eye.zernike_um[7] = 1e+300 um is beyond"),
    "defocus beyond any eye": (["eye", *IPOD, *ZERNIKE, "--set", "eye.pupil_mm=1", "--set",
                                "eye.zernike_um=[0, 0, 0, 0, 50]"], "a refraction M = -1386 D"),
    "cylinder of a billion dioptres": (["eye", *IPOD, *ZERNIKE, "--set", "eye.cylinder_d=-1e9", "--set",
                                        "eye.axis_deg=10"], "eye.cylinder_d = -1e+09 D is beyond +-50 D"),
    "cylinder without axis": (["eye", *IPOD, *ZERNIKE, "--set", "eye.cylinder_d=-1"], "needs eye.axis_deg"),
    "axis beyond 180": (["eye", *IPOD, *ZERNIKE, "--set", "eye.cylinder_d=-1", "--set", "eye.axis_deg=270"],
                        "eye.axis_deg must be in 0-180"),
    "negative accommodation": (["eye", *IPOD_SCHEMATIC, "--set", "eye.accommodation_d=-1"], "within 0-10 D"),
    "accommodation beyond the lens": (["eye", *IPOD_SCHEMATIC, "--set", "eye.accommodation_d=15"], "within 0-10 D"),
    "focus nearer than accommodation allows": (["eye", *IPOD_SCHEMATIC, "--set", "eye.focus_mm=50"],
                                               "cannot focus at 50 mm"),
    "focus and accommodation": (["eye", *IPOD_SCHEMATIC, "--set", "eye.focus_mm=450", "--set",
                                 "eye.accommodation_d=1"], "not accommodation_d and focus_mm"),
    "accommodation on a thin lens": (["eye", *IPOD, "--set", "eye.accommodation_d=1"],
                                     "applies to the schematic model"),
    "surface table that misses a surface": (["eye", "tiny-lens.toml"], "axial ray bundle of a 6 mm pupil misses"),
    "surface table with total internal reflection": (["eye", "tir-lens.toml"], "totally internally reflected"),
    "surface table with an unknown key": (["eye", "odd-lens.toml"], "unknown key 'colour'"),
    "surface table without a stop": (["eye", "stopless-lens.toml"], "exactly one row with is_stop = true"),
    # ---- the eye across the field, and turned ----
    "field angle beyond 60 deg": (["eye", *IPOD_SCHEMATIC, "--field-deg", "70", "0"],
                                  "--field-deg x = 70 is beyond +-60"),
    "field angle nan": (["eye", *IPOD, "--field-deg", "0", "nan"], "--field-deg y = nan is beyond"),
    "field angle missing": (["eye", *IPOD, "--field-deg", "3"], "--field-deg: expected 2 arguments"),
    "field model on a thin lens": (["eye", *IPOD, "--set", 'eye.field="traced"'],
                                   "eye.field applies to a schematic eye, not 'thin-lens'"),
    "unknown field model": (["eye", *IPOD_SCHEMATIC, "--set", 'eye.field="exact"'],
                            "eye.field of a schematic eye must be one of 'traced', 'on-axis' (got 'exact'"),
    "gaze on a Zernike eye": (["eye", *IPOD, *ZERNIKE, "--set", "eye.gaze_deg=[5, 0]"],
                              "eye.gaze_deg applies to a schematic eye, not 'zernike'"),
    "gaze and fixation": (["eye", *IPOD_SCHEMATIC, "--set", "eye.gaze_deg=[5, 0]", "--set", "eye.fixation_mm=[3, 0]"],
                          "give eye.gaze_deg or eye.fixation_mm, not both"),
    "gaze of one angle": (["eye", *IPOD_SCHEMATIC, "--set", "eye.gaze_deg=[5]"], "eye.gaze_deg takes two numbers"),
    "gaze of three angles": (["eye", *IPOD_SCHEMATIC, "--set", "eye.gaze_deg=[5, 0, 1]"], "at most 2"),
    "gaze beyond 45 deg": (["eye", *IPOD_SCHEMATIC, "--set", "eye.gaze_deg=[50, 0]"], "gaze x must be within +-45 deg"),
    "gaze nan": (["eye", *IPOD_SCHEMATIC, "--set", "eye.gaze_deg=[nan, 0]"], "eye.gaze_deg[0] must be finite"),
    "rotation centre in front of the cornea": (["eye", *IPOD_SCHEMATIC, "--set", "eye.rotation_centre_mm=-2"],
                                               "rotation_centre_mm must be between 0 and 100 mm"),
    "turned eye reduced on axis": (["eye", *IPOD_SCHEMATIC, "--set", "eye.gaze_deg=[5, 0]", "--set",
                                    'eye.field="on-axis"'], "a turned eye (eye.gaze_deg, eye.fixation_mm) has no"),
    "scene of a turned eye": (["scene", *IPOD_SCHEMATIC, "--set", "eye.fixation_mm=[10, 0]", "-o", "s.xml"],
                              "renders an eye looking straight at the display, not a turned one"),
    "film validate of a turned eye": (["validate", *IPOD_SCHEMATIC, "--set", "eye.gaze_deg=[0, 4]", "--estimator",
                                       "film", "--out", "v"], "render it by hole sampling (--estimator holes)"),
    "measured field table empty": (["eye", "field-empty.toml"], "eye.field is an empty table"),
    "measured field duplicate point": (["eye", "field-duplicate.toml"], "are the same field point (12, 12) deg"),
    "measured field nan angle": (["eye", "field-nan.toml"], "eye.field[4].x_deg must be finite (got nan)"),
    "measured field infinite coefficient": (["eye", "field-nonfinite-coefficient.toml"],
                                            "eye.field[4].zernike_um[1] must be finite"),
    "measured field mismatched lengths": (["eye", "field-lengths.toml"],
                                          "eye.field[4].zernike_um has 6 coefficients, eye.field[0] has 5"),
    "measured field smaller than the display": (["info", "field-small.toml"],
                                                "corner at (-8.52, -5.7) deg lies 6.14 deg outside the eye.field"),
    "measured field on one line": (["eye", "field-line.toml"], "points lie on one line"),
    "measured field point beyond 60 deg": (["eye", "field-far.toml"], "eye.field[4].x_deg = 70 is beyond +-60 deg"),
    "measured field beside zernike_um": (["eye", "field-and-zernike.toml"],
                                         "give eye.zernike_um or an [[eye.field]] table, not both"),
    "measured field on a schematic eye": (["eye", "field-schematic.toml"],
                                          "a table of measured field points belongs to a Zernike eye"),
    "measured field with an unknown key": (["eye", "field-odd-key.toml"], "eye.field[4] has an unknown key 'weight'"),
    "measured field of a mode name": (["eye", *IPOD, *ZERNIKE, "--set", 'eye.field="traced"'],
                                      "eye.field of a Zernike eye is a table of measured field points"),
    "measured field beyond the table": (["eye", "field-ok.toml", "--field-deg", "13", "0"],
                                        "the field point at (13, 0) deg lies 1 deg outside"),
    "measured field with the wave model": (["info", "field-ok.toml", "--set", "optics.diffraction=wave"],
                                           "not modelled for a Zernike eye measured across the field"),
    "wave model with a traced eye": (["info", *IPOD_SCHEMATIC, "--set", "optics.diffraction=wave"],
                                     "not modelled for a schematic eye traced across the field"),
    "surface table with a material on the image row": (["eye", "image-glass-lens.toml"],
                                                        "is the image surface: a material or index after it"),
    "wavelength outside the visible": (["eye", *IPOD, "--set", "eye.wavelength_nm=1000"], "outside the visible"),
    "eye at a wavelength outside the visible": (["eye", *IPOD, "--wavelength-nm", "300"],
                                                "a wavelength must be in 380-780 nm"),
    "eye just past the visible": (["eye", *IPOD, "--wavelength-nm", "780.0001"], "got 780.0001"),
    "primary outside the visible": (["eye", *IPOD, "--set", "panel.primaries_nm=[610, 550, 200]"],
                                    "holds 200, outside the visible"),
    "two primaries": (["eye", *IPOD, "--set", "panel.primaries_nm=[610, 550]"], "needs 3 wavelengths"),
    "chromatic not a boolean": (["eye", *IPOD, "--set", "eye.chromatic=3"], "must be true or false"),
    "psf into the current folder": (["psf", *IPOD, "--out", "."], "it is the current directory"),
    "psf into a user folder": (["psf", *IPOD, "--out", "userfiles", "--force"], "was not written by vcsim"),
    # ---- forward: inputs and outputs ----
    "missing pattern": (["forward", *IPOD, "missing.exr", "--out", "o.exr"], "image file not found: missing.exr"),
    "pattern of the wrong size": (["forward", *IPOD, "small.exr", "--out", "o.exr"],
                                  "is 100x80 but the panel is 960x640"),
    "photograph loop through acrylic": (["solve", *IPOD, *SMALL, "camera", "--method", "photograph", "--set",
                                         "spacer.index=1.49", "--out", "p.exr"], "spacer.index = 1.49 (its internal"),
    "photograph loop with a zero budget": (["solve", *IPOD, *SMALL, "camera", "--method", "photograph", "--budget", "0",
                                            "--out", "p.exr"], "--budget must be a number of seconds > 0 (got 0)"),
    "photograph loop with a negative budget": (["solve", *IPOD, *SMALL, "camera", "--method", "photograph", "--budget",
                                                "-5", "--out", "p.exr"], "--budget must be a number of seconds > 0"),
    "photograph loop from a pattern of the wrong size": (["solve", *IPOD, "camera", "--method", "photograph",
                                                          "--init", "small.exr", "--out", "p.exr"],
                                                         "pattern small.exr is 100x80 but the panel is 960x640"),
    "photograph loop from a pattern above 1": (["solve", *IPOD, "camera", "--method", "photograph", "--init",
                                                "bright.exr", "--out", "p.exr"], "has values outside [0, 1]"),
    "photograph loop from a nan pattern": (["solve", *IPOD, "camera", "--method", "photograph", "--init", "nan.exr",
                                            "--out", "p.exr"], "contains NaN"),
    "photograph loop of a chromatic eye": (["solve", *IPOD, *SMALL, "camera", "--method", "photograph", "--set",
                                            "eye.chromatic=true", "--out", "p.exr"], "optimises one grey channel"),
    "render by an unknown estimator": (["render", *IPOD, "pattern.exr", "-o", "r.exr", "--estimator", "rays"],
                                       "invalid choice: 'rays'"),
    "render by hole sampling with no rays": (["render", *IPOD, "pattern.exr", "-o", "r.exr", "--estimator", "holes",
                                              "--samples", "0"], "--samples/--spp: expected a whole number >= 1"),
    "init with another method": (["solve", *IPOD, "camera", "--init", "pattern.exr", "--out", "p.exr"],
                                 "--init applies to --method photograph, not fast"),
    "budget with another method": (["solve", *IPOD, "camera", "--budget", "10", "--out", "p.exr"],
                                   "--budget applies to --method photograph, not fast"),
    "nan pattern": (["forward", *IPOD, "nan.exr", "--out", "o.exr"], "contains NaN"),
    "pattern above 1": (["forward", *IPOD, "bright.exr", "--out", "o.exr"], "has values outside [0, 1]"),
    "unsupported image type": (["forward", *IPOD, "pattern.tiff", "--out", "o.exr"], "unsupported image type '.tiff'"),
    "corrupt exr": (["forward", *IPOD, "corrupt.exr", "--out", "o.exr"], "cannot read image"),
    "output exists": (["forward", *IPOD, "pattern.exr", "--out", "existing.exr"], "existing.exr exists (use --force"),
    "output is the input": (["forward", *IPOD, "pattern.exr", "--out", "pattern.exr", "--force"], "also an input"),
    "output is a link to the input": (["forward", *IPOD, "pattern.exr", "--out", "link.exr", "--force"],
                                      "also an input"),
    "two outputs on one path": (["solve", *IPOD, "camera", "--out", "o.exr", "--perceived", "o.exr"],
                                "two outputs of one command on the same path"),
    "output is a folder": (["forward", *IPOD, "pattern.exr", "--out", "adir.exr", "--force"], "is a folder"),
    "output parent missing": (["forward", *IPOD, "pattern.exr", "--out", "nodir/o.exr"], "folder nodir does not exist"),
    "output parent not writable": (["forward", *IPOD, "pattern.exr", "--out", "/proc/vcsim-o.exr"], "not writable"),
    "output ends in a slash": (["forward", *IPOD, "pattern.exr", "--out", "newdir/"], "ends in '/'"),
    "output of the wrong kind": (["forward", *IPOD, "pattern.exr", "--out", "mine.txt", "--force"],
                                 "give it the .exr suffix"),
    "force onto a user's exr": (["forward", *IPOD, "pattern.exr", "--out", "their.exr", "--force"],
                                "their.exr was not written by vcsim as an EXR image"),
    "force onto a user's png": (["forward", *IPOD, "pattern.exr", "--out", "o.exr", "--png", "their.png", "--force"],
                                "their.png was not written by vcsim as a PNG image"),
    "force onto the command's own config": (["forward", "cfg.exr", "small.exr", "--out", "cfg.exr", "--force"],
                                            "also an input"),
    "config as an exr output": (["forward", "small.toml", "small.exr", "--out", "small.toml", "--force"],
                                "give it the .exr suffix"),
    "output into the references": (["forward", *IPOD, "pattern.exr", "--out", "refs/ipod-crop-air/reference.exr",
                                    "--force"], "lies in the regression references"),
    # ---- solve ----
    "unknown target": (["solve", *IPOD, "nosuch", "--out", "o.exr"], "neither a built-in target"),
    "folder as target": (["solve", *IPOD, "adir", "--out", "o.exr"], "adir is a folder, not an image file"),
    "negative bias": (["solve", *IPOD, "camera", "--out", "o.exr", "--bias", "-1"], "the bias must be"),
    "nan bias": (["solve", *IPOD, "camera", "--out", "o.exr", "--bias", "nan"], "expected a finite number"),
    "unknown method": (["solve", *IPOD, "camera", "--out", "o.exr", "--method", "magic"], "invalid choice: 'magic'"),
    "zero layers": (["solve", *IPOD, "camera", "--out", "o.exr", "--method", "multilayer", "--layers", "0"],
                    "--layers: expected a whole number >= 1"),
    "negative light for fast": (["solve", *IPOD, "camera", "--out", "o.exr", "--negative-light"],
                                "negative light applies to"),
    "bias for wiener": (["solve", *IPOD, "camera", "--out", "o.exr", "--method", "wiener", "--bias", "0.2"],
                        "a bias applies to light-field prefiltering"),
    "zero iterations": (["solve", *IPOD, "camera", "--out", "o.exr", "--method", "richardson-lucy",
                         "--iterations", "0"], "--iterations: expected a whole number >= 1"),
    "target of the wrong size": (["solve", *IPOD, "target.png", "--out", "o.exr"], "is 10x10 but the light field"),
    "eye that sees nothing": (["solve", *IPOD, "camera", "--out", "o.exr", "--set", "eye.offset_x_mm=10000"],
                              "the eye sees none of the display"),
    "interior too small to judge": (["solve", *IPOD, "camera", "--out", "o.exr", "--set", "panel.width_px=60",
                                     "--set", "panel.height_px=60"], "too small to judge"),
    "huge pupil": (["solve", *IPOD, "camera", "--out", "o.exr", "--set", "eye.pupil_mm=500"],
                   "eye.pupil_mm = 500 mm is beyond 100 mm"),
    "eye at the mask": (["solve", *IPOD, "camera", "--out", "o.exr", "--set", "eye.distance_mm=0.01"],
                        "no display is nearer than 10 mm"),
    "huge panel": (["solve", *IPOD, "camera", "--out", "o.exr", *HUGE_PANEL], "target image needs about"),
    "projection beyond memory": (["solve", *IPOD, "camera", "--out", "o.exr", "--set", "eye.pupil_mm=90", "--set",
                                  "panel.width_px=9600", "--set", "panel.height_px=6400"],
                                 "the projection matrix (at least"),
    "wave projection of a coma eye beyond memory": (["solve", *IPOD, "camera", "--out", "o.exr", *ZERNIKE, "--set",
                                                     "eye.zernike_um=[0,0,0,0,0,0,0,0.3]", "--set", "eye.pupil_mm=12",
                                                     "--set", "optics.diffraction=wave", "--set",
                                                     "panel.width_px=200000", "--set", "panel.height_px=10"],
                                                    "panel pixels x 15 cells reached per pinhole, e.g. from a 12 mm"),
    "solve output parent not writable": (["solve", *IPOD, "camera", "--out", "/proc/vcsim-o.exr"], "not writable"),
    "force onto a user's perceived exr": (["solve", *IPOD, "camera", "--out", "o.exr", "--perceived", "their.exr",
                                           "--force"], "their.exr was not written by vcsim"),
    # ---- demo: output folders ----
    "demo into the current folder": (["demo", "--out", ".", "--force"], "it is the current directory"),
    "demo into the parent folder": (["demo", "--out", "..", "--force"], "it is the current directory or contains it"),
    "demo into a user folder": (["demo", "--out", "userfiles", "--force"], "was not written by vcsim"),
    "demo into a vcsim folder with a user file": (["demo", "--out", "tampered", "--force"],
                                                  "holds files vcsim did not write or that changed since (notes.txt)"),
    "demo into a vcsim folder with a user's empty sub-folder": (["demo", "--out", "with-subfolder", "--force"],
                                                                "did not write or that changed since (mine)"),
    "demo into a vcsim folder with a changed file": (["demo", "--out", "edited", "--force"],
                                                     "changed since (metrics.json)"),
    "demo into a missing parent": (["demo", "--out", "missing/sub"], "folder missing does not exist"),
    "demo over its own output without force": (["demo", "--out", "earlier"], "exists (use --force"),
    "demo into the references": (["demo", "--out", "refs", "--force"], "it holds regression references"),
    "demo onto a file": (["demo", "--out", "existing.exr", "--force"], "exists and is not a folder"),
    "demo of an unknown target": (["demo", "--target", "nosuch", "--out", "d"], "unknown built-in target 'nosuch'"),
    "demo over a folder holding its config": (["demo", "earlier-config/small.toml", "--out", "earlier-config",
                                               "--force"], "lies in the output folder"),
    # ---- scene / render ----
    "scene negative spp": (["scene", *IPOD, "-o", "s.xml", "--spp", "-5"], "--spp: expected a whole number >= 1"),
    "scene zero spp": (["scene", *IPOD, "-o", "s.xml", "--spp", "0"], "--spp: expected a whole number >= 1"),
    "scene zero film pixels": (["scene", *IPOD, "-o", "s.xml", "--film-px-per-cell", "0"], "--film-px-per-cell"),
    "scene texture of the wrong size": (["scene", *IPOD, "-o", "adir/s.xml", "--texture-from", "small.exr"],
                                        "is 100x80 but the panel is 960x640"),
    "scene onto a user's xml": (["scene", *IPOD, "-o", "mine.xml", "--force"],
                                "mine.xml was not written by vcsim as a Mitsuba scene"),
    "scene of the wrong suffix": (["scene", *IPOD, "-o", "s.txt"], "give it the .xml suffix"),
    "render negative seed": (["render", "small.toml", "small.exr", "-o", "r.exr", "--seed", "-1"],
                             "a seed is a whole number in 0..4294967295"),
    "render seed above 2^32-1": (["render", "small.toml", "small.exr", "-o", "r.exr", "--seed", "4294967296"],
                                 "a seed is a whole number in 0..4294967295, got 4294967296"),
    "render zero spp": (["render", "small.toml", "small.exr", "-o", "r.exr", "--spp", "0"],
                        "--spp: expected a whole number >= 1"),
    "render spp 1e9": (["render", "small.toml", "small.exr", "-o", "r.exr", "--spp", "1e9"], "got '1e9'"),
    "render spp beyond memory": (["render", "small.toml", "small.exr", "-o", "r.exr", "--spp", "100000000000"],
                                 "photograph at 12500000000 samples per pixel per pass needs about"),
    "render one pass": (["render", "small.toml", "small.exr", "-o", "r.exr", "--passes", "1"],
                        "at least 2 passes"),
    "render unknown variant": (["render", "small.toml", "small.exr", "-o", "r.exr", "--variant", "nosuch"],
                               "unknown Mitsuba variant 'nosuch'"),
    "render empty variant": (["render", "small.toml", "small.exr", "-o", "r.exr", "--variant", ""],
                             "unknown Mitsuba variant ''"),
    "render film beyond memory": (["render", "small.toml", "small.exr", "-o", "r.exr", "--film-px-per-cell",
                                   "100000"], "film (100000x100000 film pixels per cell) needs about"),
    # ---- validate ----
    "validate zero samples": (["validate", "small.toml", "--samples", "0", "--out", "v"],
                              "expected a whole number >= 1, got 0"),
    "validate negative samples": (["validate", "small.toml", "--samples", "-4", "--out", "v"],
                                  "expected a whole number >= 1, got -4"),
    "validate samples beyond memory": (["validate", "small.toml", "--samples", "10000000000000", "--out", "v"],
                                       "hole sampling at 625000924900 rays per pinhole per pass"),
    "validate film beyond memory": (["validate", "small.toml", "--film-px-per-cell", "100000", "--out", "v"],
                                    "film (100000x100000 film pixels per cell) needs about"),
    "validate negative seed": (["validate", "small.toml", "--seed", "-1", "--out", "v"], "a seed is a whole number"),
    "validate unknown estimator": (["validate", "small.toml", "--estimator", "magic", "--out", "v"],
                                   "invalid choice: 'magic'"),
    "validate into the current folder": (["validate", "small.toml", "--out", ".", "--force"],
                                         "it is the current directory"),
    "validate interior too small": (["validate", *IPOD, "--set", "panel.width_px=60", "--set", "panel.height_px=60",
                                     "--out", "v"], "too small to judge"),
    "validate junit exists": (["validate", "small.toml", "--out", "v", "--junit", "existing.xml"],
                              "existing.xml exists (use --force"),
    "validate junit onto a user's xml": (["validate", "small.toml", "--out", "v", "--junit", "mine.xml", "--force"],
                                         "mine.xml was not written by vcsim as a JUnit report"),
    "validate junit onto its own output folder": (["validate", "small.toml", "--out", "v", "--junit", "v"],
                                                  "give it the .xml suffix"),
    "validate junit as its own output folder": (["validate", "small.toml", "--out", "v.xml", "--junit", "v.xml"],
                                                "two outputs of one command on the same path"),
    "validate junit into a subfolder of its output": (["validate", "small.toml", "--out", "v", "--junit",
                                                       "v/sub/j.xml"], "lies inside another output"),
    "validate junit into the references": (["validate", "small.toml", "--out", "v", "--junit",
                                            "refs/ipod-crop-air/junit.xml"], "lies in the regression references"),
    # ---- regress ----
    "regress unknown case": (["regress", "nosuch", "--refs", "refs"], "unknown regression case 'nosuch'"),
    "regress unknown case update": (["regress", "nosuch", "--update", "--refs", "refs"],
                                    "unknown regression case 'nosuch'"),
    "regress prove negative": (["regress", "--prove", "-1", "--refs", "refs"], "--prove: expected a whole number"),
    "regress prove zero": (["regress", "--prove", "0", "--refs", "refs"], "--prove: expected a whole number"),
    "regress prove and update": (["regress", "--prove", "3", "--update", "--refs", "refs"], "it takes no --prove"),
    "regress missing refs": (["regress", "--refs", "norefs"], "no reference folder norefs"),
    "regress corrupt case.json": (["regress", "ipod-crop-air", "--refs", "corrupt-refs"], "is not a valid case file"),
    "regress reference of the wrong size": (["regress", "ipod-crop-air", "--refs", "wrong-refs"],
                                            "reference.exr is 3x3, but case ipod-crop-air needs 32x24"),
    "regress negative seed": (["regress", "--seed", "-1", "--refs", "refs"], "a seed is a whole number"),
    "regress out into the references": (["regress", "ipod-crop-air", "--refs", "refs", "--out", "refs"],
                                        "it holds regression references"),
    "regress out into a user folder": (["regress", "ipod-crop-air", "--refs", "refs", "--out", "userfiles"],
                                       "holds files vcsim did not write"),
    "regress junit onto an existing file": (["regress", "ipod-crop-air", "--refs", "refs", "--junit", "existing.xml"],
                                            "existing.xml exists (use --force"),
    "regress junit onto a user's xml": (["regress", "ipod-crop-air", "--refs", "refs", "--junit", "mine.xml",
                                         "--force"], "mine.xml was not written by vcsim as a JUnit report"),
    "regress junit onto a case.json": (["regress", "ipod-crop-air", "--refs", "refs", "--junit",
                                        "refs/ipod-crop-air/case.json", "--force"], "give it the .xml suffix"),
    "regress junit into the references": (["regress", "ipod-crop-air", "--refs", "refs", "--junit",
                                           "refs/ipod-crop-air/variance.xml", "--force"],
                                          "lies in the regression references"),
    "regress update into a folder it cannot write": (["regress", "ipod-crop-air", "--update", "--refs", "/proc"],
                                                     "not writable"),
    "regress update with junit": (["regress", "--update", "--refs", "refs", "--junit", "j.xml"], "takes no --junit"),
    "regress unknown variant": (["regress", "--refs", "refs", "--variant", "nosuch"], "unknown Mitsuba variant"),
    # ---- figure ----
    "unknown figure": (["figure", "nosuch", "--out", "f"], "unknown figure 'nosuch'"),
    "figure into the current folder": (["figure", "mtf", "--out", "."], "it is the current directory"),
    "figure into a missing parent": (["figure", "mtf", "--out", "missing/sub"], "folder missing does not exist"),
    "figure of an unknown config": (["figure", "tradeoff", "--config", "nosuch", "--out", "f", "--scheduler",
                                     "inline"], "unknown preset or missing config file 'nosuch'"),
    "figure into a user folder": (["figure", "mtf", "--out", "userfiles"], "holds files vcsim did not write"),
    "figure scheduler without a sweep": (["figure", "mtf", "--scheduler", "inline", "--out", "f"],
                                         "figure mtf makes no sweep"),
    "figure quick replacing the panel": (["figure", "methods", "--quick", "--set", "panel.width_px=100", "--out", "f"],
                                         "figure methods sets panel.width_px itself with --quick"),
    "figure replacing a key it sets": (["figure", "conditioning", "--set", "eye.pupil_mm=4", "--out", "f"],
                                       "figure conditioning sets eye.pupil_mm itself"),
    "figure all failing on a late figure's config": (["figure", "all", "--set", "spacer.gap_mm=5000", "--out", "f"],
                                                     "spacer.gap_mm = 5000 mm is beyond"),
    "figure with a projection beyond memory": (["figure", "off-axis", "--set", "eye.pupil_mm=90", "--set",
                                                "panel.width_px=12800", "--set", "panel.height_px=12800", "--out", "f"],
                                               "the projection matrix (at least"),
    # ---- bench ----
    "bench solve huge size": (["bench", "solve", "--sizes", "100000"], "the projection matrix (at least"),
    "bench solve zero size": (["bench", "solve", "--sizes", "0"], "--sizes: expected a whole number >= 1"),
    "bench solve one pinhole": (["bench", "solve", "--sizes", "64", "1"], "is 0x0 of its 1x1 cells, too small"),
    "bench solve zero repeats": (["bench", "solve", "--repeats", "0"], "--repeats: expected a whole number"),
    "bench operator zero repeats": (["bench", "operator", "--repeats", "0"], "--repeats: expected a whole number"),
    "bench operator unknown config": (["bench", "operator", "nosuch"], "unknown preset or missing config file"),
    "bench render negative seed": (["bench", "render", "--seed", "-1"], "a seed is a whole number"),
    "bench render into the current folder": (["bench", "render", "--out", "."], "it is the current directory"),
    "bench eye zero repeats": (["bench", "eye", "--repeats", "0"], "--repeats: expected a whole number"),
    "bench eye into the current folder": (["bench", "eye", "--out", "."], "it is the current directory"),
    "bench eye negative seed": (["bench", "eye", "--seed", "-1"], "a seed is a whole number"),
    # ---- config ----
    "config output exists": (["config", *IPOD, "-o", "existing.toml"], "existing.toml exists (use --force"),
    "config onto a user's toml": (["config", *IPOD, "-o", "mine.toml", "--force"],
                                  "mine.toml was not written by vcsim as a TOML config"),
    "config onto a text file": (["config", *IPOD, "-o", "mine.txt", "--force"], "give it the .toml suffix"),
    "config onto its own input": (["config", "small.toml", "-o", "small.toml", "--force"], "also an input"),
    "solve into the current folder": (["solve", *IPOD, "camera", "--out", "."], "output . is an EXR image"),
    "multilayer into the current folder": (["solve", *IPOD, "camera", "--method", "multilayer", "--out", "."],
                                           "output . is an EXR image"),
    "render into the current folder": (["render", *IPOD, "pattern.exr", "-o", "."], "output . is an EXR image"),
    # ---- the solve's backends ----
    "solve on an unknown backend": (["solve", *IPOD, "camera", "--out", "p.exr", "--backend", "opencl"],
                                    "unknown backend 'opencl' (known: numpy, numba, llvm, cuda)"),
    "numba for an operator that does not factorise": (["solve", *IPOD, *SMALL, *ZERNIKE, "--set",
                                                       "eye.zernike_um=[0,0,0,0,0,0,0,0.3]", "camera", "--out",
                                                       "p.exr", "--backend", "numba"],
                                                      "backend numba runs one display's operator that factorises"),
    "a backend for another method": (["solve", *IPOD, "camera", "--out", "p.exr", "--method", "wiener",
                                      "--backend", "llvm"], "a backend applies to the fast light-field solve"),
    "a backend for the photograph loop": (["solve", *IPOD, "camera", "--out", "p.exr", "--method", "photograph",
                                           "--backend", "llvm"], "not photograph"),
    "bench solve unknown pipeline": (["bench", "solve", "--pipelines", "fast_opencl"],
                                     "unknown pipeline 'fast_opencl'"),
    "bench solve to the seed's PSNR without the seed": (["bench", "solve", "--pipelines", "fast_to_seed_psnr"],
                                                        "it needs the pipeline seed"),
    "bench solve size neither a number nor full": (["bench", "solve", "--sizes", "whole"],
                                                   "expected a whole number >= 1, got 'whole'"),
}
if backend_problem("cuda"):                # a machine without a GPU: what to install, in one line
    CASES["solve on cuda without a GPU"] = (["solve", *IPOD, "camera", "--out", "p.exr", "--backend", "cuda"],
                                            "backend cuda needs an NVIDIA GPU with its CUDA driver")
    CASES["bench solve on cuda without a GPU"] = (["bench", "solve", "--pipelines", "fast_cuda"],
                                                  "backend cuda needs an NVIDIA GPU")


def _scratch(root: Path) -> None:
    """The files the cases refer to: the user's own files of every type vcsim writes, vcsim's own
    earlier output (and copies of it the user changed), configs with bad values, references."""
    import OpenEXR
    from PIL import Image

    from vcsim.images.io import write_png
    cfg = load_config("ipod-touch4")
    rng = np.random.default_rng(0)
    write_exr(root / "pattern.exr", rng.random((cfg.panel.height_px, cfg.panel.width_px)))
    (root / "link.exr").symlink_to("pattern.exr")
    write_exr(root / "small.exr", rng.random((80, 100)))
    write_exr(root / "nan.exr", np.full((cfg.panel.height_px, cfg.panel.width_px), np.nan))
    write_exr(root / "bright.exr", np.full((cfg.panel.height_px, cfg.panel.width_px), 2.0))
    write_exr(root / "existing.exr", np.zeros((4, 4)))
    (root / "existing.xml").write_text("<testsuites/>\n")
    (root / "existing.toml").write_text("a = 1\n")
    (root / "corrupt.exr").write_bytes(b"\x76\x2f\x31\x01 not really an exr")
    (root / "pattern.tiff").write_bytes(b"II*\x00")
    (root / "binary.toml").write_bytes(bytes(range(256)))
    (root / "broken.toml").write_text("[panel\npitch_mm = ")
    small = load_config("ipod-touch4", SMALL[1::2]).to_toml()
    (root / "small.toml").write_text(small)
    (root / "cfg.exr").write_text(small)                     # a config named like an image
    (root / "nan-width.toml").write_text(small.replace("width_px = 100", "width_px = nan"))
    (root / "table-name.toml").write_text(small.replace('name = "ipod-touch4"', "name = { first = 1 }"))
    with OpenEXR.File({"type": OpenEXR.scanlineimage}, {"Y": np.zeros((4, 4), np.float32)}) as exr:
        exr.write(str(root / "their.exr"))                   # the user's own files, of vcsim's types
    Image.fromarray(np.zeros((4, 4), np.uint8)).save(root / "their.png")
    (root / "mine.xml").write_text('<?xml version="1.0"?>\n<scene version="3.0.0"/>\n')
    (root / "mine.toml").write_text("# my display\n" + small)
    (root / "mine.txt").write_text("my notes")
    write_png(root / "target.png", np.zeros((10, 10)))
    lens = ('[[eye.surface]]\nradius_mm = inf\nthickness_mm = 1.0\nindex = 1.0\nis_stop = {stop}\n'
            '[[eye.surface]]\nradius_mm = {r1}\nthickness_mm = 5.0\nindex = {n}\n'
            '[[eye.surface]]\nradius_mm = -20.0\nthickness_mm = 40.0\nindex = 1.0\n'
            '[[eye.surface]]\nradius_mm = inf\nthickness_mm = 0.0\n{image}')
    base = load_config("ipod-touch4").to_toml().replace('model = "thin-lens"', 'model = "schematic"')
    base = "\n".join(line for line in base.splitlines() if not line.startswith("focus_mm"))
    for name, options in {"tiny-lens": {"r1": 1.0}, "tir-lens": {"r1": 4.0, "n": 3.9},
                          "odd-lens": {"image": "colour = 1\n"}, "stopless-lens": {"stop": "false"},
                          "image-glass-lens": {"image": 'material = "N-BK7"\n'}}.items():
        values = {"stop": "true", "r1": 20.0, "n": 1.5, "image": "", **options}
        (root / f"{name}.toml").write_text(base + "\n" + lens.format(**values))
    zernike = load_config("ipod-touch4").to_toml().replace('model = "thin-lens"', 'model = "zernike"')
    point = '[[eye.field]]\nx_deg = {}\ny_deg = {}\nzernike_um = [{}]\n'
    good = [(-12, -12, "0, 0, 0, 0, 0.1"), (12, -12, "0, 0, 0, 0, 0.1"), (-12, 12, "0, 0, 0, 0, 0.1"),
            (12, 12, "0, 0, 0, 0, 0.1")]
    tables = {"field-ok": good, "field-duplicate": good + [(12, 12, "0, 0, 0, 0, 0.2")],
              "field-nan": good + [("nan", 0, "0.1")], "field-lengths": good + [(0, 0, "0, 0, 0, 0, 0.1, 0.2")],
              "field-small": [(x / 4, y / 4, c) for x, y, c in good],
              "field-line": [(x, 0, "0.1") for x in (-12, -4, 4, 12)], "field-far": good + [(70, 0, "0.1")],
              "field-nonfinite-coefficient": good + [(0, 0, "0, inf")]}
    for name, rows in tables.items():
        (root / f"{name}.toml").write_text(zernike + "\n" + "".join(point.format(*row) for row in rows))
    (root / "field-and-zernike.toml").write_text((root / "field-ok.toml").read_text().replace(
        'model = "zernike"', 'model = "zernike"\nzernike_um = [0, 0, 0, 0, 0.1]'))
    (root / "field-schematic.toml").write_text((root / "field-ok.toml").read_text().replace(
        'model = "zernike"', 'model = "schematic"'))
    (root / "field-odd-key.toml").write_text((root / "field-ok.toml").read_text() + "[[eye.field]]\nx_deg = 1\n"
                                             "y_deg = 1\nzernike_um = [0.1]\nweight = 2\n")
    (root / "field-empty.toml").write_text(zernike.replace('model = "zernike"', 'model = "zernike"\nfield = []'))
    (root / "adir").mkdir()
    (root / "adir.exr").mkdir()
    (root / "userfiles").mkdir()
    (root / "userfiles" / "thesis.tex").write_text("my own work")
    assert main(["demo", "small.toml", "--out", "earlier"]) == 0
    for name in ("tampered", "with-subfolder", "edited", "earlier-config"):
        shutil.copytree(root / "earlier", root / name)
    (root / "tampered" / "notes.txt").write_text("mine")
    (root / "with-subfolder" / "mine").mkdir()
    (root / "edited" / "metrics.json").write_text("{}")
    shutil.copy(root / "small.toml", root / "earlier-config" / "small.toml")
    repo_refs = Path(__file__).resolve().parents[1] / "validation" / "refs"
    shutil.copytree(repo_refs, root / "refs")
    shutil.copytree(repo_refs, root / "corrupt-refs")
    (root / "corrupt-refs" / "ipod-crop-air" / "case.json").write_text("{not json")
    shutil.copytree(repo_refs, root / "wrong-refs")
    write_exr(root / "wrong-refs" / "ipod-crop-air" / "reference.exr", np.zeros((3, 3)))


def _snapshot(root: Path) -> dict:
    """Every entry: kind, mode, and for files size, modification time and content. (A folder's own
    modification time moves when a claim's staging folder comes and goes, with nothing left.)"""
    return {p.relative_to(root).as_posix(): (p.is_dir(), p.is_symlink(), p.lstat().st_mode) + (
        (p.stat().st_size, p.stat().st_mtime_ns, p.read_bytes()) if p.is_file() and not p.is_symlink() else ())
            for p in root.rglob("*")}


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad-input")
    cwd = Path.cwd()
    import os
    os.chdir(root)
    try:
        _scratch(root)
    finally:
        os.chdir(cwd)
    return root


def test_every_row_names_a_reason():
    assert len(CASES) >= 200 and all(len(reason) >= 8 for _, reason in CASES.values())


@pytest.mark.parametrize("argv, reason", CASES.values(), ids=CASES.keys())
def test_bad_input_is_one_line_exit_2_with_its_reason_and_changes_nothing(argv, reason, scratch, monkeypatch,
                                                                         capsys):
    monkeypatch.chdir(scratch)
    before = _snapshot(scratch)
    try:
        status = main(argv)
    except SystemExit as exc:       # argparse's own refusals
        status = exc.code
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2, f"exit {status}; stderr: {captured.err!r}"
    assert len(lines) == 1 and lines[0].startswith("vcsim: error:"), captured.err
    assert reason in lines[0], f"the message does not give the reason {reason!r}: {lines[0]}"
    assert _snapshot(scratch) == before, "a refused command changed the folder"


def test_grey_alpha_png_reads_as_grey(tmp_path):
    """An LA PNG is grey + alpha: it reads as one grey channel, the same on every read."""
    import imageio.v3

    from vcsim.images.io import read_image, srgb_to_linear
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    imageio.v3.imwrite(tmp_path / "la.png", np.dstack([grey, np.full_like(grey, 255)]))
    image = read_image(tmp_path / "la.png")
    assert image.shape == (3, 4)
    np.testing.assert_allclose(image, srgb_to_linear(grey / 255.0))


def test_own_perceived_output_is_accepted_as_a_pattern(tmp_path):
    """float32 round-off above 1 (e.g. 1.0000004) is within the stated tolerance and clipped."""
    from vcsim.images.io import RADIANCE_TOLERANCE, check_radiance
    image = np.array([[0.5, 1.0000004], [0.0, -1e-7]])
    out = check_radiance(image, "pattern")
    assert out.max() == 1.0 and out.min() == 0.0
    with pytest.raises(Exception, match="outside"):
        check_radiance(image + 2 * RADIANCE_TOLERANCE, "pattern")


def test_json_has_no_bare_infinity_and_says_why():
    from vcsim.util.outputs import json_text
    data = json.loads(json_text({"prefiltered": {"psnr_db": float("inf"), "ssim": 1.0}, "x": [float("nan")]}))
    assert data["prefiltered"] == {"psnr_db": None, "ssim": 1.0} and data["x"] == [None]
    assert data["null_because"] == {"prefiltered.psnr_db": "+inf: identical to the reference over the judged "
                                                            "cells (MSE 0)", "x[0]": "nan"}


def _strict(constant):
    raise ValueError(f"bare {constant} in JSON")


def test_demo_metrics_json_is_strict_json(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "ipod-touch4", *SMALL, "--out", "d"]) == 0
    data = json.loads((tmp_path / "d" / "metrics.json").read_text(), parse_constant=_strict)
    assert data["prefiltered"]["psnr_db"] > data["uncorrected"]["psnr_db"]
