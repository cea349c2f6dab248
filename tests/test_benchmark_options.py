"""The speed benchmarks' numeric options: out of range is exit 2 with one line naming the
option, the value and the range, before anything is timed (a zero count crashed in a
median of nothing or wrote NaN into --json; a bad duration was a traceback)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


WHOLE = "must be a whole number in [1, 100]"


@pytest.mark.parametrize("script, argv, shown", [
    ("closed_loop_speed.py", ["--repeats", "0"], f"--repeats = 0: {WHOLE}"),
    ("mpc_speed.py", ["--duration", "-1"], "--duration = -1: must be a finite number in "
     "[1, 3600] s"),
    ("nmpc_speed.py", ["--loops", "0"], f"--loops = 0: {WHOLE}"),
])  # fmt: skip
def test_bad_counts_and_durations_are_one_line_exit_2(script, argv, shown):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *argv, "--json"],
                          capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [f"{script}: error: {shown}"]
