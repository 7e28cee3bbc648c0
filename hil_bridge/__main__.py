"""``python -m hil_bridge`` is the ``tasr-fil`` command."""

import sys

from hil_bridge.cli import main

sys.exit(main())
