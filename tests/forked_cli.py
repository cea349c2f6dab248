"""``python -m slungload.cli ARGS`` in a process of its own per call, without paying for
an interpreter start and the imports each time.

:class:`ForkedCli` starts one helper interpreter that imports the command line and the
modules its commands import, then waits for requests. For each call it forks: the child
changes to the call's directory, points its standard input at ``/dev/null`` and its
standard output and error at files of its own, and runs :mod:`slungload.cli` as
``__main__``, exactly as ``python -m slungload.cli ARGS`` does after its imports; its exit
status, stdout and stderr are the call's. Only the start-up is shared: every call still
runs in a fresh process (no state carries from one call to the next), with the SIGINT
guard, exit statuses and output of the real command line. A bad-input case then costs
milliseconds instead of an interpreter start (about 0.7 s of CPU).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

# The modules the command line's sub-commands import when they run, imported once by the
# helper so that no call pays for them.
PRELOAD = (
    "slungload.cli", "slungload.sim.results", "slungload.sim.runner",
    "slungload.sim.plausibility", "slungload.sim.context", "slungload.studies.compare",
    "slungload.studies.campaign.command", "slungload.studies.reproduce",
    "slungload.studies.fgdf_tuning", "slungload.studies.design",
    "slungload.studies.calibrate", "slungload.analysis.plots",
    "slungload.analysis.animation", "slungload.onboard.export", "slungload.model.export",
    "slungload.analysis.linear_analysis", "slungload.optimal.bound",
)

_SERVER = r"""
import importlib, json, os, runpy, signal, sys, time, traceback

for name in json.loads(sys.argv[1]):
    importlib.import_module(name)
null = os.open(os.devnull, os.O_RDONLY)
print("ready", flush=True)
for line in sys.stdin:
    req = json.loads(line)
    sys.stdout.flush(); sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the call: a fresh process from the imported state
        code = 1
        try:
            os.chdir(req["cwd"])
            for fd, path in ((1, req["stdout"]), (2, req["stderr"])):
                out = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
                os.dup2(out, fd)
                os.close(out)
            os.dup2(null, 0)
            sys.argv = ["-m", *req["args"]]
            # as in a fresh `python -m slungload.cli`: the module itself not yet imported
            # (its imports are), so that runpy executes it as __main__ without a warning
            del sys.modules["slungload.cli"]
            runpy.run_module("slungload.cli", run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            if not isinstance(exc.code, int | None):
                print(exc.code, file=sys.stderr)
        except BaseException:
            traceback.print_exc()
        finally:
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except Exception:
                    pass
            os._exit(code)
    deadline = time.monotonic() + req["timeout_s"]
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            code = os.waitstatus_to_exitcode(status)
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            code = None
            break
        time.sleep(0.002)
    print(json.dumps({"returncode": code}), flush=True)
"""


@dataclass(frozen=True)
class Completed:
    """What a call gave: exit status, standard output and error (text)."""

    returncode: int
    stdout: str
    stderr: str


class ForkedCli:
    """The helper interpreter; :meth:`run` is one command-line call, :meth:`close` ends it.
    ``env``: the helper's (so every call's) environment."""

    def __init__(self, env: dict[str, str]) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix="slungload-forked-cli-")
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _SERVER, json.dumps(PRELOAD)], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True, env=env)  # fmt: skip
        if self._proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the command-line helper did not start")

    def run(self, args, cwd, timeout_s: float = 120.0) -> Completed:
        """``python -m slungload.cli *args`` in ``cwd``; a call over ``timeout_s`` is killed
        and raises :class:`subprocess.TimeoutExpired`."""
        out, err = Path(self._tmp.name, "stdout"), Path(self._tmp.name, "stderr")
        request = {"args": [str(a) for a in args], "cwd": str(cwd), "stdout": str(out),
                   "stderr": str(err), "timeout_s": timeout_s}  # fmt: skip
        self._proc.stdin.write(json.dumps(request) + "\n")
        self._proc.stdin.flush()
        reply = self._proc.stdout.readline()
        if not reply:
            raise RuntimeError("the command-line helper ended")
        code = json.loads(reply)["returncode"]
        if code is None:
            raise subprocess.TimeoutExpired(["slungload.cli", *map(str, args)], timeout_s)
        return Completed(code, out.read_text(), err.read_text())

    def close(self) -> None:
        self._proc.stdin.close()
        self._proc.wait(timeout=60)
        self._tmp.cleanup()
