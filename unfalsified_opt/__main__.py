"""``python -m unfalsified_opt`` is the command line."""

import sys

from .cli import main

sys.exit(main())
