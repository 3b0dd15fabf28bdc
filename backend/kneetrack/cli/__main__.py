"""``python -m kneetrack.cli`` = the ``kneetrack`` command (the tests and benchmarks run it so)."""

from kneetrack.cli import console_main

console_main()
