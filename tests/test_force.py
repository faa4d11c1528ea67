"""--force replaces only vcsim's own files: every writer of a single named file, table-driven.

For each command that writes named files (EXR, PNG, XML scene, PLY mesh, TOML config, JUnit), two
checks per file it writes: a file of the same type that the user made (another tool's EXR, a hand-
written TOML, ...) at that path is refused with --force -- one line, exit 2, nothing on disk
changed, the user's file byte-identical -- and vcsim's own earlier output there is replaced.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from vcsim.cli import main
from vcsim.config import load_config
from vcsim.images.io import write_exr
from vcsim.util.outputs import is_marked

SMALL = load_config("ipod-touch4", ["panel.width_px=100", "panel.height_px=80"])
ROUND = ["--set", "mask.pinhole_shape=circle"]
REFS = Path(__file__).resolve().parents[1] / "validation" / "refs"

# command -> (its command line, the files it writes with their kinds)
WRITERS = {
    "config": (["config", "small.toml", "-o", "c.toml"], {"c.toml": "toml"}),
    "forward": (["forward", "small.toml", "pattern.exr", "--out", "f.exr", "--png", "f.png"],
                {"f.exr": "exr", "f.png": "png"}),
    "solve": (["solve", "small.toml", "camera", "--out", "p.exr", "--perceived", "q.exr"],
              {"p.exr": "exr", "q.exr": "exr"}),
    "solve multilayer": (["solve", "small.toml", "camera", "--method", "multilayer", "--out", "m.exr"],
                         {"m.exr": "exr", "m.layer1.exr": "exr", "m.layer2.exr": "exr"}),
    "scene": (["scene", "small.toml", *ROUND, "-o", "sc/s.xml", "--texture-from", "pattern.exr"],
              {"sc/s.xml": "scene", "sc/s.mask.ply": "ply", "sc/pattern.exr": "exr"}),
    "render": (["render", "small.toml", "pattern.exr", "-o", "r.exr", "--spp", "16", "--passes", "2"],
               {"r.exr": "exr", "r.perceived.exr": "exr", "r.variance.exr": "exr"}),
    "validate --junit": (["validate", "small.toml", "--samples", "16", "--out", "v", "--junit", "vj.xml"],
                         {"vj.xml": "junit"}),
    "regress --junit": (["regress", "ipod-crop-air", "--refs", "refs", "--junit", "rj.xml"], {"rj.xml": "junit"}),
}
WRITTEN = [(command, name) for command, (_, files) in WRITERS.items() for name in files]


def _users_file(path: Path, kind: str) -> None:
    """What a user (or another tool) would have at ``path``: a valid file of that type, unmarked."""
    import OpenEXR
    from PIL import Image
    if kind == "exr":
        with OpenEXR.File({"type": OpenEXR.scanlineimage}, {"Y": np.full((4, 4), 0.5, np.float32)}) as exr:
            exr.write(str(path))
    elif kind == "png":
        Image.fromarray(np.full((4, 4), 128, np.uint8)).save(path)
    elif kind == "ply":
        path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")
    elif kind == "toml":
        path.write_text("# my display, by hand\n" + SMALL.to_toml())
    else:
        path.write_text('<?xml version="1.0"?>\n<testsuites name="my CI"/>\n')


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A scratch folder with a small config, a pattern for it, and a folder for a scene (whose
    texture is written beside it as pattern.exr)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small.toml").write_text(SMALL.to_toml())
    write_exr(tmp_path / "pattern.exr", np.random.default_rng(0).random((80, 100)))
    (tmp_path / "sc").mkdir()
    return tmp_path


def _state(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() if p.is_file() else None for p in root.rglob("*")}


@pytest.mark.parametrize("command, name", WRITTEN, ids=[f"{c}: {n}" for c, n in WRITTEN])
def test_force_refuses_a_users_file_of_the_same_type(command, name, folder, capsys):
    argv, files = WRITERS[command]
    if command == "regress --junit":
        shutil.copytree(REFS, folder / "refs")
    _users_file(folder / name, files[name])
    before = _state(folder)
    assert main([*argv, "--force"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{Path(name)} was not written by vcsim as" in err[0], err
    assert _state(folder) == before


@pytest.mark.parametrize("command", WRITERS)
def test_force_replaces_vcsims_own_earlier_output(command, folder):
    argv, files = WRITERS[command]
    if command == "regress --junit":
        shutil.copytree(REFS, folder / "refs")
    assert main(argv) == 0
    first = {name: (folder / name).stat().st_ino for name in files}
    assert all(is_marked(folder / name, kind) for name, kind in files.items())
    assert main(argv) == 2                                       # without --force: refused
    assert main([*argv, "--force"]) == 0
    assert all((folder / name).stat().st_ino != first[name] and is_marked(folder / name, kind)
               for name, kind in files.items())
