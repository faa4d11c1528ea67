"""What every command shares: vcsim's one-line argparse, the argument types (each refuses a bad
value in one line), the common options, reading a config, a pattern or a target, and claiming the
command's outputs (:class:`vcsim.util.outputs.Outputs`) against its inputs."""

from __future__ import annotations

import argparse

import numpy as np

from vcsim.config import PRESETS, VISIBLE_NM, DisplayConfig, load_config
from vcsim.errors import VcsimError
from vcsim.util.outputs import REFERENCES, Outputs


class Parser(argparse.ArgumentParser):
    """argparse with vcsim's one-line errors (argparse prints usage and a second line)."""

    def error(self, message: str):
        command = self.prog.removeprefix("vcsim").strip()
        self.exit(2, f"vcsim: error: {command + ': ' if command else ''}{message}\n")


def count(text: str) -> int:
    """A whole number >= 1 (samples, passes, repeats, sizes)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def size_or_full(text: str) -> int | str:
    """A size of whole pinholes (>= 1) or ``full``: the config's own panel."""
    return "full" if text == "full" else count(text)


SEED_MAX = 2**32 - 1


def seed(text: str) -> int:
    """A render seed: Mitsuba takes an unsigned 32-bit integer."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in 0..{SEED_MAX}, got {text!r}") from None
    if not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in 0..{SEED_MAX}, got {value}")
    return value


def number(text: str) -> float:
    """A finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def config_of(args) -> DisplayConfig:
    return load_config(args.config, args.set)


INPUT_OPTIONS = ("config", "configs", "pattern", "target", "texture_from")


def outputs_of(args, protected=(REFERENCES,)) -> Outputs:
    """This command's outputs, checked against its inputs (never replaced) and the references."""
    inputs = []
    for name in INPUT_OPTIONS:
        value = getattr(args, name, None)
        inputs += value if isinstance(value, list) else [value]
    return Outputs(force=getattr(args, "force", False), inputs=[v for v in inputs if v is not None],
                   protected=protected)


def print_notes(out: Outputs) -> None:
    for note in out.notes:
        print(f"note: {note}")


def add_config(parser: argparse.ArgumentParser, optional: bool = False) -> None:
    help_text = f"TOML file or preset ({', '.join(PRESETS)})"
    if optional:
        parser.add_argument("config", nargs="?", default="ipod-touch4", help=help_text + "; default ipod-touch4")
    else:
        parser.add_argument("config", help=help_text)
    add_set(parser)


def add_set(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one config value (repeatable), e.g. --set spacer.index=1.49")


def add_force(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--force", action="store_true", help="replace vcsim's own earlier output")


def add_json(parser: argparse.ArgumentParser, what: str = "the report") -> None:
    parser.add_argument("--json", action="store_true", help=f"print {what} as JSON")


def print_flags(report: dict) -> None:
    for flag in report.get("flags", []):
        print(f"flag: {flag}")


def read_pattern(path, cfg: DisplayConfig) -> np.ndarray:
    from vcsim.images.io import check_radiance, read_image
    pattern = read_image(path)
    want = (cfg.panel.height_px, cfg.panel.width_px)
    if pattern.shape[:2] != want:
        raise VcsimError(f"pattern {path} is {pattern.shape[1]}x{pattern.shape[0]} but the panel is "
                         f"{want[1]}x{want[0]}")
    return check_radiance(pattern, f"pattern {path}")


def read_target(spec: str, cfg: DisplayConfig, resize: bool) -> np.ndarray:
    from vcsim.images.targets import read_target
    return read_target(spec, cfg.lightfield_width, cfg.lightfield_height, resize=resize)


def wavelength(text: str) -> float:
    """A visible wavelength in nm (the eye models' range)."""
    value = number(text)
    lo, hi = VISIBLE_NM
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"a wavelength must be in {lo:g}-{hi:g} nm (visible), got {value:.12g}")
    return value


def variant(text: str) -> str:
    """A Mitsuba variant vcsim renders with (:data:`vcsim.render.VARIANTS`)."""
    from vcsim.render import VARIANTS
    if text not in VARIANTS:
        raise argparse.ArgumentTypeError(f"unknown Mitsuba variant {text!r} (known: {', '.join(VARIANTS)})")
    return text


def add_variant(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--variant", type=variant, default=None,
                        help="Mitsuba variant: llvm_ad_rgb (CPU default), cuda_ad_rgb (GPU default), scalar_rgb")


def add_render_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=seed, default=0, help="render seed (default 0); same seed, same image")
    add_variant(parser)
    parser.add_argument("--film-px-per-cell", type=count, default=3,
                        help="film pixels per light-field cell on the display plane (default 3)")


def add_estimator(parser: argparse.ArgumentParser, default: str) -> None:
    """``--estimator holes|film`` and ``--samples`` (``--spp``): how a photograph is rendered."""
    parser.add_argument("--estimator", default=default, choices=["holes", "film"],
                        help=f"holes: trace only rays through pinholes; film: path-traced photographs "
                             f"(default {default})")
    parser.add_argument("--samples", "--spp", type=count, default=None,
                        help="rays per cell (holes, default 1024) or samples per film pixel (film, default 256)")


def add_passes(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--passes", type=count, default=8,
                        help="independent passes per render, for the variance (default 8, at least 2)")
