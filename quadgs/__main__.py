"""``python -m quadgs`` runs the ``quadgs`` command line."""

import sys

from quadgs.cli import main

sys.exit(main())
