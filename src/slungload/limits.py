"""Stated ranges of numeric command-line options, and memory estimates checked before
allocating.

:class:`Limit` is an argparse ``type``: it parses one number and rejects it, in one line
naming the option, the value and the range, unless it is finite and in range.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from dataclasses import dataclass

__all__ = ["LIMITS", "Limit", "OneLineParser", "one_line", "MAX_DURATION_S",
           "RUN_BYTES_PER_TICK", "CAMPAIGN_BYTES_PER_RUN", "memory_budget_bytes", "memory_problem",
           "format_bytes"]  # fmt: skip

MAX_DURATION_S = 86400.0
"""Longest simulated run the command line accepts, s (a day; memory is checked too)."""
RUN_BYTES_PER_TICK = 2048
"""Estimated memory of one 100 Hz tick of a closed-loop run (series, noise, wind), B."""
CAMPAIGN_BYTES_PER_RUN = 4096
"""Estimated memory of one planned campaign run (plan entry, table rows), B."""


@dataclass(frozen=True)
class Limit:
    """A numeric option's range [lo, hi] (``lo_open``/``hi_open``: exclusive) in ``unit``;
    ``integer``: whole numbers only. Call it on the option's text (argparse ``type``)."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False

    def describe(self) -> str:
        """The range as text, e.g. ``(0, 86400] s``."""
        def num(x: float) -> str:
            return f"{int(x)}" if self.integer or float(x).is_integer() else f"{x:g}"

        text = (f"{'(' if self.lo_open else '['}{num(self.lo)}, "
                f"{num(self.hi)}{')' if self.hi_open else ']'}")  # fmt: skip
        return f"{text} {self.unit}".rstrip()

    def check(self, value: float) -> bool:
        """Whether ``value`` is finite and in range."""
        if not math.isfinite(value):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below

    def __call__(self, text: str) -> float | int:
        kind = "a whole number" if self.integer else "a finite number"
        try:
            value: float | int = int(text) if self.integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"= {text!r}: must be {kind} in "
                                             f"{self.describe()}") from None  # fmt: skip
        if not self.check(value):
            raise argparse.ArgumentTypeError(f"= {text}: must be {kind} in {self.describe()}")
        return value


def one_line(text) -> str:
    """``text`` with its white space (newlines included) folded to single spaces."""
    return " ".join(str(text).split())


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line (``PROG: error: ...``, a
    :class:`Limit`'s as ``--option = value: ...``) and exits 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        message = re.sub(r"^argument ([^:]+): = ", r"\1 = ", message)  # a Limit's message
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def memory_budget_bytes() -> int:
    """Half of the memory available now (``MemAvailable``, else all physical memory), B."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024 // 2
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 8 * 1024**3


def format_bytes(n: float) -> str:
    """``n`` bytes as ``12.3 GiB`` (up to EiB, then in powers of ten)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if abs(n) < 1024 or unit == "EiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} EiB"  # pragma: no cover


def memory_problem(need_bytes: float, what: str) -> str | None:
    """Why ``what`` (needing ``need_bytes``) does not fit the memory budget, or None."""
    budget = memory_budget_bytes()
    if need_bytes <= budget:
        return None
    return (f"{what} needs about {format_bytes(need_bytes)} of memory, more than the "
            f"{format_bytes(budget)} allowed (half of the memory free now)")


LIMITS: dict[str, Limit] = {
    "--gamma-bar": Limit(-1000.0, 1000.0, "m"),
    "--payload-mass": Limit(0.01, 1e4, "kg"),
    "--cable-length": Limit(0.1, 1000.0, "m"),
    "--vehicle-mass": Limit(0.1, 1e4, "kg"),
    "--g": Limit(0.1, 100.0, "m/s^2"),
    "--drag": Limit(0.0, 1e6, "N m s/rad"),
    "--dt": Limit(1e-4, 10.0, "s"),
    "--attitude": Limit(-90.0, 90.0, "deg", lo_open=True, hi_open=True),
    "--attitude2": Limit(-90.0, 90.0, "deg", lo_open=True, hi_open=True),
    "--disturbance": Limit(-1e5, 1e5, "N"),
    "--disturbance2": Limit(-1e5, 1e5, "N"),
    "--rel-tol": Limit(0.0, 1.0, lo_open=True),
    "--seed": Limit(0, 2**32 - 1, integer=True),
    "--duration": Limit(0.0, MAX_DURATION_S, "s", lo_open=True),
    "--betas": Limit(0.0, 1.0, lo_open=True),
    "--seeds": Limit(1, 1000, integer=True),
    "--workers": Limit(1, 1024, integer=True),
    "--fps": Limit(1, 60, "frames/s", integer=True),
    "--speed": Limit(0.01, 100.0, "simulated s per real s"),
    "--maxiter": Limit(0, 1000, integer=True),
    "--popsize": Limit(1, 100, integer=True),
    "--refine": Limit(0, 10000, integer=True),
    "--sweep-points": Limit(0, 100, integer=True),
    "--mpc-zeta-max": Limit(0.0, 45.0, "deg", lo_open=True),
    "--target-damping": Limit(0.0, 1.0, lo_open=True),
    "--zeta-max": Limit(0.0, 45.0, "deg", lo_open=True, hi_open=True),
    "--intervals": Limit(10, 1000, integer=True),  # optimal.bound.MIN_INTERVALS
}
"""The stated range of every numeric option (the README's "Limits and exit codes")."""
