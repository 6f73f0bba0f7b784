"""``python -m mpmkit``: the same as the ``mpmkit`` command."""

import sys

from mpmkit.cli import main

sys.exit(main())
