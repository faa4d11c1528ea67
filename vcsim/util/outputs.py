"""One safe writer: every file and folder vcsim writes is claimed here before any work starts.

The rule is structural: ``--force`` replaces only what vcsim itself wrote, and vcsim can tell.

* **Single files carry a mark** (:func:`marked`, :func:`is_marked`): an EXR header attribute
  ``vcsim``, a PNG text chunk ``vcsim``, a first comment line in XML (scene, JUnit), TOML and PLY
  files. ``--force`` replaces an existing file only if it is a regular file carrying the mark of
  the kind asked for; a user's file of the same type (an EXR another tool wrote, a hand-made
  TOML) is refused, byte-identical. An output must have its kind's suffix, may not be one of the
  command's inputs (or a link to one), and may not lie in a regression reference folder.
* **Folders carry a stamp**, :data:`STAMP`, listing every file vcsim put there with its SHA-256: a
  file the user changed since, added, or an empty sub-folder they made, is not vcsim's. ``--force``
  replaces a folder only if everything in it is vcsim's. Refused always: the current directory
  or a folder that contains it, the home directory, a repository root, the file-system root, a
  folder holding regression references (``case.json``).
* **A run's outputs are one transaction** (:class:`Outputs`): each claim makes a staging folder
  ``.vcsim-<pid>-<start>-<host>-<random>`` beside its target (which proves the folder writable),
  everything is written there, and :meth:`Outputs.commit` checks every target again and moves the
  files into place only when the whole command succeeded. A failure, Ctrl-C or SIGTERM leaves
  nothing (:func:`terminate_on_sigterm`); after ``kill -9`` a later run removes the staging
  folders it can prove are its own (same host, a dead process id or another process' start time).
  Replacing a folder moves only vcsim's own files: whatever the user saved there while the run
  went stays. A target another live vcsim run has claimed is refused.
* Regression references change only by :meth:`Outputs.references` (``vcsim regress --update``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import signal
import socket
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from vcsim.errors import VcsimError, one_line
from vcsim.version import __version__

STAMP = ".vcsim-output.json"
REFERENCE_MARK = "case.json"      # a regression reference case folder holds one
REFERENCES = Path("validation/refs")   # the committed regression references: never an output folder
STAGING_PREFIX = ".vcsim-"
WRITTEN_BY = f"vcsim {__version__}"

# ---- marks: how vcsim recognises a single file it wrote ------------------------------------------

KINDS = {   # kind -> (suffix, what it is, the mark's comment line for text kinds)
    "exr": (".exr", "an EXR image", None),
    "png": (".png", "a PNG image", None),
    "scene": (".xml", "a Mitsuba scene", "<!-- written by vcsim: scene -->"),
    "junit": (".xml", "a JUnit report", "<!-- written by vcsim: junit -->"),
    "toml": (".toml", "a TOML config", "# written by vcsim: config"),
    "ply": (".ply", "a PLY mesh", "comment written by vcsim: mesh"),
}
MARK_KEY = "vcsim"                # the EXR header attribute and the PNG text chunk holding WRITTEN_BY


def marked(kind: str, text: str) -> str:
    """``text`` of a text kind with its mark line: first, or right after an XML declaration."""
    line = KINDS[kind][2]
    first, _, rest = text.partition("\n")
    if first.startswith("<?xml"):
        return f"{first}\n{line}\n{rest}"
    return f"{line}\n{text}"


def is_marked(path: Path, kind: str) -> bool:
    """Whether ``path`` carries vcsim's mark for ``kind`` (false for anything unreadable)."""
    try:
        if kind == "exr":
            import OpenEXR
            with OpenEXR.File(str(path), header_only=True) as exr:
                return str(exr.header().get(MARK_KEY, "")).startswith("vcsim ")
        if kind == "png":
            from PIL import Image
            with Image.open(path) as image:
                return image.format == "PNG" and str(image.info.get(MARK_KEY, "")).startswith("vcsim ")
        with open(path, "rb") as handle:
            head = handle.read(512).decode("utf-8", "replace").splitlines()[:3]
        return KINDS[kind][2] in head
    except Exception:        # noqa: BLE001 -- any file that cannot be read as the kind is not vcsim's
        return False


# ---- owners of staging folders: this process, or a dead one ---------------------------------------

def _start_ticks(pid: int) -> int:
    """The process' start time in clock ticks since boot (Linux ``/proc``; 0 where unknown)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return int(handle.read().rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return 0


def _host_tag() -> str:
    return hashlib.sha1(socket.gethostname().encode()).hexdigest()[:8]


def _owner_tag() -> str:
    pid = os.getpid()
    return f"{pid}-{_start_ticks(pid)}-{_host_tag()}"


def _is_stale(name: str) -> bool:
    """A ``.vcsim-PID-START-HOST-…`` entry of a vcsim process on this host that no longer runs."""
    parts = name[len(STAGING_PREFIX):].split("-")
    if len(parts) < 4 or not (parts[0].isdigit() and parts[1].isdigit()) or parts[2] != _host_tag():
        return False                      # not ours to judge (another host, another format)
    pid, start = int(parts[0]), int(parts[1])
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        pass                              # alive, another user's
    return start != 0 and _start_ticks(pid) not in (0, start)   # the pid now belongs to another process


def remove_stale_staging(folder: Path) -> list[str]:
    """Remove the staging entries in ``folder`` left by dead vcsim runs (``kill -9``); return their names."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in Path(folder).iterdir():
            if entry.name.startswith(STAGING_PREFIX) and _is_stale(entry.name):
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry, ignore_errors=True)
                else:
                    entry.unlink(missing_ok=True)
                removed.append(entry.name)
    return removed


def _live_claims(folder: Path, own: Path | None) -> dict[str, str]:
    """Target names in ``folder`` that other live vcsim runs have claimed: name -> their pid."""
    claims = {}
    with contextlib.suppress(OSError):
        for entry in folder.iterdir():
            if (entry.name.startswith(STAGING_PREFIX) and entry.is_dir() and entry != own
                    and not _is_stale(entry.name)):
                with contextlib.suppress(OSError):
                    for staged in entry.iterdir():
                        claims[staged.name] = entry.name[len(STAGING_PREFIX):].split("-")[0]
    return claims


# ---- signals and permissions -----------------------------------------------------------------------

def terminate_on_sigterm() -> None:
    """Make SIGTERM raise ``SystemExit(143)`` so temporary outputs are cleaned up on the way out."""
    def handler(signum, frame):
        raise SystemExit(128 + signum)
    signal.signal(signal.SIGTERM, handler)


def _normal_permissions(path: Path, mode: int) -> None:
    """``chmod`` to ``mode`` less the user's umask (what a plain ``open``/``mkdir`` would give)."""
    umask = os.umask(0)
    os.umask(umask)
    path.chmod(mode & ~umask)


@contextlib.contextmanager
def atomic_file(path) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces it on success (no half-written file).

    The temporary is named like a staging folder, so a later run removes it after ``kill -9``.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f"{STAGING_PREFIX}{_owner_tag()}-", suffix=path.suffix,
                                dir=path.absolute().parent)
    os.close(fd)
    temporary = Path(name)
    try:
        yield temporary
        _normal_permissions(temporary, 0o666)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


# ---- stamps: what vcsim wrote into a folder ---------------------------------------------------------

def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_stamp(folder: Path) -> dict[str, str | None] | None:
    """The files (relative paths -> SHA-256) vcsim wrote into ``folder``, or None without a stamp.

    A stamp of an earlier vcsim (a list of names) gives None for each hash: trusted by name.
    """
    try:
        files = json.loads((Path(folder) / STAMP).read_text())["files"]
        if isinstance(files, dict):
            return {str(k): str(v) for k, v in files.items()}
        return {str(name): None for name in files}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _write_stamp(folder: Path, files: dict[str, str | None]) -> None:
    (folder / STAMP).write_text(json.dumps({"written_by": WRITTEN_BY, "files": dict(sorted(files.items()))},
                                           indent=1))


def _is_own(folder: Path, name: str, stamp: dict | None) -> bool:
    """``folder/name`` is a regular file its stamp lists, unchanged since vcsim wrote it."""
    path = folder / name
    if stamp is None or name not in stamp or path.is_symlink() or not path.is_file():
        return False
    return stamp[name] is None or _sha256(path) == stamp[name]


def _entries(folder: Path) -> list[str]:
    """Files, links and empty folders under ``folder`` (relative paths), the stamp left out."""
    out = []
    for path in sorted(folder.rglob("*")):
        if path.is_symlink() or not path.is_dir() or not any(path.iterdir()):
            out.append(path.relative_to(folder).as_posix())
    return [name for name in out if name != STAMP]


def foreign_entries(folder: Path) -> list[str]:
    """What in ``folder`` vcsim did not write, or changed since: files, links, empty sub-folders."""
    stamp = read_stamp(folder)
    return [name for name in _entries(folder) if not _is_own(folder, name, stamp)]


def _shown(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def _listing(folder: Path) -> list[str]:
    return [p.relative_to(folder).as_posix() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != STAMP]


# ---- what may never be written -----------------------------------------------------------------------

def _is_reference_folder(folder: Path) -> bool:
    """``folder`` is a regression reference case, or holds such cases."""
    try:
        return (folder / REFERENCE_MARK).is_file() or any((case / REFERENCE_MARK).is_file()
                                                          for case in folder.iterdir() if case.is_dir())
    except OSError:
        return False


def _protected_reason(folder: Path, protected: Iterable[Path]) -> str | None:
    """Why ``folder`` may never be an output folder, or None."""
    real = folder.resolve()
    cwd = Path.cwd().resolve()
    if real == cwd or real in cwd.parents:
        return "it is the current directory or contains it"
    if real == Path.home().resolve():
        return "it is the home directory"
    if real == Path(real.anchor):
        return "it is the file-system root"
    if (real / ".git").exists():
        return "it is a repository root"
    if real.is_dir() and _is_reference_folder(real):
        return "it holds regression references"
    for other in protected:
        other = Path(other).resolve()
        if real == other or real in other.parents or other in real.parents:
            return f"it overlaps the reference folder {other}"
    return None


def _in_references(path: Path, protected: Iterable[Path]) -> Path | None:
    """The reference folder ``path`` (a file to write) lies in, or None."""
    real = path.resolve()
    for folder in real.parents:
        if _is_reference_folder(folder):
            return folder
    for other in protected:
        other = Path(other).resolve()
        if other in real.parents:
            return other
    return None


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or os.path.samefile(a, b)
    except OSError:
        return False


# ---- the transaction ---------------------------------------------------------------------------------

@dataclass
class _Claim:
    target: Path                  # where the output goes
    staged: Path                  # where the run writes it
    mode: str                     # "file", "in-folder" (a file of a folder claim), "folder" (replaced
                                  # whole), "into" (files added), "references"
    kind: str = ""                # a file's kind (KINDS)
    names: tuple = ()             # into / references: the files it may replace
    existed: bool = False
    force: bool = False           # into: whether its own earlier files may be replaced


@dataclass
class Outputs:
    """Every output of one command: claimed before any work, committed together at the end.

    Usage::

        with Outputs(force=args.force, inputs=[args.config]) as out:
            pattern = out.file("pattern.exr", "exr")      # checked now; a path to write to
            report = out.folder("report")                 # checked now; an (empty) folder
            ...                                           # the work, writing to those paths
        # here everything is in place, or (on an exception) nothing changed

    ``inputs``: the command's input files (never replaced); ``protected``: folders that are never
    written (the regression references). ``notes`` collects what the commit wants said (files the
    user saved into a replaced folder while the run went, which it kept).
    """

    force: bool = False
    inputs: Iterable = ()
    protected: Iterable = ()
    notes: list[str] = field(default_factory=list)

    def __post_init__(self):
        self.inputs = [Path(p) for p in self.inputs if p is not None and Path(p).exists()]
        self.protected = [Path(p) for p in self.protected]
        self._claims: list[_Claim] = []
        self._staging: dict[Path, Path] = {}       # a target's parent (resolved) -> its staging folder

    def __enter__(self) -> "Outputs":
        return self

    def __exit__(self, kind, value, traceback) -> None:
        try:
            if kind is None:
                self.commit()
        finally:
            self.discard()

    # ---- claims -----------------------------------------------------------------------------
    def _stage(self, target: Path, what: str, placeholder) -> Path:
        """Stage ``target`` beside it: ``placeholder(path)`` makes its entry in the staging folder
        (made on first use, which proves the folder writable); the entry is the claim other vcsim
        runs see. Returns the staged path."""
        parent = target.parent            # as the user named it: messages name the staged files so
        if not parent.is_dir():
            raise VcsimError(f"cannot write {what} {target}: folder {parent} does not exist")
        key = parent.resolve()
        if key not in self._staging:
            remove_stale_staging(parent)
            try:
                staging = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{_owner_tag()}-", dir=parent))
            except OSError as exc:
                raise VcsimError(f"cannot write {what} {target}: folder {parent} is not writable "
                                 f"({exc.strerror or one_line(exc)})") from None
            _normal_permissions(staging, 0o777)
            self._staging[key] = staging
        staged = self._staging[key] / target.name
        placeholder(staged)
        other = _live_claims(parent, self._staging[key]).get(target.name)
        if other is not None:
            staged.rmdir() if staged.is_dir() else staged.unlink()
            raise VcsimError(f"{target} is being written by another vcsim run (process {other}); wait for it "
                             "or choose another output")
        return staged

    def _check_new(self, target: Path, what: str, folder: bool = False) -> None:
        """Refuse a second output on the same path, an input as an output, and nested claims."""
        here = target.absolute()
        for claim in self._claims:
            there = claim.target.absolute()
            if here == there or _same_file(claim.target, target):
                raise VcsimError(f"two outputs of one command on the same path: {claim.target} and {target}")
            nested = there in here.parents and not (claim.mode in ("folder", "into") and here.parent == there)
            if nested or (folder and here in there.parents):
                raise VcsimError(f"output {target} lies inside another output of this command ({claim.target} "
                                 "or the other way round); choose separate paths")
        for source in self.inputs:
            if _same_file(source, target):
                raise VcsimError(f"{what} {target} is also an input of this command; choose another path")

    def _folder_claim_of(self, target: Path) -> _Claim | None:
        """The folder claim ``target`` is a direct child of (e.g. validate --junit DIR/junit.xml)."""
        for claim in self._claims:
            if claim.mode in ("folder", "into") and target.absolute().parent == claim.target.absolute():
                return claim
        return None

    def file(self, path, kind: str) -> Path:
        """Claim the single output file ``path`` of ``kind`` (:data:`KINDS`); return the path to write it to."""
        suffix, what, _ = KINDS[kind]
        text = str(path)
        if text.endswith(("/", os.sep)):
            raise VcsimError(f"output {text} ends in '/': give a file name ({what}, {suffix})")
        target = Path(path)
        if target.suffix.lower() != suffix:
            raise VcsimError(f"output {target} is {what}: give it the {suffix} suffix")
        self._check_new(target, "output")
        folder = self._folder_claim_of(target)
        if folder is not None:                      # a file of that folder: listed in its stamp
            if folder.mode == "into":
                if folder.existed:
                    self._check_into(folder.target, [target.name], self.force)
                folder.names += (target.name,)
            staged = folder.staged / target.name
            self._claims.append(_Claim(target, staged, "in-folder", kind))
            return staged
        reference = _in_references(target, self.protected)
        if reference is not None:
            raise VcsimError(f"output {target} lies in the regression references {reference}: they change only "
                             "by vcsim regress --update")
        self._check_file(target, kind)
        staged = self._stage(target, "output", Path.touch)
        self._claims.append(_Claim(target, staged, "file", kind, existed=target.exists()))
        return staged

    def _check_file(self, target: Path, kind: str, again: bool = False) -> None:
        """An existing file may be replaced only with --force, and only if it is vcsim's of ``kind``."""
        appeared = " (it appeared while the run went; nothing written)" if again else ""
        if target.is_dir() and not target.is_symlink():
            raise VcsimError(f"output {target} is a folder{appeared}; give a file path")
        if not (target.exists() or target.is_symlink()):
            return
        if not self.force:
            raise VcsimError(f"{target} exists{appeared} (use --force to replace vcsim's own earlier output)")
        if target.is_symlink() or not target.is_file():
            raise VcsimError(f"output {target} exists and is not a regular file; not replacing it")
        if not is_marked(target, kind):
            raise VcsimError(f"{target} was not written by vcsim as {KINDS[kind][1]} (it has no vcsim mark); "
                             "not replacing it: choose another path")

    def _check_folder_target(self, path, replaced: bool) -> tuple[Path, bool]:
        folder = Path(path)
        reason = _protected_reason(folder, self.protected)
        if reason:
            raise VcsimError(f"refusing to use {path} as an output folder: {reason}")
        exists = folder.exists() or folder.is_symlink()
        if exists and (folder.is_symlink() or not folder.is_dir()):
            raise VcsimError(f"output folder {path} exists and is not a folder")
        self._check_new(folder, "output folder", folder=True)
        for source in self.inputs if replaced else ():
            if folder.resolve() in source.resolve().parents:
                raise VcsimError(f"input {source} lies in the output folder {path}, which this run replaces; "
                                 "choose another folder")
        return folder, exists

    def folder(self, path) -> Path:
        """Claim an output folder that the run replaces as a whole (``demo``, ``validate``, ``psf``)."""
        folder, exists = self._check_folder_target(path, replaced=True)
        if exists:
            if not self.force:
                raise VcsimError(f"output folder {path} exists (use --force to replace vcsim's earlier output)")
            self._check_replaceable(folder)
        staged = self._stage(folder, "output folder", Path.mkdir)
        self._claims.append(_Claim(folder, staged, "folder", existed=exists))
        return staged

    @staticmethod
    def _check_replaceable(folder: Path, new: Iterable[str] = (), again: bool = False) -> None:
        """A folder vcsim stamped, with nothing else in it -- or, ``again`` at the commit, nothing else
        where the run's ``new`` files go (what the user saved meanwhile is kept)."""
        if read_stamp(folder) is None:
            raise VcsimError(f"output folder {folder} {'appeared while the run went and ' if again else ''}was not "
                             f"written by vcsim (no {STAMP}); {'nothing replaced' if again else 'choose a new folder'}")
        foreign = foreign_entries(folder)
        if again:
            new = set(new)
            clash = [name for name in foreign if name in new or any(n.startswith(f"{name}/") for n in new)]
            if clash:
                raise VcsimError(f"{folder / clash[0]} appeared while the run went; not replacing it (nothing "
                                 "replaced)")
        elif foreign:
            raise VcsimError(f"output folder {folder} holds files vcsim did not write or that changed since "
                             f"({_shown(foreign)}); choose a new folder")

    def into_folder(self, path, names: Iterable[str], force: bool | None = None) -> Path:
        """Claim a folder the run adds ``names`` to (``figure``, ``bench``, ``regress --out``).

        The folder may be missing (it is created), empty, or one vcsim stamped. A named file that
        exists is replaced only with ``force`` (default: the transaction's) and only if the stamp
        lists it, unchanged. Nothing else in the folder is touched.
        """
        folder, exists = self._check_folder_target(path, replaced=False)
        names, force = tuple(names), self.force if force is None else force
        if exists:
            self._check_into(folder, names, force)
        staged = self._stage(folder, "output folder", Path.mkdir)
        self._claims.append(_Claim(folder, staged, "into", names=names, existed=exists, force=force))
        return staged

    @staticmethod
    def _check_into(folder: Path, names: Iterable[str], force: bool, again: bool = False) -> None:
        stamp = read_stamp(folder)
        if stamp is None and any(folder.iterdir()):
            raise VcsimError(f"output folder {folder} holds files vcsim did not write; choose a new folder")
        for name in names:
            path = folder / name
            if path.exists() or path.is_symlink():
                if not force:
                    raise VcsimError(f"{path} exists{' (it appeared while the run went)' if again else ''} "
                                     "(use --force to replace it)")
                if not _is_own(folder, name, stamp):
                    raise VcsimError(f"{path} was not written by vcsim, or changed since; not replacing it")

    def references(self, folder, names: Iterable[str]) -> Path:
        """Claim a regression reference case folder whose ``names`` the run rewrites (``regress --update``)."""
        folder = Path(folder)
        self._check_new(folder, "reference folder", folder=True)
        if folder.exists() and not folder.is_dir():
            raise VcsimError(f"reference folder {folder} exists and is not a folder")
        staged = self._stage(folder, "reference folder", Path.mkdir)
        self._claims.append(_Claim(folder, staged, "references", names=tuple(names), existed=folder.exists()))
        return staged

    # ---- commit and discard -------------------------------------------------------------------
    def _recheck(self, claim: _Claim) -> None:
        """The claim's checks once more, at the end of the run: has anything changed on disk since?"""
        target = claim.target
        if claim.mode in ("file", "in-folder") and claim.staged.stat().st_size == 0:
            raise VcsimError(f"internal error: the output {target} was claimed but not written")
        if claim.mode == "file":
            self._check_file(target, claim.kind, again=not claim.existed)
        elif claim.mode == "folder" and (target.exists() or target.is_symlink()):
            if target.is_symlink() or not target.is_dir():
                raise VcsimError(f"output folder {target} was replaced by a file while the run went; nothing written")
            self._check_replaceable(target, _listing(claim.staged), again=True)
        elif claim.mode == "into" and (target.exists() or target.is_symlink()):
            if target.is_symlink() or not target.is_dir():
                raise VcsimError(f"output folder {target} was replaced by a file while the run went; nothing written")
            self._check_into(target, _listing(claim.staged), claim.force, again=True)

    def commit(self) -> None:
        """Check every claim again, then move everything into place."""
        for claim in self._claims:
            self._recheck(claim)
        for claim in self._claims:
            if claim.mode == "file":
                _normal_permissions(claim.staged, 0o666)
                os.replace(claim.staged, claim.target)
            elif claim.mode == "folder":
                self._replace_folder(claim)
            elif claim.mode in ("into", "references"):
                self._add_files(claim, stamped=claim.mode == "into")

    def _replace_folder(self, claim: _Claim) -> None:
        """Put the staged folder in place; of an existing one, remove only vcsim's own files."""
        target, staged = claim.target, claim.staged
        new = {name: _sha256(staged / name) for name in _listing(staged)}
        for name in new:
            _normal_permissions(staged / name, 0o666)
        if not target.exists():
            _write_stamp(staged, new)
            staged.rename(target)
            return
        stamp = read_stamp(target)
        entries = _entries(target)
        own = [name for name in entries if _is_own(target, name, stamp)]
        kept = [name for name in entries if name not in own]
        for name in own:
            (target / name).unlink()
        for name in own:                              # the sub-folders vcsim's files lived in, if now empty
            for parent in (target / name).parents:
                if parent == target:
                    break
                with contextlib.suppress(OSError):
                    parent.rmdir()
        for name in new:
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(staged / name, target / name)
        _write_stamp(target, new)
        if kept:
            self.notes.append(f"kept {_shown(kept)} in {target}: saved there while the run went, not vcsim's")

    def _add_files(self, claim: _Claim, stamped: bool) -> None:
        target, staged = claim.target, claim.staged
        if not _listing(staged):                      # nothing written: no new, empty folder either
            return
        if not target.exists():
            target.mkdir()
            _normal_permissions(target, 0o777)
        listed = {k: v for k, v in (read_stamp(target) or {}).items() if (target / k).is_file()}
        for name in _listing(staged):
            listed[name] = _sha256(staged / name)
            _normal_permissions(staged / name, 0o666)
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(staged / name, target / name)
        if stamped:
            _write_stamp(target, listed)

    def discard(self) -> None:
        """Remove the staging folders (everything not committed)."""
        for staging in self._staging.values():
            shutil.rmtree(staging, ignore_errors=True)
        self._staging.clear()


def public_path(text: str) -> str:
    """A path as the user named it: a staging folder's component (``.vcsim-…/``) dropped."""
    parts = Path(text).parts
    return str(Path(*[p for p in parts if not p.startswith(STAGING_PREFIX)])) if parts else text


# ---- strict JSON ---------------------------------------------------------------------------------------

NULL_MEANINGS = {    # what an infinite value of a key means (keys matched whole, then by suffix)
    "noise_floor_psnr_db": "the render's variance is 0 in every judged cell",
    "agreement_psnr_db": "the rendered and predicted images are identical over the judged cells (MSE 0)",
    "psnr_db": "identical to the reference over the judged cells (MSE 0)",
}


def json_safe(data, reasons: dict | None = None, where: str = ""):
    """``data`` with every non-finite float replaced by None (JSON has no Infinity or NaN).

    Each replacement is recorded in ``reasons`` as ``{"key.path": "+inf" | "-inf" | "nan"}``, an
    infinity with what it means for keys of :data:`NULL_MEANINGS` (``"+inf: identical ..."``).
    """
    if isinstance(data, float) and not math.isfinite(data):
        if reasons is not None:
            kind = "nan" if math.isnan(data) else ("+inf" if data > 0 else "-inf")
            key = where.rsplit(".", 1)[-1]
            meaning = NULL_MEANINGS.get(key) or next((text for suffix, text in NULL_MEANINGS.items()
                                                      if key.endswith(suffix)), None)
            reasons[where] = f"{kind}: {meaning}" if meaning and kind == "+inf" else kind
        return None
    if isinstance(data, dict):
        return {k: json_safe(v, reasons, f"{where}.{k}" if where else str(k)) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_safe(v, reasons, f"{where}[{i}]") for i, v in enumerate(data)]
    if hasattr(data, "tolist") and hasattr(data, "dtype"):     # NumPy scalars and arrays
        return json_safe(data.tolist(), reasons, where)
    if isinstance(data, Path):
        return str(data)
    return data


def json_text(data) -> str:
    """Strict JSON of ``data``; non-finite numbers become null, listed under ``"null_because"``.

    E.g. a PSNR of two identical images is +inf: ``"psnr_db": null`` and
    ``"null_because": {"prefiltered.psnr_db": "+inf: identical to the reference ... (MSE 0)"}``.
    """
    reasons: dict[str, str] = {}
    clean = json_safe(data, reasons)
    if reasons and isinstance(clean, dict):
        clean["null_because"] = reasons
    return json.dumps(clean, indent=2, allow_nan=False)
