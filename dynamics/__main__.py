"""``python -m dynamics``: the ``simulate-throw`` command."""

import sys

from .cli import main

sys.exit(main())
