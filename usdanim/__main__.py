"""``python -m usdanim`` runs the command-line interface."""

import sys

from usdanim.cli import main

sys.exit(main())
