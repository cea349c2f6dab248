"""Input files read safely: a regular file, at most :data:`MAX_TEXT_BYTES`, UTF-8 text.

Every text file the tool reads (scenario, profile, PX4 parameter file, campaign file, a
results directory's TOML and JSON) goes through :func:`read_text`, so a device, a FIFO, a
directory, a huge or a binary file is refused in one line naming the file and what was
expected, before anything is allocated for it. :func:`shorten` cuts a value quoted in a
message.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ["MAX_TEXT_BYTES", "MAX_QUOTED_CHARS", "InputFileError", "check_regular_file",
           "load_series", "read_text", "shorten"]  # fmt: skip

MAX_TEXT_BYTES = 1024 * 1024
"""Largest text input accepted, B (1 MiB: a full PX4 parameter dump is about 30 KiB, the
largest scenario or campaign file a few KiB; 30x headroom, and small enough to read whole)."""
MAX_QUOTED_CHARS = 80
"""Longest value quoted in an error message before it is cut (``...`` appended)."""


_ZIP_MAGIC = b"PK\x03\x04"


class InputFileError(ValueError):
    """An input file that is not a regular, readable, small enough UTF-8 text file, or a
    damaged one (bad input: the command line exits 2; :func:`slungload.params.read_toml`
    turns it into a ParameterError)."""


def shorten(value: object, limit: int = MAX_QUOTED_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters plus ``...`` when longer."""
    text = value if isinstance(value, str) and value.startswith("'") else repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _where(path: str | Path, what: str | None) -> str:
    """``what = 'path'``, or the path alone when ``what`` is None."""
    return f"{what} = {shorten(str(path))}" if what else shorten(str(path), 200).strip("'")


def check_regular_file(path: str | Path, what: str | None,
                       limit: int | None = MAX_TEXT_BYTES) -> Path:  # fmt: skip
    """``path`` if it is an existing regular file of at most ``limit`` bytes (None: any
    size), else :class:`InputFileError` naming ``what`` (an option or field; None: the
    path alone) and the path."""
    p = Path(path)
    shown = _where(path, what)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise InputFileError(f"{shown}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise InputFileError(f"{shown}: is {kind}; expected a text file")
    if limit is not None and st.st_size > limit:
        raise InputFileError(f"{shown}: {st.st_size} bytes, more than the "
                             f"{limit} B limit for an input file")  # fmt: skip
    return p


def read_text(path: str | Path, what: str | None, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (at most ``limit`` bytes); anything
    else is an :class:`InputFileError` naming ``what``, the path and what was expected."""
    p = check_regular_file(path, what, limit)
    shown = _where(path, what)
    try:
        with open(p, "rb") as f:
            data = f.read(limit + 1)  # a file growing meanwhile is still bounded
    except OSError as exc:
        raise InputFileError(f"{shown}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise InputFileError(f"{shown}: more than the {limit} B limit for an "
                             "input file")  # fmt: skip
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{shown}: not UTF-8 text (byte {exc.start})") from None


def load_series(path: str | Path, what: str | None = None) -> dict:
    """The arrays of a series file (``series-pc-*.npz``) of a results directory, never
    through pickle. A missing, non-regular, too large (beyond the memory budget),
    truncated or otherwise damaged file is an error naming it (``what``: how to
    name it, default the path). Raises :class:`InputFileError`."""
    import numpy as np

    from slungload.limits import memory_budget_bytes

    shown = what or str(path)
    p = check_regular_file(path, None, limit=memory_budget_bytes())
    try:
        with open(p, "rb") as f:
            magic = f.read(4)
        if magic != _ZIP_MAGIC:
            raise ValueError("not a NumPy .npz archive")
        with np.load(p, allow_pickle=False) as npz:
            out = {name: npz[name] for name in npz.files}
    except Exception as exc:  # zipfile.BadZipFile, EOFError, ValueError, zlib.error, ...
        raise InputFileError(f"{shown}: damaged series file, cannot be read "
                             f"({type(exc).__name__}: {str(exc)[:80]})") from None
    for name, arr in out.items():
        if arr.dtype.kind not in "biuf":
            raise InputFileError(f"{shown}: damaged series file ({name} holds "
                                 f"{arr.dtype} data, not numbers)")  # fmt: skip
    return out
