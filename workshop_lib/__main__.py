"""``python -m workshop_lib``: see :mod:`workshop_lib.cli`."""

import sys

from .cli import main

sys.exit(main())
