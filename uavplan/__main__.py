"""``python -m uavplan`` — same as the ``uavplan`` console script."""

import sys

from .cli import main

sys.exit(main())
