"""``python -m a3c2`` is the ``a3c2`` command."""

from a3c2.cli import main

main()
