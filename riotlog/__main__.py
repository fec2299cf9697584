"""``python -m riotlog`` (and ``torchrun -m riotlog train ...``): the riotlog CLI."""

import sys

from riotlog.app.cli import main

sys.exit(main())
