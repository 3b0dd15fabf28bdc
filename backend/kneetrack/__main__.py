"""``python -m kneetrack`` = the ``kneetrack`` command."""

import sys

from kneetrack.cli import main

sys.exit(main())
