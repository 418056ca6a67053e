"""``python -m musv.cli`` runs the command line, as ``python -m musv`` does."""

import sys

from musv.cli import main

sys.exit(main())
