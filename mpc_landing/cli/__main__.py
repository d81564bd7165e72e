"""``python -m mpc_landing.cli``: the command line."""

import sys

from . import main

sys.exit(main())
