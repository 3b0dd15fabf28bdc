"""``python -m kneetrack`` = the ``kneetrack`` command."""

from kneetrack.cli import console_main

console_main()
