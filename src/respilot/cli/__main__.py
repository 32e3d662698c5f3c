"""``python -m respilot.cli``: the ``respilot`` command."""

import sys

from respilot.cli import main

sys.exit(main())
