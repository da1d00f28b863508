"""``python -m goag.cli``: the ``goag`` command line."""

from . import main

main()
