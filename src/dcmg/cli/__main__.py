"""``python -m dcmg.cli``: the ``dcmg`` command."""

from . import main

main()
