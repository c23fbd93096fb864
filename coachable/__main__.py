"""``python -m coachable`` runs the command line."""

import sys

from coachable.cli import main

sys.exit(main())
