"""``python -m quadgs.cli`` runs the ``quadgs`` command line."""

import sys

from quadgs.cli import main

sys.exit(main())
