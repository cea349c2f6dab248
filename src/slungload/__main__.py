"""``python -m slungload``: the command line."""

import sys

from slungload.cli import main

sys.exit(main())
