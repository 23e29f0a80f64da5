"""``python -m ivspec``: the same as the ``ivspec`` command."""

from ivspec.cli import console_main

console_main()
