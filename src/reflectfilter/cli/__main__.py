"""``python -m reflectfilter.cli``: the same as the ``reflectfilter`` command."""

import sys

from reflectfilter.cli import main

sys.exit(main())
