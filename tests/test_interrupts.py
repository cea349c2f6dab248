"""slungload.interrupts: the SIGINT guard, rollback of committed results, the debug switch."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from slungload import interrupts
from slungload.output_dir import results_dir


@pytest.fixture
def guard():
    previous, hook = signal.getsignal(signal.SIGINT), sys.unraisablehook
    g = interrupts.install()
    yield g
    signal.signal(signal.SIGINT, previous)
    sys.unraisablehook = hook


def test_a_commit_is_rolled_back_when_an_interrupt_came_after_it(guard, tmp_path):
    with results_dir(tmp_path / "old", "run") as tmp:
        (tmp / "a.txt").write_text("earlier results")
    guard.settle(False)  # that command ended normally
    with results_dir(tmp_path / "old", "run", overwrite=True) as tmp:
        (tmp / "a.txt").write_text("new results")
    assert (tmp_path / "old" / "a.txt").read_text() == "new results"
    guard.count = 1  # a Ctrl-C after the rename (or one a library swallowed)
    said = []
    assert interrupts.finish(guard, 0, said.append) == 130 and said == ["interrupted"]
    assert (tmp_path / "old" / "a.txt").read_text() == "earlier results"  # restored
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]  # nothing beside it


def test_a_normal_end_confirms_and_removes_the_replaced_directory(guard, tmp_path):
    for text in ("first", "second"):
        with results_dir(tmp_path / "d", "run", overwrite=True) as tmp:
            (tmp / "a.txt").write_text(text)
    assert interrupts.finish(guard, 0, print) == 0
    assert (tmp_path / "d" / "a.txt").read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]
    assert signal.getsignal(signal.SIGINT) is not guard  # the previous handler is back


def test_a_swallowed_interrupt_stops_the_commit(guard, tmp_path):
    guard.count = 1
    with pytest.raises(KeyboardInterrupt), results_dir(tmp_path / "d", "run") as tmp:
        (tmp / "a.txt").write_text("x")
    assert list(tmp_path.iterdir()) == []


_INTERRUPT_IN_A_FINALISER = """
import os, signal, sys
from slungload import interrupts
guard = interrupts.install()
class Finalised:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10000):  # the handler runs here, inside the finaliser
            pass
item = Finalised()
del item
print("went on", file=sys.stderr)
code = interrupts.finish(guard, 0, lambda m: print("slungload:", m, file=sys.stderr),
                         exiting=True)
interrupts.exit_now(code)
"""


def test_an_interrupt_inside_a_finaliser_ends_interrupted_without_noise():
    """Python drops an exception raised in a finaliser and prints "Exception ignored
    in ..."; the guard's hook keeps that quiet and the command still ends as interrupted."""
    got = subprocess.run([sys.executable, "-c", _INTERRUPT_IN_A_FINALISER],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert got.returncode == 130
    assert got.stderr.splitlines() == ["went on", "slungload: interrupted"]


_AN_ERROR_LEFT_BY_AN_INTERRUPT = """
import os, signal, sys
from slungload import interrupts
guard = interrupts.install()
registry = {0: "callback"}
class Half:  # a library's bookkeeping that the interrupt cut off half-way
    def __del__(self):
        del registry[0]
try:
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(10000):
        pass
except KeyboardInterrupt:
    registry.clear()
first, second = Half(), Half()
del first, second  # the second finaliser raises KeyError: 0
code = interrupts.finish(guard, 130, lambda m: print("slungload:", m, file=sys.stderr),
                         exiting=True)
print("slungload: interrupted", file=sys.stderr)
interrupts.exit_now(code)
"""


def test_an_error_left_by_an_interrupt_in_a_finaliser_is_quiet():
    """After a Ctrl-C, a finaliser that fails on the state the interrupt left (as
    matplotlib's callback registry does when a figure is collected) prints nothing: the
    command ends interrupted, with one line."""
    got = subprocess.run([sys.executable, "-c", _AN_ERROR_LEFT_BY_AN_INTERRUPT],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert got.returncode == 130
    assert got.stderr.splitlines() == ["slungload: interrupted"]


def test_other_unraisable_exceptions_still_reach_the_previous_hook(guard):
    seen = []
    hook = interrupts._quiet_about_interrupts(seen.append)

    class Unraisable:
        def __init__(self, exc):
            self.exc_value = exc

    hook(Unraisable(KeyboardInterrupt()))
    hook(Unraisable(ValueError("a real error")))
    assert [type(u.exc_value) for u in seen] == [ValueError]
    guard.count = 1  # interrupted: the command ends 130, later library errors are its echo
    hook(Unraisable(KeyError(0)))
    assert [type(u.exc_value) for u in seen] == [ValueError]
    guard.count = 0
    assert interrupts.finish(guard, 0, print) == 0
    assert sys.unraisablehook is not hook  # the hook before install() is back


def test_the_guard_raises_once_then_counts(guard):
    with pytest.raises(KeyboardInterrupt):
        guard(signal.SIGINT, None)
    guard(signal.SIGINT, None)  # a second Ctrl-C while cleaning up: counted only
    assert guard.count == 2


def test_debug_shows_the_traceback(tmp_path):
    args = [sys.executable, "-m", "slungload", "run", "nosuch.toml"]
    plain = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True)
    assert plain.returncode == 2 and len(plain.stderr.strip().splitlines()) == 1
    debug = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True,
                           env=dict(os.environ, SLUNGLOAD_DEBUG="1"))  # fmt: skip
    assert debug.returncode == 1
    assert "Traceback" in debug.stderr and "ParameterError" in debug.stderr
