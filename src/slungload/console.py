"""The ``slungload`` executable: the SIGINT guard first, then the command line.

Kept apart from :mod:`slungload.cli` so that the guard is in place before NumPy, CasADi and
the rest are imported (a Ctrl-C during start-up is then one line and exit 130 as well).
"""

from __future__ import annotations


def main() -> None:
    """Run ``slungload`` with the process's arguments and exit with its status."""
    from slungload.interrupts import exit_now, install

    guard = install()
    try:
        from slungload.cli import main as cli_main

        code = cli_main(_guard=guard, _exiting=True)
    except KeyboardInterrupt:  # during the imports, before cli.main took over
        import sys

        from slungload.interrupts import finish

        print("slungload: interrupted", file=sys.stderr)
        code = finish(guard, 130, lambda m: None, exiting=True)
    exit_now(code)
