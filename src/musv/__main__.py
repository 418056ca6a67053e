"""``python -m musv`` runs the command line."""

import sys

from musv.cli import main

sys.exit(main())
