"""Options shared by the examples: a short run and the output folder.

Every example takes ``--short`` (or the environment variable ``SLUNGLOAD_EXAMPLE_SHORT=1``)
for a quick run with fewer points, and ``--out DIR`` for its figures (default
``example-output/<example>`` under the current directory). Unknown arguments (those a
Jupyter kernel passes) are ignored, so the scripts also run cell by cell.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def options(name: str, description: str, extra=None) -> argparse.Namespace:
    """Parse the example's options; ``extra(parser)`` adds its own. Creates ``out``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--short", action="store_true",
                        help="a quick run (also SLUNGLOAD_EXAMPLE_SHORT=1)")
    parser.add_argument("--out", type=Path, default=Path.cwd() / "example-output" / name,
                        help="folder for the figures (default ./example-output/NAME)")
    if extra is not None:
        extra(parser)
    args, _ = parser.parse_known_args()
    args.short = args.short or os.environ.get("SLUNGLOAD_EXAMPLE_SHORT", "") not in ("", "0")
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def save(fig, out: Path, name: str) -> Path:
    """Write ``fig`` to ``out/name`` (PNG, 110 dpi) and say so."""
    path = out / name
    fig.savefig(path, dpi=110)
    print(f"figure: {path}")
    return path
