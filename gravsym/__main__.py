"""``python -m gravsym`` is the ``gravsym`` command."""

import sys

from .cli import main

sys.exit(main())
