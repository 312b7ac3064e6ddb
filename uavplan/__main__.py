"""``python -m uavplan`` — same as the ``uavplan`` console script."""

import sys

from uavplan.app.cli import main

sys.exit(main())
