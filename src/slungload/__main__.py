"""``python -m slungload``: the command line."""

from slungload.console import main

main()
