"""``python -m erti``: same as the ``erti`` command."""

import sys

from erti.cli import main

sys.exit(main())
