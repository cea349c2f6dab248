"""Ctrl-C handled the same at any moment: exit 130, one line, nothing half-written.

:func:`install` replaces Python's SIGINT handler by an :class:`InterruptGuard` (the very
first thing the command line does, before the heavy imports). The guard counts every
SIGINT and, while armed, raises :class:`KeyboardInterrupt` in the main thread, as Python's
own handler does. It also remembers what the command committed (results directories
renamed into place, :func:`committed`): an interrupt that a library swallowed (one raised
inside a weakref callback or a finaliser, which Python drops; the guard's
:func:`sys.unraisablehook` keeps it from printing "Exception ignored in ...", and keeps
quiet too about the errors that follow it in finalisers and callbacks, such as a library
whose bookkeeping the interrupt cut short), or one that
comes after the results were renamed into place, still ends the command as interrupted,
and the commits are rolled back (the new directory removed, the replaced one restored),
so exit 130 always means nothing was written. :func:`finish` decides the exit status with
SIGINT blocked and ends the process without the interpreter's finalisation (where a late
SIGINT would print "Exception ignored in ..." noise).
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

__all__ = ["InterruptGuard", "install", "current", "committed", "finish", "exit_now",
           "raise_if_interrupted"]


class InterruptGuard:
    """The SIGINT handler: ``count`` interrupts seen; raises while ``armed``."""

    def __init__(self) -> None:
        self.count = 0
        self.armed = True
        self.previous = signal.default_int_handler  # the handler install() replaced
        self.previous_hook = sys.unraisablehook  # the hook install() replaced
        self._rollbacks: list[Callable[[], None]] = []
        self._confirms: list[Callable[[], None]] = []

    def __call__(self, signum, frame) -> None:
        self.count += 1
        if self.armed and self.count == 1:
            raise KeyboardInterrupt

    def disarm(self) -> None:
        """From now on interrupts are only counted."""
        self.armed = False

    def on_rollback(self, undo: Callable[[], None], confirm: Callable[[], None]) -> None:
        """Register a commit: ``undo`` runs if the command ends interrupted, ``confirm``
        (e.g. removing the replaced directory) if it ends otherwise."""
        self._rollbacks.append(undo)
        self._confirms.append(confirm)

    def settle(self, interrupted: bool) -> None:
        """Roll the commits back (``interrupted``) or confirm them, newest first."""
        actions, self._rollbacks, self._confirms = (
            (self._rollbacks if interrupted else self._confirms), [], [])
        for act in reversed(actions):
            act()


def install() -> InterruptGuard:
    """The installed guard, installing one if SIGINT has another handler (main thread
    only; elsewhere a guard that is not installed)."""
    found = current()
    if found is not None:
        return found
    guard = InterruptGuard()
    if threading.current_thread() is threading.main_thread():
        guard.previous = signal.signal(signal.SIGINT, guard)
        guard.previous_hook = sys.unraisablehook
        sys.unraisablehook = _quiet_about_interrupts(guard.previous_hook)
    return guard


def _quiet_about_interrupts(previous):
    """An unraisable-exception hook that drops the guard's own KeyboardInterrupt raised
    inside a finaliser or a weakref callback (the guard has counted it, so the command
    still ends as interrupted), and once an interrupt is counted every other unraisable
    exception too: the command ends as interrupted with its results rolled back, and an
    error in a finaliser or callback after that is the interrupt's doing (e.g. matplotlib's
    callback registry, cut off half-way by the KeyboardInterrupt, raising KeyError when a
    figure is collected). Before any interrupt, every other one goes to ``previous``."""

    def hook(unraisable) -> None:
        guard = current()
        if guard is not None and (guard.count
                                  or isinstance(unraisable.exc_value, KeyboardInterrupt)):
            return
        previous(unraisable)

    return hook


def current() -> InterruptGuard | None:
    """The installed guard, or None."""
    try:
        handler = signal.getsignal(signal.SIGINT)
    except ValueError:  # pragma: no cover - not the main interpreter
        return None
    return handler if isinstance(handler, InterruptGuard) else None


def raise_if_interrupted() -> None:
    """Raise :class:`KeyboardInterrupt` if the installed guard, still armed, has counted an
    interrupt: one that a library swallowed would otherwise leave a long loop running to its
    end. Long loops (the simulation's ticks) call it now and then; cheap, no guard no-op."""
    guard = current()
    if guard is not None and guard.armed and guard.count:
        raise KeyboardInterrupt


def committed(out: Path, replaced: Path | None) -> bool:
    """Register that results were renamed into ``out`` (``replaced``: where the earlier
    results at ``out`` were moved, or None). Returns False when no guard is installed
    (the caller then removes ``replaced`` itself)."""
    guard = current()
    if guard is None:
        return False

    def undo() -> None:
        shutil.rmtree(out, ignore_errors=True)
        if replaced is not None and replaced.exists():
            os.replace(replaced, out)

    def confirm() -> None:
        if replaced is not None:
            shutil.rmtree(replaced, ignore_errors=True)

    guard.on_rollback(undo, confirm)
    return True


def finish(guard: InterruptGuard, code: int, report: Callable[[str], None], *,
           exiting: bool = False) -> int:
    """The exit status of a command that returned ``code``: with SIGINT blocked, an
    interrupt counted at any point makes it 130 (commits rolled back, one line through
    ``report`` unless ``code`` is already 130, i.e. reported). ``exiting``: the process
    ends next (:func:`exit_now`), so SIGINT stays blocked; otherwise (a command run in
    process) the mask and the previous handler are restored."""
    guard.disarm()
    mask = hasattr(signal, "pthread_sigmask") and (
        threading.current_thread() is threading.main_thread())
    if mask:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        if signal.SIGINT in signal.sigpending():
            guard.count += 1
    interrupted = guard.count > 0
    guard.settle(interrupted)
    if interrupted and code != 130:
        report("interrupted")
        code = 130
    if not exiting and current() is guard:
        if mask:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, guard.previous)
        sys.unraisablehook = guard.previous_hook
    return code


def exit_now(code: int) -> None:
    """Flush the standard streams and end the process with ``code`` at once (no
    interpreter finalisation)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
