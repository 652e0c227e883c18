"""``python -m contiplan``: the command line of :mod:`contiplan.cli`."""

import sys

from contiplan.cli import main

sys.exit(main())
