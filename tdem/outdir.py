"""Output folders (docs/user-guide.md, "The run folder"): which folders a run may write into, the marker that makes a
folder a tdem run folder, the lock that keeps a second run out, and --overwrite.

A run writes only into a missing or empty folder, into a folder holding an earlier tdem run of
the same scene with ``resume``, or of any scene with ``overwrite`` (then only tdem's own files are
removed, never through a symbolic link). Everything else is refused with a TdemError (exit 2).

The marker ``OUT/.tdem-run.json`` is written when a run claims the folder and rewritten with
``"finished": true`` as the very last step of its write-out, so that a folder's state can be read
from its files (``folder_state``): missing, empty, foreign, started, resumable or finished.
The lock is ``fcntl.flock`` on ``OUT/.tdem.lock``; the holder writes its pid into it and empties
it again when it lets go.
"""
from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path

from .errors import TdemError

log = logging.getLogger(__name__)

MARKER = ".tdem-run.json"
LOCK = ".tdem.lock"
CHECKPOINT = "checkpoint.npz"
OWN_FILES = ("summary.json", "curve.csv", "cracks.csv", CHECKPOINT, "lattice.npz", "tdem.pvd",
             MARKER, "reactions.csv", "scene.json", "crack_widths.csv", "crack_stages.csv",
             "report.html", "crack_cover.csv", "crack_cover_stages.csv")
# the names tdem writes in its folders, as regular expressions (a user's own files beside them,
# cracks_mine.png or extra.vtu, are never removed)
OWN_FOLDERS = {"snapshots": (r"snapshot_[0-9]{7}\.npz",),
               "vtu": (r"particles_[0-9]{7}\.vtu", r"cracks_[0-9]{7}\.vtu"),
               "renders": (r"cracks_(?:[0-9]+|final)\.png", r"curve\.png", r"cracks_3d\.html")}
TEMP_SUFFIX = r"\.[a-z0-9_]{8}"          # tempfile.mkstemp's random part (io.atomic_write)
MODES = ("new", "resume", "overwrite")
STATES = ("missing", "empty", "foreign", "started", "resumable", "finished")


def _temp_patterns(patterns) -> list[str]:
    """Temporary files of tdem's atomic writes: ``.<name>.<random>`` beside ``<name>``."""
    return [rf"\.{p}{TEMP_SUFFIX}" for p in patterns]


OWN_NAMES = tuple(re.escape(name) for name in OWN_FILES)
# what a run killed while writing its first marker leaves of it: with the lock, no run yet
_MARKER_TEMP = re.compile(_temp_patterns([re.escape(MARKER)])[0])


# ----------------------------------------------------------------------------- reading a folder
def read_marker(out: Path) -> dict | None:
    """The marker's content, or None when the folder has no (readable) marker."""
    path = Path(out) / MARKER
    if path.is_symlink() or not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("tdem") == "run folder" else None


def folder_state(out: str | Path) -> str:
    """What ``out`` holds: one of STATES.

    ``started``: a tdem run that wrote no checkpoint yet (it can only be overwritten);
    ``resumable``: a tdem run with a checkpoint; ``finished``: a run whose write-out completed.
    """
    out = Path(out)
    if not out.exists() and not out.is_symlink():
        return "missing"
    if not out.is_dir():
        return "foreign"
    entries = {p.name for p in out.iterdir() if not _MARKER_TEMP.fullmatch(p.name)} - {LOCK}
    if not entries:
        return "empty"
    marker = read_marker(out)
    if marker is None:
        return "foreign"
    if marker.get("finished") is True:
        return "finished"
    return "resumable" if (out / CHECKPOINT).is_file() else "started"


def holder(out: Path) -> int | None:
    """Pid of the process that holds the lock of ``out`` (0 if it wrote none), None if free."""
    path = Path(out) / LOCK
    if path.is_symlink() or not path.is_file():
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return _pid_in(fd)
    finally:
        os.close(fd)
    return None


def _pid_in(fd: int) -> int:
    text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    return int(text) if text.isdigit() else 0


def busy(out: Path, pid: int) -> TdemError:
    who = f"pid {pid}" if pid else "a process"
    return TdemError(str(out), "-o", f"another tdem run ({who}) is writing into this folder",
                     str(out))


# ----------------------------------------------------------------------------- the checks
def check(out: str | Path, scene_name: str, mode: str = "new", locked: bool = False) -> str:
    """Refuse (TdemError) an ``out`` that a run in ``mode`` (one of MODES) must not write into;
    returns the folder's state. Writes nothing. ``locked``: the caller holds the lock."""
    try:
        return _check(Path(out), scene_name, mode, locked)
    except (OSError, ValueError) as exc:          # a NUL byte, a name too long, no access
        raise TdemError(str(out), "-o", f"unusable output path ({exc})", str(out)) from None


def _check(out: Path, scene_name: str, mode: str, locked: bool) -> str:
    if "\0" in str(out):
        raise ValueError("embedded null byte")
    if out.exists() and not out.is_dir():
        raise TdemError(str(out), "-o", "exists and is not a folder", str(out))
    if out.is_symlink() and not out.exists():
        raise TdemError(str(out), "-o", "is a symbolic link to nothing (tdem neither writes nor "
                        "creates folders through links)", str(out))
    pid = None if locked else holder(out)
    if pid is not None:
        raise busy(out, pid)
    if not out.exists():
        check_creatable(out)
    state = folder_state(out)
    if state == "foreign":
        why = f"its {MARKER} is not one tdem wrote" if (out / MARKER).exists() else f"no {MARKER}"
        raise TdemError(str(out), "-o", f"not empty and not a tdem run folder ({why}): tdem "
                        "writes only into a new or empty folder", str(out))
    if mode == "resume":
        _check_resume(out, state, scene_name)
    elif mode == "new" and state not in ("missing", "empty"):
        other = (read_marker(out) or {}).get("scene")
        if other != scene_name:
            raise TdemError(str(out), "-o", f"holds a tdem run of another scene ({other!r}): "
                            "replace it with --overwrite", str(out))
        raise TdemError(str(out), "-o", "holds an earlier tdem run: continue it with --resume "
                        "or replace it with --overwrite", str(out))
    return state


def check_creatable(out: Path) -> None:
    """A missing ``out`` must have a writable folder as its nearest existing ancestor (a path
    under a regular file is refused here too)."""
    parent = out.absolute().parent
    while not parent.exists() and not parent.is_symlink():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise TdemError(str(out), "-o", f"cannot create the output folder ({parent} is not a "
                        "writable folder)", str(out))


def _check_resume(out: Path, state: str, scene_name: str) -> None:
    """A resume needs a run of this scene, or nothing yet: a run killed before it wrote its
    folder ("missing", "empty") or its first checkpoint ("started") resumes from the start
    (tdem.run.run_scene)."""
    if state in ("missing", "empty"):
        return
    marker = read_marker(out)
    if marker.get("scene") != scene_name:
        raise TdemError(str(out), "--resume", f"the folder holds a run of another scene "
                        f"({marker.get('scene')!r}, not {scene_name!r})", str(out))
    for name in (*OWN_FILES, *OWN_FOLDERS):
        if (out / name).is_symlink():
            raise TdemError(str(out / name), "--resume", "is a symbolic link: tdem neither "
                            "writes nor deletes through links", os.readlink(out / name))


# ----------------------------------------------------------------------------- changing a folder
def remove_own_files(out: Path, temps_only: bool = False) -> None:
    """Remove tdem's own files in ``out`` (only its temporary files with ``temps_only``).

    Symbolic links in tdem's places are removed as links, never followed; a folder of tdem's
    is removed only when nothing but tdem's files was in it.
    """
    out = Path(out)
    top = _temp_patterns(OWN_NAMES) + ([] if temps_only else list(OWN_NAMES))
    _unlink_matching(out, top)
    for folder, patterns in OWN_FOLDERS.items():
        path = out / folder
        if path.is_symlink():
            if not temps_only:
                path.unlink()
            continue
        if not path.is_dir():
            continue
        _unlink_matching(path, _temp_patterns(patterns) + ([] if temps_only else list(patterns)))
        if not temps_only and not any(path.iterdir()):
            path.rmdir()


def _unlink_matching(folder: Path, patterns: list[str]) -> None:
    """Remove the files (and links) of ``folder`` whose whole name matches one of the regular
    expressions."""
    names = re.compile("|".join(f"(?:{p})" for p in patterns))
    for f in folder.iterdir():
        if names.fullmatch(f.name) and (f.is_symlink() or f.is_file()):
            f.unlink()


def own_file(folder: str, name: str) -> bool:
    """Whether ``name`` in tdem's ``folder`` (a key of OWN_FOLDERS) is a file tdem writes."""
    return any(re.fullmatch(p, name) for p in OWN_FOLDERS[folder])


def write_marker(out: Path, scene_name: str, finished: bool = False, **extra) -> None:
    """(Re)write the marker atomically; ``extra`` keys are kept only while the run is open."""
    from .io import atomic_write
    data = {"tdem": "run folder", "scene": scene_name, "finished": finished}
    if not finished:
        data.update(extra)
    atomic_write(Path(out) / MARKER, json.dumps(data, indent=2) + "\n")


@dataclass
class Claim:
    """A run's hold on its output folder (see ``claim``)."""

    out: Path
    fd: int
    created: bool          # the folder did not exist before
    new_lock: bool = False  # nor did its lock file

    def release(self) -> None:
        """Let go of the lock (the lock file stays, emptied)."""
        if self.fd < 0:
            return
        os.ftruncate(self.fd, 0)
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = -1

    def abandon(self) -> None:
        """Undo the claim of a run refused after it started: tdem's files go, and the folder
        too when this run created it."""
        remove_own_files(self.out)
        self.release()
        if self.new_lock:
            (self.out / LOCK).unlink(missing_ok=True)
        if self.created:
            try:
                self.out.rmdir()
            except OSError:
                pass

    def __enter__(self) -> "Claim":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def claim(out: str | Path, scene_name: str, mode: str = "new") -> Claim:
    """Create ``out`` if needed, take its lock, check it again under the lock, then prepare it
    for ``mode``: temporary files of an interrupted run go; ``overwrite`` removes tdem's own
    files; ``new`` and ``overwrite`` write a fresh marker.

    Raises
    ------
    TdemError
        ``out`` cannot be created or locked, another run holds it, or ``check`` refuses it.
    """
    out = Path(out)
    state = check(out, scene_name, mode)
    new_lock = not (out / LOCK).exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
    except OSError as exc:
        raise TdemError(str(out), "-o", f"cannot create the output folder ({exc.strerror})",
                        str(out)) from None
    held = Claim(out, fd, state == "missing", new_lock)
    try:
        _lock(held)
        if check(out, scene_name, mode, locked=True) not in ("missing", "empty") and \
                mode == "overwrite":
            log.info("replacing the earlier tdem run in %s", out)
        remove_own_files(out, temps_only=mode == "resume")
        if mode != "resume":
            write_marker(out, scene_name)
    except BaseException:
        held.release()
        raise
    return held


def _lock(held: Claim) -> None:
    try:
        fcntl.flock(held.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise
        pid = _pid_in(held.fd)
        os.close(held.fd)
        held.fd = -1
        raise busy(held.out, pid) from None
    os.ftruncate(held.fd, 0)
    os.pwrite(held.fd, f"{os.getpid()}\n".encode(), 0)


def remove_renders(out: Path) -> None:
    """Remove tdem's pictures in ``out/renders`` (before a write-out renders anew)."""
    path = Path(out) / "renders"
    if path.is_dir() and not path.is_symlink():
        _unlink_matching(path, list(OWN_FOLDERS["renders"]))
