"""``python -m slippipe``: the command line (same as the ``slippipe`` script)."""

import sys

from .cli import main

sys.exit(main())
