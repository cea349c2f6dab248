"""Output paths: results directories marked as ours, written atomically, never a user's.

A results directory carries a manifest, :data:`MARKER` (JSON naming the tool, the kind of
results and the version). A writer may replace only a directory with that mark, and only
when asked (``overwrite``); an existing directory without it is refused unless it is
empty. Results are written into a temporary directory beside the target and renamed into
place, so an error or an interrupt leaves nothing half-written. :func:`check_dir` and
:func:`check_file` run before any computation, so a bad output path costs nothing.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import tempfile
import uuid
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

from slungload import interrupts
from slungload.params import ParameterError

__all__ = ["MARKER", "OutputPathError", "check_dir", "check_file", "is_marked",
           "read_marker", "results_dir", "mark", "open_dir", "output_file",
           "remove_created"]  # fmt: skip

MARKER = ".slungload-results.json"
TOOL = "slungload"


class OutputPathError(ParameterError):
    """An output path cannot be written (or would destroy files slungload did not write)."""


def _version() -> str:
    try:
        return metadata.version("slungload")
    except metadata.PackageNotFoundError:  # pragma: no cover - not installed
        return "unknown"


def read_marker(directory: str | Path) -> dict | None:
    """The manifest of a results directory, or None if it is not one of ours."""
    from slungload.inputs import read_text

    try:
        data = json.loads(read_text(Path(directory) / MARKER, None))
    except ValueError:  # InputFileError, a JSON error
        return None
    return data if isinstance(data, dict) and data.get("tool") == TOOL else None


def is_marked(directory: str | Path) -> bool:
    """Whether ``directory`` holds results slungload wrote (it carries the manifest)."""
    return read_marker(directory) is not None


def mark(directory: str | Path, kind: str, **extra) -> None:
    """Write the manifest into ``directory`` (``kind``: run, compare, campaign, ...)."""
    data = {"tool": TOOL, "kind": kind, "version": _version(),
            "command": " ".join(["slungload", *sys.argv[1:]]), **extra}  # fmt: skip
    (Path(directory) / MARKER).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def _nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _writable_place(path: Path, what: str) -> None:
    """Raise unless the directory that will hold ``path`` can be created and written:
    checked by trying (a probe directory created and removed in the nearest existing
    ancestor, where the results' temporary directory or its parents will be made), since
    permissions alone do not tell (a virtual file system such as /proc, a read-only
    mount, a full disk)."""
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        raise OutputPathError(f"{what} = {str(path)!r}: {str(base)!r} is not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} = {str(path)!r}: {str(base)!r} is not writable")
    try:
        probe = tempfile.mkdtemp(prefix=".slungload-probe.", dir=base)
    except OSError as exc:
        raise OutputPathError(f"{what} = {str(path)!r}: cannot create a directory in "
                              f"{str(base)!r} ({exc.strerror or exc})") from None
    try:
        os.rmdir(probe)
    except OSError as exc:  # pragma: no cover - a file system that keeps what it makes
        raise OutputPathError(f"{what} = {str(path)!r}: cannot remove a directory in "
                              f"{str(base)!r} ({exc.strerror or exc})") from None


def _refuse_link(path: Path, shown: str, what: str) -> None:
    """Refuse a target that is a symbolic link: results are renamed into place, which
    would replace the link itself, not write where it points."""
    if path.is_symlink():
        raise OutputPathError(f"{what} = {shown!r}: is a symbolic link (to "
                              f"{os.readlink(path)!r}); name the directory itself")


def check_dir(path: str | Path, kind: str, *, overwrite: bool = False, resume: bool = False,
              what: str = "--out") -> Path:  # fmt: skip
    """Check that results of ``kind`` may be written to directory ``path``; return it
    absolute. Refused (OutputPathError): an empty path, an existing file, an unwritable
    place, the current directory or one above it, a non-empty directory without the
    manifest, and a marked one unless ``overwrite`` (or ``resume``, for the same kind)."""
    if str(path).strip() == "":
        raise OutputPathError(f"{what} = {str(path)!r}: must name a directory")
    out = Path(os.path.abspath(Path(path).expanduser()))
    _refuse_link(out, str(path), what)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{what} = {str(path)!r}: exists and is not a directory")
    cwd = Path.cwd().resolve()
    if out.exists() and (out.resolve() == cwd or out.resolve() in cwd.parents):
        raise OutputPathError(f"{what} = {str(path)!r}: is the current directory or one "
                              "above it; name a new directory")  # fmt: skip
    _writable_place(out, what)
    if not out.is_dir():
        return out
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} = {str(path)!r}: is not writable")
    found = read_marker(out)
    if found is None:
        if any(out.iterdir()):
            raise OutputPathError(f"{what} = {str(path)!r}: exists and holds files slungload "
                                  f"did not write (no {MARKER}); name a new or empty "
                                  "directory")  # fmt: skip
        return out
    if resume and found.get("kind") == kind:
        return out
    if not overwrite:
        raise OutputPathError(f"{what} = {str(path)!r}: holds earlier slungload "
                              f"{found.get('kind', '')} results; pass --overwrite to "
                              "replace them")  # fmt: skip
    return out


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o777 & ~mask


def _make_parents(directory: Path) -> list[Path]:
    """Create the missing ancestors of ``directory``; return them, deepest first."""
    made = []
    for parent in [directory, *directory.parents]:
        if parent.exists():
            break
        made.append(parent)
    for d in reversed(made):
        d.mkdir()
    return made


def _remove_empty(dirs: list[Path]) -> None:
    for d in dirs:
        with contextlib.suppress(OSError):
            d.rmdir()


@contextlib.contextmanager
def results_dir(path: str | Path, kind: str, *, overwrite: bool = False,
                what: str = "--out") -> Iterator[Path]:  # fmt: skip
    """Yield a temporary directory beside ``path``; on success mark it and rename it into
    place (replacing a marked directory only with ``overwrite``); on any error or
    interrupt remove it and every parent directory it created."""
    out = check_dir(path, kind, overwrite=overwrite, what=what)
    made = _make_parents(out.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    old = None
    try:
        os.chmod(tmp, _umask_mode())
        yield tmp
        mark(tmp, kind)
        check_dir(out, kind, overwrite=overwrite, what=what)  # unchanged meanwhile
        guard = interrupts.current()
        if guard is not None and guard.count:  # an interrupt a library swallowed
            raise KeyboardInterrupt
        if out.exists():
            old = out.with_name(f".{out.name}.{uuid.uuid4().hex}.old")
            os.replace(out, old)
        os.replace(tmp, out)
        if interrupts.committed(out, old):  # the command's end removes or restores it
            old = None
    except BaseException:
        if old is not None and not out.exists():
            os.replace(old, out)
            old = None
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(made)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def open_dir(path: Path, kind: str, **extra) -> list[Path]:
    """Create the checked directory ``path`` (umask permissions) and mark it, for results
    written in place (a campaign, which resumes); return the directories created, deepest
    first ([] if it existed), for :func:`remove_created`."""
    made = _make_parents(path)
    if not is_marked(path):
        path.mkdir(exist_ok=True)
        mark(path, kind, **extra)
    return made


def remove_created(made: list[Path]) -> None:
    """Remove the directories :func:`open_dir` created, with their contents."""
    if made:
        shutil.rmtree(made[0], ignore_errors=True)
        _remove_empty(made[1:])


PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff",
                 ".webp")  # fmt: skip


def check_file(path: str | Path, *, suffixes: tuple[str, ...] = PLOT_SUFFIXES,
               overwrite: bool = False, what: str = "--plot") -> Path:  # fmt: skip
    """Check that a file may be written at ``path`` (a known suffix, an existing, writable
    directory; an existing file only with ``overwrite``); return it absolute."""
    if str(path).strip() == "":
        raise OutputPathError(f"{what} = {str(path)!r}: must name a file")
    out = Path(os.path.abspath(Path(path).expanduser()))
    _refuse_link(out, str(path), what)
    if out.is_dir():
        raise OutputPathError(f"{what} = {str(path)!r}: is a directory; name a file")
    if out.suffix.lower() not in suffixes:
        raise OutputPathError(f"{what} = {str(path)!r}: unknown format {out.suffix!r}; "
                              f"use one of {', '.join(suffixes)}")  # fmt: skip
    if not out.parent.is_dir():
        raise OutputPathError(f"{what} = {str(path)!r}: {str(out.parent)!r} is not an "
                              "existing directory")  # fmt: skip
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} = {str(path)!r}: {str(out.parent)!r} is not writable")
    if out.exists() and not overwrite:
        raise OutputPathError(f"{what} = {str(path)!r}: exists; pass --overwrite to "
                              "replace it")  # fmt: skip
    return out


@contextlib.contextmanager
def output_file(path: str | Path, *, overwrite: bool = False, what: str = "--plot",
                suffixes: tuple[str, ...] = PLOT_SUFFIXES) -> Iterator[Path]:  # fmt: skip
    """Yield a temporary path beside ``path`` (same suffix; checked as
    :func:`check_file` does); rename it into place on success, remove it on any error."""
    out = check_file(path, suffixes=suffixes, overwrite=overwrite, what=what)
    tmp = out.with_name(f".{out.stem}.{uuid.uuid4().hex}.tmp{out.suffix}")
    try:
        yield tmp
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
