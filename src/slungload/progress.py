"""Progress bars on stderr for the commands that run longer than a few seconds.

:func:`progress_bar` is a tqdm bar on stderr that says what is being done (its
description) and how much is left (count, rate and estimated time to go); disabled it is
tqdm's no-op bar, so callers update it unconditionally. The command line enables it only
when stderr is a terminal and neither ``--quiet`` nor ``--json`` is given.
"""

from __future__ import annotations

import sys

__all__ = ["progress_bar"]


def progress_bar(total: float | None, desc: str, unit: str, *, enabled: bool,
                 leave: bool = False):  # fmt: skip
    """A tqdm bar of ``total`` ``unit`` (e.g. simulated s, runs, frames) on stderr,
    labelled ``desc``; a no-op bar unless ``enabled``. Use as a context manager or
    ``close()`` it."""
    from tqdm import tqdm

    if isinstance(total, float) and total.is_integer():
        total = int(total)  # "12/150", not "12/150.0"
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=not enabled,
                leave=leave, dynamic_ncols=True, smoothing=0.1)
